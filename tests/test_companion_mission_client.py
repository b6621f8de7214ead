"""companion.mavlink.mission_client: the mission protocol's client side, driven without sockets.

The vehicle is the bridge's own mission server (`sim_bridge.mavlink.mission.MissionServer`,
what `selos-bridge serve` answers with) behind the bridge's codec: the client's messages are
packed into frames and decoded into the server's events, its replies encoded and parsed
again, as on the wire. The tests drop messages and move the clock by hand; answers the
server never gives (refusals, out-of-sequence items, another system's items) are written
into the tests that need them.
"""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.errors import LinkError, MissionError
from companion.mavlink.encode import (
    mission_ack_message,
    mission_count_message,
    mission_item_int_message,
    mission_request_int_message,
)
from companion.mavlink.enums import MissionResult
from companion.mavlink.mission_client import MissionDownload, MissionUpload, TransferConfig
from companion.missions.model import Mission, MissionItem
from sim_bridge.mavlink.codec import new_mavlink, to_event
from sim_bridge.mavlink.encode import encode_reply
from sim_bridge.mavlink.mission import MissionServer
from sim_bridge.mavlink.types import MissionCount, MissionItemIn, MissionRequestOut, Peer

ME = (1, 191)
AP = (1, 1)


def wire(msg, src):
    frame = msg.pack(mavlink.MAVLink(None, srcSystem=src[0], srcComponent=src[1]))
    return mavlink.MAVLink(None).parse_buffer(frame)[0]


def paper_mission() -> Mission:
    home = MissionItem.global_position(seq=0, lat_deg=41.9794, lon_deg=2.8214, alt_m=0.0, frame=0)
    items = tuple(
        MissionItem.global_position(
            seq=i, lat_deg=41.9794 + 1e-5 * i, lon_deg=2.8214, alt_m=0.0, param2=0.5
        )  # fmt: skip (exact in float32)
        for i in range(1, 4)
    )
    return Mission(home=home, items=items)


class Vehicle:
    """The bridge's `MissionServer`, with `mission` stored (home: its home), answering over
    the bridge's codec (module docstring); `received` is what the client sent."""

    def __init__(self, mission: Mission | None = None) -> None:
        self.server = MissionServer((mission or paper_mission()).home)
        self.received: list = []
        if mission is not None:  # stored the way a ground station stores it
            gcs = Peer(1, 255, 190)
            items = mission.all_items()
            replies = self.server.handle(MissionCount(len(items), 0), gcs, 0.0)
            while isinstance(replies[-1].body, MissionRequestOut):
                item = items[replies[-1].body.seq]
                replies = self.server.handle(MissionItemIn(item.seq, 0, item, True), gcs, 0.0)
            assert self.server.mission == mission

    def answer(self, msg, now: float = 0.0) -> list:
        msg = wire(msg, ME)
        self.received.append(msg)
        event = to_event(msg)
        if event is None:
            return []
        replies = self.server.handle(event, Peer(0, *ME), now)
        return [
            mavlink.MAVLink(None).parse_buffer(encode_reply(r, None).pack(new_mavlink(*AP)))[0]
            for r in replies
        ]


def pump(transfer, vehicle: Vehicle, outgoing: list, now: float = 0.0, drop=lambda m: False):
    """Deliver messages both ways until quiet; `drop(msg)` loses a client message."""
    while outgoing:
        msg = outgoing.pop(0)
        if drop(msg):
            continue
        for reply in vehicle.answer(msg, now):
            outgoing.extend(transfer.handle(reply, now))


def test_download_whole_mission_and_acknowledge() -> None:
    vehicle = Vehicle(paper_mission())
    progress = []
    dl = MissionDownload(own=ME, target=AP, on_progress=lambda d, n: progress.append((d, n)))
    pump(dl, vehicle, dl.start(0.0))
    assert dl.ok and dl.mission == paper_mission()
    assert progress == [(1, 4), (2, 4), (3, 4), (4, 4)]
    last = vehicle.received[-1]
    assert last.get_type() == "MISSION_ACK" and last.type == MissionResult.ACCEPTED
    assert [m.get_type() for m in vehicle.received].count("MISSION_REQUEST_INT") == 4


