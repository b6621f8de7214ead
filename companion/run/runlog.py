"""The companion's MCAP record: its own topics, what it writes per sample, per frame, at the
start and at the end, and what the run measured about itself (`RunStats`).

| topic | written | content |
|---|---|---|
| `/run/info` | at the start, log time 0 | law, guidance rate, link, currents policy, top speed |
| `/mission/path` | each route planned | the polyline followed, zeroth waypoint first |
| `/vehicle/nav` | each sample | the sample used (`COMPANION_TOPICS`) |
| `/vehicle/pose`, `/vehicle/location` | each sample | ENU pose; the fix about the origin |
| `/guidance/state` | each sample while following | guidance, current, feasibility, depth, ETA |
| `/guidance/event` | a leg infeasible or feasible again | `logs.messages.guidance_event_message` |
| `/companion/setpoint` | each setpoint sent | what was sent and its latency |
| `/companion/event` | each event said | level, phase, text |
| `/companion/stats` | at the end | counters (`RunStats`) |
| `/mavlink/raw` | every frame both ways | buffered by `raw`, written by `flush_raw` |

Log time is the companion's vehicle clock `t_s` in ns (`log_time_ns`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Final

from ddsketch import LogCollapsingLowestDenseDDSketch

from companion.core.depth import DepthOutput
from companion.core.feasibility import CurrentEvent, Supervision
from companion.core.guidance import GuidanceOutput, NavSample
from companion.core.progress import Progress
from companion.logs.messages import (
    guidance_event_message,
    guidance_message,
    location_message,
    path_message,
    pose_message,
)
from companion.logs.writer import LogSink
from companion.mavlink.messages import GeoOrigin
from companion.missions.geodesy import geodetic_from_ned
from companion.run.engage import Level, Phase, Route, Setpoint
from companion.settings import CompanionConfig

if TYPE_CHECKING:
    from companion.mavlink.link import Link

NS_PER_S: Final = 1_000_000_000
#: Relative accuracy of the run's quantiles (DDSketch's alpha): a quantile reported is
#: within 1 % of the value of the sample at that rank, however long the run.
QUANTILE_RELATIVE_ACCURACY: Final = 0.01
#: Most bins a sketch keeps (beyond it the lowest merge). At 1 % one bin spans a factor of
#: 1.0202, so 2,048 bins cover a ratio of e^41 between the smallest and largest value: a
#: latency from 1 ns to an hour never reaches the limit, and the sketch stays a few KB.
QUANTILE_MAX_BINS: Final = 2048


def log_time_ns(t_s: float) -> int:
    """An MCAP log time (ns, never negative) for the companion's vehicle time `t_s`."""
    return max(0, round(t_s * NS_PER_S))


def _schema(title: str, fields: dict[str, tuple[str, str]]) -> dict[str, Any]:
    return {
        "title": title,
        "type": "object",
        "properties": {k: {"type": t, "description": d} for k, (t, d) in fields.items()},
        "required": list(fields),
    }


