"""The companion's parameters (companion/run/params.py): the protocol on compid 191, the
values validated as the configuration file is, when each takes effect on the bridge's
in-process vehicle, and the parameter file across restarts (docs/MAVLINK.md "Parameters")."""

from __future__ import annotations

import math
import re
import struct
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.cli import main
from companion.core.feasibility import Policy
from companion.core.guidance_params import Law
from companion.errors import ConfigError
from companion.missions.geodesy import geodetic_from_ned
from companion.missions.model import Mission, MissionItem
from companion.run.engage import Phase
from companion.run.params import ENUMS, NAMES, PARAMS, ParamTable
from companion.run.runner import Runner
from companion.settings import (
    AUTO,
    AUTO_KEYS,
    CompanionConfig,
    load_companion_config,
    param_file_path,
)
from sim_bridge.mavlink.ardusub import VehicleCore
from sim_bridge.mavlink.loopback import LoopbackLink
from sim_bridge.sim.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parent.parent
UINT8, REAL32 = 1, 9


def parsed(msg: Any, sysid: int = 255, compid: int = 230) -> Any:
    """`msg` as it arrives: packed by `sysid`/`compid` and parsed again (real frame bytes)."""
    frame = msg.pack(mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid))
    out = mavlink.MAVLink(None).parse_buffer(bytearray(frame))
    assert out is not None and len(out) == 1
    return out[0]


def request_list(target_system: int = 1, target_component: int = 191) -> Any:
    return parsed(mavlink.MAVLink_param_request_list_message(target_system, target_component))


def request_read(name: str = "", index: int = -1, target_component: int = 191) -> Any:
    return parsed(
        mavlink.MAVLink_param_request_read_message(1, target_component, name.encode(), index)
    )


def param_set(name: str, value: float, ptype: int = REAL32, target_component: int = 191) -> Any:
    return parsed(
        mavlink.MAVLink_param_set_message(1, target_component, name.encode(), value, ptype)
    )


def byte_wise(number: int) -> float:
    """An integer as MAVLink's byte-wise encoding carries it (PARAM_ENCODE_BYTEWISE)."""
    value: float = struct.unpack("<f", struct.pack("<I", number))[0]
    return value


def values(reply: Any) -> list[tuple[str, float, int, int, int]]:
    return [
        (m.param_id, m.param_value, m.param_type, m.param_count, m.param_index)
        for m in (parsed(out, 1, 191) for out in reply.messages)
    ]


# --- the table ------------------------------------------------------------------------------


def test_eighteen_sel_names_of_at_most_16_characters_and_value_lists_covering_their_enums() -> None:
    names = [d.name for d in PARAMS]
    assert len(names) == len(set(names)) == 14  # settable; then the four read-only SEL_AU_*
    assert len(NAMES) == len(set(NAMES)) == 18 and NAMES[:14] == tuple(names)
    assert all(n.startswith("SEL_") and len(n) <= 16 and n.isascii() for n in names)
    for d in PARAMS:
        enum_type = ENUMS.get(d.name)
        assert (d.choices is None) == (enum_type is None), d.name
        if enum_type is not None:
            assert d.choices is not None
            # the keys the autopilot may decide have `auto` too, last (companion.settings)
            extra = [AUTO] if d.key[0] == "guidance" and d.key[1] in AUTO_KEYS else []
            assert list(d.choices[len(d.choices) - len(extra) :]) == extra, d.name
            assert sorted(d.choices) == sorted([str(m.value) for m in enum_type] + extra), d.name
            assert d.param_type == UINT8
        else:
            assert d.param_type == REAL32
    # what issue 18 asks for, at least
    keys = {d.path for d in PARAMS}
    assert {
        "guidance.law", "guidance.speed_m_s", "guidance.r_min_m", "guidance.crab_source",
        "guidance.velocity_setpoint", "link.max_lead_s", "currents.policy",
        "guidance.yaw_time_s", "guidance.water_speed_max_m_s",
    } <= keys  # fmt: skip


def test_the_documented_table_is_the_code() -> None:
    """docs/MAVLINK.md "Parameters" lists every parameter with its key, type and effect."""
    text = (ROOT / "docs" / "MAVLINK.md").read_text()
    rows = {}
    for line in text.splitlines():
        cells = [c.strip().strip("`") for c in line.strip().strip("|").split("|")]
        if cells and cells[0].startswith("SEL_"):
            rows[cells[0]] = cells
    assert list(rows) == [d.name for d in PARAMS]
    for d in PARAMS:
        row = rows[d.name]
        assert row[1] == d.path and row[2] == d.param_type.name, row
        assert row[-1] == ("at once" if d.effect.value == "at once" else "next leg"), row
        if d.choices is not None:
            listed = ", ".join(f"{i} {c}" for i, c in enumerate(d.choices))
            assert listed in row[4], row


