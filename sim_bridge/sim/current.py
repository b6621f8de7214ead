"""Ocean current models (MODEL.md §1: direction = where the water flows towards).

A constant current, optionally with a slow seeded variation of speed and direction: a sum
of a few low-frequency sinusoids whose phases and frequency ratios come from the seed.
It is a pure function of time, so runs are reproducible and the simulator stays
stateless about it (Fossen 2011 §8.3 models slowly varying currents as bounded
low-frequency processes; this is a deterministic stand-in for one).
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

#: Number of sinusoids in the variation: enough to look irregular, cheap to evaluate.
_COMPONENTS = 3


@dataclass(frozen=True, slots=True)
class CurrentModel:
    """Current over ground, NED.

    | name | unit | meaning |
    |---|---|---|
    | speed_m_s | m/s | mean speed V_c |
    | direction_rad | rad | mean direction beta_c, towards, clockwise from north |
    | speed_amplitude_m_s | m/s | peak deviation of the speed (0: constant) |
    | direction_amplitude_rad | rad | peak deviation of the direction |
    | period_s | s | period of the slowest component |
    | seed | 1 | phases and frequencies of the variation |
    """

    speed_m_s: float = 0.0
    direction_rad: float = 0.0
    speed_amplitude_m_s: float = 0.0
    direction_amplitude_rad: float = 0.0
    period_s: float = 120.0
    seed: int = 0
    _terms: tuple[tuple[float, float, float, float], ...] = field(
        init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        rng = random.Random(self.seed)
        omega0 = 2.0 * math.pi / self.period_s
        terms = []
        for k in range(_COMPONENTS):
            omega = omega0 * (1.0 + k * (0.6 + 0.8 * rng.random()))
            # weights 1, 1/2, 1/4 normalised below so that the peak stays within amplitude
            weight = 0.5**k / (2.0 - 0.5 ** (_COMPONENTS - 1))
            terms.append((omega, weight, rng.uniform(0, 2 * math.pi), rng.uniform(0, 2 * math.pi)))
        object.__setattr__(self, "_terms", tuple(terms))

    @property
    def varies(self) -> bool:
        return self.speed_amplitude_m_s > 0.0 or self.direction_amplitude_rad > 0.0

    def speed_direction_at(self, t_s: float) -> tuple[float, float]:
        """(speed m/s >= 0, direction rad) at time t."""
        if not self.varies:
            return self.speed_m_s, self.direction_rad
        ds = 0.0
        dd = 0.0
        for omega, weight, phase_s, phase_d in self._terms:
            ds += weight * math.sin(omega * t_s + phase_s)
            dd += weight * math.sin(omega * t_s + phase_d)
        speed = max(self.speed_m_s + self.speed_amplitude_m_s * ds, 0.0)
        return speed, self.direction_rad + self.direction_amplitude_rad * dd

    def ned_at(self, t_s: float) -> tuple[float, float]:
        """(V_N, V_E) in m/s at time t (MODEL.md §1)."""
        speed, direction = self.speed_direction_at(t_s)
        return speed * math.cos(direction), speed * math.sin(direction)