#: The companion's own topics (JSON Schemas; Foxglove-readable scalars only).
COMPANION_TOPICS: Final[dict[str, tuple[str, dict[str, Any]]]] = {
    "/vehicle/nav": (
        "selos.NavSample",
        _schema(
            "selos.NavSample",
            {
                "t_s": ("number", "vehicle time [s]"),
                "time_boot_ms": ("integer", "autopilot time since boot [ms]"),
                "north_m": ("number", "LOCAL_POSITION_NED x [m]"),
                "east_m": ("number", "LOCAL_POSITION_NED y [m]"),
                "down_m": ("number", "LOCAL_POSITION_NED z [m]"),
                "yaw_rad": ("number", "ATTITUDE yaw, from north clockwise [rad]"),
                "vel_north_m_s": ("number", "ground velocity north [m/s]"),
                "vel_east_m_s": ("number", "ground velocity east [m/s]"),
                "water_speed_m_s": (
                    "number",
                    "VFR_HUD airspeed used for the current estimate [m/s]; null: none fresh",
                ),
                "yaw_rate_rad_s": ("number", "ATTITUDE yawspeed [rad/s]"),
                "lead_s": (
                    "number",
                    "link delay the sample was moved forward by before the guidance (position "
                    "+ ground velocity * lead, yaw + yaw rate * lead; docs/MODEL.md §12) [s]",
                ),
            },
        ),
    ),
    "/companion/setpoint": (
        "selos.Setpoint",
        _schema(
            "selos.Setpoint",
            {
                "t_s": ("number", "vehicle time of the sample answered [s]"),
                "vel_north_m_s": ("number", "commanded ground velocity north [m/s]"),
                "vel_east_m_s": ("number", "commanded ground velocity east [m/s]"),
                "yaw_rad": ("number", "commanded heading [rad]"),
                "vel_down_m_s": ("number", "commanded vertical velocity, down positive [m/s]"),
                "latency_ms": ("number", "receipt of the sample to send of the setpoint [ms]"),
                "lead_ms": (
                    "number",
                    "link delay compensated: how far the sample was moved forward [ms]",
                ),
            },
        ),
    ),
    "/companion/event": (
        "selos.Event",
        _schema(
            "selos.Event",
            {
                "t_s": ("number", "vehicle time [s]"),
                "level": ("string", "error, warning, notice or info"),
                "phase": ("string", "the follower's phase after the event"),
                "text": ("string", "what happened"),
            },
        ),
    ),
    "/companion/stats": (
        "selos.CompanionStats",
        _schema(
            "selos.CompanionStats",
            {
                "setpoints": ("integer", "setpoints sent"),
                "latency_median_ms": ("number", "median sample-to-setpoint latency [ms]"),
                "latency_p99_ms": ("number", "99th percentile of the latency [ms]"),
                "lead_median_ms": (
                    "number",
                    "median link delay compensated (null: none measured) [ms]",
                ),
                "cpu_percent": ("number", "CPU time over wall time, % of one core"),
                "wall_s": ("number", "run length [s]"),
                "bad_frames": ("integer", "frames that failed to parse"),
                "unsigned_frames": ("integer", "frames refused: no signature (signing on)"),
                "bad_signature_frames": (
                    "integer",
                    "frames refused: another key or a replayed timestamp (signing on)",
                ),
            },
        ),
    ),
}


class Quantiles:
    """Streaming quantiles of positive values in bounded memory: a DDSketch (Masson, Rim,
    Lee, VLDB 2019; DataDog's `ddsketch`) with `QUANTILE_RELATIVE_ACCURACY` and at most
    `QUANTILE_MAX_BINS` bins, whatever the number of values. Values <= 0 are not counted
    (a lead of 0: no delay measured)."""

    __slots__ = ("_sketch",)

    def __init__(self) -> None:
        self._sketch = LogCollapsingLowestDenseDDSketch(
            relative_accuracy=QUANTILE_RELATIVE_ACCURACY, bin_limit=QUANTILE_MAX_BINS
        )

    def add(self, value: float) -> None:
        if value > 0.0 and math.isfinite(value):
            self._sketch.add(value)

    @property
    def count(self) -> int:
        return int(self._sketch.count)

    def quantile(self, q: float) -> float | None:
        """The `q`-quantile (0..1) of the values added; None before the first."""
        if self._sketch.count == 0:
            return None
        return self._sketch.get_quantile_value(q)


