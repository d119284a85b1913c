"""The two-rate outer loop (schedule.adaptation_period, docs/two_rate.md):
the laws on every measurement, the command at the outer ticks, held. Its
events against a hand-written two-rate loop (PI and PID vendor, the paper's
and the robust law), the schedule's events with jitter and missed ticks in a
Simulator, and the stability limit of the loop through the held command."""
import copy

import numpy as np
import pytest
from conftest import started_context
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from dynmod_drake.control.config import DiagnosticsConfig, LawConfig, RobustLawConfig
from dynmod_drake.control.dynamic import DiagnosticDynamicLoop, DynamicLoop
from dynmod_drake.control.regressors import DynamicRegressor
from dynmod_drake.control.schedule import TickSchedule
from dynmod_drake.harness.recipes import controller_model
from dynmod_drake.harness.runner import run
from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, load_scenario, override, variants

T, TA = 0.02, 0.005                    # outer period, adaptation period: 4 events per period
LAM, LAM_I, LAM_P, GAMMA = (np.array([0.5, 0.4, 0.3]), np.array([100.0, 90.0, 80.0]),
                            np.array([60.0, 50.0, 40.0]), 0.5)
W0, WI0, WP0 = np.array([0.01, 0.02, 0.03]), np.array([1.0, 0.9, 0.8]), np.array([1.0, 1.1, 1.2])
KC = np.array([0.8, 0.7, 0.6])


def _loop(arm3, *, law="paper", pid=False, schedule=None, diagnostics=None, e_mod=0.0):
    Y = DynamicRegressor(arm3)
    args = dict(regressor=Y, period=T, Lambda=LAM, Gamma_d=GAMMA, Lambda_I=LAM_I, w0=W0, w_I0=WI0,
                a_d0=np.linspace(-1, 1, Y.num_params), law=LawConfig(type=law, robust=RobustLawConfig(e_mod=e_mod)),
                schedule=schedule or TickSchedule(period=T, adaptation_period=TA))
    if pid:
        args.update(vendor="pid_position", K_c=KC, Lambda_P=LAM_P, w_P0=WP0)
    if diagnostics is not None:
        return Y, DiagnosticDynamicLoop(diagnostics=DiagnosticsConfig(**diagnostics), **args)
    return Y, DynamicLoop(**args)


def _event(loop, context, t, state, q_r_dot, q_r_ddot):
    """The block's event at time t with these inputs (what the Simulator does)."""
    context.SetTime(t)
    loop.GetInputPort("state").FixValue(context, state)
    loop.GetInputPort("q_r_dot").FixValue(context, q_r_dot)
    loop.GetInputPort("q_r_ddot").FixValue(context, q_r_ddot)
    context.get_mutable_discrete_state().SetFrom(loop.EvalUniquePeriodicDiscreteUpdate(context))


