"""Mission transfer over a bad radio: the client's and the bridge's state machines.

1. Details of the client (`companion.mavlink.mission_client`) and of the bridge's server
   (`sim_bridge.mavlink.mission`), messages built and parsed as on the wire, time moved by hand.
2. A property: the real client and the real server, joined by the real codecs and two
   seeded `Impairment`s (loss up to 50 %, duplicates, reordering) on a virtual clock, always
   transfer the mission exactly, both ways, before the deadline.
"""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion import cli
from companion.errors import LinkError
from companion.mavlink.encode import (
    mission_ack_message,
    mission_count_message,
    mission_item_int_message,
    mission_request_int_message,
)
from companion.mavlink.mission_client import (
    BACKOFF_AFTER,
    DEFAULT_DEADLINE_S,
    MissionDownload,
    MissionUpload,
    TransferConfig,
)
from companion.missions.model import Mission, MissionItem
from sim_bridge.mavlink.codec import FrameDecoder, new_mavlink, to_event
from sim_bridge.mavlink.encode import encode_reply
from sim_bridge.mavlink.impair import Impairment, ImpairSpec
from sim_bridge.mavlink.mission import REREQUEST_INTERVAL_S, MissionServer
from sim_bridge.mavlink.types import (
    MissionAckIn,
    MissionCount,
    MissionItemIn,
    MissionRequestOut,
    MissionResult,
    Peer,
)

ME = (1, 190)
AP = (1, 1)
GCS = Peer(0, *ME)


def wire(msg, src):
    frame = msg.pack(mavlink.MAVLink(None, srcSystem=src[0], srcComponent=src[1]))
    return mavlink.MAVLink(None).parse_buffer(frame)[0]


def mission(waypoints: int = 24) -> Mission:
    home = MissionItem.global_position(seq=0, lat_deg=41.9794, lon_deg=2.8214, alt_m=0.0, frame=0)
    items = tuple(
        MissionItem.global_position(
            seq=i, lat_deg=41.9794 + 1e-5 * i, lon_deg=2.8214, alt_m=0.0, param2=0.5
        )
        for i in range(1, waypoints + 1)
    )
    return Mission(home=home, items=items)


def request(seq: int):
    return wire(mission_request_int_message(*ME, seq, 0), AP)


def ack(result: MissionResult):
    return wire(mission_ack_message(*ME, result, 0), AP)


# --- 1. the client ---------------------------------------------------------------------------


def test_the_deadline_error_names_the_item_and_the_time_spent() -> None:
    m = mission(3)
    up = MissionUpload(m, own=ME, target=AP, config=TransferConfig(deadline_s=20.0))
    up.start(0.0)
    up.handle(request(0), 0.5)
    up.handle(request(1), 0.6)
    t = 0.6
    while not up.done:
        t += 0.05
        up.poll(t)
    assert t == pytest.approx(20.0, abs=0.06)
    assert isinstance(up.error, LinkError)
    assert str(up.error).startswith(
        "mission upload: gave up after 20.0 s (deadline 20 s) waiting for MISSION_REQUEST_INT "
        "2 of 4 from 1/1 (2 of 4 items sent); "
    )
    dl = MissionDownload(own=ME, target=AP, config=TransferConfig(deadline_s=5.0))
    dl.start(0.0)
    dl.handle(wire(mission_count_message(*ME, 4, 0), AP), 0.1)
    dl.handle(wire(mission_item_int_message(*ME, m.home), AP), 0.2)
    dl.poll(5.0)
    assert str(dl.error).startswith(
        "mission download: gave up after 5.0 s (deadline 5 s) waiting for MISSION_ITEM_INT 1 of "
        "4 from 1/1 (1 of 4 items received); "
    )


