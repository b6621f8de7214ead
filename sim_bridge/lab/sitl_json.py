"""The real-SITL harness with the Girona 500 as ArduSub's physics (`--model JSON`): the
run's scenario file, the physics process, and the ground truth read back from its log.

The physics (`selos-bridge physics`, docs/MODEL.md §13) runs the scenario's vehicle and
current; its `/sim/state` is about the scenario's origin, which is the SITL's home
(`--home`). The ground station asks ArduSub's EKF to take the same point as its origin
(SET_GPS_GLOBAL_ORIGIN, before the EKF sets one from its GPS), so the EKF's local NED, the
companion's and the ground truth's are one frame; `truth_samples` moves the ground truth into
the EKF's frame anyway, from the two origins, in case the EKF kept another.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any, Final

from companion.logs.reader import read_log
from companion.missions.geodesy import ned_from_geodetic
from sim_bridge.lab.sitl_missions import SitlMission

#: The scenario's origin: the SITL's home and the EKF origin asked for (Girona harbour).
HOME_LAT_DEG: Final = 41.9794
HOME_LON_DEG: Final = 2.8214
PHYSICS_PORT: Final = 9002
ROOT: Final = Path(__file__).resolve().parents[2]
#: ArduSub's parameters for the Girona 500 (docs/MODEL.md §13.5).
GIRONA500_PARM: Final = ROOT / "missions" / "ardusub" / "girona500.parm"


def scenario_text(
    mission: SitlMission, *, current_m_s: float, current_from_deg: float, noise_seed: int | None
) -> str:
    """A scenario (JSON is YAML) for the physics: the Girona 500 floating at the origin,
    heading north, in a constant current coming from `current_from_deg` (towards the opposite
    direction), the mission's waypoints (the physics does not fly them: they make the file a
    whole scenario, and `simulate` could run it)."""
    towards = (current_from_deg + 180.0) % 360.0
    data: dict[str, Any] = {
        "name": f"sitl_{mission.name}",
        "vehicle": "girona500",
        "origin": {"lat_deg": HOME_LAT_DEG, "lon_deg": HOME_LON_DEG},
        "initial": {"north_m": 0.0, "east_m": 0.0, "yaw_deg": 0.0},
        "current": {"speed_m_s": current_m_s, "direction_deg": towards},
        "waypoints_ned_m": [[0.0, 0.0], *[[n, e] for n, e in mission.waypoints_ne_m]],
        "guidance": {"speed_m_s": 1.0},
        "duration_s": 1000,
    }
    if noise_seed is not None:
        data["sim"] = {"noise_seed": noise_seed}
    return json.dumps(data, indent=1) + "\n"


def start_physics(
    scenario: Path, out_dir: Path, *, water_speed: bool = False
) -> subprocess.Popen[bytes]:
    """`selos-bridge physics` on UDP 9002 (in the run's network namespace), logging to
    `physics.mcap`, its output to `physics.log`."""
    cmd = [sys.executable, "-m", "sim_bridge.cli", "physics", str(scenario)]
    cmd += ["--port", str(PHYSICS_PORT), "--log", str(out_dir / "physics.mcap")]
    if water_speed:
        cmd.append("--water-speed")
    with (out_dir / "physics.log").open("w") as log:
        return subprocess.Popen(cmd, cwd=out_dir, stdout=log, stderr=subprocess.STDOUT)


def truth_samples(
    log: Path, ekf_origin: tuple[float, float] | None
) -> list[tuple[float, float, float, float]]:
    """(t_s, north_m, east_m, down_m) of the physics' `/sim/state`, in the EKF's local NED
    (about `ekf_origin`; None: the home)."""
    dn = de = 0.0
    if ekf_origin is not None:
        dn, de = ned_from_geodetic(ekf_origin[0], ekf_origin[1], HOME_LAT_DEG, HOME_LON_DEG)
    run = read_log(log)
    return [
        (m["t_s"], m["north_m"] - dn, m["east_m"] - de, m.get("down_m", 0.0))
        for _, m in run.topic("/sim/state")
    ]
