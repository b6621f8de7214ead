"""The soak: a long mission through the bridge and the companion, two processes over UDP,
watching the companion's resident memory and its log.

    python -m sim_bridge.lab.bench_soak [--out runs/soak] [--hours 1] [--speedup 20] [--light]

`missions/soak_lawnmower.yaml` is a lawnmower of 72 lanes 45 m long and 5 m apart
(`missions/soak_lawnmower.waypoints`, 144 waypoints) in a 0.5 m/s current across the lanes:
about an hour of vehicle time. `--hours N` writes a lawnmower of 72 N lanes into the run
folder instead (72 N lanes; beyond 340 lanes, ArduPilot's 700-item mission store, as
many longer ones). The bridge (`selos-bridge serve --speedup 20`)
binds its two links on ports the system chooses and names them; a ground station
(`selos-companion upload`) sends the mission on one, the companion (`selos-companion run
--engage --log-dir`, the service's defaults: files rotated every 30 minutes of log time)
follows it on the other. Once a second of wall time the companion's resident memory
(`VmRSS` of /proc/PID/status) is read with its vehicle time (its `--status-json` lines).

Figures: RSS at 20 % of the run (engagement to completion, vehicle time) and at its end,
the growth between them (target < 3 %), and the log's MB per hour of vehicle time (every
file of the folder: `--light` leaves out the raw MAVLink frames, `log.raw_mavlink: false`).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from sim_bridge.lab.demo import MISSIONS, Proc, bridge_command, companion_command

SOAK_SCENARIO: Final = MISSIONS / "soak_lawnmower.yaml"
SOAK_MISSION: Final = MISSIONS / "soak_lawnmower.waypoints"
#: The lawnmower: lanes per hour of vehicle time, their length and spacing (m).
LANES_PER_HOUR: Final = 72
LANE_M: Final = 45.0
LANE_SPACING_M: Final = 5.0
#: Most lanes in one mission: 2 waypoints each and the home within the bridge's (and a
#: typical ArduPilot board's) 700 mission items.
MAX_LANES: Final = 340
#: Where in the run the first memory figure is read (share of engagement to completion).
EARLY_SHARE: Final = 0.2
#: Wall time allowed for a process to start, name its port, or finish the upload (s).
START_TIMEOUT_S: Final = 60.0
#: Wall time between two readings of the companion's memory (s).
SAMPLE_S: Final = 1.0
BYTES_PER_MB: Final = 1_000_000
_BRIDGE_LINK: Final = re.compile(r"link (\d+) \S+ \(bound [\d.]+:(\d+)\)")


class SoakError(RuntimeError):
    """The soak could not run to completion (the message says which step and why)."""


def lawnmower_points_ne_m(lanes: int, lane_m: float = LANE_M) -> list[tuple[float, float]]:
    """The soak's waypoints (north, east in m): lanes along north, one after another east."""
    points: list[tuple[float, float]] = []
    for k in range(lanes):
        east = LANE_SPACING_M * k
        start, end = (0.0, lane_m) if k % 2 == 0 else (lane_m, 0.0)
        points += [(start, east), (end, east)]
    return points


def write_lawnmower(
    path: Path, lanes: int, *, lat_deg: float, lon_deg: float, lane_m: float = LANE_M
) -> None:
    """The lawnmower as a QGC WPL 110 mission about (lat_deg, lon_deg), each waypoint with
    the scenario's 0.8 m acceptance radius."""
    from companion.missions.files import write_mission
    from companion.missions.geodesy import geodetic_from_ned
    from companion.missions.model import Mission, MissionItem

    home = MissionItem.global_position(seq=0, lat_deg=lat_deg, lon_deg=lon_deg, alt_m=0.0, frame=0)
    items = []
    for seq, (north, east) in enumerate(lawnmower_points_ne_m(lanes, lane_m), start=1):
        lat, lon = geodetic_from_ned(north, east, lat_deg, lon_deg)
        items.append(
            MissionItem.global_position(seq=seq, lat_deg=lat, lon_deg=lon, alt_m=0.0, param2=0.8)
        )
    write_mission(path, Mission(home=home, items=tuple(items)))


