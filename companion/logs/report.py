"""`selos-companion report`: figures and metrics from one or more MCAP logs.

Works on offline (`selos-bridge simulate --log`), bridge (`serve --log`) and companion
(`run --log`) logs, and on a bridge log together with the companion's log of the same run:
the logs are merged by topic, and their times are the vehicle's clock in all three.
The metrics are `companion.logs.metrics.metrics_from_messages`, the function `simulate --json`
uses, so every kind of run is measured alike.

| source | used for |
|---|---|
| `/guidance/state` (companion or offline) | completion, mission time, cross-track, commands |
| `/mission/path` | the polyline measured against (see below) |
| `/sim/state` (bridge or offline) | ground-truth track, speeds, inputs, energy, saturation |
| `/vehicle/nav`, else `/vehicle/pose` | the track when there is no ground truth |
| `/run/info` | law, sideslip, input limits |

Several routes in one log (a resume after a pilot takeover re-plans the current leg, a new
mission starts over): the metrics are those of the last mission, measured against the route
planned when it was first engaged.

A file that ends before its header (`HeaderlessLogError`: empty, the last file of a rotated
log whose writer was killed as it created it) holds nothing: it is skipped, and the report
says so in one line (`Report.skipped`); given nothing else, it is the error it was.

Figures (PNG, matplotlib): `track.png` (track against path), `cross_track.png`,
`heading.png` (heading against heading and course commands), `speeds.png` (ground speed,
surge and sway against the surge command), `depth.png` (depth against the depth command:
only for a mission with depths), `inputs.png` (tau_X, tau_N: only with
`/sim/state`), `current.png` (the current estimate's speed and direction against the
simulator's current when there is one, the legs the current made infeasible shaded and
the `/guidance/event`s marked: only when `/guidance/state` carries the estimate),
`progress.png` (distance and time to go against time, and the time it actually took
from each moment once the mission completed, with the spans shaded where a remaining leg
could not be made good: only for a companion log, whose `/guidance/state` carries the
progress, docs/MAVLINK.md "Mission progress"). `metrics.json` holds the metrics.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from companion.errors import HeaderlessLogError
from companion.logs.metrics import distances_to_polyline, metrics_from_messages
from companion.logs.reader import ENDS_BEFORE_HEADER, LoggedRun, read_log

JsonDict = dict[str, Any]


@dataclass(slots=True)
class RunData:
    """The messages of a run, merged from its logs."""

    info: JsonDict = field(default_factory=dict)
    paths: list[tuple[float, list[list[float]]]] = field(default_factory=list)
    guidance: list[JsonDict] = field(default_factory=list)
    sim_states: list[JsonDict] = field(default_factory=list)
    nav: list[JsonDict] = field(default_factory=list)
    positions: list[tuple[float, float, float]] = field(default_factory=list)
    sources: list[str] = field(default_factory=list)
    events: list[JsonDict] = field(default_factory=list)  # /guidance/event
    skipped: list[str] = field(default_factory=list)  # one line per file left out


@dataclass(frozen=True, slots=True)
class Report:
    metrics: JsonDict | None
    problem: str | None
    figures: tuple[Path, ...]
    metrics_path: Path | None
    segments: int
    skipped: tuple[str, ...] = ()  # one line per file left out (module docstring)


def _messages(run: LoggedRun, topic: str) -> list[tuple[int, JsonDict]]:
    return run.topic(topic)


def load_runs(paths: Sequence[str | Path]) -> RunData:
    """Read and merge logs (LogError for a file that is not a selos MCAP log); a file that
    ends before its header is skipped (`RunData.skipped`), unless no file is left."""
    logs: list[LoggedRun] = []
    skipped: list[str] = []
    headerless: HeaderlessLogError | None = None
    for p in paths:
        try:
            logs.append(read_log(p))
        except HeaderlessLogError as exc:
            headerless = headerless or exc
            skipped.append(
                f"skipped {p}: {ENDS_BEFORE_HEADER} (its writer stopped as it created it)"
            )
    if not logs and headerless is not None:
        raise headerless
    # The log with the guidance decides the path; the first with ground truth the track.
    logs.sort(key=lambda r: 0 if r.topic("/guidance/state") else 1)
    data = RunData(sources=[r.path for r in logs], skipped=skipped)
    for run in logs:
        for _, info in _messages(run, "/run/info"):
            for key, value in info.items():
                if data.info.get(key) is None and value is not None:
                    data.info[key] = value
    for run in logs:
        if run.topic("/guidance/state"):
            data.guidance = [m for _, m in run.topic("/guidance/state")]
            data.paths = [(t / 1e9, m["waypoints_ned_m"]) for t, m in run.topic("/mission/path")]
            data.nav = [m for _, m in run.topic("/vehicle/nav")]
            data.events = [m for _, m in run.topic("/guidance/event")]
            data.positions = [(m["t_s"], m["north_m"], m["east_m"]) for m in data.nav] or [
                _pose_ned(m) for _, m in run.topic("/vehicle/pose")
            ]
            break
    if not data.paths:
        for run in logs:
            if run.topic("/mission/path"):
                data.paths = [
                    (t / 1e9, m["waypoints_ned_m"]) for t, m in run.topic("/mission/path")
                ]
                break
    for run in logs:
        if run.topic("/sim/state"):
            data.sim_states = [m for _, m in run.topic("/sim/state")]
            break
    if not data.positions and not data.sim_states:
        for run in logs:
            if run.topic("/vehicle/pose"):
                data.positions = [_pose_ned(m) for _, m in run.topic("/vehicle/pose")]
                break
    return data


def _pose_ned(m: JsonDict) -> tuple[float, float, float]:
    """(t_s, north_m, east_m) of a `foxglove.PoseInFrame` (ENU: x east, y north)."""
    ts = m["timestamp"]
    pos = m["pose"]["position"]
    return (ts["sec"] + 1e-9 * ts["nsec"], float(pos["y"]), float(pos["x"]))


def _is_resume(first: list[list[float]], later: list[list[float]]) -> bool:
    """A route re-planned from the vehicle onto the rest of the same mission."""
    rest = [tuple(p) for p in later[1:]]
    whole = [tuple(p) for p in first]
    return bool(rest) and len(rest) <= len(whole) and whole[len(whole) - len(rest) :] == rest


def last_mission(data: RunData) -> tuple[float, list[list[float]] | None, int]:
    """(start time, path, number of missions) of the last mission engaged."""
    if not data.paths:
        return -math.inf, None, 0
    segments: list[tuple[float, list[list[float]]]] = []
    for t, path in data.paths:
        if segments and _is_resume(segments[-1][1], path):
            continue
        segments.append((t, path))
    t0, path = segments[-1]
    return (t0 if len(segments) > 1 else -math.inf), path, len(segments)


def compute(data: RunData) -> tuple[JsonDict | None, str | None, int]:
    """(metrics, why there are none, number of missions in the log)."""
    t0, path, segments = last_mission(data)
    if path is None:
        return None, "the log has no /mission/path", segments
    guidance = [g for g in data.guidance if g["t_s"] >= t0 - 1e-9]
    if not guidance:
        return None, "the log has no /guidance/state (give the companion's log too)", segments
    try:
        metrics = metrics_from_messages(
            data.info, path, guidance, sim_states=data.sim_states, positions=data.positions
        )
    except ValueError as exc:
        return None, str(exc), segments
    return metrics, None, segments


def make_report(logs: Sequence[str | Path], out_dir: str | Path, *, figures: bool = True) -> Report:
    """Write `metrics.json` and the figures for `logs` into `out_dir`."""
    data = load_runs(logs)
    metrics, problem, segments = compute(data)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    metrics_path = None
    if metrics is not None:
        metrics_path = out / "metrics.json"
        metrics_path.write_text(json.dumps(metrics, indent=2, allow_nan=False) + "\n")
    written: tuple[Path, ...] = ()
    if figures:
        written = tuple(write_figures(data, out))
    return Report(metrics, problem, written, metrics_path, segments, tuple(data.skipped))


# --- figures ----------------------------------------------------------------------------------


def _column(msgs: Sequence[JsonDict], key: str) -> np.ndarray:
    return np.asarray([math.nan if m.get(key) is None else m[key] for m in msgs], dtype=float)


def _track(data: RunData) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    if data.sim_states:
        s = data.sim_states
        return _column(s, "t_s"), _column(s, "north_m"), _column(s, "east_m"), "ground truth"
    arr = np.asarray(data.positions, dtype=float).reshape(-1, 3)
    return arr[:, 0], arr[:, 1], arr[:, 2], "reported"


@dataclass(frozen=True, slots=True)
class _Series:
    """What several figures share: the last mission, the track and the guidance's times."""

    t0: float  # the last mission's start (-inf: the log's only mission)
    path: list[list[float]] | None
    t: np.ndarray
    north: np.ndarray
    east: np.ndarray
    label: str  # where the track comes from
    tg: np.ndarray  # /guidance/state times