class HandWritten:
    """The two-rate loop written out: at an outer tick the command from the
    estimates of that instant and the rate of q_r, held; at every event the
    laws over TA on that measurement (robust: s_+ = (I + T P)^-1 s with the
    outer period T, and the e-modification sized with T) and q_r, q_c, sigma
    over TA with the held rates."""

    def __init__(self, Y, *, pid, robust, e_mod):
        self.Y, self.pid, self.robust, self.e_mod = Y, pid, robust, e_mod
        self.q_r = self.q_c = np.array([0.1, 0.2, 0.3])
        self.sigma = np.zeros(3)
        self.w, self.wI, self.wP, self.a = W0.copy(), WI0.copy(), WP0.copy(), np.linspace(-1, 1, Y.num_params)

    def event(self, outer, q, v, qrd, qrdd):
        Yd = self.Y(q, v, qrd, qrdd)
        s, tau, h = v - qrd, Yd @ self.a, self.q_c - self.q_r
        if outer:
            if self.pid:
                self.q_c_dot = qrd + self.wP * (self.q_r - self.q_c) - self.wI * self.sigma + self.w * tau  # (48)
                self.q_r_rate = qrd + KC * (q - self.q_r)                                                  # (45)
                self.command = self.q_c + T * self.q_c_dot
            else:
                self.q_c_dot = qrd + self.wI * (self.q_r - self.q_c) + self.w * tau                       # (23)
                self.q_r_rate = qrd
                self.command = self.q_c_dot
            self.tau_held = tau
        leak = 0.0
        if self.robust:
            extra = LAM_I * self.sigma ** 2 + LAM_P * h ** 2 if self.pid else LAM_I * h ** 2
            P = np.diag(LAM * tau ** 2 + extra) + np.diag(np.maximum(self.w, 0)) @ (GAMMA * Yd @ Yd.T)
            s = np.linalg.solve(np.eye(3) + T * P, s)
            leak = self.e_mod * T * np.linalg.norm(s)
        w = self.w + TA * (-LAM * tau * s - leak * self.w)
        a = self.a + TA * (-GAMMA * Yd.T @ s - leak * self.a)
        if self.robust:
            w = np.maximum(w, 0.0)
        if self.pid:
            wI = np.maximum(self.wI + TA * LAM_I * self.sigma * s, 1e-3)                          # (52)
            self.wP = np.maximum(self.wP + TA * LAM_P * h * s, 1e-3)                              # (51)
        else:
            wI = np.maximum(self.wI + TA * LAM_I * h * s, 1e-3)                                   # (17)
        self.w, self.a, self.wI = w, a, wI
        self.q_r, self.q_c, self.sigma = (self.q_r + TA * self.q_r_rate, self.q_c + TA * self.q_c_dot,
                                          self.sigma + TA * h)


@pytest.mark.parametrize("pid", [False, True])
@pytest.mark.parametrize("law, e_mod", [("paper", 0.0), ("robust", 0.0), ("robust", 15.0)])
def test_events_against_the_hand_written_two_rate_loop(arm3, rng, pid, law, e_mod):
    """Two outer periods of four events each: the command, the compensation
    it used and q_r's rate change at the outer ticks only; the estimates,
    q_r, q_c and sigma step at every event on its measurement."""
    Y, loop = _loop(arm3, law=law, pid=pid, e_mod=e_mod)
    ref = HandWritten(Y, pid=pid, robust=law == "robust", e_mod=e_mod)
    ctx = started_context(loop, ref.q_r)
    for j in range(8):
        q, v, qrd, qrdd = 2.0 * rng.normal(size=(4, 3))
        outer = j % 4 == 0
        _event(loop, ctx, j * TA, np.r_[q, v], qrd, qrdd)
        ref.event(outer, q, v, qrd, qrdd)
        out = {name: loop.GetOutputPort(name).Eval(ctx) for name in
               ("command", "q_c", "q_r", "w_hat", "w_I_hat", "w_P_hat", "a_d_hat", "tau_hat")}
        for name, expected in (("command", ref.command), ("tau_hat", ref.tau_held), ("q_r", ref.q_r),
                               ("q_c", ref.q_c), ("w_hat", ref.w), ("a_d_hat", ref.a), ("w_I_hat", ref.wI)) \
                + ((("w_P_hat", ref.wP),) if pid else ()):
            np.testing.assert_allclose(out[name], expected, rtol=1e-10, atol=1e-12, err_msg=f"event {j}: {name}")
        parts = loop.unpack(np.array(ctx.get_discrete_state(0).value()))
        assert parts["T_outer"][0] == pytest.approx(T)


