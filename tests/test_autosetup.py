"""`guidance.velocity_setpoint: auto` and `crab_source: auto`: what the companion decides from
its autopilot's parameters (companion.run.autosetup), on its own and in the run loop against
the bridge's vehicle.

The expected choices are read off ArduPilot's source (ArduPilot master, July 2025):
AP_Motors6DOF.cpp `setup_motors` gives each FRAME_CONFIG's thrusters (a non-zero lateral
factor: the frame pushes sideways), AP_Airspeed_Params.cpp lists ARSPD_TYPE 13 as "NMEA
water speed", GCS_Common.cpp sends the GPS ground speed as VFR_HUD's airspeed without a
healthy sensor.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.core.guidance_params import CrabSource, GuidanceParams, VelocitySetpoint
from companion.errors import ConfigError
from companion.mavlink.messages import Attitude, LocalPosition
from companion.missions.geodesy import geodetic_from_ned
from companion.missions.model import Mission, MissionItem
from companion.run.autosetup import (
    ARSPD_TYPE,
    FRAME_CONFIG,
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    RESEND_S,
    SETUP_WAIT_S,
    Airspeed,
    AutopilotSetup,
    decide,
)
from companion.run.engage import REST_WAIT_S, Level, Phase
from companion.run.navigation import Navigation
from companion.run.runner import Runner
from companion.settings import CompanionConfig, FromAutopilot, LinkConfig, load_companion_config
from sim_bridge.mavlink.ardusub import VehicleCore
from sim_bridge.mavlink.loopback import LoopbackLink
from sim_bridge.sim.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parent.parent
AUTO = FromAutopilot()
PAPER = GuidanceParams()
MAV_AUTOPILOT_PX4 = 12

# --- the decision -----------------------------------------------------------------------------

#: FRAME_CONFIG -> the setpoint: a frame whose allocation has a lateral thruster gets `path`.
FRAMES = [
    (0, VelocitySetpoint.PATH, "BlueROV1"),  # motor 6: lateral factor 1
    (1, VelocitySetpoint.PATH, "Vectored"),  # motors 1-4 at 45 degrees
    (2, VelocitySetpoint.PATH, "Vectored-6DOF"),
    (3, VelocitySetpoint.PATH, "Vectored-6DOF-90"),  # motors 4 and 5 lateral
    (4, VelocitySetpoint.SURGE, "SimpleROV-3"),  # forward / yaw pair and one vertical
    (5, VelocitySetpoint.SURGE, "SimpleROV-4"),  # four thrusters, none lateral
    (6, VelocitySetpoint.PATH, "SimpleROV-5"),  # motor 5 lateral
    (7, VelocitySetpoint.SURGE, "Custom"),  # built as SimpleROV-3
]


@pytest.mark.parametrize(("value", "setpoint", "name"), FRAMES)
def test_each_ardusub_frame_gets_the_setpoint_its_thrusters_can_follow(
    value: int, setpoint: VelocitySetpoint, name: str
) -> None:
    s = decide(
        PAPER, AUTO, {FRAME_CONFIG: float(value), ARSPD_TYPE: 0.0}, ardupilot=True, answered=True
    )
    assert s.velocity_setpoint is setpoint
    assert f"FRAME_CONFIG {value} {name}" in s.text and s.level is Level.INFO


@pytest.mark.parametrize(("value", "setpoint", "name"), FRAMES)
def test_a_frame_that_pushes_sideways_is_said_so_even_with_a_configured_setpoint(
    value: int, setpoint: VelocitySetpoint, name: str
) -> None:
    # the current estimate's sway rows depend on the thrusters, not on what is streamed
    configured = FromAutopilot(velocity_setpoint=False)
    for auto in (AUTO, configured):
        s = decide(
            PAPER,
            auto,
            {FRAME_CONFIG: float(value), ARSPD_TYPE: 0.0},
            ardupilot=True,
            answered=True,
        )
        assert s.sideways is (setpoint is VelocitySetpoint.PATH), name
    s = decide(PAPER, AUTO, {}, ardupilot=False, answered=False)
    assert s.sideways is False


def test_a_frame_not_in_the_table_gets_surge() -> None:
    s = decide(PAPER, AUTO, {FRAME_CONFIG: 9.0, ARSPD_TYPE: 0.0}, ardupilot=True, answered=True)
    assert s.velocity_setpoint is VelocitySetpoint.SURGE
    assert "FRAME_CONFIG 9: a frame not known here" in s.text


def test_an_autopilot_without_frame_config_gets_surge_without_a_warning() -> None:
    # GIVEN an ArduPilot that answered (ARSPD_TYPE, WPNAV_SPEED_UP ...) but has no FRAME_CONFIG
    s = decide(PAPER, AUTO, {ARSPD_TYPE: 0.0}, ardupilot=True, answered=True)
    assert s.velocity_setpoint is VelocitySetpoint.SURGE
    assert "no FRAME_CONFIG: not an ArduSub" in s.text and s.level is Level.INFO


def test_no_answer_at_all_falls_back_to_surge_and_measured_with_a_warning() -> None:
    s = decide(PAPER, AUTO, {}, ardupilot=True, answered=False)
    assert (s.velocity_setpoint, s.crab_source) == (VelocitySetpoint.SURGE, CrabSource.MEASURED)
    assert s.airspeed is Airspeed.UNKNOWN  # still paired, as before the setup existed
    assert s.level is Level.WARNING
    assert s.text.startswith(f"no parameter answered within {SETUP_WAIT_S:g} s: ")


@pytest.mark.parametrize(
    ("values", "airspeed", "crab"),
    [
        ({ARSPD_TYPE: 13.0}, Airspeed.WATER, CrabSource.CURRENT),  # NMEA water speed
        ({ARSPD_TYPE: 0.0}, Airspeed.NOT_WATER, CrabSource.CURRENT),  # none: GPS speed
        ({ARSPD_TYPE: 1.0}, Airspeed.NOT_WATER, CrabSource.CURRENT),  # a pitot: the sway fit
        ({ARSPD_TYPE: 100.0}, Airspeed.NOT_WATER, CrabSource.CURRENT),  # SITL's pitot
        ({}, Airspeed.NOT_WATER, CrabSource.CURRENT),  # built without airspeed support
    ],
)
def test_the_crab_comes_from_the_current_unless_nothing_is_known_of_the_airspeed(
    values: dict[str, float], airspeed: Airspeed, crab: CrabSource
) -> None:
    s = decide(PAPER, AUTO, {FRAME_CONFIG: 1.0, **values}, ardupilot=True, answered=True)
    assert (s.airspeed, s.crab_source) == (airspeed, crab)
    assert s.airspeed.paired is (airspeed is Airspeed.WATER)


def test_an_autopilot_that_is_not_ardupilot_gets_surge_and_the_papers_crab() -> None:
    setup = AutopilotSetup(PAPER, AUTO, send=_unexpected)
    s = setup.start(1, 1, MAV_AUTOPILOT_PX4, now=0.0)  # decided at once, nothing asked
    assert s is not None and setup.result is s
    assert (s.velocity_setpoint, s.crab_source) == (VelocitySetpoint.SURGE, CrabSource.MEASURED)
    assert s.airspeed is Airspeed.UNKNOWN and s.level is Level.INFO
    assert "not ArduPilot" in s.text


def test_an_explicit_key_is_used_as_given_and_said_so() -> None:
    given = GuidanceParams(
        velocity_setpoint=VelocitySetpoint.COURSE, crab_source=CrabSource.CURRENT
    )
    s = decide(
        given,
        FromAutopilot(velocity_setpoint=False, crab_source=False),
        {FRAME_CONFIG: 4.0, ARSPD_TYPE: 0.0},
        ardupilot=True,
        answered=True,
    )
    assert (s.velocity_setpoint, s.crab_source) == (VelocitySetpoint.COURSE, CrabSource.CURRENT)
    # the airspeed's verdict still holds: not paired as a water speed
    assert s.airspeed is Airspeed.NOT_WATER
    assert "velocity_setpoint course (configured)" in s.text
    assert "crab_source current (configured; ARSPD_TYPE 0" in s.text
    # one key auto, the other given
    s = decide(
        given, FromAutopilot(crab_source=False), {FRAME_CONFIG: 1.0}, ardupilot=True, answered=True
    )
    assert (s.velocity_setpoint, s.crab_source) == (VelocitySetpoint.PATH, CrabSource.CURRENT)


# --- the requests and the wait ----------------------------------------------------------------


def _unexpected(msg: Any) -> None:
    raise AssertionError(f"nothing should be sent, got {msg}")


def _names(sent: list[Any]) -> list[str]:
    return [m.param_id for m in sent if m.get_type() == "PARAM_REQUEST_READ"]


def test_both_parameters_are_asked_for_and_their_answers_decide() -> None:
    sent: list[Any] = []
    setup = AutopilotSetup(PAPER, AUTO, send=sent.append)
    assert setup.start(1, 1, MAV_AUTOPILOT_ARDUPILOTMEGA, now=10.0) is None
    assert _names(sent) == [FRAME_CONFIG, ARSPD_TYPE]
    assert {(m.target_system, m.target_component, m.param_index) for m in sent} == {(1, 1, -1)}
    assert setup.on_param("WPNAV_SPEED_UP", 250.0) is None  # not one of them
    assert setup.on_param(FRAME_CONFIG, 1.0) is None  # one of two
    s = setup.on_param(ARSPD_TYPE, 0.0)
    assert s is not None and s.velocity_setpoint is VelocitySetpoint.PATH
    assert s.crab_source is CrabSource.CURRENT  # from the sway fit (MODEL.md §13.8)
    # decided once: later answers and ticks change nothing and send nothing
    assert setup.on_param(FRAME_CONFIG, 4.0) is None and setup.tick(1e6) is None
    assert setup.result is s and len(sent) == 2


def test_unanswered_requests_are_resent_and_the_wait_ends_with_a_fallback() -> None:
    sent: list[Any] = []
    setup = AutopilotSetup(PAPER, AUTO, send=sent.append)
    setup.start(1, 1, MAV_AUTOPILOT_ARDUPILOTMEGA, now=0.0)
    assert setup.tick(RESEND_S - 0.01) is None and len(sent) == 2
    setup.on_param(ARSPD_TYPE, 13.0)
    assert setup.tick(RESEND_S) is None
    assert _names(sent[2:]) == [FRAME_CONFIG]  # only what is missing, again
    assert setup.tick(SETUP_WAIT_S - 0.01) is None and setup.result is None
    s = setup.tick(SETUP_WAIT_S)
    # the autopilot answered one: it has no FRAME_CONFIG (no warning: that is an answer)
    assert s is not None and s.velocity_setpoint is VelocitySetpoint.SURGE
    assert s.crab_source is CrabSource.CURRENT and s.level is Level.INFO


def test_navigation_pairs_the_airspeed_only_when_it_may_be_a_water_speed() -> None:
    nav = Navigation(LinkConfig(), say=lambda *a, **k: None)
    nav.on_attitude(Attitude(time_boot_ms=1_000, yaw_rad=0.0, yaw_rate_rad_s=0.0))
    nav.on_vfr_hud(0.7, 0.5, 1.0)
    pos = LocalPosition(1_000, 0.0, 0.0, 2.0, 0.5, 0.0, 0.0)
    assert nav.sample(pos, 1.0, 1.0, clock_t_s=1.0).water_speed_m_s == 0.7  # type: ignore[union-attr]
    nav.airspeed_paired = False  # Airspeed.NOT_WATER
    pos = LocalPosition(1_050, 0.0, 0.0, 2.0, 0.5, 0.0, 0.0)
    assert nav.sample(pos, 1.05, 1.05, clock_t_s=1.05).water_speed_m_s is None  # type: ignore[union-attr]


# --- the configuration ------------------------------------------------------------------------


def test_auto_is_the_default_and_an_explicit_value_overrides(tmp_path: Path) -> None:
    assert load_companion_config(None).from_autopilot == FromAutopilot(True, True)
    path = tmp_path / "c.yaml"
    path.write_text("guidance: {velocity_setpoint: path, crab_source: auto, law: ilos}\n")
    c = load_companion_config(path)
    assert c.from_autopilot == FromAutopilot(velocity_setpoint=False, crab_source=True)
    assert c.guidance.velocity_setpoint is VelocitySetpoint.PATH
    path.write_text("guidance: {crab_source: measured}\n")
    c = load_companion_config(path)
    assert c.from_autopilot == FromAutopilot(velocity_setpoint=True, crab_source=False)
    assert c.guidance.crab_source is CrabSource.MEASURED


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "guidance: {velocity_setpoint: sideways}\n",
            r"c\.yaml: guidance\.velocity_setpoint: expected one of auto, surge, course, path, "
            r"got 'sideways'",
        ),
        (
            "guidance: {crab_source: 3}\n",
            r"c\.yaml: guidance\.crab_source: expected one of auto, current, measured, got 3",
        ),
        ("from_autopilot: {crab_source: false}\n", r"c\.yaml: from_autopilot: unknown key"),
        ("guidance: 3\n", r"c\.yaml: guidance: expected a mapping"),
    ],
)
def test_a_bad_auto_key_is_one_line_naming_it(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "c.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_companion_config(path)


# --- in the run loop, against the bridge's vehicle --------------------------------------------

LAT0, LON0 = 41.9794, 2.8214
STEP_S = 0.05


@pytest.fixture(scope="module")
def paper_scenario() -> Scenario:
    return load_scenario(ROOT / "missions" / "paper.yaml")


class DeafToSetup(LoopbackLink):
    """A fake in front of the real vehicle, because the bridge answers every parameter it
    has: PARAM_REQUEST_READ of `dropped` never reaches it (a vehicle without them, or a
    link that loses every request), unless `answers` answers it instead (an ArduSub on
    another frame)."""

    dropped: ClassVar[tuple[str, ...]] = (FRAME_CONFIG, ARSPD_TYPE)
    answers: ClassVar[dict[str, float] | None] = None

    def send(self, msg: Any) -> None:
        if msg.get_type() == "PARAM_REQUEST_READ" and (
            msg.param_id in self.dropped or not self.dropped
        ):
            self.received.append((self.vehicle.t_s, msg))
            if self.answers is not None:
                value = self.answers[msg.param_id]
                self.inject(
                    mavlink.MAVLink_param_value_message(msg.param_id.encode(), value, 2, 1, 0)
                )
            return
        super().send(msg)


class Deaf(DeafToSetup):
    dropped = ()  # every parameter request


def _run(
    scenario: Scenario, link_class: type[LoopbackLink], seconds: float
) -> tuple[Runner, list[str], Any]:
    wall = [100.0]
    link = link_class(VehicleCore(scenario), wall=lambda: wall[0])
    home = MissionItem.global_position(seq=0, lat_deg=LAT0, lon_deg=LON0, alt_m=0.0, frame=0)
    lat, lon = geodetic_from_ned(10.0, 5.0, LAT0, LON0)
    item = MissionItem.global_position(seq=1, lat_deg=lat, lon_deg=lon, alt_m=0.0)
    link.gcs_upload(Mission(home=home, items=(item,)))
    said: list[str] = []
    runner = Runner(
        CompanionConfig(), link, auto_engage=True, report=said.append, clock=lambda: wall[0]
    )
    for _ in range(round(seconds / STEP_S)):
        link.advance(STEP_S)
        wall[0] += STEP_S
        runner.step(0.0)
    return runner, said, link


def _setpoints(link: Any) -> list[Any]:
    return [m for _, m in link.received if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]


def test_the_bridge_says_simplerov3_with_a_water_speed_so_the_papers_loop_is_kept(
    paper_scenario: Scenario,
) -> None:
    runner, said, link = _run(paper_scenario, LoopbackLink, 2.0)
    setup = runner.setup.result
    assert setup is not None
    assert (setup.velocity_setpoint, setup.crab_source) == (
        VelocitySetpoint.SURGE,
        CrabSource.CURRENT,
    )
    assert runner.follower.params == GuidanceParams()  # the paper's, as before `auto`
    assert runner.currents.supervisor.estimator.sway is True  # no lateral thrust: v_r ~ 0
    line = "velocity_setpoint surge (FRAME_CONFIG 4 SimpleROV-3: no lateral thrust)"
    assert any(line in s for s in said)
    texts = "".join(m.text for _, m in link.received if m.get_type() == "STATUSTEXT")
    assert "FRAME_CONFIG 4 SimpleROV-3" in texts  # and the ground station is told
    assert runner.follower.phase is Phase.ENGAGED and _setpoints(link)


def test_missing_parameters_delay_engagement_by_the_wait_then_say_what_was_chosen(
    paper_scenario: Scenario,
) -> None:
    # GIVEN a vehicle that answers WPNAV_SPEED_UP / _DN but has neither parameter
    runner, said, link = _run(paper_scenario, DeafToSetup, SETUP_WAIT_S - 1.0)
    # THEN it does not engage while it waits
    assert runner.setup.result is None and runner.follower.phase is Phase.READY
    assert not _setpoints(link)
    runner, said, link = _run(paper_scenario, DeafToSetup, SETUP_WAIT_S + 2.0)
    # asked again once a second (wall), then decided: no warning, these are answers
    asked = [m.param_id for _, m in link.received if m.get_type() == "PARAM_REQUEST_READ"]
    assert asked.count(FRAME_CONFIG) == round(SETUP_WAIT_S / RESEND_S)
    line = [s for s in said if "velocity_setpoint surge (no FRAME_CONFIG: not an ArduSub)" in s]
    assert len(line) == 1 and "info:" in line[0]
    assert "crab_source current (no ARSPD_TYPE" in line[0]
    assert runner.follower.phase is Phase.ENGAGED and _setpoints(link)


def test_no_parameter_answer_at_all_falls_back_with_a_warning_and_never_hangs(
    paper_scenario: Scenario,
) -> None:
    runner, said, link = _run(paper_scenario, Deaf, SETUP_WAIT_S + 2.0)
    line = [s for s in said if "no parameter answered within" in s]
    assert len(line) == 1 and "warning:" in line[0]
    assert "velocity_setpoint surge" in line[0] and "crab_source measured" in line[0]
    assert runner.navigation.airspeed_paired  # no evidence against it
    assert runner.follower.phase is Phase.ENGAGED and _setpoints(link)


def test_a_vectored_ardusub_without_a_water_speed_gets_path_and_the_crab_of_the_sway_fit(
    paper_scenario: Scenario,
) -> None:
    class Vectored(DeafToSetup):
        answers: ClassVar[dict[str, float] | None] = {FRAME_CONFIG: 1.0, ARSPD_TYPE: 0.0}

    runner, said, link = _run(paper_scenario, Vectored, REST_WAIT_S + 2.0)
    p = runner.follower.params
    assert (p.velocity_setpoint, p.crab_source) == (VelocitySetpoint.PATH, CrabSource.CURRENT)
    assert runner.navigation.airspeed_paired is False
    assert any("crab_source current (ARSPD_TYPE 0" in s for s in said)
    # a frame that pushes sideways holds its sway: no sway rows in the current estimate
    assert runner.currents.supervisor.estimator.sway is False
    # the Girona 500 starts at 1 m/s and cannot stop in `path` (no lateral thrust): the
    # follower waits REST_WAIT_S for rest, then engages anyway, with position + velocity +
    # yaw targets (type_mask 2496), as `path` sends
    assert any("moving at 1.00 m/s over ground: engaging once" in s for s in said)
    assert {m.type_mask for m in _setpoints(link)} == {2496}


def test_guidance_for_keeps_every_other_key_and_follows_the_flags() -> None:
    """After the setup, `auto` keys take the autopilot's choice and given ones stay as
    given, whatever else the guidance holds (a speed set over MAVLink)."""
    from companion.core.guidance_params import CrabSource, GuidanceParams, VelocitySetpoint
    from companion.run.autosetup import AutopilotSetup
    from companion.settings import FromAutopilot

    sent: list[object] = []
    setup = AutopilotSetup(GuidanceParams(), FromAutopilot(), send=sent.append)
    guidance = GuidanceParams(speed_m_s=0.6, velocity_setpoint=VelocitySetpoint.COURSE)
    assert setup.guidance_for(guidance, FromAutopilot()) == guidance  # not set up yet
    setup.start(1, 1, 3, now=0.0)
    setup.on_param("FRAME_CONFIG", 1.0)
    assert setup.on_param("ARSPD_TYPE", 0.0) is not None
    chosen = setup.guidance_for(guidance, FromAutopilot())
    assert chosen.velocity_setpoint is VelocitySetpoint.PATH
    assert chosen.crab_source is CrabSource.CURRENT
    assert chosen.speed_m_s == 0.6
    given = setup.guidance_for(guidance, FromAutopilot(velocity_setpoint=False))
    assert given.velocity_setpoint is VelocitySetpoint.COURSE
    assert given.crab_source is CrabSource.CURRENT
    kept = setup.guidance_for(guidance, FromAutopilot(crab_source=False))
    assert kept.crab_source is guidance.crab_source
