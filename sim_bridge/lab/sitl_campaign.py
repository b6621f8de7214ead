"""`python -m sim_bridge.lab.sitl_ardusub campaign GRID.yaml --out DIR`: a grid of runs on the
real ArduSub SITL, one CSV row per run as it finishes, resumable, on a process pool or Dask.

Each run is `sitl_ardusub`'s `run` (its own network namespace, its own SITL and physics,
the same ground-station script whoever flies), its folder `DIR/runs/RUN_ID/`. The rows,
the resume (`done_run_ids`), the progress line and the engines (`--workers N`,
`--dask-local N`, `--scheduler tcp://HOST:PORT`) are the offline sweep's
(`sim_bridge.lab.sweep`, `sim_bridge.lab.sweep_dask`); only the grid and the run differ.
The rows are the same whichever engine runs them: nothing in a row names the engine, the
worker or the host, except `wall_s` (the run's wall time), and the metrics are what two
runs of one case on the real firmware give (docs/CAMPAIGNS.md, "Engines").

Grid file (every key checked: an unknown key or a bad value is a one-line error, exit 2):

| key | type | meaning |
|---|---|---|
| name | string | the campaign's name (default: the file's stem) |
| frames | [vectored \\| json, ...] | ArduSub's vectored BlueROV2, or the JSON Girona 500 |
| missions | [lawnmower \\| paper \\| depths, ...] | `sitl_missions.MISSIONS` |
| current_speeds_m_s | [m/s, ...] | 0 to `MAX_CURRENT_M_S` |
| current_from_deg | [deg, ...] | where the current comes FROM, [0, 360) (a speed of 0: once) |
| starts | [drift \\| hold, ...] | `sitl_start` |
| flyers | [auto \\| default \\| VARIANT, ...] | AUTO, the companion's defaults, a variant |
| variants | {VARIANT: companion YAML body} | a companion configuration override each |
| speedup | number | SITL `--speedup` of every run, 1 to `MAX_SPEEDUP` (default 10) |
| budget_s | vehicle s | per run, from the mission's upload: a run that cannot finish ends |
| | | there, its row `ended: budget` |

The product of the lists is the set of runs. A run's id is a hash of what it is (frame,
mission, current, start, who flies and the variant's body, speed-up, budget): it names the
run, not the code that ran it, so after a change of the code use a new `--out`.

Rows (`COLUMNS`): the run's keys, then `ended` (`complete`, `budget`: flying when the budget
ran out, `failed`: no metrics, `error` says why), then the harness's metrics
(`sitl_missions.track_metrics`, ground truth on the JSON frame; `t_wp1_s` and `vehicle_s`,
the run's end, on the autopilot's clock since its boot), `wall_s`, `error`.

The binary: the worker's own `SELOS_ARDUSUB_SITL` if set, else the path the command was
given (`--sitl`, or its `SELOS_ARDUSUB_SITL`). A worker with neither refuses the run in one
line (`NoSitlError`), and the campaign stops with that line (exit 2); a Dask worker needs
this package, the binary, `unshare` and `DIR` at the same path (a shared file system).
"""

from __future__ import annotations

import argparse
import dataclasses
import enum
import hashlib
import json
import os
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from companion.errors import ConfigError, SelosError
from companion.settings import config_from_data
from companion.typed_yaml import build, load_yaml
from sim_bridge.lab.sitl_missions import MISSIONS
from sim_bridge.lab.sweep import add_engine_options, chosen_executor, finished_line, run_rows

#: The fastest current a grid may ask for [m/s] (beyond twice the vehicles' speeds).
MAX_CURRENT_M_S: Final = 3.0
#: The highest speed-up a grid may ask for (beyond it the SITL does not keep up here).
MAX_SPEEDUP: Final = 100.0
#: The longest per-run budget [vehicle s] (an hour).
MAX_BUDGET_S: Final = 3600.0
#: Who flies: AUTO, the companion with its defaults (anything else names a variant).
AUTO: Final = "auto"
DEFAULT: Final = "default"
SPEC_COLUMNS: Final = (
    "run_id", "frame", "mission", "current_m_s", "current_from_deg", "start", "who",
    "speedup", "budget_s",
)  # fmt: skip
METRIC_COLUMNS: Final = (
    "completed", "ended", "first_seconds_max_m", "legs_rms_m", "legs_max_m",
    "horizontal_rms_m", "horizontal_max_m", "depth_rms_m", "mission_time_s", "t_wp1_s",
    "vehicle_s",
)  # fmt: skip
#: One run's row; `wall_s` is the one column that measures the machine.
COLUMNS: Final = (*SPEC_COLUMNS, *METRIC_COLUMNS, "wall_s", "error")


class Frame(enum.Enum):
    VECTORED = "vectored"
    JSON = "json"


class Start(enum.Enum):
    DRIFT = "drift"
    HOLD = "hold"


class NoSitlError(ConfigError):
    """A worker has no ArduSub SITL binary (module docstring)."""


