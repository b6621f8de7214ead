"""The bridge's parameters, as the MAVLink parameter protocol shows them. Pure.

Parameter names, units and types are the wire's (ArduSub's where ArduSub has the parameter),
so ground stations read and set them like a real vehicle's; the accessors of
`ParamTable` turn them into SI for the rest of the bridge.

| name | unit | default | range | meaning |
|---|---|---|---|---|
| SYSID_THISMAV | - | 1 | read-only | the vehicle's system id |
| SYSID_MYGCS | - | 255 | 1..255 | GCS whose heartbeats the GCS failsafe watches |
| FS_GCS_ENABLE | - | 0 | 0..1 | 1: disarm 5 s after its heartbeats stop (once seen) |
| WPNAV_RADIUS | cm | scenario | 5..1000 | AUTO acceptance radius |
| WPNAV_SPEED | cm/s | scenario | 5..500 | AUTO speed (DO_CHANGE_SPEED overrides per leg) |
| WPNAV_SPEED_UP | cm/s | 250 | 10..1000 | fastest ascent in AUTO / GUIDED (AC_WPNav default) |
| WPNAV_SPEED_DN | cm/s | 150 | 10..500 | fastest descent in AUTO / GUIDED (AC_WPNav default) |
| GUID_TIMEOUT | s | 3 | 0.1..30 | GUIDED velocity timeout (then velocity 0) |
| GUID_ATT_TIMEOUT | s | 1 | 0.1..30 | GUIDED attitude timeout (then hold heading) |
| SIM_CURRENT_SPD | m/s | scenario | 0..5 | current speed (setting it: constant current) |
| SIM_CURRENT_DIR | deg | scenario | -360..360 | current direction, towards, clockwise from north |
| FRAME_CONFIG | - | 4 | read-only | ArduSub's frame: SimpleROV-3, no lateral thrust |
| ARSPD_TYPE | - | 13 | read-only | NMEA water speed: VFR_HUD airspeed is through the water |

"scenario": the acceptance radius and speed of the scenario's guidance, its current.

FRAME_CONFIG and ARSPD_TYPE say what a companion reading them (`companion.run.autosetup`)
needs to know about the simulated vehicle, with ArduSub's values: the paper's Girona 500
has two horizontal thrusters for surge and yaw and a vertical one (ArduSub's SimpleROV-3),
and the simulator knows the speed through the water it puts in VFR_HUD's airspeed, as an
ArduSub with a water-speed log (ARSPD_TYPE 13, NMEA water speed) sends that log's reading.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Final

from sim_bridge.mavlink.types import ParamValue

#: Longest parameter name on the wire (PARAM_VALUE.param_id is char[16]).
MAX_NAME_LENGTH: Final = 16
#: cm (ArduPilot's unit for WPNAV_*) per m.
CM_PER_M: Final = 100.0
#: ArduSub's FRAME_CONFIG of a frame with surge, yaw and vertical thrusters (SimpleROV-3).
FRAME_CONFIG_SIMPLEROV_3: Final = 4
#: ArduPilot's ARSPD_TYPE of a sensor of the speed through the water (NMEA water speed).
ARSPD_TYPE_NMEA_WATER_SPEED: Final = 13


class ParamType(enum.IntEnum):
    """MAV_PARAM_TYPE values used here."""

    UINT8 = 1
    INT8 = 2
    INT16 = 4
    INT32 = 6
    REAL32 = 9

    @property
    def is_integer(self) -> bool:
        return self is not ParamType.REAL32


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One parameter: wire name, type, default, inclusive range and unit."""

    name: str
    param_type: ParamType
    default: float
    minimum: float
    maximum: float
    unit: str
    description: str
    read_only: bool = False

    def __post_init__(self) -> None:
        if not (0 < len(self.name) <= MAX_NAME_LENGTH and self.name.isascii()):
            raise ValueError(f"parameter name {self.name!r} must be 1..16 ASCII characters")
        if not (self.minimum <= self.default <= self.maximum):
            raise ValueError(
                f"{self.name}: default {self.default!r} outside [{self.minimum}, {self.maximum}]"
            )