def rss_kb(pid: int) -> int | None:
    """The resident memory of process `pid` (kB), None once it is gone."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    found = re.search(r"^VmRSS:\s+(\d+) kB", text, re.MULTILINE)
    return int(found.group(1)) if found else None


@dataclass(frozen=True, slots=True)
class SoakResult:
    completed: bool
    engaged_t_s: float
    complete_t_s: float
    #: (vehicle time s, RSS kB) readings, in order
    rss: tuple[tuple[float, int], ...]
    log_bytes: int
    log_files: int
    wall_s: float
    light: bool

    @property
    def run_s(self) -> float:
        return self.complete_t_s - self.engaged_t_s

    def rss_at(self, share: float) -> int:
        """The first reading at or after `share` of the run (1.0: the last reading)."""
        if share >= 1.0:
            return self.rss[-1][1]
        t = self.engaged_t_s + share * self.run_s
        return next(kb for t_s, kb in self.rss if t_s >= t)

    @property
    def growth(self) -> float:
        """RSS growth from `EARLY_SHARE` of the run to its end (share of the first)."""
        early = self.rss_at(EARLY_SHARE)
        return (self.rss_at(1.0) - early) / early

    @property
    def mb_per_hour(self) -> float:
        return self.log_bytes / BYTES_PER_MB / (self.run_s / 3600.0)


def _status(line: str) -> dict[str, Any] | None:
    try:
        value = json.loads(line)
    except ValueError:
        return None
    return value if isinstance(value, dict) else None


def _bridge_ports(bridge: Proc) -> dict[int, int]:
    ports: dict[int, int] = {}

    def ready(line: str) -> bool:
        found = _BRIDGE_LINK.search(line)
        if found:
            ports[int(found.group(1))] = int(found.group(2))
        return " ready" in line

    if bridge.wait_line(ready, START_TIMEOUT_S) is None or len(ports) != 2:
        raise SoakError(f"the bridge did not start: {bridge.last_error()}")
    return ports


def _mission_files(out: Path, hours: float) -> tuple[Path, Path]:
    """The scenario and mission of `hours` (the shipped ones for 1)."""
    if hours == 1.0:
        return SOAK_SCENARIO, SOAK_MISSION
    from companion.typed_yaml import load_yaml

    wanted = max(1, round(LANES_PER_HOUR * hours))
    lanes = min(wanted, MAX_LANES)
    mission = out / f"soak_{lanes}_lanes.waypoints"
    origin = load_yaml(SOAK_SCENARIO)["origin"]
    write_lawnmower(
        mission,
        lanes,
        lat_deg=origin["lat_deg"],
        lon_deg=origin["lon_deg"],
        lane_m=LANE_M * wanted / lanes,
    )
    text = SOAK_SCENARIO.read_text().replace("soak_lawnmower.waypoints", mission.name)
    text = re.sub(r"duration_s: \d+", f"duration_s: {math.ceil(hours * 3600 * 1.25)}", text)
    scenario = out / f"soak_{lanes}_lanes.yaml"
    scenario.write_text(text)
    return scenario, mission


def run_soak(
    out_dir: str | Path,
    *,
    hours: float = 1.0,
    speedup: float = 20.0,
    light: bool = False,
    progress: Any = None,
) -> SoakResult:
    """The soak (module docstring); SoakError naming the failing step."""
    started = time.monotonic()
    out = Path(out_dir)
    logs = out / "logs"
    out.mkdir(parents=True, exist_ok=True)
    for old in logs.glob("*.mcap"):
        old.unlink()
    scenario, mission = _mission_files(out, hours)
    deadline = started + 3.0 * hours * 3600.0 / speedup + 120.0
    procs: list[Proc] = []
    try:
        bridge = Proc(
            "bridge",
            bridge_command(
                "serve", str(scenario), "--link", "udpin:127.0.0.1:0",
                "--link", "udpin:127.0.0.1:0", "--speedup", f"{speedup:g}",
            ),
            out / "bridge.log",
        )  # fmt: skip
        procs.append(bridge)
        ports = _bridge_ports(bridge)
        uploader = Proc(
            "upload",
            companion_command(
                "upload", str(mission), "--connect", f"udpout:127.0.0.1:{ports[1]}",
                "--timeout", f"{START_TIMEOUT_S:g}",
            ),
            out / "upload.log",
        )  # fmt: skip
        procs.append(uploader)
        if uploader.popen.wait(timeout=START_TIMEOUT_S + 30.0) != 0:
            raise SoakError(f"the mission upload failed: {uploader.last_error()}")
        companion = Proc(
            "companion",
            companion_command(
                "run", "--connect", f"udpout:127.0.0.1:{ports[0]}", "--engage",
                "--log-dir", str(logs), "--status-json",
                "--connect-timeout", f"{START_TIMEOUT_S:g}",
                *(["--log-no-raw"] if light else []),
            ),
            out / "companion.log",
        )  # fmt: skip
        procs.append(companion)
        result = _watch(companion, bridge, deadline, progress)
        if companion.stop() != 0:
            raise SoakError(f"the companion failed: {companion.last_error()}")
    finally:
        for proc in procs:
            proc.stop(timeout_s=5.0)
    files = sorted(logs.glob("*.mcap"))
    return SoakResult(
        completed=result[0],
        engaged_t_s=result[1],
        complete_t_s=result[2],
        rss=tuple(result[3]),
        log_bytes=sum(p.stat().st_size for p in files),
        log_files=len(files),
        wall_s=time.monotonic() - started,
        light=light,
    )


def _watch(
    companion: Proc, bridge: Proc, deadline: float, progress: Any
) -> tuple[bool, float, float, list[tuple[float, int]]]:
    """Follow the companion to completion, reading its memory once per `SAMPLE_S`."""
    engaged_t_s: float | None = None
    t_s = 0.0
    rss: list[tuple[float, int]] = []
    next_sample = time.monotonic()
    while True:
        now = time.monotonic()
        if now > deadline:
            raise SoakError(f"the mission did not complete in time (vehicle time {t_s:.0f} s)")
        if bridge.popen.poll() is not None:
            raise SoakError(f"the bridge stopped: {bridge.last_error()}")
        line = companion.wait_line(lambda text: _status(text) is not None, 0.5)
        if line is None:
            if companion.popen.poll() is not None:
                raise SoakError(f"the companion stopped: {companion.last_error()}")
            continue
        status = _status(line)
        assert status is not None
        t_s = float(status.get("t_s") or 0.0)
        phase = status.get("phase")
        if engaged_t_s is None and phase == "engaged":
            engaged_t_s = t_s
        if engaged_t_s is not None and (now >= next_sample or phase == "complete"):
            kb = rss_kb(companion.popen.pid)
            if kb is not None:
                rss.append((t_s, kb))
            next_sample = now + SAMPLE_S
            if progress is not None:
                progress(t_s, kb, status)
        if phase == "complete" and engaged_t_s is not None:
            return True, engaged_t_s, t_s, rss


def soak_figures(out_dir: Path, hours: float = 1.0) -> list[dict[str, Any]]:
    """The `make bench` rows of a soak of `hours`."""
    result = run_soak(out_dir, hours=hours)
    early, end = result.rss_at(EARLY_SHARE), result.rss_at(1.0)
    note = "" if result.completed else " (mission NOT completed)"
    return [
        {
            "figure": f"companion RSS growth, {result.run_s / 3600:.2f} h at 20x (soak)",
            "value": 100.0 * result.growth,
            "unit": f"% from 20 % of the run ({early / 1024:.1f} MB) to its end "
            f"({end / 1024:.1f} MB){note}",
            "target": "< 3 %",
            "baseline": early / 1024,
            "ratio": end / early,
        },
        {
            "figure": "companion log, service defaults (soak)",
            "value": result.mb_per_hour,
            "unit": f"MB per hour of vehicle time ({result.log_files} files)",
            "target": "bounded: log.max_mb x log.keep",
            "baseline": result.log_bytes / BYTES_PER_MB,
            "ratio": result.run_s / 3600.0,
        },
    ]


def _printer(every_s: float = 60.0) -> Any:
    last = {"wall": -math.inf}

    def show(t_s: float, kb: int | None, status: dict[str, Any]) -> None:
        if time.monotonic() - last["wall"] >= every_s or status.get("phase") == "complete":
            last["wall"] = time.monotonic()
            wp, n = status.get("waypoint"), status.get("waypoints")
            mb = "-" if kb is None else f"{kb / 1024:.1f}"
            print(f"  t {t_s:8.0f} s  waypoint {wp}/{n}  RSS {mb} MB", flush=True)

    return show


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m sim_bridge.lab.bench_soak", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--out", default="runs/soak", metavar="DIR")
    parser.add_argument("--hours", type=float, default=1.0, help="vehicle hours (default 1)")
    parser.add_argument("--speedup", type=float, default=20.0, help="bridge speed-up (20)")
    parser.add_argument("--light", action="store_true", help="the companion with --log-no-raw")
    args = parser.parse_args(argv)
    if not (0.01 <= args.hours <= 48.0 and 1.0 <= args.speedup <= 100.0):
        parser.error("--hours must be in [0.01, 48] and --speedup in [1, 100]")
    try:
        result = run_soak(
            args.out, hours=args.hours, speedup=args.speedup, light=args.light, progress=_printer()
        )
    except SoakError as exc:
        print(f"soak: error: {exc}", file=sys.stderr)
        return 1
    early, end = result.rss_at(EARLY_SHARE), result.rss_at(1.0)
    summary = {
        "completed": result.completed,
        "run_s": round(result.run_s, 1),
        "wall_s": round(result.wall_s, 1),
        "rss_start_mb": round(result.rss[0][1] / 1024, 2),
        "rss_20pct_mb": round(early / 1024, 2),
        "rss_end_mb": round(end / 1024, 2),
        "rss_max_mb": round(max(kb for _, kb in result.rss) / 1024, 2),
        "growth_percent": round(100.0 * result.growth, 2),
        "log_mb": round(result.log_bytes / BYTES_PER_MB, 2),
        "log_files": result.log_files,
        "log_mb_per_hour": round(result.mb_per_hour, 2),
        "light": result.light,
    }
    Path(args.out, "soak.json").write_text(json.dumps(summary, indent=2) + "\n")
    with Path(args.out, "rss.csv").open("w") as fh:
        fh.write("t_s,rss_kb\n" + "".join(f"{t:.2f},{kb}\n" for t, kb in result.rss))
    print(json.dumps(summary))
    return 0 if result.completed else 1


if __name__ == "__main__":
    sys.exit(main())