@dataclass(frozen=True, slots=True)
class GridFile:
    """The grid file's keys but `variants` (module docstring's table)."""

    frames: tuple[Frame, ...]
    missions: tuple[str, ...]
    current_speeds_m_s: tuple[float, ...]
    current_from_deg: tuple[float, ...]
    starts: tuple[Start, ...]
    flyers: tuple[str, ...]
    budget_s: float
    name: str | None = None
    speedup: float = 10.0


@dataclass(frozen=True, slots=True)
class CampaignSpec:
    """One run: plain, picklable data; `run_id` from everything but where it is written and
    which binary runs it."""

    frame: str
    mission: str
    current_m_s: float
    current_from_deg: float
    start: str
    who: str
    config_json: str  # the companion's YAML body as JSON ("" for AUTO and the defaults)
    speedup: float
    budget_s: float
    out_dir: str = dataclasses.field(default="", compare=False)
    sitl: str = dataclasses.field(default="", compare=False)

    @property
    def run_id(self) -> str:
        payload = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.compare}
        text = json.dumps(payload, sort_keys=True)
        return hashlib.sha1(text.encode()).hexdigest()[:16]


@dataclass(frozen=True, slots=True)
class Campaign:
    name: str
    specs: tuple[CampaignSpec, ...]


def _check_list(source: str, key: str, values: tuple[Any, ...]) -> None:
    if not values:
        raise ConfigError(f"{source}: {key}: expected a non-empty list")
    if len(set(values)) != len(values):
        raise ConfigError(f"{source}: {key}: names a value twice")


def _variants(raw: Any, source: str) -> dict[str, str]:
    """`variants`: each name's companion body, checked as the companion checks its file,
    as JSON text."""
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: variants: expected a mapping of names to companion YAML")
    out = {}
    for name, body in raw.items():
        if not isinstance(name, str) or name in (AUTO, DEFAULT) or not name:
            raise ConfigError(f"{source}: variants: {name!r}: a name other than auto, default")
        if not isinstance(body, dict) or not body:
            raise ConfigError(f"{source}: variants.{name}: expected a companion YAML mapping")
        config_from_data(body, source=f"{source}: variants.{name}")
        out[name] = json.dumps(body, sort_keys=True)
    return out


def _check_values(grid: GridFile, variants: dict[str, str], source: str) -> None:
    for key in ("frames", "missions", "current_speeds_m_s", "current_from_deg", "starts"):
        _check_list(source, key, getattr(grid, key))
    _check_list(source, "flyers", grid.flyers)
    for i, mission in enumerate(grid.missions):
        if mission not in MISSIONS:
            raise ConfigError(
                f"{source}: missions[{i}]: expected one of {', '.join(sorted(MISSIONS))}, "
                f"got {mission!r}"
            )
    for i, speed in enumerate(grid.current_speeds_m_s):
        if not 0.0 <= speed <= MAX_CURRENT_M_S:
            raise ConfigError(
                f"{source}: current_speeds_m_s[{i}]: expected 0 to {MAX_CURRENT_M_S:g} m/s, "
                f"got {speed!r}"
            )
    for i, deg in enumerate(grid.current_from_deg):
        if not 0.0 <= deg < 360.0:
            raise ConfigError(f"{source}: current_from_deg[{i}]: expected [0, 360), got {deg!r}")
    for i, who in enumerate(grid.flyers):
        if who not in (AUTO, DEFAULT, *variants):
            raise ConfigError(
                f"{source}: flyers[{i}]: expected auto, default or a name in variants, "
                f"got {who!r}"
            )
    if not 1.0 <= grid.speedup <= MAX_SPEEDUP:
        raise ConfigError(f"{source}: speedup: expected 1 to {MAX_SPEEDUP:g}, got {grid.speedup!r}")
    if not 0.0 < grid.budget_s <= MAX_BUDGET_S:
        raise ConfigError(
            f"{source}: budget_s: expected more than 0, at most {MAX_BUDGET_S:g} vehicle s, "
            f"got {grid.budget_s!r}"
        )


def load_campaign(path: str | Path, *, out_dir: Path, sitl: str) -> Campaign:
    """Read a grid file into the campaign's runs (ConfigError, one line, on bad input)."""
    p = Path(path)
    source = str(p)
    data = load_yaml(p)
    variants = _variants(data.pop("variants", None), source)
    grid = build(GridFile, data, where="", source=source)
    _check_values(grid, variants, source)
    specs: list[CampaignSpec] = []
    for frame in grid.frames:
        for mission in grid.missions:
            for speed in grid.current_speeds_m_s:
                # no current comes from anywhere: one run, not one per direction
                directions = grid.current_from_deg if speed > 0.0 else (0.0,)
                for deg in directions:
                    for start in grid.starts:
                        for who in grid.flyers:
                            specs.append(
                                CampaignSpec(
                                    frame=frame.value,
                                    mission=mission,
                                    current_m_s=speed,
                                    current_from_deg=deg,
                                    start=start.value,
                                    who=who,
                                    config_json=variants.get(who, ""),
                                    speedup=grid.speedup,
                                    budget_s=grid.budget_s,
                                    out_dir=str(out_dir.resolve()),
                                    sitl=sitl,
                                )
                            )
    return Campaign(grid.name or p.stem, tuple(specs))


