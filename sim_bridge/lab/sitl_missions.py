"""The real-SITL harness's missions and metrics (pure): waypoints relative to the start, the
mission items ArduSub takes, and the distance-to-path metrics every run is measured with
(`sitl_ardusub`'s docstring)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np

from companion.logs.metrics import distances_to_polyline
from companion.missions.geodesy import geodetic_from_ned
from companion.missions.model import MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MissionItem

#: The span after engagement whose maximum is reported on its own (issue: the first seconds
#: in a strong current) [s].
FIRST_SECONDS_S: Final = 15.0
#: Waypoint 1 is reached, for the legs' metrics, within this of it unless the mission gives
#: its own circle of acceptance: ArduSub's WPNAV_RADIUS default (200 cm), AUTO's own [m].
WP1_RADIUS_M: Final = 2.0
#: The drifting start's lawnmower depth [m] (it starts at the surface, 0 m).
DRIFT_DEPTH_M: Final = 2.0


@dataclass(frozen=True, slots=True)
class SitlMission:
    """Waypoints in local NED about the EKF origin, and the depth (m, positive down) at
    the start point and at each waypoint; `acceptance_radius_m` on every item (None: the
    autopilot's WPNAV_RADIUS)."""

    name: str
    waypoints_ne_m: tuple[tuple[float, float], ...]
    depths_m: tuple[float, ...]
    start_depth_m: float
    acceptance_radius_m: float | None = None

    def __post_init__(self) -> None:
        if len(self.depths_m) != len(self.waypoints_ne_m) or not self.waypoints_ne_m:
            raise ValueError("one depth per waypoint, at least one waypoint")

    def moved(self, north_m: float, east_m: float) -> SitlMission:
        """The same mission started from (north_m, east_m) instead of (0, 0)."""
        points = tuple((n + north_m, e + east_m) for n, e in self.waypoints_ne_m)
        return dataclasses.replace(self, waypoints_ne_m=points)


def lawnmower(
    *, lanes: int = 4, length_m: float = 40.0, spacing_m: float = 10.0, depth_m: float = 3.0
) -> SitlMission:
    """`lanes` lanes of `length_m` northwards and back, `spacing_m` apart eastwards,
    from the start point: north, east, south, east, north, ..."""
    points: list[tuple[float, float]] = []
    north = 0.0
    for lane in range(lanes):
        east = lane * spacing_m
        if lane:
            points.append((north, east))
        north = length_m if north == 0.0 else 0.0
        points.append((north, east))
    return SitlMission("lawnmower", tuple(points), (depth_m,) * len(points), depth_m)


def depth_mission() -> SitlMission:
    """Issue 9 item 4: four waypoints at -2, -5, -5, -1 m (a lane, a connector, a lane back,
    a connector), from the start point at 2 m."""
    return SitlMission(
        "depths",
        ((30.0, 0.0), (30.0, 10.0), (0.0, 10.0), (0.0, 20.0)),
        (2.0, 5.0, 5.0, 1.0),
        2.0,
    )


#: The paper's mission (missions/paper.yaml) from its start point (4, 5): the first leg
#: northwards, as the lawnmower's.
PAPER_START_NE_M: Final = (4.0, 5.0)
PAPER_WAYPOINTS_NE_M: Final = ((10.0, 5.0), (14.0, 22.0), (21.0, 22.0), (26.0, 8.0), (32.0, 17.5))


def paper_mission(*, depth_m: float = 3.0) -> SitlMission:
    """The paper's five waypoints relative to its start, its circle of acceptance 0.8 m."""
    n0, e0 = PAPER_START_NE_M
    points = tuple((n - n0, e - e0) for n, e in PAPER_WAYPOINTS_NE_M)
    return SitlMission("paper", points, (depth_m,) * len(points), depth_m, 0.8)


MISSIONS: Final = {"lawnmower": lawnmower, "depths": depth_mission, "paper": paper_mission}


def start_mission(name: str, start: str = "hold") -> SitlMission:
    """The mission `name` for a start (`sitl_start.STARTS`): as it is for `hold`; for
    `drift` from the surface (start depth 0 m), the lawnmower `DRIFT_DEPTH_M` deep."""
    if start == "hold":
        return MISSIONS[name]()
    mission = lawnmower(depth_m=DRIFT_DEPTH_M) if name == "lawnmower" else MISSIONS[name]()
    return dataclasses.replace(mission, start_depth_m=0.0)


def mission_items(mission: SitlMission, origin: tuple[float, float]) -> list[MissionItem]:
    """NAV_WAYPOINTs about the EKF origin (GLOBAL_RELATIVE_ALT_INT, altitude -depth), home
    first."""
    lat0, lon0 = origin
    items = [MissionItem.global_position(seq=0, lat_deg=lat0, lon_deg=lon0, alt_m=0.0, frame=0)]
    radius = mission.acceptance_radius_m
    for seq, ((n, e), depth) in enumerate(
        zip(mission.waypoints_ne_m, mission.depths_m, strict=True), start=1
    ):
        lat, lon = geodetic_from_ned(n, e, lat0, lon0)
        item = MissionItem.global_position(
            seq=seq,
            lat_deg=lat,
            lon_deg=lon,
            alt_m=-depth,
            frame=MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        )
        if radius is not None:
            item = dataclasses.replace(item, param2=radius)
        items.append(item)
    return items


@dataclass(frozen=True, slots=True)
class TrackMetrics:
    samples: int
    horizontal_rms_m: float
    horizontal_max_m: float
    depth_rms_m: float
    depth_max_m: float
    mission_time_s: float
    first_seconds_max_m: float
    #: The mission's own legs: from `t_wp1_s` (vehicle time waypoint 1 is first within its
    #: circle of acceptance; NaN, and NaN legs, if it never is) to the end.
    t_wp1_s: float
    legs_rms_m: float
    legs_max_m: float


def depth_reference(
    north_m: np.ndarray, east_m: np.ndarray, polyline_ne_m: np.ndarray, depths_m: np.ndarray
) -> np.ndarray:
    """The depth along the mission where each position (in time order) has got to: linear
    along each segment between its ends' depths (as AUTO descends along a leg). The segment
    only moves on, to the next one once a position is nearer to it: a lawnmower passes near
    its start again (a drifting start engages downstream of the mission's first point, by
    the second lane), and the nearest point of the whole polyline would be that start's
    surface depth there."""
    segments = len(polyline_ne_m) - 1
    ref = np.zeros(north_m.shape)
    if segments < 1:
        return np.full(north_m.shape, float(depths_m[0]))

    def at(i: int, n: float, e: float) -> tuple[float, float]:
        a = polyline_ne_m[i]
        d = polyline_ne_m[i + 1] - a
        length_sq = float(d @ d)
        t = (
            0.0
            if length_sq <= 0.0
            else min(max(((n - a[0]) * d[0] + (e - a[1]) * d[1]) / length_sq, 0.0), 1.0)
        )
        dist = math.hypot(n - a[0] - t * d[0], e - a[1] - t * d[1])
        return dist, float(depths_m[i] + t * (depths_m[i + 1] - depths_m[i]))

    k = 0
    for j, (n, e) in enumerate(zip(north_m.tolist(), east_m.tolist(), strict=True)):
        dist, depth = at(k, n, e)
        while k + 1 < segments:
            dist_next, depth_next = at(k + 1, n, e)
            if dist_next >= dist:
                break
            k, dist, depth = k + 1, dist_next, depth_next
        ref[j] = depth
    return ref


def first_within_s(rows: np.ndarray, point_ne_m: tuple[float, float], radius_m: float) -> float:
    """The time of the first row (t_s, north_m, east_m, ...) within `radius_m` (horizontal)
    of `point_ne_m`; NaN if none is."""
    near = np.hypot(rows[:, 1] - point_ne_m[0], rows[:, 2] - point_ne_m[1]) <= radius_m
    return float(rows[np.argmax(near), 0]) if near.any() else math.nan


def legs_metrics(
    times_s: np.ndarray, distances_m: np.ndarray, t_wp1_s: float
) -> tuple[float, float]:
    """RMS and max of the distances from `t_wp1_s` on (NaN, NaN when it is NaN)."""
    legs = distances_m[times_s >= t_wp1_s] if math.isfinite(t_wp1_s) else distances_m[:0]
    if not len(legs):
        return math.nan, math.nan
    return float(np.sqrt(np.mean(legs * legs))), float(legs.max())


def track_metrics(
    samples: Sequence[tuple[float, float, float, float]],
    mission: SitlMission,
    *,
    t_start_s: float,
    t_end_s: float,
    first_seconds_s: float = FIRST_SECONDS_S,
    wp1_radius_m: float | None = None,
) -> TrackMetrics:
    """Metrics of the samples (t_s, north_m, east_m, down_m) from `t_start_s` to `t_end_s`
    (`sitl_ardusub`'s docstring); the first sample is the engagement point. RMS over the
    samples (evenly spaced: 10 Hz telemetry, 50 Hz ground truth); `first_seconds_max_m` is the
    maximum over the first `first_seconds_s`. The legs' metrics are the same distances from
    the first sample within `wp1_radius_m` of waypoint 1 on (default: the mission's circle
    of acceptance, else `WP1_RADIUS_M`): the same geometric test for AUTO and the companion,
    whose own acceptances differ (ArduSub's WPNAV_RADIUS, the companion's R_k). The depth
    reference starts at `mission.start_depth_m` at the engagement point (0 m for the drifting
    start) and is interpolated along each leg to the waypoints' depths."""
    rows = np.asarray([s for s in samples if t_start_s <= s[0] <= t_end_s], dtype=float)
    if len(rows) < 2:
        raise ValueError("fewer than two samples between engagement and completion")
    start = rows[0]
    corners = [(float(start[1]), float(start[2])), *mission.waypoints_ne_m]
    polyline = np.asarray(corners, dtype=float)
    depths = np.asarray([mission.start_depth_m, *mission.depths_m], dtype=float)
    dist = distances_to_polyline(rows[:, 1], rows[:, 2], corners)
    depth_err = rows[:, 3] - depth_reference(rows[:, 1], rows[:, 2], polyline, depths)
    early = rows[:, 0] <= t_start_s + first_seconds_s
    radius = wp1_radius_m or mission.acceptance_radius_m or WP1_RADIUS_M
    t_wp1 = first_within_s(rows, mission.waypoints_ne_m[0], radius)
    legs_rms, legs_max = legs_metrics(rows[:, 0], dist, t_wp1)
    return TrackMetrics(
        samples=len(rows),
        horizontal_rms_m=float(np.sqrt(np.mean(dist * dist))),
        horizontal_max_m=float(dist.max()),
        depth_rms_m=float(np.sqrt(np.mean(depth_err * depth_err))),
        depth_max_m=float(np.abs(depth_err).max()),
        mission_time_s=t_end_s - t_start_s,
        first_seconds_max_m=float(dist[early].max()),
        t_wp1_s=t_wp1,
        legs_rms_m=legs_rms,
        legs_max_m=legs_max,
    )
