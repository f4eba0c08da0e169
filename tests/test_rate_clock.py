"""The recorder's fixed-rate clock: absolute deadlines, lateness statistics, missed deadlines."""

from __future__ import annotations

import time

from teleop.rate_clock import RateClock


def test_ticks_keep_absolute_deadlines_so_a_slow_tick_does_not_shift_the_rest() -> None:
    clock = RateClock(100.0)
    start = time.perf_counter()
    clock.wait(0)
    time.sleep(0.035)  # tick 0's work overruns three periods
    late = clock.wait(1)
    for tick in range(2, 10):
        clock.wait(tick)
    elapsed = time.perf_counter() - start
    assert late > 0.02  # tick 1 was due at 10 ms and started after 35 ms
    assert 0.09 <= elapsed < 0.2  # ticks 4..9 were on their own deadlines: the run still ends near 90 ms
    stats = clock.lateness()
    assert stats.ticks == 10 and stats.missed >= 1
    assert stats.max_ms >= 20.0 and stats.p50_ms < stats.max_ms


def test_no_tick_no_statistics() -> None:
    assert RateClock(10.0).lateness() is None
