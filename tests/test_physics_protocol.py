"""ArduPilot's JSON SITL wire format: the servo packet (both magics), what is not one, and the
state line SIM_JSON's `strstr`/`sscanf` parser reads (docs/MODEL.md §13.1)."""

from __future__ import annotations

import json
import re
import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim_bridge.physics.protocol import (
    MAGIC_16,
    MAGIC_32,
    SIZE_16,
    SIZE_32,
    JsonState,
    Rejection,
    ServoPacket,
    parse_servo_packet,
    servo_packet,
    state_line,
)


def test_the_16_channel_packet_as_sim_json_packs_it() -> None:
    # uint16 magic, uint16 frame_rate, uint32 frame_count, uint16 pwm[16], little-endian
    pwm = tuple(1100 + 50 * i for i in range(16))
    data = struct.pack("<HHI16H", 18458, 400, 123456, *pwm)
    assert len(data) == SIZE_16 == 40
    packet = parse_servo_packet(data)
    assert packet == ServoPacket(frame_rate_hz=400, frame_count=123456, pwm_us=pwm)
    assert isinstance(packet, ServoPacket) and packet.step_s == 0.0025


def test_the_32_channel_packet() -> None:
    pwm = tuple(range(1000, 1032))
    data = struct.pack("<HHI32H", 29569, 50, 2**32 - 1, *pwm)
    assert len(data) == SIZE_32 == 72
    packet = parse_servo_packet(data)
    assert packet == ServoPacket(frame_rate_hz=50, frame_count=2**32 - 1, pwm_us=pwm)
    assert servo_packet(50, 2**32 - 1, pwm) == data
    assert (MAGIC_16, MAGIC_32) == (18458, 29569)


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (b"", Rejection.SHORT),
        (b"\x1a\x48\x90", Rejection.SHORT),  # shorter than a header
        (struct.pack("<HHI16H", 18458, 400, 1, *([1500] * 16))[:-2], Rejection.SHORT),
        (struct.pack("<HHI16H", 29569, 400, 1, *([1500] * 16)), Rejection.SHORT),  # 32 magic
        (struct.pack("<HHI16H", 18458, 400, 1, *([1500] * 16)) + b"\0\0", Rejection.SIZE),
        (struct.pack("<HHI16H", 1234, 400, 1, *([1500] * 16)), Rejection.MAGIC),
        (b'{"timestamp":1.0}\n' * 4, Rejection.MAGIC),
        (struct.pack(">HHI16H", 18458, 400, 1, *([1500] * 16)), Rejection.MAGIC),  # big-endian
        (struct.pack("<HHI16H", 18458, 0, 1, *([1500] * 16)), Rejection.FRAME_RATE),
    ],
)
def test_what_is_not_a_servo_packet_says_why(data: bytes, reason: Rejection) -> None:
    assert parse_servo_packet(data) is reason


@given(st.binary(max_size=100))
def test_any_datagram_parses_or_is_rejected(data: bytes) -> None:
    out = parse_servo_packet(data)
    assert isinstance(out, (ServoPacket, Rejection))
    if isinstance(out, ServoPacket):
        assert len(data) in (SIZE_16, SIZE_32) and len(out.pwm_us) in (16, 32)


def test_servo_packet_needs_16_or_32_channels() -> None:
    with pytest.raises(ValueError, match="16 or 32 channels, got 8"):
        servo_packet(400, 0, (1500,) * 8)


STATE = JsonState(
    timestamp_s=12.5,
    gyro_rad_s=(0.0, 0.0, 0.125),
    accel_body_m_s2=(0.5, -0.25, -9.80665),
    position_ned_m=(10.0, -3.5, 2.0),
    velocity_ned_m_s=(1.0, 0.5, -0.1),
    attitude_rad=(0.0, 0.0, 1.5),
)


def _sim_json_read(line: str, section: str, key: str) -> list[float]:
    """SIM_JSON.cpp's parse_sensors for one vector: strstr the section, skip its name and one
    character, strstr the key, skip the key and two characters, then "[%f, %f, %f]"."""
    p = line.find(section)
    assert p >= 0
    p += len(section) + 1
    q = line.find(key, p)
    assert q >= 0
    rest = line[q + len(key) + 2 :]
    m = re.match(r"\[([^,\]]+),\s*([^,\]]+),\s*([^\]]+)\]", rest)
    assert m is not None, rest[:40]
    return [float(v) for v in m.groups()]


def test_the_state_line_reads_back_as_sim_json_reads_it() -> None:
    data = state_line(STATE)
    assert data.startswith(b"\n{") and data.endswith(b"}\n") and b" " not in data
    line = data.decode().strip("\n")
    assert json.loads(line) == {
        "timestamp": 12.5,
        "imu": {"gyro": [0.0, 0.0, 0.125], "accel_body": [0.5, -0.25, -9.80665]},
        "position": [10.0, -3.5, 2.0],
        "velocity": [1.0, 0.5, -0.1],
        "attitude": [0.0, 0.0, 1.5],
    }
    # the sections "" (the whole line, from its second character) and "imu"
    assert _sim_json_read(line, "imu", "gyro") == [0.0, 0.0, 0.125]
    assert _sim_json_read(line, "imu", "accel_body") == [0.5, -0.25, -9.80665]
    assert _sim_json_read(line, "", "position") == [10.0, -3.5, 2.0]
    assert _sim_json_read(line, "", "velocity") == [1.0, 0.5, -0.1]
    assert _sim_json_read(line, "", "attitude") == [0.0, 0.0, 1.5]
    assert line[line.find("timestamp") + len("timestamp") + 2 :].startswith("12.5,")


def test_the_airspeed_is_optional() -> None:
    with_speed = JsonState(
        **{**{f: getattr(STATE, f) for f in STATE.__slots__}, "airspeed_m_s": 0.75}
    )
    assert b'"airspeed":0.75}' in state_line(with_speed)
    assert b"airspeed" not in state_line(STATE)


@given(st.floats(allow_nan=False, allow_infinity=False, width=64))
def test_every_finite_number_reads_back_as_precisely_as_sim_json_keeps_it(x: float) -> None:
    # the timestamp exactly (a double), the position (double) to 12 digits, the rest (floats
    # in SIM_JSON) to 9, which keeps every float32
    s = JsonState(x, (x, x, x), (x, x, x), (x, x, x), (x, x, x), (x, x, x))
    line = json.loads(state_line(s))
    assert line["timestamp"] == x
    assert line["position"] == pytest.approx([x, x, x], rel=5e-12, abs=0.0)
    for key in ("velocity", "attitude"):
        assert line[key] == pytest.approx([x, x, x], rel=5e-9, abs=0.0)
    assert line["imu"]["gyro"] == pytest.approx([x, x, x], rel=5e-9, abs=0.0)
    assert line["imu"]["accel_body"] == pytest.approx([x, x, x], rel=5e-9, abs=0.0)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_a_non_finite_state_is_refused(bad: float) -> None:
    s = JsonState(1.0, (0.0, 0.0, bad), (0.0, 0.0, -9.8), (0.0,) * 3, (0.0,) * 3, (0.0,) * 3)
    with pytest.raises(ValueError, match="must be finite"):
        state_line(s)
    with pytest.raises(ValueError, match="must be finite"):
        state_line(JsonState(1.0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, bad))