def test_a_lost_item_request_is_resent_after_the_item_timeout() -> None:
    vehicle = Vehicle(paper_mission())
    fixed = TransferConfig(item_timeout_s=0.25, min_timeout_s=0.25)  # no shorter measured one
    dl = MissionDownload(own=ME, target=AP, config=fixed)
    lost = {"done": False}

    def drop_first_request_of_2(msg) -> bool:
        if msg.get_type() == "MISSION_REQUEST_INT" and msg.seq == 2 and not lost["done"]:
            lost["done"] = True
            return True
        return False

    pump(dl, vehicle, dl.start(0.0), drop=drop_first_request_of_2)
    assert not dl.done
    assert dl.poll(0.2) == []  # before the 0.25 s item timeout
    resent = dl.poll(0.26)
    assert [(m.get_type(), m.seq) for m in resent] == [("MISSION_REQUEST_INT", 2)]
    pump(dl, vehicle, resent, now=0.26)
    assert dl.ok and dl.mission == paper_mission()


def test_no_answer_fails_at_the_deadline_with_a_link_error() -> None:
    dl = MissionDownload(own=ME, target=AP, config=TransferConfig(timeout_s=1.5, deadline_s=10))
    assert dl.start(0.0)[0].get_type() == "MISSION_REQUEST_LIST"
    resends = [dl.poll(1.5 * k) for k in range(1, 8)]  # 1.5 .. 10.5 s
    assert [len(r) for r in resends] == [1, 1, 1, 1, 1, 1, 0]
    assert dl.done and isinstance(dl.error, LinkError)
    assert str(dl.error) == (
        "mission download: gave up after 10.5 s (deadline 10 s) waiting for MISSION_COUNT "
        "from 1/1; 6 resends"
    )


def test_out_of_sequence_and_foreign_messages_are_ignored() -> None:
    dl = MissionDownload(own=ME, target=AP)
    dl.start(0.0)
    mission = paper_mission()
    assert dl.handle(wire(mission_count_message(*ME, 4, 0), AP), 0.0)[0].seq == 0
    # item 1 before item 0: dropped (the timeout re-requests 0)
    assert dl.handle(wire(mission_item_int_message(*ME, mission.all_items()[1]), AP), 0.0) == []
    # item 0 for another client, and item 0 from another system: not ours
    other = wire(mission_item_int_message(255, 190, mission.home), AP)
    assert dl.handle(other, 0.0) == []
    assert dl.handle(wire(mission_item_int_message(*ME, mission.home), (2, 1)), 0.0) == []
    # a duplicate MISSION_COUNT (answer to a resent request list) changes nothing
    assert dl.handle(wire(mission_count_message(*ME, 4, 0), AP), 0.0) == []
    reply = dl.handle(wire(mission_item_int_message(*ME, mission.home), AP), 0.0)
    assert [(m.get_type(), m.seq) for m in reply] == [("MISSION_REQUEST_INT", 1)]


def test_a_legacy_mission_item_answer_is_accepted() -> None:
    dl = MissionDownload(own=ME, target=AP)
    dl.start(0.0)
    dl.handle(wire(mission_count_message(*ME, 1, 0), AP), 0.0)
    legacy = mavlink.MAVLink_mission_item_message(
        *ME, 0, 0, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, 41.9794, 2.8214, 0.0
    )
    dl.handle(wire(legacy, AP), 0.0)
    assert dl.ok and dl.mission is not None and abs(dl.mission.home.x - 419_794_000) < 20


