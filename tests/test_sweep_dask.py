"""Sweeps on a real Dask `LocalCluster` (worker processes): the same rows as the process
pool, resume, a worker killed mid-sweep, and an unreachable scheduler."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from sim_bridge.lab.sweep import (
    COLUMNS,
    ProcessExecutor,
    load_grid,
    read_results,
    run_spec,
    run_sweep,
)
from sim_bridge.lab.sweep_dask import ClusterError, DaskExecutor

distributed = pytest.importorskip("distributed")

MISSIONS = Path(__file__).resolve().parent.parent / "missions"

GRID = """\
variants: [{law: selos_continuous}, {law: ilos}]
current_directions_deg: [0, 90, 180, 270]
parameters: {duration_s: [10.0]}
"""


def grid_file(tmp_path: Path, body: str = GRID) -> Path:
    p = tmp_path / "grid.yaml"
    p.write_text(f"scenarios: [{MISSIONS / 'paper.yaml'}]\n" + body)
    return p


def table(csv_path: Path) -> dict[str, tuple[str, ...]]:
    """The rows by run id, without the one column that measures the machine (wall_s)."""
    return {
        r["run_id"]: tuple(r[c] for c in COLUMNS if c != "wall_s") for r in read_results(csv_path)
    }


@pytest.fixture(scope="module")
def dask() -> DaskExecutor:
    with DaskExecutor(local_workers=2) as executor:
        yield executor


def test_the_local_cluster_runs_worker_processes(dask: DaskExecutor) -> None:
    pids = dask.client.run(os.getpid)
    assert len(pids) == 2 and os.getpid() not in pids.values()


def test_dask_rows_equal_the_process_pool_rows(tmp_path: Path, dask: DaskExecutor) -> None:
    grid = load_grid(grid_file(tmp_path))
    ran, skipped = run_sweep(grid, tmp_path / "dask", dask, progress=False)
    run_sweep(grid, tmp_path / "pool", ProcessExecutor(2), progress=False)
    a, b = table(tmp_path / "dask" / "results.csv"), table(tmp_path / "pool" / "results.csv")
    assert (ran, skipped) == (8, 0)
    assert a == b and len(a) == 8
    assert all(row[-1] == "" for row in a.values())  # no run failed


def test_a_dask_sweep_resumes_a_process_pool_sweep(tmp_path: Path, dask: DaskExecutor) -> None:
    grid = load_grid(grid_file(tmp_path))
    first = type(grid)(name=grid.name, specs=grid.specs[:3])
    run_sweep(first, tmp_path / "out", ProcessExecutor(2), progress=False)
    ran, skipped = run_sweep(grid, tmp_path / "out", dask, progress=False)
    assert (ran, skipped) == (5, 3)
    assert set(table(tmp_path / "out" / "results.csv")) == {s.run_id for s in grid.specs}


def test_a_worker_killed_mid_sweep_loses_no_row(tmp_path: Path) -> None:
    # full paper missions (about 0.1 s each), so the workers are busy when one dies
    body = GRID.replace("duration_s: [10.0]", "guidance.r_min_m: [0.8, 1.0, 1.2]")
    grid = load_grid(grid_file(tmp_path, body))
    with DaskExecutor(local_workers=2) as dask:
        before = dask.client.run(os.getpid)
        rows = []
        for row in dask.map_unordered(run_spec, grid.specs):
            rows.append(row)
            if len(rows) == 2:
                os.kill(next(iter(before.values())), signal.SIGKILL)
        dask.client.wait_for_workers(2, timeout=60)
        after = dask.client.run(os.getpid)
    assert set(before.values()) != set(after.values())  # the kill happened; a nanny restarted it
    assert sorted(r["run_id"] for r in rows) == sorted(s.run_id for s in grid.specs)
    assert all(r["error"] == "" for r in rows)


def test_an_unreachable_scheduler_is_a_cluster_error() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))  # held, never listening: a connection is refused
        port = s.getsockname()[1]
        executor = DaskExecutor(scheduler=f"tcp://127.0.0.1:{port}", connect_timeout_s=2.0)
        with pytest.raises(ClusterError, match=f"127.0.0.1:{port}: cannot connect"):
            executor.__enter__()


def test_the_cli_runs_on_a_local_cluster_and_refuses_mixed_options(tmp_path: Path) -> None:
    grid = grid_file(tmp_path)
    cmd = [sys.executable, "-m", "sim_bridge.cli", "sweep", str(grid), "--out", str(tmp_path / "o")]
    done = subprocess.run([*cmd, "--dask-local", "2"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "on a local Dask cluster of 2 worker processes" in done.stdout
    assert len(table(tmp_path / "o" / "results.csv")) == 8
    # not on a terminal: plain progress lines, the last one complete
    assert done.stderr.strip().splitlines()[-1].startswith("8/8 runs")
    bad = subprocess.run(
        [*cmd, "--dask-local", "2", "--workers", "2"], capture_output=True, text=True, timeout=60
    )
    assert bad.returncode == 2
    expected = "selos-bridge: error: --workers: not with --scheduler or --dask-local"
    assert bad.stderr.strip() == expected


@pytest.mark.parametrize("address", ["foo", "127.0.0.1", "tcp://head", "tcp://:8786"])
def test_a_malformed_scheduler_address_is_one_line_and_exit_2(tmp_path: Path, address: str) -> None:
    # a process, not main(): a Client made with such an address would keep it from exiting
    cmd = [sys.executable, "-m", "sim_bridge.cli", "sweep", str(grid_file(tmp_path)),
           "--out", str(tmp_path / "o"), "--scheduler", address]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip() == (
        f"selos-bridge: error: --scheduler: expected an address like tcp://HOST:PORT, "
        f"got {address!r}"
    )
