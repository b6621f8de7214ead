"""companion.missions.model: MISSION_ITEM_INT records, 1e-7 degree conversion, home-at-seq-0."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.errors import MissionError
from companion.missions.model import (
    MAV_CMD_CONDITION_DELAY,
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_DO_DIGICAM_CONTROL,
    MAV_CMD_DO_JUMP,
    MAV_CMD_NAV_ATTITUDE_TIME,
    MAV_CMD_NAV_LAST,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_SET_YAW_SPEED,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    Mission,
    MissionItem,
    deg_to_e7,
    describe_command,
    describe_frame,
    e7_to_deg,
    is_nav_command,
    xy_is_position,
)


def waypoint(seq: int, lat_deg: float = 41.9794, lon_deg: float = 2.8214) -> MissionItem:
    return MissionItem.global_position(seq=seq, lat_deg=lat_deg, lon_deg=lon_deg, alt_m=-2.0)


# --- degrees <-> 1e-7 degrees -----------------------------------------------------------------


def test_deg_to_e7_rounds_to_nearest_not_towards_zero() -> None:
    # GIVEN values just below a 1e-7 step, WHEN converted, THEN they round up in magnitude,
    # where MAVProxy's int(x * 1e7) would truncate to 0 and 419793999.
    assert deg_to_e7(0.99e-7) == 1
    assert deg_to_e7(-0.99e-7) == -1
    assert deg_to_e7(41.97939999) == 419794000
    assert deg_to_e7(-2.82140001) == -28214000


def test_deg_to_e7_of_the_paper_origin_is_exact() -> None:
    assert deg_to_e7(41.9794) == 419_794_000
    assert deg_to_e7(2.8214) == 28_214_000
    assert e7_to_deg(419_794_000) == 41.9794


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_deg_to_e7_rejects_non_finite(bad: float) -> None:
    with pytest.raises(ValueError, match="non-finite angle"):
        deg_to_e7(bad)


@given(st.integers(min_value=-(2**31), max_value=2**31 - 1))
def test_e7_round_trips_exactly(e7: int) -> None:
    assert deg_to_e7(e7_to_deg(e7)) == e7


@given(st.floats(min_value=-180.0, max_value=180.0))
def test_deg_to_e7_error_is_at_most_half_a_step(deg: float) -> None:
    assert abs(e7_to_deg(deg_to_e7(deg)) - deg) <= 0.5e-7 + 1e-15


# --- command and frame classification ---------------------------------------------------------


@pytest.mark.parametrize(
    ("command", "nav"),
    [
        (MAV_CMD_NAV_WAYPOINT, True),
        (MAV_CMD_NAV_LOITER_UNLIM, True),
        (MAV_CMD_NAV_LAST, True),
        (96, False),
        (MAV_CMD_CONDITION_DELAY, False),
        (MAV_CMD_DO_JUMP, False),
        (MAV_CMD_DO_CHANGE_SPEED, False),
        (MAV_CMD_NAV_SET_YAW_SPEED, True),  # ArduPilot's exceptions above NAV_LAST
        (MAV_CMD_NAV_ATTITUDE_TIME, True),
    ],
)
def test_is_nav_command_follows_ardupilot(command: int, nav: bool) -> None:
    assert is_nav_command(command) is nav


def test_xy_of_digicam_commands_are_not_positions() -> None:
    assert xy_is_position(MAV_CMD_NAV_WAYPOINT)
    assert not xy_is_position(MAV_CMD_DO_DIGICAM_CONTROL)


def test_describe_names_known_numbers_only() -> None:
    assert describe_command(16) == "16 (NAV_WAYPOINT)"
    assert describe_command(178) == "178 (DO_CHANGE_SPEED)"
    assert describe_command(95) == "95"  # NAV_LAST is a bound, not a command
    assert describe_command(31000) == "31000"
    assert describe_frame(3) == "3 (GLOBAL_RELATIVE_ALT)"
    assert describe_frame(1) == "1 (LOCAL_NED)"


# --- MissionItem ------------------------------------------------------------------------------


def test_global_position_builds_a_sub_waypoint() -> None:
    item = MissionItem.global_position(
        seq=3, lat_deg=41.9794, lon_deg=2.8214, alt_m=-5.0, param2=0.8
    )
    assert (item.seq, item.frame, item.command) == (3, MAV_FRAME_GLOBAL_RELATIVE_ALT, 16)
    assert (item.x, item.y, item.z) == (419_794_000, 28_214_000, -5.0)
    assert (item.current, item.autocontinue, item.param2) == (0, 1, 0.8)
    assert item.lat_deg == 41.9794
    assert item.lon_deg == 2.8214
    assert item.is_nav
    assert item.is_global_frame
    assert item.mission_type == 0


def test_float_fields_are_stored_as_float() -> None:
    item = replace(waypoint(1), param1=2, z=-3)
    assert type(item.param1) is float
    assert type(item.z) is float


def test_nan_params_are_allowed_as_unset() -> None:
    assert math.isnan(replace(waypoint(1), param4=math.nan).param4)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"seq": -1}, r"seq = -1 is outside \[0, 65535\]"),
        ({"frame": 256}, r"frame = 256 is outside \[0, 255\]"),
        ({"x": 2**31}, r"x = 2147483648 is outside"),
        ({"command": 16.0}, "command must be an integer, got 16.0"),
        ({"autocontinue": True}, "autocontinue must be an integer, got True"),
        ({"param1": "1"}, "param1 must be a number"),
        ({"z": math.inf}, "z must not be infinite"),
        ({"x": 900_000_001}, r"latitude 90.0000001 deg is outside \[-90, 90\] \(item 1"),
        ({"y": -1_800_000_001}, r"longitude -180.0000001 deg is outside \[-180, 180\]"),
    ],
)
def test_mission_item_rejects_out_of_range_fields(changes: dict[str, object], message: str) -> None:
    with pytest.raises(MissionError, match=message):
        replace(waypoint(1), **changes)  # type: ignore[arg-type]


def test_non_position_commands_may_carry_any_int32_xy() -> None:
    item = replace(waypoint(1), command=MAV_CMD_DO_DIGICAM_CONTROL, x=2**31 - 1)
    assert item.x == 2**31 - 1


# --- Mission ----------------------------------------------------------------------------------


def test_mission_renumbers_home_zero_then_items() -> None:
    # GIVEN items numbered arbitrarily, WHEN a Mission is built, THEN seq is positional.
    mission = Mission(home=waypoint(7), items=(waypoint(5), waypoint(5), waypoint(1)))
    assert [item.seq for item in mission.all_items()] == [0, 1, 2, 3]
    assert mission.count == 4
    assert mission.all_items()[0] == replace(waypoint(0))


def test_mission_accepts_a_list_of_items() -> None:
    mission = Mission(home=waypoint(0), items=[waypoint(1)])  # type: ignore[arg-type]
    assert isinstance(mission.items, tuple)


def test_from_items_splits_home_and_items() -> None:
    mission = Mission.from_items([waypoint(0), waypoint(1), waypoint(2)])
    assert mission.home == waypoint(0)
    assert mission.items == (waypoint(1), waypoint(2))


def test_from_items_rejects_out_of_order_seq() -> None:
    with pytest.raises(MissionError, match=r"position 2 has seq 3, expected 2"):
        Mission.from_items([waypoint(0), waypoint(1), waypoint(3)])


def test_from_items_rejects_an_empty_mission() -> None:
    with pytest.raises(MissionError, match=r"needs at least its home item \(seq 0\)"):
        Mission.from_items([])


def test_mission_rejects_mixed_mission_types() -> None:
    with pytest.raises(MissionError, match="item 1 has mission_type 1, but home has 0"):
        Mission(home=waypoint(0), items=(replace(waypoint(1), mission_type=1),))


@given(st.integers(min_value=0, max_value=20))
def test_all_items_round_trip_through_from_items(n: int) -> None:
    mission = Mission(home=waypoint(0), items=tuple(waypoint(0, 41.0 + i * 1e-4) for i in range(n)))
    assert Mission.from_items(mission.all_items()) == mission


def test_constants_match_the_ardupilotmega_dialect() -> None:
    # The module must not import pymavlink (plumbing); the test cross-checks every number.
    from pymavlink.dialects.v20 import ardupilotmega as dialect

    import companion.missions.model as mission_module

    names = [n for n in vars(mission_module) if n.startswith(("MAV_CMD_", "MAV_FRAME_"))]
    assert len(names) > 30
    for name in names:
        assert getattr(mission_module, name) == getattr(dialect, name), name
