"""The companion's settings as the parameters of its MAVLink component (compid 191).

A ground station lists, reads and sets them with the parameter protocol (mavlink.io
"Parameter Protocol"), per component: MAVProxy after `set target_component 191` (or
`vehicle 1:191`), QGroundControl from its broadcast PARAM_REQUEST_LIST (docs/MAVLINK.md
"Parameters"). Each parameter is one key of the configuration file:

| name | key | type | unit | values / range | takes effect |
|---|---|---|---|---|---|
| SEL_LAW | guidance.law | UINT8 | - | `LAWS`: 0 selos, 1 selos_continuous, 2 elos, ... | next leg |
| SEL_SPEED | guidance.speed_m_s | REAL32 | m/s | (0, 20] (U_d) | at once |
| SEL_RMIN | guidance.r_min_m | REAL32 | m | > 0 | at once |
| SEL_ACC_RAD | guidance.acceptance_radius_m | REAL32 | m | > 0 | at once |
| SEL_CRAB_SRC | guidance.crab_source | UINT8 | - | 0 current, 1 measured, 2 auto | next leg |
| SEL_VEL_SP | guidance.velocity_setpoint | UINT8 | - | 0 surge, 1 course, 2 path, ... | next leg |
| SEL_LEAD | link.max_lead_s | REAL32 | s | [0, 2]; 0: no delay compensation | at once |
| SEL_CUR_POL | currents.policy | UINT8 | - | 0 hold, 1 skip, 2 warn | at once |
| SEL_YAW_T | guidance.yaw_time_s | REAL32 | s | > 0; 0: none (null in the file) | at once |
| SEL_TOP_SPD | guidance.water_speed_max_m_s | REAL32 | m/s | > 0; 0: unbounded (null) | at once |
| SEL_YAW_RATE | guidance.yaw_rate_max_rad_s | REAL32 | rad/s | > 0; 0 null; -1 auto | at once |
| SEL_CRN_SPD | guidance.corner_speed_m_s | REAL32 | m/s | > 0; 0 null; -1 auto | at once |
| SEL_YAW_ACC | guidance.yaw_accel_max_rad_s2 | REAL32 | rad/s^2 | > 0; 0 null; -1 auto | at once |
| SEL_CRAB_TRN | guidance.sideslip_turn_rate_rad_s | REAL32 | rad/s | > 0; 0 null; -1 auto | now |

`LAWS`: 0 selos, 1 selos_continuous, 2 elos, 3 elos_linear, 4 elos_exponential, 5 llos,
6 ilos, 7 alos. `VELOCITY_SETPOINTS`: 0 surge, 1 course, 2 path, 3 auto.

`auto` (SEL_CRAB_SRC 2, SEL_VEL_SP 3, the defaults) is the configuration's `auto`: the
value the companion chose from the autopilot at start (`companion.run.autosetup`; said on
STATUSTEXT then). Setting it, or a value, after the start takes effect at the next leg as
the others of its row do; `auto` then means the start's choice again.

The four yaw-sized keys (SEL_YAW_RATE, SEL_YAW_ACC, SEL_CRN_SPD, SEL_CRAB_TRN) read -1
while `auto` (their default): the values then in use, from the autopilot's yaw limits and
the vehicle's own turns (companion/core/turning.py, `companion.run.turnsetup`), are the
read-only SEL_AU_YAWR, SEL_AU_YAWA, SEL_AU_CRN and SEL_AU_CTRN (`DERIVED`, 0: none), and
are said when they change. A PARAM_SET of a read-only one is answered with its value and a
warning.

Validation is the configuration file's (`companion.settings.config_from_data`): a new value
is put into the whole configuration's data (`companion.settings.config_to_data`) and the
tree is built again, so a value is refused exactly when the file would refuse it (SEL_RMIN below
what `a` and `c` allow for selos_continuous, a speed above 20 m/s, ...). A refused value
is answered with PARAM_VALUE carrying the unchanged value and a STATUSTEXT warning naming
the rule. Enumerations are integers (the position in the value list; a ground station may
send them C-cast, as ArduPilot does, or byte-wise, as MAVLink's PARAM_ENCODE_BYTEWISE says).

"At once": from the next navigation sample. "Next leg": the law, the crab source and the
setpoint mode change what the guidance steers by; switched mid-leg they would step the
course or the kind of setpoint, so the running guidance keeps them until its leg changes
(or until it is engaged again), while the at-once values reach it immediately.

Answers (as ArduPilot's GCS_Param): PARAM_REQUEST_LIST, all parameters in index order;
PARAM_REQUEST_READ by name or index, that one (an unknown name or index: no answer);
PARAM_SET, the parameter's PARAM_VALUE after the change or the refusal (an unknown name:
no answer, and a STATUSTEXT when the request was addressed to the companion alone).
PARAM_VALUE has no target, so every ground station on the link sees a change. Each carries
param_count (20) and the parameter's own param_index (ArduPilot sends -1 after PARAM_SET;
clients accept both). Requests are taken when addressed to (our sysid, 191) or broadcast
(target_component 0, as QGroundControl asks for every component's parameters at once).
MAVProxy asks a component for its parameters with MAVFTP first (`@PARAM/param.pck`); the
companion has no files, and answers every MAVFTP request addressed to it with a NAK
(UnknownCommand), so MAVProxy falls back to PARAM_REQUEST_LIST at once (unanswered, it
waits for two FTP timeouts, about 11 s).

Values set are kept in the parameter file (`companion.settings.write_param_file`), which
holds only what differs from the configuration file.
"""

