"""`selos-bridge sweep GRID.yaml --out DIR`: many offline runs in parallel, resumable.

A grid names scenario files, guidance variants, current directions, parameter values and
seeds; their cartesian product is the set of runs. Each run is described by a `RunSpec`
(plain data, picklable, with a stable id), executed by `run_spec` (a pure function of the
spec), and written as one CSV row the moment it finishes. Rerunning the same command skips
every run id already in the CSV, so an interrupted sweep resumes where it stopped. Run ids
name the run, not the code that ran it: after changing the code, use a new `--out`.

Grid file:

| key | type | meaning |
|---|---|---|
| name | string | sweep name |
| scenarios | [file, ...] | scenario YAML files, relative to the grid file |
| variants | [{law, sideslip?, label?, guidance?}, ...] | laws (default: each scenario's own) |
| current_directions_deg | [deg, ...] | overrides of `current.direction_deg` (optional) |
| parameters | {dotted.key: [values]} | overrides, e.g. `guidance.r_min_m: [0.5, 0.8]` |
| seeds | [int, ...] | `current.variation.seed` values (only for scenarios with a variation) |
| repeats | int | copies of every run (for timing sweeps), default 1 |

A variant's `guidance` mapping overrides guidance fields for that variant only (for example
`{crab_source: measured, yaw_time_s: null}`: the paper's law); `sim.noise_seed: [null, 1]`
in `parameters` runs every case without and with the bridge's sensor noise.

Executors. `run_sweep` takes any object with `map_unordered(fn, specs) -> iterator of
results` (the `Executor` protocol). `ProcessExecutor` (local worker processes, the default)
and `SerialExecutor` ship here, `DaskExecutor` (`sim_bridge/lab/sweep_dask.py`: `--scheduler
tcp://HOST:PORT` for an existing Dask cluster, `--dask-local N` for a local one) beside it.
Grids, specs, rows and the resume logic are the same for all of them.

Progress: on a terminal, a tqdm bar on stderr with the rate and the time left; otherwise a
plain line at every tenth of the runs and at the end.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import hashlib
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol, TextIO, TypeVar

from companion.errors import ConfigError, SelosError
from companion.typed_yaml import load_yaml

S = TypeVar("S")
R = TypeVar("R")

METRIC_COLUMNS = (
    "completed",
    "mission_time_s",
    "xte_rms_m",
    "xte_max_m",
    "convergence_time_s",
    "energy_kj",
    "saturation_fraction",
    "torque_reversals",
)
SPEC_COLUMNS = (
    "run_id",
    "scenario",
    "variant",
    "law",
    "sideslip",
    "current_direction_deg",
    "seed",
    "repeat",
    "overrides",
)
COLUMNS = (*SPEC_COLUMNS, *METRIC_COLUMNS, "wall_s", "error")


@dataclass(frozen=True, slots=True)
class Variant:
    law: str
    sideslip: bool | None = None
    label: str | None = None
    guidance: tuple[tuple[str, Any], ...] = ()

    @property
    def name(self) -> str:
        if self.label:
            return self.label
        return self.law + ("" if self.sideslip is not False else "_no_sf")


@dataclass(frozen=True, slots=True)
class RunSpec:
    """One run: a scenario file and the overrides applied to it."""

    scenario_path: str
    scenario: str
    variant: str
    law: str | None
    sideslip: bool | None
    current_direction_deg: float | None
    seed: int | None
    repeat: int
    overrides: tuple[tuple[str, Any], ...] = field(default=())

    @property
    def run_id(self) -> str:
        payload = asdict(self)
        payload.pop("scenario_path")  # the id survives moving the folder
        text = json.dumps(payload, sort_keys=True, default=str)
        return hashlib.sha1(text.encode()).hexdigest()[:16]

    def all_overrides(self) -> dict[str, Any]:
        out: dict[str, Any] = dict(self.overrides)
        if self.law is not None:
            out["guidance.law"] = self.law
        if self.sideslip is not None:
            out["guidance.sideslip"] = self.sideslip
        if self.current_direction_deg is not None:
            out["current.direction_deg"] = self.current_direction_deg
        if self.seed is not None:
            out["current.variation.seed"] = self.seed
        return out


@dataclass(frozen=True, slots=True)
class Grid:
    name: str
    specs: tuple[RunSpec, ...]


def _list(data: Mapping[str, Any], key: str, source: str, default: list[Any]) -> list[Any]:
    value = data.get(key, default)
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{source}: {key}: expected a non-empty list")
    return value


#: The keys of a grid file.
_GRID_KEYS = frozenset(
    {"name", "scenarios", "variants", "current_directions_deg", "parameters", "seeds", "repeats"}
)


def load_grid(path: str | Path) -> Grid:
    """Read a grid file and expand it into run specs (validated; ConfigError on bad input)."""
    p = Path(path)
    source = str(p)
    data = load_yaml(p)
    for key in data:
        if key not in _GRID_KEYS:
            raise ConfigError(
                f"{source}: {key}: unknown key (expected one of {', '.join(sorted(_GRID_KEYS))})"
            )
    name = data.get("name", p.stem)
    scenarios = _list(data, "scenarios", source, [])
    variants = _variants(data.get("variants"), source)
    directions: list[float | None] = [None]
    if "current_directions_deg" in data:
        directions = list(_list(data, "current_directions_deg", source, []))
        for i, d in enumerate(directions):
            if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d):
                raise ConfigError(
                    f"{source}: current_directions_deg[{i}]: expected a number, got {d!r}"
                )
    seeds: list[int | None] = [None]
    if "seeds" in data:
        seeds = list(_list(data, "seeds", source, []))
        for i, seed in enumerate(seeds):
            if isinstance(seed, bool) or not isinstance(seed, int):
                raise ConfigError(f"{source}: seeds[{i}]: expected an integer, got {seed!r}")
    repeats = data.get("repeats", 1)
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise ConfigError(f"{source}: repeats: expected an integer >= 1, got {repeats!r}")
    param_keys, param_combos = _parameter_combos(data.get("parameters") or {}, source)

    specs: list[RunSpec] = []
    for scenario_file in scenarios:
        if not isinstance(scenario_file, str):
            raise ConfigError(f"{source}: scenarios: expected file names, got {scenario_file!r}")
        # absolute, so that workers started elsewhere (a Dask cluster) find the file
        specs += _scenario_specs(
            (p.parent / scenario_file).resolve(),
            variants,
            directions,
            seeds,
            param_keys,
            param_combos,
            repeats,
        )
    if not specs:
        raise ConfigError(f"{source}: the grid expands to no runs")
    _check_overrides(specs, source)
    ids = [s.run_id for s in specs]
    if len(set(ids)) != len(ids):
        raise ConfigError(f"{source}: the grid names the same run twice")
    return Grid(name=str(name), specs=tuple(specs))


def _variants(variants_raw: Any, source: str) -> list[Variant | None]:
    """The grid's `variants` (None: one run per spec with the scenario's own law)."""
    if variants_raw is None:
        return [None]
    if not isinstance(variants_raw, list) or not variants_raw:
        raise ConfigError(f"{source}: variants: expected a non-empty list")
    variants: list[Variant | None] = []
    for i, v in enumerate(variants_raw):
        keys = {"law", "sideslip", "label", "guidance"}
        if not isinstance(v, dict) or "law" not in v or set(v) - keys:
            raise ConfigError(
                f"{source}: variants[{i}]: expected {{law, sideslip?, label?, guidance?}}, "
                f"got {v!r}"
            )
        sideslip, label = v.get("sideslip"), v.get("label")
        if not isinstance(v["law"], str) or not isinstance(sideslip, bool | None) or not (
            label is None or isinstance(label, str)
        ):
            raise ConfigError(
                f"{source}: variants[{i}]: expected law: a name, sideslip: true or false, "
                f"label: a string, got {v!r}"
            )
        fields = v.get("guidance") or {}
        if not isinstance(fields, dict):
            raise ConfigError(f"{source}: variants[{i}].guidance: expected a mapping")
        variants.append(
            Variant(
                v["law"],
                sideslip,
                label,
                tuple(sorted((f"guidance.{k}", val) for k, val in fields.items())),
            )
        )
    return variants


def _parameter_combos(params: Any, source: str) -> tuple[list[str], list[tuple[Any, ...]]]:
    """The grid's `parameters`: (their keys, sorted; every combination of their values)."""
    if not isinstance(params, dict):
        raise ConfigError(f"{source}: parameters: expected a mapping of dotted keys to lists")
    for key, values in params.items():
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{source}: parameters.{key}: expected a non-empty list of values")
    keys = sorted(params)
    return keys, list(itertools.product(*(params[k] for k in keys))) or [()]


