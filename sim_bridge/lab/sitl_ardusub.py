"""Path following measured on ArduPilot's real ArduSub SITL: AUTO against the companion.

Issue 9's measurement, and issue 15's with the Girona 500 as the physics, as a script (and
the opt-in `tests/test_ardusub_sitl.py`, `tests/test_ardusub_json.py`). It needs an ArduSub
SITL binary built from ArduPilot's source (`SELOS_ARDUSUB_SITL` names it, or `--sitl`);
nothing of ArduPilot lives in this repository.

One run (`python -m sim_bridge.lab.sitl_ardusub run ...`), always the same ground-station
script whatever flies the mission:

1. a fresh network namespace (`unshare -n`, loopback up: the SITL binds every address);
   with `--model vectored`, `ardusub --model vectored` (a BlueROV2, fully actuated) with
   ArduPilot's default sub parameters; with `--model json`, `selos-bridge physics` (the
   Girona 500 of the run's `scenario.yaml`, its current, docs/MODEL.md §13) on UDP 9002 and
   `ardusub --model JSON:127.0.0.1` with the default sub parameters and
   `missions/ardusub/girona500.parm` (FRAME_CONFIG 4, SimpleROV-3). Wiped (`-w`), MAVLink
   on TCP 5760 (this ground station, sysid 255) and 5762 (the companion);
2. the current: vectored, SIM_WIND_T 1 (constant), SIM_WIND_SPD, SIM_WIND_DIR (where it
   comes FROM: 270 pushes east, across north-south lanes); json, the scenario's (the same
   convention on the command line); WPNAV_SPEED 1 m/s; json: SET_GPS_GLOBAL_ORIGIN at the
   scenario's origin before the EKF sets its own, so local NED is the ground truth's;
3. the start (`--start`, `sitl_start`), one of two:
   - `hold` (the default): GUIDED (refused until the EKF has a position, about 40 s),
     armed, a position target at the start point and its first depth until the vehicle is
     still there (json: where the vehicle is, which the current moved while the EKF
     started, heading into the current, which a vehicle without lateral thrust needs to
     hold its place; still is then slower than 0.15 m/s at the depth, and the mission
     starts where it is);
   - `drift`, as a vehicle is launched at sea: left disarmed at the surface in the mode it
     booted in, drifting with the current (vectored: SIM_WIND_* moves the water its drag is
     against; json: the physics' current, no thrust from neutral PWM), until the EKF has a
     position GUIDED and AUTO would accept (EKF_STATUS_REPORT: an absolute horizontal
     position, not the constant-position mode; about 40 s), without arming or asking for a
     mode; the mission starts where the vehicle then is, from the surface (start depth 0;
     the lawnmower 2 m deep);
4. the mission uploaded about the EKF origin (NAV_WAYPOINT, GLOBAL_RELATIVE_ALT_INT, the
   altitude is minus the depth), moved to start where step 3 left the vehicle;
5. `auto`: the ground station arms (drift: for the first time) and switches to AUTO, and
   the run ends at MISSION_ITEM_REACHED of the last item; `companion`: `selos-companion run
   --connect tcp:127.0.0.1:5762 --engage` (with `--config`) engages from GUIDED (it runs
   from step 3 on, as on a vehicle whose companion starts at boot, and sees the drift or
   the hold; drift: it asks for GUIDED and arming itself once the mission is there), and
   the run ends when it says "mission complete"; either way a run that cannot finish ends
   at its budget of vehicle time from the upload (`--budget`, `sitl_fly`);
6. LOCAL_POSITION_NED at 10 Hz on the ground station's link throughout.

Metrics (`sitl_missions.track_metrics`), over engagement to completion, the same for every
run: horizontal distance to the polyline (the engagement point, then the waypoints): RMS and
max over the whole run, the max over the first 15 s, and RMS and max over the mission's own
legs, from when waypoint 1 is reached on. Reached is one geometric test for both: the first
sample within waypoint 1's circle of acceptance (the mission's, else 2 m, ArduSub's
WPNAV_RADIUS default), since AUTO's MISSION_ITEM_REACHED (WPNAV_RADIUS) and the companion's
"waypoint 2/M" (its own R_k, 0.8 m by default) answer with different circles; both are in
the run's notes beside it. Depth error against the depth interpolated along each leg from
the start depth at the engagement point (0 m for `drift`) to the waypoints' depths (what
ArduSub's AUTO flies, and the companion's depth profile); mission time on the vehicle clock
(`time_boot_ms`). Vectored: over the EKF's 10 Hz LOCAL_POSITION_NED; json: over the
physics' 50 Hz ground truth (`physics.mcap`). A json companion run's folder is also what
`selos-companion report companion.mcap physics.mcap` measures (`report/`).

`table` runs a comparison matrix (AUTO and companion variants, currents) and prints it as
Markdown; `campaign GRID.yaml --out DIR` a grid of runs, one CSV row each, resumable, on a
pool or Dask (`sim_bridge.lab.sitl_campaign`, docs/CAMPAIGNS.md).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np

from sim_bridge.lab.sitl_fly import Flight, fly_auto, fly_companion, start_companion
from sim_bridge.lab.sitl_gcs import GroundStation, LineReader, SitlError, stop_process
from sim_bridge.lab.sitl_json import (
    GIRONA500_PARM,
    HOME_LAT_DEG,
    HOME_LON_DEG,
    scenario_text,
    start_physics,
    truth_samples,
)
from sim_bridge.lab.sitl_missions import (
    MISSIONS,
    SitlMission,
    mission_items,
    start_mission,
    track_metrics,
)
from sim_bridge.lab.sitl_start import STARTS, drift_start, hold_start, progress, set_up

ENV_SITL: Final = "SELOS_ARDUSUB_SITL"
_ENV_IN_NETNS: Final = "SELOS_SITL_IN_NETNS"
MODELS: Final = ("vectored", "json")
MODULE: Final = "sim_bridge.lab.sitl_ardusub"
#: The autopilot's STATUSTEXTs a run reports as warnings (EKF and failsafe trouble).
WARNING_WORDS: Final = ("failsafe", "variance", "EKF3 lane switch", "yaw reset", "Bad", "error")
#: Where the current comes from by default: the west, across the northward first leg [deg].
CURRENT_FROM_DEG: Final = 270.0


@dataclass(frozen=True, slots=True)
class RunSpec:
    sitl: str
    mode: str  # auto | companion
    current_m_s: float
    mission: str = "lawnmower"
    config: str | None = None  # companion YAML
    label: str = ""
    speedup: float = 1.0
    current_from_deg: float = CURRENT_FROM_DEG
    defaults: str | None = None
    model: str = "vectored"  # vectored | json
    water_speed: bool = False  # json: the physics sends the speed through the water
    #: ArduPilot parameters set over MAVLink after the parameter files (tuning experiments)
    params: tuple[tuple[str, float], ...] = ()
    start: str = "hold"  # hold | drift (sitl_start)
    #: vehicle seconds from the upload before a run that cannot finish ends (None: 3 x the
    #: mission's length at 1 m/s, plus 60 s)
    budget_s: float | None = None


@dataclass(slots=True)
class RunResult:
    label: str
    mode: str
    mission: str
    current_m_s: float
    completed: bool
    metrics: dict[str, float] | None
    notes: list[str] = field(default_factory=list)
    current_from_deg: float = CURRENT_FROM_DEG
    model: str = "vectored"
    start: str = "hold"


def default_params_file(sitl: str) -> Path:
    """ArduPilot's sub.parm beside a `build/sitl/bin/ardusub` binary."""
    root = Path(sitl).resolve().parents[3]
    return root / "Tools" / "autotest" / "default_params" / "sub.parm"


