"""The Girona 500's thrusters as ArduSub's SimpleROV-3 frame drives them (docs/MODEL.md §13.2).
Pure.

ArduSub's FRAME_CONFIG 4 (AP_Motors6DOF.cpp, SUB_FRAME_SIMPLEROV_3) mixes three motors:

| motor | servo channel | yaw factor | throttle factor | forward factor | here |
|---|---|---|---|---|---|
| 1 | 1 | -1 | 0 | +1 | horizontal, starboard (y = +d), pushes ahead |
| 2 | 2 | +1 | 0 | +1 | horizontal, port (y = -d), pushes ahead |
| 3 | 3 | 0 | -1 | 0 | vertical, pushes down |

and writes thrust t in [-1, 1] as PWM 1500 + 400 t (MOT_PWM_MIN 1100, MOT_PWM_MAX 1900,
`calc_thrust_to_pwm`), t = MOT_n_DIRECTION x (mix). So with every direction +1, positive yaw
(nose to starboard) drives motor 2 ahead and motor 1 astern, and a climb (throttle up) drives
motor 3 below 1500: pushing up.

Each thruster's curve (`ThrusterCurve`): no thrust within `deadband_us` of `neutral_us` (the
ESC's dead zone, and a PWM of 0 from a disabled channel), then linear up to `max_thrust_n` at
the end of the range, clipped beyond it; `direction` -1 is a thruster mounted (or wired) the
other way round. The forces (body axes, NED; the vehicle file's tau_X, tau_N and tau_Z):

    tau_X = F1 + F2        tau_N = d (F2 - F1)        tau_Z = F3 (down positive)

The maxima come from the vehicle file: F_h = tau_x_max / 2 per horizontal thruster, the lever
arm d = tau_n_max / tau_x_max (so both limits are reached, one at a time: |tau_X| / tau_x_max
+ |tau_N| / tau_n_max <= 1), and F_v = tau_z_max.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

from sim_bridge.sim.vehicle import VehicleParams

#: ArduSub's neutral and range (MOT_PWM_MIN / MOT_PWM_MAX defaults) [us].
NEUTRAL_US: Final = 1500
PWM_MIN_US: Final = 1100
PWM_MAX_US: Final = 1900
#: The dead zone of a typical underwater thruster ESC about neutral (BlueRobotics' Basic ESC:
#: 1475-1525 us) [us].
DEADBAND_US: Final = 25
#: Servo channel (0-based) of motors 1, 2, 3: ArduSub's defaults (SERVOn_FUNCTION 33, 34, 35).
CHANNELS: Final = (0, 1, 2)


@dataclass(frozen=True, slots=True)
class ThrusterCurve:
    """PWM to thrust of one thruster (module docstring).

    | name | unit | meaning |
    |---|---|---|
    | max_thrust_n | N | thrust at either end of the range |
    | deadband_us | us | no thrust within this of neutral |
    | neutral_us, min_us, max_us | us | neutral and the ends of the range |
    | direction | 1 | +1: PWM above neutral pushes along the thruster's axis; -1: against |
    """

    max_thrust_n: float
    deadband_us: float = DEADBAND_US
    neutral_us: float = NEUTRAL_US
    min_us: float = PWM_MIN_US
    max_us: float = PWM_MAX_US
    direction: int = 1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_thrust_n) and self.max_thrust_n > 0.0):
            raise ValueError(f"max_thrust_n must be > 0, got {self.max_thrust_n!r}")
        if self.direction not in (1, -1):
            raise ValueError(f"direction must be 1 or -1, got {self.direction!r}")
        if not (
            self.deadband_us >= 0.0
            and self.min_us < self.neutral_us - self.deadband_us
            and self.neutral_us + self.deadband_us < self.max_us
        ):
            raise ValueError(
                f"need min_us < neutral_us - deadband_us and neutral_us + deadband_us < max_us, "
                f"got {self.min_us}, {self.neutral_us}, {self.deadband_us}, {self.max_us}"
            )

    def thrust_n(self, pwm_us: float) -> float:
        """The thrust at `pwm_us` (N, along the thruster's axis)."""
        if pwm_us <= 0.0:
            return 0.0  # a disabled channel: no signal, no thrust
        offset = pwm_us - self.neutral_us
        band = self.deadband_us
        if offset > band:
            span = self.max_us - self.neutral_us - band
            fraction = min((offset - band) / span, 1.0)
        elif offset < -band:
            span = self.neutral_us - band - self.min_us
            fraction = max((offset + band) / span, -1.0)
        else:
            return 0.0
        return self.direction * fraction * self.max_thrust_n


@dataclass(slots=True)  # not frozen: PERFORMANCE_NOTE
class Forces:
    """The thrusters' forces on the vehicle (body axes) and each thruster's thrust.

    PERFORMANCE_NOTE: a plain slots dataclass, one per frame (STYLE.md practice 2)."""

    tau_x_n: float
    tau_n_nm: float
    tau_z_n: float
    thrust_n: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class SimpleRov3:
    """The three thrusters and where they sit (module docstring)."""

    starboard: ThrusterCurve
    port: ThrusterCurve
    vertical: ThrusterCurve
    lever_arm_m: float
    channels: tuple[int, int, int] = CHANNELS

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lever_arm_m) and self.lever_arm_m > 0.0):
            raise ValueError(f"lever_arm_m must be > 0, got {self.lever_arm_m!r}")

    def forces(self, pwm_us: tuple[int, ...]) -> Forces:
        """The forces of one frame's servo outputs (channels beyond the packet: no thrust)."""
        c1, c2, c3 = self.channels
        n = len(pwm_us)
        f1 = self.starboard.thrust_n(pwm_us[c1] if c1 < n else 0)
        f2 = self.port.thrust_n(pwm_us[c2] if c2 < n else 0)
        f3 = self.vertical.thrust_n(pwm_us[c3] if c3 < n else 0)
        return Forces(f1 + f2, self.lever_arm_m * (f2 - f1), f3, (f1, f2, f3))


def girona500_thrusters(
    vp: VehicleParams,
    *,
    deadband_us: float = DEADBAND_US,
    directions: tuple[int, int, int] = (1, 1, 1),
) -> SimpleRov3:
    """The SimpleROV-3 layout sized from a vehicle file's limits (module docstring)."""
    horizontal = vp.tau_x_max_n / 2.0
    d1, d2, d3 = directions
    return SimpleRov3(
        starboard=ThrusterCurve(horizontal, deadband_us=deadband_us, direction=d1),
        port=ThrusterCurve(horizontal, deadband_us=deadband_us, direction=d2),
        vertical=ThrusterCurve(vp.tau_z_max_n, deadband_us=deadband_us, direction=d3),
        lever_arm_m=vp.tau_n_max_nm / vp.tau_x_max_n,
    )
