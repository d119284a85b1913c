"""Outer-loop tick schedules: exactly periodic, or "around (not exactly)" a
period (paper Sec. VI: the UR10's outer loop ran at about 0.2 s) with seeded
jitter, realised as Drake events on a fine grid (never a sleep)."""
import numpy as np


class TickSchedule:
    """Tick times t_j of an outer loop.

    With ``jitter`` = 0 the ticks are j * period. Otherwise each interval is
    period (1 + U(-jitter, jitter)) rounded to a multiple of ``grid`` (default
    period / 40), drawn from a generator seeded with ``seed``; the blocks that
    follow the schedule declare a periodic event every ``grid`` and act only
    at ticks. Ticks are kept as integer grid counts, so no time is ever
    compared for equality.
    """

    def __init__(self, *, period, jitter=0.0, seed=0, grid=0.0):
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"period must be positive, got {period!r}")
        if not (0.0 <= jitter < 1.0):
            raise ValueError(f"jitter must be in [0, 1), got {jitter!r}")
        self.period, self.jitter = float(period), float(jitter)
        self.grid = float(grid) if grid else self.period / 40.0
        if self.jitter and self.grid > self.period * self.jitter:
            raise ValueError("the tick grid must be finer than the jitter")
        self._rng = np.random.default_rng(seed)
        self._ticks = [0]              # grid counts of the ticks
        self._set = {0}

    @property
    def periodic(self):
        return self.jitter == 0.0

    @property
    def event_period(self):
        """Period of the Drake events that realise the schedule."""
        return self.period if self.periodic else self.grid

    def _extend(self, k):
        while self._ticks[-1] <= k:
            step = self.period * (1.0 + self._rng.uniform(-self.jitter, self.jitter))
            self._ticks.append(self._ticks[-1] + max(1, int(round(step / self.grid))))
            self._set.add(self._ticks[-1])

    def step_at(self, t):
        """At an event time t: the length of the outer step starting there, or
        None if t is not a tick."""
        if self.periodic:
            return self.period
        k = int(round(t / self.grid))
        self._extend(k)
        if k not in self._set:
            return None
        j = self._ticks.index(k)
        return (self._ticks[j + 1] - k) * self.grid

    def times(self, until):
        """The tick times up to ``until`` (for plots and tests)."""
        if self.periodic:
            return np.arange(0.0, until + 1e-12, self.period)
        self._extend(int(np.ceil(until / self.grid)))
        k = np.array(self._ticks)
        return k[k * self.grid <= until + 1e-12] * self.grid
