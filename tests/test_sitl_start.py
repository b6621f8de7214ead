"""The real-SITL harness's two starts (`sim_bridge.lab.sitl_start`): the `--start` option from
the command line to the isolated run's argv and the run folder, the drifting start's mission,
and the ground station's arithmetic for it. None of it needs the SITL."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from sim_bridge.lab import sitl_ardusub
from sim_bridge.lab.sitl_ardusub import RunSpec, main, run_isolated, variant_specs
from sim_bridge.lab.sitl_gcs import ekf_position_ok
from sim_bridge.lab.sitl_missions import start_mission
from sim_bridge.lab.sitl_start import drift_velocity


@pytest.fixture
def argvs(monkeypatch: pytest.MonkeyPatch) -> list[list[str]]:
    """Every argv `in_netns` is asked to run (nothing runs: exit 1, no result.json)."""
    calls: list[list[str]] = []

    def fake(module: str, argv: list[str]) -> int:
        assert module == sitl_ardusub.MODULE
        calls.append(list(argv))
        return 1

    monkeypatch.setattr(sitl_ardusub, "in_netns", fake)
    monkeypatch.delenv("SELOS_SITL_IN_NETNS", raising=False)
    return calls


def _start_of(argv: list[str]) -> str:
    """What the isolated run's own parser makes of `--start` in `argv`."""
    return str(sitl_ardusub._parser().parse_args(argv).start)


def test_the_isolated_run_is_told_its_start(tmp_path: Path, argvs: list[list[str]]) -> None:
    result = run_isolated(RunSpec("/bin/true", "auto", 0.5, start="drift"), tmp_path / "a")
    assert argvs[0][argvs[0].index("--start") + 1] == "drift"
    assert _start_of(argvs[0]) == "drift"
    # no result.json: the run failed, and its result still says how it was started
    assert (result.start, result.metrics, result.notes) == ("drift", None, ["exit 1"])
    run_isolated(RunSpec("/bin/true", "companion", 0.5), tmp_path / "b")
    assert _start_of(argvs[1]) == "hold"  # the default, said as well


def test_run_passes_the_start_on_into_its_namespace(argvs: list[list[str]]) -> None:
    argv = ["run", "--mode", "auto", "--out", "x", "--sitl", "/bin/true", "--start", "drift"]
    assert main(argv) == 1
    assert argvs == [argv]


def test_table_starts_every_run_drifting_and_names_the_folders(
    tmp_path: Path, argvs: list[list[str]], capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["table", "--out", str(tmp_path), "--sitl", "/bin/true", "--start", "drift",
                 "--variants", "auto,companion path", "--currents", "0.5"])  # fmt: skip
    assert code == 1  # no run produced metrics
    assert [_start_of(a) for a in argvs] == ["drift", "drift"]
    outs = sorted(Path(a[a.index("--out") + 1]).name for a in argvs)
    assert outs == ["lawnmower_drift_0.5_auto", "lawnmower_drift_0.5_companion_path"]
    assert "| 0.5 | auto, drift | no run |" in capsys.readouterr().out


def test_the_folder_names_the_start_unless_it_is_hold(tmp_path: Path) -> None:
    hold = variant_specs("/bin/true", tmp_path, currents=[0.5, (1.0, 180.0)], variants=["auto"])
    assert [(s.start, p.name) for s, p in hold] == [
        ("hold", "lawnmower_0.5_auto"), ("hold", "lawnmower_1_from180_auto"),
    ]  # fmt: skip
    drift = variant_specs("/bin/true", tmp_path, currents=[0.5], variants=["auto"],
                          start="drift", mission="paper")  # fmt: skip
    assert [(s.start, p.name) for s, p in drift] == [("drift", "paper_drift_0.5_auto")]


