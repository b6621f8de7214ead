"""The run loop's collaborators on their own, with hand-derived values: the vehicle clock
across restarts, the repeat filter and the STATUSTEXT numbering of what is said, sample
assembly (attitude and water-speed pairing, duplicates), the stream-rate check, and which
heartbeats make an autopilot. `tests/test_companion_runner.py` runs them together against
the bridge's vehicle; these pin the edges that a whole run reaches only by chance."""

from __future__ import annotations

import math
from typing import Any

import pytest

from companion.core.guidance_params import GuidanceParams
from companion.core.progress import Progress
from companion.mavlink.messages import Attitude, Heartbeat, LocalPosition
from companion.run.connection import Connection, Contact, VehicleClock
from companion.run.engage import Follower, Level, Phase
from companion.run.navigation import Navigation
from companion.run.operator import Operator, RepeatFilter, progress_fields
from companion.settings import LinkConfig

# --- the vehicle clock ------------------------------------------------------------------------


def test_the_vehicle_clock_follows_time_boot_ms_until_a_restart_then_continues() -> None:
    clock = VehicleClock(period_s=0.05)  # 20 Hz
    assert clock.convert(1_000) == (1.0, False)
    clock.advance(1.0)
    assert clock.convert(2_000) == (2.0, False)
    clock.advance(2.0)
    # a new boot (2.0 s -> 0.1 s): it continues one period after the clock, 2.05 s
    t_s, restarted = clock.convert(100)
    assert restarted and t_s == pytest.approx(2.05)
    clock.advance(t_s)
    # and the new boot's time runs on from there: 0.6 s of it later is 2.55 s
    assert clock.convert(600) == (pytest.approx(2.55), False)


def test_a_small_step_back_is_a_reordered_datagram_not_a_restart() -> None:
    clock = VehicleClock(period_s=0.05)
    clock.convert(5_000)
    clock.advance(5.0)
    # exactly RESTART_JUMP_S (1 s) back, and less: converted as they are, no restart
    assert clock.convert(4_000) == (4.0, False)
    assert clock.convert(4_950) == (4.95, False)
    # the reference stays the latest time seen: 1.001 s behind 5.0 s is a restart
    assert clock.convert(3_999)[1]


def test_the_vehicle_clock_never_goes_back() -> None:
    clock = VehicleClock(period_s=0.05)
    clock.advance(3.0)
    clock.advance(2.0)  # a late sample
    assert clock.t_s == 3.0


# --- what is said -----------------------------------------------------------------------------


def test_the_repeat_filter_allows_one_per_key_per_window() -> None:
    repeats = RepeatFilter(interval_s=5.0)
    assert repeats.allow("rate", 100.0)
    assert not repeats.allow("rate", 104.9)
    assert repeats.allow("gap", 104.9)  # keys are independent
    assert repeats.allow("rate", 105.0)  # the window restarts from the one allowed
    assert not repeats.allow("rate", 109.0)


