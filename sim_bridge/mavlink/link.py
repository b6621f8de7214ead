"""The bridge's links: UDP endpoints named like pymavlink's, and ArduPilot's routing.

| URL | meaning |
|---|---|
| `udpin:HOST:PORT` | bind HOST:PORT, send to whoever spoke last (pymavlink `udpin`; `udp:` too) |
| `udpout:HOST:PORT` | send to HOST:PORT from an ephemeral port, from the start |
| `udpin:PORT`, `udpout:PORT` | HOST = 127.0.0.1 |
| `URL?loss=0.3&dup=0.05&reorder=0.05&delay_ms=50&seed=1` | the link behind a bad radio |

A `udpout` link sends heartbeats from the start, which tells a `udpin` peer where we are.

A query makes the link a bad radio, both ways (`sim_bridge.mavlink.impair` has the parameters:
loss, dup, reorder, delay_ms, seed; any subset): each datagram received and each frame sent
is dropped, duplicated, held back and delayed by its own seeded stream ("in", "out"), so a
run is repeatable for a seed. What the radio did is counted in the link's counters
(`in_dropped`, `out_duplicated`, ...), which the bridge reports in `/bridge/stats`.

HOST must be an IPv4 address or `localhost`; the default everywhere is loopback. PORT 0
with `udpin` binds a free port (`UdpLink.local_address` tells which).

`Router` is ArduPilot's `MAVLink_routing` (the part a vehicle with several links needs): it
learns on which link each (sysid, compid) speaks; a message is handled locally when it is
broadcast or addressed to the vehicle, and forwarded, unchanged, to every other link where
its target (or, for broadcasts, anyone) has been seen. The router is pure; `UdpLink` is the
only code here that touches a socket.
"""

from __future__ import annotations

import enum
import errno
import ipaddress
import socket
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

from companion.errors import ConfigError
from sim_bridge.mavlink.impair import Impairment, ImpairSpec, parse_impairment

LOOPBACK: Final = "127.0.0.1"
#: Largest UDP payload read at once (MAVLink frames are <= 280 bytes; clients may batch).
MAX_DATAGRAM: Final = 65535
#: Socket receive buffer asked for (bytes); Linux grants up to net.core.rmem_max.
RECEIVE_BUFFER_BYTES: Final = 1 << 20


class LinkKind(enum.Enum):
    UDPIN = "udpin"
    UDPOUT = "udpout"


@dataclass(frozen=True, slots=True)
class LinkSpec:
    kind: LinkKind
    host: str
    port: int
    impair: ImpairSpec | None = None

    @property
    def url(self) -> str:
        base = f"{self.kind.value}:{self.host}:{self.port}"
        return base if self.impair is None else f"{base}?{self.impair.query}"


def parse_link_url(url: str) -> LinkSpec:
    """`udpin:HOST:PORT` / `udpout:HOST:PORT`, optionally `?` and a bad radio's parameters
    (see the module table). Raises ConfigError (one line)."""
    address, sep, query = url.partition("?")
    impair = None
    if sep:
        try:
            impair = parse_impairment(query)
        except ConfigError as exc:
            raise ConfigError(f"--link {url!r}: {exc}") from None
    spec = _parse_address(address)
    return spec if impair is None else LinkSpec(spec.kind, spec.host, spec.port, impair)


def _parse_address(url: str) -> LinkSpec:
    parts = url.split(":")
    scheme = parts[0].lower()
    kinds = {"udpin": LinkKind.UDPIN, "udp": LinkKind.UDPIN, "udpout": LinkKind.UDPOUT}
    if scheme not in kinds or len(parts) not in (2, 3):
        raise ConfigError(
            f"--link {url!r}: expected udpin:HOST:PORT or udpout:HOST:PORT "
            "(e.g. udpin:127.0.0.1:14550)"
        )
    kind = kinds[scheme]
    host = parts[1] if len(parts) == 3 else LOOPBACK
    port_text = parts[-1]
    if host == "localhost":
        host = LOOPBACK
    try:
        ipaddress.IPv4Address(host)
    except ValueError:
        raise ConfigError(f"--link {url!r}: host {host!r} is not an IPv4 address") from None
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise ConfigError(f"--link {url!r}: port {port_text!r} is not a number in 0..65535")
    port = int(port_text)
    if kind is LinkKind.UDPOUT and port == 0:
        raise ConfigError(f"--link {url!r}: udpout needs the peer's port, not 0")
    return LinkSpec(kind, host, port)


