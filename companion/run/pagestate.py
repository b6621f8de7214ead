"""What the operator's page shows (`companion.run.webpage` serves it): one JSON document,
built by the run loop and handed over whole. Pure: time arrives as an argument.

The loop calls `PageFeed.on_sample` with each navigation sample after its setpoint has
gone out, and `PageFeed.tick` from its timers; every `PUBLISH_S` of wall time the tick
builds the document and hands its bytes to `publish` (the server keeps the latest; it
never reads the loop's objects, and the loop never waits for it). The track is kept in
bounded memory: the first sample of every `TRACK_STEP_S` of vehicle time (a grid from 0,
so that a late sample does not shift the next ones), every other point dropped
once `MAX_TRACK_POINTS` are kept (the whole run stays drawn, at half the resolution).

`GET api/state` (docs/OPERATOR_PAGE.md):

| key | unit | meaning |
|---|---|---|
| `version`, `seq` | - | the package's version; the document's number (1, 2, ...) |
| `t_s` | s | the companion's vehicle time (the sample the figures are of) |
| `autopilot` | - | null before one is heard; `system_id`, `mode`, `armed`, `lost` |
| `status` | m, s | the `--status-json` fields (`companion.run.operator.progress_fields`) |
| `leg` | - | the route's leg being steered (0: from where the vehicle engaged), or null |
| `vehicle` | m, rad, m/s | position north/east, heading, ground velocity and speed, depth |
| `command` | rad, m/s | the guidance's course, heading and surge commands, sideslip |
| `current` | m/s, rad | the current estimate: north/east, speed, direction (towards), valid |
| `mission` | m | the mission's waypoints and the route being followed, north/east |
| `track` | s, m | `[t_s, north_m, east_m, cross_track_m or null]`, oldest first |
| `setup` | - | what the companion chose from its autopilot, and the values it read |
| `guidance` | - | the guidance parameters it steers by now |
| `parameters` | - | its MAVLink parameters: name, key, value as the file writes it, unit |
| `events` | s | the last things said (`Operator.recent`): `[t_s, level, text]` |
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import fields
from typing import TYPE_CHECKING, Any, Final

from companion import __version__
from companion.core.guidance import GuidanceOutput, NavSample
from companion.mavlink.enums import mode_name
from companion.run.params import DERIVED, PARAMS

if TYPE_CHECKING:
    from companion.run.runner import Runner

#: Wall interval between two documents (s): the page polls at 4 Hz; a document is about a
#: millisecond of the loop's time, between two samples.
PUBLISH_S: Final = 0.2
#: Vehicle time between two track points (s): 2 Hz draws a turn of a 0.8 m radius at
#: 1 m/s with a point every half metre.
TRACK_STEP_S: Final = 0.5
#: Most track points kept (then every other one is dropped): 2,000 points is 17 minutes at
#: full resolution and about 60 kB of JSON.
MAX_TRACK_POINTS: Final = 2000

Publish = Callable[[bytes], None]


def _r(value: float | None, digits: int = 3) -> float | None:
    """`value` rounded for the page (JSON has no NaN or infinity: null)."""
    if value is None or not math.isfinite(value):
        return None
    return round(value, digits)


class PageFeed:
    """The page's document, kept up to date from the loop (module docstring)."""

    def __init__(self, publish: Publish) -> None:
        self.publish = publish
        self.seq = 0
        self._next_publish_s = -math.inf
        self._sample: NavSample | None = None
        self._output: GuidanceOutput | None = None
        self._down_m = math.nan
        self._track: list[str] = []  # each point as its JSON text (joined at publish)
        self._track_step_s = TRACK_STEP_S
        self._next_point_t_s = -math.inf

    def on_sample(self, sample: NavSample, output: GuidanceOutput | None, down_m: float) -> None:
        """A navigation sample as measured, and the guidance's answer (None: not steering)."""
        self._sample = sample
        self._output = output
        self._down_m = down_m
        if sample.t_s < self._next_point_t_s:
            return
        # the first sample of each step of vehicle time: late samples do not shift the grid
        step = self._track_step_s
        self._next_point_t_s = (math.floor(sample.t_s / step) + 1.0) * step
        xte = None if output is None else _r(output.cross_track_m)
        self._track.append(
            json.dumps([_r(sample.t_s, 2), _r(sample.north_m, 2), _r(sample.east_m, 2), xte])
        )
        if len(self._track) >= MAX_TRACK_POINTS:
            self._track = self._track[::2]
            self._track_step_s *= 2.0

    def tick(self, runner: Runner, now_s: float) -> None:
        """Publish a new document if one is due at wall time `now_s`."""
        if now_s < self._next_publish_s:
            return
        self._next_publish_s = now_s + PUBLISH_S
        self.seq += 1
        document = self.document(runner)
        body = json.dumps(document, allow_nan=False, separators=(",", ":"))
        track = "[" + ",".join(self._track) + "]"
        # the track's points are JSON already: spliced in rather than parsed and dumped again
        self.publish(body[:-1].encode() + b',"track":' + track.encode() + b"}")

    def document(self, runner: Runner) -> dict[str, Any]:
        """Everything but the track (module docstring's table)."""
        out = self._output
        f = runner.follower
        status = runner._progress_fields()
        ap = runner.connection.autopilot
        return {
            "version": __version__,
            "seq": self.seq,
            "t_s": _r(runner.t_s),
            "autopilot": None
            if ap is None
            else {
                "system_id": ap.system_id,
                "mode": mode_name(ap.mode),
                "armed": ap.armed,
                "lost": runner.connection.lost,
            },
            "status": status,
            "leg": None if out is None or f.route is None else out.leg,
            "vehicle": self._vehicle(),
            "command": None if out is None else _command(out),
            "current": _current(runner),
            "mission": _mission(runner),
            "setup": _setup(runner),
            "guidance": _guidance(runner),
            "parameters": _parameters(runner),
            "events": [[_r(t, 2), level, text] for t, level, text in runner.operator.recent],
        }

    def _vehicle(self) -> dict[str, Any] | None:
        s = self._sample
        if s is None:
            return None
        return {
            "t_s": _r(s.t_s),
            "north_m": _r(s.north_m),
            "east_m": _r(s.east_m),
            "down_m": _r(self._down_m),
            "yaw_rad": _r(s.yaw_rad, 4),
            "vel_north_m_s": _r(s.vel_north_m_s),
            "vel_east_m_s": _r(s.vel_east_m_s),
            "speed_m_s": _r(math.hypot(s.vel_north_m_s, s.vel_east_m_s)),
            "water_speed_m_s": _r(s.water_speed_m_s),
        }


