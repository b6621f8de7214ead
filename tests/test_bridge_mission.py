"""The bridge's mission microservice as a pure state machine (no sockets, no clock).

Each test drives `MissionServer` with decoded events from named peers at given wall times
and checks the replies and the stored mission against MAVLINK.md "Missions".
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.missions.files import read_mission
from companion.missions.model import Mission, MissionItem
from sim_bridge.mavlink.ardusub_state import home_item
from sim_bridge.mavlink.mission import MissionServer, mission_checksum
from sim_bridge.mavlink.types import (
    MissionAckIn,
    MissionAckOut,
    MissionClearAll,
    MissionCount,
    MissionCountOut,
    MissionItemIn,
    MissionItemOut,
    MissionRequest,
    MissionRequestList,
    MissionRequestOut,
    MissionResult,
    MissionType,
    Peer,
    Reply,
)

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "missions" / "paper.waypoints"
ORIGIN = (41.9794, 2.8214)
GCS = Peer(link=0, sysid=255, compid=190)
OTHER = Peer(link=1, sysid=255, compid=230)


@pytest.fixture
def server() -> MissionServer:
    return MissionServer(home_item(*ORIGIN))


@pytest.fixture(scope="module")
def paper() -> Mission:
    return read_mission(PAPER)


def bodies(replies: list[Reply]) -> list[object]:
    return [r.body for r in replies]


def item_event(item: MissionItem, *, int_form: bool = True) -> MissionItemIn:
    return MissionItemIn(item.seq, item.mission_type, item, int_form)


def upload(
    server: MissionServer,
    items: tuple[MissionItem, ...],
    *,
    peer: Peer = GCS,
    now_s: float = 0.0,
    mission_type: int = 0,
) -> list[Reply]:
    """A well-behaved client: answers each request with the requested item."""
    replies = server.handle(MissionCount(len(items), mission_type), peer, now_s)
    while replies and isinstance(replies[-1].body, MissionRequestOut):
        request = replies[-1].body
        assert replies[-1].to == peer, "requests go to the uploader, not to 0/0"
        replies = server.handle(item_event(items[request.seq]), peer, now_s)
    return replies


def download(server: MissionServer, *, mission_type: int = 0, int_form: bool = True):
    count_reply = server.handle(MissionRequestList(mission_type), GCS, 0.0)
    count = count_reply[0].body
    assert isinstance(count, MissionCountOut)
    items = []
    for seq in range(count.count):
        (reply,) = server.handle(MissionRequest(seq, mission_type, int_form), GCS, 0.0)
        assert isinstance(reply.body, MissionItemOut)
        assert reply.body.int_form is int_form
        items.append(reply.body.item)
    return tuple(items)


def ack(replies: list[Reply]) -> MissionResult:
    (reply,) = replies
    assert isinstance(reply.body, MissionAckOut)
    return reply.body.result


# --- upload and download ------------------------------------------------------------------------


def test_a_fresh_vehicle_has_home_only(server: MissionServer) -> None:
    # GIVEN a vehicle that was never sent a mission, WHEN a client downloads,
    # THEN it gets one item: home at the EKF origin (ArduPilot: seq 0 is home, counted).
    (home,) = download(server)
    assert (home.seq, home.command, home.frame) == (0, 16, 0)
    assert (home.lat_deg, home.lon_deg) == ORIGIN
    assert server.mission_id() == 0


def test_upload_then_download_returns_the_file(server: MissionServer, paper: Mission) -> None:
    replies = upload(server, paper.all_items())
    assert bodies(replies) == [MissionAckOut(MissionResult.ACCEPTED, 0, server.mission_id())], (
        "one final ACK, ACCEPTED, with the new mission id"
    )
    assert server.mission_id() != 0
    assert download(server) == paper.all_items()
    assert server.mission == paper


def test_upload_requests_every_item_in_order(server: MissionServer, paper: Mission) -> None:
    replies = server.handle(MissionCount(paper.count, 0), GCS, 0.0)
    requested = []
    while isinstance(replies[-1].body, MissionRequestOut):
        seq = replies[-1].body.seq
        requested.append(seq)
        replies = server.handle(item_event(paper.all_items()[seq]), GCS, 0.0)
    assert requested == list(range(paper.count))


def test_the_uploaded_home_is_not_kept(server: MissionServer, paper: Mission) -> None:
    # ArduPilot answers item 0 with its own home whatever was uploaded there.
    elsewhere = MissionItem.global_position(seq=0, lat_deg=10.0, lon_deg=20.0, alt_m=5.0)
    upload(server, (elsewhere, *paper.items))
    downloaded = download(server)
    assert downloaded[0] == home_item(*ORIGIN)
    assert downloaded[1:] == paper.items


def test_legacy_mission_item_upload_and_download(server: MissionServer, paper: Mission) -> None:
    # GIVEN legacy MISSION_ITEMs (float degrees rounded to 1e-7 deg by the codec, so the
    # items arrive as the same MissionItems) WHEN uploaded and downloaded with MISSION_REQUEST
    # THEN the vehicle answers with legacy MISSION_ITEMs of the same content.
    replies = server.handle(MissionCount(paper.count, 0), GCS, 0.0)
    while isinstance(replies[-1].body, MissionRequestOut):
        item = paper.all_items()[replies[-1].body.seq]
        replies = server.handle(item_event(item, int_form=False), GCS, 0.0)
    assert ack(replies) is MissionResult.ACCEPTED
    assert download(server, int_form=False) == paper.all_items()


def test_zero_count_clears_the_mission(server: MissionServer, paper: Mission) -> None:
    upload(server, paper.all_items())
    assert ack(server.handle(MissionCount(0, 0), GCS, 0.0)) is MissionResult.ACCEPTED
    assert download(server) == (home_item(*ORIGIN),)


def test_resent_last_item_after_completion_is_acked_again(
    server: MissionServer, paper: Mission
) -> None:
    upload(server, paper.all_items())
    last = paper.all_items()[-1]
    assert ack(server.handle(item_event(last), GCS, 0.5)) is MissionResult.ACCEPTED
    assert server.mission == paper


def test_item_outside_any_upload_is_an_error(server: MissionServer, paper: Mission) -> None:
    assert ack(server.handle(item_event(paper.items[0]), GCS, 0.0)) is MissionResult.ERROR
    assert server.mission.items == ()


# --- errors keep the previous mission ------------------------------------------------------


@pytest.fixture
def loaded(server: MissionServer, paper: Mission) -> MissionServer:
    upload(server, paper.all_items())
    return server


def start(server: MissionServer, n: int, peer: Peer = GCS, now_s: float = 0.0) -> None:
    (reply,) = server.handle(MissionCount(n, 0), peer, now_s)
    assert reply.body == MissionRequestOut(0, 0)


def test_wrong_sequence_is_refused_and_the_upload_goes_on(
    loaded: MissionServer, paper: Mission
) -> None:
    new = paper.all_items()[:3]
    start(loaded, 3)
    loaded.handle(item_event(new[0]), GCS, 0.0)
    # seq 2 while 1 is expected
    assert ack(loaded.handle(item_event(new[2]), GCS, 0.1)) is MissionResult.INVALID_SEQUENCE
    assert loaded.receiving()
    assert bodies(loaded.handle(item_event(new[1]), GCS, 0.2)) == [MissionRequestOut(2, 0)]
    assert ack(loaded.handle(item_event(new[2]), GCS, 0.3)) is MissionResult.ACCEPTED
    assert loaded.mission.items == new[1:]


def test_a_duplicate_item_is_ignored_and_the_next_requested(
    loaded: MissionServer, paper: Mission
) -> None:
    start(loaded, 3)
    loaded.handle(item_event(paper.all_items()[0]), GCS, 0.0)
    loaded.handle(item_event(paper.all_items()[1]), GCS, 0.0)
    again = loaded.handle(item_event(paper.all_items()[1]), GCS, 0.1)
    assert bodies(again) == [MissionRequestOut(2, 0)]
    assert loaded.counters["duplicate_items"] == 1


def test_another_client_mid_upload_is_denied(loaded: MissionServer, paper: Mission) -> None:
    start(loaded, 3)
    assert ack(loaded.handle(MissionCount(2, 0), OTHER, 0.1)) is MissionResult.DENIED
    assert ack(loaded.handle(item_event(paper.all_items()[0]), OTHER, 0.1)) is MissionResult.DENIED
    # ... and the first client's upload is unaffected
    assert bodies(loaded.handle(item_event(paper.all_items()[0]), GCS, 0.2)) == [
        MissionRequestOut(1, 0)
    ]


def test_the_same_client_may_restart_its_upload(loaded: MissionServer, paper: Mission) -> None:
    start(loaded, 3)
    loaded.handle(item_event(paper.all_items()[0]), GCS, 0.0)
    start(loaded, 2)  # restarts at 0
    replies = upload(loaded, paper.all_items()[:2])
    assert ack(replies) is MissionResult.ACCEPTED
    assert loaded.mission.items == paper.all_items()[1:2]


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        ({"frame": 1}, MissionResult.UNSUPPORTED_FRAME),  # LOCAL_NED
        ({"frame": 8}, MissionResult.UNSUPPORTED_FRAME),  # BODY_NED
        ({"command": 31000}, MissionResult.UNSUPPORTED),  # a user command ArduSub lacks
        ({"z": float("nan")}, MissionResult.INVALID_PARAM7),
    ],
    ids=["local_frame", "body_frame", "unknown_command", "nan_altitude"],
)
def test_an_invalid_item_abandons_the_upload_and_keeps_the_mission(
    loaded: MissionServer, paper: Mission, change: dict[str, object], expected: MissionResult
) -> None:
    before = (loaded.mission, loaded.mission_id())
    start(loaded, 3)
    loaded.handle(item_event(paper.all_items()[0]), GCS, 0.0)
    bad = replace(paper.items[0], **change)  # type: ignore[arg-type]
    assert ack(loaded.handle(item_event(bad), GCS, 0.1)) is expected
    assert not loaded.receiving()
    assert (loaded.mission, loaded.mission_id()) == before


def test_an_undecodable_item_answers_its_result(loaded: MissionServer) -> None:
    # the codec could not build a MissionItem (latitude out of range): item None
    start(loaded, 2)
    ev = MissionItemIn(0, 0, None, True, MissionResult.INVALID_PARAM5_X)
    assert ack(loaded.handle(ev, GCS, 0.0)) is MissionResult.INVALID_PARAM5_X
    assert not loaded.receiving()


def test_too_many_items_is_no_space(loaded: MissionServer) -> None:
    assert ack(loaded.handle(MissionCount(701, 0), GCS, 0.0)) is MissionResult.NO_SPACE
    assert not loaded.receiving()


def test_a_stalled_upload_is_requested_again_then_cancelled(
    loaded: MissionServer, paper: Mission
) -> None:
    # GIVEN an upload whose client stops answering after item 0
    before = loaded.mission
    start(loaded, 4, now_s=100.0)
    loaded.handle(item_event(paper.all_items()[0]), GCS, 100.0)
    # WHEN time passes THEN item 1 is requested again every 0.25 s (mavlink.io) ...
    rerequests = []
    for twentieth in range(1, 160):  # 100.05 .. 107.95 s
        t = 100.0 + twentieth / 20
        rerequests += [(t, r) for r in loaded.poll(t)]
    assert [r.body for _, r in rerequests] == [MissionRequestOut(1, 0)] * 31
    assert [t for t, _ in rerequests] == [100.0 + k / 4 for k in range(1, 32)]
    assert all(r.to == GCS for _, r in rerequests)
    # ... and after 8 s without an item the upload is cancelled, the old mission kept
    cancelled = loaded.poll(108.1)
    assert bodies(cancelled) == [
        MissionAckOut(MissionResult.OPERATION_CANCELLED, 0, loaded.mission_id())
    ]
    assert cancelled[0].to == GCS
    assert not loaded.receiving()
    assert loaded.mission == before


def test_the_client_can_cancel_its_upload(loaded: MissionServer, paper: Mission) -> None:
    before = loaded.mission
    start(loaded, 3)
    assert loaded.handle(MissionAckIn(MissionResult.OPERATION_CANCELLED, 0), GCS, 0.1) == []
    assert not loaded.receiving()
    assert loaded.mission == before


# --- download details ------------------------------------------------------------------------


def test_pipelined_and_duplicate_requests_are_all_answered(
    loaded: MissionServer, paper: Mission
) -> None:
    # MAVProxy asks for several items at once and repeats requests; the download is stateless.
    loaded.handle(MissionRequestList(0), GCS, 0.0)
    order = [0, 1, 2, 3, 4, 2, 5, 5, 0]
    answers = [loaded.handle(MissionRequest(s, 0, True), GCS, 0.0)[0].body for s in order]
    assert [a.item.seq for a in answers] == order  # type: ignore[attr-defined]
    # and no final ACK is needed: an upload can follow right away
    assert ack(upload(loaded, paper.all_items()[:2])) is MissionResult.ACCEPTED


def test_requests_out_of_range_are_invalid_sequence(loaded: MissionServer, paper: Mission) -> None:
    assert ack(loaded.handle(MissionRequest(paper.count, 0, True), GCS, 0.0)) is (
        MissionResult.INVALID_SEQUENCE
    )


def test_download_during_an_upload_is_denied(loaded: MissionServer) -> None:
    start(loaded, 3)
    assert ack(loaded.handle(MissionRequestList(0), OTHER, 0.0)) is MissionResult.DENIED
    assert ack(loaded.handle(MissionRequest(0, 0, True), OTHER, 0.0)) is MissionResult.DENIED


def test_clear_all(loaded: MissionServer) -> None:
    start(loaded, 3)
    assert ack(loaded.handle(MissionClearAll(0), GCS, 0.0)) is MissionResult.ERROR
    loaded.handle(MissionAckIn(MissionResult.OPERATION_CANCELLED, 0), GCS, 0.0)
    assert ack(loaded.handle(MissionClearAll(0), GCS, 0.0)) is MissionResult.ACCEPTED
    assert loaded.mission.items == ()
    assert loaded.mission_id() == 0


# --- fence, rally, unknown types ---------------------------------------------------------------


def _point(seq: int, command: int, mission_type: int, lat: float = 41.98) -> MissionItem:
    item = MissionItem.global_position(
        seq=seq, lat_deg=lat, lon_deg=2.82, alt_m=0.0, command=command
    )
    return replace(item, mission_type=mission_type, param1=4.0 if command == 5001 else 0.0)


def test_fence_and_rally_are_stored_apart_from_the_mission(
    loaded: MissionServer, paper: Mission
) -> None:
    fence = tuple(_point(i, 5001, 1, 41.98 + 0.001 * i) for i in range(4))
    rally = (_point(0, 5100, 2),)
    assert ack(upload(loaded, fence, mission_type=1)) is MissionResult.ACCEPTED
    assert ack(upload(loaded, rally, mission_type=2)) is MissionResult.ACCEPTED
    assert download(loaded, mission_type=1) == fence  # no home in a fence
    assert download(loaded, mission_type=2) == rally
    assert loaded.mission == paper
    assert loaded.mission_id(MissionType.FENCE) != 0


def test_a_waypoint_in_a_fence_is_unsupported(loaded: MissionServer) -> None:
    items = (_point(0, 16, 1),)
    assert ack(upload(loaded, items, mission_type=1)) is MissionResult.UNSUPPORTED


def test_an_unknown_mission_type_is_unsupported(loaded: MissionServer) -> None:
    assert ack(loaded.handle(MissionCount(2, 7), GCS, 0.0)) is MissionResult.UNSUPPORTED
    assert ack(loaded.handle(MissionRequestList(7), GCS, 0.0)) is MissionResult.UNSUPPORTED


def test_mission_id_follows_the_content(paper: Mission) -> None:
    assert mission_checksum(()) == 0
    assert mission_checksum(paper.items) == mission_checksum(read_mission(PAPER).items)
    moved = replace(paper.items[2], x=paper.items[2].x + 1)
    assert mission_checksum((*paper.items[:2], moved, *paper.items[3:])) != mission_checksum(
        paper.items
    )


# --- property: nothing but a complete upload changes the mission --------------------------------

_PEERS = st.sampled_from([GCS, OTHER])


@st.composite
def _events(
    draw: st.DrawFn, paper: Mission, next_seq: dict[Peer, int]
) -> tuple[object, Peer, float]:
    """One event. Items mostly carry the sequence number the peer's upload is at
    (`next_seq`), so that uploads from either client do complete, interleaved with
    stray, duplicate and out-of-order ones."""
    items = paper.all_items()
    kind = draw(st.integers(0, 10))
    peer = draw(_PEERS)
    dt = draw(st.sampled_from([0.0, 0.0, 0.0, 0.3, 0.3, 1.2, 9.0]))
    if kind == 0:
        mission_type = draw(st.sampled_from([0, 0, 0, 1, 9]))
        return MissionCount(draw(st.integers(0, 6)), mission_type), peer, dt
    if kind in (1, 2, 7, 8, 9, 10):
        item = draw(st.sampled_from(items))
        seq = draw(st.one_of(st.just(next_seq[peer]), st.just(next_seq[peer]), st.integers(0, 8)))
        return item_event(replace(item, seq=seq), int_form=kind != 2), peer, dt
    if kind == 3:
        return MissionRequest(draw(st.integers(0, 8)), 0, draw(st.booleans())), peer, dt
    if kind == 4:
        return MissionRequestList(0), peer, dt
    if kind == 5:
        return MissionAckIn(draw(st.integers(0, 15)), 0), peer, dt
    return "poll", peer, dt


def _content(item: MissionItem) -> tuple[object, ...]:
    """What a client means by an item (the vehicle renumbers and sets `current` itself)."""
    return (item.frame, item.command, item.autocontinue, item.param1, item.param2, item.param3,
            item.param4, item.x, item.y, item.z)  # fmt: skip


class _Client:
    """What one client has sent in its current mission upload: the items the protocol
    takes, one per sequence number in order (a duplicate or a wrong sequence number is
    not taken; a new MISSION_COUNT starts over)."""

    def __init__(self) -> None:
        self.count: int | None = None
        self.taken: list[MissionItem] = []

    def on_count(self, count: int) -> None:
        self.count, self.taken = count, []

    def on_item(self, item: MissionItem) -> None:
        if self.count is not None and item.seq == len(self.taken) < self.count:
            self.taken.append(item)

    def mission(self) -> list[tuple[object, ...]]:
        """The mission this client uploaded, home (item 0) left out as the vehicle does."""
        assert self.count is not None and len(self.taken) == self.count, "ACCEPTED too early"
        return [_content(i) for i in self.taken[1:]]


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_random_traffic_never_corrupts_the_stored_mission(data: st.DataObject) -> None:
    # GIVEN a stored mission and arbitrary protocol traffic from two clients (wrong sequence
    # numbers, stray items, restarts, cancellations, timeouts), THEN the stored mission is at
    # every moment either the previous one or, from the moment the vehicle answers a client
    # ACCEPTED, exactly the items that client sent in that upload; its id always matches
    # its content, and the ACCEPTED carries that id.
    paper = read_mission(PAPER)
    server = MissionServer(home_item(*ORIGIN))
    upload(server, paper.all_items())
    now = 0.0
    expected = [_content(i) for i in paper.items]
    clients = {GCS: _Client(), OTHER: _Client()}
    clients[GCS].on_count(len(paper.all_items()))  # the upload above
    for item in paper.all_items():
        clients[GCS].on_item(item)
    for _ in range(data.draw(st.integers(1, 40))):
        event, peer, dt = data.draw(_events(paper, {p: len(c.taken) for p, c in clients.items()}))
        now += dt
        if event == "poll":
            replies = server.poll(now)
        else:
            if isinstance(event, MissionCount) and event.mission_type == 0:
                clients[peer].on_count(event.count)
            if isinstance(event, MissionItemIn) and event.item is not None:
                clients[peer].on_item(event.item)
            replies = server.handle(event, peer, now)  # type: ignore[arg-type]
        for r in replies:
            body = r.body
            if (
                isinstance(body, MissionAckOut)
                and body.result is MissionResult.ACCEPTED
                and body.mission_type == 0
            ):
                expected = clients[r.to].mission()
                assert body.mission_id in (None, 0, server.mission_id())
        stored = server.mission.items
        assert [_content(i) for i in stored] == expected
        assert server.mission_id() == mission_checksum(stored)
        assert all(item.seq == i for i, item in enumerate(server.items(MissionType.MISSION)))
    # (measured: about a quarter of the examples complete an upload of more than a home
    # item from one client or the other)