def sitl_command(spec: RunSpec) -> list[str]:
    """The ardusub command line of a run (`--defaults`: sub.parm, and the Girona 500's for
    json)."""
    defaults = spec.defaults or str(default_params_file(spec.sitl))
    if spec.model == "json":
        defaults += f",{GIRONA500_PARM}"
        model = "JSON:127.0.0.1"
    else:
        model = "vectored"
    home = f"{HOME_LAT_DEG},{HOME_LON_DEG},0,0"
    return [
        spec.sitl, "--model", model, "--speedup", f"{spec.speedup:g}", "--defaults", defaults,
        "--sim-address=127.0.0.1", "-I0", "--home", home, "-w",
    ]  # fmt: skip


def run_once(spec: RunSpec, out_dir: Path) -> RunResult:
    """One run in the current network namespace (module docstring)."""
    mission = start_mission(spec.mission, spec.start)
    out_dir.mkdir(parents=True, exist_ok=True)
    json_model = spec.model == "json"
    physics: subprocess.Popen[bytes] | None = None
    if json_model:
        scenario = out_dir / "scenario.yaml"
        scenario.write_text(
            scenario_text(
                mission,
                current_m_s=spec.current_m_s,
                current_from_deg=spec.current_from_deg,
                noise_seed=None,
            )
        )
        physics = start_physics(scenario, out_dir, water_speed=spec.water_speed)
    with (out_dir / "sitl.log").open("w") as sitl_log:
        sitl = subprocess.Popen(
            sitl_command(spec), cwd=out_dir, stdout=sitl_log, stderr=subprocess.STDOUT
        )
    gcs: GroundStation | None = None
    early: tuple[subprocess.Popen[str], LineReader] | None = None
    try:
        gcs = GroundStation(speedup=spec.speedup)
        progress(out_dir, "connected")
        gcs.pump(1.0)
        if spec.mode == "companion":  # on board from boot: it sees the drift or the hold
            early = start_companion(spec, out_dir)
        if spec.start == "drift":
            start_ne = drift_start(gcs, spec, out_dir)
        else:
            set_up(gcs, spec, out_dir)
            start_ne = hold_start(gcs, spec, mission)
            progress(out_dir, f"still at {start_ne[0]:.2f}, {start_ne[1]:.2f} at {gcs.t_s:.1f} s")
        mission = mission.moved(*start_ne)
        assert gcs.origin is not None
        gcs.upload(mission_items(mission, gcs.origin))
        progress(out_dir, "mission uploaded")
        budget_s = spec.budget_s or 3.0 * _nominal_time_s(mission, start_ne) + 60.0
        flight = Flight(gcs, budget_s, spec.speedup)
        if spec.mode == "auto":
            t_start, t_end, completed, said_wp1 = fly_auto(gcs, mission, flight)
        else:
            t_start, t_end, completed, said_wp1 = fly_companion(
                gcs, spec, out_dir, flight, early
            )
            early = None
        progress(out_dir, f"{'completed' if completed else 'NOT completed'} at {t_end:.1f} s")
        gcs.pump(1.0)
        origin = gcs.origin
        samples = gcs.samples
        warnings = [f"autopilot: {m}" for t, m in gcs.texts if t <= t_end and _is_warning(m)]
    finally:
        if early is not None:  # the run failed before the companion flew
            stop_process(early[0])
            early[1].join(10.0)
        if gcs is not None:
            gcs.close()
        # ArduSub waiting for its physics ignores SIGTERM: SIGKILL (our own child, by PID)
        stop_process(sitl, signal.SIGKILL if json_model else signal.SIGTERM)
        if physics is not None:
            stop_process(physics)
    result = _result(spec, out_dir, mission, samples, origin, (t_start, t_end, completed))
    result.notes.extend(warnings)
    if result.metrics is not None:
        said = "never" if said_wp1 is None else f"{said_wp1:.1f} s"
        result.notes.append(
            f"waypoint 1 within its circle (legs' metrics) at {result.metrics['t_wp1_s']:.1f} s,"
            f" by {spec.mode}'s own acceptance at {said}"
        )
    return result