def _command(out: GuidanceOutput) -> dict[str, Any]:
    return {
        "t_s": _r(out.t_s),
        "cross_track_m": _r(out.cross_track_m),
        "along_track_m": _r(out.along_track_m),
        "course_cmd_rad": _r(out.course_cmd_rad, 4),
        "heading_cmd_rad": _r(out.heading_cmd_rad, 4),
        "sideslip_rad": _r(out.sideslip_rad, 4),
        "surge_cmd_m_s": _r(out.surge_cmd_m_s),
        "lookahead_m": _r(out.lookahead_m),
    }


def _current(runner: Runner) -> dict[str, Any]:
    est = runner.currents.estimate
    return {
        "north_m_s": _r(est.north_m_s),
        "east_m_s": _r(est.east_m_s),
        "speed_m_s": _r(est.speed_m_s),
        "direction_rad": _r(est.direction_rad, 4),
        "valid": est.valid,
        "source": est.source.value,
    }


def _mission(runner: Runner) -> dict[str, Any]:
    f = runner.follower
    plan = f.plan
    route = f.route
    return {
        "waypoints": []
        if plan is None
        else [[_r(w.north_m, 2), _r(w.east_m, 2)] for w in plan.waypoints],
        "route": []
        if route is None
        else [[_r(n, 2), _r(e, 2)] for n, e in route.path.waypoints_ne_m],
        "route_waypoints": [] if route is None else list(route.wp_index),
    }


def _setup(runner: Runner) -> dict[str, Any]:
    """The choice of `companion.run.autosetup` and `turnsetup` (null keys until decided)."""
    result = runner.setup.result
    read = {**runner.setup.values, **runner.turns.values}
    return {
        "decided": result is not None,
        "velocity_setpoint": None if result is None else result.velocity_setpoint.value,
        "crab_source": None if result is None else result.crab_source.value,
        "airspeed": None if result is None else result.airspeed.value,
        "text": None if result is None else result.text,
        "auto_keys": [
            f.name for f in fields(runner.config.from_autopilot) if getattr(
                runner.config.from_autopilot, f.name
            )
        ],
        "derived": [
            {"name": name, "key": f"guidance.{key}", "value": _r(runner.params.derived[key], 4)}
            for name, key in DERIVED
        ],
        "autopilot_params": {name: _r(value, 4) for name, value in sorted(read.items())},
    }


def _guidance(runner: Runner) -> dict[str, Any]:
    p = runner.follower.running_params
    return {
        "law": p.law.value,
        "velocity_setpoint": p.velocity_setpoint.value,
        "crab_source": p.crab_source.value,
        "speed_m_s": _r(p.speed_m_s),
        "r_min_m": _r(p.r_min_m),
        "acceptance_radius_m": _r(p.acceptance_radius_m),
    }


def _parameters(runner: Runner) -> list[dict[str, Any]]:
    table = runner.params
    return [
        {"name": d.name, "key": d.path, "value": table.value(d), "unit": d.unit} for d in PARAMS
    ]
