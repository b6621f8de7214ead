"""What the operator is told: one line on stderr per event, STATUSTEXT to the ground
station, `/companion/event` in the log, the `--status-json` lines, and the last few
for the operator's page (`Operator.recent`).

Every event is said the same way (`Operator.say`): the report line
`[    12.35 s] warning: TEXT` (the companion's vehicle time), the STATUSTEXT `selos: TEXT`
(unless the event is for the companion's own log only, or no autopilot is known yet),
chunked by `companion.mavlink.encode.statustext_messages` with a new id per text, the log
record, and a status line with the progress fields. An event with a `key` is said at most once per
`REPEAT_S` of wall time (`RepeatFilter`), so a fault that repeats every sample does not
flood the link. Time arrives as an argument; nothing here reads a clock.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Any, Final, Protocol

from companion.core.guidance import GuidanceOutput
from companion.core.progress import Progress
from companion.mavlink.encode import statustext_messages
from companion.mavlink.enums import Severity
from companion.run.engage import Follower, Level, Phase
from companion.run.runlog import RunLog

#: Same message from the same cause at most this often on stderr / STATUSTEXT (s, wall).
REPEAT_S: Final = 5.0
#: Wall interval of the progress report (s).
PROGRESS_S: Final = 0.25
#: Events kept for the operator's page (`recent`).
RECENT_EVENTS: Final = 12

_SEVERITY: Final = {
    Level.ERROR: Severity.ERROR,
    Level.WARNING: Severity.WARNING,
    Level.NOTICE: Severity.NOTICE,
    Level.INFO: Severity.INFO,
}

Reporter = Callable[[str], None]
StatusSink = Callable[[dict[str, Any]], None]
Send = Callable[[Any], None]


class Say(Protocol):
    """How a collaborator of the run loop says something (the loop's `Operator.say` with the
    time, the phase and the progress filled in): `send` False keeps it off STATUSTEXT (the
    companion's own log and stderr only); a `key` rate-limits it (`RepeatFilter`)."""

    def __call__(
        self, level: Level, text: str, *, send: bool = ..., key: str | None = ...
    ) -> None: ...


class RepeatFilter:
    """At most one event per key per `interval_s` of wall time."""

    def __init__(self, interval_s: float = REPEAT_S) -> None:
        self.interval_s = interval_s
        self._last_s: dict[str, float] = {}

    def allow(self, key: str, now_s: float) -> bool:
        """True (and the key's window restarts at `now_s`) unless the key was allowed less
        than `interval_s` before."""
        if now_s - self._last_s.get(key, -math.inf) < self.interval_s:
            return False
        self._last_s[key] = now_s
        return True


def progress_fields(
    *,
    t_s: float,
    follower: Follower,
    last_output: GuidanceOutput | None,
    stale: bool,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """The fields of every status line: vehicle time, phase, waypoint k of n (1-based, the
    one headed for), the last cross-track error, whether telemetry is stale, and the
    mission's progress (`companion.core.progress`: distances in m, times in s; null while
    not steering, an ETA null while a remaining leg cannot be made good)."""
    f = follower
    p = progress
    return {
        "t_s": round(t_s, 3),
        "phase": f.phase.value,
        "waypoint": min(f.progress + 1, len(f.plan)) if f.plan is not None else None,
        "waypoints": len(f.plan) if f.plan is not None else None,
        "cross_track_m": None if last_output is None else round(last_output.cross_track_m, 3),
        "stale": stale,
        "dtg_leg_m": None if p is None else round(p.dtg_leg_m, 2),
        "dtg_mission_m": None if p is None else round(p.dtg_mission_m, 2),
        "eta_leg_s": None if p is None else _finite_or_none(p.eta_leg_s),
        "eta_mission_s": None if p is None else _finite_or_none(p.eta_mission_s),
    }


def _finite_or_none(value: float) -> float | None:
    return round(value, 1) if math.isfinite(value) else None


class Operator:
    """The operator's channels (module docstring): `report` takes the stderr lines, `status`
    (None: no status lines) the status fields, `send` the STATUSTEXTs, `log` the events."""

    def __init__(
        self,
        *,
        report: Reporter,
        status: StatusSink | None,
        send: Send,
        log: RunLog | None,
    ) -> None:
        self.report = report
        self.status = status
        self.send = send
        self.log = log
        self.repeats = RepeatFilter()
        self._statustext_id = 0  # id of the last chunked STATUSTEXT (MAVLink 2)
        self._next_progress_s = -math.inf
        #: The last events said, `(t_s, level, text)` (the operator's page shows them).
        self.recent: deque[tuple[float, str, str]] = deque(maxlen=RECENT_EVENTS)

    def say(
        self,
        level: Level,
        text: str,
        *,
        now_s: float,
        t_s: float,
        phase: Phase,
        to_autopilot: bool,
        fields: Callable[[], dict[str, Any]],
        key: str | None = None,
    ) -> None:
        """Say `text` at vehicle time `t_s` (wall `now_s`, for the `key`'s repeat window)
        with the follower in `phase`; as STATUSTEXT only if `to_autopilot`; `fields` gives
        the progress fields of the status line."""
        if key is not None and not self.repeats.allow(key, now_s):
            return
        self.report(f"[{t_s:8.2f} s] {level.name.lower()}: {text}")
        self.recent.append((t_s, level.name.lower(), text))
        if to_autopilot:
            self._statustext_id += 1
            for msg in statustext_messages(_SEVERITY[level], f"selos: {text}", self._statustext_id):
                self.send(msg)
        if self.log is not None:
            self.log.event(t_s, level, phase, text)
        if self.status is not None:
            self.status({"event": text, "level": level.name.lower(), **fields()})

    def progress(self, fields: dict[str, Any]) -> None:
        """A status line without an event."""
        if self.status is not None:
            self.status({"event": None, **fields})

    def progress_due(self, now_s: float) -> bool:
        """Whether the periodic status line is due at wall time `now_s` (every
        `PROGRESS_S`; never without a status sink)."""
        if self.status is None or now_s < self._next_progress_s:
            return False
        self._next_progress_s = now_s + PROGRESS_S
        return True