def _is_warning(text: str) -> bool:
    """An EKF or failsafe STATUSTEXT (`WARNING_WORDS`; the companion's own, prefixed
    `selos:`, are not the autopilot's)."""
    return "selos:" not in text and any(w.lower() in text.lower() for w in WARNING_WORDS)


def _result(
    spec: RunSpec,
    out_dir: Path,
    mission: SitlMission,
    ekf_samples: list[tuple[float, float, float, float]],
    origin: tuple[float, float],
    flight: tuple[float, float, bool],
) -> RunResult:
    """The run's metrics (ground truth with json), its samples and, for a json companion
    run, `report`'s metrics of the run folder."""
    t_start, t_end, completed = flight
    notes: list[str] = []
    samples = ekf_samples
    if spec.model == "json":
        samples = truth_samples(out_dir / "physics.mcap", origin)
        ekf = track_metrics(ekf_samples, mission, t_start_s=t_start, t_end_s=t_end)
        notes.append(
            f"EKF's view: RMS {ekf.horizontal_rms_m:.3f} m, max {ekf.horizontal_max_m:.3f} m"
        )
    metrics: dict[str, Any] = asdict(
        track_metrics(samples, mission, t_start_s=t_start, t_end_s=t_end)
    )
    if not completed:
        notes.append("did not complete within the time budget")
    if spec.model == "json" and spec.mode == "companion":
        from companion.logs.report import make_report

        report = make_report(
            [out_dir / "companion.mcap", out_dir / "physics.mcap"],
            out_dir / "report",
            figures=False,
        )
        if report.metrics is not None:
            metrics["report_xte_rms_m"] = report.metrics["xte_rms_m"]
            metrics["report_xte_max_m"] = report.metrics["xte_max_m"]
        else:
            notes.append(f"report: {report.problem}")
    with (out_dir / "samples.json").open("w") as f:
        body: dict[str, Any] = {"t_start_s": t_start, "t_end_s": t_end, "samples": samples}
        if samples is not ekf_samples:
            body["ekf_samples"] = ekf_samples
        json.dump(body, f)
    return RunResult(
        spec.label or spec.mode,
        spec.mode,
        spec.mission,
        spec.current_m_s,
        completed,
        metrics,
        notes,
        spec.current_from_deg,
        spec.model,
        spec.start,
    )


