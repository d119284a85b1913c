"""Desired trajectories q_d(t) / x_d(t) with their first two derivatives."""
from dataclasses import dataclass, field
from typing import List

import numpy as np


@dataclass
class Sinusoid:
    """Per-coordinate sinusoid y_d(t) = bias + amplitude * sin(omega t + phase).

    The paper's joint trajectory q_d = 36 [1 - cos(pi t), sin(pi t), sin(pi t)] deg
    is bias = [36, 0, 0], amplitude = [36, 36, 36], omega = pi,
    phase = [-pi/2, 0, 0], degrees = true.
    """
    bias: List[float] = field(default_factory=list)
    amplitude: List[float] = field(default_factory=list)
    omega: float = 1.0             # rad/s, shared by all coordinates
    phase: List[float] = field(default_factory=list)   # rad
    degrees: bool = False          # bias and amplitude are in degrees

    def _arrays(self):
        size = max(len(self.bias), len(self.amplitude), len(self.phase))
        def arr(v, name):
            a = np.asarray(v, float)
            if a.size == 0:
                return np.zeros(size)
            if a.shape != (size,):
                raise ValueError(f"Sinusoid.{name} must have {size} entries, got {list(v)}")
            return a
        scale = np.pi / 180.0 if self.degrees else 1.0
        return scale * arr(self.bias, "bias"), scale * arr(self.amplitude, "amplitude"), arr(self.phase, "phase")

    @property
    def size(self):
        return self._arrays()[0].size

    def period(self):
        """2 pi / omega, or None for a constant (regulation) target."""
        if self.omega <= 0 or not np.any(self._arrays()[1]):
            return None
        return 2.0 * np.pi / float(self.omega)

    def __call__(self, t):
        """Return (y_d, y_d', y_d'') at time t."""
        return self.compiled()(t)

    def compiled(self):
        """A fast callable t -> (y_d, y_d', y_d'') with the arrays built once
        (the fields must not change afterwards). The last sample is kept: the
        blocks of an outer loop ask for the same time several times per tick.
        The arrays returned are read-only."""
        b, a, ph = self._arrays()
        w = float(self.omega)
        a_w, a_ww = a * w, a * w * w
        last = [None, None]

        def sample(t):
            if t == last[0]:
                return last[1]
            arg = w * t + ph
            sin = np.sin(arg)
            out = (b + a * sin, a_w * np.cos(arg), -a_ww * sin)
            for y in out:
                y.flags.writeable = False
            last[0], last[1] = t, out
            return out
        return sample
