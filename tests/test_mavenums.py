"""The shared MAVLink enumerations carry the wire values of pymavlink's dialect."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.mavlink.enums import (
    MavParamType,
    MavResult,
    MissionResult,
    MissionType,
    Severity,
    SubMode,
)


@pytest.mark.parametrize(
    ("enum_type", "prefix"),
    [
        (MavResult, "MAV_RESULT_"),
        (MissionResult, "MAV_MISSION_"),
        (MissionType, "MAV_MISSION_TYPE_"),
        (Severity, "MAV_SEVERITY_"),
        (MavParamType, "MAV_PARAM_TYPE_"),
    ],
)
def test_values_match_pymavlink(enum_type, prefix: str) -> None:
    for member in enum_type:
        if member is MavResult.CANCELLED:
            # MAV_RESULT_CANCELLED = 6 is in common.xml but not in pymavlink 2.4.50's dialect
            assert mavlink.MAV_RESULT_COMMAND_LONG_ONLY == 7
            continue
        assert getattr(mavlink, prefix + member.name) == member.value, member


def test_ardusub_mode_numbers() -> None:
    for member in SubMode:
        assert mavlink.enums["SUB_MODE"][member.value].name == f"SUB_MODE_{member.name}"


def test_command_and_mode_flag_numbers_match_pymavlink() -> None:
    import companion.mavlink.enums as enums

    names = [n for n in dir(enums) if n.startswith(("MAV_CMD_", "MAV_MODE_FLAG_"))]
    assert len(names) >= 14
    for name in names:
        assert getattr(mavlink, name) == getattr(enums, name), name


def test_the_frame_bound_is_pymavlinks() -> None:
    from companion.missions.model import MAV_FRAME_ENUM_END

    frames = [v for v in mavlink.enums["MAV_FRAME"] if v != mavlink.MAV_FRAME_ENUM_END]
    assert mavlink.MAV_FRAME_ENUM_END == MAV_FRAME_ENUM_END == max(frames) + 1
