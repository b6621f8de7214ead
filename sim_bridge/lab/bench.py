"""`make bench`: the path-following comparison across laws and currents, and compute speed.

Writes into `--out` (default runs/bench): REPORT.md (tables), PNG charts, and CSV files.

1. Comparison suite: `missions/grids/laws.yaml` (every law x current directions in 45
   degree steps x the comparison scenarios) through `selos-bridge sweep`'s machinery.
2. Sweep throughput: `missions/grids/paper_1000.yaml` (1,000 paper-mission runs).
3. Compute: guidance step and plant step (medians over many calls) against numpy
   baselines (`sim_bridge.lab.baseline`) measured in the same run; the offline real-time factor
   of the paper mission and of a straight 1 km line (`missions/straight_1km.yaml`), of the
   closed loop and of the `selos-bridge simulate` command around it.
   `--only compute` runs this section alone (about a minute).
4. Over UDP, when the companion is installed: telemetry-in to setpoint-out latency and CPU
   at 20 Hz in real time (`sim_bridge.lab.bench_udp`), and the same with the operator's
   page read at 10 Hz against a run without it made at the same time
   (`sim_bridge.lab.bench_page`; `--only page` runs this alone, about 70 s).
5. The soak (`sim_bridge.lab.bench_soak`): an hour of vehicle time at 20x through bridge
   and companion; the companion's resident memory from 20 % of the run to its end and the
   log's MB per hour. `--only soak` runs this section alone (about 4 minutes).
6. The real-firmware campaign (`sim_bridge.lab.bench_campaign`): runs per hour of a tiny
   campaign and the fastest lock-step rate of ArduSub and its physics, when
   `SELOS_ARDUSUB_SITL` names the binary (said as skipped otherwise). `--only campaign`.

Timings are medians of repeated measurements; ratios are against the stated baseline.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import importlib
import importlib.util
import io
import json
import math
import os
import statistics
import sys
import time
import timeit
from collections import defaultdict
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from sim_bridge.lab.sweep import Executor

MISSIONS = Path(__file__).resolve().parents[2] / "missions"

LAW_NOTES = {
    "selos": "SELOS (29): R_min 0.8 m, a 1.001; crab angle from the estimated current",
    "selos_continuous": "SELOS (30): R_min 0.8 m, a 1.001, c 0.001 m; crab from the current",
    "elos": "constant R = 0.8 m; crab angle from the estimated current",
    "elos_linear": "R = R_min + |y_e|, R_min 0.8 m; crab-angle feedback",
    "elos_exponential": "corrected exponential R, R_min 0.8 m, d 0.05 1/m; crab-angle feedback",
    "llos": "constant lookahead 2 m; crab angle from the estimated current",
    "llos_no_sf": "constant lookahead 2 m, no crab-angle feedback: the bridge's AUTO baseline",
    "ilos": "ILOS, lookahead 2 m, kappa = U/4 (MODEL.md §3); position only",
    "alos": "ALOS, lookahead 2 m, gamma = U/(4 Delta^2), |beta_hat| <= 60 deg; position only",
}


def _median_call_s(fn: Callable[[], object], number: int, repeat: int = 7) -> float:
    return statistics.median(t / number for t in timeit.repeat(fn, number=number, repeat=repeat))


def compute_figures() -> list[dict[str, Any]]:
    """Step timings of the product against the numpy baselines, and the offline real-time
    factors with the numpy steps' estimate as their baselines."""
    from companion.core.guidance import GuidanceState, NavSample, build_path, guidance_step
    from companion.core.guidance_params import FirstLeg
    from sim_bridge.lab.baseline import guidance_step_numpy, plant_step_numpy
    from sim_bridge.sim.plant import Plant, Setpoint
    from sim_bridge.sim.scenario import load_scenario
    from sim_bridge.sim.vehicle import VehicleState

    sc = load_scenario(MISSIONS / "paper.yaml")
    p = sc.guidance
    path = build_path(
        sc.waypoints.points_ne_m, first_leg_from=FirstLeg.VEHICLE, vehicle_ne_m=(4.0, 5.0)
    )
    state, _ = guidance_step(p, path, GuidanceState(), NavSample(1.0, 6.0, 5.3, 0.1, 0.9, 0.4))
    sample = NavSample(1.05, 6.0, 5.3, 0.1, 0.9, 0.4)
    t_guid = _median_call_s(lambda: guidance_step(p, path, state, sample), 5000)
    # the default crab source with a valid current estimate (the offline runs' case; the
    # numpy baseline is the measured crab angle's step, the row's value)
    t_guid_est = _median_call_s(lambda: guidance_step(p, path, state, sample, (0.7, 0.7)), 5000)
    a, b = np.array([4.0, 5.0]), np.array([10.0, 5.0])
    pos, vel = np.array([6.0, 5.3]), np.array([0.9, 0.4])
    t_guid_np = _median_call_s(
        lambda: guidance_step_numpy(
            p, a, b, state.beta_f_rad, state.sway_f_m_s, 0.05, pos, 0.1, vel
        ),
        1000,
    )
    vs = VehicleState(5.0, 5.0, 0.1, 0.8, 0.1, 0.05)
    sp = Setpoint(0.9, 0.3, 0.2)
    plant = Plant(sc.vehicle, sc.gains)  # as the offline loop and the bridge build it, once
    t_plant = _median_call_s(lambda: plant.step(vs, sp, 0.7, 0.7, 0.01), 3000)
    x = np.array([5.0, 5.0, 0.1, 0.8, 0.1, 0.05])
    vc, cur = np.array([0.9, 0.3]), np.array([0.7, 0.7])
    t_plant_np = _median_call_s(
        lambda: plant_step_numpy(sc.vehicle, sc.gains, x, vc, 0.2, cur, 0.01), 300
    )
    return [
        {
            "figure": "guidance step",
            "value": t_guid * 1e6,
            "unit": f"µs (median; {t_guid_est * 1e6:.2f} µs with a current estimate)",
            "target": "<= 5 µs",
            "baseline": t_guid_np * 1e6,
            "ratio": t_guid_np / t_guid,
        },
        {
            "figure": "plant step (RK4 + inner loops)",
            "value": t_plant * 1e6,
            "unit": "µs (median)",
            "target": "",
            "baseline": t_plant_np * 1e6,
            "ratio": t_plant_np / t_plant,
        },
        *_real_time_factors("paper mission", "paper.yaml", 7, t_plant_np, t_guid_np),
        *_real_time_factors(
            "straight 1 km line",
            "straight_1km.yaml",
            9,
            t_plant_np,
            t_guid_np,
            command_target="<= 1.15 x the loop's time",
        ),
    ]