@dataclass(slots=True)
class RunStats:
    """What the run measured about itself (the closing summary). Its size does not grow
    with the run: counters, and quantiles from `Quantiles` sketches."""

    setpoints: int = 0
    #: sample-receipt-to-setpoint-send latencies (s)
    latency_s: Quantiles = field(default_factory=Quantiles)
    #: the setpoints' link-delay leads, those > 0 (autopilot s; companion.run.linkdelay)
    lead_s: Quantiles = field(default_factory=Quantiles)
    cpu_s: float = 0.0
    wall_s: float = 0.0
    bad_frames: int = 0
    dropped_samples: int = 0
    signed: bool = False
    unsigned_frames: int = 0
    bad_signature_frames: int = 0

    def count_link(self, link: Link) -> None:
        """The link's frame counters, at the end of the run."""
        self.bad_frames = link.bad_frames
        self.signed = link.signed
        self.unsigned_frames = link.unsigned_frames
        self.bad_signature_frames = link.bad_signature_frames

    def setpoint_sent(self, latency_s: float, lead_s: float) -> None:
        self.setpoints += 1
        self.latency_s.add(latency_s)
        self.lead_s.add(lead_s)

    @property
    def latency_median_ms(self) -> float | None:
        return _ms(self.latency_s.quantile(0.5))

    @property
    def latency_p99_ms(self) -> float | None:
        return _ms(self.latency_s.quantile(0.99))

    @property
    def lead_median_ms(self) -> float | None:
        """Median lead over the setpoints that had one (None: the delay was never measured)."""
        return _ms(self.lead_s.quantile(0.5))

    @property
    def cpu_percent(self) -> float | None:
        return 100.0 * self.cpu_s / self.wall_s if self.wall_s > 0 else None

    def summary(self) -> str:
        med, p99, cpu = self.latency_median_ms, self.latency_p99_ms, self.cpu_percent
        parts = [f"{self.setpoints} setpoints"]
        if med is not None and p99 is not None:
            parts.append(f"latency median {med:.3f} ms, p99 {p99:.3f} ms")
        if cpu is not None:
            parts.append(f"CPU {cpu:.1f} % of one core over {self.wall_s:.1f} s")
        lead = self.lead_median_ms
        if lead is not None:
            parts.append(f"link delay compensated: median {lead:.1f} ms")
        if self.signed:
            refused = self.unsigned_frames + self.bad_signature_frames
            parts.append(
                f"signing: {refused} frames refused ({self.unsigned_frames} unsigned, "
                f"{self.bad_signature_frames} bad signature)"
            )
        return "; ".join(parts)


def _ms(value_s: float | None) -> float | None:
    return None if value_s is None else 1e3 * value_s


