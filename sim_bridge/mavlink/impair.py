"""A bad radio: seeded loss, duplication, hold-back and delay of datagrams. Pure.

`ImpairSpec` is what a link URL's query asks for (`udpin:HOST:PORT?loss=0.3&dup=0.05&
reorder=0.05&delay_ms=50&seed=1`, see `parse_impairment`); `Impairment` applies it to one
direction of a link: every datagram pushed in at `now_s` comes out of `pop_due` at its due
time, zero, one or two times. No clock and no socket here: the link (`link.UdpLink`)
and the test proxy (`udp_proxy`) pass the time in.

| parameter | range | meaning |
|---|---|---|
| loss | [0, 1) | probability that a datagram is dropped |
| dup | [0, 1] | probability that a datagram that got through is delivered twice |
| reorder | [0, 1] | probability that a copy is held back 20-80 ms more (uniform): reordered |
| delay_ms | [0, 10000] | delay of every datagram, ms |
| seed | 0 .. 2**32-1 | the random stream (each direction has its own, derived from it) |

Decisions are drawn from `random.Random` seeded with the seed and the direction's name, so
the same seed and the same datagrams give the same drops, copies and hold-backs.
"""

from __future__ import annotations

import heapq
import math
import random
from collections import Counter
from dataclasses import dataclass
from typing import Final

from companion.errors import ConfigError

#: Extra hold-back of a reordered datagram: uniform in this range (s).
HOLD_MIN_S: Final = 0.020
HOLD_MAX_S: Final = 0.080
MAX_DELAY_MS: Final = 10_000.0
#: Datagrams waiting in one direction at most; beyond it new ones are dropped (and
#: counted), so a flood cannot grow memory without bound.
MAX_QUEUED: Final = 10_000


@dataclass(frozen=True, slots=True)
class ImpairSpec:
    """See the module table. The defaults impair nothing."""

    loss: float = 0.0
    dup: float = 0.0
    reorder: float = 0.0
    delay_ms: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name, low, high, closed in (
            ("loss", 0.0, 1.0, False),
            ("dup", 0.0, 1.0, True),
            ("reorder", 0.0, 1.0, True),
            ("delay_ms", 0.0, MAX_DELAY_MS, True),
        ):
            value = getattr(self, name)
            inside = low <= value <= high if closed else low <= value < high
            if not (math.isfinite(value) and inside):
                bracket = "]" if closed else ")"
                raise ConfigError(
                    f"{name}={value!r}: expected a number in [{low:g}, {high:g}{bracket}"
                )
        if not 0 <= self.seed <= 0xFFFFFFFF:
            raise ConfigError(f"seed={self.seed!r}: expected an integer in 0..4294967295")

    @property
    def active(self) -> bool:
        return (self.loss, self.dup, self.reorder, self.delay_ms) != (0.0, 0.0, 0.0, 0.0)

    @property
    def query(self) -> str:
        """The URL query that gives this spec (without '?')."""
        return (
            f"loss={self.loss:g}&dup={self.dup:g}&reorder={self.reorder:g}"
            f"&delay_ms={self.delay_ms:g}&seed={self.seed}"
        )


_FLOAT_KEYS: Final = ("loss", "dup", "reorder", "delay_ms")


def parse_impairment(query: str) -> ImpairSpec:
    """`loss=0.3&dup=0.05&reorder=0.05&delay_ms=50&seed=1` (any subset, each at most once)
    -> `ImpairSpec`. ConfigError (one line, naming the parameter) otherwise."""
    values: dict[str, float | int] = {}
    for part in query.split("&"):
        key, sep, text = part.partition("=")
        if not sep or not key:
            raise ConfigError(f"{part!r}: expected NAME=VALUE")
        if key not in (*_FLOAT_KEYS, "seed"):
            raise ConfigError(
                f"unknown parameter {key!r} (expected loss, dup, reorder, delay_ms, seed)"
            )
        if key in values:
            raise ConfigError(f"{key} given twice")
        try:
            values[key] = int(text) if key == "seed" else float(text)
        except ValueError:
            kind = "an integer" if key == "seed" else "a number"
            raise ConfigError(f"{key}={text!r}: expected {kind}") from None
    return ImpairSpec(**values)  # type: ignore[arg-type]