def test_resends_follow_the_measured_round_trip_then_back_off_to_the_table_value() -> None:
    # GIVEN a download whose first exchange took 10 ms (round trip measured)
    dl = MissionDownload(own=ME, target=AP)
    dl.start(0.0)
    assert dl.poll(1.49) == []  # nothing measured yet: mavlink.io's 1.5 s
    dl.handle(wire(mission_count_message(*ME, 4, 0), AP), 0.01)
    assert dl.srtt_s == pytest.approx(0.01)
    # WHEN item 0 does not come THEN the request is resent after min_timeout_s (0.1 s), ...
    times = []
    t = 0.01
    while len(times) < BACKOFF_AFTER + 3:
        t = round(t + 0.005, 3)
        if dl.poll(t):
            times.append(t)
    gaps = [round(b - a, 3) for a, b in zip([0.01, *times], times)]
    # ... BACKOFF_AFTER times, then doubling up to the item timeout (0.25 s)
    assert gaps == pytest.approx([0.1, 0.1, 0.1, 0.2, 0.25, 0.25], abs=0.0051)  # 5 ms polls


def test_fixed_timeouts_when_min_timeout_is_the_table_value() -> None:
    config = TransferConfig(min_timeout_s=0.25)
    dl = MissionDownload(own=ME, target=AP, config=config)
    dl.start(0.0)
    dl.handle(wire(mission_count_message(*ME, 4, 0), AP), 0.01)
    assert dl.poll(0.25) == [] and len(dl.poll(0.26)) == 1


def test_an_accepted_ack_before_the_last_item_is_stale_and_ignored() -> None:
    up = MissionUpload(mission(3), own=ME, target=AP)
    up.start(0.0)
    up.handle(request(0), 0.1)
    assert up.handle(ack(MissionResult.ACCEPTED), 0.2) == []  # an earlier upload's
    assert not up.done and up.counters["stale_acks"] == 1
    for seq in (1, 2, 3):
        up.handle(request(seq), 0.3)
    up.handle(ack(MissionResult.ACCEPTED), 0.4)
    assert up.ok


def test_an_upload_the_vehicle_dropped_starts_again() -> None:
    up = MissionUpload(mission(3), own=ME, target=AP)
    up.start(0.0)
    up.handle(request(0), 0.1)
    again = up.handle(ack(MissionResult.OPERATION_CANCELLED), 8.2)
    assert [m.get_type() for m in again] == ["MISSION_COUNT"] and again[0].count == 4
    assert not up.done and up.counters["restarts"] == 1
    # a refusal of the count itself still ends it
    first = MissionUpload(mission(3), own=ME, target=AP)
    first.start(0.0)
    first.handle(ack(MissionResult.OPERATION_CANCELLED), 0.1)
    assert isinstance(first.error, LinkError)


def test_a_request_already_answered_is_answered_again_without_going_back() -> None:
    up = MissionUpload(mission(3), own=ME, target=AP)
    up.start(0.0)
    for seq in (0, 1, 2):
        up.handle(request(seq), 0.1)
    again = up.handle(request(1), 0.2)  # a late duplicate, or a restarted upload
    assert [(m.get_type(), m.seq) for m in again] == [("MISSION_ITEM_INT", 1)]
    assert up.sent_up_to == 2 and up.counters["repeated_requests"] == 1


def test_a_late_request_does_not_change_the_item_a_timeout_resends() -> None:
    # GIVEN every item sent and the vehicle's final ACK lost, then a request for item 1
    # arriving late (reordered on the radio)
    up = MissionUpload(mission(3), own=ME, target=AP)
    up.start(0.0)
    for seq in (0, 1, 2, 3):
        up.handle(request(seq), 0.1)
    assert [(m.get_type(), m.seq) for m in up.handle(request(1), 0.15)] == [
        ("MISSION_ITEM_INT", 1)
    ]
    # THEN the timeout resends the last item, which the vehicle answers with its ACK again
    resent = up.poll(10.0)
    assert [(m.get_type(), m.seq) for m in resent] == [("MISSION_ITEM_INT", 3)]
    up.handle(ack(MissionResult.ACCEPTED), 10.1)
    assert up.ok