from __future__ import annotations

import enum
import math
import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

from companion.core.feasibility import Policy
from companion.core.guidance_params import CrabSource, Law, VelocitySetpoint
from companion.errors import ConfigError
from companion.mavlink.encode import ftp_nak_message, param_value_message
from companion.mavlink.enums import MavParamType
from companion.mavlink.messages import (
    COMPANION_COMPONENT_ID,
    ParamSet,
    addressed_to,
    decode_param_request_read,
    decode_param_set,
    source_of,
)
from companion.run.engage import Level
from companion.settings import (
    AUTO,
    CompanionConfig,
    config_from_data,
    config_to_data,
    load_param_file,
    write_param_file,
)

#: The messages of the protocol a ground station sends (the autopilot's PARAM_VALUE is the
#: run loop's, for the autopilot's own parameters), and MAVFTP, which MAVProxy tries first
#: for a component's parameters (`@PARAM/param.pck`).
PARAM_REQUESTS: Final = frozenset(
    {"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET", "FILE_TRANSFER_PROTOCOL"}
)
#: The prefix every parameter of the companion has.
PREFIX: Final = "SEL_"


class Effect(enum.Enum):
    AT_ONCE = "at once"
    NEXT_LEG = "from the next leg"


@dataclass(frozen=True, slots=True)
class ParamDef:
    """One parameter (module docstring's table): `key` is (section, field) of the
    configuration; `choices` the value names of an enumeration, in wire order; `zero_is_null`
    says 0 on the wire is the file's null."""

    name: str
    key: tuple[str, str]
    unit: str
    effect: Effect
    choices: tuple[str, ...] | None = None
    zero_is_null: bool = False
    #: -1 on the wire is the file's `auto` (the yaw-sized keys)
    minus_one_is_auto: bool = False

    @property
    def path(self) -> str:
        return ".".join(self.key)

    @property
    def param_type(self) -> MavParamType:
        return MavParamType.REAL32 if self.choices is None else MavParamType.UINT8

    def describe(self, data_value: Any) -> str:
        """The value as a ground station sees it, with its name for an enumeration."""
        wire = self.to_wire(data_value)
        if self.choices is not None:
            return f"{wire:g} {data_value}"
        if data_value == AUTO:
            return f"{wire:g} (auto)"
        return f"{wire:g}" + (" (none)" if data_value is None else "")

    def to_wire(self, data_value: Any) -> float:
        """The value of the file's data (`to_data`) as PARAM_VALUE's float."""
        if self.choices is not None:
            return float(self.choices.index(data_value))
        if self.minus_one_is_auto and data_value == AUTO:
            return -1.0
        return 0.0 if data_value is None else float(data_value)

    def from_wire(self, sent: ParamSet) -> Any:
        """The file's data for a PARAM_SET; ValueError (one line naming the values allowed)
        for a value of the wrong kind."""
        if self.choices is not None:
            number = _integer(sent)
            if number is None or not 0 <= number < len(self.choices):
                listed = ", ".join(f"{i} {c}" for i, c in enumerate(self.choices))
                got = f"{sent.value:g}" if number is None else str(number)
                raise ValueError(f"expected one of {listed}, got {got}")
            return self.choices[number]
        if not math.isfinite(sent.value):
            raise ValueError(f"expected a finite number, got {sent.value!r}")
        value = _shortest_float32(sent.value)
        if self.minus_one_is_auto and value == -1.0:
            return AUTO
        return None if self.zero_is_null and value == 0.0 else value


