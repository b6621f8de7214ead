"""Local NED <-> geodetic, ArduPilot's flat earth about an origin (MAVLINK.md "Telemetry").

ArduPilot (`AP_Common/Location.cpp`) converts with a constant 0.011131884502145034 m per
1e-7 degree of latitude (`LOCATION_SCALING_FACTOR`) and the same times the longitude scale
``max(cos(lat), 0.01)`` per 1e-7 degree of longitude, where ``lat`` is the **mean of the two
latitudes** (`Location::get_distance_NE`, `Location::offset_latlng`). This module uses that
midpoint latitude too, so that positions agree with a real autopilot's LOCAL_POSITION_NED.

| quantity | formula |
|---|---|
| `north_m` | (lat - lat0) * K |
| `east_m` | wrap180(lon - lon0) * K * max(cos((lat + lat0) / 2), 0.01) |

with K = 111318.84502145034 m/deg. Both directions are closed-form (the inverse gets the
latitude first, hence the midpoint), so the two functions are inverses of each other up to
double-precision rounding of the degree values (< 2e-9 m anywhere on Earth). Longitudes wrap
across the antimeridian; heights are not converted (NED down = -altitude, the caller's job).

Accuracy against WGS-84: the error grows with the square of the distance from the origin,
about 1 cm at 1 km; fine for missions of a few kilometres.
"""

from __future__ import annotations

import math
from typing import Final

#: m per 1e-7 degree of latitude (ArduPilot `LOCATION_SCALING_FACTOR`).
LATLON_TO_M: Final = 0.011131884502145034
#: m per degree of latitude.
M_PER_DEG_LAT: Final = LATLON_TO_M * 1e7
#: Floor of the longitude scale (ArduPilot `Location::longitude_scale`): keeps east finite
#: near the poles, where the flat earth is meaningless anyway.
MIN_LONGITUDE_SCALE: Final = 0.01


def longitude_scale(lat_deg: float) -> float:
    """cos(lat), floored at `MIN_LONGITUDE_SCALE` (ArduPilot `Location::longitude_scale`)."""
    return max(math.cos(math.radians(lat_deg)), MIN_LONGITUDE_SCALE)


def _check_finite(name: str, value: float) -> float:
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return float(value)


def _check_lat(name: str, lat_deg: float) -> float:
    lat = _check_finite(name, lat_deg)
    if abs(lat) > 90.0:
        raise ValueError(f"{name} = {lat!r} deg is outside [-90, 90]")
    return lat


def _check_lon(name: str, lon_deg: float) -> float:
    lon = _check_finite(name, lon_deg)
    if abs(lon) > 180.0:
        raise ValueError(f"{name} = {lon!r} deg is outside [-180, 180]")
    return lon


def _wrapped_sum(a_deg: float, b_deg: float) -> float:
    """a + b wrapped into [-180, 180] with a single rounding (`math.fsum` of a, b and the
    turn), so that crossing the antimeridian costs no precision; |a + b| < 540 here."""
    total = math.fsum((a_deg, b_deg))
    if total > 180.0:
        return math.fsum((a_deg, b_deg, -360.0))
    if total < -180.0:
        return math.fsum((a_deg, b_deg, 360.0))
    return total


def ned_from_geodetic(
    lat_deg: float, lon_deg: float, origin_lat_deg: float, origin_lon_deg: float
) -> tuple[float, float]:
    """(north_m, east_m) of a point from the origin (ArduPilot `Location::get_distance_NE`).

    Raises `ValueError` for non-finite input, |lat| > 90 or |lon| > 180.
    """
    lat = _check_lat("lat_deg", lat_deg)
    lon = _check_lon("lon_deg", lon_deg)
    lat0 = _check_lat("origin_lat_deg", origin_lat_deg)
    lon0 = _check_lon("origin_lon_deg", origin_lon_deg)
    north_m = (lat - lat0) * M_PER_DEG_LAT
    d_lon = _wrapped_sum(lon, -lon0)
    east_m = d_lon * M_PER_DEG_LAT * longitude_scale(0.5 * (lat + lat0))
    return north_m, east_m


def geodetic_from_ned(
    north_m: float, east_m: float, origin_lat_deg: float, origin_lon_deg: float
) -> tuple[float, float]:
    """(lat_deg, lon_deg) of the point north_m, east_m from the origin (`offset_latlng`).

    The inverse of `ned_from_geodetic`. Raises `ValueError` for non-finite input, an origin
    outside the valid ranges, or an offset that leaves [-90, 90] degrees of latitude (the
    flat earth does not go over a pole). The longitude is wrapped into [-180, 180].
    """
    north = _check_finite("north_m", north_m)
    east = _check_finite("east_m", east_m)
    lat0 = _check_lat("origin_lat_deg", origin_lat_deg)
    lon0 = _check_lon("origin_lon_deg", origin_lon_deg)
    lat = lat0 + north / M_PER_DEG_LAT
    if abs(lat) > 90.0:
        raise ValueError(
            f"north_m = {north!r} from latitude {lat0!r} deg leaves [-90, 90] deg ({lat!r})"
        )
    d_lon = east / (M_PER_DEG_LAT * longitude_scale(0.5 * (lat + lat0)))
    if abs(d_lon) > 180.0:
        raise ValueError(f"east_m = {east!r} is more than half a turn of longitude")
    return lat, _wrapped_sum(lon0, d_lon)