def _real_time_factors(
    figure: str,
    scenario: str,
    repeat: int,
    t_plant_np_s: float,
    t_guid_np_s: float,
    command_target: str = "",
) -> list[dict[str, Any]]:
    """Two rows: the scenario's offline closed loop (`run_closed_loop`, median wall time of
    `repeat` runs) against the same run with the numpy steps (its physics and guidance steps
    at the numpy baselines' per-step times); and the `selos-bridge simulate` command on it
    (scenario loaded, run, metrics, summary printed: what each sweep run does too) against
    that loop, the two measured in turn: its ratio is the median of each pair's ratio, the
    two runs of a pair back to back under the same load, in alternating order (the ratio of
    the two medians wandered from 1.01x to 1.55x on a shared machine)."""
    from sim_bridge.sim.closedloop import run_closed_loop
    from sim_bridge.sim.scenario import load_scenario

    path = MISSIONS / scenario
    cfg = load_scenario(path).closed_loop_config()
    walls, command_walls = [], []
    sim_s = 0.0
    for i in range(repeat):
        if i % 2:  # the command first every other pair: neither always runs warm
            command_walls.append(_simulate_command_wall_s(path))
        t0 = time.perf_counter()
        res = run_closed_loop(cfg)
        walls.append(time.perf_counter() - t0)
        sim_s = res.t_complete_s or cfg.duration_s
        # each run starts as a `simulate` does, without the previous result in memory (a
        # 1,000 s run's result, kept alive, made the next run about 6 % slower)
        del res
        if not i % 2:
            command_walls.append(_simulate_command_wall_s(path))
    wall = statistics.median(walls)
    command_wall = statistics.median(command_walls)
    pair_ratio = statistics.median(c / w for c, w in zip(command_walls, walls, strict=True))
    steps = round(sim_s / cfg.step_s)
    numpy_wall = steps * t_plant_np_s + (steps / cfg.steps_per_guidance) * t_guid_np_s
    return [
        {
            "figure": f"offline {figure}, real-time factor",
            "value": sim_s / wall,
            "unit": f"x real time ({sim_s:.1f} s in {wall * 1e3:.0f} ms, median of {repeat})",
            "target": ">= 1000x",
            "baseline": sim_s / numpy_wall,
            "ratio": numpy_wall / wall,
        },
        {
            "figure": f"`selos-bridge simulate` on the {figure}, real-time factor",
            "value": sim_s / command_wall,
            "unit": (
                f"x real time ({command_wall * 1e3:.0f} ms, median of {repeat}, in process:"
                " the interpreter's start-up not counted)"
            ),
            "target": command_target,
            "baseline": sim_s / wall,
            "ratio": pair_ratio,
        },
    ]