def test_to_data_is_what_build_reads_back(tmp_path: Path) -> None:
    """The validation of a value set rebuilds the configuration from its data: the data of a
    configuration must build that configuration again, enums, nulls and nested sections."""
    from companion.settings import config_from_data, config_to_data

    path = tmp_path / "c.yaml"
    path.write_text(
        "guidance: {law: ilos, yaw_time_s: null, water_speed_max_m_s: null, kappa_m_s: 0.3}\n"
        "end: {action: release, mode: poshold, disarm: true}\n"
        "currents: {policy: warn, estimate: {tau_s: 3.0}}\nlink: {system_id: 7}\n"
    )
    explicit = tmp_path / "explicit.yaml"
    explicit.write_text("guidance: {velocity_setpoint: path, crab_source: measured}\n")
    for config in (
        CompanionConfig(),
        load_companion_config(ROOT / "missions" / "companion.yaml"),
        load_companion_config(path),
        load_companion_config(explicit),  # not auto: kept as given
    ):
        assert config_from_data(config_to_data(config), source="x") == config


# --- the protocol ---------------------------------------------------------------------------


def test_the_list_gives_every_parameter_with_its_count_index_type_and_value() -> None:
    table = ParamTable(CompanionConfig())
    reply = table.handle(request_list(), own_system=1)
    assert reply is not None
    got = values(reply)
    assert [(name, count, index) for name, _, _, count, index in got] == [
        (name, 18, i) for i, name in enumerate(NAMES)
    ]
    by_name = {name: (value, ptype) for name, value, ptype, _, _ in got}
    assert by_name["SEL_LAW"] == (1.0, UINT8)  # LAWS[1]: selos_continuous, the default
    assert by_name["SEL_SPEED"] == (1.0, REAL32)
    assert by_name["SEL_RMIN"][0] == pytest.approx(0.8)  # float32 on the wire
    assert by_name["SEL_YAW_T"][0] == pytest.approx(0.43095, rel=1e-6)
    assert by_name["SEL_TOP_SPD"][0] == pytest.approx(1.4308, rel=1e-6)
    assert by_name["SEL_CUR_POL"] == (0.0, UINT8)  # hold
    assert by_name["SEL_LEAD"] == (1.0, REAL32)


@pytest.mark.parametrize(
    ("target", "answered"),
    [
        ((1, 191), True),  # MAVProxy after `set target_component 191`
        ((1, 0), True),  # QGroundControl: every component of the vehicle (MAV_COMP_ID_ALL)
        ((0, 0), True),  # everyone
        ((1, 1), False),  # the autopilot's: a router may pass it by, it is not ours
        ((2, 191), False),  # another vehicle's companion
    ],
)
def test_a_request_is_answered_when_addressed_to_the_companion_or_broadcast(
    target: tuple[int, int], answered: bool
) -> None:
    table = ParamTable(CompanionConfig())
    reply = table.handle(request_list(*target), own_system=1)
    assert (reply is not None and len(reply.messages) == len(NAMES)) is answered
    # nor does the companion answer itself (its own request looped back by a router)
    own = parsed(mavlink.MAVLink_param_request_list_message(1, 0), sysid=1, compid=191)
    assert table.handle(own, own_system=1) is None


def test_read_by_name_and_by_index_and_nothing_for_an_unknown_one() -> None:
    table = ParamTable(CompanionConfig())
    by_name = table.handle(request_read("SEL_CUR_POL"), own_system=1)
    by_index = table.handle(request_read(index=7), own_system=1)
    assert by_name is not None and by_index is not None
    assert values(by_name) == values(by_index) == [("SEL_CUR_POL", 0.0, UINT8, 18, 7)]
    for unknown in (request_read("WPNAV_SPEED"), request_read(index=18)):
        reply = table.handle(unknown, own_system=1)
        assert reply is not None and reply.messages == [] and reply.said == []


