"""Radius schemes and the ELOS intersection: MODEL.md §7's table and R >= |y_e|."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.core.radius import (
    course_offset_rad,
    lambertw0,
    lookahead_from_radius,
    radius_exponential,
    radius_exponential_as_printed,
    radius_linear,
    radius_selos,
    radius_selos_continuous,
    selos_continuous_min_a,
)

Y = [0.5, 1, 2, 3, 5, 10, 20]
# MODEL.md §7, chi_d - alpha_k in degrees, R_min = 3, a = 1, d = 0.05, c = 0.01.
TABLE = {
    "linear": [-8.2, -14.5, -23.6, -30.0, -38.7, -50.3, -60.4],
    "exponential": [-8.4, -15.2, -25.6, -33.2, -44.2, -59.9, -74.2],
    "selos": [-9.6, -19.5, -41.8, -90, -90, -90, -90],
    "selos_continuous": [-9.6, -19.5, -41.9, -90, -90, -90, -90],
}
SCHEMES = {
    "linear": lambda y: radius_linear(y, 3.0),
    "exponential": lambda y: radius_exponential(y, 3.0, 0.05),
    "selos": lambda y: radius_selos(y, 3.0, 1.0),
    "selos_continuous": lambda y: radius_selos_continuous(y, 3.0, 1.0, 0.01),
}


@pytest.mark.parametrize("scheme", sorted(TABLE))
def test_reference_table_to_a_tenth_of_a_degree(scheme: str) -> None:
    for y, expected in zip(Y, TABLE[scheme]):
        radius = SCHEMES[scheme](y)
        angle = math.degrees(course_offset_rad(y, lookahead_from_radius(radius, y)))
        # "to 0.1 degree" (issue); all but one entry also agree to rounding
        # (see docs/PAPER_REPRODUCED.md)
        assert angle == pytest.approx(expected, abs=0.1), (scheme, y)


def test_linear_by_hand() -> None:
    # GIVEN R_min = 3, |y| = 0.5 WHEN R = 3.5 THEN Delta = sqrt(12), angle = -atan(0.5/sqrt 12)
    assert radius_linear(0.5, 3.0) == 3.5
    assert lookahead_from_radius(3.5, 0.5) == pytest.approx(math.sqrt(12.0))
    assert course_offset_rad(0.5, math.sqrt(12.0)) == pytest.approx(-math.atan(0.5 / math.sqrt(12)))


def test_delta_guard_gives_perpendicular_approach_not_nan() -> None:
    assert lookahead_from_radius(1.0, 2.0) == 0.0
    assert course_offset_rad(2.0, 0.0) == pytest.approx(-math.pi / 2)
    assert course_offset_rad(-2.0, 0.0) == pytest.approx(math.pi / 2)
    assert course_offset_rad(0.0, 0.0) == 0.0  # on the path with a zero circle: along it


@given(st.floats(min_value=0.0, max_value=1e3, allow_nan=False))
def test_lambertw_inverts_w_exp_w(z: float) -> None:
    w = lambertw0(z)
    assert w * math.exp(w) == pytest.approx(z, rel=1e-13, abs=1e-300)


def test_lambertw_rejects_negative() -> None:
    with pytest.raises(ValueError, match="z >= 0"):
        lambertw0(-0.1)


def test_exponential_starts_at_r_min_and_tends_to_abs_y() -> None:
    assert radius_exponential(0.0, 3.0, 0.05) == pytest.approx(3.0, rel=1e-12)
    assert radius_exponential(400.0, 3.0, 0.05) == pytest.approx(400.0, abs=1e-6)
    # the printed (26)-(28) start below R_min (MODEL.md §6): why the paper's Remark 2 caps d
    assert radius_exponential_as_printed(0.0, 3.0, 0.05) < 3.0


def test_selos_continuous_with_a_equal_one_misses_the_line() -> None:
    # MODEL.md §3: with a = 1, (30) gives R < |y| beyond R_min, deficit up to c/2.
    assert radius_selos_continuous(5.0, 3.0, 1.0, 0.01) < 5.0
    a_min = selos_continuous_min_a(3.0, 0.01)
    assert a_min == pytest.approx(1.0 + 0.01 / 6.0)
    assert radius_selos_continuous(5.0, 3.0, a_min, 0.01) >= 5.0


r_min = st.floats(min_value=0.05, max_value=50.0)
abs_y = st.floats(min_value=0.0, max_value=1e4)


@given(abs_y, r_min, st.floats(min_value=1.0, max_value=5.0))
def test_selos_radius_at_least_abs_y(y: float, r: float, a: float) -> None:
    assert radius_selos(y, r, a) >= y


@given(abs_y, r_min, st.floats(min_value=1e-4, max_value=5.0), st.floats(0.0, 3.0))
def test_continuous_selos_radius_at_least_abs_y_for_admissible_gains(
    y: float, r: float, c: float, extra: float
) -> None:
    a = selos_continuous_min_a(r, c) + extra
    assert radius_selos_continuous(y, r, a, c) >= y * (1 - 1e-12)


@given(abs_y, r_min, st.floats(min_value=1e-3, max_value=2.0))
@settings(max_examples=200)
def test_linear_and_exponential_radius_at_least_abs_y(y: float, r: float, d: float) -> None:
    assert radius_linear(y, r) >= y
    assert radius_exponential(y, r, d) >= y * (1 - 1e-12)
