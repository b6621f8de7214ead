"""companion.missions.geodesy: ArduPilot's flat earth about an origin, and its inverse."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.missions.geodesy import (
    LATLON_TO_M,
    M_PER_DEG_LAT,
    MIN_LONGITUDE_SCALE,
    geodetic_from_ned,
    longitude_scale,
    ned_from_geodetic,
)

#: One 1e-7 degree step of latitude in metres (ArduPilot LOCATION_SCALING_FACTOR).
STEP_M = 0.011131884502145034

latitudes = st.floats(min_value=-89.0, max_value=89.0)
longitudes = st.floats(min_value=-180.0, max_value=180.0)
offsets_m = st.floats(min_value=-50_000.0, max_value=50_000.0)


def test_constants_are_ardupilots() -> None:
    assert LATLON_TO_M == STEP_M
    assert abs(M_PER_DEG_LAT - 111_318.84502145034) <= 1e-9


def test_the_origin_maps_to_zero() -> None:
    assert ned_from_geodetic(41.9794, 2.8214, 41.9794, 2.8214) == (0.0, 0.0)
    assert geodetic_from_ned(0.0, 0.0, 41.9794, 2.8214) == (41.9794, 2.8214)


def test_a_hundred_steps_north_is_a_hundred_times_the_scaling_factor() -> None:
    # GIVEN 1e-5 deg = 100 steps of latitude north of the origin
    north_m, east_m = ned_from_geodetic(41.97941, 2.8214, 41.9794, 2.8214)
    # THEN north = 100 * 0.011131884502145034 m, east = 0
    assert north_m == pytest.approx(100 * STEP_M, abs=1e-9)
    assert east_m == 0.0


def test_longitude_is_scaled_by_cos_of_the_mean_latitude() -> None:
    # At the equator one degree of longitude is one degree of latitude long.
    assert ned_from_geodetic(0.0, 1.0, 0.0, 0.0) == pytest.approx((0.0, M_PER_DEG_LAT))
    # At 60 deg it is half as long: cos(60 deg) = 0.5.
    assert ned_from_geodetic(60.0, 1.0, 60.0, 0.0)[1] == pytest.approx(0.5 * M_PER_DEG_LAT)
    # From the equator to 60 deg north the scale is cos(30 deg), ArduPilot's midpoint rule.
    north_m, east_m = ned_from_geodetic(60.0, 1.0, 0.0, 0.0)
    assert north_m == pytest.approx(60.0 * M_PER_DEG_LAT)
    assert east_m == pytest.approx(math.sqrt(3.0) / 2.0 * M_PER_DEG_LAT)


def test_longitude_scale_is_floored_near_the_poles() -> None:
    assert longitude_scale(90.0) == MIN_LONGITUDE_SCALE
    assert longitude_scale(-89.9) == MIN_LONGITUDE_SCALE
    assert longitude_scale(0.0) == 1.0


def test_east_and_west_of_the_antimeridian_are_neighbours() -> None:
    # GIVEN an origin 1e-4 deg west of the antimeridian at the equator and a point 1e-4 east
    north_m, east_m = ned_from_geodetic(0.0, -179.9999, 0.0, 179.9999)
    # THEN the point is 2e-4 deg = 2000 steps east, not 359.9998 deg west
    assert north_m == 0.0
    assert east_m == pytest.approx(2000 * STEP_M, rel=1e-9)
    lat_deg, lon_deg = geodetic_from_ned(0.0, 2000 * STEP_M, 0.0, 179.9999)
    assert lat_deg == 0.0
    assert lon_deg == pytest.approx(-179.9999, abs=1e-12)


def test_paper_waypoint_hand_checked() -> None:
    # (10 m N, 5 m E) of (41.9794, 2.8214): dlat = 10 / K; dlon = 5 / (K cos(mid lat)).
    lat_deg, lon_deg = geodetic_from_ned(10.0, 5.0, 41.9794, 2.8214)
    d_lat = 10.0 / M_PER_DEG_LAT
    mid = math.radians(41.9794 + 0.5 * d_lat)
    assert lat_deg == pytest.approx(41.9794 + d_lat, abs=1e-12)
    assert lon_deg == pytest.approx(2.8214 + 5.0 / (M_PER_DEG_LAT * math.cos(mid)), abs=1e-12)
    assert d_lat == pytest.approx(8.98320495e-5, rel=1e-8)


@given(
    st.floats(min_value=-80.0, max_value=80.0),
    st.floats(min_value=-120.0, max_value=120.0),
    offsets_m,
    offsets_m,
)
def test_ned_round_trip_to_a_nanometre(
    lat0: float, lon0: float, north_m: float, east_m: float
) -> None:
    # Below |lon| = 128 deg doubles are 1.4e-14 deg apart, so storing a degree value rounds
    # by at most 0.8 nm: the two conversions are inverses to 1e-9 m. (50 km east at 80 deg
    # is 2.6 deg of longitude, so every point here stays below 128 deg.)
    lat, lon = geodetic_from_ned(north_m, east_m, lat0, lon0)
    north2, east2 = ned_from_geodetic(lat, lon, lat0, lon0)
    assert abs(north2 - north_m) <= 1e-9
    assert abs(east2 - east_m) <= 1e-9


@given(latitudes, longitudes, offsets_m, offsets_m)
def test_ned_round_trip_everywhere_within_the_double_quantum(
    lat0: float, lon0: float, north_m: float, east_m: float
) -> None:
    # Near +-180 deg the spacing of doubles is 2.8e-14 deg (3.2 nm at the equator), so a
    # longitude cannot be stored closer than 1.6 nm: the bound there is 2e-9 m.
    lat, lon = geodetic_from_ned(north_m, east_m, lat0, lon0)
    north2, east2 = ned_from_geodetic(lat, lon, lat0, lon0)
    assert abs(north2 - north_m) <= 2e-9
    assert abs(east2 - east_m) <= 2e-9


@given(latitudes, longitudes, offsets_m, offsets_m)
def test_geodetic_round_trip(lat0: float, lon0: float, north_m: float, east_m: float) -> None:
    lat, lon = geodetic_from_ned(north_m, east_m, lat0, lon0)
    lat2, lon2 = geodetic_from_ned(*ned_from_geodetic(lat, lon, lat0, lon0), lat0, lon0)
    # Back to within the spacing of doubles at the largest latitude / longitude
    # (1.4e-14 / 2.8e-14 deg, 1.6 / 3.2 nm).
    assert abs(lat2 - lat) <= math.ulp(90.0)
    assert abs(lon2 - lon) <= math.ulp(180.0) or abs(lon2 - lon) == 360.0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((math.nan, 0.0, 0.0, 0.0), "lat_deg must be finite, got nan"),
        ((0.0, math.inf, 0.0, 0.0), "lon_deg must be finite, got inf"),
        ((90.5, 0.0, 0.0, 0.0), r"lat_deg = 90.5 deg is outside \[-90, 90\]"),
        ((0.0, 0.0, -91.0, 0.0), r"origin_lat_deg = -91.0 deg is outside \[-90, 90\]"),
        ((0.0, 0.0, 0.0, 180.5), r"origin_lon_deg = 180.5 deg is outside \[-180, 180\]"),
    ],
)
def test_ned_from_geodetic_rejects_bad_input(
    args: tuple[float, float, float, float], message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        ned_from_geodetic(*args)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((math.nan, 0.0, 0.0, 0.0), "north_m must be finite, got nan"),
        ((0.0, -math.inf, 0.0, 0.0), "east_m must be finite, got -inf"),
        ((0.0, 0.0, 95.0, 0.0), r"origin_lat_deg = 95.0 deg is outside"),
        ((2.0 * M_PER_DEG_LAT, 0.0, 89.0, 0.0), r"leaves \[-90, 90\] deg"),
        ((0.0, 200.0 * M_PER_DEG_LAT, 0.0, 0.0), "more than half a turn of longitude"),
    ],
)
def test_geodetic_from_ned_rejects_bad_input(
    args: tuple[float, float, float, float], message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        geodetic_from_ned(*args)
