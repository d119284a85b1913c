"""DynamicLoop against the hand-written laws, eqs. (23), (12), (25), (16), (17)."""
import numpy as np
import pytest
from conftest import started_context

from dynmod_drake.control.config import LawConfig, RobustLawConfig
from dynmod_drake.control.dynamic import DynamicLoop
from dynmod_drake.validation import DivergedError
from dynmod_drake.control.regressors import DynamicRegressor


def make_loop(arm3, **kw):
    Y = DynamicRegressor(arm3)
    args = dict(regressor=Y, period=0.02, Lambda=[0.5, 0.4, 0.3], Gamma_d=0.5,
                Lambda_I=[100.0, 90.0, 80.0], w0=[0.01, 0.02, 0.03],
                w_I0=[1.0, 0.9, 0.8], a_d0=np.linspace(-1, 1, Y.num_params))
    args.update(kw)
    return Y, DynamicLoop(**args)


def step(loop, context, state, q_r_dot, q_r_ddot, tau_extra=None):
    loop.GetInputPort("state").FixValue(context, state)
    loop.GetInputPort("q_r_dot").FixValue(context, q_r_dot)
    loop.GetInputPort("q_r_ddot").FixValue(context, q_r_ddot)
    if tau_extra is not None:
        loop.GetInputPort("tau_extra").FixValue(context, tau_extra)
    # One tick of the block's periodic update (what the Simulator does at t_j).
    new = loop.EvalUniquePeriodicDiscreteUpdate(context)
    for group in range(new.num_groups()):
        context.SetDiscreteState(group, new.get_vector(group).value())


