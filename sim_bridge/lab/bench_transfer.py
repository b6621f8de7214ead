"""Mission transfer over a bad radio: the round-trip figure of `make bench`.

A real `selos-bridge serve` (the paper scenario, real time) and the companion's mission
client (`companion.mavlink.mission_client`, what `selos-companion upload` / `download` run) talk
through `udp_proxy.UdpProxy`, which drops 30 %, duplicates 5 % and holds back 5 % of the
datagrams by 20-80 ms, both ways (a bad radio). A 24-waypoint mission (25 items with
home) is uploaded and downloaded `rounds` times; each round trip is timed on the wall clock
(the transfer protocol's timeouts are wall-clock ones) and checked: the download must give
back exactly the uploaded waypoints.

    python -m sim_bridge.lab.bench_transfer --rounds 10
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from dataclasses import dataclass
from typing import Final

os.environ.setdefault("MAVLINK20", "1")

from companion.errors import SelosError
from companion.mavlink.mission_client import TransferConfig
from companion.missions.model import Mission, MissionItem
from sim_bridge.lab.demo import MISSIONS, START_TIMEOUT_S, Proc, bridge_command, bridge_ready
from sim_bridge.mavlink.impair import ImpairSpec
from sim_bridge.mavlink.udp_proxy import UdpProxy

#: Issue 10's radio.
BAD_RADIO: Final = ImpairSpec(loss=0.3, dup=0.05, reorder=0.05, seed=1)
WAYPOINTS: Final = 24


def waypoint_mission(waypoints: int = WAYPOINTS) -> Mission:
    """Home and `waypoints` NAV_WAYPOINTs 1 m apart (exact in float32 and 1e-7 degrees)."""
    home = MissionItem.global_position(seq=0, lat_deg=41.9794, lon_deg=2.8214, alt_m=0.0, frame=0)
    items = tuple(
        MissionItem.global_position(
            seq=i,
            lat_deg=41.9794 + 1e-5 * i,
            lon_deg=2.8214 + 1e-5 * (i % 3),
            alt_m=0.0,
            param2=0.5,
        )
        for i in range(1, waypoints + 1)
    )
    return Mission(home=home, items=items)


@dataclass(frozen=True, slots=True)
class RoundTrip:
    upload_s: float
    download_s: float
    error: str | None

    @property
    def total_s(self) -> float:
        return self.upload_s + self.download_s


def start_bridge(link_url: str = "udpin:127.0.0.1:0") -> tuple[Proc, int]:
    """`selos-bridge serve missions/paper.yaml --link URL` (a `udpin` URL; port 0: one the
    system chooses) and the port it bound."""
    proc = Proc(
        "bridge", bridge_command("serve", str(MISSIONS / "paper.yaml"), "--link", link_url), None
    )
    ports = bridge_ready(proc, START_TIMEOUT_S)
    if ports is None:
        proc.stop()
        raise RuntimeError(f"the bridge did not start: {proc.last_error()}")
    return proc, ports[0]


def stop_bridge(proc: Proc) -> str:
    """SIGINT, and the bridge's closing summary line."""
    proc.stop()
    lines = [line for line in proc.queued_lines() if line.strip()]
    return lines[-1] if lines else ""


def round_trips(
    port: int, rounds: int, *, config: TransferConfig | None = None, mission: Mission | None = None
) -> list[RoundTrip]:
    """Upload then download `mission` `rounds` times through UDP port `port`."""
    from companion.mavlink.link import Link, wait_for_autopilot
    from companion.mavlink.messages import GCS_COMPONENT_ID
    from companion.mavlink.mission_client import MissionDownload, MissionUpload, run_transfer

    mission = mission or waypoint_mission()
    config = config or TransferConfig()
    link = Link(f"udpout:127.0.0.1:{port}", source_system=255, source_component=GCS_COMPONENT_ID)
    results: list[RoundTrip] = []
    try:
        beat = wait_for_autopilot(link, timeout_s=30.0)
        link.set_source_system(beat.system_id)  # as `selos-companion upload` does
        own, target = (beat.system_id, GCS_COMPONENT_ID), (beat.system_id, beat.component_id)
        for _ in range(rounds):
            t0 = time.monotonic()
            t1: float | None = None
            try:
                run_transfer(link, MissionUpload(mission, own=own, target=target, config=config))
                t1 = time.monotonic()
                down = MissionDownload(own=own, target=target, config=config)
                run_transfer(link, down)
                t2 = time.monotonic()
                got = down.mission
                if got is None or got.items != mission.items:
                    raise SelosError("the download differs from the upload")
                results.append(RoundTrip(t1 - t0, t2 - t1, None))
            except SelosError as exc:
                t2 = time.monotonic()
                if t1 is None:
                    results.append(RoundTrip(t2 - t0, 0.0, f"upload: {exc}"))
                else:
                    results.append(RoundTrip(t1 - t0, t2 - t1, f"download: {exc}"))
    finally:
        link.close()
    return results


def measure(
    rounds: int, spec: ImpairSpec = BAD_RADIO, config: TransferConfig | None = None
) -> tuple[list[RoundTrip], str]:
    """Round trips through the proxy, and the bridge's summary line."""
    proc, port = start_bridge()
    try:
        with UdpProxy(("127.0.0.1", port), spec) as proxy:
            results = round_trips(proxy.address[1], rounds, config=config)
    finally:
        summary = stop_bridge(proc)
    return results, summary


#: The baseline: the same client with mavlink.io's fixed timeouts (no measured round trip).
FIXED_TIMEOUTS: Final = TransferConfig(min_timeout_s=1.5)


def transfer_figures(rounds: int = 10, baseline_rounds: int = 5) -> list[dict[str, object]]:
    """The `make bench` row: median round trip over the bad radio, against fixed
    timeouts measured in the same run."""
    ours, _ = measure(rounds)
    fixed, _ = measure(baseline_rounds, config=FIXED_TIMEOUTS)
    ok = [r.total_s for r in ours if r.error is None]
    ok_fixed = [r.total_s for r in fixed if r.error is None]
    median = statistics.median(ok) if ok else float("nan")
    median_fixed = statistics.median(ok_fixed) if ok_fixed else float("nan")
    return [
        {
            "figure": f"mission round trip, {WAYPOINTS} waypoints, 30 % loss each way (median)",
            "value": median,
            "unit": f"s ({len(ok)}/{len(ours)} ok, max {max(ok, default=float('nan')):.1f} s)",
            "target": "10/10 ok, median <= 15 s",
            "baseline": median_fixed,
            "ratio": median_fixed / median if ok else float("nan"),
        }
    ]


def describe(results: list[RoundTrip]) -> str:
    ok = [r for r in results if r.error is None]
    lines = [
        f"{i + 1:2d}  upload {r.upload_s:6.2f} s  download {r.download_s:6.2f} s  "
        f"total {r.total_s:6.2f} s  {r.error or 'ok'}"
        for i, r in enumerate(results)
    ]
    if ok:
        totals = sorted(r.total_s for r in ok)
        median = statistics.median(totals)
        lines.append(
            f"{len(ok)}/{len(results)} round trips succeeded; median {median:.2f} s, "
            f"min {totals[0]:.2f} s, max {totals[-1]:.2f} s"
        )
    else:
        lines.append(f"0/{len(results)} round trips succeeded")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    spec = ImpairSpec(loss=0.3, dup=0.05, reorder=0.05, seed=args.seed)
    results, summary = measure(args.rounds, spec)
    print(describe(results))
    print(summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