def test_equal_periods_are_the_one_rate_schedule():
    """An adaptation period equal to the outer period is the one-rate loop
    (no events between ticks); otherwise it must divide the event period."""
    assert TickSchedule(period=0.02, adaptation_period=0.02).adaptation_ratio == 0
    assert TickSchedule(period=0.02).adaptation_ratio == 0
    s = TickSchedule(period=0.2, jitter=0.1, adaptation_period=0.008)
    assert (s.grid, s.adaptation_ratio, s.event_period) == (0.008, 1, 0.008)     # the grid: the measurements
    assert TickSchedule(period=0.2, jitter=0.1, grid=0.004, adaptation_period=0.002).adaptation_ratio == 2
    with pytest.raises(ValueError, match="must divide the period"):
        TickSchedule(period=0.02, adaptation_period=0.003)
    with pytest.raises(ValueError, match="must divide the tick grid"):
        TickSchedule(period=0.2, jitter=0.1, grid=0.005, adaptation_period=0.002)


def _simulated(loop, duration, inputs):
    """The loop in a Diagram with constant inputs; the command, w_hat and
    a_d_hat after every adaptation period."""
    builder = DiagramBuilder()
    builder.AddSystem(loop)
    for name, value in inputs.items():
        src = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(src.get_output_port(), loop.GetInputPort(name))
    sim = Simulator(builder.Build())
    sim.Initialize()
    context = loop.GetMyContextFromRoot(sim.get_context())
    step = loop.schedule.adaptation_period
    rows = []
    for k in range(1, int(round(duration / step)) + 1):
        sim.AdvanceTo(k * step)       # the events at (k - 1) step have run
        rows.append([loop.GetOutputPort(name).Eval(context).copy() for name in ("command", "w_hat", "a_d_hat")])
    return [np.array(c) for c in zip(*rows)]


def test_jittered_outer_ticks_with_adaptation_on_every_measurement(arm3, rng):
    """A jittered schedule on a 2 ms grid with 2 ms adaptation: the command
    changes exactly after the schedule's ticks, the estimates after every
    event (constant s != 0 moves them every time)."""
    schedule = TickSchedule(period=T, jitter=0.3, seed=3, adaptation_period=0.002)
    Y, loop = _loop(arm3, schedule=schedule)
    q, v, qrd = rng.normal(size=(3, 3))
    command, w, a = _simulated(loop, 0.2, {"state": np.r_[q, v], "q_r_dot": qrd, "q_r_ddot": np.zeros(3)})
    ticks = np.round(schedule.times(0.2) / 0.002).astype(int)        # event indices of the outer ticks
    changed = np.flatnonzero(np.any(np.diff(command, axis=0) != 0, axis=1)) + 1
    assert len(ticks) > 5 and set(changed) == {k for k in ticks[1:] if k < len(command)}
    assert np.all(np.any(np.diff(w, axis=0) != 0, axis=1)) and np.all(np.any(np.diff(a, axis=0) != 0, axis=1))
    intervals = np.diff(ticks)
    assert len(set(intervals)) > 1                                  # jittered


def test_missed_outer_ticks_hold_the_command_and_keep_adapting(arm3, rng):
    """An outer tick the schedule misses (an overrun of the command's
    computation) holds the command; the laws go on at every measurement."""
    schedule = TickSchedule(period=T, adaptation_period=TA, missed_probability=0.5, missed_seed=1)
    missed = [j for j in range(1, 10) if schedule.missed(j)]
    assert missed
    Y, loop = _loop(arm3, schedule=schedule)
    q, v, qrd = rng.normal(size=(3, 3))
    command, w, _ = _simulated(loop, 10 * T, {"state": np.r_[q, v], "q_r_dot": qrd, "q_r_ddot": np.zeros(3)})
    changed = set(np.flatnonzero(np.any(np.diff(command, axis=0) != 0, axis=1)) + 1)
    assert changed == {4 * j for j in range(1, 10) if j not in missed}
    assert np.all(np.any(np.diff(w, axis=0) != 0, axis=1))


