"""A campaign's table and polar figure (`sim_bridge.lab.campaign_report`) from a hand-made
CSV in the campaign's format: the figure's data by hand, the table's rows, and the files
the one command writes."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from sim_bridge.lab.campaign_report import Series, main, markdown_table, polar_series, radial_limit
from sim_bridge.lab.sitl_campaign import COLUMNS
from sim_bridge.lab.sweep import read_results


def _row(mission: str, deg: float, who: str, rms: float, ended: str = "complete") -> dict:
    failed = ended == "failed"
    metrics = {} if failed else {
        "first_seconds_max_m": 2 * rms, "legs_rms_m": rms, "legs_max_m": 3 * rms,
        "horizontal_rms_m": rms + 0.1, "horizontal_max_m": 3 * rms + 0.1,
        "depth_rms_m": 0.05, "mission_time_s": 100.0 + deg, "t_wp1_s": 50.0,
    }  # fmt: skip
    return {
        "run_id": f"{mission}{deg:g}{who}", "frame": "json", "mission": mission,
        "current_m_s": 0.5, "current_from_deg": deg, "start": "drift", "who": who,
        "speedup": 10.0, "budget_s": 600.0, "completed": ended == "complete", "ended": ended,
        "wall_s": 20.0, "error": "no metrics (exit 1)" if failed else "", **metrics,
    }  # fmt: skip


@pytest.fixture
def campaign_csv(tmp_path: Path) -> Path:
    """Two missions, four directions, AUTO (RMS 0.1 m per 90 deg from north, one run out of
    budget) and the companion (0.2 m everywhere, one failed run), written out of order as
    runs finish."""
    rows = []
    for mission in ("paper", "lawnmower"):
        for deg in (270.0, 0.0, 180.0, 90.0):
            rows.append(
                _row(
                    mission,
                    deg,
                    "auto",
                    0.1 * (1 + deg / 90.0),
                    "budget" if (mission, deg) == ("paper", 180.0) else "complete",
                )
            )
            rows.append(
                _row(
                    mission,
                    deg,
                    "default",
                    0.2,
                    "failed" if (mission, deg) == ("lawnmower", 90.0) else "complete",
                )
            )
    path = tmp_path / "results.csv"
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    return path


def test_the_polar_data_by_hand(campaign_csv: Path) -> None:
    panels = polar_series(read_results(campaign_csv))
    assert list(panels) == [
        ("json", "lawnmower", "0.5", "drift"), ("json", "paper", "0.5", "drift")
    ]  # fmt: skip
    auto, default = panels["json", "paper", "0.5", "drift"]
    assert (auto.who, default.who) == ("auto", "default")
    assert auto.from_deg == (0.0, 90.0, 180.0, 270.0)  # sorted by direction
    assert auto.rms_m == pytest.approx((0.1, 0.2, 0.3, 0.4))
    assert auto.max_m == pytest.approx((0.3, 0.6, 0.9, 1.2))
    assert auto.budget == (False, False, True, False)
    failed = panels["json", "lawnmower", "0.5", "drift"][1]
    assert failed.rms_m[:1] == (0.2,) and math.isnan(failed.rms_m[1])  # left out: NaN


def test_the_table_has_a_row_per_run_and_says_how_each_ended(campaign_csv: Path) -> None:
    table = markdown_table(read_results(campaign_csv)).splitlines()
    assert len(table) == 2 + 16
    assert table[0].startswith("| current (m/s) | from (deg) | mission | who | ended |")
    budget = (
        "| 0.5 | 180 | paper | auto | budget | 0.600 | 0.300 | 0.900 | 0.400 | 1.000 | 0.050 "
        "| 280.0 |"
    )
    assert budget in table
    failed = "| 0.5 | 90 | lawnmower | default | failed: no metrics (exit 1) | - | - | - |"
    assert failed in "\n".join(table)


def test_one_command_writes_the_table_and_the_figure(
    campaign_csv: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("matplotlib")
    out = tmp_path / "report"
    assert main([str(campaign_csv), "--out", str(out)]) == 0
    assert (out / "table.md").read_text() == capsys.readouterr().out
    png = (out / "polar.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 30_000  # two panels of lines


def test_a_missing_or_foreign_csv_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([str(tmp_path / "none.csv"), "--out", str(tmp_path)]) == 2
    missing = tmp_path / "none.csv"
    assert capsys.readouterr().err == f"campaign_report: error: {missing}: file not found\n"
    other = tmp_path / "sweep.csv"
    other.write_text("run_id,scenario\nabc,paper\n")
    assert main([str(other), "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err.endswith(": no campaign rows\n")


def test_the_radius_is_set_by_the_runs_that_finished_by_hand() -> None:
    done = Series("default", (0.0, 90.0), (0.2, 0.3), (0.8, 1.2), (False, False))
    lost = Series("auto", (0.0, 90.0), (60.0, 0.5), (140.0, 1.5), (True, False))
    # 1.15 x 1.5 (AUTO's finished run); AUTO's 140 m at its budget is drawn on the rim
    assert radial_limit([done, lost]) == pytest.approx(1.725)
    assert radial_limit([done]) == pytest.approx(1.15 * 1.2)
    calm = Series("default", (0.0,), (0.05,), (0.1,), (False,))
    assert radial_limit([calm]) == 0.5  # at least RADIAL_MIN_M
    all_lost = Series("auto", (0.0,), (60.0,), (float("nan"),), (True,))
    assert radial_limit([all_lost]) == pytest.approx(69.0)
