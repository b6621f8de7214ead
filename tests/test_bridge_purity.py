"""The bridge's MAVLink cores and the JSON physics' cores are pure (STYLE.md practice 1):
neither they nor anything they import from the project touches sockets, clocks, files or
pymavlink. Only `mavlink.codec`, `mavlink.encode`, `mavlink.link`, `mavlink.serve` and
`physics.shell` (the shells) may."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PURE = [
    f"mavlink.{name}"
    for name in (
        "types",
        "mission",
        "params",
        "telemetry",
        "control",
        "ardusub_state",
        "ardusub_mission",
        "ardusub_modes",
        "ardusub",
    )
] + [f"physics.{name}" for name in ("protocol", "thrusters", "imu", "lockstep")]
FORBIDDEN = {
    "socket", "time", "datetime", "logging", "pymavlink", "os", "sys", "subprocess",
    "threading", "asyncio", "mcap", "pathlib", "io", "select", "signal", "selectors", "yaml",
}  # fmt: skip


def _imports(path: Path) -> set[str]:
    """Modules imported at run time (imports under `if TYPE_CHECKING:` are types only)."""
    tree = ast.parse(path.read_text())
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            skip.update(id(n) for child in node.body for n in ast.walk(child))
    names = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _closure(module: str) -> set[str]:
    """Every module reached from `module` through project modules."""
    seen: set[str] = set()
    todo = [module]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        path = ROOT / (name.replace(".", "/") + ".py")
        if name.split(".")[0] in ("companion", "sim_bridge") and path.is_file():
            todo.extend(_imports(path))
    return seen


@pytest.mark.parametrize("module", PURE)
def test_bridge_cores_reach_no_io(module: str) -> None:
    reached = _closure(f"sim_bridge.{module}")
    assert not {name.split(".")[0] for name in reached} & FORBIDDEN, sorted(reached)
    shell = {"sim_bridge.mavlink.codec", "sim_bridge.mavlink.encode", "sim_bridge.mavlink.link"}
    assert not reached & shell, sorted(reached & shell)
