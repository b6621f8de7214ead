"""The companion's MAVLink connection and its watchdogs.

`Link` is the only place the companion opens a pymavlink connection (STYLE.md practice 9):
what it reads is decoded by `companion.mavlink.messages`, what it sends is built by
`companion.mavlink.encode` and `companion.mavlink.commands`.

Watchdogs (pure: time comes in as arguments): `TelemetryWatchdog` judges staleness in
vehicle time while samples flow and from the wall clock when they stop; `PeerWatch` notices
an autopilot that stopped heart-beating.
"""

from __future__ import annotations

import contextlib
import select
import socket
import time
from collections import deque
from collections.abc import Callable, Iterator
from typing import Any, Final

from pymavlink import mavutil

from companion.errors import ConfigError, LinkError
from companion.mavlink.encode import heartbeat_message
from companion.mavlink.messages import Heartbeat, decode_heartbeat
from companion.mavlink.signing import install_checker

#: MAVLink 2 start byte and the incompatibility flag of a signed frame.
_V2_MAGIC: Final = 0xFD
_IFLAG_SIGNED: Final = 0x01

# --- the link ---------------------------------------------------------------------------------

#: URL schemes the companion accepts (pymavlink connection strings, MAVLINK.md).
_NETWORK_SCHEMES: Final = ("udpin", "udpout", "udp", "tcp", "tcpin")
#: The schemes that bind a UDP port of their own (pymavlink's `udp:` is `udpin:`): port 0
#: asks the system for a free one.
_LISTENING_UDP_SCHEMES: Final = ("udpin", "udp")

RawSink = Callable[[bytes, str], None]
#: tcp: a lost connection is tried again this often (wall s), each try bounded by the
#: second (a SITL that restarts listens again within a second of starting).
TCP_RECONNECT_S: Final = 1.0
TCP_CONNECT_TIMEOUT_S: Final = 0.5


def check_url(url: str) -> str:
    """Validate a connection string: `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcp:HOST:PORT`,
    `tcpin:HOST:PORT`, or a serial device (`/dev/ttyACM0[,BAUD]`). ConfigError otherwise.
    `udpin:HOST:0` (and `udp:HOST:0`) binds a port the system chooses (`Link.url` names it)."""
    scheme, _, rest = url.partition(":")
    if scheme in _NETWORK_SCHEMES:
        host, _, port = rest.rpartition(":")
        good_host = bool(host) and all(c.isalnum() or c in ".-" for c in host)
        lowest = 0 if scheme in _LISTENING_UDP_SCHEMES else 1
        if not good_host or not port.isdigit() or not lowest <= int(port) < 65536:
            raise ConfigError(
                f"--connect: {url!r}: expected {scheme}:HOST:PORT with PORT in {lowest}..65535"
            )
        return url
    if url.startswith("/dev/") or url.upper().startswith("COM"):
        return url
    raise ConfigError(
        f"--connect: {url!r}: expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, "
        "tcpin:HOST:PORT or a serial device"
    )


