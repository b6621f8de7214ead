"""The autopilot's depth target for vertical-velocity setpoints (ArduSub GUIDED). Pure.

ArduSub does not run a bare vertical-velocity loop: AC_PosControl's `input_vel_accel_z`
moves a depth target with the commanded vz and the depth loop follows that target, so a
vz = 0 setpoint holds the depth against the buoyancy and a vz ramp is tracked without lag.
`DepthTarget` is that target: it moves with the last vz over vehicle time, never above the
surface and never more than `LEASH_M` from the vehicle (AC_PosControl limits its position
error the same way, so a target the vehicle cannot follow does not run away). The bridge's
GUIDED and the offline closed loop both use it, so they agree.
"""

from __future__ import annotations

from typing import Final

#: Largest distance (m) between the moving depth target and the vehicle's depth.
LEASH_M: Final = 1.0


class DepthTarget:
    """A depth target moving at `vel_down_m_s` (m/s, down) from `depth_m` at `t_s`."""

    def __init__(self, depth_m: float, t_s: float) -> None:
        self.depth_m = max(depth_m, 0.0)
        self.t_s = t_s
        self.vel_down_m_s = 0.0

    def advance(self, t_s: float, vehicle_depth_m: float) -> float:
        """Move the target to time `t_s` (vehicle time) and return it."""
        dt = t_s - self.t_s
        if dt > 0.0:
            self.depth_m += self.vel_down_m_s * dt
            self.t_s = t_s
        low = max(vehicle_depth_m - LEASH_M, 0.0)
        high = vehicle_depth_m + LEASH_M
        self.depth_m = min(max(self.depth_m, low), high)
        return self.depth_m

    def set_velocity(self, vel_down_m_s: float, t_s: float, vehicle_depth_m: float) -> None:
        """A new vz from `t_s` on (the target first moves with the old one up to then)."""
        self.advance(t_s, vehicle_depth_m)
        self.vel_down_m_s = vel_down_m_s
