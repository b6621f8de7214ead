"""A campaign's table and polar figure from its CSV, in one command:

    python -m sim_bridge.lab.campaign_report DIR/results.csv --out DIR

writes `DIR/table.md` (printed as well) and `DIR/polar.png`: for each mission and current
speed (and frame and start, when the campaign has more than one), the distance to the path
by the direction the current comes from, RMS and max over the mission's own legs
(`sitl_missions.track_metrics`), one line per who flies. A run that ended at its budget
is drawn with an open marker (its values cover the flight up to the budget); a failed run
(no metrics) is left out of the figure and said in the table. Each panel's radius is set by
the runs that finished (`radial_limit`): a value beyond it (a run carried off its path, tens
or hundreds of metres) is drawn on the rim with an open marker, so one flyer's failure does
not flatten the others' lines to the centre.

| file | what |
|---|---|
| table.md | a row per run: current, from, mission, who, ended, the metrics (`TABLE_COLUMNS`) |
| polar.png | a polar panel per mission and speed: legs RMS (solid), max (dashed) per flyer |
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from sim_bridge.lab.sitl_ardusub import TABLE_COLUMNS  # the harness's `table`'s, one per metric
from sim_bridge.lab.sweep import read_results

#: What a panel is: runs that differ only in the current's direction and who flies.
PANEL_KEYS: Final = ("frame", "mission", "current_m_s", "start")


def _number(text: str) -> float:
    try:
        return float(text) if text else math.nan
    except ValueError:
        return math.nan


@dataclass(frozen=True, slots=True)
class Series:
    """One flyer's line on a panel: directions (deg, where the current comes from, sorted)
    and the legs' RMS and max there (m; NaN for a failed run), and which ended at the
    budget."""

    who: str
    from_deg: tuple[float, ...]
    rms_m: tuple[float, ...]
    max_m: tuple[float, ...]
    budget: tuple[bool, ...]


def polar_series(rows: Sequence[dict[str, str]]) -> dict[tuple[str, ...], list[Series]]:
    """The figure's data: panel key (`PANEL_KEYS`' values) -> one series per flyer."""
    panels: dict[tuple[str, ...], dict[str, list[dict[str, str]]]] = {}
    for row in rows:
        key = tuple(row[k] for k in PANEL_KEYS)
        panels.setdefault(key, {}).setdefault(row["who"], []).append(row)
    out: dict[tuple[str, ...], list[Series]] = {}
    for key in sorted(panels, key=lambda k: (k[0], k[1], _number(k[2]), k[3])):
        series = []
        for who, runs in sorted(panels[key].items()):
            runs = sorted(runs, key=lambda r: _number(r["current_from_deg"]))
            series.append(
                Series(
                    who,
                    tuple(_number(r["current_from_deg"]) for r in runs),
                    tuple(_number(r["legs_rms_m"]) for r in runs),
                    tuple(_number(r["legs_max_m"]) for r in runs),
                    tuple(r["ended"] == "budget" for r in runs),
                )
            )
        out[key] = series
    return out


#: A panel's radius is this much beyond its finished runs' largest value, and at least
#: `RADIAL_MIN_M`.
RADIAL_MARGIN = 1.15
RADIAL_MIN_M = 0.5


def radial_limit(series: Sequence[Series]) -> float:
    """A panel's radius (m): `RADIAL_MARGIN` x the largest RMS or max of the runs that did
    not end at their budget, at least `RADIAL_MIN_M`; the largest of all when every run
    ended there."""
    values = [
        v
        for s in series
        for vals in (s.rms_m, s.max_m)
        for v, at_budget in zip(vals, s.budget, strict=True)
        if math.isfinite(v) and not at_budget
    ]
    if not values:
        values = [v for s in series for v in (*s.rms_m, *s.max_m) if math.isfinite(v)]
    return max(RADIAL_MIN_M, RADIAL_MARGIN * max(values, default=0.0))


def _title(key: tuple[str, ...], varying: set[int]) -> str:
    frame, mission, speed, start = key
    parts = [mission, f"{_number(speed):g} m/s"]
    parts += [v for i, v in ((0, frame), (3, start)) if i in varying]
    return ", ".join(parts)


def polar_figure(rows: Sequence[dict[str, str]], path: Path) -> Path:
    """`polar.png` (module docstring): north up, clockwise, the direction the current comes
    FROM; the radius is metres."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = polar_series(rows)
    if not panels:
        raise ValueError("no runs to draw")
    varying = {i for i in range(len(PANEL_KEYS)) if len({k[i] for k in panels}) > 1}
    cols = min(2, len(panels))
    nrows = math.ceil(len(panels) / cols)
    fig = plt.figure(figsize=(5.2 * cols, 4.8 * nrows))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (key, series) in enumerate(panels.items()):
        ax: Any = fig.add_subplot(nrows, cols, i + 1, projection="polar")  # PolarAxes
        ax.set_theta_zero_location("N")
        ax.set_theta_direction(-1)
        rim = radial_limit(series)
        for j, s in enumerate(series):
            color = colors[j % len(colors)]
            theta = [math.radians(d) for d in (*s.from_deg, s.from_deg[0])]
            for raw, style, what in ((s.rms_m, "-", "RMS"), (s.max_m, "--", "max")):
                values = tuple(min(v, rim) for v in raw)  # NaN stays NaN: not drawn
                closed = (*values, values[0])
                ax.plot(theta, closed, style, color=color, label=f"{s.who} {what}")
                marks = (*(b or v > rim for v, b in zip(raw, s.budget, strict=True)),)
                open_ = [(t, v) for t, v, m in zip(theta, closed, (*marks, marks[0])) if m]
                ax.plot(theta[:-1], values, "o", color=color, ms=4)
                if open_:
                    ax.plot(*zip(*open_), "o", mfc="white", color=color, ms=7)
        ax.set_rmax(rim)
        ax.set_title(_title(key, varying), pad=14)
        ax.set_rlabel_position(135)
    fig.legend(*fig.axes[0].get_legend_handles_labels(), loc="lower center", ncol=4)
    fig.suptitle(
        "distance to the path over the legs (m), by where the current comes from\n"
        "open: ended at the budget, or beyond the panel's scale (drawn on its rim)"
    )
    fig.tight_layout(rect=(0, 0.06, 1, 0.96))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _cell(text: str, spec: str) -> str:
    value = _number(text)
    return "-" if not math.isfinite(value) else format(value, spec)


