"""The MCAP log reader: a selos log (whole, or cut short by a killed writer) read back.

`read_log` returns every JSON topic's messages in the order written and every raw MAVLink
frame with its direction and link; a file that ends before its footer is read up to its last
whole record (`LoggedRun.complete` is False). A file that ends before its header (empty:
its writer was killed as it created it) raises `HeaderlessLogError`, which `report` skips.
"""

from __future__ import annotations

import io
import json
import os
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import zstandard
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from companion.errors import HeaderlessLogError, LogError
from companion.logs.schemas import (
    MAVLINK_ENCODING,
    MESSAGE_ENCODING,
    METADATA_NAME,
    JsonDict,
)

# --- reader -----------------------------------------------------------------------------------

#: The 8 bytes that open and close every MCAP file.
MCAP_MAGIC: Final = b"\x89MCAP0\r\n"
#: What `HeaderlessLogError` says of a file.
ENDS_BEFORE_HEADER: Final = "it ends before its header"
#: Every MCAP record starts with its opcode (uint8) and body length (uint64, little-endian).
_RECORD_PREFIX: Final = struct.Struct("<BQ")


@dataclass(frozen=True, slots=True)
class MavlinkFrame:
    """One logged MAVLink frame, whole, with the direction and link of its channel."""

    log_time_ns: int
    direction: str
    link: str
    data: bytes


@dataclass(frozen=True, slots=True)
class LoggedRun:
    """A selos MCAP log read back.

    `messages` maps each JSON topic to its (log_time_ns, message) pairs in the order they
    were written; `schemas` maps it to its schema name. `complete` is False when the file
    ends before its footer (the writer was killed): everything up to the last flushed chunk
    is there.
    """

    path: str
    profile: str
    library: str
    metadata: Mapping[str, str]
    schemas: Mapping[str, str]
    messages: Mapping[str, list[tuple[int, JsonDict]]]
    mavlink: tuple[MavlinkFrame, ...]
    complete: bool

    @property
    def topics(self) -> tuple[str, ...]:
        """The JSON topics that have messages, sorted."""
        return tuple(sorted(self.messages))

    def topic(self, name: str) -> list[tuple[int, JsonDict]]:
        """The (log_time_ns, message) pairs of topic `name`; empty if it has none."""
        return self.messages.get(name, [])


def read_log(path: str | os.PathLike[str]) -> LoggedRun:
    """Read a selos MCAP log, complete or cut short.

    Reads the records in one linear pass rather than through the summary section: a killed
    writer leaves no summary, and `mcap`'s seeking reader then fails on the missing footer
    instead of falling back (and its linear fallback sorts, so it raises before yielding
    anything when the file ends mid-record). The pass stops at the last whole top-level
    record, so a file that simply ends early (mid-chunk, mid-summary, without its footer or
    closing magic) is returned with `complete=False`. A file that ends before its header
    (empty, or cut inside its magic or header) raises `HeaderlessLogError`; one that is not
    MCAP, or is inconsistent within its whole records (bad CRC, undecodable chunk or JSON,
    message on an unknown channel), `LogError`. The whole file is read into memory (the
    decoded messages are larger anyway).
    """
    source = os.fspath(path)
    try:
        data = Path(source).read_bytes()
    except OSError as exc:
        raise LogError(f"{source}: cannot read log: {exc.strerror or exc}") from None
    if not data.startswith(MCAP_MAGIC):
        if MCAP_MAGIC.startswith(data):  # empty, or cut inside the magic
            raise HeaderlessLogError(f"{source}: not an MCAP log: {ENDS_BEFORE_HEADER}")
        raise LogError(f"{source}: not an MCAP file (bad magic)")
    return _read_records(data, source)


def _whole_records_end(data: bytes) -> int:
    """Offset just past the last whole top-level record (at most up to the footer)."""
    position = len(MCAP_MAGIC)
    while position + _RECORD_PREFIX.size <= len(data):
        opcode, length = _RECORD_PREFIX.unpack_from(data, position)
        end = position + _RECORD_PREFIX.size + length
        if end > len(data):
            break  # the record the writer was writing when it stopped
        position = end
        if opcode == Opcode.FOOTER:
            break
    return position


def _read_records(data: bytes, source: str) -> LoggedRun:
    header: Header | None = None
    channels: dict[int, Channel] = {}
    schema_names: dict[int, str] = {}
    schemas: dict[str, str] = {}
    messages: dict[str, list[tuple[int, JsonDict]]] = {}
    mavlink: list[MavlinkFrame] = []
    metadata: dict[str, str] = {}
    footer = False
    end = _whole_records_end(data)
    stream = io.BytesIO(data[:end])
    records = StreamReader(stream, validate_crcs=True).records
    while not footer:
        try:
            record = next(records)
        except EndOfFile:
            if header is None:
                raise HeaderlessLogError(
                    f"{source}: not an MCAP log: {ENDS_BEFORE_HEADER}"
                ) from None
            if stream.tell() != end:  # a record's content overran its own length
                raise LogError(
                    f"{source}: corrupt MCAP log: a record overruns its length"
                ) from None
            break  # cut short (writer killed): keep the whole records
        # lz4 reports a corrupt frame as RuntimeError; the rest come as McapError / ValueError
        # (CRCValidationError, bad UTF-8) / struct.error / zstandard.ZstdError.
        except (McapError, ValueError, struct.error, zstandard.ZstdError, RuntimeError) as exc:
            raise LogError(f"{source}: corrupt MCAP log: {exc}") from None
        if isinstance(record, Header):
            header = record
        elif isinstance(record, Schema):
            schema_names[record.id] = record.name
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            _read_message(source, record, channels, schema_names, schemas, messages, mavlink)
        elif isinstance(record, Metadata):
            if record.name == METADATA_NAME:
                metadata.update(record.metadata)
        elif isinstance(record, Footer):
            footer = True  # stop before StreamReader checks the closing magic: we do
    if header is None:
        raise LogError(f"{source}: not an MCAP log: no header")
    complete = footer and data[end : end + len(MCAP_MAGIC)] == MCAP_MAGIC
    return LoggedRun(
        path=source,
        profile=header.profile,
        library=header.library,
        metadata=metadata,
        schemas=schemas,
        messages=messages,
        mavlink=tuple(mavlink),
        complete=complete,
    )


def _read_message(
    source: str,
    record: Message,
    channels: Mapping[int, Channel],
    schema_names: Mapping[int, str],
    schemas: dict[str, str],
    messages: dict[str, list[tuple[int, JsonDict]]],
    mavlink: list[MavlinkFrame],
) -> None:
    channel = channels.get(record.channel_id)
    if channel is None:
        raise LogError(
            f"{source}: corrupt MCAP log: message on unknown channel {record.channel_id}"
        )
    if channel.message_encoding == MAVLINK_ENCODING:
        mavlink.append(
            MavlinkFrame(
                log_time_ns=record.log_time,
                direction=channel.metadata.get("direction", ""),
                link=channel.metadata.get("link", ""),
                data=bytes(record.data),
            )
        )
        return
    if channel.message_encoding != MESSAGE_ENCODING:
        return  # not written by selos; nothing here decodes it
    try:
        message = json.loads(record.data)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise LogError(
            f"{source}: {channel.topic} at log time {record.log_time} ns: not valid JSON: {exc}"
        ) from None
    if not isinstance(message, dict):
        raise LogError(
            f"{source}: {channel.topic} at log time {record.log_time} ns: not a JSON object"
        )
    schemas.setdefault(channel.topic, schema_names.get(channel.schema_id, ""))
    messages.setdefault(channel.topic, []).append((record.log_time, message))


