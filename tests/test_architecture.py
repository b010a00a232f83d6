"""The import direction of semtrack's layers, read from the source (every import statement,
including lazy ones inside functions and ``TYPE_CHECKING`` blocks):

* the core (``geometry``, ``floorplan``, ``rays``, ``maps``, ``localize``, ``track``,
  ``pipeline`` and the data layer) never imports ``io``, ``cli``, ``eval``, ``viz``, ``runs``
  or ``sim``;
* ``io`` (formats: readers and writers) never imports ``sim``, ``localize``, ``track``,
  ``eval``, ``maps``, ``runs``, ``cli``, ``viz``, and of the pipeline only its vocabulary
  (``pipeline.base``), which its file sinks implement;
* nothing imports ``cli``; there is no import cycle between components;
* every third-party module semtrack imports is installed by its runtime dependencies (a plain
  ``pip install -e .``, the README's demo command), not only by the test extras.
"""

from __future__ import annotations

import ast
import re
import sys
from importlib import metadata
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "semtrack"
DATA_LAYER = {"errors", "atomic", "geometry", "semantics", "types", "config", "provenance"}
CORE = DATA_LAYER | {"floorplan", "rays", "maps", "localize", "track", "pipeline"}
RULES: dict[str, set[str]] = {
    **{c: {"io", "cli", "eval", "viz", "runs", "sim"} for c in CORE},
    "io": {"sim", "localize", "track", "eval", "maps", "runs", "cli", "viz", "pipeline"},
}
ALLOWED = {("io", "semtrack.pipeline.base")}


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    """Every semtrack module ``path`` imports (absolute names)."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "semtrack"}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != "semtrack":
                continue
            out.add(mod)
            out |= {
                f"{mod}.{a.name}"
                for a in node.names
                if (PACKAGE.parent / f"{mod}.{a.name}".replace(".", "/")).with_suffix(".py").exists()
                or (PACKAGE.parent / f"{mod}.{a.name}".replace(".", "/")).is_dir()
            }
    return out


def _component(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _graph() -> dict[str, set[str]]:
    return {_module_name(p): _imports(p) for p in sorted(PACKAGE.rglob("*.py"))}


def test_the_reader_sees_relative_lazy_and_type_only_imports(tmp_path):
    graph = _graph()
    assert "semtrack.floorplan.model" in graph["semtrack.floorplan.io"]  # from .model import
    assert "semtrack.localize.sensor" in graph["semtrack.pipeline.run"]  # lazy, in a function
    assert "semtrack.track.tracker" in graph["semtrack.pipeline.run"]  # TYPE_CHECKING block
    assert "semtrack.types" in graph["semtrack.localize.localizer"]  # from ..types import


@pytest.mark.parametrize("layer", sorted(RULES))
def test_lower_layers_never_import_higher_ones(layer):
    bad = []
    for module, imported in _graph().items():
        if _component(module) != layer:
            continue
        for target in sorted(imported):
            if _component(target) in RULES[layer] and (layer, target) not in ALLOWED:
                if _component(target) == "pipeline" and target.startswith("semtrack.pipeline.base"):
                    continue
                bad.append(f"{module} imports {target}")
    assert not bad, "\n".join(bad)


def test_nothing_imports_the_cli():
    bad = [
        f"{m} imports {t}"
        for m, ts in _graph().items()
        for t in ts
        if _component(t) == "cli" and _component(m) not in ("cli", "__main__")
    ]
    assert not bad, "\n".join(bad)


def test_no_import_cycles_between_components():
    edges: dict[str, set[str]] = {}
    for module, imported in _graph().items():
        src = _component(module)
        if src == "__init__":
            continue
        edges.setdefault(src, set()).update(_component(t) for t in imported if _component(t) not in (src, "__init__"))
    # depth-first search for a back edge
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        state[node] = 2
        path.pop()
        return None

    for node in sorted(edges):
        if node not in state:
            cycle = visit(node)
            assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_one_logger_naming_convention():
    """Every module logs through ``logger = logging.getLogger(__name__)``."""
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            call = node.value if isinstance(node, ast.Assign) else None
            if not (
                isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute) and call.func.attr == "getLogger"
            ):
                continue
            names = [t.id for t in node.targets if isinstance(t, ast.Name)]
            arg = call.args[0].id if call.args and isinstance(call.args[0], ast.Name) else None
            if names != ["logger"] or arg != "__name__":
                bad.append(f"{_module_name(path)}:{node.lineno}")
    assert not bad, "loggers not named `logger = logging.getLogger(__name__)`: " + ", ".join(bad)


#: Third-party imports outside the runtime dependencies, on purpose: the ``ray`` extra
#: (``semtrack.parallel``, loaded only for ``--ray``) and typing-only names.
OPTIONAL_IMPORTS = {"ray": "semtrack/parallel.py", "_typeshed": "semtrack/config.py"}


def _requirement_name(req: str) -> str:
    return re.split(r"[\s<>=!~;\[]", req, maxsplit=1)[0].lower().replace("_", "-")


def test_every_third_party_import_is_installed_by_the_runtime_dependencies():
    """The demo imports google.protobuf (reading the replay output back), which only the test
    extras had installed: ``pip install -e .`` then failed in the demo's last stage."""
    tomllib = pytest.importorskip("tomllib")
    project = tomllib.loads((PACKAGE.parent / "pyproject.toml").read_text())["project"]
    closure: set[str] = set()
    todo = [_requirement_name(r) for r in project["dependencies"]]
    while todo:  # the declared distributions and everything they require
        dist = todo.pop()
        if dist in closure:
            continue
        closure.add(dist)
        try:
            todo += [_requirement_name(r) for r in metadata.requires(dist) or [] if "extra ==" not in r]
        except metadata.PackageNotFoundError:
            pass
    providers = metadata.packages_distributions()
    missing = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                names = [node.module]
            else:
                continue
            for top in {n.split(".")[0] for n in names} - {"semtrack"} - set(sys.stdlib_module_names):
                dists = {d.lower().replace("_", "-") for d in providers.get(top, [])}
                rel = path.relative_to(PACKAGE.parent).as_posix()
                if not dists & closure and OPTIONAL_IMPORTS.get(top) != rel:
                    missing.append(f"{rel}: {top} (from {sorted(dists) or 'no installed distribution'})")
    assert not missing, "imports no runtime dependency installs:\n" + "\n".join(sorted(set(missing)))
