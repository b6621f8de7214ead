"""Link-delay compensation (companion.core.latency, companion.run.linkdelay): the lead of a
sample from TIMESYNC answered on the autopilot's clock, and the sample moved forward (the
same setpoints whatever the wall clock does: `tests/test_companion_runner.py`)."""

from __future__ import annotations

import math

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from companion.core.guidance import NavSample
from companion.core.latency import predict
from companion.run.linkdelay import PERIOD_S, WINDOW, LinkDelay


def _answer(delay: LinkDelay, request: object, at_s: float) -> bool:
    """The autopilot's answer to `request`, its clock reading `at_s` (s) when it came."""
    return delay.on_timesync(round(at_s * 1e9), request.ts1)  # type: ignore[attr-defined]


def test_a_trip_is_the_answer_s_time_less_the_sample_s_by_hand() -> None:
    # GIVEN the sample stamped 5.000 s answered, a request right behind its setpoint
    sent: list = []
    delay = LinkDelay(0.5, send=sent.append)
    delay.after_sample(5000)
    assert len(sent) == 1 and sent[0].tc1 == 0
    assert sent[0].ts1 // 1_000_000 == 5000  # the sample's time in ns, plus a serial
    # WHEN the autopilot answers it at 5.070 s of its clock
    assert delay.lead_s() == 0.0  # nothing learnt yet
    assert _answer(delay, sent[0], 5.07)
    # THEN the setpoint took effect 70 ms after its sample was measured: the lead
    assert delay.measured_s == pytest.approx(0.07)
    assert delay.lead_s() == pytest.approx(0.07)


def test_the_least_trip_of_the_window_is_the_lead_and_it_is_clipped() -> None:
    sent: list = []
    delay = LinkDelay(0.5, send=sent.append)
    for k, trip_s in enumerate((0.12, 0.05, 0.40, 0.09)):  # one held in a queue
        t_ms = 1000 * (10 + k)
        delay.after_sample(t_ms)
        assert _answer(delay, sent[-1], t_ms / 1000 + trip_s)
    assert delay.lead_s() == pytest.approx(0.05)
    for k in range(WINDOW):  # the quick one leaves the window
        t_ms = 1000 * (20 + k)
        delay.after_sample(t_ms)
        _answer(delay, sent[-1], t_ms / 1000 + 0.8)
    assert delay.measured_s == pytest.approx(0.8)
    assert delay.lead_s() == 0.5  # within max_lead_s


@given(
    trips_s=st.lists(st.floats(0.0, 3.0), min_size=1, max_size=20),
    start_ms=st.integers(0, 10**9),
    max_lead_s=st.floats(0.001, 2.0),
)
def test_the_lead_is_the_least_recent_trip_clipped(
    trips_s: list[float], start_ms: int, max_lead_s: float
) -> None:
    sent: list = []
    delay = LinkDelay(max_lead_s, send=sent.append)
    for k, trip_s in enumerate(trips_s):
        t_ms = start_ms + 1000 * k
        delay.after_sample(t_ms)
        tc1_ns = t_ms * 1_000_000 + round(trip_s * 1e9)
        assume(tc1_ns > 0)  # tc1 = 0 is a request, not an answer
        assert delay.on_timesync(tc1_ns, sent[-1].ts1)
    least = min(round(t * 1e9) / 1e9 for t in trips_s[-WINDOW:])
    assert delay.lead_s() == pytest.approx(min(least, max_lead_s), abs=1e-9)
    assert 0.0 <= delay.lead_s() <= max_lead_s


def test_link_delay_asks_once_a_period_of_the_autopilot_s_clock() -> None:
    sent: list = []
    delay = LinkDelay(0.5, send=sent.append)
    for t_ms in range(100_000, 103_000, 50):  # 20 Hz samples for 3 s of the vehicle's clock
        delay.after_sample(t_ms)
    assert len(sent) == round(3.0 / PERIOD_S)
    assert len({m.ts1 for m in sent}) == len(sent)


def test_only_its_own_answers_are_learnt_and_a_restart_forgets() -> None:
    sent: list = []
    delay = LinkDelay(0.5, send=sent.append)
    delay.after_sample(5000)
    ts1 = sent[0].ts1
    # a request from the autopilot, an answer to somebody else's, one from before the sample
    # (another boot's clock): not learnt
    assert not delay.on_timesync(0, ts1)
    assert not delay.on_timesync(5_020_000_000, ts1 + 1)
    delay.after_sample(6000)
    assert not delay.on_timesync(1_000_000_000, sent[1].ts1)
    assert delay.on_timesync(5_020_000_000, ts1)
    assert not delay.on_timesync(5_020_000_000, ts1)  # a duplicate
    assert delay.lead_s() == pytest.approx(0.02)
    delay.forget()  # the autopilot restarted
    assert delay.lead_s() == 0.0 and delay.measured_s is None
    delay.after_sample(100)  # its new boot: asked at once
    assert len(sent) == 3


def test_predict_moves_position_by_the_ground_velocity_and_heading_by_the_yaw_rate() -> None:
    s = NavSample(12.0, 1.0, 2.0, math.radians(179.0), 0.5, -0.2, water_speed_m_s=0.8)
    p = predict(s, yaw_rate_rad_s=math.radians(10.0), lead_s=0.2)
    assert (p.north_m, p.east_m) == pytest.approx((1.1, 1.96))
    assert p.yaw_rad == pytest.approx(math.radians(-179.0))  # 181 degrees, wrapped
    assert (p.t_s, p.vel_north_m_s, p.vel_east_m_s, p.water_speed_m_s) == (12.0, 0.5, -0.2, 0.8)
    assert predict(s, 1.0, 0.0) is s


def test_link_delay_off_sends_nothing_and_leads_nothing() -> None:
    sent: list = []
    delay = LinkDelay(0.0, send=sent.append)
    delay.after_sample(1000)
    assert sent == [] and delay.lead_s() == 0.0
