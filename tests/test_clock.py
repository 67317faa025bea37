"""Clocks and the pacer: absolute deadlines, no drift, late samples seen as late."""

import time

import pytest

from workbench.core.clock import Clock, MonotonicClock, Pacer, ScaledClock, VirtualClock
from workbench.core.errors import OptionError


def test_clocks_are_clocks():
    for c in (MonotonicClock(), ScaledClock(100), VirtualClock()):
        assert isinstance(c, Clock)


def test_virtual_clock_moves_only_forward():
    c = VirtualClock(5.0)
    c.sleep_until(3.0)
    assert c.now() == 5.0
    c.sleep_until(7.5)
    assert c.now() == 7.5
    c.advance(0.5)
    assert c.now() == 8.0
    with pytest.raises(ValueError):
        c.advance(-1)


def test_pacer_keeps_absolute_deadlines_despite_work_between_samples():
    # work of 0.3 T_s per sample must not accumulate: sample k is taken at exactly k T_s
    c = VirtualClock(100.0)
    pacer = Pacer(c, 2.0)
    pacer.start()
    for k in range(1, 50):
        c.advance(0.6)  # reading, writing, computing
        t, late = pacer.wait(k)
        assert t == pytest.approx(2.0 * k, abs=1e-9) and not late


def test_pacer_flags_a_missed_deadline_and_does_not_skip():
    c = VirtualClock()
    pacer = Pacer(c, 1.0, tolerance=0.1)
    pacer.start()
    assert pacer.wait(1) == (1.0, False)
    c.advance(1.05)  # within the tolerance of deadline 2
    t, late = pacer.wait(2)
    assert t == pytest.approx(2.05) and not late
    c.advance(1.5)  # now 3.55, past deadline 3 + 0.1
    t, late = pacer.wait(3)
    assert late and t == pytest.approx(3.55)
    t, late = pacer.wait(4)  # the next deadline is still t0 + 4 T_s: no drift after lateness
    assert (t, late) == (4.0, False)


def test_pacer_needs_start_and_valid_settings():
    with pytest.raises(RuntimeError, match="start"):
        Pacer(VirtualClock(), 1.0).wait(1)
    with pytest.raises(OptionError, match="sample_time"):
        Pacer(VirtualClock(), 0.0)
    with pytest.raises(OptionError, match="tolerance"):
        Pacer(VirtualClock(), 1.0, tolerance=-1)
    with pytest.raises(OptionError, match="time_scale"):
        ScaledClock(0)


def test_scaled_clock_runs_faster_than_wall_time():
    # an invariant, not a timing assertion: plant time is scale times the wall time elapsed
    c = ScaledClock(1000.0)
    w0 = time.monotonic()
    p0 = c.now()
    c.sleep_until(p0 + 20.0)  # 20 plant seconds = 20 ms of wall time
    before = time.monotonic()
    p1 = c.now()
    after = time.monotonic()
    assert p1 >= p0 + 20.0
    # c.now() = (monotonic - origin) * scale with origin <= w0
    assert (before - w0) * 1000.0 <= p1 + 1e-6
    assert p1 - p0 <= (after - w0) * 1000.0 + 1e-6


def test_monotonic_clock_sleep_until_past_returns_at_once():
    c = MonotonicClock()
    t = c.now()
    c.sleep_until(t - 10)
    assert c.now() >= t
