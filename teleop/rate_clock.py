"""A fixed-rate wall clock for the recorder: tick k is due at start + k / rate, and how late each tick was.

Deadlines are absolute (not "sleep one period after the last tick"), so a slow
tick does not shift every later one and an episode of N ticks lasts N / rate
of wall time. A tick that starts more than a tenth of a period after its
deadline counts as a missed deadline.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

MISSED_FRACTION = 0.1  # late by more than this fraction of a period: a missed deadline


@dataclass(frozen=True)
class Lateness:
    """How late the ticks started [ms]: median, 99th percentile and maximum, over `ticks` ticks."""

    ticks: int
    missed: int
    p50_ms: float
    p99_ms: float
    max_ms: float

    def line(self) -> str:
        return (f"{self.ticks} ticks, {self.missed} missed deadlines, lateness p50 {self.p50_ms:.2f} ms, "
                f"p99 {self.p99_ms:.2f} ms, max {self.max_ms:.2f} ms")


class RateClock:
    """Wait for tick deadlines at `rate_hz` [Hz]; `restart()` sets tick 0 to now."""

    def __init__(self, rate_hz: float) -> None:
        self.period = 1.0 / float(rate_hz)
        self._start = time.perf_counter()
        self._late: list[float] = []
        self.missed = 0

    def restart(self) -> None:
        """Make now the deadline of tick 0 (at the start of each episode)."""
        self._start = time.perf_counter()

    def wait(self, tick: int) -> float:
        """Sleep until tick `tick` is due; returns how late it started [s] (0 if on time)."""
        deadline = self._start + tick * self.period
        remaining = deadline - time.perf_counter()
        if remaining > 0:
            time.sleep(remaining)
        late = max(time.perf_counter() - deadline, 0.0)
        self._late.append(late)
        if late > MISSED_FRACTION * self.period:
            self.missed += 1
        return late

    def lateness(self) -> Lateness | None:
        """Statistics over every tick waited for so far; None before the first."""
        if not self._late:
            return None
        late_ms = np.array(self._late) * 1e3
        return Lateness(len(late_ms), self.missed, float(np.percentile(late_ms, 50)),
                        float(np.percentile(late_ms, 99)), float(late_ms.max()))
