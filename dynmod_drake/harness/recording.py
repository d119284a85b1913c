"""Recording a simulation: named output ports sampled at a fixed period, and
the divergence check.

The Recorder is not a system of the diagram. Every system in a Diagram costs
time at each integrator step (about 0.6 us for a C++ leaf and 1.1 us for a
Python one here, at 2000 steps per simulated second), so the samples are
taken between ``Simulator.AdvanceTo`` calls instead: :func:`advance` stops
the simulation at each sample time t_k = k * period and evaluates the ports.

At t_k the sample sees the state before the discrete updates due at t_k:
``AdvanceTo(t_k)`` integrates up to t_k and leaves the updates of that time
to the next call (the same instant a publish event at t_k would see).
"""
import math

import numpy as np

from ..validation import DivergedError


class SampleHookError(Exception):
    """An ``on_sample`` hook of :func:`advance` raised (not a RuntimeError, so
    that a run does not report it as a divergence of the simulation)."""


class _Record:
    """The samples of one root context."""

    def __init__(self, root, ports):
        self.root = root                       # kept alive: the record is keyed by its id
        self.contexts = [(name, port, port.get_system().GetMyContextFromRoot(root))
                         for name, port in ports.items()]
        self.times, self.samples = [], {name: [] for name in ports}
        self.rows = [self.samples[name] for name in ports]     # in the order of ``contexts``


class Recorder:
    """Samples named output ports of a diagram and stops a run (raises
    DivergedError) when the tracking error is not finite or its norm exceeds
    ``limit``. It keeps one record per root context, so one diagram can be
    simulated in several contexts (several Simulators) and each has its log.

    Parameters
    ----------
    ports : dict name -> OutputPort of a system of the diagram (or of the
        diagram itself).
    period : sampling period (s).
    limit : largest allowed norm of the ``error`` signal.
    error : name of the tracking-error signal in ``ports``.
    splitters : optional dict name -> function; the samples of ``name``
        (one row per sample) are replaced in :meth:`log` by the dict of named
        arrays the function returns (e.g. a controller's state vector split
        into its estimates).
    """

    def __init__(self, *, ports, period, limit, error="error", splitters=None):
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"period must be positive, got {period!r}")
        if error not in ports:
            raise ValueError(f"the recorded signals must include the error signal {error!r}")
        self.period = float(period)
        self._limit = float(limit)
        self._ports = dict(ports)
        self._error = error
        self._splitters = dict(splitters or {})
        self._records = {}

    def _record(self, root_context, create=False):
        record = self._records.get(id(root_context))
        if record is None or record.root is not root_context:
            if not create:
                raise ValueError("nothing was recorded in this context")
            record = self._records[id(root_context)] = _Record(root_context, self._ports)
        return record

    def clear(self, root_context):
        """Forget the samples of ``root_context`` (to simulate it again from the start)."""
        self._records.pop(id(root_context), None)

    def last_time(self, root_context):
        """Time of the last sample in ``root_context`` (None if none)."""
        record = self._records.get(id(root_context))
        return record.times[-1] if record is not None and record.root is root_context and record.times else None

    def sample(self, root_context):
        """Record every port at the root context's time, then check the error.
        A time before the context's last sample is a ValueError (clear first)."""
        record = self._record(root_context, create=True)
        t = root_context.get_time()
        if record.times and t < record.times[-1]:
            raise ValueError(f"t = {t} is before this context's last sample at {record.times[-1]}; "
                             "Recorder.clear(context) to record a new run in it")
        values = [port.Eval(context) for _, port, context in record.contexts]   # Eval returns a copy
        record.times.append(t)                # after every port evaluated: rows stay aligned
        for rows, value in zip(record.rows, values):
            rows.append(value)
        norm = math.hypot(*record.samples[self._error][-1])     # no overflow for huge errors
        if not math.isfinite(norm):
            raise DivergedError(t, "non-finite tracking error")
        if norm > self._limit:
            raise DivergedError(t, f"|error| = {norm:.3g} > limit {self._limit:g}")

    def latest(self, root_context):
        """{name: a copy of the last sample} of ``root_context`` (the values
        of the last :meth:`sample`)."""
        record = self._record(root_context)
        return {name: rows[-1].copy() for name, rows in record.samples.items()}

    def log(self, root_context):
        """The signals recorded in ``root_context`` as arrays (one row per
        sample) and "t"."""
        record = self._record(root_context)
        k = len(record.times)
        out = {}
        for name, rows in record.samples.items():
            X = np.array(rows[:k]).reshape(k, -1)
            if name in self._splitters:
                out.update(self._splitters[name](X))
            else:
                out[name] = X
        out["t"] = np.array(record.times)
        return out


def advance(simulator, recorder, t_final, on_sample=None):
    """Advance ``simulator`` to ``t_final``, sampling ``recorder`` at every
    t_k = k * period in [current time, t_final] (the first sample at the
    current time if it is a sample time and not yet recorded); after each
    sample ``on_sample(t_k, recorder.latest(context))`` if given (e.g. a live
    view). Raises the DivergedError of a block or of the recorder (the
    samples up to it are kept), and ValueError for a t_final before the
    current time."""
    context = simulator.get_context()
    if t_final < context.get_time():
        raise ValueError(f"cannot advance backwards: t_final = {t_final} < current time "
                         f"{context.get_time()}")
    T = recorder.period
    k = int(np.ceil(context.get_time() / T - 1e-9))
    last = recorder.last_time(context)
    if last is not None and k * T <= last:
        k += 1
    while k * T <= t_final:
        # AdvanceTo(now) would run the updates due now: sample without it.
        if k * T > context.get_time():
            simulator.AdvanceTo(k * T)
        recorder.sample(context)
        if on_sample is not None:
            try:
                on_sample(context.get_time(), recorder.latest(context))
            except Exception as e:      # not the simulation's failure: never read as a divergence
                raise SampleHookError(f"the on_sample hook failed at t = {context.get_time():g} s: "
                                      f"{type(e).__name__}: {e}") from e
        k += 1
    if context.get_time() < t_final:
        simulator.AdvanceTo(t_final)