def test_a_download_starts_again_when_the_count_or_the_id_changes() -> None:
    m = mission(3)
    dl = MissionDownload(own=ME, target=AP)
    dl.start(0.0)
    dl.handle(wire(mission_count_message(*ME, 4, 0), AP), 0.0)
    dl.handle(wire(mission_item_int_message(*ME, m.home), AP), 0.0)
    # the same count again (an answer to a resent list request): nothing
    assert dl.handle(wire(mission_count_message(*ME, 4, 0), AP), 0.0) == []
    # another count: the mission changed, from item 0 again
    restart = dl.handle(wire(mission_count_message(*ME, 3, 0), AP), 0.1)
    assert [(r.get_type(), r.seq) for r in restart] == [("MISSION_REQUEST_INT", 0)]
    assert dl.count == 3 and dl.counters["restarts"] == 1


def test_invalid_sequence_during_a_download_asks_for_the_count_again() -> None:
    dl = MissionDownload(own=ME, target=AP)
    dl.start(0.0)
    dl.handle(wire(mission_count_message(*ME, 4, 0), AP), 0.0)
    again = dl.handle(ack(MissionResult.INVALID_SEQUENCE), 0.1)
    assert [m.get_type() for m in again] == ["MISSION_REQUEST_LIST"]
    assert not dl.done and dl.count is None


