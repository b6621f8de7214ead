"""`make demo`: the whole loop, two processes over UDP loopback, on the paper scenario.

    python -m sim_bridge.lab.demo [--out runs/demo] [--speedup 20] [--scenario F] [--mission F]

1. `selos-companion upload MISSION` (the "ground station") and `selos-companion run
   --engage --log` (the companion) start first, each on a UDP port the system chooses
   (`udpin:127.0.0.1:0`), which it names on stderr;
2. `selos-bridge serve SCENARIO --speedup X --log` starts with one link to each of those
   ports (the bridge sends to them: its telemetry flows from its first step, so the
   vehicle, which drifts with the current until it is engaged, is engaged within a few
   seconds of vehicle time);
3. the upload completes, the companion downloads the mission, asks for GUIDED and arming,
   and follows the mission; a progress line shows the vehicle time, the waypoint and the
   cross-track error;
4. at completion both processes are stopped with SIGINT (logs closed), and
   `selos-companion report` turns the two logs into the metrics and figures.

Everything lands in the run folder: `bridge.mcap`, `companion.mcap`, `*.log` (the
processes' output), `metrics.json` and the PNGs. Any failure (a process that does not
start, no completion within `--timeout`) is one line on stderr and exit 1.
`run_demo` is the same as a function, for the integration test.
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Final

from companion.errors import SelosError

ROOT: Final = Path(__file__).resolve().parents[2]
MISSIONS: Final = ROOT / "missions"
PROG: Final = "demo"
#: Wall time allowed for a process to start and bind its port, and for the upload (s): a
#: deadline against a hang, generous because a loaded machine starts Python many times
#: slower (30 s was not enough for the uploader to hear the bridge at load average 20).
START_TIMEOUT_S: Final = 60.0
#: Wall time allowed for a process to exit after SIGINT before it is killed (s).
STOP_TIMEOUT_S: Final = 10.0


class DemoError(SelosError, RuntimeError):
    """The demo could not run to completion (the message says which step and why)."""


def child_env() -> dict[str, str]:
    """The environment of the child processes: this checkout first on the path, MAVLink 2."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    env["MAVLINK20"] = "1"
    env["PYTHONUNBUFFERED"] = "1"
    return env


