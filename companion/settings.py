"""The companion's configuration file (YAML), as typed and validated dataclasses.

Every section and key is optional; the defaults are the paper's gains (§6, MODEL.md §4)
and MAVLINK.md's rates and timeouts. Unknown keys and out-of-range values are errors with
the file, the key and what was expected (`companion.typed_yaml.build`).

| key | default | meaning |
|---|---|---|
| `guidance` | paper §6 | `GuidanceParams` fields (law, speed_m_s, r_min_m, a, c, ...) |
| `guidance.velocity_setpoint` | auto | `auto` (the autopilot's frame), `surge`, `course`, `path` |
| `guidance.crab_source` | auto | `auto` (from what VFR_HUD's airspeed is), `current`, `measured` |
| `link.system_id` | null | the vehicle's sysid; null: the first autopilot heard |
| `link.autopilot_component_id` | 1 | the autopilot's compid |
| `link.telemetry_rate_hz` | 20 | LOCAL_POSITION_NED and ATTITUDE rate (>= 10: a setpoint each) |
| `link.stale_after_s` | 0.5 | vehicle s without a sample: stale (< the 3 s setpoint timeout) |
| `link.autopilot_timeout_s` | 3.0 | wall s without an autopilot heartbeat: lost |
| `link.connect_timeout_s` | 30 | wall s to find the autopilot at start (then exit 1) |
| `link.command_timeout_s` | 0.5 | COMMAND_LONG resent after this without COMMAND_ACK |
| `link.command_retries` | 4 | ... this many times |
| `link.max_lead_s` | 1.0 | longest link delay compensated (TIMESYNC, docs/MODEL.md §12); 0: off |
| `mission.timeout_s` | 1.5 | mission protocol: resend after this without an answer (mavlink.io) |
| `mission.item_timeout_s` | 0.25 | ... re-request a mission item after this (download) |
| `mission.deadline_s` | 60 | a download gives up after this much time in all (then retried) |
| `mission.min_timeout_s` | 0.1 | shortest resend timeout once the round trip is measured |
| `mission.origin_wait_s` | 2.0 | wait for GPS_GLOBAL_ORIGIN before using HOME_POSITION |
| `engage.retry_s` | 1.0 | interval of `--engage`'s GUIDED / arm requests |
| `end.action` | hold | final waypoint: `hold` (stop, hold heading), `release` (stop sending) |
| `end.mode` | null | a mode to ask for at the final waypoint (`poshold`, `alt_hold`, ...) |
| `end.disarm` | false | disarm at the final waypoint |
| `log.raw_mavlink` | true | log every MAVLink frame on `/mavlink/raw` (false: a lighter log) |
| `log.max_mb` | 64 | `run --log-dir`: a file is closed at this size (MB) and a new one begun |
| `log.max_minutes` | 30 | ... or after this much log time (null: by size only) |
| `log.keep` | 48 | ... and the oldest files of the folder beyond this many deleted |
| `currents.policy` | hold | a leg the current forbids: `hold`, `skip`, `warn` (docs/MODEL.md §9) |
| `currents.min_speed_made_good_m_s` | 0.1 | infeasible below this speed made good along the leg |
| `currents.resume_speed_made_good_m_s` | 0.25 | feasible again above this achievable one |
| `currents.confirm_s` / `clear_s` | 2 / 5 | how long each condition must hold (vehicle s) |
| `currents.estimate.tau_s` | 2 | low-pass (and lag) of the water-track current estimate |
| `currents.estimate.rls_forget_s` | 60 | forgetting time of the estimate without a water speed |
| `currents.estimate.rls_min_info` | 0.1 | heading spread needed for that estimate to be valid |
| `depth.gain_per_s` | 1.0 | depth error -> vertical velocity (1/s, <= 10; docs/MODEL.md §10.5) |
| `page.http` | null | the operator's page on `[HOST:]PORT` (docs/OPERATOR_PAGE.md); null: off |

`auto` (the default of both) is decided at start from the autopilot's parameters
(`companion.run.autosetup`, docs/MAVLINK.md "What the companion reads at start"): the
frame (ArduSub's FRAME_CONFIG: a frame that pushes sideways gets `path`, any other
`surge`) and whether VFR_HUD's airspeed is a speed through the water (ArduPilot's
ARSPD_TYPE: `current` with one, the paper's `measured` without). An explicit value is
used as given.

The parameter file (docs/MAVLINK.md "Parameters"): the values a ground station set over
MAVLink (PARAM_SET), as a mapping of the same keys (`guidance: {speed_m_s: 0.8}`), kept
by `selos-companion run` beside the configuration (`companion.yaml` ->
`companion.params.yaml`) or where `--params` says. The configuration file stays the
source of the defaults; the parameter file holds only what differs from it, and is read
and validated with the configuration's own rules (a corrupt one is bad input, exit 2).
"""