def _nominal_time_s(mission: SitlMission, start_ne: tuple[float, float]) -> float:
    pts = np.asarray([start_ne, *mission.waypoints_ne_m])
    return float(np.hypot(*np.diff(pts, axis=0).T).sum())  # at 1 m/s


# --- command line -----------------------------------------------------------------------------

#: The companion configurations of the comparison (None: the defaults).
COMPANION_VARIANTS: Final[dict[str, dict[str, Any] | None]] = {
    "companion default": None,
    "companion course, no sideslip": {
        "guidance": {"velocity_setpoint": "course", "sideslip": False}
    },
    "companion path": {"guidance": {"velocity_setpoint": "path"}},
    "companion ilos": {"guidance": {"law": "ilos"}},
    "companion, crab_source: measured": {"guidance": {"crab_source": "measured"}},
    "companion, no sideslip": {"guidance": {"sideslip": False}},
}
#: The runs of a `table` without `--variants`, by model.
DEFAULT_VARIANTS: Final = {
    "vectored": ("auto", "companion default", "companion course, no sideslip", "companion path"),
    "json": (
        "auto",
        "companion default",
        "companion ilos",
        "companion, crab_source: measured",
        "companion, no sideslip",
    ),
}


def companion_config(name: str) -> dict[str, Any] | None:
    """The companion's YAML body of a variant, the same at any speed-up (the companion steps
    on the vehicle's clock, docs/MODEL.md §12). The setpoint mode is the companion's own
    choice from FRAME_CONFIG on every model (`velocity_setpoint: auto`: `surge` on the
    Girona 500's SimpleROV-3, `path` on the vectored frame), unless the variant names one.
    The yaw-sized keys are its own too, from ArduSub's ATC_RATE_Y_MAX and ATC_ACCEL_Y_MAX
    and the vehicle's turns (`auto`, docs/MODEL.md §13.8): no model gets a vehicle file."""
    variant = COMPANION_VARIANTS[name] or {}
    body: dict[str, Any] = {}
    for key, value in variant.items():
        body[key] = {**body.get(key, {}), **value}
    return body or None


