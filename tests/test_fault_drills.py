"""Fault drills against ArduPilot's real ArduSub SITL (docs/FAULT_DRILLS.md), and the drill
harness's own arithmetic.

The drills are opt-in (marker `drill`): they run only when `SELOS_ARDUSUB_SITL` names an
`ardusub` binary built from ArduPilot's source, one SITL at a time, each in its own network
namespace (`sim_bridge.lab.sitl_drills`), a few minutes each. Each reads its outcome from
the firmware's telemetry at the ground station and from the companion's MCAP logs, and
checks that `selos-companion report` reads every log.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from sim_bridge.lab.sitl_ardusub import ENV_SITL
from sim_bridge.lab.sitl_drills import (
    DrillSpec,
    heading_wp,
    main,
    run_isolated,
    speed_below_after,
)

SITL = os.environ.get(ENV_SITL)
needs_sitl = pytest.mark.skipif(
    not SITL or not Path(SITL).is_file() or shutil.which("unshare") is None,
    reason=f"{ENV_SITL} does not name an ardusub binary (or no unshare)",
)


# --- the arithmetic ---------------------------------------------------------------------------


def test_the_waypoint_a_companion_line_heads_for() -> None:
    assert heading_wp("selos-companion: [  60.10 s] info: waypoint 3/7 (item 3)") == 3
    assert heading_wp("resumed towards waypoint 12/14") == 12
    assert heading_wp("pilot has control (mode MANUAL): setpoints stopped") is None


def test_still_is_below_the_limit_for_a_whole_second_after_the_fault() -> None:
    speeds = [(9.0, 0.0), (10.0, 1.0), (10.5, 0.1), (11.0, 0.5), (11.5, 0.1), (12.0, 0.1),
              (12.5, 0.05), (13.0, 0.3)]  # fmt: skip
    # before the fault (9.0) does not count; 10.5 is broken at 11.0; 11.5..12.5 holds 1 s
    assert speed_below_after(speeds, 10.0, 0.15) == 11.5
    assert speed_below_after(speeds, 10.0, 0.15, hold_s=2.0) is None


def test_a_drill_not_named_is_a_usage_error(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["run", "--drill", "nap", "--out", str(tmp_path), "--sitl", __file__])
    assert exc.value.code == 2 and "invalid choice: 'nap'" in capsys.readouterr().err


# --- the real autopilot (opt-in) --------------------------------------------------------------


def _drill(tmp_path: Path, drill: str, model: str = "vectored", speedup: float = 4.0) -> dict:
    assert SITL is not None
    result = run_isolated(DrillSpec(SITL, drill, model, speedup), tmp_path / drill)
    print(json.dumps({"measured": result.measured, "checks": result.checks}, indent=1))
    assert result.checks, result.notes
    failed = [name for name, ok in result.checks.items() if not ok]
    assert not failed, (failed, result.notes)
    return result.measured


@pytest.mark.drill
@needs_sitl
@pytest.mark.parametrize("model", ["vectored", "json"])
def test_pilot_takeover_stops_the_companion_which_resumes_the_leg_in_guided(
    tmp_path: Path, model: str
) -> None:
    # MANUAL, then POSHOLD, from the ground station mid-leg: no setpoint after the mode was
    # seen (at most one cycle), said at the ground station, GUIDED never taken back; back
    # in GUIDED the companion resumes the leg it was on. Then yaw stick in GUIDED
    measured = _drill(tmp_path, "takeover", model)
    for mode in ("MANUAL", "POSHOLD"):
        # the setpoint of a sample read before the heartbeat: one cycle
        assert measured[f"{mode}: setpoints after the mode was seen"] <= 1


@pytest.mark.drill
@needs_sitl
@pytest.mark.parametrize("model", ["vectored", "json"])
def test_a_killed_companion_started_again_resumes_the_leg_it_was_on(
    tmp_path: Path, model: str
) -> None:
    measured = _drill(tmp_path, "kill", model)
    assert measured["MISSION_CURRENT seq at the kill"] == 3
    assert measured["restarted companion heads for waypoint"] == 3


@pytest.mark.drill
@needs_sitl
def test_a_link_silent_for_10_s_and_60_s_is_ridden_out_and_the_leg_resumed(tmp_path: Path) -> None:
    # In real time: the companion's own link timeouts are on the wall clock, so a sped-up
    # SITL would make a 60 s vehicle-time outage a few seconds to the companion
    measured = _drill(tmp_path, "link", speedup=1.0)
    assert measured["10 s: setpoints sent into the silence (relay)"] <= 1
    assert measured["60 s: setpoints sent into the silence (relay)"] <= 1


@pytest.mark.drill
@needs_sitl
def test_signing_on_the_firmware_refuses_an_unsigned_sender_and_another_key(
    tmp_path: Path,
) -> None:
    measured = _drill(tmp_path, "signing")
    said = measured["companion with another key: said"]
    assert isinstance(said, str) and "signed with another key refused" in said


@pytest.mark.drill
@needs_sitl
@pytest.mark.parametrize("model", ["vectored", "json"])
def test_a_restarted_autopilot_is_waited_for_and_engaged_again(tmp_path: Path, model: str) -> None:
    measured = _drill(tmp_path, "restart", model)
    assert measured["companion: resumed towards"] == 3


@pytest.mark.drill
@needs_sitl
def test_a_lost_position_stops_the_companion_until_it_is_back(tmp_path: Path) -> None:
    measured = _drill(tmp_path, "gps")
    assert measured["resumed towards"] == 3
