"""The real-SITL harness's two starts of a run (`sitl_ardusub`'s docstring, step 3): the
ground station's part from the parameters to the moment the mission is uploaded.

`hold`: GUIDED, armed, a position target at the start point and its first depth until the
vehicle is still there. `drift`: the vehicle left disarmed at the surface, drifting with the
current, until the EKF has a position ArduSub's GUIDED and AUTO would accept; nothing is
armed and no mode is asked for, so whatever flies the mission starts it from there (AUTO:
the ground station arms and switches to AUTO; the companion: `--engage` asks for GUIDED
and arming itself).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Final

from sim_bridge.lab.sitl_gcs import MODE_GUIDED, GroundStation, SitlError
from sim_bridge.lab.sitl_json import HOME_LAT_DEG, HOME_LON_DEG
from sim_bridge.lab.sitl_missions import SitlMission

if TYPE_CHECKING:
    from sim_bridge.lab.sitl_ardusub import RunSpec

#: The starts of a run (`--start`).
STARTS: Final = ("hold", "drift")
#: Ground-station telemetry rate (Hz).
SAMPLE_RATE_HZ: Final = 10.0
#: Start point held before engagement, local NED (m).
START_NE_M: Final = (0.0, 0.0)
#: The vehicle is "still" at the start within these (m, m/s), for this long (s).
SETTLE_POS_M: Final = 0.15
SETTLE_SPEED_M_S: Final = 0.05
SETTLE_S: Final = 3.0
#: json: heading into the current, a vehicle without lateral thrust drifts sideways with any
#: heading error (1 m/s x sin 3 deg = 0.05 m/s), so still is slower than this (m/s).
SETTLE_SPEED_JSON_M_S: Final = 0.15
#: The span of telemetry the drift's velocity is measured over (vehicle time) [s].
DRIFT_SPAN_S: Final = 3.0
#: MAVLink message ids streamed to the ground station.
_LOCAL_POSITION_NED: Final = 32
_ATTITUDE: Final = 30
_EKF_STATUS_REPORT: Final = 193


def progress(out_dir: Path, text: str) -> None:
    """A line of a run's progress on stderr."""
    print(f"sitl_ardusub: {out_dir.name}: {text}", file=sys.stderr, flush=True)


def prepare(gcs: GroundStation, spec: RunSpec, out_dir: Path) -> None:
    """Both starts: parameters (and the vectored model's current), telemetry, the EKF origin
    (json), until LOCAL_POSITION_NED arrives."""
    params: list[tuple[str, float]] = [("WPNAV_SPEED", 100.0)]
    if spec.model == "vectored":
        params = [
            ("SIM_WIND_T", 1.0),
            ("SIM_WIND_SPD", spec.current_m_s),
            ("SIM_WIND_DIR", spec.current_from_deg),
            ("SIM_WIND_TURB", 0.0),
            *params,
        ]
    for name, value in (*params, *spec.params):
        gcs.set_param(name, value)
    progress(out_dir, "parameters set")
    for msg_id in (_LOCAL_POSITION_NED, _ATTITUDE, _EKF_STATUS_REPORT):
        gcs.command(511, msg_id, 1e6 / SAMPLE_RATE_HZ)  # SET_MESSAGE_INTERVAL
    if spec.model == "json":
        same = gcs.set_origin(HOME_LAT_DEG, HOME_LON_DEG, 180.0 / spec.speedup + 60.0)
        progress(out_dir, f"EKF origin {gcs.origin} ({'the' if same else 'NOT the'} home)")
    gcs.wait("LOCAL_POSITION_NED", lambda: bool(gcs.samples), 120.0)
    progress(out_dir, "position telemetry")


def set_up(gcs: GroundStation, spec: RunSpec, out_dir: Path) -> None:
    """The hold start's set-up: `prepare`, GUIDED (refused until the EKF has a position,
    about 40 s) and arming."""
    prepare(gcs, spec, out_dir)
    gcs.set_mode(MODE_GUIDED, 180.0)  # refused until the EKF has a position
    progress(out_dir, f"GUIDED at {gcs.t_s:.1f} s")
    gcs.arm(60.0)
    progress(out_dir, "armed")
    gcs.request_origin(60.0)
    progress(out_dir, f"EKF origin {gcs.origin}")