def _simulate_command_wall_s(scenario: Path) -> float:
    """Wall time of `selos-bridge simulate SCENARIO` in this process, its output discarded."""
    from sim_bridge import cli

    cli.build_parser()  # its subcommands' modules imported before the clock starts
    out = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(out):
        code = cli.main(["simulate", str(scenario)])
    wall = time.perf_counter() - t0
    if code != 0:
        raise RuntimeError(f"selos-bridge simulate {scenario} exited {code}")
    return wall


def _num(row: dict[str, str], key: str) -> float | None:
    v = row.get(key, "")
    return float(v) if v not in ("", None) else None


def _fmt(v: float | None, digits: int = 2) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def _sig3(v: float) -> str:
    """Three significant digits, and whole numbers from 1000 to 10^6 (1046, not 1.05e+03)."""
    return f"{v:.0f}" if 1e3 <= abs(v) < 1e6 else f"{v:.3g}"


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def comparison_tables(rows: list[dict[str, str]], out: Path) -> str:
    """Ranking table and charts per scenario from the comparison sweep's rows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_scenario: dict[str, dict[str, list[dict[str, str]]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        by_scenario[r["scenario"]][r["variant"]].append(r)
    parts = []
    for scenario, variants in by_scenario.items():
        table = []
        for variant, runs in variants.items():
            done = [r for r in runs if r["completed"] == "True"]
            rms = [v for r in runs if (v := _num(r, "xte_rms_m")) is not None]
            mx = [v for r in runs if (v := _num(r, "xte_max_m")) is not None]
            conv = [v for r in runs if (v := _num(r, "convergence_time_s")) is not None]
            mt = [v for r in done if (v := _num(r, "mission_time_s")) is not None]
            en = [v for r in runs if (v := _num(r, "energy_kj")) is not None]
            sat = [v for r in runs if (v := _num(r, "saturation_fraction")) is not None]
            table.append(
                (
                    statistics.mean(rms) if rms else math.inf,
                    variant,
                    [
                        variant,
                        f"{len(done)}/{len(runs)}",
                        _fmt(statistics.mean(rms) if rms else None, 3),
                        _fmt(max(rms) if rms else None, 3),
                        _fmt(max(mx) if mx else None, 2),
                        _fmt(statistics.median(conv) if conv else None, 1),
                        _fmt(statistics.mean(mt) if mt else None, 1),
                        _fmt(statistics.mean(en) if en else None, 1),
                        _fmt(100 * statistics.mean(sat) if sat else None, 0),
                    ],
                )
            )
        table.sort(
            key=lambda t: (-sum(1 for r in variants[t[1]] if r["completed"] == "True"), t[0])
        )
        header = [
            "rank. law", "completed", "xte_rms mean [m]", "xte_rms worst [m]", "xte_max [m]",
            "convergence [s]", "mission time [s]", "energy [kJ]", "saturation [%]",
        ]  # fmt: skip
        ranked = [[f"{i + 1}. {t[2][0]}", *t[2][1:]] for i, t in enumerate(table)]
        n_dirs = len({r["current_direction_deg"] for r in rows if r["scenario"] == scenario})
        parts.append(
            f"### {scenario}\n\n"
            f"{n_dirs} current direction(s); means over directions, worst = largest.\n\n"
            + _md_table(header, ranked)
            + f"\n\n![{scenario}]({scenario}.png)\n"
        )
        # chart: xte_rms against current direction, one line per law
        fig, ax = plt.subplots(figsize=(8, 4.2))
        for _, variant, _ in table:
            pts = sorted(
                (float(r["current_direction_deg"] or 0.0), _num(r, "xte_rms_m") or math.nan)
                for r in variants[variant]
            )
            xs, ys = zip(*pts)
            ax.plot(xs, ys, "o-" if len(xs) > 1 else "o", ms=3, label=variant)
        ax.set(
            xlabel="current direction [deg, towards]",
            ylabel="distance-to-path RMS [m]",
            title=f"{scenario}: every law",
            yscale="log",
        )
        ax.grid(True, alpha=0.3, which="both")
        ax.legend(fontsize=7, ncol=2)
        fig.savefig(out / f"{scenario}.png", dpi=100, bbox_inches="tight")
        plt.close(fig)
    return "\n".join(parts)


def tuning_table(rows: list[dict[str, str]]) -> str:
    """One line per R_min: completions and distance-to-path over the current directions."""
    by_rmin: dict[float, list[dict[str, str]]] = defaultdict(list)
    for r in rows:
        by_rmin[float(json.loads(r["overrides"])["guidance.r_min_m"])].append(r)
    lines = []
    for r_min in sorted(by_rmin):
        runs = by_rmin[r_min]
        done = [r for r in runs if r["completed"] == "True"]
        rms = [v for r in done if (v := _num(r, "xte_rms_m")) is not None]
        lines.append(
            [
                f"{r_min:g}",
                f"{len(done)}/{len(runs)}",
                _fmt(statistics.mean(rms) if rms else None, 3),
                _fmt(max(rms) if rms else None, 3),
            ]
        )
    return _md_table(
        ["R_min [m]", "completed", "xte_rms mean of completed [m]", "worst completed [m]"], lines
    )


def realistic_table(rows: list[dict[str, str]]) -> str:
    """The realistic-actuator table: per mission, yaw limit, noise and law, completions,
    mean / worst distance-to-path RMS over the current directions, torque reversals, and
    how many runs the law is worse than ILOS on the same run by more than 10 %."""
    groups: dict[tuple[str, float, bool, str], list[dict[str, str]]] = defaultdict(list)
    ilos: dict[tuple[str, float, bool, str], float] = {}
    for r in rows:
        o = json.loads(r["overrides"])
        key = (r["scenario"], float(o["limits.tau_n_nm"]), o["sim.noise_seed"] is not None)
        groups[(*key, r["variant"])].append(r)
        if r["variant"] == "ilos" and (v := _num(r, "xte_rms_m")) is not None:
            ilos[(*key, r["current_direction_deg"])] = v
    lines = []
    for scenario, tau, noise, variant in sorted(groups, key=lambda k: (k[0], -k[1], k[2])):
        runs = groups[(scenario, tau, noise, variant)]
        done = sum(r["completed"] == "True" for r in runs)
        rms = [v for r in runs if (v := _num(r, "xte_rms_m")) is not None]
        rev = [int(v) for r in runs if (v := _num(r, "torque_reversals")) is not None]
        worse = sum(
            1
            for r in runs
            if (v := _num(r, "xte_rms_m")) is not None
            and (ref := ilos.get((scenario, tau, noise, r["current_direction_deg"]))) is not None
            and v > 1.1 * ref
        )
        lines.append(
            [
                scenario,
                f"{tau:g}",
                "on" if noise else "off",
                variant,
                f"{done}/{len(runs)}",
                _fmt(statistics.mean(rms) if rms else None, 3) if done == len(runs) else "-",
                _fmt(max(rms) if rms else None, 2),
                f"{max(rev)}" if rev else "-",
                _fmt(statistics.mean(rev) if rev else None, 1),
                "-" if variant == "ilos" else str(worse),
            ]
        )
    header = [
        "mission", "tau_N max [N m]", "noise", "law", "completed", "xte_rms mean [m]",
        "xte_rms worst [m]", "reversals max", "reversals mean", "runs > 1.1 x ILOS",
    ]  # fmt: skip
    return _md_table(header, lines)


def _compute_section(figures: list[dict[str, Any]], out: Path) -> list[str]:
    """The report's compute table; writes `compute.csv`."""
    lines = [
        "## Compute",
        "",
        "Each figure against its baseline, measured in the same run: numpy versions of the",
        "same steps (`sim_bridge/lab/baseline.py`, checked equal by `tests/test_baseline.py`);",
        "for `selos-bridge simulate`, its own closed loop, the two run in turn (the command",
        "loads the scenario, runs it, computes the metrics and prints them, in this process);",
        "for the sweep, the sum of its runs' own wall times (one process, no parallelism);",
        "for the mission round trip over a bad radio (`sim_bridge/lab/bench_transfer.py`), the",
        "same client with mavlink.io's fixed timeouts (no measured round-trip time).",
        "",
        _md_table(
            ["figure", "value", "unit", "target", "baseline", "baseline / value"],
            [
                [
                    f["figure"],
                    _sig3(f["value"]),
                    f["unit"],
                    f["target"],
                    _sig3(f["baseline"]),
                    _fmt(f["ratio"], 2) + "x",
                ]
                for f in figures
            ],
        ),
        "",
    ]
    with (out / "compute.csv").open("w", newline="") as fh:
        w = csv.DictWriter(
            fh, fieldnames=["figure", "value", "unit", "target", "baseline", "ratio"]
        )
        w.writeheader()
        w.writerows(figures)
    return lines