from __future__ import annotations

import enum
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Final

from companion.core.depth import DepthConfig
from companion.core.feasibility import CurrentsParams
from companion.core.guidance_params import CrabSource, GuidanceParams, VelocitySetpoint
from companion.errors import ConfigError
from companion.mavlink.mission_client import (
    DEFAULT_DEADLINE_S,
    DEFAULT_MIN_TIMEOUT_S,
    TransferConfig,
)
from companion.typed_yaml import FILE_KEY, build, load_yaml, to_data

#: ArduSub's velocity setpoint timeout (MAVLINK.md "Setpoints").
AUTOPILOT_SETPOINT_TIMEOUT_S = 3.0
#: Slowest telemetry that still streams setpoints at MAVLINK.md's 10 Hz.
MIN_TELEMETRY_RATE_HZ = 10.0
MAX_TELEMETRY_RATE_HZ = 50.0
#: Longest link delay `link.max_lead_s` may compensate (s): beyond it dead reckoning over
#: the delay is no longer a fair guess of where the vehicle is.
MAX_LEAD_S = 2.0
#: The value of a guidance key the autopilot decides at start.
AUTO: Final = "auto"
#: The guidance keys that may be `auto`, and their enums.
AUTO_KEYS: Final[dict[str, type[enum.Enum]]] = {
    "velocity_setpoint": VelocitySetpoint,
    "crab_source": CrabSource,
}
#: The guidance keys sized by the vehicle's yaw, which may be `auto` too: then from the
#: autopilot's yaw limits and the vehicle's own turns (companion/core/turning.py); a number
#: or null in the file is used as it is.
TURNING_KEYS: Final = (
    "yaw_rate_max_rad_s",
    "yaw_accel_max_rad_s2",
    "corner_speed_m_s",
    "sideslip_turn_rate_rad_s",
)


class EndMode(enum.Enum):
    """Modes the companion may hand over to at the end (ArduSub mode names)."""

    POSHOLD = "poshold"
    ALT_HOLD = "alt_hold"
    STABILIZE = "stabilize"
    MANUAL = "manual"
    SURFACE = "surface"


def _positive(name: str, value: float, upper: float | None = None) -> None:
    if not value > 0.0 or (upper is not None and value > upper):
        bound = f"(0, {upper:g}]" if upper is not None else "> 0"
        raise ValueError(f"{name} must be {bound}, got {value!r}")


class EndAction(enum.Enum):
    """What the companion does once the final waypoint is reached."""

    HOLD = "hold"  # stream zero velocity and the heading held at arrival
    RELEASE = "release"  # stop streaming: the autopilot's 3 s timeout zeroes the velocity


