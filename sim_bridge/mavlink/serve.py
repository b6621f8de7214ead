"""`selos-bridge serve`: the simulated Girona 500 and its autopilot as an ArduSub over MAVLink.

The thin shell around the pure cores (`ardusub`, `mission`, `control`,
`telemetry`, `params`): it owns the sockets (`link`), the wire translation
(`codec`), the clock and the MCAP log.

The loop. The vehicle's time advances in physics steps of `scenario.sim.step_s`, paced at
`--speedup` times the wall clock (`time.monotonic`). Each pass runs the steps that are due,
reads every link (non-blocking), handles what arrived at the current vehicle time, sends the
telemetry that is due, then sleeps in `select` until the next step is due but at least
`MIN_PASS_S` (so steps are batched at high speedups) and at most `MAX_PASS_S`, waking early
when a datagram arrives.
A pass runs at most `MAX_VEHICLE_PER_PASS_S` of vehicle time, so telemetry and setpoints
flow at their vehicle-time rates even while catching up. If the machine cannot keep up, the
backlog is capped (`MAX_LAG_S` of wall time, `MAX_LAG_VEHICLE_S` of vehicle time) rather
than run in a burst; the closing summary reports the speedup achieved.

The log (`--log RUN.mcap`, log time = vehicle time):

| topic | rate | content |
|---|---|---|
| `/run/info` | once | scenario, vehicle limits, origin, step |
| `/sim/state` | 50 Hz | ground truth (`closedloop.sim_state_message`) |
| `/vehicle/pose`, `/vehicle/location` | 10 Hz | ground truth as Foxglove pose / fix |
| `/mission/path` | on change | uploaded waypoints; at AUTO start the path (vehicle first) |
| `/guidance/state` | guidance rate | AUTO's LLOS guidance |
| `/mavlink/raw` | every frame | in and out, per link (channel metadata) |
| `/bridge/stats` | 0.1 Hz, at exit | counters (dropped setpoints, bad frames, ...), speedup |

SIGINT and SIGTERM stop the loop; the log is then closed and complete.
"""

from __future__ import annotations

import argparse
import math
import select
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

from companion.cliutil import stop_on_signals
from companion.errors import ConfigError, LogError
from companion.logs.messages import guidance_message, location_message, path_message, pose_message
from companion.logs.writer import LogWriter
from companion.mavlink.signing import SignatureChecker
from companion.missions.geodesy import geodetic_from_ned
from companion.typed_yaml import signing_key_from_text
from sim_bridge.mavlink.ardusub import VehicleCore
from sim_bridge.mavlink.ardusub_state import VehicleOptions
from sim_bridge.mavlink.codec import Decoded, FrameDecoder, new_mavlink, targets, to_event
from sim_bridge.mavlink.encode import Outgoing, encode_reply, encode_telemetry
from sim_bridge.mavlink.link import LinkKind, LinkSpec, Router, UdpLink, parse_link_url
from sim_bridge.mavlink.telemetry import Msg, Telemetry
from sim_bridge.mavlink.types import VEHICLE_COMPID, VEHICLE_SYSID, Peer, Reply, SendMessage
from sim_bridge.sim.navnoise import NoiseModel
from sim_bridge.sim.scenario import Scenario, load_scenario