def _soak_rows(out: Path) -> list[dict[str, Any]]:
    from sim_bridge.lab.bench_soak import soak_figures

    print("soak: an hour of vehicle time through bridge and companion at 20x ...", flush=True)
    return soak_figures(out / "soak")


def _campaign_rows(out: Path) -> list[dict[str, Any]]:
    from sim_bridge.lab.bench_campaign import campaign_figures

    print("real-firmware campaign rate (with SELOS_ARDUSUB_SITL) ...", flush=True)
    return campaign_figures(out / "campaign")


def main(argv: Sequence[str] | None = None) -> int:
    from sim_bridge.lab.sweep import ProcessExecutor

    parser = argparse.ArgumentParser(prog="python -m sim_bridge.lab.bench", description=__doc__)
    parser.add_argument("--out", default="runs/bench")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--skip-udp", action="store_true", help="leave out the UDP figures")
    parser.add_argument(
        "--only",
        choices=["compute", "soak", "page", "campaign"],
        help="run one section alone (compute: step timings and real-time factors, ~1 min; "
        "soak: an hour of vehicle time through bridge and companion at 20x, ~4 min; "
        "page: the loop's latency with its operator's page read at 10 Hz, ~70 s; "
        "campaign: the real-firmware campaign's rate, ~1 min, with SELOS_ARDUSUB_SITL)",
    )
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    executor = ProcessExecutor(args.workers)
    report = [
        "# selos benchmark report",
        "",
        f"Machine: {os.cpu_count()} cores, Python {sys.version.split()[0]}; "
        f"{args.workers} worker processes. Reproduce with `make bench`.",
        "",
    ]

    if args.only in ("soak", "page", "campaign"):
        sections = {"soak": _soak_rows, "page": _page_rows, "campaign": _campaign_rows}
        report += _compute_section(sections[args.only](out), out)
        (out / "REPORT.md").write_text("\n".join(report) + "\n")
        print(f"report: {out / 'REPORT.md'}")
        return 0
    print("compute figures ...", flush=True)
    figures = compute_figures()
    if args.only == "compute":
        report += _compute_section(figures, out)
        _write_report(out, report, figures)
        return 0
    # A report must describe the code as it is: start every sweep afresh (a sweep's resume
    # would keep rows computed by an older version under the same run ids).
    for name in ("paper_1000", "laws", "rmin_realistic_yaw", "realistic_actuators"):
        (out / name / "results.csv").unlink(missing_ok=True)
    figures += _sweep_figures(out, executor, args.workers)
    if not args.skip_udp:
        figures += _link_figures(out)
    figures += _campaign_rows(out)
    report += _compute_section(figures, out)
    report += _comparison_section(out, executor)
    report += _realistic_section(out, executor)
    report += _tuning_section(out, executor)
    _write_report(out, report, figures)
    return 0