@dataclass(frozen=True, slots=True)
class LinkConfig:
    system_id: int | None = None
    autopilot_component_id: int = 1
    telemetry_rate_hz: float = 20.0
    stale_after_s: float = 0.5
    autopilot_timeout_s: float = 3.0
    connect_timeout_s: float = 30.0
    command_timeout_s: float = 0.5
    command_retries: int = 4
    max_lead_s: float = 1.0

    def __post_init__(self) -> None:
        if self.system_id is not None and not 1 <= self.system_id <= 255:
            raise ValueError(f"system_id must be in 1..255, got {self.system_id!r}")
        if not 0 <= self.autopilot_component_id <= 255:
            raise ValueError(
                f"autopilot_component_id must be in 0..255, got {self.autopilot_component_id!r}"
            )
        if not MIN_TELEMETRY_RATE_HZ <= self.telemetry_rate_hz <= MAX_TELEMETRY_RATE_HZ:
            raise ValueError(
                f"telemetry_rate_hz must be in [{MIN_TELEMETRY_RATE_HZ:g}, "
                f"{MAX_TELEMETRY_RATE_HZ:g}] (one setpoint per sample, >= 10 Hz), "
                f"got {self.telemetry_rate_hz!r}"
            )
        if not 2.0 / self.telemetry_rate_hz <= self.stale_after_s < AUTOPILOT_SETPOINT_TIMEOUT_S:
            raise ValueError(
                f"stale_after_s must be in [{2.0 / self.telemetry_rate_hz:g}, "
                f"{AUTOPILOT_SETPOINT_TIMEOUT_S:g}) s (two samples, below the autopilot's "
                f"setpoint timeout), got {self.stale_after_s!r}"
            )
        _positive("autopilot_timeout_s", self.autopilot_timeout_s, 60.0)
        _positive("connect_timeout_s", self.connect_timeout_s, 3600.0)
        _positive("command_timeout_s", self.command_timeout_s, 10.0)
        if not 0 <= self.command_retries <= 20:
            raise ValueError(f"command_retries must be in 0..20, got {self.command_retries!r}")
        if not (math.isfinite(self.max_lead_s) and 0.0 <= self.max_lead_s <= MAX_LEAD_S):
            raise ValueError(
                f"max_lead_s must be in [0, {MAX_LEAD_S:g}] s (0: no delay compensation), "
                f"got {self.max_lead_s!r}"
            )


@dataclass(frozen=True, slots=True)
class MissionConfig:
    timeout_s: float = 1.5
    item_timeout_s: float = 0.25
    deadline_s: float = DEFAULT_DEADLINE_S
    min_timeout_s: float = DEFAULT_MIN_TIMEOUT_S
    origin_wait_s: float = 2.0

    def __post_init__(self) -> None:
        self.transfer()  # range checks live with the protocol
        _positive("origin_wait_s", self.origin_wait_s, 60.0)

    def transfer(self) -> TransferConfig:
        return TransferConfig(
            timeout_s=self.timeout_s,
            item_timeout_s=self.item_timeout_s,
            deadline_s=self.deadline_s,
            min_timeout_s=self.min_timeout_s,
        )


@dataclass(frozen=True, slots=True)
class EngageConfig:
    retry_s: float = 1.0

    def __post_init__(self) -> None:
        _positive("retry_s", self.retry_s, 60.0)


@dataclass(frozen=True, slots=True)
class EndConfig:
    action: EndAction = EndAction.HOLD
    mode: EndMode | None = None
    disarm: bool = False


#: `log.max_mb`, `log.max_minutes`, `log.keep`: largest values (a week of files, 1 TB).
MAX_LOG_MB = 1e6
MAX_LOG_MINUTES = 7 * 24 * 60.0
MAX_LOG_KEEP = 100_000


@dataclass(frozen=True, slots=True)
class LogConfig:
    """The log: with `run --log-dir` a series of files (`companion.logs.rotation`), each
    closed at `max_mb` or after `max_minutes` of log time (null: by size only), the newest
    `keep` of the folder kept; `raw_mavlink` False leaves the frames out (a lighter log)."""

    raw_mavlink: bool = True
    max_mb: float = 64.0
    max_minutes: float | None = 30.0
    keep: int = 48

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_mb) and 1.0 <= self.max_mb <= MAX_LOG_MB):
            raise ValueError(f"max_mb must be in [1, {MAX_LOG_MB:g}] MB, got {self.max_mb!r}")
        minutes = self.max_minutes
        if minutes is not None and not (
            math.isfinite(minutes) and 1.0 <= minutes <= MAX_LOG_MINUTES
        ):
            raise ValueError(
                f"max_minutes must be null (by size only) or in [1, {MAX_LOG_MINUTES:g}] "
                f"minutes, got {minutes!r}"
            )
        if not 1 <= self.keep <= MAX_LOG_KEEP:
            raise ValueError(f"keep must be in 1..{MAX_LOG_KEEP} files, got {self.keep!r}")