PROG: Final = "selos-bridge serve"
DEFAULT_LINK: Final = "udpin:127.0.0.1:14550"
NS_PER_S: Final = 1_000_000_000
#: Ground truth logging rates (vehicle time).
SIM_STATE_RATE_HZ: Final = 50.0
POSE_RATE_HZ: Final = 10.0
STATS_INTERVAL_S: Final = 10.0
#: Shortest wall time between two loop passes when idle: batches steps at high speedups.
MIN_PASS_S: Final = 0.002
#: Longest sleep between two passes (wall): signals, wall-clock heartbeats and mission
#: timeouts are served at least this often, however slow the vehicle time runs.
MAX_PASS_S: Final = 0.05
#: Most wall time of physics run in one pass before the links are served again.
MAX_PHYSICS_PER_PASS_S: Final = 0.02
#: Most vehicle time run in one pass: telemetry goes out and setpoints come in at least
#: this often in vehicle time, so a batch can never swallow a 20 Hz sample or run the
#: vehicle on a stale setpoint for long, however far behind the loop is.
MAX_VEHICLE_PER_PASS_S: Final = 0.02
#: Wall-clock backlog beyond which the pacing clock is moved instead of catching up.
MAX_LAG_S: Final = 0.25
#: Vehicle-time backlog beyond which the pacing clock is moved instead of catching up (at
#: high speedups, where `MAX_LAG_S` of wall time would be a long stretch of vehicle time).
#: Catching up still serves the links every `MAX_VEHICLE_PER_PASS_S`, so the companion keeps
#: seeing telemetry and answering it; this bounds how long it sees it faster than asked.
MAX_LAG_VEHICLE_S: Final = 5.0
#: Heartbeats go out at least this often in wall time, whatever the speedup.
HEARTBEAT_WALL_S: Final = 1.0
#: Cost of one physics step assumed before it is measured (s).
_STEP_COST_GUESS_S: Final = 20e-6
#: MAVLink signing epoch (2015-01-01 00:00:00 UTC) in Unix seconds; timestamps are 10 us.
SIGNING_EPOCH_S: Final = 1420070400
SIGNING_UNITS_PER_S: Final = 100_000
MAX_SPEEDUP: Final = 1000.0
#: Why `SignatureChecker` refuses a frame (its decoder's counter names).
SIGNING_REFUSALS: Final = ("unsigned", "bad_signature", "replayed")


@dataclass(frozen=True, slots=True)
class ServeOptions:
    """What `serve` runs, besides the scenario.

    | name | unit | meaning |
    |---|---|---|
    | links | - | the links, in order (link index = position) |
    | speedup | 1 | vehicle time per wall time |
    | log_path | - | MCAP log (None: none) |
    | duration_s | s | stop after this much vehicle time (None: until stopped) |
    | vehicle | - | `VehicleOptions` (noise, EKF delay) |
    | signing_key | - | 32-byte MAVLink 2 signing key for every link (None: unsigned) |
    """

    links: tuple[LinkSpec, ...]
    speedup: float = 1.0
    log_path: Path | None = None
    duration_s: float | None = None
    vehicle: VehicleOptions = field(default_factory=VehicleOptions)
    signing_key: bytes | None = None

    def __post_init__(self) -> None:
        if not self.links:
            raise ConfigError("serve: at least one --link is needed")
        if not (math.isfinite(self.speedup) and 0.0 < self.speedup <= MAX_SPEEDUP):
            raise ConfigError(
                f"--speedup: expected a number in (0, {MAX_SPEEDUP:g}], got {self.speedup!r}"
            )
        if self.duration_s is not None and not (
            math.isfinite(self.duration_s) and self.duration_s > 0
        ):
            raise ConfigError(f"--duration: expected a number > 0, got {self.duration_s!r}")
        if self.signing_key is not None and len(self.signing_key) != 32:
            raise ConfigError("--signing-key: the key must be 32 bytes")


class _Channel:
    """One link with its codec, decoder and heartbeat clock."""

    def __init__(self, index: int, link: UdpLink, signing_key: bytes | None) -> None:
        self.index = index
        self.link = link
        self.mav = new_mavlink(VEHICLE_SYSID, VEHICLE_COMPID)  # outgoing: sequence, signing
        checker = None
        if signing_key is not None:
            stamp = round((time.time() - SIGNING_EPOCH_S) * SIGNING_UNITS_PER_S)
            signing = self.mav.signing
            signing.secret_key = signing_key
            signing.sign_outgoing = True
            signing.link_id = index & 0xFF
            signing.timestamp = stamp
            checker = SignatureChecker(signing_key, stamp)
        self.decoder = FrameDecoder(new_mavlink(VEHICLE_SYSID, VEHICLE_COMPID), checker)
        self.last_heartbeat_wall_s = -math.inf


