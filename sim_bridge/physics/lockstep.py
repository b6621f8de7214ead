"""The physics in lock-step with ArduPilot's frames (docs/MODEL.md §13.4). Pure.

Each servo packet is one frame: the thrusters' forces of its PWM (`thrusters`) act on the
scenario's vehicle (`vehicle.forced_step`, `vehicle.rk4_step` with its constants bound: the
rigid body, hydrodynamics and heave of MODEL.md §2 and §10; the inputs held over the frame,
in RK4 steps of at most `MAX_STEP_S`) in the
scenario's current (`current.variation` included, taken at the frame's start, as `serve`
steps it) for 1 / frame_rate, and the reply is the state at the frame's end
(`protocol.state_line`). By frame_count:

| frame_count | what happens |
|---|---|
| the first seen | the vehicle starts from the scenario's start, time 0, and steps |
| last + 1 (or more: frames never seen) | one step |
| last | ArduPilot resent it (no reply for 1 s): the same reply, no step |
| below last | ArduPilot restarted: the vehicle starts again from the scenario's start |

A datagram that is no servo packet is answered with nothing and counted (`Rejection`).

With `noise` the reply carries the INS/DVL errors of `sim.navnoise` as `serve` reports them
(position, velocity over ground and heading; the gyro's yaw rate): what ArduPilot's GPS,
compass and EKF see. The specific force stays exact and the ground truth (`Exchange`) is the
vehicle's true state.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

from sim_bridge.physics.imu import ground_velocity_ned, specific_force
from sim_bridge.physics.protocol import (
    JsonState,
    Rejection,
    ServoPacket,
    parse_servo_packet,
    state_line,
)
from sim_bridge.physics.thrusters import Forces, SimpleRov3, girona500_thrusters
from sim_bridge.sim.current import CurrentModel
from sim_bridge.sim.navnoise import NavNoise, NoiseModel
from sim_bridge.sim.vehicle import MAX_STEP_S, VehicleParams, VehicleState, forced_step

#: Half-width of the central difference of a varying current's rate [s].
CURRENT_RATE_DT_S = 0.05
#: What each frame's timestamp carries beyond the last one's frame time [s]. SIM_JSON adds
#: (timestamp - last timestamp) x 1e6 to its integer microsecond clock, truncating, and a
#: difference of two doubles can fall a hair short of 2500 us: the clock would lose 1 us
#: in such frames (0.04 % at 400 Hz). 1 ns more per frame keeps every whole microsecond, so
#: ArduSub's clock (time_boot_ms) is the physics time; the timestamps run 1 ms ahead of it
#: after 10^6 frames (42 min at 400 Hz).
TIMESTAMP_BIAS_S = 1e-9


@dataclass(slots=True)  # not frozen: PERFORMANCE_NOTE
class Exchange:
    """One answered frame: the reply and the ground truth it was made from.

    PERFORMANCE_NOTE: a plain slots dataclass, one per frame (STYLE.md practice 2).

    `stepped` is False for a resent frame (the same reply again); `restarted` says the
    vehicle started again from the scenario's start at this frame. `forces` act from the
    frame's start (`t_start_s`, `start_state`, the current `current_ned_m_s` then) to its
    end (`t_s`, `state`)."""

    reply: bytes
    stepped: bool
    restarted: bool
    frame_count: int
    t_start_s: float
    t_s: float
    state: VehicleState
    start_state: VehicleState
    forces: Forces
    current_ned_m_s: tuple[float, float]
    pwm_us: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class PhysicsConfig:
    """What the lock-step physics runs: the scenario's vehicle, start and current, and the
    thrusters (`thrusters.girona500_thrusters` of the vehicle when None)."""

    vehicle: VehicleParams
    initial: VehicleState
    current: CurrentModel
    thrusters: SimpleRov3 | None = None
    noise: NoiseModel | None = None
    noise_seed: int = 0
    #: Send the speed through the water as `airspeed` (a water-track speed for ArduPilot).
    water_speed: bool = False


class LockStep:
    """The lock-step state machine (module docstring). `handle` takes a datagram."""

    def __init__(self, config: PhysicsConfig) -> None:
        self.config = config
        self.thrusters = config.thrusters or girona500_thrusters(config.vehicle)
        self._forced = forced_step(config.vehicle)
        self.counters: Counter[str] = Counter()
        self._restart()
        self._last: Exchange | None = None

    def _restart(self) -> None:
        cfg = self.config
        self.state = cfg.initial
        self.t_s = 0.0
        self.frames_since_start = 0
        self._noise = None if cfg.noise is None else NavNoise(cfg.noise, cfg.noise_seed)

    def handle(self, datagram: bytes) -> Exchange | Rejection:
        packet = parse_servo_packet(datagram)
        if isinstance(packet, Rejection):
            self.counters[packet.value] += 1
            return packet
        return self.exchange(packet)

    def exchange(self, packet: ServoPacket) -> Exchange:
        last = self._last
        restarted = False
        if last is not None:
            if packet.frame_count == last.frame_count:
                self.counters["repeated"] += 1
                return Exchange(
                    last.reply, False, False, last.frame_count, last.t_s, last.t_s,
                    last.state, last.state, last.forces, last.current_ned_m_s, last.pwm_us,
                )  # fmt: skip
            if packet.frame_count < last.frame_count:
                self.counters["restarts"] += 1
                self._restart()
                restarted = True
            elif packet.frame_count > last.frame_count + 1:
                self.counters["frames_missed"] += packet.frame_count - last.frame_count - 1
        out = self._step(packet, restarted)
        self._last = out
        self.counters["frames"] += 1
        return out

    def _step(self, packet: ServoPacket, restarted: bool) -> Exchange:
        cfg = self.config
        current = cfg.current
        forces = self.thrusters.forces(packet.pwm_us)
        tx, tn, tz = forces.tau_x_n, forces.tau_n_nm, forces.tau_z_n
        dt = 1.0 / packet.frame_rate_hz
        t0 = self.t_s
        start = self.state
        current_start = cn, ce = current.ned_at(t0)
        n = 1 if dt <= MAX_STEP_S else math.ceil(dt / MAX_STEP_S - 1e-9)
        h = dt / n
        north, east = start.north_m, start.east_m
        y, u, v, r, z, w = (
            start.yaw_rad, start.u_r_m_s, start.v_r_m_s, start.r_rad_s, start.down_m, start.w_m_s
        )  # fmt: skip
        step = self._forced
        for _ in range(n):
            dn, de, y, u, v, r, z, w, du, dv, dw = step(y, u, v, r, z, w, tx, tn, tz, cn, ce, h)
            north += dn
            east += de
        s = VehicleState(north, east, y, u, v, r, z, w)
        t1 = t0 + dt
        self.state = s
        self.t_s = t1
        self.frames_since_start += 1
        current_rate = (0.0, 0.0)
        if current.varies:
            # the current at the frame's end and its rate, for the IMU (ArduPilot reads the
            # state at t1; the dynamics held the frame's start value, as `serve` does)
            cn, ce = current.ned_at(t1)
            early = max(t1 - CURRENT_RATE_DT_S, 0.0)
            ahead = current.ned_at(t1 + CURRENT_RATE_DT_S)
            behind = current.ned_at(early)
            span = t1 + CURRENT_RATE_DT_S - early
            current_rate = ((ahead[0] - behind[0]) / span, (ahead[1] - behind[1]) / span)
        accel = specific_force(y, u, v, r, du, dv, dw, current_rate)
        stamp = t1 + TIMESTAMP_BIAS_S * self.frames_since_start
        reply = state_line(self._reported(t1, stamp, s, (cn, ce), (0.0, 0.0, r), accel))
        return Exchange(
            reply, True, restarted, packet.frame_count, t0, t1, s, start, forces,
            current_start, packet.pwm_us,
        )  # fmt: skip

    def _reported(
        self,
        t_s: float,
        timestamp_s: float,
        s: VehicleState,
        current: tuple[float, float],
        gyro: tuple[float, float, float],
        accel: tuple[float, float, float],
    ) -> JsonState:
        vn, ve, vd = ground_velocity_ned(s, current)
        north, east, yaw = s.north_m, s.east_m, s.yaw_rad
        water = math.hypot(s.u_r_m_s, s.v_r_m_s) if self.config.water_speed else None
        noise = self._noise
        if noise is not None:
            e = noise.error_at(t_s)
            north += e.north_m
            east += e.east_m
            vn += e.vel_north_m_s
            ve += e.vel_east_m_s
            yaw = math.atan2(math.sin(yaw + e.yaw_rad), math.cos(yaw + e.yaw_rad))
            gyro = (gyro[0], gyro[1], gyro[2] + e.yaw_rate_rad_s)
            if water is not None:
                water = max(water + e.water_speed_m_s, 0.0)
        return JsonState(
            timestamp_s=timestamp_s,
            gyro_rad_s=gyro,
            accel_body_m_s2=accel,
            position_ned_m=(north, east, s.down_m),
            velocity_ned_m_s=(vn, ve, vd),
            attitude_rad=(0.0, 0.0, yaw),
            airspeed_m_s=water,
        )

    @property
    def last(self) -> Exchange | None:
        return self._last