class Link:
    """One MAVLink connection (pymavlink `mavutil`), non-blocking.

    `poll(timeout_s)` waits up to `timeout_s` for data and yields each decoded message with
    the `time.perf_counter()` of its receipt (taken before its datagram is read and parsed),
    as soon as it is parsed, so that a handler can answer a telemetry sample before the next
    datagram is read. `on_raw(frame, direction)`
    sees every whole frame, in ("in") and out ("out"). Frames that fail to parse are
    counted in `bad_frames`; with a `signing_key`, frames refused for their signature in
    `unsigned_frames` (no signature) and `bad_signature_frames` (another key, or a replayed
    timestamp; checked by `companion.mavlink.signing`, not pymavlink). None of them reaches the
    caller. `url` is the URL given, with the port the system chose for `udpin:HOST:0`.
    Over `tcp:` a connection the autopilot closes or resets (it restarted) sets `down`:
    `poll` yields nothing and connects again every `TCP_RECONNECT_S`, `send` drops what it
    is given, until the autopilot listens again.
    """

    def __init__(
        self,
        url: str,
        *,
        source_system: int,
        source_component: int,
        on_raw: RawSink | None = None,
        signing_key: bytes | None = None,
    ) -> None:
        self.url = check_url(url)
        try:
            conn = mavutil.mavlink_connection(
                url,
                source_system=source_system,
                source_component=source_component,
                dialect="ardupilotmega",
                autoreconnect=True,
            )
        except OSError as exc:
            raise LinkError(f"{url}: cannot open the link: {exc.strerror or exc}") from None
        except Exception as exc:  # pymavlink raises bare Exception/ValueError for bad strings
            raise ConfigError(f"--connect: {url!r}: {exc}") from None
        self._conn = conn
        if signing_key is not None:
            if len(signing_key) != 32:
                raise ConfigError("--signing-key: the key must be 32 bytes")
            conn.setup_signing(signing_key, sign_outgoing=True)
            # verify before recording a stream's timestamp (pymavlink records first, so a
            # forged frame from the future would lock the autopilot out: companion.mavlink.signing)
            install_checker(conn.mav, signing_key)
        self._on_raw = on_raw
        #: tcp: the connection is gone (the autopilot restarted); `poll` connects again
        self.down = False
        self._tcp_address: tuple[str, int] | None = None
        self._next_connect_s = 0.0
        if url.startswith("tcp:"):
            # pymavlink's own reconnect blocks (six tries a second apart, printing on
            # stdout) and then leaves a closed port behind; this link connects again itself
            host, _, number = url[4:].rpartition(":")
            self._tcp_address = (host, int(number))
            conn.autoreconnect = False
            conn.handle_eof = self._tcp_lost
            conn.handle_disconnect = self._tcp_lost
        self.signed = signing_key is not None
        self.bad_frames = 0
        self.unsigned_frames = 0
        self.bad_signature_frames = 0
        if on_raw is not None:
            conn.mav.set_send_callback(self._sent)
        fd = getattr(conn, "fd", None)
        port = getattr(conn, "port", None)
        if port is not None and hasattr(port, "fileno"):
            fd = port.fileno()
        self._fd: int | None = fd if isinstance(fd, int) and fd >= 0 else None
        scheme, _, rest = url.partition(":")
        address = self.local_address
        if scheme in _LISTENING_UDP_SCHEMES and address is not None:
            # `udpin:HOST:0`: the URL names the port the system chose
            self.url = f"{scheme}:{rest.rpartition(':')[0]}:{address[1]}"

    @property
    def local_address(self) -> tuple[str, int] | None:
        """The (host, port) this link's UDP socket is bound to (None: not a UDP link)."""
        port = getattr(self._conn, "port", None)
        if not isinstance(port, socket.socket) or port.type != socket.SOCK_DGRAM:
            return None
        host, number = port.getsockname()[:2]
        return str(host), int(number)

    def set_raw_sink(self, on_raw: RawSink | None) -> None:
        """Where whole frames go (both directions); None: nowhere."""
        self._on_raw = on_raw
        self._conn.mav.set_send_callback(self._sent)

    def _sent(self, msg: Any) -> None:
        if self._on_raw is not None:
            self._on_raw(bytes(msg.get_msgbuf()), "out")

    @property
    def source_system(self) -> int:
        return int(self._conn.mav.srcSystem)

    def set_source_system(self, system_id: int) -> None:
        """Adopt the vehicle's sysid once it is known (MAVLINK.md: same sysid as the vehicle)."""
        self._conn.mav.srcSystem = system_id

    def send(self, msg: Any) -> None:
        try:
            self._conn.mav.send(msg)
        except OSError as exc:  # pymavlink swallows most UDP errors; TCP/serial may raise
            raise LinkError(f"{self.url}: send failed: {exc.strerror or exc}") from None

    def _tcp_lost(self) -> None:
        """The TCP peer closed or reset the connection: drop it (`poll` connects again)."""
        port, self._conn.port = self._conn.port, None
        if port is not None:
            with contextlib.suppress(OSError):
                port.close()
        self._fd = None
        self.down = True

    def _tcp_connect(self, timeout_s: float) -> None:
        """One attempt to connect again, at most every `TCP_RECONNECT_S`; else a short nap
        (within `timeout_s`) so that a caller's loop does not spin."""
        now = time.monotonic()
        if now < self._next_connect_s or self._tcp_address is None:
            time.sleep(min(max(timeout_s, 0.0), 0.05))
            return
        self._next_connect_s = now + TCP_RECONNECT_S
        try:
            sock = socket.create_connection(self._tcp_address, timeout=TCP_CONNECT_TIMEOUT_S)
        except OSError:
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._conn.port = sock
        self._conn.fd = sock.fileno()
        self._fd = sock.fileno()
        self.down = False

    def poll(self, timeout_s: float) -> Iterator[tuple[Any, float]]:
        """Messages received within `timeout_s` (see the class docstring)."""
        if self.down:
            self._tcp_connect(timeout_s)
            if self.down:
                return
        if self._fd is not None:
            try:
                ready, _, _ = select.select([self._fd], [], [], max(timeout_s, 0.0))
            except (OSError, ValueError) as exc:
                raise LinkError(f"{self.url}: link closed: {exc}") from None
            if not ready:
                return
        elif timeout_s > 0.0:
            time.sleep(min(timeout_s, 0.005))
        while True:
            t_rx = time.perf_counter()  # before the datagram is read and parsed
            try:
                msg = self._conn.recv_msg()
            except OSError as exc:
                if self.down:  # a reset TCP connection (`_tcp_lost`): connected again later
                    return
                raise LinkError(f"{self.url}: receive failed: {exc.strerror or exc}") from None
            if msg is None:
                return
            if msg.get_type() == "BAD_DATA":
                self._count_bad(msg)
                continue
            yield msg, t_rx
            if self._on_raw is not None:  # after the handler: off the receipt-to-send path
                self._on_raw(bytes(msg.get_msgbuf()), "in")

    def _count_bad(self, msg: Any) -> None:
        """A BAD_DATA from pymavlink: a signature refused (its reason says so), or junk."""
        if "signature" not in str(getattr(msg, "reason", "")):
            self.bad_frames += 1
            return
        data = bytes(getattr(msg, "data", b""))
        if len(data) > 2 and data[0] == _V2_MAGIC and data[2] & _IFLAG_SIGNED:
            self.bad_signature_frames += 1
        else:
            self.unsigned_frames += 1

    @property
    def refused_frames(self) -> int:
        """Frames refused for their signature (none without a signing key)."""
        return self.unsigned_frames + self.bad_signature_frames

    def close(self) -> None:
        if self.down:
            return  # a lost TCP connection is closed already
        with contextlib.suppress(OSError):  # closing a socket that is already gone
            self._conn.close()