def bridge_param_specs(
    *,
    acceptance_radius_m: float,
    speed_m_s: float,
    current_speed_m_s: float,
    current_direction_rad: float,
    sysid: int = 1,
) -> tuple[ParamSpec, ...]:
    """The parameter set, with the defaults taken from the scenario."""
    direction_deg = math.degrees(current_direction_rad) % 360.0
    return (
        ParamSpec("SYSID_THISMAV", ParamType.INT16, sysid, 1, 255, "", "vehicle system id", True),
        ParamSpec("SYSID_MYGCS", ParamType.INT16, 255, 1, 255, "", "GCS system id"),
        ParamSpec("FS_GCS_ENABLE", ParamType.INT8, 0, 0, 1, "", "GCS failsafe (1: disarm)"),
        ParamSpec(
            "WPNAV_RADIUS",
            ParamType.REAL32,
            _clamp(round(acceptance_radius_m * CM_PER_M, 3), 5.0, 1000.0),
            5.0,
            1000.0,
            "cm",
            "AUTO waypoint radius",
        ),
        ParamSpec(
            "WPNAV_SPEED",
            ParamType.REAL32,
            _clamp(round(speed_m_s * CM_PER_M, 3), 5.0, 500.0),
            5.0,
            500.0,
            "cm/s",
            "AUTO speed",
        ),
        ParamSpec("WPNAV_SPEED_UP", ParamType.REAL32, 250.0, 10.0, 1000.0, "cm/s", "ascent speed"),
        ParamSpec("WPNAV_SPEED_DN", ParamType.REAL32, 150.0, 10.0, 500.0, "cm/s", "descent speed"),
        ParamSpec("GUID_TIMEOUT", ParamType.REAL32, 3.0, 0.1, 30.0, "s", "velocity timeout"),
        ParamSpec("GUID_ATT_TIMEOUT", ParamType.REAL32, 1.0, 0.1, 30.0, "s", "attitude timeout"),
        ParamSpec(
            "SIM_CURRENT_SPD",
            ParamType.REAL32,
            _clamp(current_speed_m_s, 0.0, 5.0),
            0.0,
            5.0,
            "m/s",
            "current speed",
        ),
        ParamSpec(
            "SIM_CURRENT_DIR",
            ParamType.REAL32,
            direction_deg,
            -360.0,
            360.0,
            "deg",
            "current direction (towards)",
        ),
        ParamSpec(
            "FRAME_CONFIG",
            ParamType.INT8,
            FRAME_CONFIG_SIMPLEROV_3,
            0,
            7,
            "",
            "frame: SimpleROV-3 (no lateral thrust)",
            True,
        ),
        ParamSpec(
            "ARSPD_TYPE",
            ParamType.INT8,
            ARSPD_TYPE_NMEA_WATER_SPEED,
            0,
            100,
            "",
            "airspeed sensor: NMEA water speed",
            True,
        ),
    )


def _clamp(value: float, low: float, high: float) -> float:
    return min(max(value, low), high)


class ParamTable:
    """Values by name, in wire units; `set` validates; accessors give SI values."""

    def __init__(self, specs: Sequence[ParamSpec], values: Mapping[str, float] | None = None):
        self._specs = tuple(specs)
        self._index = {spec.name: i for i, spec in enumerate(self._specs)}
        if len(self._index) != len(self._specs):
            raise ValueError("duplicate parameter names")
        self._values = {spec.name: float(spec.default) for spec in self._specs}
        for name, value in (values or {}).items():
            error = self.set(name, value)[1]
            if error is not None:
                raise ValueError(error)

    @property
    def count(self) -> int:
        return len(self._specs)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(spec.name for spec in self._specs)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def index_of(self, name: str) -> int | None:
        return self._index.get(name)

    def value_message(self, name: str) -> ParamValue:
        i = self._index[name]
        spec = self._specs[i]
        return ParamValue(name, self._values[name], int(spec.param_type), self.count, i)

    def value_message_at(self, index: int) -> ParamValue | None:
        if not 0 <= index < self.count:
            return None
        return self.value_message(self._specs[index].name)

    def all_values(self) -> list[ParamValue]:
        return [self.value_message(spec.name) for spec in self._specs]

    def set(self, name: str, value: float) -> tuple[bool, str | None]:
        """Set `name` to `value` (wire units). Returns (changed, error message or None).

        Integer parameters are rounded; out-of-range, non-finite and read-only values are
        refused with a one-line reason and leave the value unchanged.
        """
        i = self._index.get(name)
        if i is None:
            return False, f"unknown parameter {name!r}"
        spec = self._specs[i]
        if spec.read_only:
            return False, f"{name} is read-only in the bridge"
        if not math.isfinite(value):
            return False, f"{name}: {value!r} is not a finite number"
        v = float(round(value)) if spec.param_type.is_integer else float(value)
        if not spec.minimum <= v <= spec.maximum:
            return (
                False,
                f"{name}: {value:g} outside [{spec.minimum:g}, {spec.maximum:g}] {spec.unit}",
            )
        changed = v != self._values[name]
        self._values[name] = v
        return changed, None

    # --- SI views ------------------------------------------------------------------------------

    @property
    def acceptance_radius_m(self) -> float:
        return self._values["WPNAV_RADIUS"] / CM_PER_M

    @property
    def auto_speed_m_s(self) -> float:
        return self._values["WPNAV_SPEED"] / CM_PER_M

    @property
    def speed_up_m_s(self) -> float:
        return self._values["WPNAV_SPEED_UP"] / CM_PER_M

    @property
    def speed_down_m_s(self) -> float:
        return self._values["WPNAV_SPEED_DN"] / CM_PER_M

    @property
    def velocity_timeout_s(self) -> float:
        return self._values["GUID_TIMEOUT"]

    @property
    def attitude_timeout_s(self) -> float:
        return self._values["GUID_ATT_TIMEOUT"]

    @property
    def current_speed_m_s(self) -> float:
        return self._values["SIM_CURRENT_SPD"]

    @property
    def current_direction_rad(self) -> float:
        return math.radians(self._values["SIM_CURRENT_DIR"])

    @property
    def gcs_sysid(self) -> int:
        return int(self._values["SYSID_MYGCS"])

    @property
    def gcs_failsafe_enabled(self) -> bool:
        return self._values["FS_GCS_ENABLE"] >= 1.0
