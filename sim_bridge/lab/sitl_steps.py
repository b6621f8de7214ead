"""Step responses of ArduSub flying the Girona 500 physics: how `missions/ardusub/girona500.parm`
was tuned (docs/MODEL.md §13.5).

One run (`python -m sim_bridge.lab.sitl_steps --out DIR [--param NAME=VALUE ...]`), in its
own network namespace as `sitl_ardusub`'s json runs, in calm water: GUIDED, armed, held
still at 2 m heading north, then, each held for its span of vehicle time,

| step | target (GUIDED SET_POSITION_TARGET_LOCAL_NED) | measured on the ground truth |
|---|---|---|
| yaw | velocity 0, yaw 90 deg (type_mask 2503, at 10 Hz) | heading |
| surge | velocity 1 m/s north, yaw 0 (after 20 s of yaw 0) | speed over ground north |
| stop | velocity 0, yaw 0 | speed over ground north |
| depth | position here, 4 m deep, yaw 0 (type_mask 2552, once) | depth |

and for each the 10-90 % rise time, the overshoot, the time to settle within a band (2 deg,
5 % of the step, 5 cm) and the mean error over the last 5 s (`step_metrics`), as JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Final

import numpy as np

from companion.logs.reader import read_log
from sim_bridge.lab.sitl_ardusub import (
    ENV_SITL,
    RunSpec,
    in_netns,
    in_own_netns,
    parse_param,
    sitl_command,
)
from sim_bridge.lab.sitl_gcs import GroundStation, SitlError, stop_process
from sim_bridge.lab.sitl_json import scenario_text, start_physics
from sim_bridge.lab.sitl_missions import SitlMission
from sim_bridge.lab.sitl_start import hold_start, set_up

#: GUIDED velocity + yaw (position, acceleration and yaw rate ignored).
MASK_VELOCITY_YAW: Final = 2503
#: Rate of the streamed targets (vehicle time) [Hz]: well inside GUIDED's 3 s timeout.
STREAM_HZ: Final = 10.0
#: Spans of the steps (vehicle time) [s].
YAW_S: Final = 25.0
SETTLE_YAW_S: Final = 20.0
SURGE_S: Final = 40.0
STOP_S: Final = 25.0
DEPTH_S: Final = 40.0
START_DEPTH_M: Final = 2.0
DEPTH_STEP_M: Final = 2.0


@dataclass(frozen=True, slots=True)
class StepMetrics:
    """One step response (units of the measured quantity, s)."""

    step: float
    rise_time_s: float | None
    overshoot: float
    settling_time_s: float | None
    final_error: float


def step_metrics(
    t_s: np.ndarray, y: np.ndarray, *, start: float, target: float, band: float, tail_s: float = 5.0
) -> StepMetrics:
    """The response `y(t)` to a step from `start` to `target` at t_s[0] (pure): the time from
    10 % to 90 % of the step, how far beyond the target it went (in the step's direction),
    the time after which it stays within `band` of the target, and the mean of y - target
    over the last `tail_s`."""
    t = t_s - t_s[0]
    step = target - start
    sign = 1.0 if step >= 0 else -1.0
    progress = (y - start) / step if step != 0 else np.zeros_like(y)
    t10 = next((float(ti) for ti, p in zip(t, progress, strict=True) if p >= 0.1), None)
    t90 = next((float(ti) for ti, p in zip(t, progress, strict=True) if p >= 0.9), None)
    rise = None if t10 is None or t90 is None else t90 - t10
    overshoot = max(float(np.max(sign * (y - target))), 0.0)
    outside = np.nonzero(np.abs(y - target) > band)[0]
    if len(outside) == 0:
        settle: float | None = 0.0
    elif outside[-1] == len(t) - 1:
        settle = None
    else:
        settle = float(t[outside[-1] + 1])
    tail = t >= t[-1] - tail_s
    return StepMetrics(step, rise, overshoot, settle, float(np.mean(y[tail] - target)))


def _stream(gcs: GroundStation, speedup: float, span_s: float, vel_n: float, yaw: float) -> float:
    """Stream a velocity + yaw target for `span_s` of vehicle time; its start (vehicle)."""
    t0 = gcs.t_s
    while gcs.t_s < t0 + span_s:
        gcs.conn.mav.set_position_target_local_ned_send(
            0, 1, 1, 1, MASK_VELOCITY_YAW, 0, 0, 0, vel_n, 0, 0, 0, 0, 0, yaw, 0
        )
        gcs.pump(1.0 / (STREAM_HZ * speedup))
    return t0


def _fly_steps(gcs: GroundStation, spec: RunSpec, out_dir: Path) -> dict[str, float]:
    times: dict[str, float] = {}
    s = spec.speedup
    times["yaw"] = _stream(gcs, s, YAW_S, 0.0, math.pi / 2)
    _stream(gcs, s, SETTLE_YAW_S, 0.0, 0.0)
    times["surge"] = _stream(gcs, s, SURGE_S, 1.0, 0.0)
    times["stop"] = _stream(gcs, s, STOP_S, 0.0, 0.0)
    _, n, e, _ = gcs.samples[-1]
    times["depth"] = gcs.t_s
    gcs.position_target(n, e, START_DEPTH_M + DEPTH_STEP_M, 0.0)
    gcs.pump(DEPTH_S / s)
    times["end"] = gcs.t_s
    (out_dir / "steps_times.json").write_text(json.dumps(times) + "\n")
    return times


def measure(log: Path, times: dict[str, float]) -> dict[str, StepMetrics]:
    """The four step responses from the physics' ground truth (`/sim/state`)."""
    states = [m for _, m in read_log(log).topic("/sim/state")]
    t = np.asarray([m["t_s"] for m in states])
    yaw = np.unwrap(np.asarray([m["yaw_rad"] for m in states]))
    vel_n = np.asarray(
        [m["u_m_s"] * math.cos(m["yaw_rad"]) - m["v_m_s"] * math.sin(m["yaw_rad"]) for m in states]
    )
    depth = np.asarray([m.get("down_m", 0.0) for m in states])

    def span(name: str, length: float) -> np.ndarray:
        return np.asarray((t >= times[name]) & (t <= times[name] + length))

    w = span("yaw", YAW_S)
    y0 = float(yaw[w][0])
    out = {
        "yaw_deg": step_metrics(
            t[w], np.degrees(yaw[w]), start=math.degrees(y0), target=90.0, band=2.0
        )
    }
    w = span("surge", SURGE_S)
    out["surge_m_s"] = step_metrics(t[w], vel_n[w], start=0.0, target=1.0, band=0.05)
    w = span("stop", STOP_S)
    out["stop_m_s"] = step_metrics(t[w], vel_n[w], start=1.0, target=0.0, band=0.05)
    w = span("depth", DEPTH_S)
    out["depth_m"] = step_metrics(
        t[w], depth[w], start=START_DEPTH_M, target=START_DEPTH_M + DEPTH_STEP_M, band=0.05
    )
    return out


def run_steps(
    spec: RunSpec, out_dir: Path, params: Sequence[tuple[str, float]]
) -> dict[str, StepMetrics]:
    out_dir.mkdir(parents=True, exist_ok=True)
    mission = SitlMission("steps", ((0.0, 0.0),), (START_DEPTH_M,), START_DEPTH_M)
    scenario = out_dir / "scenario.yaml"
    scenario.write_text(
        scenario_text(mission, current_m_s=0.0, current_from_deg=270.0, noise_seed=None)
    )
    physics = start_physics(scenario, out_dir)
    with (out_dir / "sitl.log").open("w") as sitl_log:
        sitl = subprocess.Popen(
            sitl_command(spec), cwd=out_dir, stdout=sitl_log, stderr=subprocess.STDOUT
        )
    gcs: GroundStation | None = None
    try:
        gcs = GroundStation(speedup=spec.speedup)
        gcs.pump(1.0)
        for name, value in params:
            gcs.set_param(name, value)
        set_up(gcs, spec, out_dir)
        hold_start(gcs, spec, mission)
        times = _fly_steps(gcs, spec, out_dir)
    finally:
        if gcs is not None:
            gcs.close()
        stop_process(sitl, signal.SIGKILL)
        stop_process(physics)
    return measure(out_dir / "physics.mcap", times)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m sim_bridge.lab.sitl_steps", description=__doc__
    )
    parser.add_argument("--sitl", default=os.environ.get(ENV_SITL))
    parser.add_argument("--out", required=True)
    parser.add_argument("--speedup", type=float, default=1.0)
    parser.add_argument(
        "--param", action="append", default=[], type=parse_param, metavar="NAME=VALUE"
    )
    args = parser.parse_args(argv)
    if not args.sitl or not Path(args.sitl).is_file():
        parser.error(f"--sitl (or {ENV_SITL}) must name the ardusub binary, got {args.sitl!r}")
    params = list(args.param)
    if not in_own_netns():
        return in_netns("sim_bridge.lab.sitl_steps", sys.argv[1:] if argv is None else list(argv))
    spec = RunSpec(
        sitl=str(Path(args.sitl).resolve()), mode="steps", current_m_s=0.0, speedup=args.speedup,
        model="json",
    )  # fmt: skip
    out = Path(args.out).resolve()
    try:
        result = run_steps(spec, out, params)
    except SitlError as exc:
        print(f"sitl_steps: {exc}", file=sys.stderr)
        return 1
    text = json.dumps({k: asdict(v) for k, v in result.items()}, indent=1)
    (out / "steps.json").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
