"""companion.logs (schemas, messages, writer, reader): the log contract's topics, Foxglove schemas,
ENU poses, crash safety."""

from __future__ import annotations

import enum
import json
import math
import os
import re
import select
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from mcap.reader import make_reader

from companion.errors import HeaderlessLogError, LogError, SelosError
from companion.logs.messages import (
    enu_yaw_from_ned_heading,
    foxglove_time,
    location_message,
    path_message,
    pose_message,
)
from companion.logs.reader import read_log
from companion.logs.schemas import (
    CURRENT_STATE_FIELDS,
    GUIDANCE_EVENT_TOPIC,
    GUIDANCE_STATE_TOPIC,
    MAVLINK_RAW_TOPIC,
    MISSION_PATH_TOPIC,
    PREDEFINED_TOPICS,
    RUN_INFO_TOPIC,
    SIM_STATE_TOPIC,
    VEHICLE_LOCATION_TOPIC,
    VEHICLE_POSE_TOPIC,
)
from companion.logs.writer import LogWriter

ROOT = Path(__file__).resolve().parent.parent
S = 1_000_000_000  # ns per s

SIM_STATE = {
    "t_s": 1.5,
    "north_m": 4.0,
    "east_m": 5.0,
    "yaw_rad": 0.25,
    "u_m_s": 1.1,
    "v_m_s": -0.2,
    "r_rad_s": 0.01,
    "u_r_m_s": 1.0,
    "v_r_m_s": 0.1,
    "tau_x_n": 120.0,
    "tau_n_nm": -3.5,
    "current_north_m_s": 0.7071,
    "current_east_m_s": 0.7071,
}
GUIDANCE_STATE = {
    "t_s": 1.5,
    "leg": 0,
    "finished": False,
    "cross_track_m": -0.4,
    "along_track_m": 2.0,
    "radius_m": 1.2,
    "lookahead_m": 1.13,
    "course_cmd_rad": 0.5,
    "sideslip_rad": 0.1,
    "heading_cmd_rad": 0.4,
    "surge_cmd_m_s": 1.0,
    "law": "selos_continuous",
}
RUN_INFO = {"scenario": "paper", "law": "selos", "sideslip": True, "tau_x_max_n": 350.0}
GUIDANCE_EVENT = {
    "t_s": 31.15,
    "kind": "infeasible",
    "leg": 1,
    "leg_label": "to waypoint 2/3",
    "policy": "hold",
    "speed_made_good_m_s": -0.65,
    "speed_made_good_max_m_s": -0.07,
    "current_speed_m_s": 1.44,
    "current_direction_deg": 1.0,
    "text": "leg to waypoint 2/3: current 1.44 m/s towards 001 deg too strong",
}
#: /guidance/state of the companion and offline runs: with the current supervisor's fields
GUIDANCE_STATE_WITH_CURRENT = {
    **GUIDANCE_STATE,
    "current_north_m_s": 1.4,
    "current_east_m_s": 0.1,
    "current_speed_m_s": 1.4036,
    "current_direction_rad": 0.0713,
    "current_valid": True,
    "current_source": "water_track",
    "leg_infeasible": True,
    "holding": True,
    "speed_made_good_m_s": -0.07,
    "speed_made_good_max_m_s": None,
}
CUSTOM_SCHEMA = {
    "type": "object",
    "properties": {"i": {"type": "integer"}, "note": {"type": "string"}},
    "required": ["i"],
}


def write_every_topic(path: Path) -> None:
    with LogWriter(path, metadata={"command": "selos-bridge simulate paper.yaml"}) as log:
        log.write(RUN_INFO_TOPIC, 0, RUN_INFO)
        log.write(
            MISSION_PATH_TOPIC,
            0,
            path_message([(4, 5), (10, 5.0)], origin_lat_deg=41.9794, origin_lon_deg=2.8214),
        )
        log.write(SIM_STATE_TOPIC, 1_500_000_000, SIM_STATE)
        log.write(GUIDANCE_STATE_TOPIC, 1_500_000_000, GUIDANCE_STATE)
        log.write(GUIDANCE_EVENT_TOPIC, 31_150_000_000, GUIDANCE_EVENT)
        log.write(VEHICLE_POSE_TOPIC, 1_500_000_000, pose_message(1.5, 4.0, 5.0, 2.0, 0.25))
        log.write(VEHICLE_LOCATION_TOPIC, 1_500_000_000, location_message(1.5, 41.98, 2.82, -2.0))
        log.register("/custom", "test.Custom", CUSTOM_SCHEMA)
        log.write("/custom", 2 * S, {"i": 3, "note": "x"})
        log.write_mavlink(2 * S, b"\xfd\x09\x00\x00\x00\x01\x01", "out", "udpout:127.0.0.1:14550")
        log.write_mavlink(3 * S, b"\xfd\x01", "in", "udpout:127.0.0.1:14550")
        log.write_mavlink(4 * S, b"\xfe\x02", "in", "udpin:0.0.0.0:14551")