def test_a_set_answers_the_new_value_and_changes_the_configuration() -> None:
    table = ParamTable(CompanionConfig())
    reply = table.handle(param_set("SEL_SPEED", 0.8), own_system=1)
    assert reply is not None and reply.changed is not None and reply.config is not None
    assert values(reply) == [("SEL_SPEED", pytest.approx(0.8), REAL32, 18, 1)]
    assert reply.config.guidance.speed_m_s == 0.8  # the float32 0.800000011920929 as 0.8
    assert table.config.guidance.speed_m_s == 0.8
    # no parameter file (no --config or --params): the change says it is not kept
    assert reply.said == [
        (reply.said[0][0], "SEL_SPEED = 0.8 (guidance.speed_m_s): at once (not kept: no "
         "--config or --params file)")
    ]  # fmt: skip
    # an enumeration, C-cast (MAVProxy: REAL32 5.0) or byte-wise (UINT8 in the float's bits)
    for value, ptype in ((5.0, REAL32), (byte_wise(6), UINT8)):
        reply = table.handle(param_set("SEL_LAW", value, ptype), own_system=1)
        assert reply is not None and reply.config is not None
    assert table.config.guidance.law is Law.ILOS  # 6
    assert reply.said[0][1].startswith("SEL_LAW = 6 ilos (guidance.law): from the next leg")
    # zero is the file's null for the yaw time and the top speed
    table.handle(param_set("SEL_YAW_T", 0.0), own_system=1)
    table.handle(param_set("SEL_TOP_SPD", 0.0), own_system=1)
    assert table.config.guidance.yaw_time_s is None
    assert table.config.guidance.water_speed_max_m_s is None
    # the same value again: answered, nothing changes
    again = table.handle(param_set("SEL_SPEED", 0.8), own_system=1)
    assert again is not None and again.changed is None and len(again.messages) == 1


@pytest.mark.parametrize(
    ("name", "value", "ptype", "rule", "kept"),
    [
        ("SEL_SPEED", 25.0, REAL32, "SEL_SPEED: guidance: speed_m_s must be at most 20 m/s, "
         "got 25.0", "1"),
        ("SEL_SPEED", -1.0, REAL32, "speed_m_s must be a finite number > 0, got -1.0", "1"),
        ("SEL_SPEED", math.nan, REAL32, "SEL_SPEED: expected a finite number, got nan", "1"),
        # R_min below what a = 1.001, c = 0.001 allow: a >= 1 + c / (2 R_min) needs 0.0005 m
        ("SEL_RMIN", 0.0004, REAL32, "need a >= 1 + c/(2 R_min) = 2.25", "0.8"),
        ("SEL_LEAD", 3.0, REAL32, "link: max_lead_s must be in [0, 2] s", "1"),
        ("SEL_LAW", 8.0, REAL32, "SEL_LAW: expected one of 0 selos, 1 selos_continuous, 2 elos",
         "1 selos_continuous"),
        ("SEL_LAW", 1.5, REAL32, "expected one of 0 selos", "1 selos_continuous"),  # no integer
        ("SEL_CUR_POL", byte_wise(3), UINT8, "expected one of 0 hold, 1 skip, 2 warn, got 3",
         "0 hold"),
    ],
)  # fmt: skip
def test_a_refused_value_is_answered_with_the_unchanged_one_and_the_rule(
    name: str, value: float, ptype: int, rule: str, kept: str
) -> None:
    table = ParamTable(CompanionConfig())
    before = values(table.handle(request_read(name), own_system=1))
    reply = table.handle(param_set(name, value, ptype), own_system=1)
    assert reply is not None and reply.changed is None and reply.config is None
    assert values(reply) == before  # the unchanged value, as PARAM_VALUE
    assert table.config == CompanionConfig()
    ((level, text),) = reply.said
    assert level.name == "WARNING" and rule in text, text
    assert text.endswith(f"; kept {kept}"), text


def test_an_unknown_name_is_said_when_addressed_to_us_and_silent_when_broadcast() -> None:
    table = ParamTable(CompanionConfig())
    reply = table.handle(param_set("SEL_SPED", 1.0), own_system=1)
    assert reply is not None and reply.messages == []
    assert reply.said
    assert "PARAM_SET 'SEL_SPED': no such parameter (SEL_LAW, SEL_SPEED" in reply.said[0][1]
    broadcast = table.handle(param_set("WPNAV_SPEED", 100.0, target_component=0), own_system=1)
    assert broadcast is not None and broadcast.messages == [] and broadcast.said == []


def ftp(opcode: int, target_component: int = 191) -> Any:
    """A MAVFTP request as MAVProxy's `param fetch` sends it first (OpenFileRO, seq 7)."""
    header = struct.pack("<HBBBBBBI", 7, 3, opcode, 31, 0, 0, 0, 0)
    payload = (header + b"@PARAM/param.pck?withdefaults=1").ljust(251, b"\0")
    return parsed(
        mavlink.MAVLink_file_transfer_protocol_message(0, 1, target_component, list(payload))
    )


