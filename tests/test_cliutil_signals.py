"""`companion.cliutil.stop_on_signals`, the one SIGINT / SIGTERM handling of the three
long-running commands (`selos-companion run`, `selos-bridge serve`, `selos-bridge physics`)."""

from __future__ import annotations

import os
import signal

import pytest

from companion.cliutil import stop_on_signals


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_asks_for_a_stop_wakes_and_the_old_handlers_come_back(sig: int) -> None:
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    woken: list[bool] = []
    with stop_on_signals(lambda: woken.append(True)) as stop_requested:
        assert not stop_requested()
        os.kill(os.getpid(), sig)  # delivered to the main thread before kill returns
        assert stop_requested()
        assert woken == [True]
    assert {s: signal.getsignal(s) for s in before} == before


def test_the_handlers_come_back_when_the_block_raises() -> None:
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(RuntimeError), stop_on_signals():
        assert signal.getsignal(signal.SIGTERM) is not before
        raise RuntimeError("the loop failed")
    assert signal.getsignal(signal.SIGTERM) is before
