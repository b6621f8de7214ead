"""Logs that never fill the disk: a run's MCAP log as a series of files in one folder.

`RotatingLog` is a `LogSink` (what `LogWriter` is for one file) that writes into a folder:

- **Names**: `companion-YYYYMMDDTHHMMSSZ.mcap`, the UTC time the file was opened (`-1`,
  `-2`, ... when a file of that second exists: `timestamped_log_path`).
- **A file is closed** before the first message that finds it at `max_bytes` or more (its
  size as of its last flushed chunk; the chunk in progress, at most about a second of log,
  and the summary come on top), or whose log time is `max_span_ns` or more after the
  file's first. Log time 0 (before the vehicle's clock is known) starts no span.
- **A closed file** is a complete MCAP (summary and footer, `LogWriter.close`).
- **A new file** has every topic registered so far, the metadata with `part` (1, 2, ...
  within the run) and `previous` (the file before), then the latest message of each
  latched topic (`/run/info`, `/mission/path`) at the new file's first log time, so that
  each file is a report on its own.
- **Keep**: whenever a file opens, the folder's files named as above beyond the newest
  `keep` (the open one counts) are deleted, oldest first by the time in their names; no
  other file is touched.
- **A kill** (SIGKILL, power) leaves the closed files whole and the open one readable up
  to its last flushed chunk (`LogWriter`, `companion.logs.reader.read_log`). Killed
  between creating a new file and flushing its header, that last file is empty (cut in
  its header, after a power cut) and the one before it whole: the reader raises
  `HeaderlessLogError` for it, and `report` skips it with a one-line note.

Memory: what a `LogWriter` keeps for its summary grows with its file (about 0.5 KB per
chunk, one chunk per second of log time) and is released when the file closes, so a
rotated log holds at most one file's worth.

The log time is the caller's (the companion's vehicle clock); the names use the wall
clock (`wall_s`, injected), only to be read by people.
"""

from __future__ import annotations

import os
import re
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, Literal

from companion.errors import LogError
from companion.logs.schemas import DEFAULT_FLUSH_INTERVAL_NS, MISSION_PATH_TOPIC, RUN_INFO_TOPIC
from companion.logs.writer import LogWriter

#: Topics whose latest message every new file repeats (a file read alone needs them).
LATCHED_TOPICS: Final = (RUN_INFO_TOPIC, MISSION_PATH_TOPIC)
#: The files a `RotatingLog` writes and may delete: `companion-<UTC stamp>[-N].mcap`.
LOG_NAME: Final = re.compile(r"^companion-(\d{8}T\d{6}Z)(?:-(\d+))?\.mcap$")
BYTES_PER_MB: Final = 1_000_000
NS_PER_MINUTE: Final = 60 * 1_000_000_000


def timestamped_log_path(folder: Path, now_s: float | None = None) -> Path:
    """A new log file in `folder` named by the UTC time `now_s` (default: now)
    (`companion-20261215T153000Z.mcap`; `-1`, `-2`, ... when a file of that second exists),
    so a restarted service never overwrites the log of the run before."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(now_s))
    path = folder / f"companion-{stamp}.mcap"
    n = 0
    while path.exists():
        n += 1
        path = folder / f"companion-{stamp}-{n}.mcap"
    return path


def log_files(folder: Path) -> list[Path]:
    """The folder's log files (`LOG_NAME`), oldest first (by the time in the name, then N)."""
    found: list[tuple[str, int, Path]] = []
    try:
        entries = list(folder.iterdir())
    except OSError as exc:
        raise LogError(f"{folder}: cannot list the log folder: {exc.strerror or exc}") from None
    for path in entries:
        match = LOG_NAME.match(path.name)
        if match is not None and path.is_file():
            found.append((match.group(1), int(match.group(2) or 0), path))
    return [path for _, _, path in sorted(found)]


@dataclass(frozen=True, slots=True)
class Rotation:
    """When a file is closed and how many are kept (module docstring). `max_span_ns`
    None: by size only."""

    max_bytes: int
    max_span_ns: int | None
    keep: int

    def __post_init__(self) -> None:
        if self.max_bytes <= 0:
            raise LogError(f"max_bytes must be > 0, got {self.max_bytes}")
        if self.max_span_ns is not None and self.max_span_ns < DEFAULT_FLUSH_INTERVAL_NS:
            raise LogError(f"max_span_ns must be None or >= 1 s, got {self.max_span_ns}")
        if self.keep < 1:
            raise LogError(f"keep must be >= 1, got {self.keep}")