def _write_report(out: Path, report: list[str], figures: list[dict[str, Any]]) -> None:
    (out / "REPORT.md").write_text("\n".join(report) + "\n")
    (out / "compute.json").write_text(json.dumps(figures, indent=2) + "\n")
    print(f"report: {out / 'REPORT.md'}")


def _sweep_figures(out: Path, executor: Executor, workers: int) -> list[dict[str, Any]]:
    """The 1,000-run paper sweep on the process pool, and on a local Dask cluster when
    Dask's `distributed` is installed."""
    from sim_bridge.lab.sweep import load_grid, read_results, run_sweep

    print("sweep throughput: 1,000 paper-mission runs ...", flush=True)
    sweep_dir = out / "paper_1000"
    grid = load_grid(MISSIONS / "grids" / "paper_1000.yaml")
    t0 = time.perf_counter()
    ran, _ = run_sweep(grid, sweep_dir, executor)
    sweep_wall = time.perf_counter() - t0
    walls = [float(r["wall_s"]) for r in read_results(sweep_dir / "results.csv")]
    serial_estimate = sum(walls)
    figures = [
        {
            "figure": f"sweep of {ran} paper missions",
            "value": sweep_wall,
            "unit": f"s wall with {workers} workers",
            "target": "< 180 s on 2 cores",
            "baseline": serial_estimate,
            "ratio": serial_estimate / sweep_wall,
        }
    ]
    if importlib.util.find_spec("distributed") is not None:
        from sim_bridge.lab.sweep_dask import DaskExecutor

        print("the same 1,000 runs on a local Dask cluster ...", flush=True)
        dask_dir = out / "paper_1000_dask"
        (dask_dir / "results.csv").unlink(missing_ok=True)
        # the cluster's start-up (about 3 s) is part of what a user waits for
        t0 = time.perf_counter()
        with DaskExecutor(local_workers=workers) as dask:
            run_sweep(grid, dask_dir, dask)
        dask_wall = time.perf_counter() - t0
        figures.append(
            {
                "figure": f"the same sweep on a Dask LocalCluster ({workers} processes)",
                "value": dask_wall,
                "unit": "s wall, cluster start included",
                "target": "<= 1.10 x the process pool",
                "baseline": sweep_wall,
                "ratio": sweep_wall / dask_wall,
            }
        )
    return figures