class Bridge:
    """The running vehicle: links, vehicle core, clock and log (see the module docstring)."""

    def __init__(self, scenario: Scenario, options: ServeOptions) -> None:
        self.scenario = scenario
        self.options = options
        log_wanted = options.log_path is not None
        vehicle_options = options.vehicle
        if log_wanted and not vehicle_options.keep_guidance:
            vehicle_options = VehicleOptions(
                ekf_delay_s=vehicle_options.ekf_delay_s,
                noise=vehicle_options.noise,
                noise_seed=vehicle_options.noise_seed,
                keep_guidance=True,
            )
        self.vehicle = VehicleCore(scenario, vehicle_options)
        self.router = Router(VEHICLE_SYSID, VEHICLE_COMPID)
        self.counters: Counter[str] = Counter()
        self.channels: list[_Channel] = []
        self._log: LogWriter | None = None
        try:
            for i, spec in enumerate(options.links):
                self.channels.append(_Channel(i, UdpLink(spec), options.signing_key))
            if options.log_path is not None:
                self._open_log(options.log_path)
        except BaseException:
            self.close()
            raise
        h = scenario.sim.step_s
        self._sample_every = max(1, round(1.0 / (SIM_STATE_RATE_HZ * h)))
        self._pose_every = max(1, round(SIM_STATE_RATE_HZ / POSE_RATE_HZ))
        self._samples_logged = 0
        self._path_revision = self.vehicle.path_revision
        self._next_stats_s = STATS_INTERVAL_S
        self._step_cost_s = _STEP_COST_GUESS_S
        self._wall_start_s = 0.0
        self._sim_start_s = 0.0
        self._wall_end_s: float | None = None
        self._closed = False

    # --- lifecycle ---------------------------------------------------------------------------

    def _open_log(self, path: Path) -> None:
        sc = self.scenario
        try:
            self._log = LogWriter(
                path,
                metadata={
                    "source": PROG,
                    "scenario": sc.name,
                    "scenario_file": str(sc.source),
                    "links": " ".join(spec.url for spec in self.options.links),
                    "speedup": f"{self.options.speedup:g}",
                },
            )
        except LogError as exc:
            raise ConfigError(f"--log: {exc}") from None
        self._log.write(
            "/run/info",
            0,
            {
                "scenario": sc.name,
                "vehicle": sc.vehicle_name,
                "auto_law": "llos",
                "auto_sideslip": False,
                "tau_x_max_n": sc.vehicle.tau_x_max_n,
                "tau_n_max_nm": sc.vehicle.tau_n_max_nm,
                "origin_lat_deg": sc.origin_lat_deg,
                "origin_lon_deg": sc.origin_lon_deg,
                "step_s": sc.sim.step_s,
                "guidance_rate_hz": sc.sim.guidance_rate_hz,
                "source": PROG,
            },
        )
        self._log.register("/bridge/stats", "selos.BridgeStats", _STATS_SCHEMA)

    def close(self) -> None:
        """Close the log (complete and readable) and the sockets; idempotent."""
        if getattr(self, "_closed", False):
            return
        self._closed = True
        log = self._log
        if log is not None:
            try:
                self._log_stats()
            finally:
                log.close()
        for ch in self.channels:
            ch.link.close()

    def __enter__(self) -> Bridge:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def t_ns(self) -> int:
        return round(self.vehicle.t_s * NS_PER_S)

    # --- the loop ------------------------------------------------------------------------------

    def run(
        self, should_stop: Callable[[], bool], clock: Callable[[], float] = time.monotonic
    ) -> None:
        """Serve until `should_stop()` or the duration has run out."""
        h = self.scenario.sim.step_s
        speedup = self.options.speedup
        duration = self.options.duration_s
        vehicle = self.vehicle
        wall0 = clock()
        sim0 = vehicle.t_s
        self._wall_start_s = wall0
        self._sim_start_s = sim0
        fds = [ch.link.fileno() for ch in self.channels]
        while not should_stop():
            now = clock()
            due_sim = sim0 + (now - wall0) * speedup
            behind = math.floor((due_sim - vehicle.t_s) / h + 1e-9)
            if duration is not None:
                behind = min(behind, max(0, math.ceil((duration - vehicle.t_s) / h - 1e-9)))
            lag_steps = round(min(MAX_LAG_S * speedup, MAX_LAG_VEHICLE_S) / h)
            if behind > lag_steps + 1:
                # Cannot keep up: drop the backlog, keep the pace from here.
                self.counters["lag_rebases"] += 1
                wall0 += (behind - lag_steps) * h / speedup
                behind = lag_steps
            max_steps = max(
                1,
                min(
                    int(MAX_PHYSICS_PER_PASS_S / self._step_cost_s),
                    round(MAX_VEHICLE_PER_PASS_S / h),
                ),
            )
            n = min(behind, max_steps)
            if n > 0:
                started = clock()
                replies, samples = vehicle.advance(
                    n, sample_every=self._sample_every if self._log else 0
                )
                spent = clock() - started
                self._step_cost_s = 0.9 * self._step_cost_s + 0.1 * max(spent / n, 1e-7)
                self._dispatch(replies)
                if samples:
                    self._log_samples(samples)
            self._serve_links(clock())
            if duration is not None and vehicle.t_s >= duration - 0.5 * h:
                break
            next_step_wall = wall0 + (vehicle.t_s + h - sim0) / speedup
            timeout = min(max(next_step_wall - clock(), MIN_PASS_S), MAX_PASS_S)
            held = [t for t in (ch.link.next_due_s() for ch in self.channels) if t is not None]
            if held:  # a bad radio's datagrams (`--link URL?loss=...`) go out when due
                timeout = min(timeout, max(min(held) - clock(), 0.0))
            if behind > n:
                timeout = 0.0
            if timeout > 0.0:
                select.select(fds, [], [], timeout)
        self._wall_end_s = clock()

    def achieved_speedup(self) -> float:
        """Vehicle time run per wall time, over the last `run`."""
        end = self._wall_end_s if self._wall_end_s is not None else time.monotonic()
        wall = end - self._wall_start_s
        return (self.vehicle.t_s - self._sim_start_s) / wall if wall > 0 else 0.0

    # --- I/O -----------------------------------------------------------------------------------

    def _serve_links(self, wall_s: float) -> None:
        for ch in self.channels:
            for datagram in ch.link.receive():
                for decoded in ch.decoder.decode_datagram(datagram):
                    self._on_frame(ch, decoded, wall_s)
        self._dispatch(self.vehicle.poll(wall_s))
        self._send_telemetry(wall_s)
        self._check_path()
        if self._log is not None and self.vehicle.t_s >= self._next_stats_s:
            self._next_stats_s += STATS_INTERVAL_S
            self._log_stats()

    def _on_frame(self, ch: _Channel, dec: Decoded, wall_s: float) -> None:
        if self._log is not None:
            self._log.write_mavlink(self.t_ns, dec.raw, "in", ch.link.name)
        sysid, compid = dec.sysid, dec.compid
        if (sysid, compid) == (VEHICLE_SYSID, VEHICLE_COMPID):
            self.counters["own_id_received"] += 1  # a loop, or a peer using our identity
            return
        self.router.learn(ch.index, sysid, compid)
        target_system, target_component = targets(dec.msg)
        local, forward = self.router.route(ch.index, target_system, target_component)
        for j in forward:
            self._send_raw(self.channels[j], dec.raw)
            self.counters["forwarded"] += 1
        if not local:
            if not forward:
                self.counters["misaddressed"] += 1
            return
        event = to_event(dec.msg)
        if event is None:
            self.counters["ignored_messages"] += 1
            return
        replies = self.vehicle.handle(event, Peer(ch.index, sysid, compid), wall_s)
        self._dispatch(replies)

    def _dispatch(self, replies: list[Reply]) -> None:
        telemetry: Telemetry | None = None
        for reply in replies:
            if telemetry is None and isinstance(reply.body, SendMessage):
                telemetry = self.vehicle.telemetry()
            out = encode_reply(reply, telemetry)
            if out is None:  # pragma: no cover (a SendMessage always gets its snapshot)
                continue
            if reply.to is None:
                for ch in self.channels:
                    self._send(ch, out)
            elif 0 <= reply.to.link < len(self.channels):
                self._send(self.channels[reply.to.link], out)

    def _send_telemetry(self, wall_s: float) -> None:
        telemetry: Telemetry | None = None
        for ch in self.channels:
            if ch.link.peer is None:
                continue
            due = self.vehicle.telemetry_due(ch.index)
            if Msg.HEARTBEAT not in due and wall_s - ch.last_heartbeat_wall_s >= HEARTBEAT_WALL_S:
                due.append(Msg.HEARTBEAT)
            if not due:
                continue
            if telemetry is None:
                telemetry = self.vehicle.telemetry()
            for msg in due:
                if msg is Msg.HEARTBEAT:
                    ch.last_heartbeat_wall_s = wall_s
                self._send(ch, encode_telemetry(msg, telemetry))

    def _send(self, ch: _Channel, out: Outgoing) -> None:
        self._send_raw(ch, out.pack(ch.mav))

    def _send_raw(self, ch: _Channel, frame: bytes) -> None:
        if ch.link.send(frame) and self._log is not None:
            self._log.write_mavlink(self.t_ns, frame, "out", ch.link.name)

    # --- log -----------------------------------------------------------------------------------

    def _log_samples(self, samples: list[dict[str, float]]) -> None:
        sc = self.scenario
        log = self._log
        if log is None:
            return
        for msg in samples:
            t_s = msg["t_s"]
            t_ns = round(t_s * NS_PER_S)
            log.write("/sim/state", t_ns, msg)
            if self._samples_logged % self._pose_every == 0:
                log.write(
                    "/vehicle/pose",
                    t_ns,
                    pose_message(t_s, msg["north_m"], msg["east_m"], msg["down_m"], msg["yaw_rad"]),
                )
                lat, lon = geodetic_from_ned(
                    msg["north_m"],
                    msg["east_m"],
                    origin_lat_deg=sc.origin_lat_deg,
                    origin_lon_deg=sc.origin_lon_deg,
                )
                log.write(
                    "/vehicle/location", t_ns, location_message(t_s, lat, lon, -msg["down_m"])
                )
            self._samples_logged += 1
        for out, depth_m, depth_cmd_m in self.vehicle.drain_guidance():
            log.write(
                "/guidance/state",
                round(out.t_s * NS_PER_S),
                guidance_message(out, "llos", depth_m=depth_m, depth_cmd_m=depth_cmd_m),
            )

    def _check_path(self) -> None:
        vehicle = self.vehicle
        if vehicle.path_revision == self._path_revision:
            return
        self._path_revision = vehicle.path_revision
        if self._log is None:
            return
        sc = self.scenario
        self._log.write(
            "/mission/path",
            self.t_ns,
            path_message(
                vehicle.path_ne_m,
                origin_lat_deg=sc.origin_lat_deg,
                origin_lon_deg=sc.origin_lon_deg,
            ),
        )

    def signing_refused(self) -> dict[str, int]:
        """Frames refused for their signature, all links: unsigned, bad_signature, replayed
        (empty without `--signing-key`)."""
        if self.options.signing_key is None:
            return {}
        return {
            reason: sum(ch.decoder.counters[reason] for ch in self.channels)
            for reason in SIGNING_REFUSALS
        }

    def stats(self) -> dict[str, Any]:
        return {
            "t_s": self.vehicle.t_s,
            "speedup_target": self.options.speedup,
            "speedup_achieved": self.achieved_speedup(),
            "bridge": dict(self.counters),
            "signing_refused": self.signing_refused(),
            **{k: v for k, v in self.vehicle.stats().items() if k != "t_s"},
            "links": {
                ch.link.name: {**dict(ch.link.counters), **dict(ch.decoder.counters)}
                for ch in self.channels
            },
        }

    def _log_stats(self) -> None:
        if self._log is not None:
            self._log.write("/bridge/stats", self.t_ns, self.stats())

    def summary(self) -> str:
        s = self.stats()
        dropped = sum(s["setpoints_dropped"].values())
        bad = sum(
            c.get("bad_frames", 0) + c.get("truncated", 0) + c.get("unknown_ids", 0)
            for c in s["links"].values()
        )
        refused = s["signing_refused"]
        signing = (
            f", {sum(refused.values())} frames refused by signing ("
            + ", ".join(f"{n} {reason.replace('_', ' ')}" for reason, n in refused.items())
            + ")"
            if refused
            else ""
        )
        return (
            f"{PROG}: {self.vehicle.t_s:.1f} s of vehicle time at {s['speedup_achieved']:.2f}x "
            f"(asked {self.options.speedup:g}x); {dropped} setpoints dropped, "
            f"{bad} bad frames ignored{signing}"
        )