def markdown_table(rows: Sequence[dict[str, str]]) -> str:
    """One row per run (module docstring), sorted by mission, speed, direction, who."""
    heads = ["current (m/s)", "from (deg)", "mission", "who", "ended",
             *(h for h, _, _ in TABLE_COLUMNS)]  # fmt: skip
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    order = sorted(
        rows,
        key=lambda r: (r["frame"], r["start"], r["mission"], _number(r["current_m_s"]),
                       _number(r["current_from_deg"]), r["who"]),
    )  # fmt: skip
    for r in order:
        cells = [_cell(r[c], spec) for _, c, spec in TABLE_COLUMNS]
        ended = r["ended"] if not r["error"] else f"{r['ended']}: {r['error']}"
        lines.append("| " + " | ".join([
            f"{_number(r['current_m_s']):g}", f"{_number(r['current_from_deg']):g}",
            r["mission"], r["who"], ended, *cells,
        ]) + " |")  # fmt: skip
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m sim_bridge.lab.campaign_report", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("csv", help="a campaign's results.csv")
    parser.add_argument("--out", required=True, metavar="DIR", help="table.md and polar.png")
    args = parser.parse_args(argv)
    csv_path = Path(args.csv)
    if not csv_path.is_file():
        print(f"campaign_report: error: {csv_path}: file not found", file=sys.stderr)
        return 2
    rows = read_results(csv_path)
    if not rows or "legs_rms_m" not in rows[0]:
        print(f"campaign_report: error: {csv_path}: no campaign rows", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    table = markdown_table(rows)
    (out / "table.md").write_text(table + "\n")
    polar_figure(rows, out / "polar.png")
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
