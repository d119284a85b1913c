"""The robust sampled-data law (law.type: robust, docs/robust_law.md):
its tick against a hand-written implicit step, its options, and what it must
show in simulation (the paper's gains at the paper's period converge; at a
fast period it is the paper's law)."""

import numpy as np
import pytest
from conftest import started_context

from dynmod_drake.control.config import DiagnosticsConfig, LawConfig, RobustLawConfig
from dynmod_drake.control.dynamic import DiagnosticDynamicLoop, DynamicLoop
from dynmod_drake.control.laws import applied_index, robust_signal, solve_small
from dynmod_drake.control.laws import normalized_gain
from dynmod_drake.control.observers import filter_sampled_data_check
from dynmod_drake.control.regressors import DynamicRegressor
from dynmod_drake.harness.runner import run
from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, load_scenario, override, variants

from test_dynamic import step

LAM, LAM_I, GAMMA = np.array([0.5, 0.4, 0.3]), np.array([100.0, 90.0, 80.0]), 0.5


def _loop(arm3, law="robust", robust=None, diagnostics=None, **kw):
    """The robust law's loop (``robust``: its settings; ``diagnostics``:
    those of a DiagnosticDynamicLoop)."""
    Y = DynamicRegressor(arm3)
    args = dict(regressor=Y, period=0.02, Lambda=LAM, Gamma_d=GAMMA, Lambda_I=LAM_I,
                w0=[0.01, -0.02, 0.03], w_I0=[1.0, 0.9, 0.8], a_d0=np.linspace(-1, 1, Y.num_params),
                law=LawConfig(type=law, robust=RobustLawConfig(**(robust or {}))))
    args.update(kw)
    if diagnostics is not None:
        return Y, DiagnosticDynamicLoop(diagnostics=DiagnosticsConfig(**diagnostics), **args)
    return Y, DynamicLoop(**args)


def test_solve_small_matches_numpy(rng):
    for n in (1, 3, 6):
        A = rng.normal(size=(n, n)) + n * np.eye(n)
        b = rng.normal(size=n)
        np.testing.assert_allclose(solve_small(A, b), np.linalg.solve(A, b), rtol=1e-12)