# --- round trips ------------------------------------------------------------------------------


def test_every_topic_round_trips(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    write_every_topic(path)
    run = read_log(path)
    assert run.complete
    assert run.profile == "selos"
    assert run.library.startswith("selos 0.1.0")
    assert run.metadata == {"command": "selos-bridge simulate paper.yaml"}
    assert run.topic(SIM_STATE_TOPIC) == [(1_500_000_000, SIM_STATE)]
    assert run.topic(GUIDANCE_STATE_TOPIC) == [(1_500_000_000, GUIDANCE_STATE)]
    assert run.topic(RUN_INFO_TOPIC) == [(0, RUN_INFO)]
    assert run.topic(MISSION_PATH_TOPIC) == [
        (
            0,
            {
                "waypoints_ned_m": [[4.0, 5.0], [10.0, 5.0]],
                "origin_lat_deg": 41.9794,
                "origin_lon_deg": 2.8214,
            },
        )
    ]
    assert run.topic(VEHICLE_POSE_TOPIC) == [
        (1_500_000_000, pose_message(1.5, 4.0, 5.0, 2.0, 0.25))
    ]
    assert run.topic(VEHICLE_LOCATION_TOPIC)[0][1]["latitude"] == 41.98
    assert run.topic("/custom") == [(2 * S, {"i": 3, "note": "x"})]
    assert run.topic("/nothing") == []
    assert run.schemas == {
        RUN_INFO_TOPIC: "selos.RunInfo",
        MISSION_PATH_TOPIC: "selos.Path",
        SIM_STATE_TOPIC: "selos.SimState",
        GUIDANCE_STATE_TOPIC: "selos.GuidanceState",
        GUIDANCE_EVENT_TOPIC: "selos.GuidanceEvent",
        VEHICLE_POSE_TOPIC: "foxglove.PoseInFrame",
        VEHICLE_LOCATION_TOPIC: "foxglove.LocationFix",
        "/custom": "test.Custom",
    }
    assert MAVLINK_RAW_TOPIC not in run.topics
    assert [(f.log_time_ns, f.direction, f.link, f.data) for f in run.mavlink] == [
        (2 * S, "out", "udpout:127.0.0.1:14550", b"\xfd\x09\x00\x00\x00\x01\x01"),
        (3 * S, "in", "udpout:127.0.0.1:14550", b"\xfd\x01"),
        (4 * S, "in", "udpin:0.0.0.0:14551", b"\xfe\x02"),
    ]


def test_the_file_is_what_foxglove_expects(tmp_path: Path) -> None:
    # Read with mcap's own indexed reader: JSON channels with jsonschema schemas, and one
    # schemaless `mavlink` channel per direction and link on /mavlink/raw.
    path = tmp_path / "run.mcap"
    write_every_topic(path)
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    assert len(summary.chunk_indexes) >= 1
    schemas = {s.name: s for s in summary.schemas.values()}
    for topic, (name, schema) in PREDEFINED_TOPICS.items():
        assert schemas[name].encoding == "jsonschema", topic
        assert json.loads(schemas[name].data) == schema
    channels = list(summary.channels.values())
    json_channels = [c for c in channels if c.topic != MAVLINK_RAW_TOPIC]
    assert all(c.message_encoding == "json" and c.schema_id != 0 for c in json_channels)
    mavlink = [c for c in channels if c.topic == MAVLINK_RAW_TOPIC]
    assert sorted((c.metadata["direction"], c.metadata["link"]) for c in mavlink) == [
        ("in", "udpin:0.0.0.0:14551"),
        ("in", "udpout:127.0.0.1:14550"),
        ("out", "udpout:127.0.0.1:14550"),
    ]
    assert all(c.message_encoding == "mavlink" and c.schema_id == 0 for c in mavlink)


def test_nan_and_infinity_become_null(tmp_path: Path) -> None:
    path = tmp_path / "nan.mcap"
    with LogWriter(path) as log:
        log.write(
            GUIDANCE_STATE_TOPIC,
            0,
            {**GUIDANCE_STATE, "sideslip_rad": math.nan, "radius_m": math.inf},
        )
        log.write(
            MISSION_PATH_TOPIC, 0, {"waypoints_ned_m": [(1.0, -math.inf)], "origin_lat_deg": None}
        )
    with path.open("rb") as f:
        raw = [m.data for _, _, m in make_reader(f).iter_messages()]
    assert b'"sideslip_rad":null' in raw[0]
    assert b'"radius_m":null' in raw[0]
    assert b"NaN" not in raw[0] and b"Infinity" not in raw[0]
    (_, guidance), = read_log(path).topic(GUIDANCE_STATE_TOPIC)  # fmt: skip
    assert guidance["sideslip_rad"] is None
    assert guidance["radius_m"] is None
    assert read_log(path).topic(MISSION_PATH_TOPIC)[0][1]["waypoints_ned_m"] == [[1.0, None]]


class Law(enum.Enum):
    SELOS = "selos"


def test_numpy_values_and_enums_are_written_as_plain_json(tmp_path: Path) -> None:
    path = tmp_path / "np.mcap"
    with LogWriter(path) as log:
        log.write(
            SIM_STATE_TOPIC,
            0,
            {**SIM_STATE, "t_s": np.float64(2.0), "north_m": np.float32("nan"), "yaw_rad": 1},
        )
        log.write(MISSION_PATH_TOPIC, 0, {"waypoints_ned_m": np.array([[1.0, 2.0], [3.0, np.nan]])})
        log.write(RUN_INFO_TOPIC, 0, {"law": Law.SELOS, "sideslip": np.bool_(True)})
    run = read_log(path)
    state = run.topic(SIM_STATE_TOPIC)[0][1]
    assert (state["t_s"], state["north_m"], state["yaw_rad"]) == (2.0, None, 1)
    assert run.topic(MISSION_PATH_TOPIC)[0][1]["waypoints_ned_m"] == [[1.0, 2.0], [3.0, None]]
    assert run.topic(RUN_INFO_TOPIC)[0][1] == {"law": "selos", "sideslip": True}


def test_identical_runs_give_identical_files(tmp_path: Path) -> None:
    write_every_topic(tmp_path / "a.mcap")
    write_every_topic(tmp_path / "b.mcap")
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()


# --- schemas ----------------------------------------------------------------------------------


def assert_foxglove_parses(schema: dict[str, Any], where: str) -> None:
    """The rules of Foxglove's JSON-Schema reader (`parseJsonSchema`, @foxglove/mcap-support):
    an object with properties, each of one type, arrays only of scalars or objects."""
    assert schema.get("type") == "object", where
    for name, field in schema["properties"].items():
        kind = field.get("type")
        if kind == "object":
            assert_foxglove_parses(field, f"{where}.{name}")
        elif kind == "array":
            item_kind = field["items"].get("type")
            assert item_kind in {"boolean", "string", "number", "integer", "object"}, name
            if item_kind == "object":
                assert_foxglove_parses(field["items"], f"{where}.{name}[]")
        else:
            assert kind in {"boolean", "string", "number", "integer"}, f"{where}.{name}: {kind}"


@pytest.mark.parametrize("topic", sorted(PREDEFINED_TOPICS))
def test_predefined_schemas_are_readable_by_foxglove(topic: str) -> None:
    name, schema = PREDEFINED_TOPICS[topic]
    assert schema["title"] == name
    assert_foxglove_parses(schema, name)


def test_foxglove_schemas_use_the_official_field_names() -> None:
    pose = PREDEFINED_TOPICS[VEHICLE_POSE_TOPIC][1]
    assert set(pose["properties"]) == {"timestamp", "frame_id", "pose"}
    assert pose["required"] == ["timestamp", "frame_id", "pose"]
    assert set(pose["properties"]["timestamp"]["properties"]) == {"sec", "nsec"}
    inner = pose["properties"]["pose"]["properties"]
    assert set(inner) == {"position", "orientation"}
    assert set(inner["position"]["properties"]) == {"x", "y", "z"}
    assert set(inner["orientation"]["properties"]) == {"x", "y", "z", "w"}
    fix = PREDEFINED_TOPICS[VEHICLE_LOCATION_TOPIC][1]
    assert fix["required"] == [
        "timestamp",
        "frame_id",
        "latitude",
        "longitude",
        "altitude",
        "position_covariance",
        "position_covariance_type",
    ]
    assert set(fix["properties"]) == set(fix["required"])


def validate(value: Any, schema: dict[str, Any], where: str = "$") -> None:
    """Enough JSON Schema for our schemas; null passes as a number (MAVLink's unknown)."""
    kind = schema.get("type")
    if kind == "object":
        assert isinstance(value, dict), where
        assert set(schema.get("required", ())) <= set(value), where
        patterns = schema.get("patternProperties", {})
        for key, item in value.items():
            if key in schema.get("properties", {}):
                validate(item, schema["properties"][key], f"{where}.{key}")
                continue
            matched = [p for p in patterns if re.search(p, key)]
            assert matched or schema.get("additionalProperties", True) is not False, key
            for pattern in matched:
                validate(item, patterns[pattern], f"{where}.{key}")
    elif kind == "array":
        assert isinstance(value, list), where
        assert schema.get("minItems", 0) <= len(value) <= schema.get("maxItems", 10**9), where
        for i, item in enumerate(value):
            validate(item, schema["items"], f"{where}[{i}]")
    elif kind == "number":
        assert value is None or type(value) in (int, float), where
    elif kind == "integer":
        assert type(value) is int, where
        assert schema.get("minimum", value) <= value <= schema.get("maximum", value), where
    elif kind == "string":
        assert isinstance(value, str), where
    elif kind == "boolean":
        assert isinstance(value, bool), where
    if "enum" in schema:
        assert value in schema["enum"], where


def test_written_messages_match_their_schemas(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    write_every_topic(path)
    run = read_log(path)
    for topic, (_, schema) in PREDEFINED_TOPICS.items():
        ((_, message),) = run.topic(topic)
        validate(message, schema, topic)
    validate({"waypoints_ned_m": [[1, 2]]}, PREDEFINED_TOPICS[MISSION_PATH_TOPIC][1])
    # the current supervisor's optional /guidance/state fields (docs/MODEL.md §9)
    validate(GUIDANCE_STATE_WITH_CURRENT, PREDEFINED_TOPICS[GUIDANCE_STATE_TOPIC][1])
    assert set(GUIDANCE_STATE_WITH_CURRENT) - set(GUIDANCE_STATE) == set(CURRENT_STATE_FIELDS)
    with pytest.raises(AssertionError):  # the validator does check the pairs
        validate({"waypoints_ned_m": [[1, 2, 3]]}, PREDEFINED_TOPICS[MISSION_PATH_TOPIC][1])


# --- message helpers --------------------------------------------------------------------------


def test_heading_north_faces_enu_plus_y() -> None:
    # GIVEN psi = 0 (north) WHEN converted THEN ENU yaw = pi/2: q = (0, 0, sin(pi/4), cos(pi/4))
    msg = pose_message(0.0, 1.0, 2.0, 3.0, 0.0)
    assert msg["pose"]["position"] == {"x": 2.0, "y": 1.0, "z": -3.0}
    q = msg["pose"]["orientation"]
    assert (q["x"], q["y"]) == (0.0, 0.0)
    assert q["z"] == pytest.approx(math.sin(math.pi / 4), abs=1e-15)
    assert q["w"] == pytest.approx(math.cos(math.pi / 4), abs=1e-15)
    assert msg["frame_id"] == "map"
    assert msg["timestamp"] == {"sec": 0, "nsec": 0}


@pytest.mark.parametrize(
    ("psi", "yaw_enu"),
    [
        (0.0, math.pi / 2),  # north
        (math.pi / 2, 0.0),  # east
        (math.pi, -math.pi / 2),  # south
        (-math.pi / 2, math.pi),  # west (pi and -pi are the same yaw)
        (math.pi / 4, math.pi / 4),  # north-east stays north-east
    ],
)
def test_enu_yaw_of_compass_headings(psi: float, yaw_enu: float) -> None:
    assert math.remainder(enu_yaw_from_ned_heading(psi) - yaw_enu, math.tau) == pytest.approx(
        0.0, abs=1e-15
    )


@given(st.floats(min_value=-10.0, max_value=10.0))
def test_pose_quaternion_points_the_body_x_axis_along_the_heading(psi: float) -> None:
    q = pose_message(1.0, 0.0, 0.0, 0.0, psi)["pose"]["orientation"]
    assert q["x"] ** 2 + q["y"] ** 2 + q["z"] ** 2 + q["w"] ** 2 == pytest.approx(1.0)
    # Body x rotated by a pure-z quaternion: (w^2 - z^2, 2 w z, 0) in ENU (east, north, up).
    east, north = q["w"] ** 2 - q["z"] ** 2, 2.0 * q["w"] * q["z"]
    assert east == pytest.approx(math.sin(psi), abs=1e-12)
    assert north == pytest.approx(math.cos(psi), abs=1e-12)


def test_zero_down_is_positive_zero_up() -> None:
    assert math.copysign(1.0, pose_message(0.0, 0.0, 0.0, 0.0, 0.0)["pose"]["position"]["z"]) > 0


def test_location_message_has_unknown_covariance() -> None:
    assert location_message(2.25, 41.9794, 2.8214, -3.0) == {
        "timestamp": {"sec": 2, "nsec": 250_000_000},
        "frame_id": "base_link",
        "latitude": 41.9794,
        "longitude": 2.8214,
        "altitude": -3.0,
        "position_covariance": [0.0] * 9,
        "position_covariance_type": 0,
    }


def test_foxglove_time_rounds_to_the_nanosecond() -> None:
    assert foxglove_time(1.5) == {"sec": 1, "nsec": 500_000_000}
    assert foxglove_time(0.9999999999) == {"sec": 1, "nsec": 0}
    with pytest.raises(LogError, match=r"t_s must be >= 0 for a Foxglove timestamp, got -1\.0"):
        foxglove_time(-1.0)
    with pytest.raises(LogError, match="yaw_rad must be finite, got nan"):
        pose_message(0.0, 0.0, 0.0, 0.0, math.nan)


def test_path_message_omits_a_missing_origin() -> None:
    assert path_message([(1, 2)]) == {"waypoints_ned_m": [[1.0, 2.0]]}


# --- crash safety -----------------------------------------------------------------------------


def test_a_file_cut_after_a_flushed_chunk_reads_back_up_to_it(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with LogWriter(path) as log:
        log.register("/t", "test.T", CUSTOM_SCHEMA)
        for i in range(5):
            log.write("/t", i, {"i": i})
        log.flush()
        flushed_size = path.stat().st_size
        for i in range(5, 10):
            log.write("/t", i, {"i": i})
    data = path.read_bytes()
    assert read_log(path).complete
    cuts = [
        (flushed_size, 5),  # right after the flushed chunk: no summary, no footer
        (flushed_size + 20, 5),  # inside the next chunk, which is dropped whole
        (len(data) - 1, 10),  # every record there, but the closing magic is cut
    ]
    for cut, expected in cuts:
        cut_path = tmp_path / f"cut{cut}.mcap"
        cut_path.write_bytes(data[:cut])
        run = read_log(cut_path)
        assert not run.complete
        assert [m["i"] for _, m in run.topic("/t")] == list(range(expected))


def test_chunks_are_flushed_every_second_of_log_time(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with LogWriter(path) as log:
        log.register("/t", "test.T", CUSTOM_SCHEMA)
        for i in range(10):  # 0.0 .. 0.9 s: stays in the open chunk
            log.write("/t", i * S // 10, {"i": i})
        size_before = path.stat().st_size
        log.write("/t", S, {"i": 10})  # 1 s after the first message: chunk closed and flushed
        snapshot = path.read_bytes()
    assert len(snapshot) > size_before
    (tmp_path / "snapshot.mcap").write_bytes(snapshot)
    assert [m["i"] for _, m in read_log(tmp_path / "snapshot.mcap").topic("/t")] == list(range(11))


CHILD = """
import signal, sys, time
from companion.logs.writer import LogWriter
# a process started in the background inherits SIGINT ignored; this one wants it
signal.signal(signal.SIGINT, signal.default_int_handler)
with LogWriter(sys.argv[1], metadata={"run": "child"}) as log:
    log.register("/t", "test.T", {"type": "object", "properties": {"i": {"type": "integer"}}})
    for i in range(25):
        log.write("/t", i * 100_000_000, {"i": i})  # every 0.1 s: flushed at 1.0 and 2.0 s
    print("ready", flush=True)
    time.sleep(60)
"""


@pytest.mark.parametrize(
    ("signum", "complete", "count"),
    [
        (signal.SIGINT, True, 25),  # KeyboardInterrupt leaves the with block: closed cleanly
        (signal.SIGTERM, False, 21),  # killed: the chunks flushed at 1.0 s and 2.0 s survive
    ],
)
def test_a_signalled_writer_leaves_a_readable_log(
    tmp_path: Path, signum: int, complete: bool, count: int
) -> None:
    path = tmp_path / "child.mcap"
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    with subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        env=env,
        text=True,
    ) as child:
        assert child.stdout is not None
        ready, _, _ = select.select([child.stdout], [], [], 30.0)  # against a hang
        assert ready, "the child did not get ready"
        assert child.stdout.readline().strip() == "ready"
        child.send_signal(signum)
        child.wait(timeout=10)
    run = read_log(path)
    assert run.complete is complete
    assert [m["i"] for _, m in run.topic("/t")] == list(range(count))
    assert run.metadata == {"run": "child"}


# --- reading errors ---------------------------------------------------------------------------


def test_reading_a_missing_file_names_it(tmp_path: Path) -> None:
    with pytest.raises(LogError, match=r"nope\.mcap: cannot read log: No such file"):
        read_log(tmp_path / "nope.mcap")


@pytest.mark.parametrize(
    ("content", "message", "headerless"),
    [
        # what a writer stopped before its header leaves: empty, cut in the magic, in the
        # header record (opcode 1, then its length)
        (b"", r"x\.mcap: not an MCAP log: it ends before its header", True),
        (b"\x89MC", r"x\.mcap: not an MCAP log: it ends before its header", True),
        (b"\x89MCAP0\r\n", r"x\.mcap: not an MCAP log: it ends before its header", True),
        (b"\x89MCAP0\r\n\x01\x20\0", r"x\.mcap: not an MCAP log: it ends before its header", True),
        (b"QGC WPL 110\n0 1 0 16\n", r"x\.mcap: not an MCAP file \(bad magic\)", False),
        (b"QGC", r"x\.mcap: not an MCAP file \(bad magic\)", False),  # shorter than the magic
    ],
)
def test_reading_a_file_that_is_not_mcap(
    tmp_path: Path, content: bytes, message: str, headerless: bool
) -> None:
    path = tmp_path / "x.mcap"
    path.write_bytes(content)
    with pytest.raises(LogError, match=message) as raised:
        read_log(path)
    assert isinstance(raised.value, HeaderlessLogError) is headerless


def test_reading_a_corrupt_chunk_fails_naming_the_file(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    write_every_topic(path)
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    chunk = summary.chunk_indexes[0]
    data = bytearray(path.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length - 8] ^= 0xFF  # inside the zstd data
    path.write_bytes(bytes(data))
    with pytest.raises(LogError, match=r"run\.mcap: corrupt MCAP log"):
        read_log(path)


def test_log_error_is_a_selos_value_error() -> None:
    assert issubclass(LogError, SelosError)
    assert issubclass(LogError, ValueError)


# --- writer misuse ----------------------------------------------------------------------------


@pytest.fixture
def log(tmp_path: Path) -> Any:
    with LogWriter(tmp_path / "w.mcap") as writer:
        yield writer


@pytest.mark.parametrize(
    ("topic", "time_ns", "message", "error"),
    [
        ("/other", 0, {"i": 1}, r"topic '/other' is not registered: call register\("),
        (
            SIM_STATE_TOPIC,
            0,
            {k: v for k, v in SIM_STATE.items() if k not in {"u_m_s", "tau_x_n"}},
            r"/sim/state: message lacks required field\(s\) tau_x_n, u_m_s of selos\.SimState",
        ),
        (
            GUIDANCE_STATE_TOPIC,
            0,
            {**GUIDANCE_STATE, "xte": 1.0},
            r"/guidance/state: unknown field\(s\) xte for selos\.GuidanceState",
        ),
        (
            MISSION_PATH_TOPIC,
            0,
            {"waypoints_ned_m": [], "origin": 1},
            r"unknown field\(s\) origin for selos\.Path",
        ),
        (RUN_INFO_TOPIC, -1, {}, r"log_time_ns must be an integer in \[0, 2\*\*64\), got -1"),
        (RUN_INFO_TOPIC, 1.5, {}, r"log_time_ns must be an integer in \[0, 2\*\*64\), got 1\.5"),
        (RUN_INFO_TOPIC, 0, {"x": object()}, r"/run/info: message cannot be written as JSON"),
        (RUN_INFO_TOPIC, 0, [1, 2], "/run/info: a message must be a mapping, got list"),
    ],
)
def test_write_rejects_what_the_contract_does_not_allow(
    log: LogWriter, topic: str, time_ns: Any, message: Any, error: str
) -> None:
    with pytest.raises(LogError, match=error):
        log.write(topic, time_ns, message)


def test_run_info_is_open_ended(log: LogWriter) -> None:
    log.write(RUN_INFO_TOPIC, 0, {"anything": "else"})
    log.close()
    assert read_log(log.path).topic(RUN_INFO_TOPIC) == [(0, {"anything": "else"})]


@pytest.mark.parametrize(
    ("args", "error"),
    [
        ((0, b"\xfd", "both", "udp"), "direction must be 'in' or 'out', got 'both'"),
        ((0, b"\xfd", "in", ""), "link must be a non-empty string"),
        ((0, b"", "in", "udp"), "an empty MAVLink frame cannot be logged"),
    ],
)
def test_write_mavlink_rejects_bad_arguments(log: LogWriter, args: Any, error: str) -> None:
    with pytest.raises(LogError, match=error):
        log.write_mavlink(*args)


def test_register_rejects_conflicts(log: LogWriter) -> None:
    log.register("/custom", "test.Custom", CUSTOM_SCHEMA)
    log.register("/custom", "test.Custom", CUSTOM_SCHEMA)  # the same again: nothing happens
    with pytest.raises(LogError, match=r"/custom is already registered with schema test\.Custom"):
        log.register("/custom", "test.Other", CUSTOM_SCHEMA)
    with pytest.raises(LogError, match=r"/sim/state is predefined with schema selos\.SimState"):
        log.register(SIM_STATE_TOPIC, "test.Custom", CUSTOM_SCHEMA)
    with pytest.raises(LogError, match=r"/mavlink/raw is written with write_mavlink\(\)"):
        log.register(MAVLINK_RAW_TOPIC, "x", CUSTOM_SCHEMA)
    with pytest.raises(LogError, match="must be an object schema with 'properties'"):
        log.register("/bad", "x", {"type": "array"})


def test_close_is_idempotent_and_final(tmp_path: Path) -> None:
    writer = LogWriter(tmp_path / "c.mcap")
    writer.close()
    writer.close()
    assert writer.closed
    with pytest.raises(LogError, match=r"c\.mcap: the log is closed"):
        writer.write(RUN_INFO_TOPIC, 0, {})
    assert read_log(tmp_path / "c.mcap").complete


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"metadata": {"k": 1}}, "metadata must map str to str, got 'k': 1"),
        ({"chunk_size_bytes": 0}, "chunk_size_bytes must be > 0"),
        ({"flush_interval_ns": 0}, "flush_interval_ns must be None or > 0"),
    ],
)
def test_writer_rejects_bad_options(tmp_path: Path, kwargs: dict[str, Any], error: str) -> None:
    with pytest.raises(LogError, match=error):
        LogWriter(tmp_path / "o.mcap", **kwargs)
    assert not (tmp_path / "o.mcap").exists()


def test_writer_into_a_missing_directory_names_the_file(tmp_path: Path) -> None:
    with pytest.raises(LogError, match=r"run\.mcap: cannot create log: No such file"):
        LogWriter(tmp_path / "no" / "run.mcap")