def wait_for_autopilot(
    link: Link,
    *,
    timeout_s: float,
    system_id: int | None = None,
    heartbeat: Callable[[], Any] = lambda: heartbeat_message(active=False),
    clock: Callable[[], float] = time.monotonic,
) -> Heartbeat:
    """Heartbeat at 1 Hz (a udpin peer learns our address from it) until an autopilot's
    HEARTBEAT arrives; LinkError after `timeout_s`."""
    deadline = clock() + timeout_s
    next_beat = 0.0
    while True:
        now = clock()
        if now >= next_beat:
            link.send(heartbeat())
            next_beat = now + 1.0
        for msg, _ in link.poll(max(min(0.1, deadline - now), 0.0)):
            if msg.get_type() != "HEARTBEAT":
                continue
            beat = decode_heartbeat(msg)
            if beat.is_autopilot and system_id in (None, beat.system_id):
                return beat
        if clock() >= deadline:
            raise LinkError(
                f"no autopilot heartbeat on {link.url} within {timeout_s:g} s "
                "(is the autopilot running, and is the URL right?)"
            )


# --- watchdogs (pure: times are arguments) ----------------------------------------------------


class TelemetryWatchdog:
    """Staleness of the navigation samples (MAVLINK.md: stream setpoints well inside the
    autopilot's 3 s timeout; stop when telemetry lapses).

    While samples flow, time is the vehicle's: `sample()` reports a vehicle-time gap longer
    than `stale_after_s` between two samples. When they stop, only the wall clock moves:
    `fresh(wall_s)` converts the wall time since the last sample into vehicle time with the
    observed rate of the vehicle clock (`speedup`, e.g. 20 for a bridge at --speedup 20),
    and calls the data stale beyond `stale_after_s`, but never before `min_wall_gap_s` of
    wall time. A simulator that stalls for a moment stalls its vehicle clock too, so a short
    wall-time silence at a high speed-up is no vehicle-time gap; 0.3 s of wall silence is
    more than such stalls (up to ~0.1 s seen on a loaded machine). Staleness only decides
    what is reported: setpoints go out one per sample, so none are sent without telemetry.
    """

    def __init__(self, stale_after_s: float, *, min_wall_gap_s: float = 0.3, window: int = 40):
        self.stale_after_s = stale_after_s
        self.min_wall_gap_s = min_wall_gap_s
        self._history: deque[tuple[float, float]] = deque(maxlen=window)

    def reset(self) -> None:
        """Forget the history (after an autopilot restart the vehicle clock starts again)."""
        self._history.clear()

    def sample(self, t_vehicle_s: float, wall_s: float) -> float | None:
        """Record a sample; return the vehicle-time gap since the previous one if stale."""
        gap = None
        if self._history:
            dt = t_vehicle_s - self._history[-1][0]
            if dt > self.stale_after_s:
                gap = dt
                self._history.clear()  # the rate estimate spans no pause
        self._history.append((t_vehicle_s, wall_s))
        return gap

    @property
    def speedup(self) -> float:
        """Vehicle seconds per wall second over the recent samples (1 until measurable)."""
        if len(self._history) < 2:
            return 1.0
        (tv0, tw0), (tv1, tw1) = self._history[0], self._history[-1]
        if tw1 - tw0 < 0.02 or tv1 <= tv0:
            return 1.0
        return min(max((tv1 - tv0) / (tw1 - tw0), 0.01), 1000.0)

    def fresh(self, wall_s: float) -> bool:
        if not self._history:
            return False
        wall_age = wall_s - self._history[-1][1]
        if wall_age <= self.min_wall_gap_s:
            return True
        return wall_age * self.speedup <= self.stale_after_s

    def last_wall_s(self) -> float | None:
        return self._history[-1][1] if self._history else None


class PeerWatch:
    """Whether a peer's heartbeats still arrive (wall clock: heartbeats are 1 Hz of it)."""

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self._last_wall_s: float | None = None

    def beat(self, wall_s: float) -> None:
        self._last_wall_s = wall_s

    def alive(self, wall_s: float) -> bool:
        return self._last_wall_s is not None and wall_s - self._last_wall_s <= self.timeout_s