def _scenario_specs(
    scenario_path: Path,
    variants: list[Variant | None],
    directions: list[float | None],
    seeds: list[int | None],
    param_keys: list[str],
    param_combos: list[tuple[Any, ...]],
    repeats: int,
) -> list[RunSpec]:
    """The runs of one scenario file: current directions only with a current, seeds only
    with a varying one."""
    from sim_bridge.sim.scenario import load_scenario

    base = load_scenario(scenario_path)  # fail early, once per file
    has_current = base.current.speed_m_s > 0.0
    has_variation = base.current.varies
    runs = itertools.product(
        variants,
        directions if has_current else [None],
        seeds if has_variation else [None],
        param_combos,
        range(repeats),
    )
    return [
        RunSpec(
            scenario_path=str(scenario_path),
            scenario=base.name,
            variant=variant.name if variant else base.guidance.law.value,
            law=variant.law if variant else None,
            sideslip=variant.sideslip if variant else None,
            current_direction_deg=None if direction is None else float(direction),
            seed=seed,
            repeat=rep,
            overrides=(variant.guidance if variant else ()) + tuple(zip(param_keys, combo)),
        )
        for variant, direction, seed, combo, rep in runs
    ]


def _check_overrides(specs: list[RunSpec], source: str) -> None:
    """Validate every distinct override set once, so a bad value fails before any run."""
    from sim_bridge.sim.scenario import load_scenario

    checked: set[str] = set()
    for spec in specs:
        signature = json.dumps([spec.scenario_path, spec.all_overrides()], sort_keys=True)
        if signature not in checked:
            checked.add(signature)
            try:
                load_scenario(spec.scenario_path, spec.all_overrides())
            except ConfigError as exc:
                # the value is the grid's: say so, and which run set it
                given = ", ".join(f"{k}={v!r}" for k, v in spec.all_overrides().items())
                raise ConfigError(f"{source}: the run with {given}: {exc}") from None


