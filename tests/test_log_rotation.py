"""companion.logs.rotation: a run's log as files that never fill the disk.

Size rotation with the real companion against the bridge's in-process vehicle (each closed
file is a complete MCAP that `report` measures); time rotation on the log's own clock,
driven by the test (no sleeping); the keep count in a folder with other files in it; a
real child process killed with SIGKILL while it writes; and the file such a kill leaves
when it lands between a new file's creation and its header (made here byte for byte, not
left to the kill's timing), which `report` skips with a note.
"""

from __future__ import annotations

import itertools
import json
import os
import select
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from mcap.reader import make_reader

from companion.cli import _log_config, build_parser
from companion.cli import main as companion_main
from companion.errors import HeaderlessLogError, LogError
from companion.logs.reader import MCAP_MAGIC, LoggedRun, read_log
from companion.logs.report import make_report
from companion.logs.rotation import RotatingLog, Rotation, log_files, timestamped_log_path
from companion.missions.files import read_mission
from companion.run.runner import Runner
from companion.settings import CompanionConfig, LogConfig, load_companion_config
from sim_bridge.mavlink.ardusub import VehicleCore
from sim_bridge.mavlink.ardusub_state import VehicleOptions
from sim_bridge.mavlink.loopback import LoopbackLink
from sim_bridge.sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
S = 1_000_000_000  # ns per s
STEP_S = 0.05
#: A wall-time bound on every wait of the child-process test (s): generous for a loaded
#: machine, only there so that a hang fails instead of blocking the suite.
CHILD_DEADLINE_S = 60.0

TOPIC_SCHEMA = {"type": "object", "properties": {"n": {"type": "integer"}}, "required": ["n"]}


class Counter:
    """A wall clock for the file names that moves a second per reading (distinct names),
    from 2026-05-28 on (after the "earlier starts" of the keep test)."""

    def __init__(self, start_s: float = 1_780_000_000.0) -> None:
        self.t = start_s

    def __call__(self) -> float:
        self.t += 1.0
        return self.t


def run_companion(log: RotatingLog, *, until_complete_s: float) -> Runner:
    """The companion on the paper mission against the bridge's in-process vehicle, each
    step 50 ms of vehicle time and of the companion's wall clock, logging into `log`."""
    scenario = load_scenario(ROOT / "missions" / "paper.yaml")
    wall = {"t": 100.0}
    link = LoopbackLink(VehicleCore(scenario, VehicleOptions()), wall=lambda: wall["t"])
    link.gcs_upload(read_mission(ROOT / "missions" / "paper.waypoints"))
    runner = Runner(CompanionConfig(), link, auto_engage=True, log=log, clock=lambda: wall["t"])
    runner.runlog.info(runner.config, max_speed_m_s=1.0)  # type: ignore[union-attr]
    for _ in range(round(until_complete_s / STEP_S)):
        link.advance(STEP_S)
        wall["t"] += STEP_S
        runner.step(0.0)
        if runner.follower.phase.value == "complete":
            break
    return runner


def chunk_starts(path: Path) -> list[int]:
    """The file offsets of a complete file's chunks, from its summary."""
    with path.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    return sorted(ci.chunk_start_offset for ci in summary.chunk_indexes)


def test_size_rotation_closes_complete_files_that_report_reads_on_their_own(
    tmp_path: Path,
) -> None:
    # GIVEN a log closed at 150 kB per file (the paper mission writes about 600 kB)
    max_bytes = 150_000
    log = RotatingLog(
        tmp_path, Rotation(max_bytes=max_bytes, max_span_ns=None, keep=100), wall_s=Counter()
    )
    runner = run_companion(log, until_complete_s=120.0)
    assert runner.follower.phase.value == "complete"
    log.close()
    files = log_files(tmp_path)
    assert files == log.paths and len(files) >= 3
    runs = [read_log(p) for p in files]
    for path, run in zip(files[:-1], runs[:-1]):
        # THEN every file but the last was closed for its size: whole, and its last chunk
        # began below the limit while it ended at or over it
        assert run.complete
        starts = chunk_starts(path)
        assert starts[-1] < max_bytes
        assert path.stat().st_size >= max_bytes
        # and each is a report on its own: the run's info and the path at its start
        assert {"/run/info", "/mission/path"} <= set(run.topics)
        report = make_report([path], tmp_path / f"report-{path.stem}", figures=False)
        assert report.problem is None and report.metrics is not None
        assert report.metrics["law"] == "selos_continuous"
    assert runs[-1].complete and read_log(files[-1]).topic("/companion/stats") == []
    # AND nothing is lost or repeated at a rotation: the samples run on from file to file,
    # the first of each file one sample period after the last of the file before
    times = [[m["t_s"] for _, m in run.topic("/vehicle/nav")] for run in runs]
    flat = [t for file_times in times for t in file_times]
    assert flat == sorted(set(flat))
    for before, after in itertools.pairwise(times):
        assert after[0] - before[-1] == pytest.approx(STEP_S, abs=1e-6)
    # AND each file says which part of the run it is and which file came before
    parts = [(run.metadata["part"], run.metadata["previous"]) for run in runs]
    assert parts == [(str(i + 1), "" if i == 0 else files[i - 1].name) for i in range(len(runs))]


