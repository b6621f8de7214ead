"""`sim_bridge.mavlink.impair` and `--link URL?loss=...`: a seeded, bounded bad radio."""

from __future__ import annotations

import socket
import time

import pytest

from companion.errors import ConfigError
from sim_bridge.cli import main as bridge_main
from sim_bridge.mavlink.impair import (
    HOLD_MAX_S,
    HOLD_MIN_S,
    Impairment,
    ImpairSpec,
    parse_impairment,
)
from sim_bridge.mavlink.link import LinkKind, UdpLink, parse_link_url

ROOT_SCENARIO = "missions/paper.yaml"


def run(
    spec: ImpairSpec, n: int, stream: str = "in"
) -> tuple[list[tuple[float, bytes]], Impairment]:
    """Push n numbered datagrams 1 ms apart; return (delivery time, datagram) in order."""
    imp = Impairment(spec, stream)
    out: list[tuple[float, bytes]] = []
    for k in range(n):
        t = k * 1e-3
        imp.push(k.to_bytes(4, "little"), t)
        out += [(t, d) for d in imp.pop_due(t)]
    t = n * 1e-3
    while imp.next_due_s() is not None:
        t = max(t, imp.next_due_s() or t)
        out += [(t, d) for d in imp.pop_due(t)]
    return out, imp


def test_no_impairment_delivers_everything_at_once_in_order() -> None:
    out, imp = run(ImpairSpec(), 200)
    assert [int.from_bytes(d, "little") for _, d in out] == list(range(200))
    assert all(t == k * 1e-3 for k, (t, _) in enumerate(out))
    assert not ImpairSpec().active and imp.next_due_s() is None


def test_the_same_seed_gives_the_same_radio_and_another_seed_another() -> None:
    spec = ImpairSpec(loss=0.3, dup=0.05, reorder=0.05, delay_ms=5, seed=7)
    first, _ = run(spec, 2000)
    again, _ = run(spec, 2000)
    other, _ = run(ImpairSpec(loss=0.3, dup=0.05, reorder=0.05, delay_ms=5, seed=8), 2000)
    assert first == again
    assert first != other
    # the two directions of one link have their own streams
    assert run(spec, 2000, "out")[0] != first


def test_counts_follow_the_probabilities_and_every_survivor_arrives_once_or_twice() -> None:
    out, imp = run(ImpairSpec(loss=0.3, dup=0.05, reorder=0.05, seed=1), 20_000)
    c = imp.counters
    assert c["offered"] == 20_000
    assert 0.28 < c["dropped"] / 20_000 < 0.32
    assert 0.04 < c["duplicated"] / (20_000 - c["dropped"]) < 0.06
    assert 0.04 < c["held"] / (20_000 - c["dropped"] + c["duplicated"]) < 0.06
    assert len(out) == 20_000 - c["dropped"] + c["duplicated"]
    seen: dict[bytes, int] = {}
    for _, d in out:
        seen[d] = seen.get(d, 0) + 1
    assert set(seen.values()) <= {1, 2}
    assert sum(1 for v in seen.values() if v == 2) == c["duplicated"]


def test_held_datagrams_come_20_to_80_ms_late_and_are_overtaken() -> None:
    imp = Impairment(ImpairSpec(reorder=1.0, seed=3), "in")
    imp.push(b"a", 0.0)
    assert imp.pop_due(HOLD_MIN_S - 1e-9) == []
    due = imp.next_due_s()
    assert due is not None and HOLD_MIN_S <= due <= HOLD_MAX_S
    assert imp.pop_due(HOLD_MAX_S) == [b"a"]
    # with half held, later datagrams overtake earlier ones
    out, _ = run(ImpairSpec(reorder=0.5, seed=3), 500)
    order = [int.from_bytes(d, "little") for _, d in out]
    assert sorted(order) == list(range(500)) and order != list(range(500))


def test_a_delay_delays_every_datagram_by_exactly_that() -> None:
    imp = Impairment(ImpairSpec(delay_ms=50), "in")
    for k in range(100):
        imp.push(bytes([k]), k * 1e-3)
    for k in range(100):
        due = imp.next_due_s()
        assert due == pytest.approx(k * 1e-3 + 0.05, abs=1e-12)
        assert imp.pop_due(due - 1e-6) == []
        assert imp.pop_due(due) == [bytes([k])]