def test_the_cli_deadline_default_is_the_protocol_default_and_bad_values_are_one_line(
    capsys,
) -> None:
    assert cli.DEFAULT_TRANSFER_DEADLINE_S == DEFAULT_DEADLINE_S
    code = cli.main(["download", "x.plan", "--connect", "udpout:127.0.0.1:9", "--deadline", "1e5"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err == (
        "selos-companion: error: --deadline: deadline_s must be in [timeout_s, 3600] s, "
        "got 100000.0"
    )


# --- 1. the bridge's server ------------------------------------------------------------------


def server() -> MissionServer:
    from sim_bridge.mavlink.ardusub_state import home_item

    return MissionServer(home_item(41.9794, 2.8214))


def item_in(item: MissionItem) -> MissionItemIn:
    return MissionItemIn(item.seq, 0, item, True, MissionResult.ACCEPTED)


def test_a_duplicate_item_right_after_a_request_is_not_answered_again() -> None:
    s = server()
    items = mission(3).all_items()
    s.handle(MissionCount(4, 0), GCS, 0.0)
    assert [r.body for r in s.handle(item_in(items[0]), GCS, 1.0)] == [MissionRequestOut(1, 0)]
    assert s.handle(item_in(items[0]), GCS, 1.001) == []  # would double every later exchange
    assert [r.body for r in s.handle(item_in(items[0]), GCS, 1.2)] == [MissionRequestOut(1, 0)]
    assert s.counters["duplicate_items"] == 2
    assert REREQUEST_INTERVAL_S == 0.25  # mavlink.io's item timeout


def test_a_late_download_ack_does_not_cancel_an_upload_but_an_error_ack_does() -> None:
    s = server()
    items = mission(3).all_items()
    s.handle(MissionCount(4, 0), GCS, 0.0)
    s.handle(MissionAckIn(MissionResult.ACCEPTED, 0), GCS, 0.01)  # the end of a download
    assert s.receiving()
    s.handle(item_in(items[0]), GCS, 0.02)
    s.handle(MissionAckIn(MissionResult.OPERATION_CANCELLED, 0), GCS, 0.03)
    assert not s.receiving()


def test_a_late_duplicate_item_after_completion_is_ignored_not_an_error() -> None:
    s = server()
    items = mission(3).all_items()
    s.handle(MissionCount(4, 0), GCS, 0.0)
    for item in items:
        replies = s.handle(item_in(item), GCS, 0.0)
    assert replies[0].body.result is MissionResult.ACCEPTED
    assert s.handle(item_in(items[1]), GCS, 0.05) == []
    assert s.counters["late_duplicate_items"] == 1
    last = s.handle(item_in(items[-1]), GCS, 0.06)
    assert last[0].body.result is MissionResult.ACCEPTED  # the final ack, again
    assert s.mission.items == items[1:]


# --- 2. both over a simulated bad radio ------------------------------------------------------


class Radio:
    """The client and the server joined by the real codecs and a bad radio, on a clock."""

    def __init__(self, spec: ImpairSpec) -> None:
        self.server = server()
        self.up = Impairment(spec, "up")
        self.down = Impairment(spec, "down")
        self.client_codec = mavlink.MAVLink(None, srcSystem=ME[0], srcComponent=ME[1])
        self.client_parser = mavlink.MAVLink(None)
        self.vehicle_codec = new_mavlink(*AP)
        self.decoder = FrameDecoder(new_mavlink(*AP))
        self.t = 0.0

    def send(self, msgs: list) -> None:
        for msg in msgs:
            self.up.push(bytes(msg.pack(self.client_codec)), self.t)

    def run(self, transfer, step_s: float = 0.005) -> float:
        start = self.t
        self.send(transfer.start(self.t))
        while not transfer.done:
            self.t += step_s
            for datagram in self.up.pop_due(self.t):
                for dec in self.decoder.decode_datagram(datagram):
                    event = to_event(dec.msg)
                    assert event is not None
                    for reply in self.server.handle(event, GCS, self.t):
                        self._reply(reply)
            for reply in self.server.poll(self.t):
                self._reply(reply)
            for datagram in self.down.pop_due(self.t):
                for msg in self.client_parser.parse_buffer(datagram) or []:
                    self.send(transfer.handle(msg, self.t))
            self.send(transfer.poll(self.t))
        return self.t - start

    def _reply(self, reply) -> None:
        out = encode_reply(reply, None)
        assert out is not None
        self.down.push(out.pack(self.vehicle_codec), self.t)


@settings(max_examples=25, deadline=None)
@given(
    loss=st.floats(0.0, 0.5),
    dup=st.floats(0.0, 0.2),
    reorder=st.floats(0.0, 0.2),
    delay_ms=st.sampled_from([0.0, 1.0, 30.0]),
    seed=st.integers(0, 2**32 - 1),
    waypoints=st.integers(1, 30),
)
def test_upload_and_download_get_through_any_bad_radio_exactly(
    loss: float, dup: float, reorder: float, delay_ms: float, seed: int, waypoints: int
) -> None:
    # GIVEN the client and the server joined by a bad radio (up to half the datagrams lost)
    radio = Radio(ImpairSpec(loss=loss, dup=dup, reorder=reorder, delay_ms=delay_ms, seed=seed))
    m = mission(waypoints)
    # WHEN a mission is uploaded and downloaded
    up = MissionUpload(m, own=ME, target=AP)
    up_s = radio.run(up)
    down = MissionDownload(own=ME, target=AP)
    down_s = radio.run(down)
    # THEN both succeed before the deadline, the vehicle stores exactly the mission, and the
    # download gives it back (home is the vehicle's own, as on ArduPilot)
    assert up.ok, up.error
    assert down.ok, down.error
    assert radio.server.mission.items == m.items
    assert down.mission is not None and down.mission.items == m.items
    assert up.opaque_id == down.opaque_id == radio.server.mission_id() != 0
    assert up_s + down_s < 2 * DEFAULT_DEADLINE_S


def test_the_issue_radio_median_round_trip_on_the_virtual_clock() -> None:
    # Issue 10's radio (30 % lost, 5 % duplicated, 5 % held 20-80 ms, both ways), 24
    # waypoints, 20 seeds, the time on the virtual clock (no machine load in it): every
    # round trip succeeds, and the median is well inside the 15 s target.
    times = []
    for seed in range(20):
        radio = Radio(ImpairSpec(loss=0.3, dup=0.05, reorder=0.05, seed=seed))
        m = mission(24)
        up, down = MissionUpload(m, own=ME, target=AP), MissionDownload(own=ME, target=AP)
        times.append(radio.run(up) + radio.run(down))
        assert up.ok and down.ok and down.mission is not None and down.mission.items == m.items
    times.sort()
    assert times[len(times) // 2] < 12.0, times


def test_a_round_trip_measured_before_resends_even_the_first_message_sooner() -> None:
    # the runner hands each new download the last one's round trip
    dl = MissionDownload(own=ME, target=AP, srtt_s=0.01)
    dl.start(0.0)
    assert dl.poll(0.09) == [] and len(dl.poll(0.1)) == 1  # min_timeout_s, not 1.5 s
