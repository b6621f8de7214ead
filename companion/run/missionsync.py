"""The autopilot's mission, kept in step: the origin of local NED, the download and the
download again when the autopilot's mission changes, and the plan handed to the follower.

| event | reaction |
|---|---|
| GPS_GLOBAL_ORIGIN, new or moved | the mission re-expressed about it (progress kept) |
| no GPS_GLOBAL_ORIGIN `origin_wait_s` after finding | HOME_POSITION as origin, else a warning |
| MISSION_CURRENT.mission_id changes | download, steering on the old one; then follow it |
| MISSION_CURRENT.total = UINT16_MAX | cleared on the autopilot: download (empty) |
| mission_id always 0, `total` changes | download (ArduPilot 4.6/4.7 send no mission_id) |
| a download fails | again after `DOWNLOAD_RETRY_FIRST_S`, doubling to `DOWNLOAD_RETRY_MAX_S` |
| ... denied: the autopilot receives an upload | the same, said as the wait it is (no warning) |
| the id changed again during a download | downloaded again |

ArduPilot fills MISSION_CURRENT's mission_id in no release up to master 2598e9d4 (Oct 2025:
GCS_MAVLINK::send_mission_current sends seq, total, mission_state and mission_mode), so
against it a mission uploaded after the companion started (a companion that runs from the
vehicle's boot) shows only as a new `total`: that is downloaded too. A mission replaced by
another of the same length is not seen there; the companion's next start reads it.

The transfer itself is `companion.mavlink.mission_client.MissionDownload` (MAVLINK.md
"Missions"); each new download starts from the last one's measured round trip. Wall time
arrives as `now`; messages go out through `send`, words through `say`.

The plan before the dive: each downloaded mission (and each download again) is said leg by
leg, its length, the speed it can be made good at in the current estimate and the time it
takes (`companion.core.progress`), from the vehicle's last position when one is known,
then the total (the legs on stderr and in the log, the total as a STATUSTEXT too):

    plan: to waypoint 1/8: 3.0 m at 1.00 m/s made good: 3 s
    plan: to waypoint 2/8: 30.0 m at 0.93 m/s made good: 32 s
    plan: 8 legs, 138.0 m, 2 min 21 s in the estimated current (0.50 m/s towards 090 deg)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Final

from companion.core.guidance import build_path
from companion.core.guidance_params import FirstLeg
from companion.core.progress import leg_etas
from companion.errors import MissionError
from companion.mavlink.commands import request_message
from companion.mavlink.messages import (
    COMPANION_COMPONENT_ID,
    MSG_ID_GPS_GLOBAL_ORIGIN,
    MSG_ID_HOME_POSITION,
    GeoOrigin,
    MissionCurrent,
)
from companion.mavlink.mission_client import MissionDownload
from companion.missions.model import Mission
from companion.run.connection import Connection
from companion.run.engage import Event, Follower, Level, MissionPlan
from companion.run.operator import Say, Send
from companion.run.supervision import CurrentWatch, describe_current
from companion.settings import MissionConfig

#: MISSION_CURRENT.total when the autopilot has no mission (MAVLink: UINT16_MAX).
NO_MISSION_TOTAL = 0xFFFF
#: Wall time between two requests of the origin / home (s).
ORIGIN_RETRY_S: Final = 1.0
#: Wall time before a failed mission download is tried again: first, and at most (s). The
#: autopilot denies a download while another client uploads, which takes a few round trips.
DOWNLOAD_RETRY_FIRST_S: Final = 0.05
DOWNLOAD_RETRY_MAX_S: Final = 2.0


class MissionSync:
    """The mission and its origin (module docstring). `own_system` gives our system id (the
    autopilot's, once found); `events` takes what the follower says about a new plan."""

    def __init__(
        self,
        config: MissionConfig,
        connection: Connection,
        follower: Follower,
        *,
        own_system: Callable[[], int],
        send: Send,
        say: Say,
        events: Callable[[list[Event]], None],
        currents: CurrentWatch | None = None,
    ) -> None:
        self.config = config
        self.connection = connection
        self.follower = follower
        self.currents = currents  # the estimate and the position the plan is made in
        self.own_system = own_system
        self.send = send
        self.say = say
        self.events = events
        self.origin: GeoOrigin | None = None
        self.home: GeoOrigin | None = None
        self.mission: Mission | None = None
        self.mission_id: int | None = None  # id of `mission` (None: none downloaded)
        self.mission_id_seen = 0  # latest MISSION_CURRENT.mission_id
        self.total_seen: int | None = None  # latest MISSION_CURRENT.total
        self.download: MissionDownload | None = None
        self._origin_asked_s = -math.inf
        self._download_after_s: float | None = None
        self._id_at_download = 0
        self._total_at_download: int | None = None
        self._download_srtt_s: float | None = None
        self._download_backoff_s = DOWNLOAD_RETRY_FIRST_S

    def _send_all(self, msgs: list[Any]) -> None:
        for msg in msgs:
            self.send(msg)

    # --- origin -------------------------------------------------------------------------------

    def request_origin(self, now: float) -> None:
        self._origin_asked_s = now
        for msg_id, label in (
            (MSG_ID_GPS_GLOBAL_ORIGIN, "GPS_GLOBAL_ORIGIN"),
            (MSG_ID_HOME_POSITION, "HOME_POSITION"),
        ):
            self.connection.submit_once(request_message(msg_id, label), now)

    def on_origin(self, origin: GeoOrigin) -> None:
        if origin.source == "HOME_POSITION":
            self.home = origin
            return
        if self.origin is not None and (self.origin.lat_deg, self.origin.lon_deg) == (
            origin.lat_deg,
            origin.lon_deg,
        ):
            return
        replaced = self.origin is not None
        self.origin = origin
        self.say(
            Level.INFO,
            f"EKF origin {origin.lat_deg:.7f}, {origin.lon_deg:.7f}"
            + (" (changed)" if replaced else ""),
            send=False,
        )
        self.apply(reframed=replaced)

    # --- download -----------------------------------------------------------------------------

    def on_mission_current(self, current: MissionCurrent, now: float) -> None:
        """MISSION_CURRENT.mission_id: 0 is "none or not supported" and is not a change by
        itself; `total` = UINT16_MAX says the autopilot has no mission."""
        mission_id = current.mission_id
        self.mission_id_seen = mission_id
        total_changed = self.total_seen is not None and current.total != self.total_seen
        self.total_seen = current.total
        cleared = current.total == NO_MISSION_TOTAL
        if cleared and self.download is None and self.mission is not None and self.mission.items:
            self.say(Level.NOTICE, "mission cleared on the autopilot: downloading")
            self.start_download(now)
            return
        if (
            mission_id == 0
            and total_changed
            and self.download is None
            and self.mission_id is not None
        ):
            # no mission_id (ArduPilot, module docstring): a new length is a new mission
            self.say(
                Level.NOTICE,
                f"mission changed on the autopilot ({current.total} items): downloading",
            )
            self.start_download(now)
            return
        if mission_id == 0 or self.download is not None or self.mission_id is None:
            return
        if mission_id == self.mission_id:
            return
        self.say(Level.NOTICE, f"mission changed on the autopilot (id {mission_id}): downloading")
        self.start_download(now)

    def start_download(self, now: float) -> None:
        ap = self.connection.autopilot
        assert ap is not None
        self._download_after_s = None
        self.download = MissionDownload(
            own=(self.own_system(), COMPANION_COMPONENT_ID),
            target=(ap.system_id, ap.component_id),
            config=self.config.transfer(),
            srtt_s=self._download_srtt_s,  # the link's round trip, from the last download
        )
        self._id_at_download = self.mission_id_seen
        self._total_at_download = self.total_seen
        self._send_all(self.download.start(now))

    def on_transfer_message(self, msg: Any, now: float) -> None:
        """A MISSION_* message while a download runs."""
        assert self.download is not None
        self._send_all(self.download.handle(msg, now))
        if self.download.done:
            self._download_finished(now)

    def _download_finished(self, now: float) -> None:
        download = self.download
        assert download is not None
        self.download = None
        self._download_srtt_s = download.srtt_s or self._download_srtt_s
        if download.upload_in_progress:
            # not an error: a ground station is uploading (the demo's does at start-up)
            self.say(
                Level.INFO,
                "mission download waits: the autopilot is receiving a mission upload",
                send=False,
                key="download_waits",
            )
        elif download.error is not None:
            self.say(Level.WARNING, f"{download.error}; trying again", key="download")
        if download.error is not None:
            self._download_after_s = now + self._download_backoff_s
            self._download_backoff_s = min(2.0 * self._download_backoff_s, DOWNLOAD_RETRY_MAX_S)
            return
        self._download_backoff_s = DOWNLOAD_RETRY_FIRST_S
        self.mission = download.mission
        # The id MISSION_CURRENT streams is the one to compare with later (MISSION_COUNT's
        # opaque_id should be the same on ArduPilot; it is the fallback).
        self.mission_id = self.mission_id_seen or download.opaque_id
        got_the_new_one = download.opaque_id != 0 and download.opaque_id == self.mission_id_seen
        # no mission_id, and MISSION_CURRENT's length changed during the download
        grew = self.mission_id_seen == 0 and self.total_seen != self._total_at_download
        if (self.mission_id_seen != self._id_at_download and not got_the_new_one) or grew:
            self.start_download(now)  # changed again while downloading
            return
        self.apply()

    def tick(self, now: float) -> None:
        """The download's timeouts and retries; the origin asked for again, or HOME_POSITION
        taken in its place once `origin_wait_s` has passed since the autopilot was found."""
        if self.download is not None:
            self._send_all(self.download.poll(now))
            if self.download.done:
                self._download_finished(now)
        elif self._download_after_s is not None and now >= self._download_after_s:
            self.start_download(now)
        if self.origin is None and now - self._origin_asked_s >= ORIGIN_RETRY_S:
            self.request_origin(now)
        waited = now - self.connection.found_wall_s >= self.config.origin_wait_s
        if self.origin is None and waited:
            if self.home is not None:
                self.say(
                    Level.WARNING,
                    "no GPS_GLOBAL_ORIGIN: using HOME_POSITION as the origin of local NED",
                )
                self.origin = self.home
                self.apply()
            else:
                self.say(
                    Level.WARNING,
                    "no GPS_GLOBAL_ORIGIN or HOME_POSITION yet: the mission cannot be placed",
                    key="origin",
                )

    def forget(self) -> None:
        """The autopilot restarted: its mission, its origin (the new boot's EKF origin may
        differ) and the download in progress (its answers would come from the old boot)."""
        self.mission_id = None
        self.total_seen = None
        self.mission = None
        self.origin = None
        self.download = None

    # --- the plan -----------------------------------------------------------------------------

    def apply(self, *, reframed: bool = False) -> None:
        """Convert the downloaded mission about the origin and hand it to the follower
        (`reframed`: the same mission about a new origin)."""
        if self.origin is None or self.mission_id is None:
            return  # both are needed; whichever comes second calls again
        if self.mission is None or not self.mission.items:
            self.events(
                self.follower.set_plan(None, why="the autopilot has no mission", level=Level.INFO)
            )
            return
        try:
            plan = MissionPlan.from_mission(self.mission, self.origin.lat_deg, self.origin.lon_deg)
        except MissionError as exc:
            self.events(self.follower.set_plan(None, why=f"refused: {exc}"))
            return
        for warning in plan.warnings:
            self.say(Level.WARNING, warning, send=False)
        why = f"id {self.mission_id}" if self.mission_id else ""
        self.events(self.follower.set_plan(plan, why=why, reframed=reframed))
        if not reframed:
            self.say_plan(plan)

    def say_plan(self, plan: MissionPlan) -> None:
        """The plan of `plan` (module docstring)."""
        if self.currents is None or not plan.waypoints:
            return
        params = self.follower.params
        points = [(w.north_m, w.east_m) for w in plan.waypoints]
        speeds = tuple(w.speed_m_s for w in plan.waypoints)
        start = self.currents.position_ne_m
        if start is not None and params.first_leg_from is FirstLeg.VEHICLE:
            path = build_path(
                points, first_leg_from=FirstLeg.VEHICLE, vehicle_ne_m=start, speeds_m_s=speeds
            )
            first = 0  # leg k heads for waypoint k (0-based)
        elif len(points) >= 2:  # from waypoint 1 (plan_route's first_waypoint, or no position)
            path = build_path(
                points, first_leg_from=FirstLeg.FIRST_WAYPOINT, vehicle_ne_m=points[0],
                speeds_m_s=speeds,
            )  # fmt: skip
            first = 1
        else:
            return  # one waypoint and nowhere known to start from: no leg yet
        current = self.currents.slow.current
        min_smg = self.currents.supervisor.params.min_speed_made_good_m_s
        etas = leg_etas(params, path, current, min_smg)
        n = len(plan)
        for k, eta in enumerate(etas):
            target = k + first
            if eta.feasible:
                made = (
                    f"at {eta.speed_made_good_m_s:.2f} m/s made good: {_duration(eta.time_s)}"
                    if math.isfinite(eta.speed_made_good_m_s)
                    else "no length"
                )
            else:
                made = f"cannot be made good (at most {eta.speed_made_good_m_s:+.2f} m/s)"
            text = f"plan: to waypoint {target + 1}/{n}: {eta.length_m:.1f} m {made}"
            self.say(Level.INFO, text, send=False)
        length = sum(eta.length_m for eta in etas)
        blocked = sum(1 for eta in etas if not eta.feasible)
        total = sum(eta.time_s for eta in etas)
        where = (
            f"in the estimated current ({describe_current(current)})"
            if current is not None
            else "in still water (no current estimate yet)"
        )
        legs = "leg" if blocked == 1 else "legs"
        time = f"no time: {blocked} {legs} cannot be made good" if blocked else _duration(total)
        self.say(Level.INFO, f"plan: {len(etas)} legs, {length:.1f} m, {time} {where}")


def _duration(seconds: float) -> str:
    """`18 s`, `2 min 18 s`, `1 h 02 min`."""
    s = round(seconds)
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"
