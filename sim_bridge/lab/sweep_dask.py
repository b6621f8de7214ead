"""Sweeps on a Dask distributed cluster: the `Executor` of `sim_bridge.lab.sweep` over a `Client`.

`selos-bridge sweep GRID --out DIR --scheduler tcp://HOST:PORT` sends the runs to an
existing cluster; `--dask-local N` starts a `distributed.LocalCluster` of N single-threaded
worker processes on this machine. Either way the runs, their ids, the CSV rows and the
resume logic are those of the process pool: only `map_unordered` differs.

Fault tolerance. A run is a pure function of its spec, so running it twice is harmless.
When a worker dies mid-run (killed, out of memory, its machine lost), the scheduler hands
the run to another worker (Dask's `distributed.scheduler.allowed-failures`, 3 by
default); an exception inside a run is already a row with an `error` cell, never a failed
task. If the whole cluster goes away, the rows written so far stay in the CSV and rerunning
the command resumes.

Workers need this package installed (`pip install 'selos[cluster]'`) and the grid's files
at the same absolute paths as the client (a shared file system, or the same checkout in
the same place): a run reads its scenario file where it runs.

`distributed` is an optional dependency: this module imports it only when an executor is
made, and says how to install it when it is missing.
"""

from __future__ import annotations

import contextlib
import logging
import re
from collections.abc import Callable, Iterator, Sequence
from typing import Any, Final, TypeVar

from companion.errors import ConfigError, SelosError

S = TypeVar("S")
R = TypeVar("R")

#: Tasks in flight per worker thread: enough to hide the scheduler's round trip, few
#: enough that a grid of 10^5 runs does not sit in the scheduler's memory at once.
IN_FLIGHT_PER_THREAD = 4
#: A scheduler address: PROTOCOL://HOST:PORT (tcp, tls, ...), the host a name, IPv4 or [IPv6].
SCHEDULER_ADDRESS: Final = re.compile(r"[a-z][a-z0-9+]*://(\[[0-9a-fA-F:.]+\]|[\w.-]+):\d{1,5}")
#: At most this many runs in one task (a killed worker loses at most one chunk's work, rerun).
MAX_CHUNK = 16
#: Chunks per in-flight window over the sweep: the chunk size falls for short sweeps, so
#: every thread gets work.
CHUNKS_PER_WINDOW = 4
#: Seconds to wait for a cluster to answer or for local workers to start.
CONNECT_TIMEOUT_S = 60.0


class ClusterError(SelosError, ConnectionError):
    """The Dask scheduler cannot be reached, or the cluster lost every worker."""


def _distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise ConfigError(
            "--scheduler / --dask-local need Dask distributed: pip install 'selos[cluster]'"
        ) from None
    return distributed


class DaskExecutor:
    """Runs a sweep's specs on a Dask cluster, yielding rows as runs finish.

    Use as a context manager: it connects on entry (or starts the local cluster) and closes
    what it opened on exit.
    """

    def __init__(
        self,
        *,
        scheduler: str | None = None,
        local_workers: int | None = None,
        connect_timeout_s: float = CONNECT_TIMEOUT_S,
    ) -> None:
        if (scheduler is None) == (local_workers is None):
            raise ValueError("give exactly one of scheduler and local_workers")
        if local_workers is not None and local_workers < 1:
            raise ConfigError(f"--dask-local: expected an integer >= 1, got {local_workers}")
        if scheduler is not None and not SCHEDULER_ADDRESS.fullmatch(scheduler):
            # checked here: a Client made with a malformed address leaves its event-loop
            # thread running, and the process would never exit
            raise ConfigError(
                f"--scheduler: expected an address like tcp://HOST:PORT, got {scheduler!r}"
            )
        self.scheduler = scheduler
        self.local_workers = local_workers
        self.connect_timeout_s = connect_timeout_s
        self._stack = contextlib.ExitStack()
        self.client: Any = None

    @property
    def description(self) -> str:
        if self.local_workers is not None:
            return f"a local Dask cluster of {self.local_workers} worker processes"
        return f"the Dask cluster at {self.scheduler}"

    def __enter__(self) -> DaskExecutor:
        distributed = _distributed()
        try:
            if self.local_workers is not None:
                # the workers' statistical profiler samples every thread's stack every 10 ms,
                # taking the GIL from the run it measures: off for the cluster we start
                import dask.config  # installed with distributed

                self._stack.enter_context(
                    dask.config.set({"distributed.worker.profile.enabled": False})
                )
                cluster = self._stack.enter_context(
                    distributed.LocalCluster(
                        n_workers=self.local_workers,
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address=":0",  # a free port: never clash with another cluster
                        silence_logs=logging.ERROR,
                    )
                )
                address: Any = cluster
            else:
                address = self.scheduler
            self.client = self._stack.enter_context(
                distributed.Client(address, timeout=self.connect_timeout_s, set_as_default=False)
            )
        except (OSError, TimeoutError) as exc:
            self._stack.close()
            raise ClusterError(f"{self.description}: cannot connect: {exc}") from None
        return self

    def __exit__(self, *exc_info: object) -> None:
        self._stack.close()
        self.client = None

    def threads(self) -> int:
        """Worker threads the cluster has now (at least 1)."""
        nthreads: dict[str, int] = self.client.nthreads()
        return max(1, sum(nthreads.values()))

    def map_unordered(self, fn: Callable[[S], R], items: Sequence[S]) -> Iterator[R]:
        if self.client is None:
            raise RuntimeError("DaskExecutor.map_unordered outside its `with` block")
        distributed = _distributed()
        threads = self.threads()
        window = IN_FLIGHT_PER_THREAD * threads
        # Runs go in chunks: a paper mission takes about 0.07 s, so one task per run spends
        # a measurable share of two cores on the scheduler. Enough chunks stay in flight to
        # keep every thread busy, and a chunk's rows are written as soon as it returns.
        size = max(1, min(MAX_CHUNK, len(items) // (window * CHUNKS_PER_WINDOW)))
        it = iter(items)
        # pure=False: a run's key must not depend on a hash of its spec alone, or a resumed
        # sweep on a long-lived cluster could be answered from an earlier code's result.
        first = [
            self.client.submit(_run_chunk, fn, chunk, pure=False)
            for chunk in _chunks(it, size, window)
        ]
        done = distributed.as_completed(first, loop=self.client.loop)
        for future in done:
            try:
                results = future.result()
            except distributed.KilledWorker as exc:
                raise ClusterError(
                    f"{self.description}: a run killed every worker it met: {exc}"
                ) from None
            finally:
                future.release()
            for chunk in _chunks(it, size, 1):
                done.add(self.client.submit(_run_chunk, fn, chunk, pure=False))
            yield from results


def _run_chunk(fn: Callable[[S], R], chunk: list[S]) -> list[R]:
    """What a worker runs: one chunk of runs, in order."""
    return [fn(item) for item in chunk]


def _chunks(it: Iterator[S], size: int, count: int) -> Iterator[list[S]]:
    for _ in range(count):
        chunk = _take(it, size)
        if not chunk:
            return
        yield chunk


def _take(it: Iterator[S], n: int) -> list[S]:
    out: list[S] = []
    for item in it:
        out.append(item)
        if len(out) == n:
            break
    return out