def test_count_zero_is_an_empty_result() -> None:
    dl = MissionDownload(own=ME, target=AP)
    dl.start(0.0)
    reply = dl.handle(wire(mission_count_message(*ME, 0, 0), AP), 0.0)
    assert dl.ok and dl.mission is None and reply[0].get_type() == "MISSION_ACK"


def test_a_refusal_while_downloading_ends_it() -> None:
    dl = MissionDownload(own=ME, target=AP)
    dl.start(0.0)
    dl.handle(wire(mission_ack_message(*ME, MissionResult.DENIED, 0), AP), 0.0)
    assert isinstance(dl.error, LinkError)
    assert "answered DENIED to MISSION_REQUEST_LIST" in str(dl.error)


def test_a_bad_item_ends_the_download_with_a_mission_error_and_cancels() -> None:
    dl = MissionDownload(own=ME, target=AP)
    dl.start(0.0)
    dl.handle(wire(mission_count_message(*ME, 1, 0), AP), 0.0)
    bad = mavlink.MAVLink_mission_item_int_message(*ME, 0, 3, 16, 0, 1, 0, 0, 0, 0, 10**9, 0, 0)
    reply = dl.handle(wire(bad, AP), 0.0)
    assert isinstance(dl.error, MissionError) and "mission item 0: latitude" in str(dl.error)
    assert reply[0].type == MissionResult.OPERATION_CANCELLED


def test_upload_answers_each_request_and_finishes_on_accept() -> None:
    vehicle = Vehicle()
    up = MissionUpload(paper_mission(), own=ME, target=AP)
    pump(up, vehicle, up.start(0.0))
    assert up.ok
    assert vehicle.server.mission == paper_mission()


def test_upload_resends_the_count_then_the_last_item_on_timeouts() -> None:
    fixed = TransferConfig(timeout_s=1.5, min_timeout_s=1.5)  # no shorter measured one
    up = MissionUpload(paper_mission(), own=ME, target=AP, config=fixed)
    assert up.start(0.0)[0].get_type() == "MISSION_COUNT"
    assert up.poll(1.5)[0].get_type() == "MISSION_COUNT"
    item0 = up.handle(wire(mission_request_int_message(*ME, 0, 0), AP), 2.0)
    assert item0[0].seq == 0
    again = up.poll(3.5)
    assert [(m.get_type(), m.seq) for m in again] == [("MISSION_ITEM_INT", 0)]
    # a duplicate request is answered again
    assert up.handle(wire(mission_request_int_message(*ME, 0, 0), AP), 3.6)[0].seq == 0


def test_upload_carries_on_after_invalid_sequence_like_ardupilot() -> None:
    up = MissionUpload(paper_mission(), own=ME, target=AP)
    up.start(0.0)
    up.handle(wire(mission_ack_message(*ME, MissionResult.INVALID_SEQUENCE, 0), AP), 0.1)
    assert not up.done


@pytest.mark.parametrize(
    ("result", "error", "text"),
    [
        (
            MissionResult.UNSUPPORTED_FRAME,
            MissionError,
            "answered UNSUPPORTED_FRAME after item 1",
        ),
        (MissionResult.DENIED, LinkError, "answered DENIED after item 1"),
    ],
)
def test_upload_refusals(result, error, text) -> None:
    up = MissionUpload(paper_mission(), own=ME, target=AP)
    up.start(0.0)
    up.handle(wire(mission_request_int_message(*ME, 0, 0), AP), 0.0)
    up.handle(wire(mission_request_int_message(*ME, 1, 0), AP), 0.0)
    up.handle(wire(mission_ack_message(*ME, result, 0), AP), 0.0)
    assert isinstance(up.error, error) and text in str(up.error)


def test_a_request_beyond_the_mission_fails_the_upload() -> None:
    up = MissionUpload(paper_mission(), own=ME, target=AP)
    up.start(0.0)
    up.handle(wire(mission_request_int_message(*ME, 9, 0), AP), 0.0)
    assert isinstance(up.error, LinkError) and "requested item 9 of a 4-item mission" in str(
        up.error
    )
