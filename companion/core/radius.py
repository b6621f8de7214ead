"""Enclosure radius schemes of the ELOS family and the circle–line intersection.

References
----------
- Fossen, Breivik, Skjetne (2003): enclosure-based LOS, paper (22)–(24).
- Moreira, Fossen, Guedes Soares (2007): linearly varying radius, paper (25).
- Khaled, Chalhoub (2013): exponentially varying radius, paper (26)–(28).
- The paper's switching SELOS (29) and its continuous form (30).
- MODEL.md §3 and §6 for the corrections: (25) as R_min + |y_e|, the re-derived closed
  form of (26)–(28), atan2 in (24), and the admissibility bound of (30).

All functions take |y_e| in metres and return metres (radius) or radians (angle).
"""

from __future__ import annotations

import math

SQRT2 = math.sqrt(2.0)

#: Halley iterations for Lambert W; four reach machine precision for z in [0, 1e3]
#: from w0 = log1p(z) (MODEL.md §3). Two more cover larger z cheaply.
_LAMBERTW_ITERATIONS = 6


def lambertw0(z: float) -> float:
    """Principal branch W0 of the Lambert W function for z >= 0 (no scipy).

    Halley's iteration from w0 = log1p(z). Negative or non-finite z is outside what the
    exponential radius scheme produces; it raises ValueError.
    """
    if not (z >= 0.0) or math.isinf(z):
        raise ValueError(f"lambertw0 needs a finite z >= 0, got {z!r}")
    if z == 0.0:
        return 0.0
    w = math.log1p(z)
    for _ in range(_LAMBERTW_ITERATIONS):
        ew = math.exp(w)
        f = w * ew - z
        if f == 0.0:
            break
        wp1 = w + 1.0
        w_next = w - f / (ew * wp1 - (w + 2.0) * f / (2.0 * wp1))
        if w_next == w:
            break
        w = w_next
    return w


def radius_constant(r_min_m: float) -> float:
    """Constant-radius ELOS: R = R_min (paper §3)."""
    return r_min_m


def radius_linear(abs_y_m: float, r_min_m: float) -> float:
    """Linearly varying radius, MODEL.md §6 correction of paper (25): R = R_min + |y_e|."""
    return r_min_m + abs_y_m


def radius_exponential(abs_y_m: float, r_min_m: float, d_per_m: float) -> float:
    """Exponentially varying radius, re-derived closed form of paper (26)–(28), MODEL.md §3.

    R = |y| + (sqrt2/d) W((d R_min/sqrt2) exp(d (R_min - 2|y|)/sqrt2)),
    so that R(0) = R_min and R -> |y| as |y| grows.
    """
    exponent = d_per_m * (r_min_m - 2.0 * abs_y_m) / SQRT2
    # exp underflows to 0 for large |y|: then W(0) = 0 and R = |y| exactly (tangent circle).
    z = (d_per_m * r_min_m / SQRT2) * math.exp(min(exponent, 700.0))
    return abs_y_m + (SQRT2 / d_per_m) * lambertw0(z)


def radius_exponential_as_printed(abs_y_m: float, r_min_m: float, d_per_m: float) -> float:
    """Paper (26)–(28) as printed, with its stray `b` read as `d`.

    Kept only to draw the paper's Fig. 2 curve next to the corrected one; it gives
    R(0) < R_min (MODEL.md §6), so guidance never uses it.
    """
    r_min_prime = r_min_m * math.exp(-0.5 * d_per_m * r_min_m) / SQRT2  # (27)
    x_b_prime = (  # (28)
        lambertw0(r_min_prime * math.exp(-0.5 * SQRT2 * d_per_m * abs_y_m))
        + 0.5 * SQRT2 * d_per_m * abs_y_m
    ) / d_per_m
    return abs_y_m + SQRT2 * r_min_prime * math.exp(-d_per_m * x_b_prime)  # (26)


def radius_selos(abs_y_m: float, r_min_m: float, a: float) -> float:
    """Switching ELOS, paper (29): R_min inside R_min, a |y_e| outside (a >= 1)."""
    return r_min_m if abs_y_m < r_min_m else a * abs_y_m


def radius_selos_continuous(abs_y_m: float, r_min_m: float, a: float, c_m: float) -> float:
    """Continuous SELOS, paper (30): a sigmoid blend of R_min and a |y_e| of slope 1/c.

    R >= |y_e| for every |y_e| if a >= 1 + c/(2 R_min) (MODEL.md §3: sufficient, not
    necessary, so the validation is conservative);
    `selos_continuous_admissible` checks that bound.
    """
    offset = abs_y_m - r_min_m
    blend = (a * abs_y_m - r_min_m) * offset / (c_m + abs(offset))
    return r_min_m + 0.5 * (blend + a * abs_y_m - r_min_m)


def selos_continuous_min_a(r_min_m: float, c_m: float) -> float:
    """Smallest admissible `a` of paper (30): 1 + c/(2 R_min) (MODEL.md §3, §6)."""
    return 1.0 + c_m / (2.0 * r_min_m)


def lookahead_from_radius(radius_m: float, cross_track_m: float) -> float:
    """Delta = sqrt(max(R^2 - y_e^2, 0)): the guard of MODEL.md §3 keeps it real.

    Delta = 0 (no intersection, or a tangent circle) makes the course perpendicular to
    the path in `course_from_lookahead`, the shortest-path approach.
    """
    return math.sqrt(max(radius_m * radius_m - cross_track_m * cross_track_m, 0.0))


def course_offset_rad(cross_track_m: float, lookahead_m: float) -> float:
    """chi_d - alpha_k = atan2(-y_e, Delta): paper (24) with atan2 (MODEL.md §6)."""
    return math.atan2(-cross_track_m, lookahead_m)