def run_spec(spec: RunSpec) -> dict[str, Any]:
    """Run one spec and return its CSV row (errors are recorded, not raised)."""
    from sim_bridge.sim.offline import simulate
    from sim_bridge.sim.scenario import load_scenario

    row: dict[str, Any] = {
        "run_id": spec.run_id,
        "scenario": spec.scenario,
        "variant": spec.variant,
        "law": spec.law,
        "sideslip": spec.sideslip,
        "current_direction_deg": spec.current_direction_deg,
        "seed": spec.seed,
        "repeat": spec.repeat,
        "overrides": json.dumps(dict(spec.overrides), sort_keys=True),
    }
    t0 = time.perf_counter()
    try:
        scenario = load_scenario(spec.scenario_path, spec.all_overrides())
        run = simulate(scenario)
        metrics = run.metrics()
        metrics["convergence_time_s"] = run.convergence_time_s()
        row["law"] = metrics["law"]
        row["sideslip"] = metrics["sideslip"]
        row.update({k: metrics[k] for k in METRIC_COLUMNS})
        row["error"] = ""
    except SelosError as exc:
        row.update({k: None for k in METRIC_COLUMNS})
        row["error"] = str(exc)
    row["wall_s"] = time.perf_counter() - t0
    return row


class Executor(Protocol):
    """Runs `fn` over `items`, yielding results as they finish (any order)."""

    def map_unordered(self, fn: Callable[[S], R], items: Sequence[S]) -> Iterator[R]: ...