#: The value lists of the enumerations, in wire order: pinned here rather than taken from
#: the enums, so that the numbers a ground station knows keep their meaning; a new member
#: goes at the end (a test checks that every list names its enum's members exactly).
LAWS: Final = (
    "selos", "selos_continuous", "elos", "elos_linear", "elos_exponential", "llos", "ilos",
    "alos",
)  # fmt: skip
CRAB_SOURCES: Final = ("current", "measured", AUTO)
VELOCITY_SETPOINTS: Final = ("surge", "course", "path", AUTO)
POLICIES: Final = ("hold", "skip", "warn")
#: Each enumeration parameter's enum type (for that test).
ENUMS: Final[dict[str, type[enum.Enum]]] = {
    "SEL_LAW": Law,
    "SEL_CRAB_SRC": CrabSource,
    "SEL_VEL_SP": VelocitySetpoint,
    "SEL_CUR_POL": Policy,
}

#: The parameters, in index order (module docstring).
PARAMS: Final[tuple[ParamDef, ...]] = (
    ParamDef("SEL_LAW", ("guidance", "law"), "", Effect.NEXT_LEG, LAWS),
    ParamDef("SEL_SPEED", ("guidance", "speed_m_s"), "m/s", Effect.AT_ONCE),
    ParamDef("SEL_RMIN", ("guidance", "r_min_m"), "m", Effect.AT_ONCE),
    ParamDef("SEL_ACC_RAD", ("guidance", "acceptance_radius_m"), "m", Effect.AT_ONCE),
    ParamDef("SEL_CRAB_SRC", ("guidance", "crab_source"), "", Effect.NEXT_LEG, CRAB_SOURCES),
    ParamDef(
        "SEL_VEL_SP",
        ("guidance", "velocity_setpoint"),
        "",
        Effect.NEXT_LEG,
        VELOCITY_SETPOINTS,
    ),
    ParamDef("SEL_LEAD", ("link", "max_lead_s"), "s", Effect.AT_ONCE),
    ParamDef("SEL_CUR_POL", ("currents", "policy"), "", Effect.AT_ONCE, POLICIES),
    ParamDef("SEL_YAW_T", ("guidance", "yaw_time_s"), "s", Effect.AT_ONCE, zero_is_null=True),
    ParamDef(
        "SEL_TOP_SPD",
        ("guidance", "water_speed_max_m_s"),
        "m/s",
        Effect.AT_ONCE,
        zero_is_null=True,
    ),
    ParamDef(
        "SEL_YAW_RATE",
        ("guidance", "yaw_rate_max_rad_s"),
        "rad/s",
        Effect.AT_ONCE,
        zero_is_null=True,
        minus_one_is_auto=True,
    ),
    ParamDef(
        "SEL_CRN_SPD",
        ("guidance", "corner_speed_m_s"),
        "m/s",
        Effect.AT_ONCE,
        zero_is_null=True,
        minus_one_is_auto=True,
    ),
    ParamDef(
        "SEL_YAW_ACC",
        ("guidance", "yaw_accel_max_rad_s2"),
        "rad/s^2",
        Effect.AT_ONCE,
        zero_is_null=True,
        minus_one_is_auto=True,
    ),
    ParamDef(
        "SEL_CRAB_TRN",
        ("guidance", "sideslip_turn_rate_rad_s"),
        "rad/s",
        Effect.AT_ONCE,
        zero_is_null=True,
        minus_one_is_auto=True,
    ),
)
#: The read-only parameters: the values the yaw-sized keys take while `auto`
#: (module docstring), in index order after `PARAMS`, by the guidance field each shows.
DERIVED: Final = (
    ("SEL_AU_YAWR", "yaw_rate_max_rad_s"),
    ("SEL_AU_YAWA", "yaw_accel_max_rad_s2"),
    ("SEL_AU_CRN", "corner_speed_m_s"),
    ("SEL_AU_CTRN", "sideslip_turn_rate_rad_s"),
)
#: Every parameter's name, in index order.
NAMES: Final = (*(d.name for d in PARAMS), *(name for name, _ in DERIVED))

