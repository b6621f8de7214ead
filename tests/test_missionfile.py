"""companion.missions.files: QGC WPL 110 and .plan files, and missions <-> NED waypoints."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.errors import MissionError
from companion.missions.files import (
    format_plan,
    format_wpl,
    parse_plan,
    parse_wpl,
    read_mission,
    write_mission,
)
from companion.missions.geodesy import LATLON_TO_M
from companion.missions.model import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_DO_SET_SERVO,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_LOCAL_NED,
    MAV_FRAME_MISSION,
    Mission,
    MissionItem,
)
from companion.missions.waypoints import (
    NedWaypoint,
    mission_from_waypoints_ned,
    waypoints_ned_from_mission,
)

ROOT = Path(__file__).resolve().parent.parent
ORIGIN = (41.9794, 2.8214)
PAPER_WAYPOINTS_NED_M = [(10.0, 5.0), (14.0, 22.0), (21.0, 22.0), (26.0, 8.0), (32.0, 17.5)]
#: Rounding to the nearest 1e-7 degree moves a point by at most half a step per axis:
#: 0.5 * 1.1131884502 cm = 5.57 mm of latitude (longitude steps are shorter, by cos(lat)).
QUANTISATION_M = 0.5 * LATLON_TO_M + 1e-9


def item(seq: int, **changes: Any) -> MissionItem:
    base = MissionItem(
        seq=seq,
        frame=MAV_FRAME_GLOBAL_RELATIVE_ALT,
        command=MAV_CMD_NAV_WAYPOINT,
        current=0,
        autocontinue=1,
        param1=0.0,
        param2=0.0,
        param3=0.0,
        param4=0.0,
        x=419_794_898,
        y=28_214_060,
        z=-2.5,
    )
    return replace(base, **changes)


HOME = item(0, frame=MAV_FRAME_GLOBAL, current=1, x=419_794_000, y=28_214_000, z=0.0)
SPEED = item(
    2,
    frame=MAV_FRAME_MISSION,
    command=MAV_CMD_DO_CHANGE_SPEED,
    param1=1.0,
    param2=0.5,
    param3=-1.0,
    x=0,
    y=0,
    z=0.0,
)
SMALL = Mission(home=HOME, items=(item(1, param2=0.8), SPEED))

SMALL_WPL = (
    "QGC WPL 110\n"
    "0\t1\t0\t16\t0.00000000\t0.00000000\t0.00000000\t0.00000000\t41.97940000\t2.82140000\t"
    "0.000000\t1\n"
    "1\t0\t3\t16\t0.00000000\t0.80000000\t0.00000000\t0.00000000\t41.97948980\t2.82140600\t"
    "-2.500000\t1\n"
    "2\t0\t2\t178\t1.00000000\t0.50000000\t-1.00000000\t0.00000000\t0.00000000\t0.00000000\t"
    "0.000000\t1\n"
)


# --- QGC WPL 110 ------------------------------------------------------------------------------


def test_format_wpl_writes_tabs_and_eight_decimals() -> None:
    assert format_wpl(SMALL) == SMALL_WPL


def test_parse_wpl_reads_what_format_wpl_writes() -> None:
    assert parse_wpl(SMALL_WPL) == SMALL


def test_parse_wpl_rounds_coordinates_to_the_nearest_step() -> None:
    # GIVEN a Mission Planner line with 8 decimals, 41.97948989 deg = 419794898.9e-7
    text = (
        "QGC WPL 110\r\n"
        "0\t1\t0\t16\t0\t0\t0\t0\t41.979400\t2.821400\t0.000000\t1\r\n"
        "1\t0\t3\t16\t0\t0.8\t0\t0\t41.97948989\t-2.82140606\t-2\t1\r\n"
    )
    mission = parse_wpl(text)
    # THEN it rounds to ...899 (MAVProxy's int() would give ...898), and -...60.6 to ...61
    assert mission.items[0].x == 419_794_899
    assert mission.items[0].y == -28_214_061
    assert mission.home.x == 419_794_000
    assert mission.items[0].param2 == 0.8


def test_parse_wpl_accepts_spaces_bom_and_blank_lines() -> None:
    spaced = "\ufeff" + SMALL_WPL.replace("\t", "  ").replace("\n", "\n\n") + "   \n"
    assert parse_wpl(spaced) == SMALL


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", r"f\.waypoints:1: bad header: expected 'QGC WPL 110', got an empty line"),
        ("QGC WPL 120\n", r"f\.waypoints:1: bad header: expected 'QGC WPL 110', got 'QGC WPL 120'"),
        ("QGC WPL 110\n", r"f\.waypoints: no items: a QGC WPL file needs at least the home"),
        (
            "QGC WPL 110\n0 1 0 16 0 0 0 0 41 2 0\n",
            r"f\.waypoints:2: wrong field count: expected 12",
        ),
        (
            "QGC WPL 110\n0 1 0 16 0 0 0 0 41 2 0 1\n1 0 3 16 0 x 0 0 41 2 0 1\n",
            r"f\.waypoints:3: field 'param2' is not a number: 'x'",
        ),
        (
            "QGC WPL 110\n0 1 0 16.0 0 0 0 0 41 2 0 1\n",
            r"f\.waypoints:2: field 'command' is not an integer: '16\.0'",
        ),
        (
            "QGC WPL 110\n0 1 0 16 0 0 0 0 41 2 0 1\n2 0 3 16 0 0 0 0 41 2 0 1\n",
            r"f\.waypoints:3: non-monotonic index 2, expected 1",
        ),
        (
            "QGC WPL 110\n0 1 0 16 0 0 0 0 41 2 0 1\n\n1 0 3 16 0 0 0 0 91 2 0 1\n",
            r"f\.waypoints:4: latitude 91\.0 deg is outside \[-90, 90\]",
        ),
        (
            "QGC WPL 110\n0 1 0 16 0 0 0 0 nan 2 0 1\n",
            r"f\.waypoints:2: lat is not finite \(nan\)",
        ),
        (
            "QGC WPL 110\n0 1 0 16 0 0 0 0 41 2 0 7000\n",
            r"f\.waypoints:2: autocontinue = 7000 is outside \[0, 255\]",
        ),
    ],
)
def test_parse_wpl_errors_name_file_line_and_fault(text: str, message: str) -> None:
    with pytest.raises(MissionError, match=message):
        parse_wpl(text, source="f.waypoints")


# --- QGroundControl .plan ---------------------------------------------------------------------


def qgc_plan(items: list[Any], **mission_changes: Any) -> dict[str, Any]:
    """A .plan as QGroundControl 4 writes it (with keys we do not use)."""
    mission = {
        "cruiseSpeed": 15,
        "firmwareType": 3,
        "globalPlanAltitudeMode": 1,
        "hoverSpeed": 5,
        "items": items,
        "plannedHomePosition": [41.9794, 2.8214, 12.5],
        "vehicleType": 12,
        "version": 2,
    }
    mission.update(mission_changes)
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "QGroundControl",
        "mission": mission,
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


QGC_WAYPOINT = {
    "AMSLAltAboveTerrain": None,
    "Altitude": -2,
    "AltitudeMode": 1,
    "autoContinue": True,
    "command": 16,
    "doJumpId": 1,
    "frame": 3,
    "params": [0, 0.8, 0, None, 41.9794898, 2.821406, -2],
    "type": "SimpleItem",
}
QGC_SPEED = {
    "autoContinue": True,
    "command": 178,
    "doJumpId": 2,
    "frame": 2,
    "params": [1, 0.5, -1, 0, 0, 0, 0],
    "type": "SimpleItem",
}


def test_parse_plan_reads_a_qgroundcontrol_file() -> None:
    mission = parse_plan(json.dumps(qgc_plan([QGC_WAYPOINT, QGC_SPEED])))
    assert mission.home == replace(HOME, current=0, z=12.5)
    first = mission.items[0]
    assert (first.seq, first.command, first.frame, first.x, first.y) == (
        1,
        16,
        3,
        419_794_898,
        28_214_060,
    )
    assert first.param2 == 0.8
    assert math.isnan(first.param4)  # null -> NaN, MAVLink's "unset"
    assert mission.items[1] == replace(SPEED, current=0)


def test_format_plan_writes_an_ardupilot_submarine_plan() -> None:
    doc = json.loads(format_plan(replace(SMALL, items=(item(1, param4=math.nan), SPEED))))
    assert doc["fileType"] == "Plan"
    assert doc["version"] == 1
    assert doc["groundStation"] == "selos"
    assert doc["geoFence"] == {"version": 2, "circles": [], "polygons": []}
    assert doc["rallyPoints"] == {"version": 2, "points": []}
    mission = doc["mission"]
    assert (mission["version"], mission["firmwareType"], mission["vehicleType"]) == (2, 3, 12)
    assert mission["cruiseSpeed"] == mission["hoverSpeed"] == 1.0
    assert mission["plannedHomePosition"] == [41.9794, 2.8214, 0.0]
    assert mission["items"][0] == {
        "type": "SimpleItem",
        "command": 16,
        "frame": 3,
        "params": [0.0, 0.0, 0.0, None, 41.979_489_8, 2.821_406, -2.5],
        "autoContinue": True,
        "doJumpId": 1,
    }
    assert mission["items"][1]["doJumpId"] == 2


def test_plan_round_trip_keeps_nan_as_null() -> None:
    mission = replace(SMALL, items=(item(1, param4=math.nan),))
    again = parse_plan(format_plan(mission))
    assert math.isnan(again.items[0].param4)
    assert replace(again.items[0], param4=0.0) == replace(mission.items[0], param4=0.0)


def bad_plan(**changes: Any) -> str:
    plan = qgc_plan([QGC_WAYPOINT, QGC_SPEED])
    plan.update(changes)
    return json.dumps(plan)


def plan_with_item(index: int, new: Any) -> str:
    items: list[Any] = [QGC_WAYPOINT, QGC_SPEED]
    items[index] = new
    return json.dumps(qgc_plan(items))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("{\n  'x': 1}", r"m\.plan:2: not valid JSON"),
        ("[]", r"m\.plan: expected a JSON object, got list"),
        (bad_plan(fileType="GeoFence"), r"m\.plan: fileType is 'GeoFence', expected 'Plan'"),
        (json.dumps({"fileType": "Plan"}), r"m\.plan: missing key 'mission'"),
        (
            json.dumps(qgc_plan([], version=1)),
            r"m\.plan: mission: version is 1, only version 2 is supported",
        ),
        (
            json.dumps(qgc_plan([], plannedHomePosition=[41.0])),
            r"m\.plan: mission: plannedHomePosition must be \[lat, lon, alt\]",
        ),
        (
            json.dumps(qgc_plan([], plannedHomePosition=[141.0, 2.0, 0.0])),
            r"m\.plan: mission: plannedHomePosition: latitude 141\.0 deg is outside",
        ),
        (
            plan_with_item(1, {k: v for k, v in QGC_SPEED.items() if k != "command"}),
            r"m\.plan: mission\.items\[1\]: missing key 'command'",
        ),
        (
            plan_with_item(1, {"type": "ComplexItem", "complexItemType": "survey"}),
            r"m\.plan: mission\.items\[1\]: ComplexItem \(survey\) is not supported",
        ),
        (
            plan_with_item(0, {**QGC_WAYPOINT, "type": "Fence"}),
            r"mission\.items\[0\]: unknown item type 'Fence'",
        ),
        (
            plan_with_item(0, {**QGC_WAYPOINT, "params": [0, 0, 0]}),
            r"mission\.items\[0\]: params must be a list of 7 numbers or nulls",
        ),
        (
            plan_with_item(0, {**QGC_WAYPOINT, "params": [0, "a", 0, 0, 41, 2, 0]}),
            r"mission\.items\[0\]: params\[1\] must be a number or null, got 'a'",
        ),
        (
            plan_with_item(0, {**QGC_WAYPOINT, "params": [0, 0, 0, 0, None, 2, 0]}),
            r"mission\.items\[0\]: latitude \(params\[4\]\) is not finite",
        ),
        (
            plan_with_item(1, {**QGC_SPEED, "doJumpId": 5}),
            r"mission\.items\[1\]: non-monotonic doJumpId 5, expected 2",
        ),
        (
            plan_with_item(0, {**QGC_WAYPOINT, "frame": "3"}),
            r"mission\.items\[0\]: 'frame' must be an integer, got '3'",
        ),
        (
            plan_with_item(0, {**QGC_WAYPOINT, "autoContinue": "yes"}),
            r"mission\.items\[0\]: autoContinue must be true or false, got 'yes'",
        ),
    ],
)
def test_parse_plan_errors_name_file_item_and_fault(text: str, message: str) -> None:
    with pytest.raises(MissionError, match=message):
        parse_plan(text, source="m.plan")


# --- round trips through both formats ---------------------------------------------------------

# Values the text formats hold exactly: params to 1e-2 (8 decimals written), alt to 1e-3.
params = st.integers(min_value=-100_000, max_value=100_000).map(lambda k: k / 100)
alts = st.integers(min_value=-1_000_000, max_value=0).map(lambda k: k / 1000)
mission_items = st.builds(
    lambda cmd, frame, p, z, x, y, cur, ac: MissionItem(
        seq=0,
        frame=frame,
        command=cmd,
        current=cur,
        autocontinue=ac,
        param1=p[0],
        param2=p[1],
        param3=p[2],
        param4=p[3],
        x=x,
        y=y,
        z=z,
    ),
    st.sampled_from([16, 17, 19, 178, 183, 112]),
    st.sampled_from([0, 2, 3, 6, 10]),
    st.tuples(params, params, params, params),
    alts,
    st.integers(min_value=-900_000_000, max_value=900_000_000),
    st.integers(min_value=-1_800_000_000, max_value=1_800_000_000),
    st.integers(min_value=0, max_value=1),
    st.integers(min_value=0, max_value=1),
)
missions = st.lists(mission_items, min_size=1, max_size=8).map(
    lambda items: Mission(home=items[0], items=tuple(items[1:]))
)


@given(missions)
def test_wpl_round_trip_is_exact(mission: Mission) -> None:
    assert parse_wpl(format_wpl(mission)) == mission


@given(missions)
def test_plan_round_trip_is_exact_but_for_current(mission: Mission) -> None:
    # .plan files do not store the "current" flag; QGC reads every item as not current.
    expected = Mission(
        home=replace(
            mission.home, current=0, autocontinue=1, frame=0, command=16, param1=0.0,
            param2=0.0, param3=0.0, param4=0.0,
        ),
        items=tuple(replace(i, current=0) for i in mission.items),
    )  # fmt: skip
    assert parse_plan(format_plan(mission)) == expected


# --- files ------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["m.waypoints", "m.txt", "m.PLAN", "m.plan"])
def test_write_then_read_mission_by_extension_and_content(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    write_mission(path, SMALL)
    is_plan = name.lower().endswith(".plan")
    assert path.read_text().startswith("{" if is_plan else "QGC WPL 110\n")
    expected = replace(SMALL, home=replace(HOME, current=0)) if is_plan else SMALL
    assert read_mission(path) == expected


def test_read_mission_of_a_missing_file_names_it(tmp_path: Path) -> None:
    missing = tmp_path / "nope.waypoints"
    with pytest.raises(MissionError, match=r"nope\.waypoints: cannot read mission file: No such"):
        read_mission(missing)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", r"x\.mission: empty file, expected a mission"),
        (b"  \n\t", r"x\.mission: empty file"),
        (b"hello\n", r"x\.mission: not a mission file: expected a 'QGC WPL 110' header or"),
        (b"\xff\xfe\x00", r"x\.mission: not a mission file: not UTF-8 text \(byte 0\)"),
        (b"QGC WPL 100\n", r"x\.mission:1: bad header: expected 'QGC WPL 110', got 'QGC WPL 100'"),
        (b'  {"fileType": "Plan"}', r"x\.mission: missing key 'mission'"),
    ],
)
def test_read_mission_recognises_the_format_by_content(
    tmp_path: Path, content: bytes, message: str
) -> None:
    path = tmp_path / "x.mission"
    path.write_bytes(content)
    with pytest.raises(MissionError, match=message):
        read_mission(path)


def test_write_mission_into_a_missing_directory_names_the_file(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match=r"m\.plan: cannot write mission file: No such"):
        write_mission(tmp_path / "no" / "m.plan", SMALL)


# --- missions <-> NED waypoints ---------------------------------------------------------------


def test_mission_from_waypoints_ned_builds_a_sub_mission() -> None:
    mission = mission_from_waypoints_ned(
        [(10.0, 5.0), (0.0, 0.0)], *ORIGIN, depth_m=3.0, acceptance_radius_m=0.8
    )
    assert (mission.home.frame, mission.home.x, mission.home.y, mission.home.z) == (
        MAV_FRAME_GLOBAL,
        419_794_000,
        28_214_000,
        0.0,
    )
    first, back_home = mission.items
    assert (first.seq, first.command, first.frame, first.z, first.param2) == (
        1,
        MAV_CMD_NAV_WAYPOINT,
        MAV_FRAME_GLOBAL_RELATIVE_ALT,
        -3.0,
        0.8,
    )
    # 10 m north is 10 / 0.011131884502 = 898.32 steps -> 898 (nearest)
    assert first.x == 419_794_000 + 898
    assert (back_home.x, back_home.y) == (mission.home.x, mission.home.y)


def test_zero_depth_is_written_as_positive_zero() -> None:
    mission = mission_from_waypoints_ned([(10.0, 5.0)], *ORIGIN)
    assert math.copysign(1.0, mission.items[0].z) == 1.0
    assert mission.items[0].param2 == 0.0
    assert "\t-0.000000\t" not in format_wpl(mission)


@pytest.mark.parametrize(
    ("waypoints", "kwargs", "message"),
    [
        ([], {}, "a mission needs at least one waypoint"),
        ([(1.0,)], {}, r"waypoint 0: expected \[north_m, east_m\] finite numbers, got \(1\.0,\)"),
        ([(1.0, 2.0), (1.0, math.nan)], {}, "waypoint 1: expected"),
        ([(1.0, 2.0)], {"depth_m": -1.0}, "depth_m must be finite and >= 0, got -1.0"),
        ([(1.0, 2.0)], {"acceptance_radius_m": 0.0}, "acceptance_radius_m must be None or"),
        ([(0.0, 0.001)], {"origin": (0.0, 0.0)}, "waypoint 0 rounds to lat/lon 0/0"),
    ],
)
def test_mission_from_waypoints_ned_rejects_bad_input(
    waypoints: list[tuple[float, ...]], kwargs: dict[str, Any], message: str
) -> None:
    origin = kwargs.pop("origin", ORIGIN)
    with pytest.raises(MissionError, match=message):
        mission_from_waypoints_ned(waypoints, *origin, **kwargs)


@given(
    st.lists(
        st.tuples(
            st.floats(min_value=-1000.0, max_value=1000.0),
            st.floats(min_value=-1000.0, max_value=1000.0),
        ),
        min_size=1,
        max_size=6,
    ),
    # Away from lat/lon 0/0, which a NAV_WAYPOINT cannot hold (ArduPilot reads it as "here").
    st.one_of(st.floats(min_value=-80.0, max_value=-1.0), st.floats(min_value=1.0, max_value=80.0)),
    st.floats(min_value=-179.0, max_value=179.0),
)
def test_waypoints_round_trip_within_half_a_step(
    waypoints: list[tuple[float, float]], lat0: float, lon0: float
) -> None:
    mission = mission_from_waypoints_ned(waypoints, lat0, lon0, acceptance_radius_m=1.5)
    back, warnings = waypoints_ned_from_mission(parse_wpl(format_wpl(mission)), lat0, lon0)
    assert warnings == []
    assert len(back) == len(waypoints)
    for (north_m, east_m), got in zip(waypoints, back, strict=True):
        assert abs(got.north_m - north_m) <= QUANTISATION_M
        assert abs(got.east_m - east_m) <= QUANTISATION_M
        assert got.acceptance_radius_m == 1.5
        assert got.speed_m_s is None


def sub_mission(*items: MissionItem) -> Mission:
    return Mission(home=HOME, items=items)


def test_change_speed_applies_to_the_following_legs() -> None:
    mission = sub_mission(
        item(1),
        replace(SPEED, param2=0.6),
        item(3, param2=0.8),
        item(4, param2=math.nan),
        replace(SPEED, param2=-1.0),  # "no change"
        item(6),
        replace(SPEED, param1=2.0, param2=0.2),  # climb speed: not the surge speed
        item(8),
        item(9, command=MAV_CMD_DO_SET_SERVO, frame=MAV_FRAME_MISSION),
    )
    waypoints, warnings = waypoints_ned_from_mission(mission, *ORIGIN, source="m.plan")
    assert [w.speed_m_s for w in waypoints] == [None, 0.6, 0.6, 0.6, 0.6]
    assert [w.acceptance_radius_m for w in waypoints] == [None, 0.8, None, None, None]
    assert warnings == [
        "m.plan: item 5: DO_CHANGE_SPEED with speed -1 m/s leaves the speed unchanged",
        "m.plan: item 7: DO_CHANGE_SPEED of speed type 2 (climb/descent) ignored",
        "m.plan: item 9: command 183 (DO_SET_SERVO) skipped (not a navigation command; "
        "the guidance ignores it)",
    ]
    assert waypoints[0] == NedWaypoint(*waypoints[0])  # a tuple: unpacks as (n, e, r, s)
    north_m, east_m, _, _ = waypoints[0]
    assert north_m == pytest.approx(898 * LATLON_TO_M)
    assert east_m == pytest.approx(60 * LATLON_TO_M * math.cos(math.radians(41.97944491)))


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        (
            item(2, command=MAV_CMD_NAV_LOITER_UNLIM),
            r"m\.plan: item 2: navigation command 17 \(NAV_LOITER_UNLIM\) is not supported, "
            r"only NAV_WAYPOINT \(16\)",
        ),
        (
            item(2, frame=MAV_FRAME_LOCAL_NED),
            r"item 2: NAV_WAYPOINT in local frame 1 \(LOCAL_NED\); ArduSub refuses local",
        ),
        (
            item(2, frame=MAV_FRAME_MISSION),
            r"item 2: NAV_WAYPOINT in frame 2 \(MISSION\), expected a global frame",
        ),
        (item(2, x=0, y=0), r"item 2: NAV_WAYPOINT at lat/lon 0/0 means 'here' on ArduPilot"),
    ],
)
def test_waypoints_ned_from_mission_refuses_what_offline_guidance_cannot_follow(
    bad: MissionItem, message: str
) -> None:
    with pytest.raises(MissionError, match=message):
        waypoints_ned_from_mission(sub_mission(item(1), bad), *ORIGIN, source="m.plan")


def test_a_mission_without_waypoints_is_refused() -> None:
    with pytest.raises(MissionError, match="the mission has no NAV_WAYPOINT items"):
        waypoints_ned_from_mission(sub_mission(SPEED), *ORIGIN)


# --- the paper's mission files ----------------------------------------------------------------


@pytest.mark.parametrize("name", ["paper.waypoints", "paper.plan"])
def test_paper_mission_files_hold_the_paper_waypoints(name: str) -> None:
    # GIVEN the committed file, WHEN read and converted about the paper's origin, THEN the
    # waypoints are the paper's to within the 1e-7 degree quantisation (QUANTISATION_M).
    mission = read_mission(ROOT / "missions" / name)
    assert (mission.home.lat_deg, mission.home.lon_deg, mission.home.z) == (*ORIGIN, 0.0)
    waypoints, warnings = waypoints_ned_from_mission(mission, *ORIGIN)
    assert warnings == []
    assert len(waypoints) == len(PAPER_WAYPOINTS_NED_M)
    for (north_m, east_m), got in zip(PAPER_WAYPOINTS_NED_M, waypoints, strict=True):
        assert abs(got.north_m - north_m) <= QUANTISATION_M
        assert abs(got.east_m - east_m) <= QUANTISATION_M
        assert got.acceptance_radius_m == 0.8
        assert got.speed_m_s is None
    assert all(i.frame == MAV_FRAME_GLOBAL_RELATIVE_ALT and i.z == 0.0 for i in mission.items)


def test_paper_mission_files_are_what_the_writers_produce() -> None:
    # The files are generated, not hand-edited: regenerating them changes nothing.
    mission = mission_from_waypoints_ned(PAPER_WAYPOINTS_NED_M, *ORIGIN, acceptance_radius_m=0.8)
    missions_dir = ROOT / "missions"
    assert (missions_dir / "paper.waypoints").read_text() == format_wpl(mission)
    assert (missions_dir / "paper.plan").read_text() == format_plan(mission)