def test_mavftp_to_the_companion_is_refused_at_once_so_mavproxy_asks_for_the_list() -> None:
    table = ParamTable(CompanionConfig())
    reply = table.handle(ftp(4), own_system=1)
    assert reply is not None and len(reply.messages) == 1
    nak = parsed(reply.messages[0], 1, 191)
    assert (nak.target_system, nak.target_component) == (255, 230)  # to the requester
    seq, session, opcode, size, req_opcode = struct.unpack_from("<HBBBB", bytes(nak.payload))
    # NAK (129) of OpenFileRO (4), seq + 1, same session, one byte: UnknownCommand (7)
    assert (seq, session, opcode, size, req_opcode, nak.payload[12]) == (8, 3, 129, 1, 4, 7)
    for unanswered in (ftp(128), ftp(129), ftp(4, target_component=1), ftp(4, 0)):
        reply = table.handle(unanswered, own_system=1)  # a reply; the autopilot's; broadcast
        assert reply is None or reply.messages == []


# --- the parameter file ---------------------------------------------------------------------


def test_values_set_are_kept_in_the_file_and_read_back_after_a_restart(tmp_path: Path) -> None:
    config = tmp_path / "companion.yaml"
    config.write_text("guidance: {speed_m_s: 1.2}\n")
    path = param_file_path(config, None)
    assert path == tmp_path / "companion.params.yaml"  # beside the configuration
    base = load_companion_config(config)
    table = ParamTable.load(base, path)
    assert table.config == base and not path.exists()  # nothing set yet, no file
    table.handle(param_set("SEL_SPEED", 0.8), own_system=1)
    table.handle(param_set("SEL_CUR_POL", 1.0), own_system=1)
    table.handle(param_set("SEL_TOP_SPD", 0.0), own_system=1)
    text = path.read_text()
    assert "guidance:\n  speed_m_s: 0.8  # SEL_SPEED\n" in text
    assert "  water_speed_max_m_s: null  # SEL_TOP_SPD\n" in text
    assert 'currents:\n  policy: "skip"  # SEL_CUR_POL\n' in text
    # a restart: the configuration's defaults, the file's values
    again = ParamTable.load(load_companion_config(config), path)
    assert again.config.guidance.speed_m_s == 0.8
    assert again.config.currents.policy is Policy.SKIP
    assert again.config.guidance.water_speed_max_m_s is None
    assert values(again.handle(request_read("SEL_SPEED"), own_system=1))[0][1] == (
        pytest.approx(0.8)
    )
    # set back to the configuration's value: the file forgets it (the file is the default)
    again.handle(param_set("SEL_SPEED", 1.2), own_system=1)
    assert "speed_m_s" not in path.read_text() and "policy" in path.read_text()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("guidance: {speed_m_s: [1\n", r"p\.yaml: invalid YAML at line 2"),
        ("- 1\n", r"p\.yaml: expected a mapping of keys at the top level"),
        ("guidance: {speed_m_s: 0.8, speed_m_s: 0.9}\n", r"duplicate key 'speed_m_s'"),
        ("guidance: {a: 1.2}\n", r"p\.yaml: guidance\.a: not a parameter \(the file holds only "
         r"guidance\.law, guidance\.speed_m_s"),
        ("guidance: {speed_m_s: -1}\n", r"p\.yaml: guidance: speed_m_s must be a finite number"),
        ("currents: {policy: pause}\n", r"p\.yaml: currents\.policy: expected one of hold, skip"),
        ("link: 3\n", r"p\.yaml: link: expected a mapping, got 3"),
    ],
)  # fmt: skip
def test_a_corrupt_parameter_file_is_one_line_naming_the_file(
    tmp_path: Path, text: str, message: str
) -> None:
    path = tmp_path / "p.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        ParamTable.load(CompanionConfig(), path)