def hold_start(gcs: GroundStation, spec: RunSpec, mission: SitlMission) -> tuple[float, float]:
    """Hold the start point at the first depth until still (`sitl_ardusub`'s docstring, 3);
    where the vehicle then is (json) or the start point (vectored)."""
    still_since: float | None = None
    deadline = time.monotonic() + 180.0 / spec.speedup + 30.0
    json_model = spec.model == "json"
    # into the current: it comes from current_from_deg (json only: vectored holds position)
    yaw = math.radians(spec.current_from_deg) if json_model and spec.current_m_s > 0 else 0.0
    # sent once: each position target restarts ArduSub's trajectory from rest. json: where
    # the vehicle is (it drifted with the current while the EKF started; the mission starts
    # wherever it is still)
    hold_ne = gcs.samples[-1][1:3] if json_model else START_NE_M
    gcs.position_target(*hold_ne, mission.start_depth_m, yaw if json_model else None)
    while True:
        gcs.pump(0.2)
        t, n, e, d = gcs.samples[-1]
        if len(gcs.samples) >= 2:
            t0, n0, e0, _ = gcs.samples[-2]
            speed = math.hypot(n - n0, e - e0) / max(t - t0, 1e-3)
        else:
            speed = math.inf
        on_spot = (
            (json_model or math.hypot(n - START_NE_M[0], e - START_NE_M[1]) < SETTLE_POS_M)
            and abs(d - mission.start_depth_m) < SETTLE_POS_M
            and speed < (SETTLE_SPEED_JSON_M_S if json_model else SETTLE_SPEED_M_S)
        )
        still_since = (still_since if still_since is not None else t) if on_spot else None
        if still_since is not None and t - still_since >= SETTLE_S:
            return (n, e) if json_model else START_NE_M
        if time.monotonic() > deadline:
            raise SitlError("the vehicle did not settle at the start point")


def drift_start(gcs: GroundStation, spec: RunSpec, out_dir: Path) -> tuple[float, float]:
    """The drifting start: `prepare`, then wait, disarmed and in the mode it booted in,
    until the EKF has a position GUIDED and AUTO would take (EKF_STATUS_REPORT, about 40 s
    of vehicle time); where the vehicle then is. Its drift (velocity over the last
    `DRIFT_SPAN_S` of telemetry) and depth are said on the way."""
    prepare(gcs, spec, out_dir)
    gcs.wait("the EKF's position (EKF_STATUS_REPORT)", gcs.position_ok, 180.0 / spec.speedup + 60.0)
    # enough telemetry to measure the drift, counted on the vehicle's clock: the start is
    # then the same moment of the vehicle's at any speed-up
    t_fix = gcs.t_s
    gcs.wait(
        "the drift's telemetry",
        lambda: gcs.t_s >= t_fix + DRIFT_SPAN_S,
        DRIFT_SPAN_S / spec.speedup + 60.0,
    )
    gcs.request_origin(60.0)
    if gcs.armed:
        raise SitlError("the vehicle was armed before the start")
    t, n, e, d = gcs.samples[-1]
    speed, towards = drift_velocity(gcs.samples, DRIFT_SPAN_S)
    progress(
        out_dir,
        f"EKF position at {t:.1f} s, disarmed: at {n:.2f}, {e:.2f}, {d:.2f} m deep, "
        f"drifting {speed:.2f} m/s towards {towards:.0f} deg; EKF origin {gcs.origin}",
    )
    return n, e


def drift_velocity(
    samples: Sequence[tuple[float, float, float, float]], span_s: float
) -> tuple[float, float]:
    """Speed over ground (m/s) and the direction it goes towards (deg from north, 0-360)
    between the last sample and the first within `span_s` before it (0, 0 with fewer than
    two samples or no time between them)."""
    if len(samples) < 2:
        return 0.0, 0.0
    t1, n1, e1, _ = samples[-1]
    t0, n0, e0, _ = next(s for s in samples if s[0] >= t1 - span_s)
    if t1 <= t0:
        return 0.0, 0.0
    dn, de = n1 - n0, e1 - e0
    return math.hypot(dn, de) / (t1 - t0), math.degrees(math.atan2(de, dn)) % 360.0