def _link_figures(out: Path) -> list[dict[str, Any]]:
    """Over UDP, when the companion is installed: its latency and CPU at 20 Hz, and the
    mission round trip over a bad radio."""
    figures: list[dict[str, Any]] = []
    if importlib.util.find_spec("sim_bridge.lab.bench_udp") is not None:
        print("UDP loop: companion latency and CPU at 20 Hz, real time ...", flush=True)
        udp = importlib.import_module("sim_bridge.lab.bench_udp")
        figures.extend(udp.udp_figures(out / "udp"))
    if importlib.util.find_spec("sim_bridge.lab.bench_transfer") is not None:
        print("mission transfer over a bad radio: 10 + 5 round trips ...", flush=True)
        transfer = importlib.import_module("sim_bridge.lab.bench_transfer")
        figures.extend(transfer.transfer_figures())
    figures.extend(_page_rows(out))
    figures.extend(_soak_rows(out))
    return figures


def _page_rows(out: Path) -> list[dict[str, Any]]:
    from sim_bridge.lab.bench_page import page_figures

    print("UDP loop with the operator's page read at 10 Hz, and without, real time ...", flush=True)
    return page_figures(out / "page")


def _comparison_section(out: Path, executor: Executor) -> list[str]:
    from sim_bridge.lab.sweep import load_grid, read_results, run_sweep

    print("comparison suite: every law x current direction x scenario ...", flush=True)
    laws_dir = out / "laws"
    run_sweep(load_grid(MISSIONS / "grids" / "laws.yaml"), laws_dir, executor)
    rows = read_results(laws_dir / "results.csv")
    return [
        "## Path following: every law, current directions in 45 degree steps",
        "",
        "Ranked by runs completed, then mean distance-to-path RMS. Convergence: time until",
        "the cross-track error of the first leg enters 0.25 m for good. Laws and what they",
        "measure:",
        "",
        _md_table(["law", "tuning and feedback"], [[k, v] for k, v in LAW_NOTES.items()]),
        "",
        comparison_tables(rows, out),
    ]


