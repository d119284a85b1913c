"""SignalLog: the samples live in the Context (one diagram, several
contexts, several logs; a clone carries its log), each sample sees the state
before the updates due at its time, and a diverging error stops the
Simulator with the reason in the log."""
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Integrator, LinearSystem

from dynmod_drake.harness.recording import SampleHookError, add_signal_log, sample_monitor

PERIOD = 0.125           # exact in binary: the sample times k / 8 are exact


def _diagram(limit=1.0):
    """error = x, x' = 1 (continuous); count: a discrete counter +1 every PERIOD."""
    builder = DiagramBuilder()
    one = builder.AddSystem(ConstantVectorSource([1.0]))
    x = builder.AddSystem(Integrator(1))
    builder.Connect(one.get_output_port(), x.get_input_port())
    counter = builder.AddSystem(LinearSystem(A=[[1.0]], B=[[1.0]], C=[[1.0]], D=[[0.0]], time_period=PERIOD))
    builder.Connect(one.get_output_port(), counter.get_input_port())
    log = add_signal_log(builder, {"error": x.get_output_port(), "count": counter.get_output_port()},
                         period=PERIOD, limit=limit)
    return builder.Build(), x, log


def _simulator(diagram, x, x0):
    sim = Simulator(diagram)
    x.set_integral_value(x.GetMyMutableContextFromRoot(sim.get_mutable_context()), [x0])
    sim.Initialize()
    return sim


def test_one_diagram_several_contexts_several_logs():
    diagram, x, log = _diagram(limit=100.0)
    a, b = _simulator(diagram, x, 0.0), _simulator(diagram, x, -3.0)
    a.AdvanceTo(0.5)                       # interleaved: each log is its context's own
    b.AdvanceTo(1.0)
    a.AdvanceTo(1.0)
    la, lb = log.log(a.get_context()), log.log(b.get_context())
    t = np.arange(9) * PERIOD
    for record, x0 in ((la, 0.0), (lb, -3.0)):
        np.testing.assert_array_equal(record["t"], t)
        np.testing.assert_allclose(record["error"][:, 0], x0 + t, atol=1e-12)
        # the state before the updates due at t_k: the counter has been updated k times
        np.testing.assert_array_equal(record["count"][:, 0], np.arange(9))
    assert log.stop(a.get_context()) is None and log.num_samples(b.get_context()) == 9


def test_a_clone_carries_its_log_and_clear_forgets_it():
    diagram, x, log = _diagram(limit=100.0)
    sim = _simulator(diagram, x, 0.0)
    sim.AdvanceTo(0.5)
    clone = Simulator(diagram, sim.get_context().Clone())    # initialized at t = 0.5: not sampled twice
    clone.AdvanceTo(1.0)
    assert log.num_samples(sim.get_context()) == 5
    np.testing.assert_array_equal(log.log(clone.get_context())["t"], np.arange(9) * PERIOD)
    log.clear(sim.get_mutable_context())
    assert log.num_samples(sim.get_context()) == 0 and log.num_samples(clone.get_context()) == 9
    sim.get_mutable_context().SetTime(0.0)                    # a context run again must be cleared first
    sim.Initialize()
    sim.AdvanceTo(0.25)
    assert log.num_samples(sim.get_context()) == 3
    clone.get_mutable_context().SetTime(0.5)                  # back in time without clear: refused
    with pytest.raises(RuntimeError, match="before this context's last sample"):
        clone.Initialize()


def test_a_context_without_samples_has_an_empty_log():
    """A fresh context, or one cleared: its log has 0 rows of each signal's width (it raised
    numpy's "cannot reshape array of size 0"), and latest says there is no sample yet."""
    diagram, x, log = _diagram(limit=100.0)
    context = diagram.CreateDefaultContext()
    empty = log.log(context)
    assert empty["t"].shape == (0,) and empty["error"].shape == (0, 1) and empty["count"].shape == (0, 1)
    with pytest.raises(ValueError, match="holds no sample yet"):
        log.latest(context)
    sim = _simulator(diagram, x, 0.0)
    sim.AdvanceTo(0.25)
    assert log.latest(sim.get_context())["error"][0] == pytest.approx(0.25)
    log.clear(sim.get_mutable_context())
    assert log.log(sim.get_context())["error"].shape == (0, 1)


@pytest.mark.parametrize("limit, x0, stop, reason", [
    (1.0, 0.0, 1.125, "|error| = 1.12 > limit 1"),           # the first sample past the limit
    (1.0, np.nan, 0.0, "non-finite tracking error"),        # already at the first sample
])
def test_a_diverging_error_stops_the_simulator_with_its_reason(limit, x0, stop, reason):
    diagram, x, log = _diagram(limit=limit)
    sim = Simulator(diagram)
    x.set_integral_value(x.GetMyMutableContextFromRoot(sim.get_mutable_context()), [x0])
    with pytest.raises(RuntimeError, match="failed with message"):
        sim.Initialize()
        sim.AdvanceTo(3.0)
    assert log.stop(sim.get_context()) == (stop, reason)
    assert sim.get_context().get_time() == stop
    assert log.log(sim.get_context())["t"][-1] == stop          # the samples up to the stop are kept
    other = _simulator(diagram, x, -0.5)                        # another context runs on
    other.AdvanceTo(1.5)
    assert log.stop(other.get_context()) is None


def test_a_monitor_hook_sees_each_sample_once_and_its_failure_is_no_divergence():
    diagram, x, log = _diagram(limit=100.0)
    seen = []
    sim = Simulator(diagram)
    sim.set_monitor(sample_monitor(log, lambda t, samples: seen.append((t, samples["count"][0]))))
    sim.Initialize()
    sim.AdvanceTo(0.5)
    assert seen == [(k * PERIOD, float(k)) for k in range(5)]

    def hook(t, samples):
        if t > 0.2:
            raise ValueError("boom")
    sim = Simulator(diagram)
    sim.set_monitor(sample_monitor(log, hook))
    with pytest.raises(SampleHookError, match="boom"):
        sim.AdvanceTo(1.0)
