"""The simulator's three subpackages depend one way (docs/ARCHITECTURE.md): `sim` imports
neither `mavlink` nor `lab`, `mavlink` does not import `lab`. A module that breaks this
belongs in another folder."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: subpackage -> the sibling subpackages it must not import
FORBIDDEN = {"sim": {"mavlink", "lab"}, "mavlink": {"lab"}}


def _project_imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "import_module":
            arg = node.args[0] if node.args else None
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                names.add(arg.value)
    return {n for n in names if n.startswith("sim_bridge.")}


def _subpackage(module: str) -> str:
    return module.split(".")[1]


CASES = [
    (sub, path) for sub in FORBIDDEN for path in sorted((ROOT / "sim_bridge" / sub).glob("*.py"))
]


@pytest.mark.parametrize(("sub", "path"), CASES, ids=lambda c: getattr(c, "name", c))
def test_subpackages_depend_one_way(sub: str, path: Path) -> None:
    wrong = {m for m in _project_imports(path) if _subpackage(m) in FORBIDDEN[sub]}
    assert not wrong, f"{path.relative_to(ROOT)} imports {sorted(wrong)}"


def test_the_checker_sees_an_import_that_breaks_the_rule(tmp_path: Path) -> None:
    bad = tmp_path / "x.py"
    bad.write_text("from sim_bridge.lab.sweep import run_sweep\nimport sim_bridge.mavlink.codec\n")
    assert {_subpackage(m) for m in _project_imports(bad)} == {"lab", "mavlink"}


def test_no_module_is_left_at_the_top_but_the_command_line() -> None:
    top = {p.name for p in (ROOT / "sim_bridge").glob("*.py")}
    assert top == {"__init__.py", "cli.py"}
