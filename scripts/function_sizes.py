"""The largest functions of semtrack, in lines (definition to last line, docstring included).

.venv/bin/python scripts/function_sizes.py            # one JSON line: the ten largest
.venv/bin/python scripts/function_sizes.py --top 5 --root /path/to/other/checkout
"""

from __future__ import annotations

import argparse
import ast
import json
from pathlib import Path


def function_sizes(package: Path) -> list[tuple[int, str]]:
    """(lines, "module:qualified_name") of every function and method under ``package``."""
    out = []
    for path in sorted(package.rglob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        rel = path.relative_to(package.parent).as_posix()

        def walk(node: ast.AST, prefix: str, rel: str) -> None:
            for child in ast.iter_child_nodes(node):
                if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    name = f"{prefix}{child.name}"
                    out.append((child.end_lineno - child.lineno + 1, f"{rel}:{name}"))
                    walk(child, name + ".", rel)
                elif isinstance(child, ast.ClassDef):
                    walk(child, f"{prefix}{child.name}.", rel)

        walk(tree, "", rel)
    return sorted(out, reverse=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", default=str(Path(__file__).resolve().parent.parent), help="checkout to measure")
    ap.add_argument("--top", type=int, default=10, help="how many to list")
    args = ap.parse_args()
    sizes = function_sizes(Path(args.root) / "semtrack")
    print(
        json.dumps(
            {
                "largest": [{"lines": n, "function": f} for n, f in sizes[: args.top]],
                "functions": len(sizes),
                "over_60_lines": sum(n > 60 for n, _ in sizes),
            }
        )
    )


if __name__ == "__main__":
    main()