def in_own_netns() -> bool:
    """Whether this process runs in the namespace `in_netns` made."""
    return os.environ.get(_ENV_IN_NETNS) == "1"


def in_netns(module: str, argv: Sequence[str], *, quiet: bool = False) -> int:
    """Run `module` again with `argv` in a new network namespace with loopback up (`quiet`:
    its stdout discarded)."""
    if in_own_netns():
        raise SitlError("already in a network namespace")
    if shutil.which("unshare") is None:
        raise SitlError("unshare not found (util-linux)")
    env = dict(os.environ, **{_ENV_IN_NETNS: "1"})
    cmd = [
        "unshare",
        "-n",
        "sh",
        "-c",
        'ip link set lo up && exec "$0" "$@"',
        sys.executable,
        "-m",
        module,
        *argv,
    ]
    out = subprocess.DEVNULL if quiet else None
    return subprocess.run(cmd, env=env, stdout=out, check=False).returncode


def run_isolated(spec: RunSpec, out_dir: Path, *, quiet: bool = False) -> RunResult:
    """`run_once` in its own network namespace (so that runs can overlap); the result is
    read back from the run's `result.json` (`quiet`: not printed as well)."""
    argv = [
        "run", "--sitl", spec.sitl, "--mode", spec.mode, "--current", f"{spec.current_m_s:g}",
        "--current-from", f"{spec.current_from_deg:g}", "--mission", spec.mission,
        "--speedup", f"{spec.speedup:g}", "--label", spec.label or spec.mode,
        "--model", spec.model, "--start", spec.start, "--out", str(out_dir),
    ]  # fmt: skip
    if spec.config:
        argv += ["--config", spec.config]
    if spec.defaults:
        argv += ["--defaults", spec.defaults]
    if spec.water_speed:
        argv.append("--water-speed")
    if spec.budget_s is not None:
        argv += ["--budget", f"{spec.budget_s!r}"]
    for name, value in spec.params:
        argv += ["--param", f"{name}={value!r}"]
    rc = in_netns(MODULE, argv, quiet=True) if quiet else in_netns(MODULE, argv)
    result_file = out_dir / "result.json"
    if not result_file.exists():
        return RunResult(
            spec.label, spec.mode, spec.mission, spec.current_m_s, False, None, [f"exit {rc}"],
            spec.current_from_deg, spec.model, spec.start,
        )  # fmt: skip
    data = json.loads(result_file.read_text())
    return RunResult(**data)


def parse_currents(text: str) -> list[tuple[float, float]]:
    """`0,0.5,1.0,0.5@180`: speeds (m/s), each from the west unless `@FROM_DEG` says where
    it comes from."""
    out = []
    for token in text.split(","):
        speed, _, origin = token.strip().partition("@")
        out.append((float(speed), float(origin) if origin else CURRENT_FROM_DEG))
    return out


def parse_param(text: str) -> tuple[str, float]:
    """`NAME=VALUE`, an ArduPilot parameter (argparse type: a bad one is a usage error)."""
    name, sep, value = text.partition("=")
    name = name.strip().upper()
    if not sep or not name or len(name) > 16 or not name.replace("_", "").isalnum():
        raise argparse.ArgumentTypeError(f"{text!r}: want NAME=VALUE (NAME up to 16 characters)")
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: {value!r} is not a number") from None
    if not math.isfinite(number):
        raise argparse.ArgumentTypeError(f"{text!r}: {value!r} is not finite")
    return name, number