#: `page.http` / `--http` without a host: every interface (the vehicle's network).
DEFAULT_HTTP_HOST: Final = "0.0.0.0"
#: The port suggested for the operator's page (BlueOS reserves 6040, 8000, 9001, 9002 and
#: 9100-9152; docs/OPERATOR_PAGE.md).
DEFAULT_HTTP_PORT: Final = 8780
_HOST_CHARS: Final = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789.-")


def parse_http_address(text: str) -> tuple[str, int]:
    """`[HOST:]PORT` as (host, port): HOST an IPv4 address or a host name (default
    `DEFAULT_HTTP_HOST`), PORT 0..65535 (0: the system picks one, and the companion says
    which). ValueError saying what was expected."""
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host = DEFAULT_HTTP_HOST
    expected = f"expected [HOST:]PORT such as {DEFAULT_HTTP_PORT} or 127.0.0.1:{DEFAULT_HTTP_PORT}"
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise ValueError(f"{expected}, got {text!r} (PORT 0..65535)")
    if not host or not set(host) <= _HOST_CHARS or host[0] in ".-" or len(host) > 253:
        raise ValueError(f"{expected}, got {text!r} (HOST an IPv4 address or a name)")
    return host, int(port_text)


@dataclass(frozen=True, slots=True)
class PageConfig:
    """The operator's page (`companion.run.webpage`): `http` is `[HOST:]PORT`, null: off."""

    http: str | None = None

    def __post_init__(self) -> None:
        if self.http is not None:
            try:
                parse_http_address(self.http)
            except ValueError as exc:
                raise ValueError(f"http: {exc}") from None

    @property
    def address(self) -> tuple[str, int] | None:
        return None if self.http is None else parse_http_address(self.http)


@dataclass(frozen=True, slots=True)
class FromAutopilot:
    """Which guidance keys are `auto`: decided at start from the autopilot
    (`companion.run.autosetup`), replacing what `guidance` holds for them. False: the value
    in `guidance` is used as it is (the key was given)."""

    velocity_setpoint: bool = True
    crab_source: bool = True
    yaw_rate_max_rad_s: bool = True
    yaw_accel_max_rad_s2: bool = True
    corner_speed_m_s: bool = True
    sideslip_turn_rate_rad_s: bool = True

    @property
    def turning(self) -> tuple[str, ...]:
        """The `TURNING_KEYS` that are `auto`."""
        return tuple(key for key in TURNING_KEYS if getattr(self, key))


@dataclass(frozen=True, slots=True)
class CompanionConfig:
    """The companion's configuration. `from_autopilot` is not a key of the file: it says
    which guidance keys were `auto` (or left out). Built in code, both are `auto` unless
    `from_autopilot` says otherwise, as with no file."""

    guidance: GuidanceParams = field(default_factory=GuidanceParams)
    link: LinkConfig = field(default_factory=LinkConfig)
    mission: MissionConfig = field(default_factory=MissionConfig)
    engage: EngageConfig = field(default_factory=EngageConfig)
    end: EndConfig = field(default_factory=EndConfig)
    log: LogConfig = field(default_factory=LogConfig)
    currents: CurrentsParams = field(default_factory=CurrentsParams)
    depth: DepthConfig = field(default_factory=DepthConfig)
    page: PageConfig = field(default_factory=PageConfig)
    from_autopilot: FromAutopilot = field(default_factory=FromAutopilot, metadata={FILE_KEY: False})


def _take_auto(data: dict[str, Any], source: str) -> tuple[dict[str, Any], FromAutopilot]:
    """`data` without the guidance keys that are `auto` (or absent), and which they were;
    an explicit value must be one of the key's names (else a ConfigError naming `auto` too)."""
    guidance = data.get("guidance")
    if guidance is None:
        guidance = {}
    if not isinstance(guidance, Mapping):
        return data, FromAutopilot()  # `build` says what is wrong with it
    kept = dict(guidance)
    flags: dict[str, bool] = {}
    for key, kind in AUTO_KEYS.items():
        value = kept.get(key, AUTO)
        flags[key] = value == AUTO
        if flags[key]:
            kept.pop(key, None)
            continue
        names = [m.value for m in kind]
        if value not in names:
            raise ConfigError(
                f"{source}: guidance.{key}: expected one of {AUTO}, {', '.join(names)}, "
                f"got {value!r}"
            )
    for key in TURNING_KEYS:
        value = kept.get(key, AUTO)
        if isinstance(value, str) and value != AUTO:
            raise ConfigError(
                f"{source}: guidance.{key}: expected a number, null or {AUTO}, got {value!r}"
            )
        flags[key] = value == AUTO
        if flags[key]:
            kept.pop(key, None)
    return {**data, "guidance": kept}, FromAutopilot(**flags)