@pytest.mark.parametrize("kappa, e_mod", [(1.0, 0.0), (2.0, 15.0)])
def test_robust_tick_against_the_hand_written_implicit_step(arm3, rng, kappa, e_mod):
    """Two ticks of the robust law against numpy: s_+ = (I + kappa T P)^-1 s
    with P = diag(Lambda tau^2 + Lambda_I h^2) + diag(max(w, 0)) Y Gamma Y^T,
    the paper's laws on s_+ plus the e-modification -e_mod T |s_+| (w, a),
    w_hat kept >= 0, and the logged index."""
    Y, loop = _loop(arm3, robust=dict(kappa=kappa, e_mod=e_mod))
    ctx = started_context(loop, [0.1, 0.2, 0.3])
    T = 0.02
    q_r = q_c = np.array([0.1, 0.2, 0.3])
    w, wI, a = np.array([0.01, -0.02, 0.03]), np.array([1.0, 0.9, 0.8]), np.linspace(-1, 1, Y.num_params)
    for _ in range(2):
        q, v, qrd, qrdd = 3.0 * rng.normal(size=(4, 3))
        step(loop, ctx, np.r_[q, v], qrd, qrdd)
        Yd = Y(q, v, qrd, qrdd)
        s, tau, h = v - qrd, Yd @ a, q_c - q_r
        P = np.diag(LAM * tau ** 2 + LAM_I * h ** 2) + np.diag(np.maximum(w, 0)) @ (GAMMA * Yd @ Yd.T)
        s_plus = np.linalg.solve(np.eye(3) + kappa * T * P, s)
        lam = T * np.max(np.linalg.eigvals(P).real)
        leak = e_mod * T * np.linalg.norm(s_plus)
        q_c_dot = qrd + wI * (q_r - q_c) + w * tau                 # eq. (23): the command is the paper's
        q_r, q_c, w, a, wI = (q_r + T * qrd, q_c + T * q_c_dot,
                              np.maximum(w - T * (LAM * tau * s_plus + leak * w), 0.0),
                              a - T * (GAMMA * Yd.T @ s_plus + leak * a),
                              np.maximum(wI + T * LAM_I * h * s_plus, 1e-3))
        out = {name: loop.GetOutputPort(name).Eval(ctx) for name in
               ("command", "q_c", "q_r", "w_hat", "w_I_hat", "a_d_hat", "index")}
        np.testing.assert_allclose(out["command"], q_c_dot, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(out["q_c"], q_c, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(out["w_hat"], w, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(out["a_d_hat"], a, rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(out["w_I_hat"], wI, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(out["index"], [lam, lam / (1 + kappa * lam)], rtol=1e-6)
        assert out["index"][0] > 1.0          # the Euler laws would be far outside their region here


def test_robust_tick_over_a_pid_vendor_against_the_hand_written_step(arm3, rng):
    """Over a PID position vendor (eqs. 45, 48-52) P also carries the
    integral terms Lambda_P h^2 + Lambda_I sigma^2."""
    lam_P, K_c = np.array([50.0, 40.0, 30.0]), np.array([0.8, 0.8, 0.8])
    Y, loop = _loop(arm3, vendor="pid_position", K_c=K_c, Lambda_P=lam_P, w_P0=[1.0, 1.0, 1.0],
                    robust=dict(e_mod=0.0))
    ctx = started_context(loop, [0.1, 0.2, 0.3])
    T = 0.02
    q_r = q_c = np.array([0.1, 0.2, 0.3])
    sigma = np.zeros(3)
    w, wI, wP, a = (np.array([0.01, -0.02, 0.03]), np.array([1.0, 0.9, 0.8]), np.ones(3),
                    np.linspace(-1, 1, Y.num_params))
    for _ in range(2):
        q, v, qrd, qrdd = rng.normal(size=(4, 3))
        step(loop, ctx, np.r_[q, v], qrd, qrdd)
        Yd = Y(q, v, qrd, qrdd)
        xi, tau, h = v - qrd, Yd @ a, q_c - q_r
        P = np.diag(LAM * tau ** 2 + lam_P * h ** 2 + LAM_I * sigma ** 2) \
            + np.diag(np.maximum(w, 0)) @ (GAMMA * Yd @ Yd.T)
        xi_plus = np.linalg.solve(np.eye(3) + T * P, xi)
        q_c_dot = qrd - wP * h - wI * sigma + w * tau                          # eq. (48)
        q_r_rate = qrd + K_c * (q - q_r)                                       # eq. (45)
        q_r, q_c, sigma, w, a, wI, wP = (
            q_r + T * q_r_rate, q_c + T * q_c_dot, sigma + T * h,
            np.maximum(w - T * LAM * tau * xi_plus, 0.0), a - T * GAMMA * Yd.T @ xi_plus,
            np.maximum(wI + T * LAM_I * sigma * xi_plus, 1e-3), np.maximum(wP + T * lam_P * h * xi_plus, 1e-3))
        out = {name: loop.GetOutputPort(name).Eval(ctx) for name in
               ("command", "w_hat", "w_I_hat", "w_P_hat", "a_d_hat")}
        np.testing.assert_allclose(out["command"], q_c, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(out["w_hat"], w, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(out["a_d_hat"], a, rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(out["w_I_hat"], wI, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(out["w_P_hat"], wP, rtol=1e-10, atol=1e-14)


def test_the_implicit_step_is_the_euler_step_that_a_unit_sensitivity_predicts(rng):
    """Under the law's one model (a change of the injected command appears
    one-to-one in s at the next tick) the step lands exactly where its own
    prediction says: s - T P s_+ = s_+, a contraction of s for any gains."""
    for _ in range(20):
        n = 3
        G = rng.normal(size=(n, 5))
        P = np.diag(rng.uniform(0, 1e3, n)) + np.diag(rng.uniform(0, 1, n)) @ (G @ G.T)
        s, T = rng.normal(size=n), 0.02
        s_plus = robust_signal(s, T, P.copy(), np.zeros(n))
        np.testing.assert_allclose(s - T * P @ s_plus, s_plus, rtol=1e-9, atol=1e-12)
        # the iteration s -> (I + T P)^-1 s has spectral radius < 1 (P similar to a PSD matrix)
        assert np.max(np.abs(np.linalg.eigvals(np.linalg.inv(np.eye(n) + T * P)))) < 1.0


@pytest.mark.parametrize("order", [2, 3, 4, 8])
def test_the_step_of_order_m_against_its_eigen_form(order, rng):
    """Order m: s_+ = h_m(T P) s with h_m(x) = (1 + ... + x^(m-1)) / (1 + ... + x^m)
    (from the eigendecomposition of P = D + W G, similar to a symmetric
    matrix); the step applied, s - s_+' = T P s_+, has its index
    x h_m(x) in [0, 1) along every eigenvalue x of T P, the scalar
    applied_index, and it is the implicit step for m = 1 and the Euler step
    as T -> 0."""
    n = 3
    for _ in range(10):
        G = rng.normal(size=(n, 5))
        d, w = rng.uniform(0, 1e3, n), rng.uniform(0.01, 1, n)
        P = np.diag(d) + np.diag(w) @ (G @ G.T)
        s, T = rng.normal(size=n), 0.02
        # P = W^1/2 S W^-1/2 with S = D + W^1/2 G G^T W^1/2 symmetric
        S = np.diag(d) + np.diag(np.sqrt(w)) @ (G @ G.T) @ np.diag(np.sqrt(w))
        lam, V = np.linalg.eigh(S)
        x = T * lam
        h = sum(x ** k for k in range(order)) / sum(x ** k for k in range(order + 1))
        expected = np.diag(np.sqrt(w)) @ V @ np.diag(h) @ V.T @ np.diag(1 / np.sqrt(w)) @ s
        np.testing.assert_allclose(robust_signal(s, T, P.copy(), np.zeros(n), order), expected,
                                   rtol=1e-8, atol=1e-10)
        assert np.all(x * h < 1.0) and np.all(x * h >= 0.0)
        np.testing.assert_allclose([applied_index(xi, 1.0, order) for xi in x], x * h, rtol=1e-12)
        # T -> 0: the Euler step (s_+ -> s)
        np.testing.assert_allclose(robust_signal(s, 1e-9, P.copy(), np.zeros(n), order), s, rtol=1e-5)
    np.testing.assert_allclose(robust_signal(s, T, P.copy(), np.zeros(n), 1),
                               np.linalg.solve(np.eye(n) + T * P, s), rtol=1e-10)
    assert applied_index(10.0, 1.0, order) < 1.0 and applied_index(0.5, 1.0, 50) == pytest.approx(0.5)
    assert applied_index(np.inf, 2.0, order) == 0.5 and 0.99 < applied_index(1e3, 1.0, 200) <= 1.0   # no overflow


@pytest.mark.parametrize("order", [2, 5, 8])
def test_the_step_of_order_m_stays_accurate_where_the_index_is_large(order, rng):
    """T lambda up to 1e4 (a UR10 compensation at 0.2 s reaches about 70): the
    factored solve keeps the eigen form to 1e-9 (an assembled I + A + ... + A^m
    is conditioned like (T lambda)^m and loses it)."""
    n = 3
    for scale in (10.0, 200.0, 1e4):
        Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
        x = scale * rng.uniform(0.01, 1.0, n)
        A = Q @ np.diag(x) @ Q.T
        s = rng.normal(size=n)
        h = sum(x ** k for k in range(order)) / sum(x ** k for k in range(order + 1))
        np.testing.assert_allclose(robust_signal(s, 1.0, A.copy(), np.zeros(n), order),
                                   Q @ (h * (Q.T @ s)), rtol=1e-9, atol=1e-12 * np.linalg.norm(s))


def test_step_order_is_checked(arm3):
    with pytest.raises(ValueError, match="step_order"):
        _loop(arm3, robust=dict(step_order=0))
    with pytest.raises(ValueError, match="step_order"):
        _loop(arm3, robust=dict(step_order=2.5))


def test_dead_zone_and_the_projections(arm3):
    s = np.array([0.3, -0.05, 0.0])
    out = robust_signal(s, 0.02, np.zeros((3, 3)), np.array([0.1, 0.1, 0.0]))
    np.testing.assert_allclose(out, [0.2, 0.0, 0.0])          # soft threshold of each entry
    bound = 0.5 / np.linalg.norm(DynamicRegressor(arm3).a_true)      # a ball of radius 0.5
    Y, loop = _loop(arm3, robust=dict(a_d_bound=bound, w_floor=0.005))
    ctx = started_context(loop, [0.1, 0.2, 0.3])
    step(loop, ctx, np.r_[np.zeros(3), 5.0 * np.ones(3)], np.zeros(3), np.ones(3))
    assert np.linalg.norm(loop.GetOutputPort("a_d_hat").Eval(ctx)) <= 0.5 + 1e-12
    assert np.all(loop.GetOutputPort("w_hat").Eval(ctx) >= 0.005)


def test_the_command_average_diagnostic_against_the_hand_written_step(arm3, rng):
    """command_average (docs/robust_law.md, section 5): the command uses the
    running average theta_bar of (w_hat, a_d_hat), theta_bar moving by the
    fraction (T/tau) / (1 + T/tau) toward the estimates at each tick, while
    the laws still adapt the estimates themselves (three ticks against the
    hand-written step); with the estimates held, the average step contracts
    theta_bar toward them by 1 - f per tick."""
    tau, T = 0.1, 0.02
    Y, loop = _loop(arm3, robust=dict(e_mod=0.0), diagnostics=dict(command_average=True, average_tau=tau))
    ctx = started_context(loop, [0.1, 0.2, 0.3])
    q_r = q_c = np.array([0.1, 0.2, 0.3])
    w, wI, a = np.array([0.01, -0.02, 0.03]), np.array([1.0, 0.9, 0.8]), np.linspace(-1, 1, Y.num_params)
    w_bar, a_bar = w.copy(), a.copy()
    f = (T / tau) / (1.0 + T / tau)
    for _ in range(3):
        q, v, qrd, qrdd = rng.normal(size=(4, 3))
        step(loop, ctx, np.r_[q, v], qrd, qrdd)
        Yd = Y(q, v, qrd, qrdd)
        s, tau_hat, h = v - qrd, Yd @ a, q_c - q_r
        P = np.diag(LAM * tau_hat ** 2 + LAM_I * h ** 2) + np.diag(np.maximum(w, 0)) @ (GAMMA * Yd @ Yd.T)
        s_plus = np.linalg.solve(np.eye(3) + T * P, s)
        q_c_dot = qrd + wI * (q_r - q_c) + w_bar * (Yd @ a_bar)          # the averaged estimates
        w_bar, a_bar = w_bar + f * (w - w_bar), a_bar + f * (a - a_bar)
        q_r, q_c, w, a, wI = (q_r + T * qrd, q_c + T * q_c_dot,
                              np.maximum(w - T * LAM * tau_hat * s_plus, 0.0), a - T * GAMMA * Yd.T @ s_plus,
                              np.maximum(wI + T * LAM_I * h * s_plus, 1e-3))
        np.testing.assert_allclose(loop.GetOutputPort("command").Eval(ctx), q_c_dot, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(loop.GetOutputPort("w_hat").Eval(ctx), w, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(loop.GetOutputPort("a_d_hat").Eval(ctx), a, rtol=1e-10, atol=1e-13)
        bar = loop.diagnostics_state(ctx)["theta_bar"]
        np.testing.assert_allclose(bar, np.r_[w_bar, a_bar], rtol=1e-12, atol=1e-14)
    # held estimates: theta_bar converges to them (contracts by 1 - f per tick)
    x = np.array(ctx.get_discrete_state(0).value())
    theta = np.r_[loop.unpack(x)["w_hat"], loop.unpack(x)["a_d_hat"]]
    from dynmod_drake.control.laws import running_average_step
    b = loop.diagnostics_state(ctx)["theta_bar"].copy()
    for _ in range(50):
        b_next = running_average_step(b, theta, T, tau)
        assert np.abs(b_next - theta).max() <= (1 - f) * np.abs(b - theta).max() + 1e-15
        b = b_next


def test_skip_late_holds_the_estimates_on_a_late_tick(arm3, rng):
    """skip_late (docs/robust_law.md, section 5): on a tick that ends an
    interval longer than the nominal period the laws do not move the
    estimates (the command, q_r and q_c still step); on time, they do."""
    Y, loop = _loop(arm3, diagnostics=dict(skip_late=True), w0=[0.01, 0.02, 0.03])   # w_hat >= 0: no projection
    ctx = started_context(loop, [0.1, 0.2, 0.3])
    for late in (True, False):
        x = np.array(ctx.get_discrete_state(0).value())
        loop.unpack(x)["T_outer"][0] = 0.02 * (1.1 if late else 1.0)    # the interval that ends at this tick
        ctx.SetDiscreteState(0, x)
        before = loop.unpack(x)
        q, v, qrd, qrdd = rng.normal(size=(4, 3))
        step(loop, ctx, np.r_[q, v], qrd, qrdd)
        after = loop.unpack(np.array(ctx.get_discrete_state(0).value()))
        for name in ("w_hat", "a_d_hat", "w_I_hat"):
            assert np.array_equal(after[name], before[name]) == late, name
        assert not np.array_equal(after["q_c"], before["q_c"])
        assert after["T_outer"][0] == pytest.approx(0.02)


def test_frozen_estimates_hold_exactly_while_the_command_steps(arm3, rng):
    """freeze_estimates (the oracle of docs/robust_law.md, section 5): the
    estimates keep their initial values to the bit, with either law, while
    q_r, q_c and the command follow the measurements as without it."""
    for law in ("paper", "robust"):
        Y, frozen = _loop(arm3, law=law, diagnostics=dict(freeze_estimates=True))
        _, free = _loop(arm3, law=law)
        contexts = [started_context(loop, [0.1, 0.2, 0.3]) for loop in (frozen, free)]
        x0 = frozen.unpack(np.array(contexts[0].get_discrete_state(0).value()))
        for _ in range(3):
            q, v, qrd, qrdd = rng.normal(size=(4, 3))
            commands = []
            for loop, ctx in zip((frozen, free), contexts):
                step(loop, ctx, np.r_[q, v], qrd, qrdd)
                commands.append(loop.GetOutputPort("command").Eval(ctx))
            x = frozen.unpack(np.array(contexts[0].get_discrete_state(0).value()))
            for name in ("w_hat", "a_d_hat", "w_I_hat", "w_P_hat"):
                assert np.array_equal(x[name], x0[name]), (law, name)
            assert not np.array_equal(x["q_c"], x0["q_c"])
        y = free.unpack(np.array(contexts[1].get_discrete_state(0).value()))
        assert not np.array_equal(y["w_hat"], x0["w_hat"])          # the laws do move them otherwise


@pytest.mark.parametrize("kw, match", [(dict(law="fast"), "law"), (dict(robust=dict(dead_zone=-1.0)), "dead_zone"),
                                       (dict(robust=dict(a_d_bound=np.nan)), "a_d_bound"),
                                       (dict(diagnostics=dict(robust_period="fast")), "robust_period"),
                                       (dict(diagnostics=dict(law_integration="rk4")), "integration"),
                                       (dict(diagnostics=dict(average_tau=-1.0)), "average_tau"),
                                       # the robust law's diagnostics with the paper's law would not act
                                       (dict(law="paper", diagnostics=dict(command_average=True)),
                                        "command_average acts only with the robust law"),
                                       (dict(law="paper", diagnostics=dict(skip_late=True)),
                                        "skip_late acts only with the robust law"),
                                       (dict(law="paper", diagnostics=dict(robust_period="adaptation")),
                                        "robust_period acts only with the robust law")])
def test_bad_law_options_are_refused(arm3, kw, match):
    with pytest.raises(ValueError, match=match):
        _loop(arm3, **kw)


def test_normalized_kinematic_gains_keep_the_sampled_conditions(rng):
    """beta, gamma, K2 normalized by J_hat: T g_eff lambda_max < 1 whatever
    g, so the observer condition T (beta + gamma) lambda_max < 2 and the
    filter condition max |1 + T s| < 1 (with T K1 < 2) hold at every tick."""
    T = 0.02
    for _ in range(50):
        J = rng.normal(size=(3, 3)) * rng.uniform(0.1, 5.0)
        lam = np.linalg.eigvalsh(J @ J.T).max()
        beta, gamma, K2 = rng.uniform(0.1, 100.0, 3)
        b, g = normalized_gain(beta, T, J), normalized_gain(gamma, T, J)
        assert T * (b + g) * lam < 2.0
        k2 = normalized_gain(np.array([K2]), T, J)
        assert filter_sampled_data_check(period=T, K1=[60.0], K2=k2, J_hat=J) < 1.0
    assert normalized_gain(1.0, 1e-9, J) == pytest.approx(1.0, rel=1e-6)     # -> the paper's as T -> 0


# ---------------------------------------------------------------------------
# In simulation
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def joint_runs(cached_run):
    runs = variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))
    return {name: cached_run(runs[name]) for name in ("joint_direct_robust", "joint_direct_paper_gains")}


def test_the_paper_gains_converge_at_20ms_with_the_robust_law(joint_runs):
    """Where the paper's law diverges (its index passes 2), the robust law
    with the same gains converges although the index of the Euler laws
    exceeds 2 along its run. (That the step it applies has an index below 1
    whatever T P is, is a property of applied_index, checked above.)"""
    paper, robust = joint_runs["joint_direct_paper_gains"], joint_runs["joint_direct_robust"]
    assert paper.metrics["diverged"] and paper.metrics["sampled_data_index"] > 2.0
    m = robust.metrics
    assert not m["diverged"]
    assert m["max_error_last_5s"] < 0.15 * m["max_error_first_5s"]
    index = robust.log["index"][1:]                            # every tick after the first
    assert np.all(np.isfinite(index))
    assert index[:, 0].max() > 2.0                             # ... where Euler would be out of its region
    assert np.all(robust.log["w_hat"] >= 0.0)
    t = robust.log["t"]
    for key in ("w_hat", "a_d_hat"):                          # bounded: no growth in the second half
        x = np.abs(robust.log[key])
        assert x[t > 10].max() <= 1.5 * x[t <= 10].max()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["joint_direct", "observer_tracking"])
def test_at_a_fast_period_the_robust_law_is_the_papers(name):
    """At 2 ms the two laws give the same run within 5 % in RMS error."""
    runs = variants(load_scenario(EXPERIMENTS_DIR / f"{name}.yaml"))
    paper = runs[f"{name}_fast"]
    robust = override(paper, {"law": {"type": "robust"}})
    robust.name = f"{name}_fast_robust"
    if name == "observer_tracking":
        paper.duration = robust.duration = 6.0
    a, b = run(paper).metrics, run(robust).metrics
    assert not a["diverged"] and not b["diverged"]
    assert b["rms_error"] == pytest.approx(a["rms_error"], rel=0.05)