def test_the_diagnostic_loop_runs_the_same_two_rate_events(arm3, rng):
    """A DiagnosticDynamicLoop whose diagnostics change nothing here
    (robust_period: outer, the default, with exact integration off) gives
    the DynamicLoop's events; with robust_period: adaptation the robust step
    is normalized for the adaptation period."""
    _, plain = _loop(arm3, law="robust")
    _, diag = _loop(arm3, law="robust", diagnostics=dict(average_tau=1.0))
    _, short = _loop(arm3, law="robust", diagnostics=dict(robust_period="adaptation"))
    contexts = [started_context(loop, [0.1, 0.2, 0.3]) for loop in (plain, diag, short)]
    for j in range(5):
        q, v, qrd, qrdd = 2.0 * rng.normal(size=(4, 3))
        for loop, ctx in zip((plain, diag, short), contexts):
            _event(loop, ctx, j * TA, np.r_[q, v], qrd, qrdd)
    x = [np.array(ctx.get_discrete_state(0).value()) for ctx in contexts]
    np.testing.assert_array_equal(x[0], x[1])
    assert not np.allclose(plain.unpack(x[0])["w_hat"], plain.unpack(x[2])["w_hat"])


def test_skip_late_is_refused_with_two_rates(arm3):
    with pytest.raises(ValueError, match="one-rate"):
        _loop(arm3, law="robust", schedule=TickSchedule(period=T, jitter=0.3, grid=0.002, adaptation_period=0.002),
              diagnostics=dict(skip_late=True))


def _regulation(T_outer, a, adaptation_period):
    """joint_direct regulated at q = 0 with a_d_hat frozen at the model's a_d
    and Lambda chosen so that T Lambda_i tau_i^2 = a on joints 2 and 3
    (docs/sampled_data.md, section 2.4); whether it diverges in 6 s."""
    scn = variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))["joint_direct_paper_gains"]
    reg = DynamicRegressor(controller_model(scn))
    tau = reg(*[np.zeros(3)] * 4) @ reg.a_true
    lam = a / (T_outer * np.maximum(tau ** 2, 1e-9))
    lam[0] = lam[1]
    scn = override(scn, dict(duration=6.0, desired=dict(amplitude=[0.0] * 3, bias=[0.0] * 3),
                             schedule=dict(period=T_outer, adaptation_period=adaptation_period),
                             gains=dict(Lambda=lam.tolist(), Gamma_d=[1e-12], a_d0=reg.a_true.tolist(), w0=[0.0])))
    return run(copy.deepcopy(scn)).metrics["diverged"]


@pytest.mark.slow
def test_the_held_command_closes_the_loop_at_the_outer_period_without_its_delay():
    """The index that matters is T_outer lambda (the estimates reach s only
    through the command held over the outer period), and the averaging over
    the period removes the one-tick delay: at T = 20 ms the one-rate loop
    diverges at T Lambda tau^2 = 1.5 (its limit is about 1), the two-rate
    loop with 2 ms adaptation converges there and diverges at 3.2 (the
    model of docs/two_rate.md, section 2: about 2.1-2.5)."""
    assert _regulation(0.02, 1.5, 0.0)
    assert not _regulation(0.02, 1.5, 0.002)
    assert _regulation(0.02, 3.2, 0.002)


def test_joint_direct_with_the_papers_gains_at_two_rates(cached_run):
    """The target of docs/two_rate.md, section 5: with the paper's gains, a
    20 ms command and the laws on every 2 ms measurement (the robust law,
    ``joint_direct_multirate``), the largest error over the last 5 s is at
    most 0.15 deg (at one rate the same law ends above 0.4 deg), with the
    applied index below 1 at every outer tick and w_hat bounded."""
    scn = variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))["joint_direct_multirate"]
    assert (scn.schedule.period, scn.schedule.adaptation_period) == (0.02, 0.002)
    r = cached_run(scn)
    m = r.metrics
    assert m["units"] == "deg" and not m["diverged"]
    assert m["max_error_last_5s"] <= 0.15
    assert np.all(r.log["index"][1:, 1] < 1.0)
    t, w = r.log["t"], np.abs(r.log["w_hat"])
    assert w[t > 10].max() <= 1.5 * w[t <= 10].max()
