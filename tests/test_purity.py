"""The pure core imports nothing that touches the outside world (STYLE.md, practice 1)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PURE = [
    *sorted((ROOT / "companion" / "core").glob("*.py")),
    ROOT / "sim_bridge" / "sim" / "vehicle.py",
    ROOT / "sim_bridge" / "sim" / "autopilot.py",
    ROOT / "sim_bridge" / "sim" / "plant.py",
    ROOT / "sim_bridge" / "sim" / "heave.py",
    ROOT / "sim_bridge" / "sim" / "current.py",
    ROOT / "sim_bridge" / "sim" / "closedloop.py",
]
FORBIDDEN = {
    "socket", "time", "datetime", "logging", "pymavlink", "os", "sys", "subprocess",
    "threading", "asyncio", "mcap", "pathlib", "io", "select", "signal",
}  # fmt: skip


#: The run loop's collaborators (companion/run/runner.py's docstring): every module of
#: companion/run/ but the two shells, the loop itself and the operator's page's server
#: (`webpage`, its own threads and sockets). They take wall time as an argument and send
#: through the loop, so none of them reads a clock or opens a socket.
LOOP_PARTS = sorted(
    p
    for p in (ROOT / "companion" / "run").glob("*.py")
    if p.name not in {"runner.py", "webpage.py", "__init__.py"}
)
CLOCK_OR_SOCKET = {
    "socket", "time", "datetime", "select", "threading", "asyncio", "signal", "subprocess",
}  # fmt: skip


def imported_modules(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("path", PURE, ids=lambda p: p.name)
def test_pure_modules_import_no_io(path: Path) -> None:
    assert not (imported_modules(path) & FORBIDDEN)


@pytest.mark.parametrize("path", LOOP_PARTS, ids=lambda p: p.name)
def test_the_run_loops_collaborators_read_no_clock_and_open_no_socket(path: Path) -> None:
    assert not (imported_modules(path) & CLOCK_OR_SOCKET)


def test_the_companion_never_imports_the_simulator() -> None:
    for path in (ROOT / "companion").rglob("*.py"):
        assert "sim_bridge" not in imported_modules(path), path
