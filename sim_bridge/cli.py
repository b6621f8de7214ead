"""`selos-bridge`: offline simulation, the paper's figures, and the SITL vehicle.

Exit codes (ARCHITECTURE.md): 0 success, 2 bad input (one line naming the file and key),
1 runtime failure; `companion.cliutil.run_main` maps exceptions to them (one place, shared
with `selos-companion`).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from companion.cliutil import Parser, run_main
from companion.core.guidance_params import Law

PROG = "selos-bridge"


def _cmd_simulate(args: argparse.Namespace) -> int:
    from sim_bridge.sim.offline import simulate, write_log
    from sim_bridge.sim.scenario import load_scenario

    overrides = {} if args.noise_seed is None else {"sim.noise_seed": args.noise_seed}
    scenario = load_scenario(args.scenario, overrides)
    changes: dict[str, Any] = {}
    if args.guidance is not None:
        changes["law"] = Law(args.guidance)
    if args.no_sideslip:
        changes["sideslip"] = False
    if changes:
        scenario = scenario.with_guidance(**changes)
    for warning in scenario.waypoints.warnings:
        print(f"{PROG}: warning: {warning}", file=sys.stderr)
    run = simulate(scenario)
    for event in run.events:  # the current supervisor, as the companion says it
        level = "warning" if event["kind"] == "infeasible" else "notice"
        print(f"{PROG}: {level}: t {event['t_s']:.1f} s: {event['text']}", file=sys.stderr)
    if args.log is not None:
        write_log(run, Path(args.log))
    metrics = run.metrics()
    if args.json:
        print(json.dumps(metrics, allow_nan=False))
    else:
        print(_summary(scenario.name, metrics, args.log))
    return 0


def _summary(name: str, m: dict[str, Any], log: str | None) -> str:
    status = "completed" if m["completed"] else "NOT completed"
    lines = [
        f"{name}: {m['law']} (sideslip {'on' if m['sideslip'] else 'off'}): {status}",
        f"  mission time   {m['mission_time_s']:.2f} s" if m["completed"] else "  mission time   -",
        f"  xte rms / max  {m['xte_rms_m']:.3f} m / {m['xte_max_m']:.3f} m",
        f"  energy         {m['energy_kj']:.2f} kJ",
        "  saturation     -"  # no time between engagement and completion to measure
        if m["saturation_fraction"] is None
        else f"  saturation     {100 * m['saturation_fraction']:.1f} % of the time",
        f"  yaw reversals  {m['torque_reversals']} full-scale",
    ]
    if m.get("depth_rms_m") is not None:
        lines.append(f"  depth rms/max  {m['depth_rms_m']:.3f} m / {m['depth_max_m']:.3f} m")
    if log is not None:
        lines.append(f"  log            {log}")
    return "\n".join(lines)


def _cmd_figures(args: argparse.Namespace) -> int:
    from sim_bridge.lab.figures import write_figures

    for path in write_figures(Path(args.out)):
        print(path)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog=PROG, description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("simulate", help="offline closed loop, faster than real time")
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--guidance", choices=[law.value for law in Law], help="override the law")
    p.add_argument("--no-sideslip", action="store_true", help="turn crab-angle feedback off")
    p.add_argument("--log", metavar="RUN.mcap", help="write an MCAP log")
    p.add_argument("--json", action="store_true", help="print one JSON object of metrics")
    p.add_argument(
        "--noise-seed",
        type=int,
        metavar="N",
        help="seeded INS/DVL sensor noise on what the guidance sees (as serve --noise-seed)",
    )
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("figures", help="the paper's figures as PNG files")
    p.add_argument("--out", default="runs/figures", metavar="DIR", help="output folder")
    p.set_defaults(func=_cmd_figures)

    from sim_bridge.lab import sweep
    from sim_bridge.mavlink import serve
    from sim_bridge.physics import shell

    serve.add_parser(sub)
    shell.add_parser(sub)
    sweep.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    return run_main(PROG, build_parser, argv)


if __name__ == "__main__":
    sys.exit(main())