def write_figures(data: RunData, out: Path) -> list[Path]:
    """The PNGs of the module docstring that the data allow, in its order."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t0, path, _ = last_mission(data)
    t, north, east, label = _track(data)
    series = _Series(t0, path, t, north, east, label, _column(data.guidance, "t_s"))
    written: list[Path] = []
    for name, figure in (
        ("track.png", _track_figure),
        ("cross_track.png", _cross_track_figure),
        ("heading.png", _heading_figure),
        ("speeds.png", _speeds_figure),
        ("current.png", _current_figure),
        ("depth.png", _depth_figure),
        ("inputs.png", _inputs_figure),
        ("progress.png", _progress_figure),
    ):
        fig = figure(plt, data, series)
        if fig is None:
            continue
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        written.append(out / name)
    return written


def _track_figure(plt: Any, data: RunData, s: _Series) -> Any:
    """The track against the path, the other routes dotted (None without either)."""
    if not len(s.t) and s.path is None:
        return None
    fig, ax = plt.subplots(figsize=(6.5, 6.0))
    if s.path is not None:
        p = np.asarray(s.path, dtype=float)
        ax.plot(p[:, 1], p[:, 0], "k--", lw=1.0, label="path")
        ax.plot(p[1:, 1], p[1:, 0], "ko", ms=5)
        ax.plot(p[0, 1], p[0, 0], "ks", ms=6, label="engagement")
    for _, other in data.paths[1:]:
        q = np.asarray(other, dtype=float)
        ax.plot(q[:, 1], q[:, 0], ":", color="0.6", lw=0.8)
    if len(s.t):
        ax.plot(s.east, s.north, "C0", lw=1.3, label=f"track ({s.label})")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title("Track against path")
    return fig


def _cross_track_figure(plt: Any, data: RunData, s: _Series) -> Any:
    """The guidance's cross-track error and the track's distance to the path."""
    g = data.guidance
    if not len(g) and (s.path is None or not len(s.t)):
        return None
    fig, ax = plt.subplots(figsize=(8, 3.5))
    tg = s.tg
    if len(g):
        ax.plot(tg, _column(g, "cross_track_m"), "C0", lw=1.0, label="cross-track y_e (guidance)")
    if s.path is not None and len(s.t):
        # from engagement to the last guidance sample: the metrics' window, roughly
        first = max(s.t0, float(tg[0])) if len(g) else s.t0
        keep = (s.t >= first) & (s.t <= (float(tg[-1]) if len(g) else math.inf))
        d = distances_to_polyline(s.north[keep], s.east[keep], s.path)
        ax.plot(s.t[keep], d, "C1", lw=1.0, label=f"distance to path ({s.label})")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("[m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title("Cross-track error")
    return fig


def _heading_figure(plt: Any, data: RunData, s: _Series) -> Any:
    """The heading against the heading and course commands."""
    g = data.guidance
    yaw_t, yaw = _yaw(data)
    if not len(g) and not len(yaw_t):
        return None
    fig, ax = plt.subplots(figsize=(8, 3.5))
    if len(yaw_t):
        ax.plot(yaw_t, np.degrees(np.unwrap(yaw)), "C0", lw=1.0, label="heading psi")
    if len(g):
        heading_cmd = np.degrees(np.unwrap(_column(g, "heading_cmd_rad")))
        ax.plot(s.tg, heading_cmd, "C1", lw=1.0, label="heading command")
        course_cmd = np.degrees(np.unwrap(_column(g, "course_cmd_rad")))
        ax.plot(s.tg, course_cmd, "C2--", lw=0.8, label="course command chi_d")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("[deg]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title("Heading against command")
    return fig


def _speeds_figure(plt: Any, data: RunData, s: _Series) -> Any:
    """Ground speed, surge and sway against the surge command."""
    g = data.guidance
    sp_t, ground, surge, sway = _speeds(data)
    if not len(sp_t) and not len(g):
        return None
    fig, ax = plt.subplots(figsize=(8, 3.5))
    if len(sp_t):
        ax.plot(sp_t, ground, "C0", lw=1.0, label="ground speed U")
        ax.plot(sp_t, surge, "C1", lw=1.0, label="surge u (ground)")
        ax.plot(sp_t, sway, "C2", lw=1.0, label="sway v (ground)")
    if len(g):
        ax.plot(s.tg, _column(g, "surge_cmd_m_s"), "C3--", lw=1.0, label="surge command u_d")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("[m/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title("Speeds")
    return fig


def _depth_figure(plt: Any, data: RunData, s: _Series) -> Any:
    """The depth against the depth command (None for a mission without depths)."""
    g = data.guidance
    depth_cmd = _column(g, "depth_cmd_m") if len(g) else np.zeros(0)
    if not np.isfinite(depth_cmd).any():
        return None
    fig, ax = plt.subplots(figsize=(8, 3.5))
    if data.sim_states:
        down = _column(data.sim_states, "down_m")
        ax.plot(_column(data.sim_states, "t_s"), down, "C0", lw=1.0, label="depth (ground truth)")
    else:
        ax.plot(s.tg, _column(g, "depth_m"), "C0", lw=1.0, label="depth (measured)")
    ax.plot(s.tg, depth_cmd, "C1--", lw=1.0, label="depth command")
    ax.invert_yaxis()
    ax.set_xlabel("t [s]")
    ax.set_ylabel("depth [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title("Depth against command")
    return fig


def _inputs_figure(plt: Any, data: RunData, s: _Series) -> Any:
    """tau_X and tau_N (None without /sim/state)."""
    if not data.sim_states:
        return None
    states = data.sim_states
    ts = _column(states, "t_s")
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 4.5), sharex=True)
    ax1.plot(ts, _column(states, "tau_x_n"), "C0", lw=0.8)
    ax1.set_ylabel("tau_X [N]")
    ax2.plot(ts, _column(states, "tau_n_nm"), "C1", lw=0.8)
    ax2.set_ylabel("tau_N [N m]")
    ax2.set_xlabel("t [s]")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
    ax1.set_title("Inputs")
    return fig


def _current_figure(plt: Any, data: RunData, s: _Series) -> Any:
    """Estimated current (speed, direction towards) against the simulator's (docs/MODEL.md §9);
    None when `/guidance/state` carries no estimate."""
    g = data.guidance
    if not any(m.get("current_speed_m_s") is not None for m in g):
        return None
    tg = s.tg
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 4.5), sharex=True)
    valid = np.asarray([bool(m.get("current_valid")) for m in g])
    speed = np.where(valid, _column(g, "current_speed_m_s"), math.nan)
    direction = np.full(len(g), math.nan)
    if valid.any():  # continuous through north (0 / 360 deg)
        direction[valid] = np.degrees(np.unwrap(_column(g, "current_direction_rad")[valid]))
    ax1.plot(tg, speed, "C0", lw=1.0, label="estimate")
    ax2.plot(tg, direction, "C0", lw=1.0, label="estimate")
    if data.sim_states:
        states = data.sim_states
        ts = _column(states, "t_s")
        cn, ce = _column(states, "current_north_m_s"), _column(states, "current_east_m_s")
        ax1.plot(ts, np.hypot(cn, ce), "k--", lw=0.8, label="simulator")
        truth = np.degrees(np.unwrap(np.arctan2(ce, cn)))
        if valid.any():  # the same turn as the estimate's first valid value
            k = int(np.argmin(np.abs(ts - tg[valid][0])))
            truth += 360.0 * np.round((direction[valid][0] - truth[k]) / 360.0)
        ax2.plot(ts, truth, "k--", lw=0.8, label="simulator")
    infeasible = np.asarray([bool(m.get("leg_infeasible")) for m in g])
    for ax in (ax1, ax2):
        if infeasible.any():
            low, high = ax.get_ylim()
            ax.fill_between(
                tg, low, high, where=infeasible, color="C3", alpha=0.15, label="leg infeasible"
            )
            ax.set_ylim(low, high)
        for event in data.events:
            ax.axvline(event["t_s"], color="C3" if event["kind"] == "infeasible" else "C2", lw=0.8)
        ax.grid(True, alpha=0.3)
    ax1.set_ylabel("speed [m/s]")
    ax2.set_ylabel("towards [deg]")
    ax2.set_xlabel("t [s]")
    ax1.legend(loc="best", fontsize=8)
    ax1.set_title("Current: estimate")
    return fig


def _progress_figure(plt: Any, data: RunData, s: _Series) -> Any:
    """Distance and time to go against time; beside the ETA, the time the rest of the
    mission actually took (from the first finished sample), which the ETA predicts. None
    when `/guidance/state` carries no progress (an offline or bridge log)."""
    g = [m for m in data.guidance if m.get("dtg_mission_m") is not None]
    if not g:
        return None
    t = _column(g, "t_s")
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 4.5), sharex=True)
    ax1.plot(t, _column(g, "dtg_mission_m"), "C0", lw=1.0, label="to the end (DTG_MIS)")
    ax1.plot(t, _column(g, "dtg_leg_m"), "C1", lw=0.8, label="to the leg's end (DTG_LEG)")
    ax2.plot(t, _column(g, "eta_mission_s"), "C0", lw=1.0, label="ETA_MIS")
    ax2.plot(t, _column(g, "eta_leg_s"), "C1", lw=0.8, label="ETA_LEG")
    finished = [m["t_s"] for m in g if m.get("finished")]
    if finished:
        left = np.maximum(finished[0] - t, 0.0)
        ax2.plot(t, left, "k--", lw=0.8, label="time it took")
    blocked = np.asarray([_int_or(m.get("eta_blocked_leg"), -1) >= 0 for m in g])
    for ax in (ax1, ax2):
        if blocked.any():
            low, high = ax.get_ylim()
            shade = "a leg cannot be made good"
            ax.fill_between(t, low, high, where=blocked, color="C3", alpha=0.15, label=shade)
            ax.set_ylim(low, high)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    ax1.set_ylabel("distance to go [m]")
    ax2.set_ylabel("time to go [s]")
    ax2.set_xlabel("t [s]")
    ax1.set_title("Mission progress")
    return fig


def _int_or(value: Any, default: int) -> int:
    return default if value is None else int(value)


def _yaw(data: RunData) -> tuple[np.ndarray, np.ndarray]:
    if data.sim_states:
        return _column(data.sim_states, "t_s"), _column(data.sim_states, "yaw_rad")
    if data.nav:
        return _column(data.nav, "t_s"), _column(data.nav, "yaw_rad")
    return np.zeros(0), np.zeros(0)


def _speeds(data: RunData) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t, ground speed, ground surge, ground sway) from ground truth or the samples."""
    if data.sim_states:
        s = data.sim_states
        u, v = _column(s, "u_m_s"), _column(s, "v_m_s")
        return _column(s, "t_s"), np.hypot(u, v), u, v
    if data.nav:
        n = data.nav
        vn, ve, yaw = _column(n, "vel_north_m_s"), _column(n, "vel_east_m_s"), _column(n, "yaw_rad")
        u = vn * np.cos(yaw) + ve * np.sin(yaw)
        v = -vn * np.sin(yaw) + ve * np.cos(yaw)
        return _column(n, "t_s"), np.hypot(vn, ve), u, v
    empty = np.zeros(0)
    return empty, empty, empty, empty


def format_metrics(m: JsonDict) -> str:
    """Metrics as a few aligned lines (like `selos-bridge simulate`)."""

    def num(value: Any, fmt: str, unit: str) -> str:
        return "-" if value is None else f"{value:{fmt}}{unit}"

    sideslip = "on" if m.get("sideslip") else "off"
    sat = m.get("saturation_fraction")
    lines = [
        f"  law            {m.get('law')} (sideslip {sideslip})",
        f"  completed      {'yes' if m.get('completed') else 'no'}",
        f"  mission time   {num(m.get('mission_time_s'), '.2f', ' s')}",
        f"  xte rms / max  {num(m.get('xte_rms_m'), '.3f', ' m')}"
        f" / {num(m.get('xte_max_m'), '.3f', ' m')}",
        f"  energy         {num(m.get('energy_kj'), '.2f', ' kJ')}",
        *(
            [
                f"  depth rms/max  {num(m.get('depth_rms_m'), '.3f', ' m')}"
                f" / {num(m.get('depth_max_m'), '.3f', ' m')}"
            ]
            if m.get("depth_rms_m") is not None
            else []
        ),
        f"  saturation     {num(None if sat is None else 100 * sat, '.1f', ' % of the time')}",
    ]
    return "\n".join(lines)