class SerialExecutor:
    def map_unordered(self, fn: Callable[[S], R], items: Sequence[S]) -> Iterator[R]:
        for item in items:
            yield fn(item)


class ProcessExecutor:
    """Local worker processes; keeps at most 2 x workers tasks in flight."""

    def __init__(self, workers: int) -> None:
        self.workers = max(1, workers)

    def map_unordered(self, fn: Callable[[S], R], items: Sequence[S]) -> Iterator[R]:
        pending: set[Future[R]] = set()
        it = iter(items)
        with ProcessPoolExecutor(max_workers=self.workers) as pool:
            for item in itertools.islice(it, 2 * self.workers):
                pending.add(pool.submit(fn, item))
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    nxt = next(it, None)
                    if nxt is not None:
                        pending.add(pool.submit(fn, nxt))
                    yield fut.result()


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)


def done_run_ids(csv_path: Path, columns: Sequence[str] = COLUMNS) -> set[str]:
    """Run ids already in a results file with these `columns` (empty if there is none)."""
    if not csv_path.exists():
        return set()
    with csv_path.open(newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None:
            return set()
        if tuple(header) != tuple(columns):
            raise ConfigError(
                f"{csv_path}: not a results file of this sweep format (header differs)"
            )
        return {row[0] for row in reader if row}


class Progress:
    """Sweep progress on stderr: a tqdm bar on a terminal, plain lines otherwise."""

    def __init__(self, total: int, stream: TextIO = sys.stderr) -> None:
        self.total = total
        self.done = 0
        self.failed = 0
        self.stream = stream
        self.t0 = time.monotonic()
        self.tty = stream.isatty()
        self._bar: Any = None
        if self.tty:
            from tqdm import tqdm

            self._bar = tqdm(total=total, unit="run", file=stream, dynamic_ncols=True)

    def update(self, ok: bool) -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        if self._bar is not None:
            if not ok:
                self._bar.set_postfix(failed=self.failed, refresh=False)
            self._bar.update(1)
            if self.done == self.total:
                self._bar.close()
            return
        if self.done not in (self.total, *range(0, self.total, max(1, self.total // 10))):
            return
        elapsed = time.monotonic() - self.t0
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else 0.0
        # a real-firmware campaign's runs take a minute: per minute, not "0.0/s"
        per = f"{rate:.1f}/s" if rate >= 0.1 else f"{60.0 * rate:.1f}/min"
        line = (
            f"{self.done}/{self.total} runs  {per}  {eta:.0f} s left"
            + (f"  {self.failed} failed" if self.failed else "")
        )
        self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


class Identified(Protocol):
    """A run's spec: plain, picklable data with a stable id."""

    @property
    def run_id(self) -> str: ...


Spec = TypeVar("Spec", bound=Identified)


def run_sweep(
    grid: Grid,
    out_dir: Path,
    executor: Executor,
    *,
    progress: bool = True,
) -> tuple[int, int]:
    """Run every spec of the grid not yet in `out_dir/results.csv`; return (ran, skipped)."""
    return run_rows(
        grid.specs, out_dir, executor, run=run_spec, columns=COLUMNS, progress=progress
    )


def run_rows(
    specs: Sequence[Spec],
    out_dir: Path,
    executor: Executor,
    *,
    run: Callable[[Spec], dict[str, Any]],
    columns: Sequence[str],
    progress: bool = True,
) -> tuple[int, int]:
    """The row writer and resume of every sweep: `run` each spec whose id is not yet in
    `out_dir/results.csv` (a file with these `columns`, the first the run id, one named
    `error`), one row written and flushed as each finishes; return (ran, skipped)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = out_dir / "results.csv"
    done = done_run_ids(csv_path, columns)
    todo = [s for s in specs if s.run_id not in done]
    new_file = not csv_path.exists() or csv_path.stat().st_size == 0
    bar = Progress(len(todo)) if progress and todo else None
    with csv_path.open("a", newline="") as fh:
        writer = csv.writer(fh)
        if new_file:
            writer.writerow(columns)
            fh.flush()
        try:
            for row in executor.map_unordered(run, todo):
                writer.writerow([_cell(row.get(c)) for c in columns])
                fh.flush()
                if bar is not None:
                    bar.update(not row["error"])
        finally:
            if bar is not None:
                bar.close()
    return len(todo), len(specs) - len(todo)


def read_results(csv_path: Path) -> list[dict[str, str]]:
    with csv_path.open(newline="") as fh:
        return list(csv.DictReader(fh))


@contextlib.contextmanager
def chosen_executor(
    *, workers: int | None, scheduler: str | None, dask_local: int | None, default_workers: int
) -> Iterator[tuple[Executor, str]]:
    """The executor the options `--workers`, `--scheduler` and `--dask-local` name (at most
    one of them; none: `default_workers` local processes), and how to say where it runs."""
    if scheduler is not None or dask_local is not None:
        if workers is not None:
            raise ConfigError("--workers: not with --scheduler or --dask-local")
        if scheduler is not None and dask_local is not None:
            raise ConfigError("--scheduler and --dask-local: give one of them")
        from sim_bridge.lab.sweep_dask import DaskExecutor

        with DaskExecutor(scheduler=scheduler, local_workers=dask_local) as dask:
            yield dask, f"on {dask.description}"
        return
    count = workers if workers is not None else default_workers
    if count < 1:
        raise ConfigError(f"--workers: expected an integer >= 1, got {count}")
    executor: Executor = SerialExecutor() if count == 1 else ProcessExecutor(count)
    yield executor, f"with {count} workers"


def _cmd_sweep(args: argparse.Namespace) -> int:
    grid = load_grid(args.grid)
    out = Path(args.out)
    with chosen_executor(
        workers=args.workers,
        scheduler=args.scheduler,
        dask_local=args.dask_local,
        default_workers=os.cpu_count() or 1,
    ) as (executor, where):
        t0 = time.monotonic()
        ran, skipped = run_sweep(grid, out, executor, progress=not args.quiet)
    print(finished_line(grid.name, ran, skipped, time.monotonic() - t0, where, out))
    return 0


def finished_line(name: str, ran: int, skipped: int, wall_s: float, where: str, out: Path) -> str:
    """The last line of a sweep or a campaign: what ran, how long it took, where and where
    its rows are."""
    done = f" ({skipped} already done)" if skipped else ""
    return f"{name}: {ran} runs in {wall_s:.1f} s {where}{done}; results in {out / 'results.csv'}"


def _workers(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 1 <= value <= 1024:
        raise argparse.ArgumentTypeError(f"expected an integer in 1..1024, got {value}")
    return value


def add_engine_options(p: argparse.ArgumentParser, *, default_workers: str) -> None:
    """`--workers N | --scheduler tcp://HOST:PORT | --dask-local N` (`chosen_executor`)."""
    p.add_argument(
        "--workers",
        type=_workers,
        default=None,
        help=f"worker processes (default: {default_workers})",
    )
    p.add_argument(
        "--scheduler", metavar="tcp://HOST:PORT", help="run on an existing Dask cluster"
    )
    p.add_argument(
        "--dask-local", type=_workers, metavar="N", help="run on a local Dask cluster of N workers"
    )


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser("sweep", help="run a grid of offline scenarios in parallel")
    p.add_argument("grid", help="grid YAML file")
    p.add_argument("--out", required=True, metavar="DIR", help="results folder (resumable)")
    add_engine_options(p, default_workers="cores")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_cmd_sweep)