#: The guidance fields the running guidance keeps until its leg changes.
NEXT_LEG_GUIDANCE_FIELDS: Final = tuple(
    d.key[1] for d in PARAMS if d.effect is Effect.NEXT_LEG and d.key[0] == "guidance"
)


#: Bits of each integer MAV_PARAM_TYPE, and the signed ones (PARAM_SET's byte-wise encoding).
_INTEGER_WIDTHS: Final[dict[int, int]] = {
    MavParamType.UINT8: 8,
    MavParamType.INT8: 8,
    MavParamType.UINT16: 16,
    MavParamType.INT16: 16,
    MavParamType.UINT32: 32,
    MavParamType.INT32: 32,
}
_SIGNED: Final[tuple[int, ...]] = (MavParamType.INT8, MavParamType.INT16, MavParamType.INT32)
#: The smallest normal float32: a byte-wise integer below 2^23 is a subnormal float.
_FLOAT32_MIN_NORMAL: Final = 1.1754943508222875e-38


def _integer(sent: ParamSet) -> int | None:
    """The integer a PARAM_SET carries: C-cast (2.0), or byte-wise in the float's bits (a
    subnormal float, which no C-cast integer is) when an integer type is named; None for a
    value that is neither."""
    value = sent.value
    if not math.isfinite(value):
        return None
    width = _INTEGER_WIDTHS.get(sent.param_type)
    if width is not None and value != 0.0 and abs(value) < _FLOAT32_MIN_NORMAL:
        bits: int = struct.unpack("<I", struct.pack("<f", value))[0]
        number = bits & ((1 << width) - 1)
        if sent.param_type in _SIGNED and number >= 1 << (width - 1):
            number -= 1 << width
        return number
    return round(value) if value == round(value) else None


def _shortest_float32(value: float) -> float:
    """The shortest decimal that is the same float32 as `value` (PARAM_SET's 0.8 arrives as
    0.800000011920929; the file should say 0.8)."""
    target = struct.pack("<f", value)
    for digits in range(1, 10):
        candidate = float(f"{value:.{digits}g}")
        if struct.pack("<f", candidate) == target:
            return candidate
    return value


