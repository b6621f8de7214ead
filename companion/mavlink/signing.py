"""MAVLink 2 signing on receive: the signature first, then the replay rule (docs/MAVLINK.md).

`SignatureChecker.accept(frame)` says whether a whole MAVLink 2 frame is correctly signed with
the key and newer than anything seen on its stream (link id, sysid, compid), and records the
stream's timestamp only once the signature has been verified. pymavlink's own receive check
records the timestamp first, so one forged frame carrying a timestamp ahead of the genuine
sender's would make every genuine frame look like a replay until the sender's clock caught
up: the bridge decodes with this checker, and the companion's link installs it in place of
pymavlink's (`install_checker`). Pure: bytes and integers in, a reason out.
"""

from __future__ import annotations

import hashlib
import hmac
from typing import Any, Final

_V2_MAGIC: Final = 0xFD
_V2_HEADER_LEN: Final = 10
_SIGNATURE_LEN: Final = 13
_IFLAG_SIGNED: Final = 0x01

#: Accept a new signed stream whose timestamp is at most this far behind ours (1 minute in
#: 10 us units, the MAVLink signing spec).
SIGNING_NEW_STREAM_WINDOW: Final = 6_000_000


class SignatureChecker:
    """MAVLink 2 signing on receive: the signature and the replay rule of the spec.

    `timestamp` is the receiver's signing clock (10 us units since 2015-01-01); it only moves
    forward, to the newest verified timestamp.
    """

    def __init__(self, key: bytes, timestamp: int) -> None:
        if len(key) != 32:
            raise ValueError("a MAVLink signing key is 32 bytes")
        self._key = key
        self.timestamp = timestamp
        self._streams: dict[tuple[int, int, int], int] = {}

    def accept(self, frame: bytes) -> str | None:
        """None if `frame` is correctly signed and new, else the reason: "unsigned",
        "bad_signature" or "replayed"."""
        if len(frame) < _V2_HEADER_LEN + _SIGNATURE_LEN or frame[0] != _V2_MAGIC:
            return "unsigned"
        if not frame[2] & _IFLAG_SIGNED:
            return "unsigned"
        signature = frame[-_SIGNATURE_LEN:]
        link_id = signature[0]
        stamp = int.from_bytes(signature[1:7], "little")
        digest = hashlib.sha256(self._key + frame[:-6]).digest()[:6]
        if not hmac.compare_digest(digest, signature[7:]):
            return "bad_signature"
        stream = (link_id, frame[5], frame[6])
        last = self._streams.get(stream)
        if last is not None and stamp <= last:
            return "replayed"
        if last is None and stamp + SIGNING_NEW_STREAM_WINDOW < self.timestamp:
            return "replayed"
        self._streams[stream] = stamp
        self.timestamp = max(self.timestamp, stamp)
        return None


def install_checker(mav: Any, key: bytes) -> SignatureChecker:
    """Make a pymavlink `MAVLink` object (signing already set up with `key`) verify received
    frames with a `SignatureChecker` instead of its own check (module docstring). The
    checker's clock follows the object's signing clock both ways, so outgoing timestamps stay
    ahead of everything accepted, as pymavlink's check would keep them."""
    checker = SignatureChecker(key, int(mav.signing.timestamp))

    def check_signature(msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        checker.timestamp = max(checker.timestamp, int(mav.signing.timestamp))
        ok = checker.accept(bytes(msgbuf)) is None
        mav.signing.timestamp = max(int(mav.signing.timestamp), checker.timestamp)
        return ok

    mav.check_signature = check_signature
    return checker