class RotatingLog:
    """A run's log as rotated files in `folder` (module docstring). `metadata` goes into
    every file (with `part` and `previous`); `warn` hears of a file that could not be
    deleted (the log goes on); `wall_s` names the files; `writer` makes each file's writer
    (tests give smaller chunks)."""

    def __init__(
        self,
        folder: str | os.PathLike[str],
        rotation: Rotation,
        *,
        metadata: Mapping[str, str] | None = None,
        warn: Callable[[str], None] = lambda text: None,
        wall_s: Callable[[], float] = time.time,
        writer: Callable[[Path, Mapping[str, str]], LogWriter] = (
            lambda path, metadata: LogWriter(path, metadata=metadata)
        ),
    ) -> None:
        self.folder = Path(folder)
        self.rotation = rotation
        self._metadata = dict(metadata or {})
        self._warn = warn
        self._wall_s = wall_s
        self._new_writer = writer
        self._topics: dict[str, tuple[str, Mapping[str, Any]]] = {}
        self._latched: dict[str, Mapping[str, Any]] = {}
        self._span_start_ns: int | None = None
        #: every file this log opened, in order (the last is open until `close`)
        self.paths: list[Path] = []
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise LogError(
                f"{self.folder}: cannot create the log folder: {exc.strerror or exc}"
            ) from None
        self._writer = self._open()

    # --- LogSink -----------------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        return self._writer.closed

    @property
    def path(self) -> str:
        """The file being written."""
        return self._writer.path

    def register(self, topic: str, schema_name: str, json_schema: Mapping[str, Any]) -> None:
        self._writer.register(topic, schema_name, json_schema)
        self._topics[topic] = (schema_name, json_schema)

    def write(self, topic: str, log_time_ns: int, message: Mapping[str, Any]) -> None:
        self._before(log_time_ns)
        self._writer.write(topic, log_time_ns, message)
        if topic in LATCHED_TOPICS:
            self._latched[topic] = message

    def write_mavlink(
        self,
        log_time_ns: int,
        raw_bytes: bytes | bytearray | memoryview,
        direction: Literal["in", "out"],
        link: str,
    ) -> None:
        self._before(log_time_ns)
        self._writer.write_mavlink(log_time_ns, raw_bytes, direction, link)

    def flush(self) -> None:
        self._writer.flush()

    def close(self) -> None:
        self._writer.close()

    def __enter__(self) -> RotatingLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- rotation ----------------------------------------------------------------------------

    def _before(self, log_time_ns: int) -> None:
        """Rotate first if the message at `log_time_ns` would overfill the file."""
        writer = self._writer
        if writer.closed:
            return  # the writer says so on the write
        start = self._span_start_ns
        span = self.rotation.max_span_ns
        if writer.bytes_written >= self.rotation.max_bytes or (
            span is not None and start is not None and log_time_ns - start >= span
        ):
            self._rotate(log_time_ns)
        elif start is None and log_time_ns > 0:
            self._span_start_ns = log_time_ns

    def _rotate(self, log_time_ns: int) -> None:
        previous = Path(self._writer.path).name
        self._writer.close()
        self._writer = self._open(previous=previous)
        for topic, (schema_name, schema) in self._topics.items():
            self._writer.register(topic, schema_name, schema)
        self._span_start_ns = log_time_ns if log_time_ns > 0 else None
        for topic, message in self._latched.items():
            self._writer.write(topic, log_time_ns, message)

    def _open(self, previous: str = "") -> LogWriter:
        path = timestamped_log_path(self.folder, self._wall_s())
        metadata = {**self._metadata, "part": str(len(self.paths) + 1), "previous": previous}
        writer = self._new_writer(path, metadata)
        self.paths.append(path)
        self._delete_oldest(keep=path)
        return writer

    def _delete_oldest(self, keep: Path) -> None:
        files = [p for p in log_files(self.folder) if p != keep]
        excess = len(files) + 1 - self.rotation.keep
        for old in files[: max(excess, 0)]:
            try:
                old.unlink()
            except FileNotFoundError:
                pass  # gone already (another process, an operator): nothing to free
            except OSError as exc:
                self._warn(f"{old}: cannot delete an old log: {exc.strerror or exc}")