def config_to_data(config: CompanionConfig) -> dict[str, Any]:
    """The file's data of `config` (`companion.typed_yaml.to_data`), with `auto` for the
    guidance keys the autopilot decides: `config_from_data(config_to_data(c)) == c`."""
    data: dict[str, Any] = to_data(config)
    guidance = dict(data["guidance"])
    for key in (*AUTO_KEYS, *TURNING_KEYS):
        if getattr(config.from_autopilot, key):
            guidance[key] = AUTO
    return {**data, "guidance": guidance}


def load_companion_config(path: str | Path | None) -> CompanionConfig:
    """The configuration in `path` (None: all defaults). Raises ConfigError (one line)."""
    if path is None:
        return CompanionConfig()
    p = Path(path)
    return config_from_data(load_yaml(p), source=str(p))


def config_from_data(data: Mapping[str, Any], *, source: str) -> CompanionConfig:
    """The configuration a mapping of the file's keys gives, with every rule of the file
    (`auto` guidance keys, `build`'s types and ranges, and the checks across sections).
    ConfigError naming `source` otherwise."""
    data, from_autopilot = _take_auto(dict(data), source)
    config = replace(
        build(CompanionConfig, data, where="", source=source), from_autopilot=from_autopilot
    )
    if config.end.action is EndAction.HOLD and (config.end.mode is not None or config.end.disarm):
        raise ConfigError(
            f"{source}: end.action: 'hold' keeps steering; with end.mode or end.disarm use "
            "'release'"
        )
    return config


# --- the parameter file (module docstring) ----------------------------------------------------

#: The first lines of a parameter file.
PARAM_FILE_HEADER: Final = (
    "# selos-companion: parameters set over MAVLink (PARAM_SET), kept across restarts.\n"
    "# The configuration file holds the defaults; this file only what differs from them.\n"
    "# Delete a key (or the file) to go back to the configuration's value.\n"
)


def param_file_path(config: str | Path | None, option: str | Path | None) -> Path | None:
    """Where the parameter file is: `--params`, else beside `--config` (`NAME.params.yaml`),
    else nowhere (parameters set over MAVLink then last until the companion stops)."""
    if option is not None:
        return Path(option)
    if config is None:
        return None
    p = Path(config)
    return p.with_name(f"{p.stem}.params.yaml")


def load_param_file(path: Path) -> dict[str, Any]:
    """The parameter file's mapping ({} when there is none yet). ConfigError (one line) for
    a file that is not a YAML mapping, or a folder that does not exist."""
    if not path.parent.is_dir():
        raise ConfigError(f"{path}: the parameter file's folder does not exist")
    if not path.exists():
        return {}
    return load_yaml(path)


def write_param_file(
    path: Path, values: Mapping[str, Mapping[str, Any]], comments: Mapping[str, str]
) -> None:
    """Replace the parameter file with `values` ({section: {key: value}}, YAML data), each
    key commented with `comments[section.key]`. Atomic: a reader (or a restart after a
    power cut) finds the old file or the new one, never half of one. OSError if it cannot
    be written."""
    lines = [PARAM_FILE_HEADER]
    for section, keys in values.items():
        if not keys:
            continue
        lines.append(f"{section}:\n")
        for key, value in keys.items():
            comment = comments.get(f"{section}.{key}")
            tail = f"  # {comment}" if comment else ""
            lines.append(f"  {key}: {json.dumps(value, allow_nan=False)}{tail}\n")
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        f.write("".join(lines))
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
