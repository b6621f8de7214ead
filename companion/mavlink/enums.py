"""MAVLink enumerations both processes use (MAVLink common and ArduSub's mode numbers).

Pure: no pymavlink. The numbers are the wire values; a test checks them against
pymavlink's ardupilotmega dialect.
"""

from __future__ import annotations

import enum
from typing import Final

# MAV_CMD numbers of the commands the two processes exchange (mission commands: mission.py).
MAV_CMD_DO_SET_MISSION_CURRENT: Final = 224
MAV_CMD_MISSION_START: Final = 300
MAV_CMD_COMPONENT_ARM_DISARM: Final = 400
MAV_CMD_GET_HOME_POSITION: Final = 410
MAV_CMD_GET_MESSAGE_INTERVAL: Final = 510
MAV_CMD_SET_MESSAGE_INTERVAL: Final = 511
MAV_CMD_REQUEST_MESSAGE: Final = 512
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: Final = 520
MAV_CMD_DO_SET_MODE: Final = 176

# MAV_MODE_FLAG bits of HEARTBEAT.base_mode.
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: Final = 1
MAV_MODE_FLAG_GUIDED_ENABLED: Final = 8
MAV_MODE_FLAG_STABILIZE_ENABLED: Final = 16
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED: Final = 64
MAV_MODE_FLAG_SAFETY_ARMED: Final = 128
#: EKF_STATUS_REPORT flags: an absolute horizontal position, and the constant-position
#: mode an ArduPilot EKF falls back to without one.
EKF_POS_HORIZ_ABS: Final = 16
EKF_CONST_POS_MODE: Final = 128


class SubMode(enum.IntEnum):
    """ArduSub flight modes (`ArduSub/defines.h` control_mode_t)."""

    STABILIZE = 0
    ACRO = 1
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    CIRCLE = 7
    SURFACE = 9
    POSHOLD = 16
    MANUAL = 19

    @property
    def needs_position(self) -> bool:
        """Modes ArduSub refuses without a position estimate."""
        return self in (SubMode.AUTO, SubMode.GUIDED, SubMode.CIRCLE, SubMode.POSHOLD)

    @property
    def guided_flag(self) -> bool:
        """Modes that set MAV_MODE_FLAG_GUIDED_ENABLED in HEARTBEAT.base_mode."""
        return self in (SubMode.AUTO, SubMode.GUIDED, SubMode.CIRCLE, SubMode.POSHOLD)


def mode_name(mode: int) -> str:
    """`GUIDED` for 4, `mode 42` for numbers ArduSub does not define."""
    try:
        return SubMode(mode).name
    except ValueError:
        return f"mode {mode}"


class MavResult(enum.IntEnum):
    """MAV_RESULT."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5
    CANCELLED = 6


class MissionResult(enum.IntEnum):
    """MAV_MISSION_RESULT."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID = 5
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15


class MissionType(enum.IntEnum):
    """MAV_MISSION_TYPE (ALL only in MISSION_CLEAR_ALL)."""

    MISSION = 0
    FENCE = 1
    RALLY = 2
    ALL = 255


class Severity(enum.IntEnum):
    """MAV_SEVERITY."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


class MavParamType(enum.IntEnum):
    """MAV_PARAM_TYPE (the types the companion's parameters use, and the other integers a
    ground station may name in PARAM_SET)."""

    UINT8 = 1
    INT8 = 2
    UINT16 = 3
    INT16 = 4
    UINT32 = 5
    INT32 = 6
    REAL32 = 9


class SystemStatus(enum.IntEnum):
    """MAV_STATE values the bridge reports."""

    STANDBY = 3
    ACTIVE = 4
    CRITICAL = 5


class MissionState(enum.IntEnum):
    """MISSION_STATE (MISSION_CURRENT.mission_state)."""

    UNKNOWN = 0
    NO_MISSION = 1
    NOT_STARTED = 2
    ACTIVE = 3
    PAUSED = 4
    COMPLETE = 5


def mission_result_name(result: int) -> str:
    try:
        return MissionResult(result).name
    except ValueError:
        return f"result {result}"