def test_a_corrupt_file_stops_the_companion_with_exit_2_before_it_connects(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "params.yaml"
    bad.write_text("guidance: {speed_m_s: 0.8\n")
    # the port is never opened: the parameter file is read first
    assert main(["run", "--connect", "udpin:127.0.0.1:9", "--params", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.fullmatch(
        rf"selos-companion: error: {re.escape(str(bad))}: invalid YAML at line \d+: .*", err[0]
    ), err
    missing = tmp_path / "nowhere" / "params.yaml"
    assert main(["run", "--connect", "udpin:127.0.0.1:9", "--params", str(missing)]) == 2
    assert "the parameter file's folder does not exist" in capsys.readouterr().err


def test_a_value_that_cannot_be_saved_still_applies_and_says_so(tmp_path: Path) -> None:
    def broken(values: dict[str, dict[str, Any]]) -> None:
        raise PermissionError(13, "Permission denied")

    table = ParamTable(CompanionConfig(), store=broken, where=str(tmp_path / "p.yaml"))
    reply = table.handle(param_set("SEL_SPEED", 0.7), own_system=1)
    assert reply is not None and reply.config is not None
    assert table.config.guidance.speed_m_s == 0.7
    assert reply.said[-1][1] == (
        f"SEL_SPEED not saved: {tmp_path / 'p.yaml'}: Permission denied "
        "(it lasts until the companion stops)"
    )


# --- on the bridge's in-process vehicle -------------------------------------------------------

LAT0, LON0 = 41.9794, 2.8214
STEP_S = 0.05


def mission_of(points: tuple[tuple[float, float], ...]) -> Mission:
    home = MissionItem.global_position(seq=0, lat_deg=LAT0, lon_deg=LON0, alt_m=0.0, frame=0)
    items = []
    for i, (n, e) in enumerate(points, start=1):
        lat, lon = geodetic_from_ned(n, e, LAT0, LON0)
        items.append(MissionItem.global_position(seq=i, lat_deg=lat, lon_deg=lon, alt_m=0.0))
    return Mission(home=home, items=tuple(items))


class Bridge:
    """The bridge's vehicle in-process, the companion, and a ground station (255/230) on
    the vehicle's other link whose messages the bridge routes to the companion."""

    def __init__(self, scenario: Scenario, config: CompanionConfig | None = None) -> None:
        self.t = 100.0
        self.link = LoopbackLink(VehicleCore(scenario), wall=lambda: self.t)
        self.link.gcs_upload(mission_of(scenario.waypoints.points_ne_m))
        self.said: list[str] = []
        self.runner = Runner(
            config or CompanionConfig(),
            self.link,
            auto_engage=True,
            report=self.said.append,
            clock=lambda: self.t,
        )

    def run(self, seconds: float, until=None) -> None:
        for _ in range(round(seconds / STEP_S)):
            self.link.advance(STEP_S)
            self.t += STEP_S
            self.runner.step(0.0)
            if until is not None and until():
                return

    def gcs(self, msg: Any) -> list[Any]:
        """A ground station's message, and the PARAM_VALUEs the companion answered with."""
        before = len(self.link.received)
        self.link.gcs_send(msg)
        self.run(STEP_S)
        return [m for _, m in self.link.received[before:] if m.get_type() == "PARAM_VALUE"]


@pytest.fixture(scope="module")
def paper() -> Scenario:
    return load_scenario(ROOT / "missions" / "paper.yaml")


def test_the_companion_answers_its_own_requests_and_still_reads_the_autopilots(paper) -> None:
    """A broadcast list gets the companion's 18; one addressed to the autopilot none from
    it; the autopilot's own PARAM_VALUE (compid 1) is the autopilot's, even named SEL_."""
    bridge = Bridge(paper)
    bridge.run(1.0)
    assert len(bridge.gcs(mavlink.MAVLink_param_request_list_message(1, 0))) == len(NAMES)
    assert bridge.gcs(mavlink.MAVLink_param_request_list_message(1, 1)) == []
    answers = bridge.gcs(mavlink.MAVLink_param_request_list_message(1, 191))
    assert [m.param_index for m in answers] == list(range(len(NAMES)))
    assert {m.get_srcComponent() for m in answers} == {191}
    # the autopilot's parameters: WPNAV_SPEED_UP set on the autopilot reaches the depth law
    bridge.link.inject(mavlink.MAVLink_param_value_message(b"WPNAV_SPEED_UP", 120.0, 9, 30, 5))
    bridge.link.inject(mavlink.MAVLink_param_value_message(b"SEL_SPEED", 3.0, 9, 30, 6))
    bridge.run(0.1)  # a fake: no ArduSub parameter is named SEL_, the point is its source
    assert bridge.runner.follower.depth_params.speed_up_m_s == 1.2
    assert bridge.runner.config.guidance.speed_m_s == 1.0


def test_the_speed_takes_effect_at_once_and_the_law_from_the_next_leg(paper) -> None:
    bridge = Bridge(paper)
    runner = bridge.runner
    # the start of the paper mission's second leg (17.5 m long, from (10, 5) to (14, 22))
    bridge.run(20.0, until=lambda: runner.follower._leg_seen == 1)
    assert runner.follower.phase is Phase.ENGAGED
    leg = runner.follower._leg_seen
    (answer,) = bridge.gcs(mavlink.MAVLink_param_set_message(1, 191, b"SEL_LAW", 5.0, 9))
    assert answer.param_value == 5.0  # the new value, though it waits for the next leg
    assert runner.follower.params.law is Law.LLOS
    assert runner.follower.running_params.law is Law.SELOS_CONTINUOUS
    bridge.gcs(mavlink.MAVLink_param_set_message(1, 191, b"SEL_SPEED", 0.5, 9))
    assert runner.follower.running_params.speed_m_s == 0.5  # at once
    assert runner.follower.running_params.law is Law.SELOS_CONTINUOUS  # still
    bridge.run(3.0)
    out = runner._last_output
    assert out is not None and out.leg == leg  # still on the same leg
    assert out.surge_cmd_m_s < 0.6  # U_d 0.5 (the triangle's surge in the current)
    assert runner.follower.running_params.law is Law.SELOS_CONTINUOUS
    bridge.run(40.0, until=lambda: runner.follower._leg_seen != leg)
    bridge.run(STEP_S)
    assert runner.follower.running_params.law is Law.LLOS  # the next leg
    assert any("info: SEL_SPEED = 0.5 (guidance.speed_m_s): at once" in line
               for line in bridge.said)  # fmt: skip
    texts = [m.text for _, m in bridge.link.received if m.get_type() == "STATUSTEXT"]
    assert any(t.startswith("selos: SEL_LAW = 5 llos (guidance.law)") for t in texts)


def test_a_refused_set_keeps_steering_as_before_and_says_the_bound(paper) -> None:
    bridge = Bridge(paper)
    bridge.run(2.0)
    (answer,) = bridge.gcs(mavlink.MAVLink_param_set_message(1, 191, b"SEL_SPEED", 30.0, 9))
    assert answer.param_value == 1.0
    assert bridge.runner.follower.running_params.speed_m_s == 1.0
    assert any("speed_m_s must be at most 20 m/s" in line for line in bridge.said)


def test_the_policy_changed_to_skip_gives_up_a_leg_already_held(tmp_path: Path) -> None:
    """missions/current_against_leg.yaml: 1.5 m/s against the second leg; `hold` holds it
    (forever, in this current); SEL_CUR_POL 1 (skip) set then gives it up at once and the
    third leg, with the current, completes the mission. SEL_TOP_SPD and SEL_LEAD reach the
    supervisor and the link delay."""
    bridge = Bridge(load_scenario(ROOT / "missions" / "current_against_leg.yaml"))
    runner = bridge.runner
    bridge.run(40.0)
    assert runner.currents.supervisor.monitor.infeasible
    assert runner.follower.progress == 1  # heading for waypoint 2, held
    bridge.gcs(mavlink.MAVLink_param_set_message(1, 191, b"SEL_CUR_POL", 1.0, 9))
    bridge.run(30.0, until=lambda: runner.follower.phase is Phase.COMPLETE)
    assert runner.follower.phase is Phase.COMPLETE
    bridge.gcs(mavlink.MAVLink_param_set_message(1, 191, b"SEL_TOP_SPD", 2.0, 9))
    bridge.gcs(mavlink.MAVLink_param_set_message(1, 191, b"SEL_LEAD", 0.0, 9))
    assert runner.currents.supervisor.max_speed_m_s == 2.0
    assert runner.follower.running_params.water_speed_max_m_s == 2.0
    assert runner.delay.max_lead_s == 0.0 and not runner.delay.enabled


def test_the_setpoint_mode_and_crab_source_read_auto_and_a_value_set_over_it_is_kept() -> None:
    """SEL_VEL_SP and SEL_CRAB_SRC default to `auto` (3 and 2); a value set is explicit,
    `auto` set again goes back to the autopilot's choice, and the file keeps only what
    differs from the configuration."""
    table = ParamTable(CompanionConfig())
    by_name = {d.name: d for d in PARAMS}
    assert table.value(by_name["SEL_VEL_SP"]) == AUTO
    assert by_name["SEL_VEL_SP"].to_wire(AUTO) == 3.0
    assert by_name["SEL_CRAB_SRC"].to_wire(AUTO) == 2.0
    reply = table.handle(parsed(param_set("SEL_VEL_SP", 1.0, UINT8)), 1)
    assert reply is not None and reply.config is not None
    assert reply.config.guidance.velocity_setpoint.value == "course"
    assert not reply.config.from_autopilot.velocity_setpoint
    assert reply.config.from_autopilot.crab_source
    assert table.overrides() == {"guidance": {"velocity_setpoint": "course"}}
    reply = table.handle(parsed(param_set("SEL_VEL_SP", 3.0, UINT8)), 1)
    assert reply is not None and reply.config is not None
    assert reply.config.from_autopilot.velocity_setpoint
    assert table.overrides() == {}


def test_a_mode_set_over_mavlink_after_the_start_replaces_the_autopilots_choice(paper) -> None:
    """The bridge says FRAME_CONFIG 4 (no lateral thrust): `auto` is `surge`. SEL_VEL_SP 1
    makes it `course`, a later SEL_SPEED keeps that, and SEL_VEL_SP 3 gives the
    autopilot's choice again."""
    bridge = Bridge(paper)
    runner = bridge.runner
    bridge.run(3.0, until=lambda: runner.setup.result is not None)
    assert runner.setup.result is not None
    assert runner.follower.params.velocity_setpoint.value == "surge"
    bridge.gcs(mavlink.MAVLink_param_set_message(1, 191, b"SEL_VEL_SP", 1.0, UINT8))
    assert runner.follower.params.velocity_setpoint.value == "course"
    bridge.gcs(mavlink.MAVLink_param_set_message(1, 191, b"SEL_SPEED", 0.7, REAL32))
    assert runner.follower.params.velocity_setpoint.value == "course"
    assert runner.follower.params.speed_m_s == 0.7
    bridge.gcs(mavlink.MAVLink_param_set_message(1, 191, b"SEL_VEL_SP", 3.0, UINT8))
    assert runner.follower.params.velocity_setpoint.value == "surge"
    assert runner.follower.params.crab_source.value == "current"  # ARSPD_TYPE 13


# --- the yaw rate limit and the corner speed ----------------------------------------------------

#: (name, index in PARAMS, configuration field, a value a ground station sends, in the
#: parameter's unit): 30 deg/s is pi/6 = 0.5236 rad/s (ArduSub's ATC_RATE_Y_MAX says deg/s,
#: SEL_YAW_RATE rad/s); the corner speed 0.3 m/s.
LIMITS = [
    ("SEL_YAW_RATE", 10, "yaw_rate_max_rad_s", 0.5236),
    ("SEL_CRN_SPD", 11, "corner_speed_m_s", 0.3),
]


@pytest.mark.parametrize(("name", "index", "field", "value"), LIMITS)
def test_the_yaw_rate_limit_and_the_corner_speed_are_auto_then_none_at_0_and_set_in_units(
    name: str, index: int, field: str, value: float
) -> None:
    table = ParamTable(CompanionConfig())
    # auto by default (-1 on the wire, docs/MODEL.md §13.8): None in the configuration until
    # an autopilot with yaw limits sizes it (the run loop's, not the table's)
    assert getattr(table.config.guidance, field) is None
    assert getattr(table.config.from_autopilot, field)
    assert values(table.handle(request_read(name), own_system=1)) == [
        (name, -1.0, REAL32, 18, index)
    ]
    # a value: the configuration has it as sent (the float32 read as its shortest decimal),
    # and a read by name or by index answers it
    reply = table.handle(param_set(name, value), own_system=1)
    assert reply is not None and reply.changed is not None and reply.config is not None
    assert getattr(reply.config.guidance, field) == value
    assert getattr(table.config.guidance, field) == value
    for read in (request_read(name), request_read(index=index)):
        assert values(table.handle(read, own_system=1)) == [
            (name, pytest.approx(value, rel=1e-7), REAL32, 18, index)
        ]
    assert reply.said[0][1] == (
        f"{name} = {value:g} (guidance.{field}): at once (not kept: no --config or --params file)"
    )
    # 0 again: none
    reply = table.handle(param_set(name, 0.0), own_system=1)
    assert reply is not None and reply.config is not None
    assert getattr(table.config.guidance, field) is None
    assert values(table.handle(request_read(name), own_system=1)) == [
        (name, 0.0, REAL32, 18, index)
    ]
    assert reply.said[0][1].startswith(f"{name} = 0 (none) (guidance.{field}): at once")
    assert not getattr(table.config.from_autopilot, field)  # an explicit none
    # -1: auto again
    table.handle(param_set(name, -1.0), own_system=1)
    assert getattr(table.config.from_autopilot, field)


def test_a_yaw_rate_limit_is_in_rad_s() -> None:
    """SEL_YAW_RATE 0.5236 (30 deg/s) at the default 1 m/s: the radius the yaw needs is the
    turn radius of (A2), 1 / 0.5236 = 1.9099 m, above (A1)'s 0.8 m (the paper's R_min for
    its Girona 500, the defaults); read as deg/s, 0.5236 would give 109 m."""
    table = ParamTable(CompanionConfig())
    assert table.config.guidance.actuator_radius_m(1.0) == pytest.approx(0.8, rel=1e-3)
    table.handle(param_set("SEL_YAW_RATE", 0.5236), own_system=1)
    assert table.config.guidance.actuator_radius_m(1.0) == pytest.approx(1.9099, abs=1e-4)


@pytest.mark.parametrize(("name", "index", "field", "value"), LIMITS)
@pytest.mark.parametrize(
    ("bad", "rule"),
    [
        (-2.0, "guidance: {field} must be a finite number > 0 or null, got -2.0"),
        (-0.0001, "guidance: {field} must be a finite number > 0 or null, got -0.0001"),
        (math.nan, "expected a finite number, got nan"),
        (math.inf, "expected a finite number, got inf"),
        (-math.inf, "expected a finite number, got -inf"),
    ],
)
def test_a_negative_or_non_finite_limit_is_refused_in_one_line_and_the_old_value_kept(
    name: str, index: int, field: str, value: float, bad: float, rule: str
) -> None:
    table = ParamTable(CompanionConfig())
    table.handle(param_set(name, value), own_system=1)  # the old value: not the default
    before = table.config
    reply = table.handle(param_set(name, bad), own_system=1)
    assert reply is not None and reply.changed is None and reply.config is None
    # PARAM_VALUE answers the old value, and the configuration still has it
    assert values(reply) == [(name, pytest.approx(value, rel=1e-7), REAL32, 18, index)]
    assert table.config == before and getattr(table.config.guidance, field) == value
    ((level, text),) = reply.said
    assert level.name == "WARNING" and "\n" not in text
    assert text == f"{name}: {rule.format(field=field)}; kept {value:g}", text


def test_the_yaw_rate_limit_and_the_corner_speed_take_effect_at_once(paper) -> None:
    """Mid-leg on the bridge's vehicle: both reach the running guidance at the next sample,
    on the same leg; 0 takes them away again; a refused value leaves the running one and
    says why on STATUSTEXT."""
    bridge = Bridge(paper)
    runner = bridge.runner
    bridge.run(20.0, until=lambda: runner.follower._leg_seen == 1)
    assert runner.follower.phase is Phase.ENGAGED
    leg = runner.follower._leg_seen
    running = runner.follower.running_params
    assert running.yaw_rate_max_rad_s is None and running.corner_speed_m_s is None
    (answer,) = bridge.gcs(mavlink.MAVLink_param_set_message(1, 191, b"SEL_YAW_RATE", 0.5236, 9))
    assert answer.param_value == pytest.approx(0.5236, rel=1e-7)
    bridge.gcs(mavlink.MAVLink_param_set_message(1, 191, b"SEL_CRN_SPD", 0.3, 9))
    running = runner.follower.running_params
    assert (running.yaw_rate_max_rad_s, running.corner_speed_m_s) == (0.5236, 0.3)
    assert runner.follower._leg_seen == leg  # at once, not at the next leg
    (answer,) = bridge.gcs(mavlink.MAVLink_param_set_message(1, 191, b"SEL_CRN_SPD", -0.3, 9))
    assert answer.param_value == pytest.approx(0.3, rel=1e-7)
    assert runner.follower.running_params.corner_speed_m_s == 0.3
    refusal = (
        "SEL_CRN_SPD: guidance: corner_speed_m_s must be a finite number > 0 or null, "
        "got -0.3; kept 0.3"
    )
    assert any(refusal in line for line in bridge.said), bridge.said
    bridge.gcs(mavlink.MAVLink_param_set_message(1, 191, b"SEL_YAW_RATE", 0.0, 9))
    bridge.gcs(mavlink.MAVLink_param_set_message(1, 191, b"SEL_CRN_SPD", 0.0, 9))
    running = runner.follower.running_params
    assert running.yaw_rate_max_rad_s is None and running.corner_speed_m_s is None
    assert runner.follower._leg_seen == leg