_STATS_SCHEMA: Final = {
    "title": "selos.BridgeStats",
    "description": "Bridge counters: links, decoder, vehicle, mission protocol, speedup",
    "type": "object",
    "properties": {
        "t_s": {"type": "number", "description": "vehicle time [s]"},
        "speedup_target": {"type": "number", "description": "--speedup"},
        "speedup_achieved": {"type": "number", "description": "vehicle time / wall time"},
        "signing_refused": {
            "type": "object",
            "description": "frames refused for their signature, all links (--signing-key)",
            "properties": {
                r: {"type": "integer"} for r in ("unsigned", "bad_signature", "replayed")
            },
        },
    },
}


# --- command line -----------------------------------------------------------------------------


def add_parser(subparsers: Any) -> None:
    """Register `serve` on the `selos-bridge` sub-command parser."""
    p = subparsers.add_parser(
        "serve",
        help="the simulated vehicle as an ArduSub autopilot over MAVLink/UDP",
        description="Run the scenario's vehicle and autopilot as a MAVLink 2 ArduSub "
        "(sysid 1, compid 1) until stopped (SIGINT/SIGTERM).",
    )
    configure_parser(p)
    p.set_defaults(func=run_serve)


def configure_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument(
        "--link",
        action="append",
        metavar="URL",
        help=f"udpin:HOST:PORT or udpout:HOST:PORT, optionally ?loss=P&dup=P&reorder=P&"
        f"delay_ms=MS&seed=N (a bad radio); repeat for several (default {DEFAULT_LINK})",
    )
    p.add_argument(
        "--speedup", type=float, default=1.0, metavar="X", help="vehicle time / wall time"
    )
    p.add_argument("--log", metavar="RUN.mcap", help="write an MCAP log")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S s of vehicle time")
    p.add_argument(
        "--noise-seed",
        type=int,
        metavar="N",
        help="seeded INS/DVL sensor noise on telemetry (sim_bridge.sim.navnoise; default: the "
        "scenario's sim.noise_seed, else none)",
    )
    p.add_argument(
        "--ekf-delay",
        type=float,
        default=0.0,
        metavar="S",
        help="no position estimate for the first S s (GUIDED/AUTO refused), like ArduSub SITL",
    )
    p.add_argument(
        "--signing-key",
        metavar="KEY",
        help="MAVLink 2 signing on every link: 64 hex digits, or a passphrase (SHA-256)",
    )