@pytest.mark.parametrize(
    ("query", "message"),
    [
        ("loss=1", r"loss=1\.0: expected a number in \[0, 1\)"),
        ("loss=-0.1", r"loss=-0\.1: expected a number in \[0, 1\)"),
        ("dup=1.5", r"dup=1\.5: expected a number in \[0, 1\]"),
        ("reorder=nan", r"reorder=nan: expected a number in \[0, 1\]"),
        ("delay_ms=20000", r"delay_ms=20000\.0: expected a number in \[0, 10000\]"),
        ("delay_ms=inf", r"delay_ms=inf"),
        ("seed=-1", r"seed=-1: expected an integer in 0\.\.4294967295"),
        ("seed=1.5", r"seed='1\.5': expected an integer"),
        ("loss=lots", r"loss='lots': expected a number"),
        ("lose=0.1", r"unknown parameter 'lose' \(expected loss, dup, reorder, delay_ms, seed\)"),
        ("loss=0.1&loss=0.2", r"loss given twice"),
        ("loss", r"'loss': expected NAME=VALUE"),
        ("", r"'': expected NAME=VALUE"),
    ],
)
def test_bad_parameters_are_one_line_errors_naming_them(query: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message) as err:
        parse_impairment(query)
    assert "\n" not in str(err.value)


def test_a_link_url_with_a_query_is_a_bad_radio_and_prints_back() -> None:
    spec = parse_link_url("udpin:127.0.0.1:14550?loss=0.3&dup=0.05&reorder=0.05&delay_ms=50&seed=1")
    assert (spec.kind, spec.host, spec.port) == (LinkKind.UDPIN, "127.0.0.1", 14550)
    assert spec.impair == ImpairSpec(loss=0.3, dup=0.05, reorder=0.05, delay_ms=50, seed=1)
    assert parse_link_url(spec.url) == spec
    assert parse_link_url("udpout:9000?delay_ms=5").impair == ImpairSpec(delay_ms=5)
    assert parse_link_url("udpin:127.0.0.1:14550").impair is None
    with pytest.raises(ConfigError, match=r"--link 'udpin:1:2\?loss=2': loss=2\.0"):
        parse_link_url("udpin:1:2?loss=2")


@pytest.mark.parametrize(
    "url",
    [
        "udpin:127.0.0.1:0?loss=0.3&jitter=5",
        "udpin:127.0.0.1:0?loss=1.2",
        "udpout:127.0.0.1:9?seed=abc",
    ],
)
def test_serve_refuses_a_bad_radio_with_one_line_and_exit_2(url: str, capsys) -> None:
    assert bridge_main(["serve", ROOT_SCENARIO, "--link", url, "--duration", "0.1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("selos-bridge: error: --link ") and "\n" not in err


def _drain(sock: socket.socket) -> list[bytes]:
    got = []
    while True:
        try:
            got.append(sock.recv(2048))
        except BlockingIOError:
            return got


def test_an_impaired_udp_link_loses_and_copies_real_datagrams_both_ways() -> None:
    # GIVEN a udpout link behind a 30 % / 10 % radio with no delay (a frozen clock), and a
    # plain socket as its peer
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    peer.setblocking(False)
    url = f"udpout:127.0.0.1:{peer.getsockname()[1]}?loss=0.3&dup=0.1&seed=5"
    link = UdpLink(parse_link_url(url), clock=lambda: 100.0)
    try:
        # WHEN 300 frames go out and 300 come in (in small bursts: no socket buffer fills)
        received: list[bytes] = []
        delivered: list[bytes] = []
        for k in range(300):
            assert link.send(b"out%03d" % k)
            peer.sendto(b"in%03d" % k, link.local_address)
            if k % 20 == 19:
                received += _drain(peer)
                delivered += link.receive()
        deadline = time.monotonic() + 5.0  # loopback delivers at once; a loaded machine, soon
        while link.counters["rx_datagrams"] < 300 and time.monotonic() < deadline:
            delivered += link.receive()
        received += _drain(peer)
        # THEN what arrived on each side is exactly what the radio's counters say
        c = link.counters
        assert c["out_offered"] == 300 and c["in_offered"] == c["rx_datagrams"] == 300
        assert len(received) == 300 - c["out_dropped"] + c["out_duplicated"]
        assert len(delivered) == c["in_offered"] - c["in_dropped"] + c["in_duplicated"]
        assert 50 < c["out_dropped"] < 130 and 0 < c["out_duplicated"] < 60
        assert len(set(received)) == 300 - c["out_dropped"]
    finally:
        link.close()
        peer.close()