def write_every(log: RotatingLog, times_s: Iterator[float]) -> None:
    for i, t_s in enumerate(times_s):
        log.write("/t", round(t_s * S), {"n": i})


def test_time_rotation_is_on_the_log_clock_and_log_time_zero_starts_no_span(
    tmp_path: Path,
) -> None:
    # GIVEN files of at most 60 s of log time, and a run whose clock is 0 at first (the
    # companion's before the autopilot's clock is known) and then an autopilot's that
    # booted an hour ago
    log = RotatingLog(
        tmp_path, Rotation(max_bytes=10**9, max_span_ns=60 * S, keep=100), wall_s=Counter()
    )
    log.register("/t", "T", TOPIC_SCHEMA)
    log.write("/run/info", 0, {"scenario": "test"})
    write_every(log, iter([0.0] * 5 + [3600.0 + 0.5 * i for i in range(400)]))  # 200 s
    log.close()
    runs = [read_log(p) for p in log.paths]
    # THEN the first file spans 3600 .. 3660 s (the zeros start nothing), then one file per
    # minute of log time, each beginning with the message that found the old one full
    spans = [(run.topic("/t")[0][0] / S, run.topic("/t")[-1][0] / S) for run in runs]
    assert spans == [(0.0, 3659.5), (3660.0, 3719.5), (3720.0, 3779.5), (3780.0, 3799.5)]
    assert all(run.complete for run in runs)
    # AND every file has the run's info, repeated at the file's first log time
    assert [run.topic("/run/info")[0][0] / S for run in runs] == [0.0, 3660.0, 3720.0, 3780.0]
    # AND the messages are all there, in order, across the files
    assert [m["n"] for run in runs for _, m in run.topic("/t")] == list(range(405))


def test_the_oldest_files_are_deleted_first_and_no_other_file_is_touched(
    tmp_path: Path,
) -> None:
    # GIVEN a folder with the logs of earlier starts (named by their UTC start times, one
    # of them a second file of its second) and files that are not logs
    old = [
        "companion-20260101T000000Z.mcap",
        "companion-20260101T000000Z-1.mcap",
        "companion-20260102T000000Z.mcap",
    ]
    for name in old:
        (tmp_path / name).write_bytes(b"old")
    others = ["notes.txt", "companion-bad.mcap", "bridge.mcap"]
    for name in others:
        (tmp_path / name).write_bytes(b"other")
    # WHEN a run keeps 3 files and rotates every 10 s of log time for 45 s
    log = RotatingLog(
        tmp_path, Rotation(max_bytes=10**9, max_span_ns=10 * S, keep=3), wall_s=Counter()
    )
    assert {p.name for p in log_files(tmp_path)} == {old[1], old[2], log.paths[0].name}
    log.register("/t", "T", TOPIC_SCHEMA)
    write_every(log, iter([1.0 + i for i in range(45)]))
    log.close()
    # THEN only its newest 3 files are left of the logs, and every other file is there
    assert len(log.paths) == 5
    assert log_files(tmp_path) == log.paths[-3:]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [*others, *(p.name for p in log.paths[-3:])]
    )


def test_an_old_log_that_cannot_be_deleted_is_reported_and_the_log_goes_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A fake unlink: the tests run as root, whom a read-only folder does not stop.
    stuck = tmp_path / "companion-20260101T000000Z.mcap"
    stuck.write_bytes(b"old")
    real_unlink = Path.unlink

    def unlink(self: Path, missing_ok: bool = False) -> None:
        if self == stuck:
            raise PermissionError(13, "Permission denied")
        real_unlink(self, missing_ok)

    monkeypatch.setattr(Path, "unlink", unlink)
    said: list[str] = []
    log = RotatingLog(
        tmp_path, Rotation(max_bytes=10**9, max_span_ns=None, keep=1), warn=said.append
    )
    log.register("/t", "T", TOPIC_SCHEMA)
    log.write("/t", S, {"n": 0})
    log.close()
    assert said == [f"{stuck}: cannot delete an old log: Permission denied"]
    assert read_log(log.paths[0]).topic("/t") == [(S, {"n": 0})]


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"max_bytes": 0, "max_span_ns": None, "keep": 1}, "max_bytes must be > 0"),
        ({"max_bytes": 1, "max_span_ns": 10, "keep": 1}, "max_span_ns must be None or >= 1 s"),
        ({"max_bytes": 1, "max_span_ns": None, "keep": 0}, "keep must be >= 1"),
    ],
)
def test_rotation_rejects_bad_limits(kwargs: dict[str, int | None], error: str) -> None:
    with pytest.raises(LogError, match=error):
        Rotation(**kwargs)  # type: ignore[arg-type]


