"""Mission progress (companion/core/progress.py): distance and time to go, by hand, as
properties, and on the bridge's in-process vehicle, where the ETA given a quarter of the way
into the lawnmower is held against the time the rest actually took (vehicle time)."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.core.current_estimate import CurrentEstimate, EstimateSource
from companion.core.guidance import Path as GuidancePath
from companion.core.guidance import build_path
from companion.core.guidance_params import FirstLeg, GuidanceParams
from companion.core.progress import (
    SlowCurrent,
    leg_etas,
    leg_speed_made_good,
    mission_progress,
)
from companion.logs.reader import read_log
from companion.logs.report import make_report
from companion.logs.writer import LogWriter
from companion.missions.geodesy import geodetic_from_ned
from companion.missions.model import Mission, MissionItem
from companion.run.engage import Phase
from companion.run.runner import Runner
from companion.settings import CompanionConfig
from sim_bridge.mavlink.ardusub import VehicleCore
from sim_bridge.mavlink.ardusub_state import VehicleOptions
from sim_bridge.mavlink.loopback import LoopbackLink
from sim_bridge.sim.navnoise import NoiseModel
from sim_bridge.sim.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parent.parent
W = 1.4308  # the default top speed through the water (GuidanceParams.water_speed_max_m_s)
P = GuidanceParams()
MIN_SMG = 0.1  # currents.min_speed_made_good_m_s


def north_leg(length_m: float = 30.0) -> GuidancePath:
    return build_path([(length_m, 0.0)], first_leg_from=FirstLeg.VEHICLE, vehicle_ne_m=(0.0, 0.0))


# --- by hand --------------------------------------------------------------------------------


def test_in_still_water_a_leg_takes_its_length_over_the_speed() -> None:
    path = build_path(
        [(0.0, 0.0), (30.0, 0.0), (30.0, 5.0)],
        first_leg_from=FirstLeg.VEHICLE,
        vehicle_ne_m=(-3.0, 0.0),
        speeds_m_s=(None, 0.5, None),  # DO_CHANGE_SPEED 0.5 m/s on the leg to waypoint 2
    )
    etas = leg_etas(P, path, None, MIN_SMG)
    assert [(e.length_m, e.speed_made_good_m_s, e.time_s) for e in etas] == [
        (3.0, 1.0, 3.0), (30.0, 0.5, 60.0), (5.0, 1.0, 5.0),
    ]  # fmt: skip
    p = mission_progress(P, path, 1, 10.0, -0.4, None, MIN_SMG)
    # 20 m left of the 30 m leg at 0.5 m/s, then 5 m at 1 m/s
    assert (p.dtg_leg_m, p.dtg_mission_m, p.eta_leg_s, p.eta_mission_s) == (20.0, 25.0, 40.0, 45.0)
    assert p.cross_track_m == -0.4 and p.blocked_leg is None
    beyond = mission_progress(P, path, 2, 7.0, 0.0, None, MIN_SMG)  # past the leg's end
    assert (beyond.dtg_leg_m, beyond.eta_leg_s, beyond.eta_mission_s) == (0.0, 0.0, 0.0)
    done = mission_progress(P, path, 3, 0.0, 0.1, None, MIN_SMG)  # the mission is finished
    assert (done.dtg_mission_m, done.eta_mission_s, done.blocked_leg) == (0.0, 0.0, None)


@pytest.mark.parametrize(
    ("current_ne", "smg"),
    [
        ((0.0, 0.5), 1.0),  # across: W = 1.43 gives U = 1 and cancels 0.5 across
        ((-0.5, 0.0), W - 0.5),  # against: 1.5 through the water needed, only W: W - 0.5
        ((1.0, 0.0), 1.2),  # with it, stronger than U - floor: the steerage floor 0.2 + 1.0
        ((0.5, 0.0), 1.0),  # with it: 0.5 through the water makes U good
    ],
)
def test_the_speed_made_good_is_the_current_triangles_within_the_top_speed(
    current_ne: tuple[float, float], smg: float
) -> None:
    assert leg_speed_made_good(P, 0.0, 1.0, current_ne) == pytest.approx(smg, abs=1e-12)
    eta = leg_etas(P, north_leg(), current_ne, MIN_SMG)[0]
    assert eta.time_s == pytest.approx(30.0 / smg, abs=1e-9)


def test_a_leg_the_current_forbids_has_no_time_and_blocks_the_eta() -> None:
    path = build_path(
        [(30.0, 0.0), (30.0, 30.0)], first_leg_from=FirstLeg.VEHICLE, vehicle_ne_m=(0.0, 0.0)
    )
    # 1.5 m/s towards south: against the first leg (W - 1.5 = -0.069 < 0.1), across the second
    p = mission_progress(P, path, 0, 10.0, 0.0, (-1.5, 0.0), MIN_SMG)
    assert p.blocked_leg == 0 and p.blocked_smg_m_s == pytest.approx(W - 1.5)
    assert math.isinf(p.eta_leg_s) and math.isinf(p.eta_mission_s)
    assert p.dtg_mission_m == 50.0  # the distance is still known
    # on the second leg the same current is across it and stronger than W: no heading holds
    q = mission_progress(P, path, 1, 0.0, 0.0, (-1.5, 0.0), MIN_SMG)
    assert q.blocked_leg == 1 and q.blocked_smg_m_s == -math.inf
    # a vehicle without a top speed (water_speed_max_m_s null) is never blocked
    free = GuidanceParams(water_speed_max_m_s=None)
    assert mission_progress(free, path, 0, 10.0, 0.0, (-1.5, 0.0), MIN_SMG).blocked_leg is None


def test_a_zero_length_leg_takes_no_time() -> None:
    path = build_path(
        [(10.0, 0.0), (10.0, 0.0), (20.0, 0.0)],
        first_leg_from=FirstLeg.VEHICLE,
        vehicle_ne_m=(0.0, 0.0),
    )
    etas = leg_etas(P, path, (0.0, 0.3), MIN_SMG)
    assert [e.time_s for e in etas] == pytest.approx([10.0, 0.0, 10.0])


def valid(north: float, east: float) -> CurrentEstimate:
    return CurrentEstimate(north, east, True, EstimateSource.WATER_TRACK)


def test_the_slow_current_is_a_running_mean_then_a_low_pass_and_holds_through_gaps() -> None:
    slow = SlowCurrent(tau_s=10.0)
    assert slow.update(0.0, CurrentEstimate()) is None  # nothing valid yet
    assert slow.update(1.0, valid(1.0, 0.0)) == (1.0, 0.0)
    assert slow.update(2.0, valid(0.0, 0.0)) == (0.0, 0.0)  # mean of 1 s: the new sample
    assert slow.update(3.0, valid(0.6, 0.0)) == pytest.approx((0.3, 0.0))  # mean of 2 s
    assert slow.update(4.0, CurrentEstimate()) == pytest.approx((0.3, 0.0))  # held
    # 20 s of 1.0 after the gap (which is not averaged over): 23 s held, so a low-pass by
    # then, exp(-1 s / 10 s) per second
    for k in range(20):
        slow.update(10.0 + k, valid(1.0, 0.0))
    assert slow.current is not None and 0.8 < slow.current[0] < 1.0


# --- properties -----------------------------------------------------------------------------

coords = st.floats(-200.0, 200.0, allow_nan=False)
currents = st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0))


@given(
    points=st.lists(st.tuples(coords, coords), min_size=2, max_size=6),
    current=currents,
    turn=st.floats(-math.pi, math.pi),
    leg=st.integers(0, 5),
    along=st.floats(-5.0, 250.0),
)
def test_turning_the_whole_scene_changes_no_distance_or_time(
    points: list[tuple[float, float]],
    current: tuple[float, float],
    turn: float,
    leg: int,
    along: float,
) -> None:
    def rot(n: float, e: float) -> tuple[float, float]:
        c, s = math.cos(turn), math.sin(turn)
        return (c * n - s * e, s * n + c * e)

    path = build_path(points[1:], first_leg_from=FirstLeg.VEHICLE, vehicle_ne_m=points[0])
    turned = build_path(
        [rot(*q) for q in points[1:]], first_leg_from=FirstLeg.VEHICLE, vehicle_ne_m=rot(*points[0])
    )
    leg = min(leg, len(path.legs))
    a = mission_progress(P, path, leg, along, 0.3, current, MIN_SMG)
    b = mission_progress(P, turned, leg, along, 0.3, rot(*current), MIN_SMG)
    assert a.blocked_leg == b.blocked_leg
    for x, y in ((a.dtg_mission_m, b.dtg_mission_m), (a.eta_mission_s, b.eta_mission_s)):
        assert x == y or x == pytest.approx(y, rel=1e-6, abs=1e-6)
    # what is left is never more than the whole, and never negative
    assert 0.0 <= a.dtg_leg_m <= a.dtg_mission_m + 1e-9
    assert 0.0 <= a.eta_leg_s <= a.eta_mission_s + 1e-9 or a.blocked_leg is not None


# --- on the bridge's vehicle ----------------------------------------------------------------

LAT0, LON0 = 41.9794, 2.8214
STEP_S = 0.05


def mission_of(points: tuple[tuple[float, float], ...]) -> Mission:
    home = MissionItem.global_position(seq=0, lat_deg=LAT0, lon_deg=LON0, alt_m=0.0, frame=0)
    items = []
    for i, (n, e) in enumerate(points, start=1):
        lat, lon = geodetic_from_ned(n, e, LAT0, LON0)
        items.append(MissionItem.global_position(seq=i, lat_deg=lat, lon_deg=lon, alt_m=0.0))
    return Mission(home=home, items=tuple(items))


class Bridge:
    """The bridge's vehicle in-process and the companion, stepped 50 ms of vehicle time at
    a time (the companion's wall clock moves as much)."""

    def __init__(self, scenario: Scenario, log: LogWriter | None = None, **options) -> None:
        self.t = 100.0
        self.link = LoopbackLink(
            VehicleCore(scenario, VehicleOptions(**options)), wall=lambda: self.t
        )
        self.link.gcs_upload(mission_of(scenario.waypoints.points_ne_m))
        self.said: list[str] = []
        self.runner = Runner(
            CompanionConfig(),
            self.link,
            auto_engage=True,
            report=self.said.append,
            clock=lambda: self.t,
            log=log,
        )

    def run(self, seconds: float, until=None) -> None:
        for _ in range(round(seconds / STEP_S)):
            self.link.advance(STEP_S)
            self.t += STEP_S
            self.runner.step(0.0)
            if until is not None and until():
                return

    def named_values(self, name: str) -> list[tuple[float, float]]:
        """(vehicle time s, value) of every NAMED_VALUE_FLOAT `name` the companion sent."""
        return [
            (m.time_boot_ms / 1000.0, m.value)
            for _, m in self.link.received
            if m.get_type() == "NAMED_VALUE_FLOAT" and m.name == name
        ]

    def statustexts(self) -> list[str]:
        """The STATUSTEXTs the companion sent, chunks joined (MAVLink 2's id, chunk_seq)."""
        texts: list[str] = []
        ids: dict[int, int] = {}
        for _, m in self.link.received:
            if m.get_type() != "STATUSTEXT":
                continue
            if m.id and m.id in ids:
                texts[ids[m.id]] += m.text
                continue
            if m.id:
                ids[m.id] = len(texts)
            texts.append(m.text)
        return texts


def lawnmower(direction_deg: float, speed_m_s: float = 0.5) -> Scenario:
    """missions/lawnmower.yaml (four 30 m lanes, 5 m apart) in a steady current."""
    return load_scenario(
        ROOT / "missions" / "lawnmower.yaml",
        {"current.speed_m_s": speed_m_s, "current.direction_deg": direction_deg},
    )


@pytest.mark.slow
@pytest.mark.parametrize(
    ("speed_m_s", "direction_deg"),
    [(0.5, 0.0), (0.5, 90.0), (1.0, 0.0)],
    ids=["0.5 along the lanes", "0.5 across", "1.0 along the lanes"],
)
def test_the_eta_a_quarter_of_the_way_in_is_within_10_percent_of_the_time_taken(
    speed_m_s: float, direction_deg: float
) -> None:
    """Issue 18's acceptance: ETA_MIS when a quarter of the distance is behind the vehicle
    (as sent to the ground station, 1 Hz) against the vehicle time from then to the end.
    With sensor noise. Along the lanes the current holds the vehicle back on two of them
    (SMG = W - c = 0.93 m/s in 0.5 m/s, 0.43 m/s in 1.0 m/s): there the ETA must also beat
    one that ignores the current (distance to go at 1 m/s; measured -4.5 % and -43 %, against
    +0.8 % and -0.9 %)."""
    bridge = Bridge(lawnmower(direction_deg, speed_m_s), noise=NoiseModel(), noise_seed=3)
    runner = bridge.runner
    bridge.run(300.0, until=lambda: runner.follower.phase is Phase.COMPLETE)
    assert runner.follower.phase is Phase.COMPLETE
    t_end = bridge.link.vehicle.t_s
    dtg = bridge.named_values("DTG_MIS")
    eta = dict(bridge.named_values("ETA_MIS"))
    total = dtg[0][1]
    assert total == pytest.approx(138.0, abs=2.5)  # 3 m to the start, 4 x 30 m, 3 x 5 m
    t_quarter, dtg_quarter = next((t, d) for t, d in dtg if d <= 0.75 * total)
    taken = t_end - t_quarter
    error = eta[t_quarter] - taken
    assert abs(error) <= 0.10 * taken, (eta[t_quarter], taken)
    if direction_deg == 0.0:
        assert abs(error) < abs(dtg_quarter / 1.0 - taken)  # what the current estimate gained
    # the last ETA, a second before the end, is about a second
    assert 0.0 <= list(eta.values())[-1] <= 3.0


def test_progress_goes_to_the_gcs_at_1_hz_the_log_and_the_report(tmp_path: Path) -> None:
    log_path = tmp_path / "c.mcap"
    with LogWriter(log_path) as log:
        bridge = Bridge(lawnmower(90.0), log=log)
        bridge.run(40.0)
    names = ("DTG_LEG", "DTG_MIS", "ETA_LEG", "ETA_MIS", "XTE")
    series = {name: bridge.named_values(name) for name in names}
    for name in names:
        assert len(series[name]) == pytest.approx(40, abs=2), name  # 1 Hz of vehicle time
    dtg = [v for _, v in series["DTG_MIS"]]
    # about 1 m less each second (U_d = 1 m/s, the current across the lanes)
    steps = [a - b for a, b in itertools.pairwise(dtg)]
    assert sorted(steps)[len(steps) // 2] == pytest.approx(1.0, abs=0.1)
    assert all(leg <= mis + 1e-3 for (_, leg), mis in zip(series["DTG_LEG"], dtg))
    # the plan before the dive: one line per leg and the total, said at the download
    plan = [line for line in bridge.said if "plan:" in line]
    assert len(plan) == 9 and "plan: to waypoint 2/8: 30.0 m at 1.00 m/s made good: 30 s" in plan[1]
    assert "plan: 8 legs, 138.0 m, 2 min 18 s in still water" in plan[-1]
    assert any(t.startswith("selos: plan: 8 legs") for t in bridge.statustexts())
    states = [m for _, m in read_log(log_path).topic("/guidance/state")]
    assert states and all(m["eta_blocked_leg"] == -1 for m in states)
    last = states[-1]
    assert last["dtg_mission_m"] == pytest.approx(dtg[-1], abs=1.5)
    assert last["eta_mission_s"] >= last["eta_leg_s"] > 0.0
    report = make_report([log_path], tmp_path / "report")
    progress = [p for p in report.figures if p.name == "progress.png"]
    assert progress and progress[0].stat().st_size > 10_000


def test_a_leg_that_cannot_be_made_good_is_said_once_and_the_eta_is_minus_one() -> None:
    """missions/current_against_leg.yaml: 1.5 m/s against the second leg, stronger than the
    vehicle (W = 1.43 m/s): from the first second with an estimate the ETA is -1, said once."""
    bridge = Bridge(load_scenario(ROOT / "missions" / "current_against_leg.yaml"))
    bridge.run(30.0)
    eta = bridge.named_values("ETA_MIS")
    assert eta and eta[-1][1] == -1.0
    assert all(v == -1.0 for _, v in eta[3:])  # once the estimate holds
    texts = [t for t in bridge.statustexts() if "no ETA" in t]
    assert len(texts) == 1, texts
    assert texts[0].startswith("selos: no ETA: leg to waypoint 2/3 cannot be made good")
    assert bridge.runner.currents.progress is not None
    assert bridge.runner.currents.progress.blocked_leg == 1
    dtg = bridge.named_values("DTG_MIS")
    assert dtg[-1][1] > 0.0  # the distance to go is still sent
