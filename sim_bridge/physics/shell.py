"""`selos-bridge physics`: the scenario's Girona 500 as ArduPilot's JSON physics, over UDP.

The thin shell around `lockstep`: it owns the socket, the wall clock (for its statistics
only: the vehicle's time is the frames'), the signals and the MCAP log. ArduSub's SITL
(`--model JSON:127.0.0.1`) sends each frame to the port (9002 by default) and waits for the
reply, which goes back to the address the frame came from; nothing but SIGINT or SIGTERM
ends the loop (a datagram that is not a servo packet is counted and ignored).

The log (`--log RUN.mcap`, log time = physics time, `serve`'s topics where they agree):

| topic | rate | content |
|---|---|---|
| `/run/info` | once | scenario, vehicle limits, origin |
| `/sim/state` | 50 Hz | ground truth at a frame's start, its forces (`sim_state_message`) |
| `/vehicle/pose`, `/vehicle/location` | 10 Hz | ground truth as Foxglove pose / fix |
| `/physics/thrusters` | 50 Hz | PWM and thrust of motors 1-3, the vertical force |
| `/physics/stats` | 0.1 Hz, at exit | frames, resent frames, restarts, rejected datagrams, rate |

A restart of ArduPilot starts the vehicle again at the scenario's start: the log's times
then start again from 0.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from companion.cliutil import stop_on_signals
from companion.errors import ConfigError, LogError
from companion.logs.messages import location_message, pose_message
from companion.logs.writer import LogWriter
from companion.missions.geodesy import geodetic_from_ned
from sim_bridge.physics.lockstep import Exchange, LockStep, PhysicsConfig
from sim_bridge.physics.protocol import Rejection
from sim_bridge.sim.closedloop import sim_state_message
from sim_bridge.sim.navnoise import NoiseModel
from sim_bridge.sim.scenario import Scenario, load_scenario

PROG: Final = "selos-bridge physics"
DEFAULT_HOST: Final = "127.0.0.1"
DEFAULT_PORT: Final = 9002
#: Ground truth logging rates (physics time) [Hz], as `serve`'s.
SIM_STATE_RATE_HZ: Final = 50.0
POSE_RATE_HZ: Final = 10.0
STATS_INTERVAL_S: Final = 10.0
#: Longest wait for a datagram before the stop flag is looked at again (wall) [s].
POLL_S: Final = 0.1
#: Larger than either servo packet: a longer datagram is read whole and rejected.
RECV_BYTES: Final = 2048
NS_PER_S: Final = 1_000_000_000

_THRUSTERS_SCHEMA: Final = {
    "title": "selos.PhysicsThrusters",
    "description": "ArduSub's servo outputs to motors 1-3 (SimpleROV-3) and their thrust",
    "type": "object",
    "properties": {
        "t_s": {"type": "number", "description": "physics time at the frame's start [s]"},
        "pwm_us": {"type": "array", "items": {"type": "integer"}, "description": "motors 1-3"},
        "thrust_n": {"type": "array", "items": {"type": "number"}, "description": "motors 1-3"},
        "tau_z_n": {"type": "number", "description": "vertical force, down positive [N]"},
    },
    "required": ["t_s", "pwm_us", "thrust_n", "tau_z_n"],
}
_STATS_SCHEMA: Final = {
    "title": "selos.PhysicsStats",
    "description": "Lock-step counters and the exchange rate",
    "type": "object",
    "properties": {
        "t_s": {"type": "number", "description": "physics time [s]"},
        "frames_per_s": {"type": "number", "description": "frames answered per wall second"},
        "real_time_factor": {"type": "number", "description": "physics time / wall time"},
    },
}


@dataclass(frozen=True, slots=True)
class PhysicsOptions:
    """What `physics` runs, besides the scenario (None: no log; noise None: exact)."""

    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    log_path: Path | None = None
    noise_seed: int | None = None
    water_speed: bool = False


def physics_config(scenario: Scenario, options: PhysicsOptions) -> PhysicsConfig:
    noise = NoiseModel() if options.noise_seed is not None else None
    return PhysicsConfig(
        vehicle=scenario.vehicle,
        initial=scenario.initial,
        current=scenario.current,
        noise=noise,
        noise_seed=options.noise_seed or 0,
        water_speed=options.water_speed,
    )


class PhysicsServer:
    """The socket, the lock-step physics and the log (module docstring). `sock`: an already
    bound UDP socket (tests bind port 0); else one is bound to the options' address."""

    def __init__(
        self, scenario: Scenario, options: PhysicsOptions, sock: socket.socket | None = None
    ) -> None:
        self.scenario = scenario
        self.options = options
        self.lockstep = LockStep(physics_config(scenario, options))
        self._log: LogWriter | None = None
        self.send_errors = 0
        self._wall_first_s: float | None = None
        self._wall_last_s = 0.0
        self._t_first_s = 0.0
        self._frames_timed = 0  # frames answered since `_wall_first_s`, for the rate
        self._next_sample_s = 0.0
        self._samples = 0
        self._next_stats_s = STATS_INTERVAL_S
        self._closed = False
        if sock is None:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                sock.bind((options.host, options.port))
            except OSError as exc:
                sock.close()
                raise ConfigError(
                    f"--port: cannot bind {options.host}:{options.port}: {exc.strerror or exc}"
                ) from None
        self.sock = sock
        try:
            if options.log_path is not None:
                self._open_log(options.log_path)
        except BaseException:
            self.close()
            raise

    @property
    def address(self) -> tuple[str, int]:
        host, port = self.sock.getsockname()[:2]
        return str(host), int(port)

    def _open_log(self, path: Path) -> None:
        sc = self.scenario
        try:
            self._log = LogWriter(
                path,
                metadata={"source": PROG, "scenario": sc.name, "scenario_file": str(sc.source)},
            )
        except LogError as exc:
            raise ConfigError(f"--log: {exc}") from None
        self._log.write(
            "/run/info",
            0,
            {
                "scenario": sc.name,
                "vehicle": sc.vehicle_name,
                "tau_x_max_n": sc.vehicle.tau_x_max_n,
                "tau_n_max_nm": sc.vehicle.tau_n_max_nm,
                "origin_lat_deg": sc.origin_lat_deg,
                "origin_lon_deg": sc.origin_lon_deg,
                "source": PROG,
            },
        )
        self._log.register("/physics/thrusters", "selos.PhysicsThrusters", _THRUSTERS_SCHEMA)
        self._log.register("/physics/stats", "selos.PhysicsStats", _STATS_SCHEMA)

    def close(self) -> None:
        """Close the log (complete and readable) and the socket; idempotent."""
        if self._closed:
            return
        self._closed = True
        log = self._log
        if log is not None:
            try:
                log.write("/physics/stats", self._t_ns(self.lockstep.t_s), self.stats())
            finally:
                log.close()
        self.sock.close()

    def __enter__(self) -> PhysicsServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- the loop ------------------------------------------------------------------------------

    def serve(
        self, should_stop: Callable[[], bool], clock: Callable[[], float] = time.monotonic
    ) -> None:
        """Answer frames until `should_stop()`."""
        sock = self.sock
        handle = self.lockstep.handle
        recvfrom = sock.recvfrom
        sendto = sock.sendto
        log = self._log is not None
        # PERFORMANCE_NOTE: once frames come, a blocking read without a timeout (CPython polls
        # before each read with one): a system call per frame less, at thousands of frames per
        # second. A signal wakes it (`wake`: an empty datagram, not counted); until the first
        # frame the stop is looked at every POLL_S.
        sock.settimeout(POLL_S)
        waiting = True
        while not should_stop():
            try:
                data, peer = recvfrom(RECV_BYTES)
            except TimeoutError:
                continue
            except OSError:
                self.send_errors += 1  # an ICMP error reported on the socket: carry on
                continue
            if not data:
                continue  # `wake`
            if waiting:
                waiting = False
                sock.settimeout(None)
            out = handle(data)
            if isinstance(out, Rejection):
                continue
            try:
                sendto(out.reply, peer)
            except OSError:
                self.send_errors += 1
            now = clock()
            if self._wall_first_s is None or out.restarted:
                self._wall_first_s = now
                self._t_first_s = out.t_start_s
                self._frames_timed = 0
            self._wall_last_s = now
            self._frames_timed += out.stepped
            if log and out.stepped:
                self._log_frame(out)

    def wake(self) -> None:
        """Make a blocked read return (from a signal handler: the loop then sees its stop)."""
        with contextlib.suppress(OSError):  # closed already: the loop has ended
            self.sock.sendto(b"", self.address)

    def _t_ns(self, t_s: float) -> int:
        return round(t_s * NS_PER_S)

    def _log_frame(self, out: Exchange) -> None:
        log = self._log
        assert log is not None
        if out.restarted:
            self._next_sample_s = 0.0
            self._next_stats_s = STATS_INTERVAL_S
            self._samples = 0
        t = out.t_start_s
        if t + 1e-9 < self._next_sample_s:
            return
        self._next_sample_s = (math.floor(t * SIM_STATE_RATE_HZ + 1e-6) + 1) / SIM_STATE_RATE_HZ
        s = out.start_state
        f = out.forces
        cn, ce = out.current_ned_m_s
        t_ns = self._t_ns(t)
        log.write("/sim/state", t_ns, sim_state_message(t, s, f.tau_x_n, f.tau_n_nm, cn, ce))
        motors = self.lockstep.thrusters.channels
        pwm = out.pwm_us
        log.write(
            "/physics/thrusters",
            t_ns,
            {
                "t_s": t,
                "pwm_us": [pwm[c] if c < len(pwm) else 0 for c in motors],
                "thrust_n": list(f.thrust_n),
                "tau_z_n": f.tau_z_n,
            },
        )
        if self._samples % round(SIM_STATE_RATE_HZ / POSE_RATE_HZ) == 0:
            sc = self.scenario
            log.write(
                "/vehicle/pose", t_ns, pose_message(t, s.north_m, s.east_m, s.down_m, s.yaw_rad)
            )
            lat, lon = geodetic_from_ned(
                s.north_m,
                s.east_m,
                origin_lat_deg=sc.origin_lat_deg,
                origin_lon_deg=sc.origin_lon_deg,
            )
            log.write("/vehicle/location", t_ns, location_message(t, lat, lon, -s.down_m))
        self._samples += 1
        if t >= self._next_stats_s:
            self._next_stats_s += STATS_INTERVAL_S
            log.write("/physics/stats", t_ns, self.stats())

    # --- statistics ------------------------------------------------------------------------------

    def stats(self) -> dict[str, Any]:
        counters = dict(self.lockstep.counters)
        wall = 0.0 if self._wall_first_s is None else self._wall_last_s - self._wall_first_s
        frames_since = max(self._frames_timed - 1, 0)  # the first frame opens the clock
        t_run = self.lockstep.t_s - self._t_first_s
        return {
            "t_s": self.lockstep.t_s,
            "frames_per_s": frames_since / wall if wall > 0 else 0.0,
            "real_time_factor": t_run / wall if wall > 0 else 0.0,
            "send_errors": self.send_errors,
            **counters,
        }

    def summary(self) -> str:
        s = self.stats()
        rejected = sum(s.get(r.value, 0) for r in Rejection)
        return (
            f"{PROG}: {s['t_s']:.1f} s of physics time, {s.get('frames', 0)} frames "
            f"({s['frames_per_s']:.0f} frames/s, {s['real_time_factor']:.1f}x real time); "
            f"{s.get('repeated', 0)} resent, {s.get('restarts', 0)} restarts, "
            f"{rejected} datagrams ignored"
        )