# --- SIGKILL in the middle of a write ---------------------------------------------------------

CHILD = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    from companion.logs.rotation import Rotation, RotatingLog
    from companion.logs.writer import LogWriter

    S = 1_000_000_000
    schema = {"type": "object", "properties": {"n": {"type": "integer"}}, "required": ["n"]}
    # small chunks, flushed every 0.1 s of log time: files of 20 kB fill in a few hundred ms
    log = RotatingLog(
        sys.argv[1],
        Rotation(max_bytes=20_000, max_span_ns=None, keep=1000),
        writer=lambda path, meta: LogWriter(
            path, metadata=meta, chunk_size_bytes=4096, flush_interval_ns=S // 10
        ),
    )
    log.register("/t", "T", schema)
    files, n = 0, 0
    while True:  # until killed
        log.write("/t", n * S // 100, {"n": n})
        n += 1
        if len(log.paths) != files:
            files = len(log.paths)
            print(files, flush=True)
    """
)


def read_line(pipe: object, deadline: float) -> str:
    """The child's next stdout line; fails the test at the deadline instead of hanging."""
    fd = pipe.fileno()  # type: ignore[attr-defined]
    remaining = deadline - time.monotonic()
    ready, _, _ = select.select([fd], [], [], max(remaining, 0.0))
    if not ready:
        pytest.fail(f"the child said nothing within {CHILD_DEADLINE_S:g} s")
    return pipe.readline()  # type: ignore[attr-defined,no-any-return]


def test_sigkill_leaves_the_closed_files_whole_and_the_open_one_readable(
    tmp_path: Path,
) -> None:
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    env = {**os.environ, "PYTHONPATH": path}
    deadline = time.monotonic() + CHILD_DEADLINE_S
    with subprocess.Popen(
        [sys.executable, "-c", CHILD, str(tmp_path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        text=True,
    ) as child:
        assert child.stdout is not None
        try:
            while int(read_line(child.stdout, deadline) or 0) < 4:  # the 4th file is open
                pass
            # ... and has a chunk on disk (the child goes on writing and may open more)
            while not read_log(log_files(tmp_path)[3]).topic("/t"):
                if time.monotonic() > deadline:
                    pytest.fail(f"no chunk in the 4th file within {CHILD_DEADLINE_S:g} s")
                time.sleep(0.01)
        finally:
            child.send_signal(signal.SIGKILL)  # mid-write: the loop never stops writing
            child.wait(timeout=CHILD_DEADLINE_S)
            assert child.stderr is not None
            errors = child.stderr.read()
    assert child.returncode == -signal.SIGKILL, errors
    files = log_files(tmp_path)
    assert len(files) >= 4
    runs = [read_or_headerless(p) for p in files]
    read = [run for run in runs if run is not None]
    # THEN every file closed before the kill is whole, the open one cut short but readable
    # (with its flushed chunks: the 4th had one before the kill, whether or not the child
    # opened a 5th in between) ...
    if runs[-1] is not None:
        assert [run.complete for run in read] == [True] * (len(runs) - 1) + [False]
    else:
        # ... or, killed between creating a 5th or later file and flushing its header, that
        # file holds nothing and the one before it was closed whole (the next test)
        assert len(read) == len(runs) - 1 >= 4
        assert [run.complete for run in read] == [True] * len(read)
    assert all(run.topic("/t") for run in read[:4])
    # AND the messages run on without a gap to the open file's last flushed chunk
    numbers = [m["n"] for run in read for _, m in run.topic("/t")]
    assert numbers == list(range(len(numbers)))


def read_or_headerless(path: Path) -> LoggedRun | None:
    """The log, or None for a file that ends before its header."""
    try:
        return read_log(path)
    except HeaderlessLogError:
        return None


def test_a_file_killed_before_its_header_is_skipped_by_report_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # GIVEN a rotated companion log of complete files (the paper mission, 300 kB a file)
    folder = tmp_path / "logs"
    wall = Counter()
    log = RotatingLog(folder, Rotation(max_bytes=300_000, max_span_ns=None, keep=100), wall_s=wall)
    assert run_companion(log, until_complete_s=120.0).follower.phase.value == "complete"
    log.close()
    whole = log_files(folder)
    assert len(whole) >= 2 and all(read_log(p).complete for p in whole)
    # AND after them the two files a writer stopped before its header leaves: empty (a
    # SIGKILL between creating the file and the header's one write) and cut inside the
    # header record (a power cut: the magic, the header's opcode and length, 5 of its bytes)
    empty = timestamped_log_path(folder, wall())
    empty.write_bytes(b"")
    cut = timestamped_log_path(folder, wall())
    cut.write_bytes(whole[0].read_bytes()[: len(MCAP_MAGIC) + 1 + 8 + 5])
    files = log_files(folder)
    assert files == [*whole, empty, cut]
    # THEN the reader says what they are, a LogError of its own kind
    for path in (empty, cut):
        with pytest.raises(HeaderlessLogError, match=rf"{path.name}: .*ends before its header"):
            read_log(path)
    # AND report measures the complete files as it does without them, and says in one line
    # each which it skipped
    alone = make_report(whole, tmp_path / "alone", figures=False)
    report = make_report(files, tmp_path / "all", figures=False)
    assert alone.metrics is not None and alone.skipped == ()
    assert report.metrics == alone.metrics and report.problem is None
    notes = [f"skipped {p}: it ends before its header (its writer stopped as it created it)"
             for p in (empty, cut)]  # fmt: skip
    assert list(report.skipped) == notes
    # AND so does the command line: the metrics, exit 0, the notes on stderr, no traceback
    args = ["report", *map(str, files), "--out", str(tmp_path / "cli"), "--json", "--no-figures"]
    assert companion_main(args) == 0
    out, err = capsys.readouterr()
    assert json.loads(out) == json.loads(json.dumps(alone.metrics))
    assert err.splitlines()[:2] == [f"selos-companion: note: {n}" for n in notes], err
    assert "Traceback" not in err
    # AND given only such files there is nothing to report: one line, exit 2
    assert companion_main(["report", str(empty), str(cut), "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert err == f"selos-companion: error: {empty}: not an MCAP log: it ends before its header\n"


# --- the command line -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "error"),
    [
        (["--log-dir", "D", "--log-max-mb", "0.5"], "--log-max-mb: max_mb must be in [1, 1e+06]"),
        (["--log-dir", "D", "--log-max-minutes", "nan"], "--log-max-minutes: max_minutes must"),
        (["--log-dir", "D", "--log-keep", "0"], "--log-keep: keep must be in 1..100000"),
        (["--log", "a.mcap", "--log-keep", "3"], "--log-keep: only with --log-dir"),
        (["--log-max-mb", "10"], "--log-max-mb: only with --log-dir"),
    ],
)
def test_bad_log_options_are_one_line_and_exit_2(
    args: list[str], error: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    args = [str(tmp_path / a) if a in ("D", "a.mcap") else a for a in args]
    code = companion_main(["run", "--connect", "udpin:127.0.0.1:1", *args])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert err.startswith("selos-companion: error: ") and error in err
    assert not list(tmp_path.iterdir())  # nothing was created


@pytest.mark.parametrize(
    ("yaml", "error"),
    [
        ("log: {max_mb: 0}", "log: max_mb must be in [1, 1e+06] MB, got 0"),
        ("log: {max_minutes: 0.5}", "log: max_minutes must be null (by size only) or in [1"),
        ("log: {keep: 0}", "log: keep must be in 1..100000 files, got 0"),
        ("log: {keep_files: 3}", "log.keep_files"),
    ],
)
def test_bad_log_keys_name_the_key(
    yaml: str, error: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    config = tmp_path / "companion.yaml"
    config.write_text(yaml + "\n")
    code = companion_main(["run", "--connect", "udpin:127.0.0.1:1", "--config", str(config)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and error in err, err


def test_the_command_line_overrides_the_configuration_files_log_keys(tmp_path: Path) -> None:
    config = tmp_path / "companion.yaml"
    config.write_text("log: {max_mb: 20, max_minutes: null, keep: 5}\n")
    loaded = load_companion_config(config)
    base = ["run", "--connect", "udpin:127.0.0.1:1", "--log-dir", str(tmp_path / "logs")]
    args = build_parser().parse_args(base)
    assert _log_config(loaded, args) == LogConfig(max_mb=20.0, max_minutes=None, keep=5)
    args = build_parser().parse_args(
        [*base, "--log-max-mb", "8", "--log-max-minutes", "15", "--log-keep", "3", "--log-no-raw"]
    )
    assert _log_config(loaded, args) == LogConfig(
        raw_mavlink=False, max_mb=8.0, max_minutes=15.0, keep=3
    )
