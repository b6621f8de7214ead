"""companion.run.runlog.RunStats: the run's closing summary in bounded memory.

The latency and lead quantiles come from DDSketches (`Quantiles`): each quantile is within
`QUANTILE_RELATIVE_ACCURACY` (1 %) of the sample at its rank, and the summary's size does
not depend on how many samples it has seen, only on the range of their values.
"""

from __future__ import annotations

import math
import pickle

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.run.runlog import QUANTILE_RELATIVE_ACCURACY, Quantiles, RunStats

#: Latencies and leads of a companion: 1 us to an hour (s).
values_s = st.floats(min_value=1e-6, max_value=3600.0, allow_nan=False, allow_infinity=False)


def test_the_quantiles_of_1_to_1000_ms_are_within_one_percent() -> None:
    # 1, 2, ..., 1000 ms: DDSketch's rank of q is q (n - 1), counted from 0, so the median
    # is the sample of rank 499.5 -> 499 (500 ms) and the 99th percentile rank 989.01 ->
    # 989 (990 ms)
    stats = RunStats()
    for i in range(1, 1001):
        stats.setpoint_sent(i * 1e-3, 0.0)
    assert stats.setpoints == 1000
    assert stats.latency_median_ms == pytest.approx(500.0, rel=QUANTILE_RELATIVE_ACCURACY)
    assert stats.latency_p99_ms == pytest.approx(990.0, rel=QUANTILE_RELATIVE_ACCURACY)
    assert stats.lead_median_ms is None  # every lead was 0: never measured
    median, p99 = stats.latency_median_ms, stats.latency_p99_ms
    assert stats.summary() == f"1000 setpoints; latency median {median:.3f} ms, p99 {p99:.3f} ms"


def test_zero_negative_and_non_finite_values_are_not_counted() -> None:
    q = Quantiles()
    for value in (0.0, -1.0, math.nan, math.inf):
        q.add(value)
    assert q.count == 0 and q.quantile(0.5) is None
    q.add(0.25)
    assert q.count == 1
    assert q.quantile(0.0) == pytest.approx(0.25, rel=QUANTILE_RELATIVE_ACCURACY)


@given(
    values=st.lists(values_s, min_size=1, max_size=300),
    q=st.floats(min_value=0.0, max_value=1.0),
)
def test_every_quantile_is_within_the_relative_accuracy_of_the_sample_at_its_rank(
    values: list[float], q: float
) -> None:
    sketch = Quantiles()
    for value in values:
        sketch.add(value)
    exact = sorted(values)[math.floor(q * (len(values) - 1))]
    got = sketch.quantile(q)
    assert got is not None
    assert abs(got - exact) <= QUANTILE_RELATIVE_ACCURACY * exact * (1.0 + 1e-9)


@given(values=st.lists(values_s, min_size=1, max_size=50), repeat=st.integers(2, 200))
def test_the_summary_size_does_not_depend_on_the_number_of_samples(
    values: list[float], repeat: int
) -> None:
    # the same values seen once and `repeat` times: the same range of values, up to 200
    # times the samples, the same number of bytes but for the digits of the counters (a
    # pickled int takes 1 to 8 bytes)
    once, many = RunStats(), RunStats()
    for value in values:
        once.setpoint_sent(value, value)
    for _ in range(repeat):
        for value in values:
            many.setpoint_sent(value, value)
    assert many.setpoints == repeat * once.setpoints
    assert abs(len(pickle.dumps(many)) - len(pickle.dumps(once))) <= 3 * 8
    # and whatever the values between 1 us and an hour, a few KB: at 1 % one bin spans a
    # factor of 1.0202, so the range takes ln(3.6e9) / ln(1.0202) = 1,100 bins per sketch
    assert len(pickle.dumps(many)) < 2 * 1100 * 9 + 4096