class Proc:
    """A child process whose stdout lines are queued and whose stderr is kept for
    `wait_stderr` (threads read both, so no pipe ever fills). With a `log_path`, stderr and
    the stdout lines that are not JSON status lines also go to that file."""

    def __init__(self, name: str, args: Sequence[str], log_path: Path | None) -> None:
        self.name = name
        self.log_path = log_path
        self.lines: queue.Queue[str] = queue.Queue()
        self._log = None if log_path is None else log_path.open("w", encoding="utf-8")
        self._lock = threading.Lock()
        self._stderr: list[str] = []
        self._stderr_changed = threading.Condition(self._lock)
        self.popen = subprocess.Popen(
            list(args),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            stdin=subprocess.DEVNULL,
            env=child_env(),
            text=True,
            bufsize=1,
        )
        self._threads = [
            threading.Thread(target=self._pump, args=(self.popen.stdout, True), daemon=True),
            threading.Thread(target=self._pump, args=(self.popen.stderr, False), daemon=True),
        ]
        for t in self._threads:
            t.start()

    def _pump(self, stream: IO[str] | None, queued: bool) -> None:
        if stream is None:  # pragma: no cover (both pipes are always requested)
            return
        for line in stream:
            if queued:
                self.lines.put(line.rstrip("\n"))
                if _json(line) is not None:
                    continue  # the companion's status stream: followed, not kept
            with self._lock:
                if self._log is not None:
                    self._log.write(line)
                    self._log.flush()
                if not queued:
                    self._stderr.append(line.rstrip("\n"))
                    self._stderr_changed.notify_all()
        if not queued:
            with self._lock:
                self._stderr_changed.notify_all()  # the pipe closed: nothing more will come

    def wait_line(self, predicate: Any, timeout_s: float) -> str | None:
        """The first stdout line for which `predicate(line)` holds, or None (timeout/exit)."""
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            try:
                line = self.lines.get(timeout=min(remaining, 0.05))
            except queue.Empty:
                if self.popen.poll() is not None and self.lines.empty():
                    return None
                continue
            if predicate(line):
                return line

    def queued_lines(self) -> list[str]:
        """The stdout lines queued and not yet taken (after `stop`: all the rest)."""
        lines: list[str] = []
        while True:
            try:
                lines.append(self.lines.get_nowait())
            except queue.Empty:
                return lines

    def wait_stderr(self, pattern: str, timeout_s: float) -> re.Match[str] | None:
        """The first match of `pattern` in a stderr line, or None (timeout, or the process
        closed its stderr without one)."""
        compiled = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        seen = 0
        with self._lock:
            while True:
                for line in self._stderr[seen:]:
                    found = compiled.search(line)
                    if found:
                        return found
                seen = len(self._stderr)
                remaining = deadline - time.monotonic()
                if remaining <= 0 or not self._threads[1].is_alive():
                    return None
                self._stderr_changed.wait(min(remaining, 0.1))

    def last_error(self) -> str:
        """The last non-empty line of the log, or of stderr without one (what went wrong,
        usually)."""
        with self._lock:
            if self._log is None or self.log_path is None:
                lines = [line for line in self._stderr if line.strip()]
                return lines[-1].strip() if lines else f"{self.name} said nothing"
            if not self._log.closed:
                self._log.flush()
        text = self.log_path.read_text(encoding="utf-8", errors="replace").strip()
        return text.splitlines()[-1] if text else f"{self.name} said nothing"

    def stop(self, timeout_s: float = STOP_TIMEOUT_S) -> int:
        """SIGINT, then SIGKILL if it does not exit within `timeout_s`; its exit code."""
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait()
        for t in self._threads:
            t.join(timeout=2.0)
        for pipe in (self.popen.stdout, self.popen.stderr):
            if pipe is not None:
                pipe.close()
        with self._lock:
            if self._log is not None:
                self._log.close()
        return self.popen.returncode


#: The bridge's line for each link (`selos-bridge serve`): its index, URL and bound port.
_BRIDGE_LINK = re.compile(r"link (\d+) \S+ \((?:bound|from) [\d.]+:(\d+)\)")
#: The companion's line naming the port it bound for `udpin:HOST:0` (`run`: "listening
#: on", `upload` / `download`: "waiting for an autopilot on").
_COMPANION_BOUND = r" on udpin:127\.0\.0\.1:(\d+)\b"


def bridge_ready(bridge: Proc, timeout_s: float) -> dict[int, int] | None:
    """Wait for the bridge's "ready" line; the local port of each link by index (the port a
    `udpin:HOST:0` link bound, the one a `udpout` link sends from), or None if the bridge
    was not ready within `timeout_s`."""
    ports: dict[int, int] = {}

    def ready(line: str) -> bool:
        found = _BRIDGE_LINK.search(line)
        if found:
            ports[int(found.group(1))] = int(found.group(2))
        return " ready" in line

    return ports if bridge.wait_line(ready, timeout_s) is not None else None


def companion_port(proc: Proc, timeout_s: float) -> int | None:
    """The port a `selos-companion run|upload|download --connect udpin:127.0.0.1:0` bound
    (its stderr says), or None if it did not say within `timeout_s`."""
    found = proc.wait_stderr(_COMPANION_BOUND, timeout_s)
    return None if found is None else int(found.group(1))


def companion_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "companion.cli", *args]


def bridge_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "sim_bridge.cli", *args]


def _json(line: str) -> dict[str, Any] | None:
    try:
        value = json.loads(line)
    except ValueError:
        return None
    return value if isinstance(value, dict) else None


@dataclass(frozen=True, slots=True)
class DemoResult:
    out_dir: Path
    metrics: dict[str, Any] | None
    problem: str | None
    wall_s: float
    engaged_t_s: float | None
    companion_summary: str
    figures: tuple[Path, ...]