def options_from_args(args: argparse.Namespace) -> ServeOptions:
    links = tuple(parse_link_url(url) for url in (args.link or [DEFAULT_LINK]))
    if args.noise_seed is not None and not 0 <= args.noise_seed < 2**63:
        raise ConfigError(f"--noise-seed: expected an integer in [0, 2^63), got {args.noise_seed}")
    noise = NoiseModel() if args.noise_seed is not None else None
    if not (math.isfinite(args.ekf_delay) and args.ekf_delay >= 0.0):
        raise ConfigError(f"--ekf-delay: expected a number >= 0, got {args.ekf_delay!r}")
    return ServeOptions(
        links=links,
        speedup=args.speedup,
        log_path=Path(args.log) if args.log else None,
        duration_s=args.duration,
        vehicle=VehicleOptions(
            ekf_delay_s=args.ekf_delay,
            noise=noise,
            noise_seed=args.noise_seed or 0,
            keep_guidance=bool(args.log),
        ),
        signing_key=signing_key_from_text(args.signing_key) if args.signing_key else None,
    )


def run_serve(args: argparse.Namespace) -> int:
    """The `serve` handler: 0 after a normal stop; ConfigError for bad input."""
    scenario = load_scenario(args.scenario)
    if args.noise_seed is None and scenario.sim.noise_seed is not None:
        args.noise_seed = scenario.sim.noise_seed  # the scenario's `sim.noise_seed`
    options = options_from_args(args)
    with stop_on_signals() as stop_requested, Bridge(scenario, options) as bridge:
        for ch in bridge.channels:
            host, port = ch.link.local_address
            kind = ch.link.spec.kind
            where = f"bound {host}:{port}" if kind is LinkKind.UDPIN else f"from {host}:{port}"
            print(f"{PROG}: link {ch.index} {ch.link.name} ({where})", flush=True)
        print(
            f"{PROG}: {scenario.name} ready, speedup {options.speedup:g}x"
            + (f", log {options.log_path}" if options.log_path else ""),
            flush=True,
        )
        bridge.run(stop_requested)
        summary = bridge.summary()
    print(summary, flush=True)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m sim_bridge.mavlink.serve ...` (the same options as `selos-bridge serve`)."""
    from companion.cliutil import Parser, run_main

    def build() -> argparse.ArgumentParser:
        parser = Parser(prog=PROG, description=__doc__.splitlines()[0])
        configure_parser(parser)
        parser.set_defaults(func=run_serve)
        return parser

    return run_main(PROG, build, argv)


if __name__ == "__main__":
    sys.exit(main())