def variant_specs(
    sitl: str,
    out: Path,
    *,
    currents: Sequence[float | tuple[float, float]],
    mission: str = "lawnmower",
    speedup: float = 1.0,
    variants: Sequence[str] | None = None,
    model: str = "vectored",
    water_speed: bool = False,
    params: tuple[tuple[str, float], ...] = (),
    start: str = "hold",
) -> list[tuple[RunSpec, Path]]:
    """The comparison runs: AUTO and each companion variant at each current (a speed from
    the west, or (speed, where from in deg)), each started `start` (named in the run's
    folder unless `hold`)."""
    out.mkdir(parents=True, exist_ok=True)
    names = list(variants) if variants is not None else list(DEFAULT_VARIANTS[model])
    specs = []
    for current in currents:
        speed, origin = current if isinstance(current, tuple) else (current, CURRENT_FROM_DEG)
        for name in names:
            config = None
            if name != "auto":
                body = companion_config(name)
                if body is not None:
                    slug = name.replace(" ", "_").replace(",", "").replace(":", "")
                    cfg = out / f"{slug}.yaml"
                    cfg.write_text(json.dumps(body) + "\n")  # JSON is YAML
                    config = str(cfg)
            at = "" if origin == CURRENT_FROM_DEG else f"_from{origin:g}"
            how = "" if start == "hold" else f"_{start}"
            slug = f"{mission}{how}_{speed:g}{at}_{name}".replace(" ", "_").replace(",", "")
            specs.append(
                (
                    RunSpec(
                        sitl=sitl,
                        mode="auto" if name == "auto" else "companion",
                        current_m_s=speed,
                        mission=mission,
                        config=config,
                        label=name,
                        speedup=speedup,
                        current_from_deg=origin,
                        model=model,
                        water_speed=water_speed,
                        params=params,
                        start=start,
                    ),
                    out / slug.replace(":", ""),
                )
            )
    return specs


def run_many(specs: Sequence[tuple[RunSpec, Path]], jobs: int) -> list[RunResult]:
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        return list(pool.map(lambda sp: run_isolated(*sp), specs))


def _current_label(r: RunResult) -> str:
    if r.current_m_s == 0 or r.current_from_deg == CURRENT_FROM_DEG:
        return f"{r.current_m_s:g}"
    return f"{r.current_m_s:g} from {r.current_from_deg:g}"


#: The table's metric columns: (heading, `metrics` key, format).
TABLE_COLUMNS: Final = (
    ("first 15 s max (m)", "first_seconds_max_m", ".3f"),
    ("legs RMS (m)", "legs_rms_m", ".3f"),
    ("legs max (m)", "legs_max_m", ".3f"),
    ("whole RMS (m)", "horizontal_rms_m", ".3f"),
    ("whole max (m)", "horizontal_max_m", ".3f"),
    ("depth RMS (m)", "depth_rms_m", ".3f"),
    ("mission time (s)", "mission_time_s", ".1f"),
)


def _cell(metrics: dict[str, float], key: str, spec: str) -> str:
    value = metrics.get(key)
    return "-" if value is None or not math.isfinite(value) else format(value, spec)


