"""A loopback UDP proxy with a bad radio in the middle (`impair`), for tests and benchmarks.

    proxy = UdpProxy(("127.0.0.1", bridge_port), ImpairSpec(loss=0.3, dup=0.05, reorder=0.05))
    proxy.start()          # a thread; clients send to proxy.address
    ...
    proxy.stop()

Datagrams from a client (the last one heard) go to `upstream` and the upstream's answers back
to it, each direction through its own seeded `Impairment` ("up": client to upstream,
"down": upstream to client). The only code here that touches a socket is the thread loop.

An outage in the vehicle's time: `cut(from_s, to_s)` drops everything both ways while the
vehicle's clock (`time_boot_ms` of the upstream's ATTITUDE / LOCAL_POSITION_NED, read from
the datagrams the proxy keeps receiving) is in [from_s, to_s); `dropped` counts what was
dropped, `offered` keeps the client's setpoints (for tests: it grows with the run).
"""

from __future__ import annotations

import contextlib
import select
import socket
import threading
import time
from typing import Final

from sim_bridge.mavlink.impair import (
    MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
    Impairment,
    ImpairSpec,
    frames,
    payload_time_boot_ms,
    time_boot_ms,
)

_MAX_DATAGRAM: Final = 65535
#: Longest sleep of the loop: how late `stop()` is noticed.
_IDLE_S: Final = 0.05


class UdpProxy:
    def __init__(self, upstream: tuple[str, int], spec: ImpairSpec, host: str = "127.0.0.1"):
        self.upstream = upstream
        self.spec = spec
        self.up = Impairment(spec, "up")
        self.down = Impairment(spec, "down")
        self._client_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._client_sock.bind((host, 0))
        self._upstream_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._upstream_sock.bind((host, 0))
        for s in (self._client_sock, self._upstream_sock):
            s.setblocking(False)
        self._client: tuple[str, int] | None = None
        #: the vehicle's clock as last seen (s), the outage window, what it dropped
        self.vehicle_s = 0.0
        self._outage: tuple[float, float] | None = None
        self.dropped = 0
        #: (vehicle time s when it came, time_boot_ms s of the sample it answers) of every
        #: SET_POSITION_TARGET_LOCAL_NED the client sent
        self.offered: list[tuple[float, float]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="udp-proxy", daemon=True)

    @property
    def address(self) -> tuple[str, int]:
        """Where clients send (the proxy's client-side socket)."""
        host, port = self._client_sock.getsockname()[:2]
        return str(host), int(port)

    def cut(self, from_s: float, to_s: float) -> None:
        """Drop everything both ways while the vehicle's clock is in [from_s, to_s)."""
        self._outage = (from_s, to_s)

    def _silent(self) -> bool:
        window = self._outage
        return window is not None and window[0] <= self.vehicle_s < window[1]

    def start(self) -> UdpProxy:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self._client_sock.close()
        self._upstream_sock.close()

    def __enter__(self) -> UdpProxy:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _loop(self) -> None:
        socks = [self._client_sock, self._upstream_sock]
        while not self._stop.is_set():
            now = time.monotonic()
            due = (self.up.next_due_s(), self.down.next_due_s())
            timeout = min([_IDLE_S, *(t - now for t in due if t is not None)])
            ready, _, _ = select.select(socks, [], [], max(timeout, 0.0))
            now = time.monotonic()
            if self._client_sock in ready:
                for data, address in _drain(self._client_sock):
                    self._client = address
                    self.offered.extend(
                        (self.vehicle_s, payload_time_boot_ms(payload) / 1000.0)
                        for msgid, payload in frames(data)
                        if msgid == MSG_ID_SET_POSITION_TARGET_LOCAL_NED
                    )
                    if self._silent():
                        self.dropped += 1
                        continue
                    self.up.push(data, now)
            if self._upstream_sock in ready:
                for data, _ in _drain(self._upstream_sock):
                    boot_ms = time_boot_ms(data)
                    if boot_ms is not None:
                        self.vehicle_s = boot_ms / 1000.0
                    if self._silent():
                        self.dropped += 1
                        continue
                    self.down.push(data, now)
            for data in self.up.pop_due(now):
                _send(self._upstream_sock, data, self.upstream)
            if self._client is not None:
                for data in self.down.pop_due(now):
                    _send(self._client_sock, data, self._client)


def _drain(sock: socket.socket) -> list[tuple[bytes, tuple[str, int]]]:
    out: list[tuple[bytes, tuple[str, int]]] = []
    while True:
        try:
            data, address = sock.recvfrom(_MAX_DATAGRAM)
        except BlockingIOError:
            return out
        except OSError:  # ECONNREFUSED from an earlier send to a closed port
            continue
        out.append((data, (str(address[0]), int(address[1]))))


def _send(sock: socket.socket, data: bytes, address: tuple[str, int]) -> None:
    with contextlib.suppress(OSError):  # a peer that went away: lost, as on a radio
        sock.sendto(data, address)
