"""Both packages are rooms that depend one way (docs/ARCHITECTURE.md "Layout").

sim_bridge/: `sim` imports none of the others; `mavlink` and `physics` (the vehicle over MAVLink,
and as ArduPilot's JSON physics) import `sim` only; `lab` may import them all.
companion/: `core` imports no other room; `missions` only `core`; `mavlink` `missions`;
`logs` `core`; the top-level `settings` those three; `run` everything below it; the command
line (`cli`) sits on top. `errors` and `typed_yaml` are the base every room may import.
A module that breaks this belongs in another room. At most 8 modules at companion/'s top.

Sizes (docs/STYLE.md "The house"): no module over 700 lines, no class over 400, no function
over 120 in companion/ and sim_bridge/; in tests/, no class or function over those limits.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: subpackage -> the sibling subpackages it must not import
FORBIDDEN = {
    "sim": {"mavlink", "physics", "lab"},
    "mavlink": {"physics", "lab"},
    "physics": {"mavlink", "lab"},
}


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


# --- companion/ -------------------------------------------------------------------------------

#: room -> the rooms and top-level modules it may import (besides itself, `errors`,
#: `typed_yaml` and the package's `__version__`).
COMPANION_ALLOWED: dict[str, set[str]] = {
    "core": set(),
    "missions": {"core"},
    "mavlink": {"missions"},
    "logs": {"core"},
    "settings": {"core", "mavlink", "missions"},
    "run": {"core", "missions", "mavlink", "logs", "settings"},
}
COMPANION_BASE = {"errors", "typed_yaml", "companion"}
COMPANION_ROOMS = {"core", "missions", "mavlink", "logs", "run"}
COMPANION_TOP = {"__init__.py", "cli.py", "cliutil.py", "errors.py", "settings.py", "typed_yaml.py"}


def _companion_imports(path: Path) -> set[str]:
    """The companion rooms and top-level modules `path` imports (`companion.run.runner` ->
    `run`, `from companion import __version__` -> `companion`)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    parts = (n.split(".") for n in names if n == "companion" or n.startswith("companion."))
    return {p[1] if len(p) > 1 else "companion" for p in parts}


def _room(path: Path) -> str:
    rel = path.relative_to(ROOT / "companion")
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


COMPANION_CASES = [
    p for p in sorted((ROOT / "companion").rglob("*.py")) if _room(p) in COMPANION_ALLOWED
]


@pytest.mark.parametrize("path", COMPANION_CASES, ids=lambda p: str(p.relative_to(ROOT)))
def test_companion_rooms_depend_one_way(path: Path) -> None:
    room = _room(path)
    wrong = _companion_imports(path) - COMPANION_ALLOWED[room] - COMPANION_BASE - {room}
    assert not wrong, f"{path.relative_to(ROOT)} ({room}) imports {sorted(wrong)}"


def test_the_companion_checker_sees_an_import_that_breaks_the_rule(tmp_path: Path) -> None:
    bad = tmp_path / "x.py"
    bad.write_text("from companion.run.runner import Runner\nimport companion.logs.writer\n")
    assert _companion_imports(bad) == {"run", "logs"}


def test_the_base_modules_import_only_the_base() -> None:
    for name in ("errors", "typed_yaml"):
        path = ROOT / "companion" / f"{name}.py"
        assert _companion_imports(path) <= COMPANION_BASE, path


def test_companion_top_holds_the_command_line_settings_and_errors_and_the_rooms() -> None:
    top = {p.name for p in (ROOT / "companion").glob("*.py")}
    assert top == COMPANION_TOP and len(top) <= 8
    rooms = {p.name for p in (ROOT / "companion").iterdir() if (p / "__init__.py").is_file()}
    assert rooms == COMPANION_ROOMS


@pytest.mark.parametrize(
    "path", sorted((ROOT / "sim_bridge").rglob("*.py")), ids=lambda p: str(p.relative_to(ROOT))
)
def test_the_simulator_imports_no_companion_run_loop(path: Path) -> None:
    # the bridge shares the core and the plumbing; the run loop is the companion's alone
    assert not _companion_imports(path) & {"run", "cli"}, path.relative_to(ROOT)


# --- sizes (docs/STYLE.md "The house") --------------------------------------------------------

#: No module, class or function longer than this many lines (ast: end_lineno - lineno + 1).
MAX_LINES = {"module": 700, "class": 400, "function": 120}


def _oversized(path: Path) -> list[str]:
    """What in `path` is longer than MAX_LINES allows, each as "kind name: lines"."""
    source = path.read_text()
    found = []
    lines = len(source.splitlines())
    if lines > MAX_LINES["module"]:
        found.append(f"module: {lines} lines")
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ClassDef):
            kind = "class"
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            kind = "function"
        else:
            continue
        length = (node.end_lineno or node.lineno) - node.lineno + 1
        if length > MAX_LINES[kind]:
            found.append(f"{kind} {node.name}: {length} lines")
    return found


SIZED = [
    p
    for package in ("companion", "sim_bridge")
    for p in sorted((ROOT / package).rglob("*.py"))
]


@pytest.mark.parametrize("path", SIZED, ids=lambda p: str(p.relative_to(ROOT)))
def test_nothing_is_too_long_to_read(path: Path) -> None:
    assert not _oversized(path), f"{path.relative_to(ROOT)}: {_oversized(path)} (docs/STYLE.md)"


@pytest.mark.parametrize(
    "path", sorted((ROOT / "tests").glob("*.py")), ids=lambda p: str(p.relative_to(ROOT))
)
def test_no_test_function_or_class_is_too_long_to_read(path: Path) -> None:
    # the modules themselves are not held yet: tests/test_bridge_integration.py and
    # tests/test_bridge_vehicle.py are over 700 lines
    too_long = [f for f in _oversized(path) if not f.startswith("module")]
    assert not too_long, f"{path.relative_to(ROOT)}: {too_long}"


def test_the_size_checker_measures_with_ast(tmp_path: Path) -> None:
    body = "".join(f"    x{i} = {i}\n" for i in range(120))
    bad = tmp_path / "x.py"
    bad.write_text(f"def long():\n{body}\n\ndef short():\n    return 1\n")
    assert _oversized(bad) == ["function long: 121 lines"]