def _realistic_section(out: Path, executor: Executor) -> list[str]:
    from sim_bridge.lab.sweep import load_grid, read_results, run_sweep

    print("realistic actuators: laws x directions x yaw limits x noise ...", flush=True)
    realistic_dir = out / "realistic_actuators"
    t0 = time.perf_counter()
    run_sweep(load_grid(MISSIONS / "grids" / "realistic_actuators.yaml"), realistic_dir, executor)
    realistic_wall = time.perf_counter() - t0
    return [
        "## Realistic actuators: yaw authority 350 / 100 / 70 N m, with and without noise",
        "",
        "`missions/grids/realistic_actuators.yaml` (docs/MODEL.md §8): the paper,",
        "lawnmower and zigzag missions, current in 8 directions, guidance at 20 Hz. selos_paper33",
        "is the paper's law (crab angle measured at the heading, (32)-(33), R_min = R_k = 0.8 m),",
        "the default before this table; selos_continuous, llos: crab angle from the estimated",
        "current, R_min and R_k from the yaw time (A1). Noise: the bridge's INS/DVL model,",
        "seed 1. Mean RMS only when every direction completed; reversals: full-scale yaw-torque",
        f"reversals per run (`torque_reversals`). {realistic_wall:.0f} s of wall time.",
        "",
        realistic_table(read_results(realistic_dir / "results.csv")),
        "",
    ]


def _tuning_section(out: Path, executor: Executor) -> list[str]:
    from sim_bridge.lab.sweep import load_grid, read_results, run_sweep

    print("tuning: R_min at realistic yaw authority ...", flush=True)
    tuning_dir = out / "rmin_realistic_yaw"
    run_sweep(load_grid(MISSIONS / "grids" / "rmin_realistic_yaw.yaml"), tuning_dir, executor)
    return [
        "## Tuning R_min for a realistic yaw authority (100 N m)",
        "",
        "The paper's law (SELOS (30), crab angle measured, no (A1)) on the paper mission with",
        "tau_N limited to 100 N m, every current direction. The paper's §4.1: the smallest",
        "usable R_min depends on the actuators.",
        "",
        tuning_table(read_results(tuning_dir / "results.csv")),
        "",
    ]


if __name__ == "__main__":
    sys.exit(main())
