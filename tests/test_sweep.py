"""`selos-bridge sweep`: expansion, stable ids, parallel runs, resume, bad grids."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest

from companion.errors import ConfigError
from sim_bridge.cli import main
from sim_bridge.lab.sweep import (
    COLUMNS,
    ProcessExecutor,
    SerialExecutor,
    load_grid,
    read_results,
    run_sweep,
)

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


def grid_file(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "grid.yaml"
    p.write_text(f"scenarios: [{MISSIONS / 'paper.yaml'}]\n" + body)
    return p


SMALL = """\
variants: [{law: selos_continuous}, {law: llos, sideslip: false}]
current_directions_deg: [0, 90, 180]
parameters: {duration_s: [8.0]}
"""


def test_grid_expands_to_the_cartesian_product(tmp_path) -> None:
    grid = load_grid(grid_file(tmp_path, SMALL))
    assert len(grid.specs) == 2 * 3
    assert {s.variant for s in grid.specs} == {"selos_continuous", "llos_no_sf"}
    ids = [s.run_id for s in grid.specs]
    assert len(set(ids)) == len(ids)
    assert ids == [s.run_id for s in load_grid(grid_file(tmp_path, SMALL)).specs]  # stable


def test_parallel_and_serial_runs_give_the_same_rows(tmp_path) -> None:
    grid = load_grid(grid_file(tmp_path, SMALL))
    run_sweep(grid, tmp_path / "a", ProcessExecutor(2), progress=False)
    run_sweep(grid, tmp_path / "b", SerialExecutor(), progress=False)

    def table(d: str) -> dict[str, tuple[str, ...]]:
        rows = read_results(tmp_path / d / "results.csv")
        return {r["run_id"]: tuple(r[c] for c in COLUMNS if c != "wall_s") for r in rows}

    a, b = table("a"), table("b")
    assert a == b and len(a) == 6
    assert all(r[-1] == "" for r in a.values())  # no errors


def test_an_interrupted_sweep_resumes_where_it_stopped(tmp_path) -> None:
    grid = load_grid(grid_file(tmp_path, SMALL))

    class Interrupting(SerialExecutor):
        def map_unordered(self, fn, items):
            for item in itertools.islice(items, 4):
                yield fn(item)
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(grid, tmp_path, Interrupting(), progress=False)
    assert len(read_results(tmp_path / "results.csv")) == 4
    ran, skipped = run_sweep(grid, tmp_path, SerialExecutor(), progress=False)
    assert (ran, skipped) == (2, 4)
    rows = read_results(tmp_path / "results.csv")
    assert sorted(r["run_id"] for r in rows) == sorted(s.run_id for s in grid.specs)


def test_cli_sweep_reports_and_writes_results(tmp_path, capsys) -> None:
    g = grid_file(tmp_path, SMALL)
    assert main(["sweep", str(g), "--out", str(tmp_path / "out"), "--workers", "1", "--quiet"]) == 0
    assert "6 runs in" in capsys.readouterr().out
    assert len(read_results(tmp_path / "out" / "results.csv")) == 6


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("colour: red\n", r"grid\.yaml: colour: unknown key"),
        ("variants: [{law: pid}]\n", r"paper\.yaml: guidance\.law: expected one of"),
        ("variants: [{speed: 1}]\n", r"grid\.yaml: variants\[0\]: expected \{law"),
        (
            "parameters: {guidance.r_min_m: 3}\n",
            r"parameters\.guidance\.r_min_m: expected a non-empty",
        ),
        (
            "parameters: {guidance.r_min_m: [-1]}\n",
            r"guidance: r_min_m must be a finite number > 0",
        ),
        ("repeats: 0\n", r"repeats: expected an integer >= 1"),
    ],
)
def test_bad_grids_exit_2_with_one_line(tmp_path, capsys, body: str, message: str) -> None:
    g = grid_file(tmp_path, body)
    assert main(["sweep", str(g), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    import re

    assert re.search(message, err[0]), err[0]


def test_a_foreign_results_file_is_refused(tmp_path) -> None:
    (tmp_path / "results.csv").write_text("a,b\n1,2\n")
    grid = load_grid(grid_file(tmp_path, SMALL))
    with pytest.raises(ConfigError, match="header differs"):
        run_sweep(grid, tmp_path, SerialExecutor(), progress=False)