# --- command line -----------------------------------------------------------------------------


def add_parser(subparsers: Any) -> None:
    """Register `physics` on the `selos-bridge` sub-command parser."""
    p = subparsers.add_parser(
        "physics",
        help="the scenario's vehicle as ArduPilot's JSON physics (ArduSub SITL --model JSON)",
        description="Answer ArduPilot's JSON SITL frames with the scenario's Girona 500 "
        "(SimpleROV-3 thrusters, FRAME_CONFIG 4) until stopped (SIGINT/SIGTERM).",
    )
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument(
        "--port", type=int, default=DEFAULT_PORT, help=f"UDP port (default {DEFAULT_PORT}; 0: any)"
    )
    p.add_argument("--host", default=DEFAULT_HOST, help=f"address to bind (default {DEFAULT_HOST})")
    p.add_argument("--log", metavar="RUN.mcap", help="write an MCAP log (ground truth)")
    p.add_argument(
        "--noise-seed",
        type=int,
        metavar="N",
        help="seeded INS/DVL errors on what ArduPilot's sensors see (sim_bridge.sim.navnoise; "
        "default: the scenario's sim.noise_seed, else none)",
    )
    p.add_argument(
        "--water-speed",
        action="store_true",
        help="send the speed through the water as the JSON airspeed (a water-track sensor)",
    )
    p.set_defaults(func=run_physics)