def test_two_updates_against_hand_written_laws(arm3, rng):
    Y, loop = make_loop(arm3)
    ctx = started_context(loop, [0.1, 0.2, 0.3])
    T = 0.02
    Lam, LamI, G = np.array([0.5, 0.4, 0.3]), np.array([100.0, 90.0, 80.0]), 0.5
    q_r = q_c = np.array([0.1, 0.2, 0.3])
    w, wI, a = np.array([0.01, 0.02, 0.03]), np.array([1.0, 0.9, 0.8]), np.linspace(-1, 1, Y.num_params)
    for k in range(2):
        q, v, qrd, qrdd, extra = rng.normal(size=(5, 3))
        step(loop, ctx, np.r_[q, v], qrd, qrdd, extra if k else None)
        extra = extra if k else np.zeros(3)
        Yd = Y(q, v, qrd, qrdd)
        s = v - qrd
        tau = Yd @ a + extra
        q_c_dot = qrd + wI * (q_r - q_c) + w * tau                 # eq. (23) / (11)
        q_r, q_c, w, a, wI = (q_r + T * qrd, q_c + T * q_c_dot, w - T * Lam * tau * s,
                              a - T * G * Yd.T @ s, np.maximum(wI + T * LamI * (q_c - q_r) * s, 1e-3))
        out = {name: loop.GetOutputPort(name).Eval(ctx) for name in
               ("command", "q_c", "q_r", "w_hat", "w_I_hat", "a_d_hat", "tau_hat")}
        np.testing.assert_allclose(out["command"], q_c_dot, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(out["tau_hat"], tau, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(out["q_r"], q_r, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(out["q_c"], q_c, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(out["w_hat"], w, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(out["a_d_hat"], a, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(out["w_I_hat"], wI, rtol=1e-12, atol=1e-14)


def test_w_I_projection_keeps_a_positive_floor(arm3):
    _, loop = make_loop(arm3, w_I0=[0.01, 0.01, 0.01], Lambda_I=1e4, w_I_floor=0.005)
    ctx = started_context(loop, [0.1, 0.2, 0.3])
    x = ctx.get_discrete_state_vector().CopyToVector()
    parts = loop.unpack(x)          # views into x
    parts["q_c"][:] = parts["q_r"] + np.array([1.0, 1.0, -1.0])
    ctx.SetDiscreteState(x)
    # s = q' - q_r' = -1: w_I_hat' = Lambda_I (q_c - q_r) s = -1e4 on joints 1, 2, +1e4 on joint 3.
    step(loop, ctx, np.r_[np.zeros(3), -np.ones(3)], np.zeros(3), np.zeros(3))
    w_I = loop.GetOutputPort("w_I_hat").Eval(ctx)
    np.testing.assert_array_equal(w_I[:2], [0.005, 0.005])     # projected onto the floor
    np.testing.assert_allclose(w_I[2], 0.01 + 0.02 * 1e4)     # unconstrained


def test_nan_measurement_stops_with_a_clear_error(arm3):
    _, loop = make_loop(arm3)
    ctx = started_context(loop, [0.1, 0.2, 0.3])
    with pytest.raises(DivergedError, match="non-finite"):
        step(loop, ctx, np.r_[np.nan, 0, 0, 0, 0, 0], np.zeros(3), np.zeros(3))


@pytest.mark.parametrize("bad", ["q", "v", "q_r_dot", "q_r_ddot", "tau_extra"])
@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_each_non_finite_input_is_named_as_such(arm3, bad, value):
    """Every input is checked, whether or not it would reach the new state
    (the rotor-inertia column of joint 1 is folded away, so q_r''_1 need not)."""
    _, loop = make_loop(arm3, a_d0=np.zeros(DynamicRegressor(arm3).num_params), w0=0.0)
    ctx = started_context(loop, [0.1, 0.2, 0.3])
    inputs = {"q": np.zeros(3), "v": np.zeros(3), "q_r_dot": np.zeros(3), "q_r_ddot": np.zeros(3),
              "tau_extra": np.zeros(3)}
    inputs[bad] = np.array([value, 0.0, 0.0])
    before = ctx.get_discrete_state_vector().CopyToVector()
    with pytest.raises(DivergedError, match="non-finite measurement or reference"):
        step(loop, ctx, np.r_[inputs["q"], inputs["v"]], inputs["q_r_dot"], inputs["q_r_ddot"],
             inputs["tau_extra"])
    np.testing.assert_array_equal(ctx.get_discrete_state_vector().CopyToVector(), before)


@pytest.mark.parametrize("kw, match", [
    (dict(Lambda=[1.0, 2.0]), "Lambda"),
    (dict(Lambda_I=-1.0), "Lambda_I"),
    (dict(Gamma_d=np.ones((2, 2))), "Gamma_d"),
    (dict(period=0.0), "period"),
    (dict(w_I_floor=0.0), "w_I_floor"),
    (dict(a_d0=np.zeros(2)), "a_d0"),
])
def test_bad_arguments_are_rejected(arm3, kw, match):
    with pytest.raises(ValueError, match=match):
        make_loop(arm3, **kw)


def test_wrong_port_size_names_the_port(arm3):
    _, loop = make_loop(arm3)
    ctx = started_context(loop, [0.1, 0.2, 0.3])
    with pytest.raises(Exception, match="q_r_dot"):
        loop.GetInputPort("q_r_dot").FixValue(ctx, np.zeros(4))
        loop.GetOutputPort("command").Eval(ctx)
        loop.EvalUniquePeriodicDiscreteUpdate(ctx)


def test_pid_mode_update_against_eqs_45_48_to_52(arm3, rng):
    """Over a PID position vendor (Sec. III-D): q_r' = q_r*' + K_c (q - q_r) (45),
    q_c' of eq. (48), laws (49)-(52) with xi = q' - q_r*', command = q_c of the
    end of the period."""
    Y, loop = make_loop(arm3, vendor="pid_position", K_c=[0.8, 0.7, 0.6], Lambda_P=[100.0, 90.0, 80.0],
                        w_P0=[1.0, 1.1, 1.2])
    ctx = started_context(loop, [0.1, 0.2, 0.3])
    T, Kc = 0.02, np.array([0.8, 0.7, 0.6])
    Lam, LamI, LamP, G = np.array([0.5, 0.4, 0.3]), np.array([100.0, 90.0, 80.0]), np.array([100.0, 90.0, 80.0]), 0.5
    q_r = q_c = np.array([0.1, 0.2, 0.3])
    sigma = np.zeros(3)
    w, wI, wP = np.array([0.01, 0.02, 0.03]), np.array([1.0, 0.9, 0.8]), np.array([1.0, 1.1, 1.2])
    a = np.linspace(-1, 1, Y.num_params)
    for _ in range(3):
        q, v, qrd, qrdd = rng.normal(size=(4, 3))
        step(loop, ctx, np.r_[q, v], qrd, qrdd)
        Yd = Y(q, v, qrd, qrdd)
        xi = v - qrd
        tau = Yd @ a
        q_c_dot = qrd + wP * (q_r - q_c) - wI * sigma + w * tau               # eq. (48)
        q_r, q_c, sigma, w, a, wI, wP = (
            q_r + T * (qrd + Kc * (q - q_r)), q_c + T * q_c_dot, sigma + T * (q_c - q_r),
            w - T * Lam * tau * xi, a - T * G * Yd.T @ xi,
            np.maximum(wI + T * LamI * sigma * xi, 1e-3), np.maximum(wP + T * LamP * (q_c - q_r) * xi, 1e-3))
        for name, expected in (("q_r", q_r), ("q_c", q_c), ("command", q_c), ("w_hat", w),
                               ("a_d_hat", a), ("w_I_hat", wI), ("w_P_hat", wP)):
            np.testing.assert_allclose(loop.GetOutputPort(name).Eval(ctx), expected, rtol=1e-12,
                                       atol=1e-14, err_msg=name)


def test_k_c_condition_58(arm3):
    from dynmod_drake.control.dynamic import k_c_bound
    # the paper's gains K_D = 30, K_P = 15, K_I = 10: 2 * 10 / (15 + sqrt(15^2 + 4 * 10 * 30)) = 0.3791
    assert k_c_bound(15.0 / 30.0, 10.0 / 30.0) == pytest.approx(0.379, abs=5e-4)
    # the right side of (58) is the positive root of k_D k_c^2 + k_P k_c - k_I = 0 (rationalized)
    k_D, k_P, k_I = np.random.default_rng(58).uniform(0.1, 100.0, (3, 20))
    k_c = k_c_bound(k_P / k_D, k_I / k_D)
    assert np.all(k_c > 0)
    np.testing.assert_allclose(k_D * k_c ** 2 + k_P * k_c, k_I, rtol=1e-12)
    # with k_P, k_D >= k_I the bound is at most (sqrt(5) - 1) / 2 (Remark 6)
    assert k_c_bound(1.0, 1.0) == pytest.approx((np.sqrt(5) - 1) / 2)
    with pytest.warns(RuntimeWarning, match=r"condition \(58\)"):
        make_loop(arm3, vendor="pid_position", K_c=0.5, Lambda_P=1.0, w_P0=1.0, w_I0=1.0)
    with pytest.raises(ValueError, match="K_c and Lambda_P"):
        make_loop(arm3, vendor="pid_position")


def test_a_non_finite_input_that_cannot_reach_the_state_is_still_caught():
    """A slider on the world: Y_d does not depend on q, so q = inf would not
    show in the new state; the block still stops on it."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    sdf = """<?xml version="1.0"?><sdf version="1.7"><model name="slider">
      <link name="cart"><inertial><mass>2.0</mass></inertial></link>
      <joint name="slide" type="prismatic"><parent>world</parent><child>cart</child>
        <axis><xyz>1 0 0</xyz></axis></joint></model></sdf>"""
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(sdf, "sdf")
    plant.Finalize()
    Y = DynamicRegressor(plant)
    np.testing.assert_array_equal(Y([np.inf], [0.0], [0.0], [0.0]), Y([0.0], [0.0], [0.0], [0.0]))
    loop = DynamicLoop(regressor=Y, period=0.02, Lambda=0.5, Gamma_d=0.5, Lambda_I=100.0)
    ctx = started_context(loop, [0.0])
    with pytest.raises(DivergedError, match="non-finite measurement or reference"):
        step(loop, ctx, np.array([np.inf, 0.0]), np.zeros(1), np.zeros(1))


def test_embedded_joint_reference_gives_the_ticks_of_the_reference_fed_by_ports(arm3, rng):
    """Built with alpha_bar, the block computes q_r', q_r'' by eq. (60) from
    ``desired`` itself: the same ticks as the block fed with the hand-written
    eq. (60) through its q_r ports, and its q_d, error outputs are q_d, q - q_d."""
    alpha_bar = 2.5
    _, fed = make_loop(arm3)
    _, inside = make_loop(arm3, alpha_bar=alpha_bar)
    assert not inside.HasInputPort("q_r_dot") and inside.HasInputPort("desired")
    c_fed, c_in = started_context(fed, [0.1, 0.2, 0.3]), started_context(inside, [0.1, 0.2, 0.3])
    for _ in range(3):
        q, v, q_d, q_d_dot, q_d_ddot = rng.normal(size=(5, 3))
        step(fed, c_fed, np.r_[q, v], q_d_dot - alpha_bar * (q - q_d), q_d_ddot - alpha_bar * (v - q_d_dot))
        inside.GetInputPort("state").FixValue(c_in, np.r_[q, v])
        inside.GetInputPort("desired").FixValue(c_in, np.r_[q_d, q_d_dot, q_d_ddot])
        np.testing.assert_array_equal(inside.GetOutputPort("q_d").Eval(c_in), q_d)
        np.testing.assert_array_equal(inside.GetOutputPort("error").Eval(c_in), q - q_d)
        c_in.SetDiscreteState(inside.EvalUniquePeriodicDiscreteUpdate(c_in).get_vector(0).value())
        np.testing.assert_array_equal(c_in.get_discrete_state_vector().value(),
                                      c_fed.get_discrete_state_vector().value())


@pytest.mark.parametrize("kw", [dict(), dict(law=LawConfig(type="robust")),
                                dict(law=LawConfig(type="robust", robust=RobustLawConfig(step_order=3, kappa=1.2))),
                                dict(vendor="pid_position", K_c=0.8, Lambda_P=[0.2, 0.2, 0.2])])
def test_the_one_call_update_is_the_update_from_python(arm3, rng, kw):
    """The tick's numerics in one compiled call (Y_d evaluated inside it) give
    the same state, to the last bit, as Y_d evaluated from Python and passed
    in (the path of composite adaptation, law_substeps and the Drake
    regressor), over three ticks."""
    _, fast = make_loop(arm3, **kw)
    _, general = make_loop(arm3, **kw)
    assert fast._kernel is not None
    general._kernel = None
    contexts = [started_context(loop, [0.1, 0.2, 0.3]) for loop in (fast, general)]
    for _ in range(3):
        q, v, qrd, qrdd, extra = rng.normal(size=(5, 3))
        for loop, ctx in zip((fast, general), contexts):
            step(loop, ctx, np.r_[q, v], qrd, qrdd, extra)
        np.testing.assert_array_equal(contexts[0].get_discrete_state_vector().value(),
                                      contexts[1].get_discrete_state_vector().value())


def test_the_papers_controller_carries_no_diagnostics():
    """The runs without diagnostics (the two-rate loop too) build a
    DynamicLoop whose state is the paper's sampled loop (no running
    average) and whose tick is the one compiled call; each diagnostic run
    builds a DiagnosticDynamicLoop with the diagnostics' state as a group of
    its own."""
    from dynmod_drake.control.dynamic import STATE_PARTS, DiagnosticDynamicLoop
    from dynmod_drake.harness.recipes import build
    from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, load_scenario, variants
    runs = variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))
    for name in ("joint_direct", "joint_direct_robust", "joint_direct_paper_gains_rigid_body",
                 "joint_direct_paper_gains_substeps"):
        loop = build(runs[name]).dynamic_loop
        assert type(loop) is DynamicLoop and loop.num_discrete_state_groups() == 1, name
        assert list(loop.unpack(np.zeros(1))) == [part for part, _ in STATE_PARTS]
        assert (loop._kernel is not None) == (name != "joint_direct_paper_gains_rigid_body")
    for name in ("joint_direct_paper_gains_exact",):
        loop = build(runs[name]).dynamic_loop
        assert isinstance(loop, DiagnosticDynamicLoop) and loop.num_discrete_state_groups() == 2, name
