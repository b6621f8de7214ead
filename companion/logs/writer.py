"""The MCAP log writer (`LogWriter`): every selos process's log goes through it.

Crash safety: messages are collected into chunks of at most `DEFAULT_CHUNK_SIZE_BYTES`
(256 KiB) and a chunk is also closed and flushed to the OS whenever the log time has moved
by `DEFAULT_FLUSH_INTERVAL_NS` (1 s) since the last flush. `close()` (also on leaving the
`with` block, so on KeyboardInterrupt from SIGINT) writes the summary and footer. A process
killed without unwinding (default SIGTERM action, SIGKILL) leaves the header and every
flushed chunk; `companion.logs.reader.read_log` reads such a file back with `complete=False`,
losing at most the last second of log time. A shell that wants SIGTERM to close the log
cleanly turns it into an exception (``signal.signal(SIGTERM, handler raising SystemExit)``).
Nothing is fsync'ed: a power cut may lose what the OS had not written yet.

Memory: the chunk in progress (at most `chunk_size_bytes` and a message) and, for the
summary written at `close()`, an index entry per chunk (about 0.5 KB: one a second of log
time, 1.9 MB an hour), held until the file is closed. A long service writes a series of
files instead (`companion.logs.rotation.RotatingLog`), so what it holds stays bounded.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from types import TracebackType
from typing import IO, Any, Final, Literal, Protocol

from mcap.writer import CompressionType, Writer

from companion import __version__
from companion.errors import LogError
from companion.logs.messages import encode_message
from companion.logs.schemas import (
    DEFAULT_CHUNK_SIZE_BYTES,
    DEFAULT_FLUSH_INTERVAL_NS,
    MAVLINK_DIRECTIONS,
    MAVLINK_ENCODING,
    MAVLINK_RAW_TOPIC,
    MESSAGE_ENCODING,
    METADATA_NAME,
    PREDEFINED_TOPICS,
    PROFILE,
    SCHEMA_ENCODING,
    JsonDict,
)

# --- writer -----------------------------------------------------------------------------------


class LogSink(Protocol):
    """What a process's log is to the code that writes it: one `LogWriter`, or the series of
    files of a `companion.logs.rotation.RotatingLog`."""

    @property
    def closed(self) -> bool: ...

    def register(self, topic: str, schema_name: str, json_schema: Mapping[str, Any]) -> None: ...

    def write(self, topic: str, log_time_ns: int, message: Mapping[str, Any]) -> None: ...

    def write_mavlink(
        self,
        log_time_ns: int,
        raw_bytes: bytes | bytearray | memoryview,
        direction: Literal["in", "out"],
        link: str,
    ) -> None: ...

    def close(self) -> None: ...


#: Largest MCAP log time (uint64 ns).
_UINT64_MAX: Final = 2**64 - 1


@dataclass(frozen=True, slots=True)
class _Topic:
    channel_id: int
    schema_name: str
    schema: JsonDict
    required: frozenset[str]
    #: Allowed field names and patterns; None when the schema allows additional properties.
    allowed: frozenset[str] | None
    patterns: tuple[re.Pattern[str], ...]

    def check(self, topic: str, message: Mapping[str, Any]) -> None:
        missing = self.required.difference(message)
        if missing:
            raise LogError(
                f"{topic}: message lacks required field(s) {', '.join(sorted(missing))} "
                f"of {self.schema_name}"
            )
        if self.allowed is not None:
            unknown = [
                key
                for key in message
                if key not in self.allowed and not any(p.search(key) for p in self.patterns)
            ]
            if unknown:
                raise LogError(
                    f"{topic}: unknown field(s) {', '.join(sorted(unknown))} for {self.schema_name}"
                )


class LogWriter:
    """Writes a selos MCAP log; a context manager, `close()` is idempotent. Not thread-safe:
    a process writing from several threads serialises the calls itself.

    `metadata` (str -> str, e.g. the command line and scenario) goes into a metadata record
    named `METADATA_NAME`. `chunk_size_bytes` and `flush_interval_ns` bound what a killed
    process loses (module docstring); `flush_interval_ns=None` flushes by size only.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        profile: str = PROFILE,
        metadata: Mapping[str, str] | None = None,
        chunk_size_bytes: int = DEFAULT_CHUNK_SIZE_BYTES,
        flush_interval_ns: int | None = DEFAULT_FLUSH_INTERVAL_NS,
    ) -> None:
        self._path = os.fspath(path)
        metadata = dict(metadata or {})
        for key, value in metadata.items():
            if not isinstance(key, str) or not isinstance(value, str):
                raise LogError(f"metadata must map str to str, got {key!r}: {value!r}")
        if chunk_size_bytes <= 0:
            raise LogError(f"chunk_size_bytes must be > 0, got {chunk_size_bytes}")
        if flush_interval_ns is not None and flush_interval_ns <= 0:
            raise LogError(f"flush_interval_ns must be None or > 0, got {flush_interval_ns}")
        try:
            self._file: IO[bytes] = open(self._path, "wb")  # noqa: SIM115  (closed in close())
        except OSError as exc:
            raise LogError(f"{self._path}: cannot create log: {exc.strerror or exc}") from None
        try:
            self._writer = Writer(
                self._file, chunk_size=chunk_size_bytes, compression=CompressionType.ZSTD
            )
            self._writer.start(profile=profile, library=f"selos {__version__} (mcap-python)")
            if metadata:
                self._writer.add_metadata(METADATA_NAME, metadata)
            self._file.flush()  # the header is on disk before the first message
            self._bytes_written = self._file.tell()
        except BaseException:
            self._file.close()
            raise
        self._flush_interval_ns = flush_interval_ns
        self._last_flush_ns: int | None = None
        self._topics: dict[str, _Topic] = {}
        self._mavlink_channels: dict[tuple[str, str], int] = {}
        self._sequence: dict[int, int] = {}
        self._closed = False

    @property
    def path(self) -> str:
        return self._path

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def bytes_written(self) -> int:
        """The file's size as of the last flush (the chunk in progress comes on top)."""
        return self._bytes_written

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    def _check_open(self) -> None:
        if self._closed:
            raise LogError(f"{self._path}: the log is closed")

    def register(self, topic: str, schema_name: str, json_schema: Mapping[str, Any]) -> None:
        """Declare a JSON topic with its JSON Schema (an object schema with `properties`).

        Registering a topic again with the same schema does nothing; with another, or a
        predefined topic with a schema other than its own, raises `LogError`.
        """
        self._check_open()
        if topic == MAVLINK_RAW_TOPIC:
            raise LogError(f"{topic} is written with write_mavlink(), not registered")
        schema = dict(json_schema)
        if schema.get("type") != "object" or not isinstance(schema.get("properties"), Mapping):
            raise LogError(f"{topic}: the JSON Schema must be an object schema with 'properties'")
        existing = self._topics.get(topic)
        if existing is not None:
            if (existing.schema_name, existing.schema) == (schema_name, schema):
                return
            raise LogError(f"{topic} is already registered with schema {existing.schema_name}")
        predefined = PREDEFINED_TOPICS.get(topic)
        if predefined is not None and predefined != (schema_name, schema):
            raise LogError(f"{topic} is predefined with schema {predefined[0]}")
        schema_id = self._writer.register_schema(
            name=schema_name,
            encoding=SCHEMA_ENCODING,
            data=json.dumps(schema, allow_nan=False).encode("utf-8"),
        )
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding=MESSAGE_ENCODING, schema_id=schema_id
        )
        closed = schema.get("additionalProperties") is False
        self._topics[topic] = _Topic(
            channel_id=channel_id,
            schema_name=schema_name,
            schema=schema,
            required=frozenset(schema.get("required", ())),
            allowed=frozenset(schema["properties"]) if closed else None,
            patterns=tuple(re.compile(p) for p in schema.get("patternProperties", {})),
        )

    def write(self, topic: str, log_time_ns: int, message: Mapping[str, Any]) -> None:
        """Write one JSON message; predefined topics are registered on first use.

        The message must have the schema's required fields (and no others if the schema is
        closed); NaN and infinities become null.
        """
        self._check_open()
        entry = self._topics.get(topic)
        if entry is None:
            if topic not in PREDEFINED_TOPICS:
                raise LogError(
                    f"topic {topic!r} is not registered: call register(topic, schema_name, "
                    "json_schema) first"
                )
            self.register(topic, *PREDEFINED_TOPICS[topic])
            entry = self._topics[topic]
        if not isinstance(message, Mapping):
            raise LogError(f"{topic}: a message must be a mapping, got {type(message).__name__}")
        entry.check(topic, message)
        self._add(entry.channel_id, log_time_ns, encode_message(topic, message))

    def write_mavlink(
        self,
        log_time_ns: int,
        raw_bytes: bytes | bytearray | memoryview,
        direction: Literal["in", "out"],
        link: str,
    ) -> None:
        """Write one whole MAVLink frame on `/mavlink/raw` (one channel per direction, link)."""
        self._check_open()
        if direction not in MAVLINK_DIRECTIONS:
            raise LogError(f"direction must be 'in' or 'out', got {direction!r}")
        if not isinstance(link, str) or not link:
            raise LogError(f"link must be a non-empty string, got {link!r}")
        data = bytes(raw_bytes)
        if not data:
            raise LogError("an empty MAVLink frame cannot be logged")
        channel_id = self._mavlink_channels.get((direction, link))
        if channel_id is None:
            channel_id = self._writer.register_channel(
                topic=MAVLINK_RAW_TOPIC,
                message_encoding=MAVLINK_ENCODING,
                schema_id=0,
                metadata={"direction": direction, "link": link},
            )
            self._mavlink_channels[(direction, link)] = channel_id
        self._add(channel_id, log_time_ns, data)

    def _add(self, channel_id: int, log_time_ns: int, data: bytes) -> None:
        if (
            not isinstance(log_time_ns, int)
            or isinstance(log_time_ns, bool)
            or not 0 <= log_time_ns <= _UINT64_MAX
        ):
            raise LogError(f"log_time_ns must be an integer in [0, 2**64), got {log_time_ns!r}")
        sequence = self._sequence.get(channel_id, 0) + 1
        self._sequence[channel_id] = sequence
        self._writer.add_message(
            channel_id=channel_id,
            log_time=log_time_ns,
            data=data,
            publish_time=log_time_ns,
            sequence=sequence & 0xFFFFFFFF,
        )
        if self._flush_interval_ns is None:
            return
        if self._last_flush_ns is None:
            self._last_flush_ns = log_time_ns
        elif abs(log_time_ns - self._last_flush_ns) >= self._flush_interval_ns:
            # abs(): a clock that jumps back (a second pass over the run, a reboot) flushes too
            self.flush()
            self._last_flush_ns = log_time_ns

    def flush(self) -> None:
        """Close the chunk in progress and hand everything written to the OS (no fsync)."""
        self._check_open()
        self._writer.flush()  # type: ignore[no-untyped-call]  # mcap leaves it unannotated
        self._bytes_written = self._file.tell()

    def close(self) -> None:
        """Write the summary and footer and close the file; later calls do nothing."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()  # type: ignore[no-untyped-call]  # mcap leaves it unannotated
        finally:
            self._file.close()


