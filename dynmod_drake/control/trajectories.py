"""Desired trajectories q_d(t) / x_d(t) with their first two derivatives."""
import math
from dataclasses import dataclass, field
from typing import List

import numba
import numpy as np
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import Trajectory

from . import kernel_cache
from ..validation import check_sinusoid, checked_number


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

    def __post_init__(self):
        check_sinusoid("Sinusoid", self)     # the checks of the scenario loader's desired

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
        b, a, ph = self._arrays()
        w = float(self.omega)
        arg = w * t + ph
        sin = np.sin(arg)
        return b + a * sin, a * w * np.cos(arg), -(a * w * w) * sin


class SinusoidTrajectory(Trajectory):
    """A Sinusoid as a Drake ``Trajectory`` with its derivatives of every
    order (``MakeDerivative``, ``EvalDerivative``): order k is
    c_k sin(omega t + phase) or c_k cos(...) (the cycle sin, cos, -sin, -cos),
    c_k = amplitude omega^k, plus the bias at order 0; orders 0-2 are
    evaluated exactly as ``Sinusoid.__call__`` (the same floating-point
    operations). Defined for all t.

    Its value is a column of ``stack`` x m rows: the orders ``order``, ...,
    ``order + stack - 1`` stacked (default one order, m rows). With
    ``stack=3`` one evaluation gives [y_d; y_d'; y_d''] (one call into
    Python, one sine and one cosine, for what would otherwise be three)."""

    def __init__(self, sinusoid, order=0, stack=1):
        Trajectory.__init__(self)
        if isinstance(sinusoid, Sinusoid):
            check_sinusoid("desired", sinusoid)        # changed since it was made: found now, not at t = 0
            b, a, ph = sinusoid._arrays()
            sinusoid = (b, a, ph, float(sinusoid.omega))
        for name, value, least in (("derivative order", order, 0), ("stack", stack, 1)):
            if int(value) != value or value < least:
                raise ValueError(f"the {name} must be an integer >= {least}, got {value!r}")
        self._args = sinusoid
        b, a, ph, w = sinusoid
        self._order, self._stack = int(order), int(stack)
        self._b, self._ph, self._w = b, ph, w
        coefficients, cosines = [], []
        c = a
        for _ in range(self._order):
            c = c * w                      # a w, a w w, ...: Sinusoid's own products
        for k in range(self._order, self._order + self._stack):
            coefficients.append(-c if k % 4 in (2, 3) else c)
            cosines.append(k % 2 == 1)
            c = c * w
        self._c = np.concatenate(coefficients)
        self._cosines = np.array(cosines, dtype=np.bool_)
        self._m = b.size

    def do_rows(self):
        return self._m * self._stack

    def do_cols(self):
        return 1

    def do_start_time(self):
        return -np.inf

    def do_end_time(self):
        return np.inf

    def DoHasDerivative(self):
        return True

    def DoMakeDerivative(self, derivative_order):
        return SinusoidTrajectory(self._args, self._order + derivative_order, self._stack)

    def DoEvalDerivative(self, t, derivative_order):
        return SinusoidTrajectory(self._args, self._order + derivative_order, self._stack).do_value(t)

    def do_Clone(self):
        return SinusoidTrajectory(self._args, self._order, self._stack)

    def __deepcopy__(self, memo):     # Clone() of a Python Trajectory goes through deepcopy
        return self.do_Clone()

    def do_value(self, t):
        return _stacked_value(float(t), float(self._w), self._ph, self._c, self._b, self._cosines,
                              self._order == 0)


@numba.njit(cache=True)
def _stacked_value(t, w, ph, c, b, cosines, bias):
    """SinusoidTrajectory's value: block k (m rows) is c_k sin(w t + ph) or
    c_k cos(w t + ph) (``cosines[k]``), plus b on block 0 if ``bias``; as a
    column. Element by element the operations of ``Sinusoid.__call__``
    (one compiled call: a Python trajectory is evaluated from C++ at every
    tick of the controller)."""
    m = ph.shape[0]
    out = np.empty((m * cosines.shape[0], 1))
    for i in range(m):
        arg = w * t + ph[i]
        sin, cos = math.sin(arg), math.cos(arg)
        for k in range(cosines.shape[0]):
            out[k * m + i, 0] = c[k * m + i] * (cos if cosines[k] else sin)
        if bias:
            out[i, 0] = b[i] + out[i, 0]
    return out


def desired_source(sinusoid):
    """A Sinusoid as a Drake source: ``TrajectorySource`` of its
    SinusoidTrajectory with the orders 0-2 stacked, one output [y_d; y_d';
    y_d''] (3 m entries). A C++ leaf, because every leaf of a Diagram costs
    time at each integrator step whether or not it is evaluated, a Python
    leaf about twice a C++ one (``dynmod bench``: ``python_leaf_us_per_step``,
    ``cpp_leaf_us_per_step``); the trajectory's Python value is computed
    only when the output is evaluated (the controller's ticks and the
    logged samples), in one call.

    .. pydrake_system::

        name: TrajectorySource
        output_ports:
        - y0
    """
    return TrajectorySource(SinusoidTrajectory(sinusoid, stack=3), output_derivative_order=0)


def split_desired(value, m):
    """(y_d, y_d', y_d'') from a ``desired`` vector of 3 m entries."""
    return value[:m], value[m:2 * m], value[2 * m:]


#: The default swing of every driven joint (rad, or m for a prismatic joint) and its rate (rad/s).
SWING_AMPLITUDE, SWING_PRISMATIC, SWING_OMEGA = 0.25, 0.025, 1.0


def swing(q0, *, lower=None, upper=None, prismatic=None, amplitude=SWING_AMPLITUDE, omega=SWING_OMEGA):
    """The same swing of every joint from rest at q0: q_d = q0 + a (1 - cos(omega t)),
    a = +amplitude (``SWING_PRISMATIC`` for the joints flagged in
    ``prismatic``), or -amplitude where q0 + 2 amplitude would pass the
    joint's upper limit, shrunk to fit between the limits if neither fits."""
    q0_given = q0
    try:
        q0 = np.atleast_1d(np.asarray(q0, float))
    except (TypeError, ValueError):
        q0 = np.array([np.nan])
    if not (q0.ndim == 1 and q0.size and np.all(np.isfinite(q0))):
        raise ValueError(f"swing: q0 must be a list of finite numbers (one per joint), got {q0_given!r}"[:300])
    for name, value in (("amplitude", amplitude), ("omega", omega)):
        checked_number(f"swing: {name}", value, low=0.0)
    n = q0.size

    def per_joint(name, value, default):
        v = np.full(n, default) if value is None else np.asarray(value).ravel()
        if v.size not in (1, n):
            raise ValueError(f"swing: {name} must have 1 or one entry per joint of q0 ({n}), got {v.size}")
        return np.broadcast_to(v, (n,))
    lower, upper = per_joint("lower", lower, -np.inf).astype(float), per_joint("upper", upper, np.inf).astype(float)
    prismatic = per_joint("prismatic", prismatic, False)
    a = np.where(np.asarray(prismatic if prismatic is not None else np.zeros(n), bool), SWING_PRISMATIC, amplitude)
    room_up, room_down = (upper - q0) / 2, (q0 - lower) / 2
    a = np.where(room_up >= a, a, np.where(room_down >= a, -a, np.where(room_up >= room_down, room_up, -room_down)))
    return Sinusoid(bias=(q0 + a).tolist(), amplitude=a.tolist(), omega=float(omega),
                    phase=[-math.pi / 2] * n)


kernel_cache.check(_stacked_value)      # numba's cache holds the kernels of these sources (kernel_cache)
