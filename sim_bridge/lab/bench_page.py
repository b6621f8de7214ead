"""The operator's page's cost to the guidance loop (`make bench`, `--only page`): the
companion's telemetry-in to setpoint-out latency at 20 Hz in real time, with its page
(`run --http`) read at `POLL_HZ` by a client, against the same loop without the page.

Two runs of `make demo`'s loop (`sim_bridge.lab.demo.run_demo`, the paper mission at
`--speedup 1`, about 60 s) at the same time, so that both see the same load (docs/STYLE.md
"A test holds on a loaded machine", rule 2): one whose companion serves the page, which
a thread here reads (`GET api/state`, as the page's own script does four times a second;
here `POLL_HZ`, more than two browsers), and one without. The latency is the companion's
own measurement (perf_counter from the receipt of each LOCAL_POSITION_NED datagram to the
send of its setpoint), its median and 99th percentile from `/companion/stats`.
"""

from __future__ import annotations

import threading
import time
import urllib.error
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Final

#: Reads of `api/state` per second of wall time: what a browser polling at 10 Hz asks.
POLL_HZ: Final = 10.0
#: Longest wait for one answer (s): a deadline against a hang.
READ_TIMEOUT_S: Final = 5.0


class Poller:
    """Reads a page's `api/state` at `POLL_HZ` from a thread until `stop`."""

    def __init__(self) -> None:
        self.reads = 0
        self.failed = 0
        self.bytes = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self, url: str) -> None:
        self._thread = threading.Thread(target=self._poll, args=(url,), daemon=True)
        self._thread.start()

    def _poll(self, url: str) -> None:
        next_s = time.monotonic()
        while not self._stop.is_set():
            try:
                with urllib.request.urlopen(url + "api/state", timeout=READ_TIMEOUT_S) as r:
                    self.bytes += len(r.read())
                self.reads += 1
            except (OSError, urllib.error.URLError):
                self.failed += 1
            next_s += 1.0 / POLL_HZ
            self._stop.wait(max(0.0, next_s - time.monotonic()))

    def on_status(self, status: dict[str, Any]) -> None:
        """`run_demo`'s progress: the reads end with the mission, before the companion stops
        (a stopped page's reads would count as failed)."""
        if status.get("phase") == "complete":
            self._stop.set()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=READ_TIMEOUT_S * 2)


def _stats(path: Path) -> dict[str, Any]:
    from companion.logs.reader import read_log

    stats = read_log(path).topic("/companion/stats")
    if not stats:
        raise RuntimeError(f"{path}: no /companion/stats message")
    return stats[-1][1]


def page_figures(out_dir: Path) -> list[dict[str, Any]]:
    """Both runs at once (module docstring); the benchmark rows."""
    from sim_bridge.lab.demo import run_demo

    poller = Poller()
    try:
        with ThreadPoolExecutor(2) as pool:
            runs = [
                pool.submit(
                    run_demo, out_dir / name, speedup=1.0, timeout_s=150.0, figures=False,
                    page=page, progress=progress,
                )
                for name, page, progress in (
                    ("with_page", poller.start, poller.on_status),
                    ("without_page", None, None),
                )
            ]  # fmt: skip
            for run in runs:
                run.result()
    finally:
        poller.stop()
    with_page = _stats(out_dir / "with_page" / "companion.mcap")
    without = _stats(out_dir / "without_page" / "companion.mcap")
    reads = f"{poller.reads} reads of api/state at {POLL_HZ:g} Hz, {poller.failed} failed"
    rows = []
    for name, key in (("median", "latency_median_ms"), ("p99", "latency_p99_ms")):
        value_us = float(with_page[key]) * 1e3
        baseline_us = float(without[key]) * 1e3
        rows.append(
            {
                "figure": f"companion latency at 20 Hz with its page read at 10 Hz ({name})",
                "value": value_us,
                "unit": f"µs; baseline: the same loop without the page, at the same time "
                f"({reads})",
                "target": "within 10 % of the baseline (+ 50 µs)",
                "baseline": baseline_us,
                "ratio": baseline_us / value_us,
            }
        )
    rows.append(
        {
            "figure": "companion CPU at 20 Hz with its page read at 10 Hz",
            "value": float(with_page["cpu_percent"]),
            "unit": "% of one core; baseline: without the page, at the same time",
            "target": "",
            "baseline": float(without["cpu_percent"]),
            "ratio": float(without["cpu_percent"]) / float(with_page["cpu_percent"]),
        }
    )
    return rows


if __name__ == "__main__":  # pragma: no cover (a manual run: python -m sim_bridge.lab.bench_page)
    import json
    import sys

    folder = Path(sys.argv[1] if len(sys.argv) > 1 else "runs/bench/page")
    print(json.dumps(page_figures(folder), indent=2, ensure_ascii=False))