class Said:
    """The operator's sinks, recorded."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.status: list[dict[str, Any]] = []
        self.sent: list[Any] = []


def make_operator(said: Said) -> Operator:
    return Operator(
        report=said.lines.append, status=said.status.append, send=said.sent.append, log=None
    )


def say(op: Operator, text: str, *, now_s: float = 0.0, to_autopilot: bool = True, key=None):
    op.say(
        Level.WARNING,
        text,
        now_s=now_s,
        t_s=12.345,
        phase=Phase.ENGAGED,
        to_autopilot=to_autopilot,
        fields=lambda: {"phase": "engaged"},
        key=key,
    )


def test_each_text_said_gets_its_own_statustext_id_and_one_report_line() -> None:
    said = Said()
    op = make_operator(said)
    long = "x" * 60  # with "selos: ", 67 bytes: two 50-byte chunks
    say(op, long)
    say(op, "short")
    say(op, long)
    assert said.lines == [
        f"[   12.35 s] warning: {long}",
        "[   12.35 s] warning: short",
        f"[   12.35 s] warning: {long}",
    ]
    # chunks share their text's id; a single message has id 0 but still uses a number
    assert [(m.id, m.chunk_seq) for m in said.sent] == [(1, 0), (1, 1), (0, 0), (3, 0), (3, 1)]
    assert said.sent[2].text == "selos: short" and said.sent[2].severity == 4
    assert said.status[1] == {"event": "short", "level": "warning", "phase": "engaged"}


def test_a_text_for_the_companion_only_or_repeated_within_the_window_is_not_sent() -> None:
    said = Said()
    op = make_operator(said)
    say(op, "origin", to_autopilot=False)
    say(op, "rate low", now_s=10.0, key="rate")
    say(op, "rate low", now_s=12.0, key="rate")  # 2 s later: nowhere at all
    assert len(said.lines) == 2 and len(said.status) == 2
    assert [m.text for m in said.sent] == ["selos: rate low"]


def test_progress_fields_count_waypoints_from_one() -> None:
    f = Follower(GuidanceParams())
    assert progress_fields(t_s=1.23456, follower=f, last_output=None, stale=True) == {
        "t_s": 1.235,
        "phase": "no_mission",
        "waypoint": None,
        "waypoints": None,
        "cross_track_m": None,
        "stale": True,
        "dtg_leg_m": None,  # not steering: no progress
        "dtg_mission_m": None,
        "eta_leg_s": None,
        "eta_mission_s": None,
    }
    blocked = Progress(2, 12.345, 40.0, math.inf, math.inf, 0.5, blocked_leg=2)
    fields = progress_fields(
        t_s=3.0, follower=f, last_output=None, stale=False, progress=blocked
    )
    assert (fields["dtg_leg_m"], fields["dtg_mission_m"]) == (12.35, 40.0)
    assert fields["eta_leg_s"] is None and fields["eta_mission_s"] is None  # JSON: null
    fine = Progress(2, 12.0, 40.0, 12.04, 41.96, 0.5)
    fields = progress_fields(t_s=3.0, follower=f, last_output=None, stale=False, progress=fine)
    assert (fields["eta_leg_s"], fields["eta_mission_s"]) == (12.0, 42.0)


def test_the_progress_line_is_due_every_quarter_second_only_with_a_status_sink() -> None:
    op = make_operator(Said())
    assert op.progress_due(10.0) and not op.progress_due(10.2) and op.progress_due(10.25)
    quiet = Operator(report=lambda line: None, status=None, send=lambda m: None, log=None)
    assert not quiet.progress_due(10.0)


# --- navigation samples -----------------------------------------------------------------------


#: What the collaborators below said (their `say`), in order.
QUIET: list[str] = []


def quiet_say(level: Level, text: str, *, send: bool = True, key: str | None = None) -> None:
    QUIET.append(text)


def position(ms: int, vel_north_m_s: float = 1.0) -> LocalPosition:
    return LocalPosition(ms, 3.0, 4.0, 2.0, vel_north_m_s, 0.0, 0.0)


def test_a_sample_needs_an_attitude_within_stale_after_s_of_it() -> None:
    nav = Navigation(LinkConfig(stale_after_s=0.5), say=quiet_say)
    assert nav.sample(position(1_000), 1.0, 0.0, clock_t_s=1.0) is None  # no attitude yet
    nav.on_attitude(Attitude(time_boot_ms=1_600, yaw_rad=0.3, yaw_rate_rad_s=0.0))
    assert nav.sample(position(1_000), 1.0, 0.0, clock_t_s=1.0) is None  # 600 ms apart
    sample = nav.sample(position(1_100), 1.1, 0.0, clock_t_s=1.1)  # 500 ms: used
    assert sample is not None
    assert (sample.north_m, sample.east_m, sample.yaw_rad) == (3.0, 4.0, 0.3)


def test_vfr_hud_airspeed_is_paired_only_fresh_and_at_the_samples_ground_speed() -> None:
    nav = Navigation(LinkConfig(stale_after_s=0.5), say=quiet_say)
    nav.on_attitude(Attitude(time_boot_ms=1_000, yaw_rad=0.0, yaw_rate_rad_s=0.0))
    nav.on_vfr_hud(0.7, 1.0, 10.0)  # airspeed 0.7, groundspeed 1.0 at t = 10 s

    def water(vel_north_m_s: float, clock_t_s: float) -> float | None:
        s = nav.sample(position(1_000, vel_north_m_s), 10.0, 0.0, clock_t_s=clock_t_s)
        assert s is not None
        return s.water_speed_m_s

    assert water(1.05, 10.5) == 0.7  # within 0.1 m/s of its groundspeed, 0.5 s old
    assert water(1.15, 10.0) is None  # another instant: the speed changed
    assert water(1.0, 10.51) is None  # older than stale_after_s


def test_a_duplicate_or_reordered_position_is_not_new() -> None:
    nav = Navigation(LinkConfig(), say=quiet_say)
    assert nav.is_new(position(1_000))
    assert not nav.is_new(position(1_000)) and not nav.is_new(position(950))
    assert nav.is_new(position(1_050))
    nav.reset()  # a new boot: its first time is new whatever it is
    assert nav.is_new(position(10))


def test_the_rate_check_asks_again_below_half_the_rate_asked_for() -> None:
    QUIET.clear()
    nav = Navigation(LinkConfig(telemetry_rate_hz=20.0), say=quiet_say)
    nav.on_attitude(Attitude(time_boot_ms=0, yaw_rad=0.0, yaw_rate_rad_s=0.0))
    nav.reset_rate_check(now=0.0)  # the streams were asked for at wall time 0
    assert not nav.rate_too_low(1.9, 0.0)  # not due before RATE_CHECK_S (2 s)
    assert not nav.rate_too_low(2.0, 0.0)  # due, but the first check only starts counting
    for k in range(21):  # 21 samples over 2 s of vehicle time: 10.5 Hz, over half of 20 Hz
        nav.sample(position(k * 100), k * 0.1, 2.0 + k * 0.1, clock_t_s=k * 0.1)
    assert not nav.rate_too_low(4.0, 2.0)
    for k in range(19):  # 19 over the next 2 s: 9.5 Hz, under half
        t = 2.0 + (k + 1) * 2.0 / 19
        nav.sample(position(round(t * 1000)), t, 4.0 + k * 0.1, clock_t_s=t)
    assert nav.rate_too_low(6.0, 4.0)
    assert QUIET[-1] == "LOCAL_POSITION_NED at 9.5 Hz, asked for 20 Hz: asking again"


# --- the autopilot ----------------------------------------------------------------------------


def beat(system_id: int = 1, component_id: int = 1, *, mav_type: int = 12, mode: int = 19):
    # ArduSub: MAV_TYPE_SUBMARINE (12), MAV_AUTOPILOT_ARDUPILOTMEGA (3); 19 is MANUAL
    return Heartbeat(system_id, component_id, mav_type, 3, mode, False, 4)


def test_only_the_autopilot_asked_for_is_found_and_a_lapse_ends_in_back() -> None:
    QUIET.clear()
    sent: list[Any] = []
    conn = Connection(
        LinkConfig(system_id=2, autopilot_timeout_s=3.0), send=sent.append, say=quiet_say
    )
    assert conn.on_heartbeat(beat(1), 0.0) is None  # another system
    assert conn.on_heartbeat(beat(2, mav_type=6), 0.0) is None  # a ground station
    assert conn.on_heartbeat(beat(2, component_id=191), 0.0) is None  # not an autopilot
    assert conn.on_heartbeat(beat(2), 0.5) is Contact.FOUND
    assert conn.commands is not None and conn.found_wall_s == 0.5
    assert conn.on_heartbeat(beat(2), 1.5) is Contact.BEAT
    conn.watch(4.5)  # 3.0 s after the last beat: still alive
    assert not conn.lost
    conn.watch(4.51)
    assert conn.lost and QUIET[-1] == "autopilot silent for 3 s"
    assert conn.on_heartbeat(beat(2, mode=4), 5.0) is Contact.BACK
    assert QUIET[-2:] == [
        "autopilot heartbeat back: requesting streams and mission",
        "autopilot GUIDED, disarmed",
    ]
    assert not sent  # heartbeats in are never answered by messages out here