def options_from_args(args: argparse.Namespace, scenario: Scenario) -> PhysicsOptions:
    if not 0 <= args.port <= 65535:
        raise ConfigError(f"--port: expected an integer in [0, 65535], got {args.port}")
    seed = args.noise_seed if args.noise_seed is not None else scenario.sim.noise_seed
    if seed is not None and not 0 <= seed < 2**63:
        raise ConfigError(f"--noise-seed: expected an integer in [0, 2^63), got {seed}")
    return PhysicsOptions(
        host=args.host,
        port=args.port,
        log_path=Path(args.log) if args.log else None,
        noise_seed=seed,
        water_speed=args.water_speed,
    )


def run_physics(args: argparse.Namespace) -> int:
    """The `physics` handler: 0 after a stop by signal; ConfigError for bad input."""
    scenario = load_scenario(args.scenario)
    options = options_from_args(args, scenario)
    running: list[PhysicsServer] = []  # what the signal handler wakes, once it exists

    def wake() -> None:
        for server in running:
            server.wake()

    with stop_on_signals(wake) as stop_requested, PhysicsServer(scenario, options) as server:
        running.append(server)
        host, port = server.address
        print(
            f"{PROG}: {scenario.name} on udp {host}:{port}"
            + (f", log {options.log_path}" if options.log_path else ""),
            flush=True,
        )
        server.serve(stop_requested)
        summary = server.summary()
    print(summary, flush=True)
    return 0