def _merge(base: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in overrides.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = _merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def check_param_file(data: Mapping[str, Any], source: str) -> None:
    """A parameter file names only parameter keys; ConfigError naming the first that is not."""
    known = {d.key for d in PARAMS}
    for section, keys in data.items():
        if not isinstance(keys, Mapping):
            raise ConfigError(f"{source}: {section}: expected a mapping, got {keys!r}")
        for key in keys:
            if (section, key) not in known:
                listed = ", ".join(d.path for d in PARAMS)
                raise ConfigError(
                    f"{source}: {section}.{key}: not a parameter (the file holds only {listed})"
                )


@dataclass(slots=True)
class ParamReply:
    """What a request asks of the run loop: messages to send, things to say, and the new
    configuration when a value changed (`changed`: its parameter)."""

    messages: list[Any] = field(default_factory=list)
    said: list[tuple[Level, str]] = field(default_factory=list)
    changed: ParamDef | None = None
    config: CompanionConfig | None = None


Store = Callable[[dict[str, dict[str, Any]]], None]


class ParamTable:
    """The parameters of one run (module docstring). `base`: the configuration file's
    values (the defaults); `overrides`: the parameter file's; `store` keeps the overrides
    after a change (None: they last until the companion stops)."""

    def __init__(
        self,
        base: CompanionConfig,
        overrides: Mapping[str, Any] | None = None,
        *,
        source: str = "parameters",
        store: Store | None = None,
        where: str | None = None,
    ) -> None:
        self.base = base
        self.store = store
        self.where = where
        self._base_data = config_to_data(base)
        data = self._base_data
        if overrides:
            check_param_file(overrides, source)
            data = _merge(data, overrides)
        self.config = config_from_data(data, source=source)
        self._data = config_to_data(self.config)
        self._index = {name: i for i, name in enumerate(NAMES)}
        #: The values in use of the yaw-sized keys (`DERIVED`; None: none), the run's.
        self.derived: dict[str, float | None] = {key: None for _, key in DERIVED}

    @classmethod
    def load(cls, base: CompanionConfig, path: Path | None) -> ParamTable:
        """The table with the parameter file at `path` (None: no file). ConfigError (one
        line naming the file) for a corrupt file or a value the configuration refuses."""
        if path is None:
            return cls(base)
        comments = {d.path: d.name for d in PARAMS}
        return cls(
            base,
            load_param_file(path),
            source=str(path),
            store=lambda values: write_param_file(path, values, comments),
            where=str(path),
        )

    def value(self, d: ParamDef) -> Any:
        """The parameter's value as the file's data."""
        return self._data[d.key[0]][d.key[1]]

    def value_message(self, index: int) -> Any:
        if index >= len(PARAMS):
            name, key = DERIVED[index - len(PARAMS)]
            value = self.derived[key]
            return param_value_message(
                name,
                0.0 if value is None else value,
                MavParamType.REAL32,
                count=len(NAMES),
                index=index,
            )
        d = PARAMS[index]
        return param_value_message(
            d.name, d.to_wire(self.value(d)), d.param_type, count=len(NAMES), index=index
        )

    def overrides(self) -> dict[str, dict[str, Any]]:
        """The parameter values that differ from the configuration file's, by section."""
        out: dict[str, dict[str, Any]] = {}
        for d in PARAMS:
            section, key = d.key
            if self._data[section][key] != self._base_data[section][key]:
                out.setdefault(section, {})[key] = self._data[section][key]
        return out

    # --- the protocol ---------------------------------------------------------------------

    def handle(self, msg: Any, own_system: int) -> ParamReply | None:
        """A PARAM_REQUEST_LIST, PARAM_REQUEST_READ or PARAM_SET; None when it is not for
        the companion (addressed to another component, or our own)."""
        if not addressed_to(msg, own_system, COMPANION_COMPONENT_ID):
            return None
        if source_of(msg) == (own_system, COMPANION_COMPONENT_ID):
            return None
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            return ParamReply([self.value_message(i) for i in range(len(NAMES))])
        if kind == "PARAM_REQUEST_READ":
            name, index = decode_param_request_read(msg)
            if index < 0:
                found = self._index.get(name)
                index = -1 if found is None else found
            if not 0 <= index < len(NAMES):
                return ParamReply()
            return ParamReply([self.value_message(index)])
        if kind == "PARAM_SET":
            return self._set(decode_param_set(msg), only_us=msg.target_component != 0)
        if kind == "FILE_TRANSFER_PROTOCOL" and msg.target_component == COMPANION_COMPONENT_ID:
            sysid, compid = source_of(msg)
            nak = ftp_nak_message(sysid, compid, bytes(msg.payload))
            return ParamReply([] if nak is None else [nak])
        return None

    def _set(self, sent: ParamSet, *, only_us: bool) -> ParamReply:
        index = self._index.get(sent.name)
        if index is None:
            reply = ParamReply()
            if only_us:
                names = ", ".join(NAMES)
                reply.said.append(
                    (Level.WARNING, f"PARAM_SET {sent.name!r}: no such parameter ({names})")
                )
            return reply
        if index >= len(PARAMS):
            name, key = DERIVED[index - len(PARAMS)]
            source = next(d.name for d in PARAMS if d.key == ("guidance", key))
            return ParamReply(
                [self.value_message(index)],
                [
                    (
                        Level.WARNING,
                        f"{name} is read-only: the value in use while {source} is -1 "
                        f"(auto); set {source} to fix it",
                    )
                ],
            )
        d = PARAMS[index]
        old = self.value(d)
        try:
            new = d.from_wire(sent)
            section, key = d.key
            data = _merge(self._data, {section: {key: new}})
            config = config_from_data(data, source=d.name)
        except ValueError as exc:  # ConfigError too
            text = str(exc)
            if not text.startswith(f"{d.name}:"):
                text = f"{d.name}: {text}"
            return ParamReply(
                [self.value_message(index)],
                [(Level.WARNING, f"{text}; kept {d.describe(old)}")],
            )
        if new == old:
            return ParamReply([self.value_message(index)])
        self.config = config
        self._data = config_to_data(config)
        reply = ParamReply([self.value_message(index)], changed=d, config=config)
        kept = "" if self.store is not None else " (not kept: no --config or --params file)"
        reply.said.append(
            (Level.INFO, f"{d.name} = {d.describe(new)} ({d.path}): {d.effect.value}{kept}")
        )
        if self.store is not None:
            try:
                self.store(self.overrides())
            except OSError as exc:
                reply.said.append(
                    (
                        Level.WARNING,
                        f"{d.name} not saved: {self.where}: {exc.strerror or exc} "
                        "(it lasts until the companion stops)",
                    )
                )
        return reply