def run_demo(
    out_dir: str | Path,
    *,
    scenario: str | Path = MISSIONS / "paper.yaml",
    mission: str | Path = MISSIONS / "paper.waypoints",
    speedup: float = 20.0,
    timeout_s: float = 60.0,
    progress: Any = None,
    figures: bool = True,
    companion_radio: str = "",
    page: Any = None,
) -> DemoResult:
    """Run the loop to completion (module docstring); DemoError naming the failing step.

    `companion_radio`: a bad radio on the bridge's link to the companion, as a `--link`
    query (`loss=0.2&delay_ms=50&seed=1`; empty: a clean link). `page`: the companion
    serves its operator's page (`--http 127.0.0.1:0`) and `page(url)` is called with the
    page's address once it is known, before the bridge starts."""
    started = time.monotonic()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("bridge.mcap", "companion.mcap", "metrics.json"):
        (out / stale).unlink(missing_ok=True)
    procs: list[Proc] = []
    try:
        # Both listen on a port the system chooses and say which on stderr; the bridge,
        # started last, sends to those ports (no port is chosen here and bound later).
        uploader = Proc(
            "upload",
            companion_command(
                "upload", str(mission), "--connect", "udpin:127.0.0.1:0",
                "--timeout", f"{START_TIMEOUT_S:g}",
            ),
            out / "upload.log",
        )  # fmt: skip
        procs.append(uploader)
        companion = Proc(
            "companion",
            companion_command(
                "run", "--connect", "udpin:127.0.0.1:0", "--engage",
                "--log", str(out / "companion.mcap"), "--status-json",
                "--connect-timeout", f"{START_TIMEOUT_S:g}",
                *(("--http", "127.0.0.1:0") if page is not None else ()),
            ),
            out / "companion.log",
        )  # fmt: skip
        procs.append(companion)
        to_companion = companion_port(companion, START_TIMEOUT_S)
        if to_companion is None:
            raise DemoError(f"the companion did not start: {companion.last_error()}")
        if page is not None:
            found = companion.wait_stderr(r"operator's page on (http://\S+)", START_TIMEOUT_S)
            if found is None:
                raise DemoError(f"the companion named no page: {companion.last_error()}")
            page(found.group(1))
        to_gcs = companion_port(uploader, START_TIMEOUT_S)
        if to_gcs is None:
            raise DemoError(f"the uploader did not start: {uploader.last_error()}")
        bridge = Proc(
            "bridge",
            bridge_command(
                "serve", str(scenario), "--link", f"udpout:127.0.0.1:{to_gcs}",
                "--link", f"udpout:127.0.0.1:{to_companion}"
                + (f"?{companion_radio}" if companion_radio else ""), "--speedup", f"{speedup:g}",
                "--log", str(out / "bridge.mcap"),
            ),
            out / "bridge.log",
        )  # fmt: skip
        procs.append(bridge)
        if bridge_ready(bridge, START_TIMEOUT_S) is None:
            raise DemoError(f"the bridge did not start: {bridge.last_error()}")
        try:
            code = uploader.popen.wait(timeout=START_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            code = None
        if code != 0:
            raise DemoError(f"the mission upload failed: {uploader.last_error()}")
        engaged_t_s = _follow(companion, bridge, started + timeout_s, progress)
        companion_code = companion.stop()
        bridge_code = bridge.stop()
        if companion_code != 0:
            raise DemoError(f"the companion exited with {companion_code}: {companion.last_error()}")
        if bridge_code != 0:
            raise DemoError(f"the bridge exited with {bridge_code}: {bridge.last_error()}")
    finally:
        for proc in procs:
            proc.stop(timeout_s=2.0)
    from companion.logs.report import make_report

    report = make_report([out / "companion.mcap", out / "bridge.mcap"], out, figures=figures)
    summary = next(
        (
            line.split("stopped: ", 1)[1]
            for line in (out / "companion.log").read_text(encoding="utf-8").splitlines()
            if "stopped: " in line
        ),
        "",
    )
    return DemoResult(
        out_dir=out,
        metrics=report.metrics,
        problem=report.problem,
        wall_s=time.monotonic() - started,
        engaged_t_s=engaged_t_s,
        companion_summary=summary,
        figures=report.figures,
    )


def _follow(companion: Proc, bridge: Proc, deadline: float, progress: Any) -> float | None:
    """Follow the companion's status lines until the mission is complete."""
    engaged_t_s = None
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise DemoError("the mission did not complete in time")
        line = companion.wait_line(lambda line: _json(line) is not None, remaining)
        if line is None:
            if companion.popen.poll() is not None:
                raise DemoError(f"the companion stopped: {companion.last_error()}")
            raise DemoError("the mission did not complete in time")
        if bridge.popen.poll() is not None:
            raise DemoError(f"the bridge stopped: {bridge.last_error()}")
        status = _json(line)
        assert status is not None
        if engaged_t_s is None and status.get("phase") == "engaged":
            engaged_t_s = float(status["t_s"])
        if progress is not None:
            progress(status)
        if status.get("phase") == "complete":
            return engaged_t_s


def _progress_printer() -> Any:
    tty = sys.stdout.isatty()
    last = {"wall": 0.0}

    def show(status: dict[str, Any]) -> None:
        xte = status.get("cross_track_m")
        wp, n = status.get("waypoint"), status.get("waypoints")
        text = (
            f"t {status.get('t_s', 0.0):6.1f} s  {status.get('phase', ''):10s}"
            f"  waypoint {wp or '-'}/{n or '-'}"
            f"  cross-track {'   -  ' if xte is None else f'{xte:+6.2f}'} m"
        )
        if status.get("event"):
            print(
                ("\r" if tty else "") + f"  {text}  {status['event']}" + (" " * 10 if tty else "")
            )
        elif tty:
            print(f"\r  {text}", end="", flush=True)
        elif time.monotonic() - last["wall"] >= 1.0:
            last["wall"] = time.monotonic()
            print(f"  {text}", flush=True)

    return show


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m sim_bridge.lab.demo", description=__doc__.splitlines()[0]
    )
    parser.add_argument(
        "--out", default="runs/demo", metavar="DIR", help="run folder (default runs/demo)"
    )
    parser.add_argument(
        "--speedup", type=float, default=20.0, metavar="X", help="bridge speed-up (default 20)"
    )
    parser.add_argument("--scenario", default=str(MISSIONS / "paper.yaml"), metavar="FILE")
    parser.add_argument("--mission", default=str(MISSIONS / "paper.waypoints"), metavar="FILE")
    parser.add_argument("--timeout", type=float, default=60.0, metavar="S", help="wall-time limit")
    args = parser.parse_args(argv)
    if not 0.0 < args.speedup <= 1000.0:
        print(
            f"{PROG}: error: --speedup: expected a number in (0, 1000], got {args.speedup}",
            file=sys.stderr,
        )
        return 2
    for name in ("scenario", "mission"):
        if not Path(getattr(args, name)).is_file():
            print(f"{PROG}: error: --{name}: {getattr(args, name)}: no such file", file=sys.stderr)
            return 2
    scenario_name = Path(args.scenario).name
    print(f"{PROG}: bridge ({scenario_name}, {args.speedup:g}x) and companion over UDP loopback")
    try:
        result = run_demo(
            args.out,
            scenario=args.scenario,
            mission=args.mission,
            speedup=args.speedup,
            timeout_s=args.timeout,
            progress=_progress_printer(),
        )
    except SelosError as exc:
        print(f"\n{PROG}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"\n{PROG}: interrupted", file=sys.stderr)
        return 130
    from companion.logs.report import format_metrics

    print()
    if result.metrics is None:
        print(f"{PROG}: error: no metrics: {result.problem}", file=sys.stderr)
        return 1
    print(format_metrics(result.metrics))
    if result.companion_summary:
        print(f"  companion      {result.companion_summary}")
    print(f"  wall time      {result.wall_s:.1f} s")
    print(f"{PROG}: run folder {result.out_dir.resolve()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