@pytest.mark.parametrize("command", ["run", "table"])
def test_an_unknown_start_is_a_usage_error(
    command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    mode = ["--mode", "auto"] if command == "run" else []
    with pytest.raises(SystemExit) as exit_:
        main([command, *mode, "--out", "x", "--sitl", "/bin/true", "--start", "afloat"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'afloat'" in err and "Traceback" not in err


def test_the_drifting_start_flies_the_lawnmower_2_m_deep_from_the_surface() -> None:
    m = start_mission("lawnmower", "drift")
    assert m.waypoints_ne_m[:3] == ((40.0, 0.0), (40.0, 10.0), (0.0, 10.0))
    assert len(m.waypoints_ne_m) == 7 and m.waypoints_ne_m[-1] == (0.0, 30.0)  # 4 lanes
    assert m.depths_m == (2.0,) * 7 and m.start_depth_m == 0.0
    moved = m.moved(3.0, 12.5)  # where the vehicle drifted to
    assert moved.waypoints_ne_m[0] == (43.0, 12.5) and moved.start_depth_m == 0.0
    # the other missions keep their depths, from the surface; hold is as it was
    assert start_mission("depths", "drift").depths_m == (2.0, 5.0, 5.0, 1.0)
    assert start_mission("depths", "drift").start_depth_m == 0.0
    hold = start_mission("lawnmower")
    assert (hold.start_depth_m, hold.depths_m[0]) == (3.0, 3.0)


def test_the_drift_is_measured_over_the_last_seconds() -> None:
    # 0.5 m/s towards the east from t = 10 s, after a jump the span leaves out
    samples = [(0.0, 9.0, 9.0, 0.0)] + [(10.0 + t, 1.0, 2.0 + 0.5 * t, 0.1) for t in range(5)]
    speed, towards = drift_velocity(samples, 3.0)
    assert speed == pytest.approx(0.5) and towards == pytest.approx(90.0)
    west = [(0.0, 0.0, 0.0, 0.0), (2.0, 0.0, -1.0, 0.0)]
    assert drift_velocity(west, 3.0) == pytest.approx((0.5, 270.0))
    assert drift_velocity(west[:1], 3.0) == (0.0, 0.0)


def test_the_ekf_position_is_what_guided_and_auto_take() -> None:
    # EKF_STATUS_REPORT flags: 16 EKF_POS_HORIZ_ABS, 128 EKF_CONST_POS_MODE
    assert ekf_position_ok(0b11_0011_0111)  # attitude, velocities, positions, no const-pos
    assert not ekf_position_ok(0b00_1000_0111)  # const-pos mode, no absolute position
    assert not ekf_position_ok(16 | 128)
    assert not ekf_position_ok(512)  # only predicted: not enough once armed


class FakeStation:
    """A ground station whose vehicle drifts east at 0.5 m/s at the surface, disarmed, and
    whose EKF has a position from 40 s of vehicle time on; every mode or arming request is
    recorded (the drifting start must make none)."""

    def __init__(self) -> None:
        self.samples: list[tuple[float, float, float, float]] = []
        self.armed = False
        self.origin: tuple[float, float] | None = None
        self.ekf_flags: int | None = None
        self.requests: list[str] = []
        self.params: dict[str, float] = {}
        self._t = 0.0

    @property
    def t_s(self) -> float:
        return self.samples[-1][0] if self.samples else 0.0

    def pump(self, seconds: float) -> None:  # 1 s of vehicle time per call: fast enough
        for _ in range(10):
            self._t += 0.1
            self.samples.append((self._t, 0.0, 0.5 * self._t, 0.05))
        self.ekf_flags = 0b11_0011_0111 if self._t >= 40.0 else 0b00_1000_0111

    def position_ok(self) -> bool:
        return self.ekf_flags is not None and ekf_position_ok(self.ekf_flags)

    def wait(self, what: str, condition: Callable[[], bool], timeout_s: float) -> None:
        while not condition():
            self.pump(0.1)

    def set_param(self, name: str, value: float) -> None:
        self.params[name] = value

    def command(self, command: int, *params: float) -> None:
        if command in (176, 400):  # DO_SET_MODE, COMPONENT_ARM_DISARM
            self.requests.append(f"command {command}")

    def request_origin(self, timeout_s: float) -> tuple[float, float]:
        self.origin = (41.9794, 2.8214)
        return self.origin

    def set_mode(self, mode: int, timeout_s: float) -> float:
        self.requests.append(f"mode {mode}")
        return self.t_s

    def arm(self, timeout_s: float) -> None:
        self.requests.append("arm")


def test_the_drifting_start_waits_for_the_ekf_without_arming_or_a_mode(tmp_path: Path) -> None:
    from sim_bridge.lab.sitl_start import drift_start

    gcs = FakeStation()
    spec = RunSpec("/bin/true", "auto", 0.5, speedup=10.0, start="drift")
    north, east = drift_start(gcs, spec, tmp_path)  # type: ignore[arg-type]
    assert gcs.requests == []  # neither armed nor switched: AUTO or the companion does that
    assert gcs.params["SIM_WIND_SPD"] == 0.5 and gcs.params["SIM_WIND_DIR"] == 270.0
    t = gcs.samples[-1][0]
    assert t >= 40.0 and (north, east) == (0.0, pytest.approx(0.5 * t))  # where it is now
    assert gcs.origin is not None


def test_the_depth_reference_moves_on_along_the_mission_and_never_back() -> None:
    """A drifting start engages 7 m east of the lawnmower's first point, beside its second
    lane's far end: the nearest point of the whole polyline there is the engagement point
    (the surface), but the vehicle is at the end of lane 2, 2 m down."""
    import numpy as np

    from sim_bridge.lab.sitl_missions import depth_reference

    polyline = np.asarray([(0.0, 7.0), (40.0, 0.0), (40.0, 10.0), (0.0, 10.0)])
    depths = np.asarray([0.0, 2.0, 2.0, 2.0])
    north = np.asarray([0.0, 20.0, 40.0, 40.0, 20.0, 1.0])
    east = np.asarray([7.0, 3.5, 0.0, 10.0, 10.0, 9.0])
    ref = depth_reference(north, east, polyline, depths)
    assert ref[0] == 0.0 and ref[1] == pytest.approx(1.0, abs=0.01)  # halfway down leg 1
    assert list(ref[2:]) == [2.0, 2.0, 2.0, 2.0]  # 1 m from the start, on lane 2: 2 m