class RunLog:
    """The companion's records (module docstring) in one `LogSink`: a `LogWriter`, or the
    rotated files of `companion.logs.rotation.RotatingLog`. `url` names the link on
    `/run/info` and on `/mavlink/raw`; `raw_mavlink` False keeps frames out of the log."""

    def __init__(self, writer: LogSink, *, url: str, raw_mavlink: bool) -> None:
        self.writer = writer
        self.url = url
        self.raw_mavlink = raw_mavlink
        self._raw: list[tuple[int, bytes, str]] = []
        for topic, (name, schema) in COMPANION_TOPICS.items():
            writer.register(topic, name, schema)

    def info(self, config: CompanionConfig, *, max_speed_m_s: float) -> None:
        g = config.guidance
        self.writer.write(
            "/run/info",
            0,
            {
                "scenario": "selos-companion run",
                "law": g.law.value,
                "sideslip": g.sideslip_feedback,
                "guidance_rate_hz": config.link.telemetry_rate_hz,
                "link": self.url,
                "currents_policy": config.currents.policy.value,
                "max_speed_m_s": max_speed_m_s,
            },
        )

    def sample(
        self,
        *,
        t_s: float,
        time_boot_ms: int,
        down_m: float,
        sample: NavSample,
        origin: GeoOrigin | None,
        law: str,
        out: GuidanceOutput | None,
        route: Route | None,
        supervision: Supervision | None = None,
        depth: DepthOutput | None = None,
        yaw_rate_rad_s: float = 0.0,
        lead_s: float = 0.0,
        progress: Progress | None = None,
    ) -> None:
        """One navigation sample as measured (with the yaw rate and the lead the guidance
        moved it forward by), the route planned at it, the pose and the fix (about `origin`,
        when known), and the guidance's state while following."""
        log = self.writer
        ns = log_time_ns(t_s)
        if route is not None:
            log.write(
                "/mission/path",
                ns,
                path_message(
                    route.path.waypoints_ne_m,
                    origin_lat_deg=None if origin is None else origin.lat_deg,
                    origin_lon_deg=None if origin is None else origin.lon_deg,
                ),
            )
        log.write(
            "/vehicle/nav",
            ns,
            {
                "t_s": t_s,
                "time_boot_ms": time_boot_ms,
                "north_m": sample.north_m,
                "east_m": sample.east_m,
                "down_m": down_m,
                "yaw_rad": sample.yaw_rad,
                "vel_north_m_s": sample.vel_north_m_s,
                "vel_east_m_s": sample.vel_east_m_s,
                "water_speed_m_s": sample.water_speed_m_s,
                "yaw_rate_rad_s": yaw_rate_rad_s,
                "lead_s": lead_s,
            },
        )
        log.write(
            "/vehicle/pose",
            ns,
            pose_message(t_s, sample.north_m, sample.east_m, down_m, sample.yaw_rad),
        )
        if origin is not None:
            try:
                lat, lon = geodetic_from_ned(
                    sample.north_m, sample.east_m, origin.lat_deg, origin.lon_deg
                )
            except ValueError:
                pass  # a position off the flat earth: no fix to log
            else:
                log.write("/vehicle/location", ns, location_message(t_s, lat, lon, -down_m))
        if out is not None:
            depth_m, depth_cmd_m = (
                (math.nan, math.nan) if depth is None else (depth.depth_m, depth.depth_cmd_m)
            )
            message = guidance_message(
                out, law, supervision, depth_m=depth_m, depth_cmd_m=depth_cmd_m, progress=progress
            )
            log.write("/guidance/state", ns, message)

    def setpoint(self, t_s: float, setpoint: Setpoint, latency_ms: float, lead_ms: float) -> None:
        self.writer.write(
            "/companion/setpoint",
            log_time_ns(t_s),
            {
                "t_s": t_s,
                "vel_north_m_s": setpoint.vel_north_m_s,
                "vel_east_m_s": setpoint.vel_east_m_s,
                "yaw_rad": setpoint.yaw_rad,
                "vel_down_m_s": setpoint.vel_down_m_s,
                "latency_ms": latency_ms,
                "lead_ms": lead_ms,
            },
        )

    def event(self, t_s: float, level: Level, phase: Phase, text: str) -> None:
        self.writer.write(
            "/companion/event",
            log_time_ns(t_s),
            {"t_s": t_s, "level": level.name.lower(), "phase": phase.value, "text": text},
        )

    def guidance_event(self, event: CurrentEvent) -> None:
        self.writer.write("/guidance/event", log_time_ns(event.t_s), guidance_event_message(event))

    def raw(self, t_s: float, frame: bytes, direction: str) -> None:
        """A whole frame, kept until `flush_raw` (a setpoint's frame is sent before its log
        record is written). The run loop flushes after every message it handles and every
        pass of its timers, so only the frames of one message's handling wait here."""
        if self.raw_mavlink:
            self._raw.append((log_time_ns(t_s), frame, direction))

    def flush_raw(self) -> None:
        if not self._raw:
            return
        for t_ns, frame, direction in self._raw:
            self.writer.write_mavlink(t_ns, frame, "in" if direction == "in" else "out", self.url)
        self._raw.clear()

    def stats(self, t_s: float, stats: RunStats) -> None:
        """The closing counters (nothing once the writer is closed)."""
        if self.writer.closed:
            return
        s = stats
        self.writer.write(
            "/companion/stats",
            log_time_ns(t_s),
            {
                "setpoints": s.setpoints,
                "latency_median_ms": s.latency_median_ms,
                "latency_p99_ms": s.latency_p99_ms,
                "lead_median_ms": s.lead_median_ms,
                "cpu_percent": s.cpu_percent,
                "wall_s": s.wall_s,
                "bad_frames": s.bad_frames,
                "unsigned_frames": s.unsigned_frames,
                "bad_signature_frames": s.bad_signature_frames,
            },
        )