class Impairment:
    """One direction of an impaired link (see the module docstring)."""

    def __init__(self, spec: ImpairSpec, stream: str, counters: Counter[str] | None = None):
        """`stream` names the direction (its random stream, and the prefix of its counters
        when they go to a shared `counters`)."""
        self.spec = spec
        self.counters: Counter[str] = Counter() if counters is None else counters
        self._prefix = "" if counters is None else f"{stream}_"
        self._rng = random.Random(f"{spec.seed}:{stream}")
        self._queue: list[tuple[float, int, bytes]] = []
        self._n = 0

    def push(self, data: bytes, now_s: float) -> None:
        """A datagram offered at `now_s`: dropped, or queued once or twice."""
        spec, rng = self.spec, self._rng
        self.counters[self._prefix + "offered"] += 1
        if rng.random() < spec.loss:
            self.counters[self._prefix + "dropped"] += 1
            return
        copies = 1
        if rng.random() < spec.dup:
            copies = 2
            self.counters[self._prefix + "duplicated"] += 1
        for _ in range(copies):
            delay_s = spec.delay_ms * 1e-3
            if rng.random() < spec.reorder:
                delay_s += rng.uniform(HOLD_MIN_S, HOLD_MAX_S)
                self.counters[self._prefix + "held"] += 1
            if len(self._queue) >= MAX_QUEUED:
                self.counters[self._prefix + "overflow"] += 1
                continue
            heapq.heappush(self._queue, (now_s + delay_s, self._n, data))
            self._n += 1

    def pop_due(self, now_s: float) -> list[bytes]:
        """The datagrams due by `now_s`, in due order (ties: in the order pushed)."""
        out: list[bytes] = []
        queue = self._queue
        while queue and queue[0][0] <= now_s:
            out.append(heapq.heappop(queue)[2])
        return out

    def next_due_s(self) -> float | None:
        """When the next queued datagram is due (None: nothing queued)."""
        return self._queue[0][0] if self._queue else None


#: MAVLink 2's start byte, and the messages whose payload opens with `time_boot_ms` (uint32):
#: ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT from the vehicle (its clock), and
#: SET_POSITION_TARGET_LOCAL_NED (the time of the sample a companion's setpoint answers);
#: MAVLink orders the fields by size, and these open with 4-byte ones.
_V2_MAGIC: Final = 0xFD
_V2_HEADER: Final = 10
_V2_SIGNATURE: Final = 13
_VEHICLE_CLOCK_MESSAGES: Final = frozenset({30, 32, 33})
MSG_ID_SET_POSITION_TARGET_LOCAL_NED: Final = 84


def frames(datagram: bytes) -> list[tuple[int, bytes]]:
    """The (message id, payload) of each whole MAVLink 2 frame in a datagram, in order;
    anything else (MAVLink 1, a cut frame) ends the scan."""
    out: list[tuple[int, bytes]] = []
    i = 0
    while i + _V2_HEADER <= len(datagram) and datagram[i] == _V2_MAGIC:
        length, incompat = datagram[i + 1], datagram[i + 2]
        end = i + _V2_HEADER + length + 2 + (_V2_SIGNATURE if incompat & 0x01 else 0)
        if end > len(datagram):
            break
        msgid = int.from_bytes(datagram[i + 7 : i + 10], "little")
        out.append((msgid, datagram[i + _V2_HEADER : i + _V2_HEADER + length]))
        i = end
    return out


def payload_time_boot_ms(payload: bytes) -> int:
    """The `time_boot_ms` a payload opens with. MAVLink 2 trims trailing zero bytes of a
    payload, so a short payload is read as if zero-padded."""
    return int.from_bytes(payload[:4].ljust(4, b"\0"), "little")


def time_boot_ms(datagram: bytes) -> int | None:
    """The vehicle's `time_boot_ms` in the datagram (its last ATTITUDE, LOCAL_POSITION_NED
    or GLOBAL_POSITION_INT), or None."""
    found = None
    for msgid, payload in frames(datagram):
        if msgid in _VEHICLE_CLOCK_MESSAGES:
            found = payload_time_boot_ms(payload)
    return found
