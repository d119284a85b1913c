"""Recording a run: named signals sampled at a fixed period into the Context,
and the stop when the tracking error diverges.

:class:`SignalLog` is one system of the diagram. Its samples live in its
Context (a cache entry that nothing invalidates, as Drake's own
``VectorLogSink`` keeps its log), so one diagram simulated in several
Contexts keeps one log per Context, and a cloned Context carries its log
with it. It samples at t_k = k * period with a periodic publish event,
which sees the state before the discrete updates due at t_k (Drake
publishes at the end of the step that reaches t_k, and updates at the
start of the next one). When the tracking error of a sample is not finite
or its norm exceeds the limit, the event returns ``EventStatus.Failed``:
the Simulator stops there (``AdvanceTo`` raises), and :meth:`SignalLog.stop`
gives the time and the reason.

Why one Python leaf and not a ``VectorLogSink`` per signal with a
Simulator monitor: every system costs time at each integrator step, and a
Python monitor is called after every step; the signals of joint_direct as
sinks with a monitor cost several times what this one leaf costs (the
measurements: docs/drake_notes.md, "Logging and stopping"). A monitor is used where
its cost does not matter: the live view (:func:`sample_monitor`).
"""
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem, ValueProducer

from . import stopping
from ..validation import type_name


class SampleHookError(Exception):
    """An ``on_sample`` hook of :func:`sample_monitor` raised (not a
    RuntimeError, so that a run does not report it as a divergence of the
    simulation)."""


class _Samples:
    """What a SignalLog recorded in one Context: sample times, one list of
    rows per signal, and why it stopped the run ((t, reason) or None)."""

    def __init__(self, names):
        self.times, self.rows, self.stop = [], [[] for _ in names], None


class SignalLog(LeafSystem):
    """Records named vector signals every ``period`` seconds, in the Context,
    and stops the simulation (``EventStatus.Failed``) when the tracking error
    is not finite or its norm exceeds ``limit``.

    .. pydrake_system::

        name: SignalLog
        input_ports:
        - <one per signal, e.g. error, state, controller_state>

    Parameters
    ----------
    sizes : dict name -> size of each recorded signal (the input ports, in
        this order).
    period : sampling period (s); None: no periodic sampling, a sample is
        taken at each ``ForcedPublish`` (a loop that sets the inputs itself).
    limit : largest allowed norm of the ``error`` signal.
    error : name of the tracking-error signal in ``sizes``.
    splitters : optional dict name -> function; the samples of ``name``
        (one row per sample) are replaced in :meth:`log` by the dict of named
        arrays the function returns (e.g. a controller's state vector split
        into its estimates).
    """

    def __init__(self, *, sizes, period, limit, error="error", splitters=None):
        super().__init__()
        if period is not None and not (np.isfinite(period) and period > 0):
            raise ValueError(f"period must be positive, got {period!r}")
        if error not in sizes:
            raise ValueError(f"the recorded signals must include the error signal {error!r}")
        self.period = None if period is None else float(period)
        self._limit = float(limit)
        self._names = list(sizes)
        self._inputs = [self.DeclareVectorInputPort(name, size) for name, size in sizes.items()]
        self._error = self._names.index(error)
        self._splitters = dict(splitters or {})
        names = self._names
        self._samples = self.DeclareCacheEntry(
            "samples", ValueProducer(allocate=lambda: AbstractValue.Make(_Samples(names)),
                                     calc=lambda context, value: None),
            prerequisites_of_calc={self.nothing_ticket()})
        if self.period is None:
            self.DeclareForcedPublishEvent(self._sample)
        else:
            self.DeclarePeriodicPublishEvent(period_sec=self.period, offset_sec=0.0, publish=self._sample)

    def _record(self, root_context):
        return self._samples.Eval(self.GetMyContextFromRoot(root_context))

    def _sample(self, context):
        """Record every input at the context's time, then check the error.
        A time already sampled (a new Simulator initialized at a sample time)
        is not sampled again; a time before the last sample fails (clear the
        log to simulate a context again from the start)."""
        stopping.raise_if_requested()       # a Ctrl-C whose exception was dropped (stopping.py)
        record = self._samples.Eval(context)
        t = context.get_time()
        if record.times and t <= record.times[-1]:
            if t == record.times[-1]:
                return None
            return EventStatus.Failed(None, f"t = {t} is before this context's last sample at "
                                            f"{record.times[-1]}; SignalLog.clear(context) to record a new run")
        values = [port.Eval(context) for port in self._inputs]       # Eval returns a copy
        record.times.append(t)
        for rows, value in zip(record.rows, values):
            rows.append(value)
        norm = math.hypot(*values[self._error])                       # no overflow for huge errors
        if not math.isfinite(norm):
            record.stop = (t, "non-finite tracking error")
        elif norm > self._limit:
            record.stop = (t, f"|error| = {norm:.3g} > limit {self._limit:g}")
        else:
            return None
        return EventStatus.Failed(None, record.stop[1])

    def clear(self, root_context):
        """Forget the samples of ``root_context`` (to simulate it again from the start)."""
        self._record(root_context).__init__(self._names)

    def num_samples(self, root_context):
        """How many samples ``root_context`` holds."""
        return len(self._record(root_context).times)

    def stop(self, root_context):
        """(t, reason) if this log stopped the run in ``root_context``, else None."""
        return self._record(root_context).stop

    def latest(self, root_context):
        """{name: a copy of the last sample} of ``root_context`` (a
        ValueError if it holds none yet)."""
        record = self._record(root_context)
        if not record.times:
            raise ValueError("this context holds no sample yet (simulate it, or ForcedPublish a loop's inputs)")
        return {name: rows[-1].copy() for name, rows in zip(self._names, record.rows)}

    def log(self, root_context):
        """The signals recorded in ``root_context`` as arrays (one row per
        sample; none: 0 rows) and "t"."""
        record = self._record(root_context)
        k = len(record.times)
        out = {}
        for name, rows, port in zip(self._names, record.rows, self._inputs):
            X = np.array(rows[:k], dtype=float).reshape(k, port.size())
            if name in self._splitters:
                out.update(self._splitters[name](X))
            else:
                out[name] = X
        out["t"] = np.array(record.times)
        return out


def add_signal_log(builder, ports, *, period, limit, error="error", splitters=None):
    """Add a :class:`SignalLog` named "signal_log" to ``builder`` recording
    ``ports`` (dict name -> OutputPort of a system in ``builder``) and
    connect them; returns it."""
    log = builder.AddNamedSystem("signal_log", SignalLog(
        sizes={name: port.size() for name, port in ports.items()}, period=period, limit=limit,
        error=error, splitters=splitters))
    for name, port in ports.items():
        builder.Connect(port, log.GetInputPort(name))
    return log


def sample_monitor(signals, on_sample):
    """A Simulator monitor (``Simulator.set_monitor``) that calls
    ``on_sample(t, signals.latest(root))`` after each new sample of the
    SignalLog ``signals`` (e.g. a live view). An exception of the hook is a
    SampleHookError, never read as a divergence. It runs after every
    integrator step (docs/drake_notes.md, "Logging and stopping", has its
    cost): use it only when a hook is wanted."""
    seen = [0]

    def monitor(root_context):
        k = signals.num_samples(root_context)
        if k > seen[0]:
            seen[0] = k
            t = root_context.get_time()
            try:
                on_sample(t, signals.latest(root_context))
            except Exception as e:      # not the simulation's failure: never read as a divergence
                raise SampleHookError(f"the on_sample hook failed at t = {t:g} s: "
                                      f"{type_name(e)}: {e}") from e
        return None
    return monitor
