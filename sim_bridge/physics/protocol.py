"""ArduPilot's JSON SITL interface on the wire (ArduPilot's
libraries/SITL/examples/JSON/readme.md and SIM_JSON.cpp; docs/MODEL.md §13.1). Pure.

ArduPilot to the physics, one UDP datagram per frame, little-endian, no padding:

| field | type | meaning |
|---|---|---|
| magic | uint16 | 18458: 16 channels; 29569: 32 channels (SERVO_32_ENABLE 1) |
| frame_rate | uint16 | the physics step it asks for, 1 / frame_rate [s] (SIM_RATE_HZ) |
| frame_count | uint32 | +1 per frame; resent unchanged (no reply for 1 s); 0 after a restart |
| pwm | uint16[16] or [32] | servo outputs [us], 0 on a disabled channel |

The physics to ArduPilot: one line of JSON, preceded and ended by a newline. SIM_JSON's
parser is no JSON parser: it finds each key with `strstr` and reads the value right after
`"key":` with `sscanf("[%f, %f, %f]")`, so a key's name must not occur earlier in the line,
and no space may follow a colon (`state_line` writes none at all).

| key | unit | frame |
|---|---|---|
| timestamp | s | physics time, absolute (not the step) |
| imu.gyro | rad/s | body (roll, pitch, yaw rates) |
| imu.accel_body | m/s^2 | body: the specific force, (0, 0, -g) at rest |
| position | m | NED from the SITL's home (`--home`) |
| velocity | m/s | NED, over ground |
| attitude | rad | roll, pitch, yaw (Euler 3-2-1) |
| airspeed (optional) | m/s | speed through the medium; ArduPilot then uses it for its airspeed |
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass
from typing import Final

#: The magics of the two packet layouts, and their sizes (bytes).
MAGIC_16: Final = 18458
MAGIC_32: Final = 29569
_HEADER: Final = struct.Struct("<HHI")
_LAYOUTS: Final = {
    MAGIC_16: struct.Struct("<HHI16H"),
    MAGIC_32: struct.Struct("<HHI32H"),
}
SIZE_16: Final = _LAYOUTS[MAGIC_16].size  # 40
SIZE_32: Final = _LAYOUTS[MAGIC_32].size  # 72


class Rejection(enum.Enum):
    """Why a datagram is not a servo packet (the shell counts each)."""

    SHORT = "short"  # shorter than its magic's layout (or than a header)
    MAGIC = "bad_magic"  # neither 18458 nor 29569
    SIZE = "bad_size"  # longer than its magic's layout
    FRAME_RATE = "bad_frame_rate"  # 0: no step to take


@dataclass(slots=True)  # not frozen: PERFORMANCE_NOTE
class ServoPacket:
    """One decoded frame: `pwm_us` has 16 or 32 entries.

    PERFORMANCE_NOTE: a plain slots dataclass, one per frame (STYLE.md practice 2)."""

    frame_rate_hz: int
    frame_count: int
    pwm_us: tuple[int, ...]

    @property
    def step_s(self) -> float:
        return 1.0 / self.frame_rate_hz


def parse_servo_packet(data: bytes) -> ServoPacket | Rejection:
    """Decode a datagram from ArduPilot, or say why it is not one."""
    if len(data) < _HEADER.size:
        return Rejection.SHORT
    magic = _HEADER.unpack_from(data)[0]
    layout = _LAYOUTS.get(magic)
    if layout is None:
        return Rejection.MAGIC
    if len(data) < layout.size:
        return Rejection.SHORT
    if len(data) > layout.size:
        return Rejection.SIZE
    fields = layout.unpack(data)
    if fields[1] == 0:
        return Rejection.FRAME_RATE
    return ServoPacket(frame_rate_hz=fields[1], frame_count=fields[2], pwm_us=fields[3:])


def servo_packet(frame_rate_hz: int, frame_count: int, pwm_us: tuple[int, ...]) -> bytes:
    """The datagram ArduPilot would send (16 channels: magic 18458, 32: 29569); for tests and
    the benchmark's stand-in."""
    magic = {16: MAGIC_16, 32: MAGIC_32}.get(len(pwm_us))
    if magic is None:
        raise ValueError(f"a servo packet has 16 or 32 channels, got {len(pwm_us)}")
    return _LAYOUTS[magic].pack(magic, frame_rate_hz, frame_count, *pwm_us)


@dataclass(slots=True)  # not frozen: PERFORMANCE_NOTE
class JsonState:
    """What one reply tells ArduPilot (the module's table; SI, NED, body axes).

    PERFORMANCE_NOTE: a plain slots dataclass, one per frame (STYLE.md practice 2)."""

    timestamp_s: float
    gyro_rad_s: tuple[float, float, float]
    accel_body_m_s2: tuple[float, float, float]
    position_ned_m: tuple[float, float, float]
    velocity_ned_m_s: tuple[float, float, float]
    attitude_rad: tuple[float, float, float]
    airspeed_m_s: float | None = None


#: One reply. SIM_JSON reads the timestamp and the position as doubles, the rest as floats:
#: the timestamp exactly (%r, the shortest text that reads back to the same double; it carries
#: the 1 ns per frame of `lockstep.TIMESTAMP_BIAS_S`), the position to 12 digits (1 nm at
#: 1 km), the floats to 9 (every float32 exactly). C's atof and sscanf read the exponents.
#: PERFORMANCE_NOTE: %r of 16 full doubles took half the frame's time; this a fifth of it.
_LINE: Final = (
    '\n{"timestamp":%r,"imu":{"gyro":[%.9g,%.9g,%.9g],"accel_body":[%.9g,%.9g,%.9g]},'
    '"position":[%.12g,%.12g,%.12g],"velocity":[%.9g,%.9g,%.9g],'
    '"attitude":[%.9g,%.9g,%.9g]%s}\n'
)


def state_line(s: JsonState) -> bytes:
    """The reply datagram: `\\n{...}\\n`, no spaces (module docstring).

    Raises ValueError for a non-finite number, which SIM_JSON would read as a number: %r
    writes them `nan` and `inf`, which no key contains."""
    airspeed = "" if s.airspeed_m_s is None else f',"airspeed":{s.airspeed_m_s:.9g}'
    text = _LINE % (
        s.timestamp_s,
        *s.gyro_rad_s,
        *s.accel_body_m_s2,
        *s.position_ned_m,
        *s.velocity_ned_m_s,
        *s.attitude_rad,
        airspeed,
    )
    if "nan" in text or "inf" in text:
        raise ValueError(f"a JSON state must be finite: {s}")
    return text.encode("ascii")