class UdpLink:
    """One non-blocking UDP endpoint. Send errors are counted, never raised.

    With `spec.impair` the socket sits behind a bad radio: datagrams read are delivered by
    `receive` when due, frames sent go out when due (on a later `send` or `receive`, which
    the caller runs at least every `next_due_s()`), timed by `clock`.
    """

    def __init__(self, spec: LinkSpec, clock: Callable[[], float] = time.monotonic) -> None:
        self.spec = spec
        self.counters: Counter[str] = Counter()
        self._clock = clock
        self._rx: Impairment | None = None
        self._tx: Impairment | None = None
        if spec.impair is not None:
            self._rx = Impairment(spec.impair, "in", self.counters)
            self._tx = Impairment(spec.impair, "out", self.counters)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setblocking(False)
            # Room for bursts (a client pipelining a mission, a fuzzer): the kernel caps it.
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
            if spec.kind is LinkKind.UDPIN:
                # No SO_REUSEADDR: on Linux it lets two UDP sockets share a port silently.
                self._sock.bind((spec.host, spec.port))
                self.peer: tuple[str, int] | None = None
            else:
                self._sock.bind(
                    (LOOPBACK if ipaddress.IPv4Address(spec.host).is_loopback else "0.0.0.0", 0)
                )
                self.peer = (spec.host, spec.port)
        except OSError as exc:
            self._sock.close()
            raise ConfigError(f"--link {spec.url}: cannot open: {exc.strerror or exc}") from None

    @property
    def name(self) -> str:
        return self.spec.url

    @property
    def local_address(self) -> tuple[str, int]:
        host, port = self._sock.getsockname()[:2]
        return str(host), int(port)

    def fileno(self) -> int:
        return self._sock.fileno()

    def receive(self, max_datagrams: int = 256) -> list[bytes]:
        """Datagrams waiting now (non-blocking). A udpin link answers the last sender."""
        out: list[bytes] = []
        for _ in range(max_datagrams):
            try:
                data, address = self._sock.recvfrom(MAX_DATAGRAM)
            except BlockingIOError:
                break
            except OSError as exc:
                # ECONNREFUSED after sending to a closed port (ICMP), and the like.
                self.counters[f"rx_error_{errno.errorcode.get(exc.errno or 0, 'other')}"] += 1
                continue
            self.counters["rx_datagrams"] += 1
            if self.spec.kind is LinkKind.UDPIN:
                self.peer = (str(address[0]), int(address[1]))
            out.append(data)
        if self._rx is None or self._tx is None:
            return out
        now = self._clock()
        for data in out:
            self._rx.push(data, now)
        self._flush(now)
        return self._rx.pop_due(now)

    def next_due_s(self) -> float | None:
        """When a held datagram (either way) is due, on `clock` (None: none held)."""
        due = [q.next_due_s() for q in (self._rx, self._tx) if q is not None]
        return min((t for t in due if t is not None), default=None)

    def _flush(self, now: float) -> None:
        assert self._tx is not None
        for frame in self._tx.pop_due(now):
            self._send_now(frame)

    def send(self, frame: bytes) -> bool:
        """Send one frame to the peer; False when there is none yet or the send failed
        (behind a bad radio: True once it is handed to the radio, lost or not)."""
        if self.peer is None:
            self.counters["tx_no_peer"] += 1
            return False
        if self._tx is None:
            return self._send_now(frame)
        now = self._clock()
        self._tx.push(frame, now)
        self._flush(now)
        return True

    def _send_now(self, frame: bytes) -> bool:
        peer = self.peer
        if peer is None:  # pragma: no cover (checked by send)
            return False
        try:
            self._sock.sendto(frame, peer)
        except OSError as exc:
            self.counters[f"tx_error_{errno.errorcode.get(exc.errno or 0, 'other')}"] += 1
            return False
        self.counters["tx_frames"] += 1
        return True

    def close(self) -> None:
        self._sock.close()


class Router:
    """Where a message goes: the vehicle itself, and which other links (pure)."""

    def __init__(self, own_sysid: int, own_compid: int) -> None:
        self.own = (own_sysid, own_compid)
        self._routes: dict[tuple[int, int], set[int]] = {}
        self._links_seen: set[int] = set()

    def learn(self, link: int, sysid: int, compid: int) -> None:
        """Remember that (sysid, compid) speaks on `link`."""
        if (sysid, compid) == self.own:
            return
        self._routes.setdefault((sysid, compid), set()).add(link)
        self._links_seen.add(link)

    def routes(self) -> dict[tuple[int, int], set[int]]:
        return {key: set(links) for key, links in self._routes.items()}

    def route(self, link: int, target_system: int, target_component: int) -> tuple[bool, list[int]]:
        """(handle locally?, links to forward to) for a message that arrived on `link`.

        target_* -1 means the message has no such field (broadcast), 0 is broadcast.
        """
        own_sys, own_comp = self.own
        broadcast_sys = target_system <= 0
        broadcast_comp = target_component <= 0
        local = (broadcast_sys or target_system == own_sys) and (
            broadcast_comp or target_component == own_comp
        )
        if target_system == own_sys and target_component == own_comp:
            return True, []
        forward: set[int] = set()
        for (sysid, compid), links in self._routes.items():
            if broadcast_sys or (
                target_system == sysid and (broadcast_comp or target_component == compid)
            ):
                forward |= links
        forward.discard(link)
        return local, sorted(forward)
