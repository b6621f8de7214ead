"""Navigation sensor noise like an INS aided by a DVL (docs/MODEL.md §8). Pure.

What the autopilot reports is the truth plus these errors (one sigma):

| channel | model | default |
|---|---|---|
| position north, east | wandering (Gauss-Markov, tau 100 s) + jitter (tau 1 s) | 0.10 m + 0.01 m |
| ground velocity north, east | white (DVL bottom track) | 0.01 m/s |
| heading | wandering (Gauss-Markov, tau 300 s) + white | 0.2 deg + 0.1 deg |
| yaw rate | white (gyro) | 0.1 deg/s |
| speed through the water | white (DVL water track) | 0.02 m/s |

The position jitter is not white: an INS integrates the DVL's velocity, so its position
output is smooth, and a 1 s correlated jitter of 0.01 m implies about 1.4 cm/s of velocity
error, the DVL's own level (white position jitter of 2 cm at 20 Hz would imply 0.4 m/s).

The errors are a function of the seed and the vehicle time only, not of how often or by
whom they are sampled: the correlated parts are generated on a fixed grid (1 s for the
wander, 0.05 s for the jitter) from the seed and interpolated linearly, the white parts are
drawn from a counter-based generator keyed on (seed, channel, time in ms). So the offline
loop (`simulate --noise-seed N`) and the bridge (`serve --noise-seed N`) see the same
errors at the same vehicle time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

#: Spacing of the wandering errors' grid (s).
GRID_S = 1.0
#: Spacing of the position jitter's grid (s).
JITTER_GRID_S = 0.05
_MASK64 = (1 << 64) - 1


@dataclass(frozen=True, slots=True)
class NoiseModel:
    """One-sigma values of the navigation errors (see the module's table)."""

    position_wander_m: float = 0.10
    position_wander_tau_s: float = 100.0
    position_jitter_m: float = 0.01
    position_jitter_tau_s: float = 1.0
    velocity_sigma_m_s: float = 0.01
    yaw_wander_rad: float = math.radians(0.2)
    yaw_wander_tau_s: float = 300.0
    yaw_jitter_rad: float = math.radians(0.1)
    yaw_rate_sigma_rad_s: float = math.radians(0.1)
    water_speed_sigma_m_s: float = 0.02

    def __post_init__(self) -> None:
        for name in (
            "position_wander_m",
            "position_jitter_m",
            "velocity_sigma_m_s",
            "yaw_wander_rad",
            "yaw_jitter_rad",
            "yaw_rate_sigma_rad_s",
            "water_speed_sigma_m_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        for name in ("position_wander_tau_s", "position_jitter_tau_s", "yaw_wander_tau_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class NavError:
    """The errors at one instant (added to the truth)."""

    north_m: float
    east_m: float
    vel_north_m_s: float
    vel_east_m_s: float
    yaw_rad: float
    yaw_rate_rad_s: float
    water_speed_m_s: float


def _splitmix64(x: int) -> int:
    x = (x + 0x9E3779B97F4A7C15) & _MASK64
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _MASK64
    return x ^ (x >> 31)


def _gauss(seed: int, channel: int, index: int) -> float:
    """A standard normal number that depends only on (seed, channel, index)."""
    key = _splitmix64((seed & _MASK64) ^ _splitmix64(channel * 0x100000001B3 + (index & _MASK64)))
    u1 = ((key >> 11) + 1) / 9007199254740993.0  # (0, 1]
    u2 = (_splitmix64(key) >> 11) / 9007199254740992.0  # [0, 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


# Channels of the counter-based generator.
_POS_N, _POS_E, _YAW, _VEL_N, _VEL_E, _JIT_N, _JIT_E, _JIT_YAW, _RATE, _WATER = range(10)


@dataclass(slots=True)
class NavNoise:
    """The seeded error processes of one vehicle (`error_at(t)` is deterministic)."""

    model: NoiseModel
    seed: int
    _grids: dict[int, list[float]] = field(default_factory=dict, repr=False)

    def _wander(
        self, channel: int, sigma: float, tau_s: float, t_s: float, grid_s: float = GRID_S
    ) -> float:
        """A first-order Gauss-Markov process on a grid, interpolated linearly."""
        if sigma == 0.0:
            return 0.0
        grid = self._grids.setdefault(channel, [])
        k = max(t_s, 0.0) / grid_s
        i = int(k)
        phi = math.exp(-grid_s / tau_s)
        drive = sigma * math.sqrt(1.0 - phi * phi)
        while len(grid) <= i + 1:
            n = len(grid)
            w = _gauss(self.seed, channel, n)
            grid.append(sigma * w if n == 0 else phi * grid[-1] + drive * w)
        frac = k - i
        return grid[i] + frac * (grid[i + 1] - grid[i])

    def error_at(self, t_s: float) -> NavError:
        m = self.model
        s = self.seed
        ms = round(t_s * 1000.0)
        jit = JITTER_GRID_S
        return NavError(
            north_m=self._wander(_POS_N, m.position_wander_m, m.position_wander_tau_s, t_s)
            + self._wander(_JIT_N, m.position_jitter_m, m.position_jitter_tau_s, t_s, jit),
            east_m=self._wander(_POS_E, m.position_wander_m, m.position_wander_tau_s, t_s)
            + self._wander(_JIT_E, m.position_jitter_m, m.position_jitter_tau_s, t_s, jit),
            vel_north_m_s=m.velocity_sigma_m_s * _gauss(s, _VEL_N, ms),
            vel_east_m_s=m.velocity_sigma_m_s * _gauss(s, _VEL_E, ms),
            yaw_rad=self._wander(_YAW, m.yaw_wander_rad, m.yaw_wander_tau_s, t_s)
            + m.yaw_jitter_rad * _gauss(s, _JIT_YAW, ms),
            yaw_rate_rad_s=m.yaw_rate_sigma_rad_s * _gauss(s, _RATE, ms),
            water_speed_m_s=m.water_speed_sigma_m_s * _gauss(s, _WATER, ms),
        )


def wrap_rad(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))
