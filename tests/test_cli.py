"""semtrack.cli: the parser (every command has help) and the README's commands are the CI commands."""

import re
from pathlib import Path

from semtrack.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]


def test_readme_commands_are_the_ci_commands():
    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```bash\n(.*?)\n```", readme, re.S)
    lines = [ln for ln in (ROOT / ".ci" / "run").read_text().splitlines() if ln and not ln.startswith("#")]
    tests = [ln for ln in lines if "pytest" in ln]
    assert len(tests) == 1 and tests[0] in blocks, "the README's test command must be exactly what .ci/run runs"
    after = lines[lines.index(tests[0]) + 1 :]
    assert after == [".venv/bin/ruff check .", ".venv/bin/ruff format --check .", ".venv/bin/mypy"], (
        "lint and type checks run after the tests"
    )
    assert any("semtrack demo" in b and "pip install" in b for b in blocks)


def test_every_command_has_help(capsys):
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert {"generate-house", "import", "raybank", "cast", "show", "demo"} <= set(sub.choices)
    for name, p in sub.choices.items():
        assert p.description, f"{name} has no description"