def sitl_binary(spec: CampaignSpec) -> str:
    """The binary this worker runs (module docstring); NoSitlError without one."""
    path = os.environ.get("SELOS_ARDUSUB_SITL") or spec.sitl
    if not path or not Path(path).is_file():
        raise NoSitlError(
            f"worker on {socket.gethostname()}: no ArduSub SITL binary "
            f"(SELOS_ARDUSUB_SITL or --sitl names it; got {path!r})"
        )
    return str(Path(path).resolve())


def _ended(result: Any) -> str:
    if result.metrics is None:
        return "failed"
    return "complete" if result.completed else "budget"


def _vehicle_s(run_dir: Path) -> float | None:
    """The autopilot's clock at the run's end (s since its boot; `samples.json`)."""
    try:
        return float(json.loads((run_dir / "samples.json").read_text())["t_end_s"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def run_campaign_spec(spec: CampaignSpec) -> dict[str, Any]:
    """Run one spec in its own network namespace and return its row (a failed run is a row
    that says why; a worker without the binary raises NoSitlError)."""
    from sim_bridge.lab.sitl_ardusub import RunSpec, run_isolated

    sitl = sitl_binary(spec)
    t0 = time.monotonic()
    run_dir = Path(spec.out_dir) / "runs" / spec.run_id
    run_dir.mkdir(parents=True, exist_ok=True)
    config = None
    if spec.config_json:
        config = run_dir / "companion.yaml"
        config.write_text(spec.config_json + "\n")  # JSON is YAML
    result = run_isolated(
        RunSpec(
            sitl=sitl,
            mode="auto" if spec.who == AUTO else "companion",
            current_m_s=spec.current_m_s,
            mission=spec.mission,
            config=None if config is None else str(config),
            label=spec.who,
            speedup=spec.speedup,
            current_from_deg=spec.current_from_deg,
            model=spec.frame,
            start=spec.start,
            budget_s=spec.budget_s,
        ),
        run_dir,
        quiet=True,
    )
    row: dict[str, Any] = {c: getattr(spec, c) for c in SPEC_COLUMNS}
    metrics = result.metrics or {}
    row.update({c: metrics.get(c) for c in METRIC_COLUMNS})
    row["vehicle_s"] = _vehicle_s(run_dir)
    row["completed"] = result.completed
    row["ended"] = _ended(result)
    failed = result.metrics is None
    row["error"] = (
        f"no metrics ({'; '.join(result.notes)}; see runs/{spec.run_id}/)" if failed else ""
    )
    row["wall_s"] = time.monotonic() - t0
    return row


def run_campaign(
    campaign: Campaign, out_dir: Path, executor: Any, *, progress: bool = True
) -> tuple[int, int]:
    """Every run of the campaign not yet in `out_dir/results.csv`; (ran, skipped)."""
    return run_rows(
        campaign.specs,
        out_dir,
        executor,
        run=run_campaign_spec,
        columns=COLUMNS,
        progress=progress,
    )


def add_parser(subparsers: Any, *, sitl_default: str | None) -> None:
    """The `campaign` subcommand of `sitl_ardusub`."""
    p = subparsers.add_parser("campaign", help="a grid of runs, one CSV row each (resumable)")
    p.add_argument("grid", help="campaign grid YAML")
    p.add_argument("--out", required=True, metavar="DIR", help="results folder (resumable)")
    p.add_argument("--sitl", default=sitl_default, help="the ardusub binary")
    add_engine_options(p, default_workers="2")
    p.add_argument("--quiet", action="store_true", help="no progress output")


def main(args: argparse.Namespace) -> int:
    """The `campaign` subcommand: the summary on stdout; bad input (the grid, the options, no
    binary here or on a worker) one line on stderr, exit 2."""
    prog = "sitl_ardusub campaign"
    try:
        out = Path(args.out)
        campaign = load_campaign(args.grid, out_dir=out, sitl=args.sitl or "")
        if not campaign.specs:
            raise ConfigError(f"{args.grid}: the grid expands to no runs")
        sitl_binary(campaign.specs[0])  # refused here before any worker starts
        with chosen_executor(
            workers=args.workers,
            scheduler=args.scheduler,
            dask_local=args.dask_local,
            default_workers=2,
        ) as (executor, where):
            t0 = time.monotonic()
            ran, skipped = run_campaign(campaign, out, executor, progress=not args.quiet)
    except ConfigError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except SelosError as exc:  # a cluster that cannot be reached
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
    print(finished_line(campaign.name, ran, skipped, time.monotonic() - t0, where, out))
    return 0
