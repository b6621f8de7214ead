"""The lock-step physics: frames, resends, restarts, rejections, and the same vehicle as
`serve`'s (docs/MODEL.md §13.4). The packets come from `protocol.servo_packet`, a stand-in
for ArduPilot (unit tests; the opt-in tests in test_ardusub_json.py fly the real one)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_bridge.mavlink.ardusub import VehicleCore
from sim_bridge.physics.lockstep import Exchange, LockStep, PhysicsConfig
from sim_bridge.physics.protocol import Rejection, servo_packet
from sim_bridge.physics.shell import PhysicsOptions, physics_config
from sim_bridge.sim.current import CurrentModel
from sim_bridge.sim.navnoise import NavNoise, NoiseModel
from sim_bridge.sim.scenario import load_scenario
from sim_bridge.sim.vehicle import VehicleParams, VehicleState

NEUTRAL = (1500,) * 16


def _pwm(m1: int, m2: int, m3: int, channels: int = 16) -> tuple[int, ...]:
    return (m1, m2, m3) + (1500,) * (channels - 3)


def _physics(girona: VehicleParams, **kwargs: object) -> LockStep:
    config = {"vehicle": girona, "initial": VehicleState(down_m=2.0), "current": CurrentModel()}
    return LockStep(PhysicsConfig(**{**config, **kwargs}))  # type: ignore[arg-type]


def _run(ls: LockStep, frames: range, pwm: tuple[int, ...], rate: int = 400) -> Exchange:
    last: Exchange | None = None
    for k in frames:
        out = ls.handle(servo_packet(rate, k, pwm))
        assert isinstance(out, Exchange)
        last = out
    assert last is not None
    return last


def _line(out: Exchange) -> dict[str, object]:
    assert out.reply.startswith(b"\n") and out.reply.endswith(b"\n")
    value = json.loads(out.reply)
    assert isinstance(value, dict)
    return value


def test_each_frame_steps_one_frame_time(girona: VehicleParams) -> None:
    ls = _physics(girona)
    first = _run(ls, range(1), NEUTRAL)
    assert first.stepped and not first.restarted
    assert (first.t_start_s, first.t_s) == (0.0, 0.0025)
    assert _line(first)["timestamp"] == 0.0025 + 1e-9  # TIMESTAMP_BIAS_S
    out = _run(ls, range(1, 400), NEUTRAL)
    assert out.t_s == pytest.approx(1.0) and ls.counters["frames"] == 400
    # 50 Hz frames: 0.02 s each, in RK4 steps of at most 0.01 s
    assert _run(ls, range(400, 450), NEUTRAL, rate=50).t_s == pytest.approx(2.0)


def test_ardupilots_clock_keeps_the_physics_time(girona: VehicleParams) -> None:
    # SIM_JSON.cpp: time_now_us += (timestamp - last_timestamp) * 1e6, into a uint64
    # (truncated); time_boot_ms is that clock. With the 1 ns per frame it stays on the
    # physics time to the microsecond; the bare times t1 lose microseconds.
    ls = _physics(girona)
    clock_us = bare_us = 0
    last = bare_last = 0.0
    lost = 0
    for k in range(40000):  # 100 s
        out = ls.handle(servo_packet(400, k, NEUTRAL))
        assert isinstance(out, Exchange)
        stamp = float(_line(out)["timestamp"])  # type: ignore[arg-type]
        clock_us = math.floor(clock_us + (stamp - last) * 1e6)
        bare_us = math.floor(bare_us + (out.t_s - bare_last) * 1e6)
        last, bare_last = stamp, out.t_s
        assert clock_us == 2500 * (k + 1)
        lost = 2500 * (k + 1) - bare_us
    assert lost > 0


def test_a_resent_frame_gets_the_same_reply_and_no_step(girona: VehicleParams) -> None:
    ls = _physics(girona)
    out = _run(ls, range(10), _pwm(1900, 1900, 1500))
    again = ls.handle(servo_packet(400, 9, _pwm(1100, 1100, 1100)))  # resent (new PWM ignored)
    assert isinstance(again, Exchange) and not again.stepped
    assert again.reply == out.reply and again.t_s == out.t_s and ls.t_s == out.t_s
    assert ls.counters["repeated"] == 1 and ls.counters["frames"] == 10
    nxt = _run(ls, range(10, 11), _pwm(1900, 1900, 1500))
    assert nxt.t_s == pytest.approx(out.t_s + 0.0025)


def test_a_frame_count_that_starts_again_restarts_the_vehicle(girona: VehicleParams) -> None:
    ls = _physics(girona, initial=VehicleState(north_m=4.0, east_m=5.0, down_m=2.0))
    before = _run(ls, range(2000), _pwm(1900, 1900, 1500))
    assert before.state.north_m > 5.0
    restart = _run(ls, range(1), NEUTRAL)
    assert restart.restarted and restart.t_start_s == 0.0 and restart.t_s == 0.0025
    assert restart.start_state == VehicleState(north_m=4.0, east_m=5.0, down_m=2.0)
    assert _line(restart)["position"] == pytest.approx([4.0, 5.0, 2.0], abs=1e-4)
    assert ls.counters["restarts"] == 1


def test_missed_frames_are_counted_and_the_next_steps_once(girona: VehicleParams) -> None:
    ls = _physics(girona)
    _run(ls, range(5), NEUTRAL)
    out = _run(ls, range(9, 10), NEUTRAL)
    assert out.t_s == pytest.approx(6 * 0.0025) and ls.counters["frames_missed"] == 4


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (b"\x00", Rejection.SHORT),
        (b"garbage" * 6, Rejection.MAGIC),
        (servo_packet(400, 3, NEUTRAL) + b"x", Rejection.SIZE),
        (servo_packet(0, 3, NEUTRAL), Rejection.FRAME_RATE),
    ],
)
def test_garbage_is_ignored_and_counted(
    girona: VehicleParams, data: bytes, reason: Rejection
) -> None:
    ls = _physics(girona)
    out = _run(ls, range(3), NEUTRAL)
    assert ls.handle(data) is reason
    assert ls.counters[reason.value] == 1 and ls.t_s == out.t_s
    assert _run(ls, range(3, 4), NEUTRAL).t_s == pytest.approx(out.t_s + 0.0025)


def test_both_magics_fly_the_same(girona: VehicleParams) -> None:
    a, b = _physics(girona), _physics(girona)
    out16 = _run(a, range(800), _pwm(1800, 1700, 1650, 16))
    out32 = _run(b, range(800), _pwm(1800, 1700, 1650, 32))
    assert out16.reply == out32.reply and out16.state.yaw_rad < 0.0  # motor 1 harder: to port


def test_ardusub_signs_turn_dive_and_drive_the_right_way(girona: VehicleParams) -> None:
    # positive yaw (motor 1 astern, motor 2 ahead) turns to starboard; motor 3 above 1500
    # dives; both horizontal ahead drive ahead
    turn = _run(_physics(girona), range(400), _pwm(1300, 1700, 1500))
    assert turn.state.r_rad_s > 0.1 and abs(turn.state.u_r_m_s) < 1e-9
    dive = _run(_physics(girona), range(400), _pwm(1500, 1500, 1900))
    assert dive.state.w_m_s > 0.1 and dive.state.down_m > 2.0
    ahead = _run(_physics(girona), range(400), _pwm(1900, 1900, 1500))
    assert ahead.state.u_r_m_s > 1.0 and ahead.state.north_m > 0.5


def test_full_ahead_reaches_the_vehicle_files_top_speed(girona: VehicleParams) -> None:
    # 350 N = (30 + 150 u) u: u = 1.4308 m/s (girona500.yaml: "top speed ~1.43 m/s")
    out = _run(_physics(girona), range(400 * 30), _pwm(1900, 1900, 1540))
    top = (-30 + math.sqrt(30**2 + 4 * 150 * 350)) / 300
    assert out.state.u_r_m_s == pytest.approx(top, abs=1e-4)


@settings(max_examples=25, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(1100, 1900), st.integers(1100, 1900), st.integers(1100, 1900)),
        min_size=1,
        max_size=4,
    )
)
def test_the_reported_acceleration_integrates_to_the_reported_velocity(
    pwms: list[tuple[int, int, int]],
) -> None:
    # consistent with the motion: the body-axes specific force plus g, rotated to NED,
    # matches the change of the NED velocity between replies (to the frame's O(h) of the
    # trapezoid rule), so ArduPilot's EKF sees an IMU that agrees with its GPS
    vp = load_scenario(Path(__file__).parent.parent / "missions" / "paper.yaml").vehicle
    ls = _physics(vp, current=CurrentModel(0.7, 1.0))
    prev = _line(_run(ls, range(1), NEUTRAL))
    k = 1
    for m1, m2, m3 in pwms:
        for _ in range(100):
            cur = _line(_run(ls, range(k, k + 1), _pwm(m1, m2, m3)))
            k += 1
            dv = [
                (c - p) / 0.0025
                for c, p in zip(cur["velocity"], prev["velocity"], strict=True)  # type: ignore[call-overload]
            ]
            # the forces change at the frame's start, so the reading at its end (same forces)
            # is the frame's acceleration to O(h)
            fx, fy, fz = cur["imu"]["accel_body"]  # type: ignore[index]
            yaw = cur["attitude"][2]  # type: ignore[index]
            c, s = math.cos(yaw), math.sin(yaw)
            accel_ned = (fx * c - fy * s, fx * s + fy * c, fz + 9.80665)
            assert accel_ned == pytest.approx(dv, abs=0.02)
            prev = cur


def test_idle_it_drifts_as_serves_disarmed_vehicle() -> None:
    # the same scenario, current with its variation, disarmed in `serve` (NO_THRUST) and
    # idle here (PWM 1500): the same dynamics, to the step sizes' rounding
    scenario = load_scenario(
        Path(__file__).parent.parent / "missions" / "paper.yaml",
        {
            "current.variation": {
                "speed_amplitude_m_s": 0.3,
                "direction_amplitude_deg": 20.0,
                "period_s": 20.0,
            },
            "initial.down_m": 1.5,
        },
    )
    core = VehicleCore(scenario)
    core.advance(round(10.0 / scenario.sim.step_s))
    ls = LockStep(physics_config(scenario, PhysicsOptions()))
    out = _run(ls, range(4000), NEUTRAL)
    assert out.t_s == pytest.approx(core.t_s)
    want, got = core.state, out.state
    for name in ("north_m", "east_m", "yaw_rad", "u_r_m_s", "v_r_m_s", "down_m", "w_m_s"):
        assert getattr(got, name) == pytest.approx(getattr(want, name), abs=2e-3), name
    assert got.down_m < 1.5  # floated up
    assert math.hypot(got.north_m - 4.0, got.east_m - 5.0) > 5.0  # carried by the current


def test_noise_moves_what_ardupilot_sees_not_the_truth(girona: VehicleParams) -> None:
    clean = _physics(girona)
    noisy = _physics(girona, noise=NoiseModel(), noise_seed=3)
    a = _run(clean, range(800), _pwm(1800, 1800, 1550))
    b = _run(noisy, range(800), _pwm(1800, 1800, 1550))
    assert a.state == b.state  # the ground truth
    e = NavNoise(NoiseModel(), 3).error_at(b.t_s)
    la, lb = _line(a), _line(b)
    assert lb["position"][0] == pytest.approx(la["position"][0] + e.north_m, abs=1e-9)  # type: ignore[index]
    assert lb["velocity"][1] == pytest.approx(la["velocity"][1] + e.vel_east_m_s, abs=1e-7)  # type: ignore[index]
    assert lb["attitude"][2] == pytest.approx(la["attitude"][2] + e.yaw_rad, abs=1e-7)  # type: ignore[index]
    assert lb["imu"]["accel_body"] == la["imu"]["accel_body"]  # type: ignore[index]
    # the same seed, the same errors
    again = _run(
        _physics(girona, noise=NoiseModel(), noise_seed=3), range(800), _pwm(1800, 1800, 1550)
    )
    assert again.reply == b.reply


def test_the_water_speed_goes_out_as_airspeed(girona: VehicleParams) -> None:
    ls = _physics(girona, water_speed=True, current=CurrentModel(1.0, math.pi / 2))
    out = _run(ls, range(2000), _pwm(1800, 1800, 1550))
    assert _line(out)["airspeed"] == pytest.approx(math.hypot(out.state.u_r_m_s, out.state.v_r_m_s))
    assert "airspeed" not in _line(_run(_physics(girona), range(1), NEUTRAL))