def markdown_table(results: Sequence[RunResult]) -> str:
    """One row per run: the first 15 s's max, the mission's own legs (from waypoint 1), the
    whole run (`sitl_missions.track_metrics`); `-` where a run has no such value (waypoint 1
    never reached, or a result from before the metric)."""
    heads = ["current (m/s)", "who", "completed", *(h for h, _, _ in TABLE_COLUMNS)]
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for r in results:
        who = r.label if r.start == "hold" else f"{r.label}, {r.start}"
        m = r.metrics
        if m is None:
            cells = ["no run", *[""] * len(TABLE_COLUMNS)]
        else:
            done = "yes" if r.completed else "NO"
            cells = [done, *(_cell(m, key, spec) for _, key, spec in TABLE_COLUMNS)]
        lines.append("| " + " | ".join([_current_label(r), who, *cells]) + " |")
    return "\n".join(lines)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m sim_bridge.lab.sitl_ardusub", description=__doc__
    )
    sub = parser.add_subparsers(dest="command", required=True)
    one = sub.add_parser("run", help="one run (in a new network namespace)")
    one.add_argument("--mode", choices=("auto", "companion"), required=True)
    one.add_argument("--config", default=None, help="the companion's YAML")
    one.add_argument("--current", type=float, default=0.5, help="m/s")
    one.add_argument("--current-from", type=float, default=CURRENT_FROM_DEG, help="deg")
    one.add_argument("--mission", choices=sorted(MISSIONS), default="lawnmower")
    one.add_argument("--defaults", default=None, help="ArduPilot parameter file")
    one.add_argument("--label", default="")
    one.add_argument("--out", required=True)
    one.add_argument("--budget", type=float, default=None, help="vehicle s (sitl_fly)")
    table = sub.add_parser("table", help="the comparison matrix")
    table.add_argument("--out", required=True)
    table.add_argument(
        "--currents", default="0,0.5,1.0", help="m/s from the west, or SPEED@FROM_DEG"
    )
    table.add_argument("--mission", choices=sorted(MISSIONS), default="lawnmower")
    table.add_argument("--variants", default=None, help="comma-separated (default: all)")
    table.add_argument("--jobs", type=int, default=2)
    for p in (one, table):
        p.add_argument("--sitl", default=os.environ.get(ENV_SITL))
        p.add_argument("--speedup", type=float, default=1.0)
        p.add_argument("--model", choices=MODELS, default="vectored")
        p.add_argument(
            "--start",
            choices=STARTS,
            default="hold",
            help="hold: still at depth in GUIDED, armed; drift: disarmed at the surface",
        )
        p.add_argument(
            "--water-speed",
            action="store_true",
            help="json: the physics sends the speed through the water as ArduPilot's airspeed",
        )
        p.add_argument(
            "--param",
            action="append",
            default=[],
            type=parse_param,
            metavar="NAME=VALUE",
            help="an ArduPilot parameter set after the parameter files (repeatable)",
        )
    from sim_bridge.lab import sitl_campaign  # it imports this module

    sitl_campaign.add_parser(sub, sitl_default=os.environ.get(ENV_SITL))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command == "campaign":
        from sim_bridge.lab import sitl_campaign

        return sitl_campaign.main(args)
    if not args.sitl or not Path(args.sitl).is_file():
        parser.error(f"--sitl (or {ENV_SITL}) must name the ardusub binary, got {args.sitl!r}")
    if args.command == "run":
        out = Path(args.out).resolve()
        if not in_own_netns():
            return in_netns(MODULE, sys.argv[1:] if argv is None else list(argv))
        spec = RunSpec(
            sitl=str(Path(args.sitl).resolve()),
            mode=args.mode,
            current_m_s=args.current,
            mission=args.mission,
            config=str(Path(args.config).resolve()) if args.config else None,
            label=args.label or args.mode,
            speedup=args.speedup,
            current_from_deg=args.current_from,
            defaults=args.defaults,
            model=args.model,
            water_speed=args.water_speed,
            params=tuple(args.param),
            start=args.start,
            budget_s=args.budget,
        )
        try:
            result = run_once(spec, out)
        except SitlError as exc:
            print(f"sitl_ardusub: {exc}", file=sys.stderr)
            return 1
        (out / "result.json").write_text(json.dumps(asdict(result), indent=1) + "\n")
        print(json.dumps(asdict(result)))
        return 0
    variants = args.variants.split(",") if args.variants else None
    specs = variant_specs(
        str(Path(args.sitl).resolve()),
        Path(args.out).resolve(),
        currents=parse_currents(args.currents),
        mission=args.mission,
        speedup=args.speedup,
        variants=variants,
        model=args.model,
        water_speed=args.water_speed,
        params=tuple(args.param),
        start=args.start,
    )
    results = run_many(specs, args.jobs)
    print(markdown_table(results))
    return 0 if all(r.metrics is not None for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
