"""Joint-space family (Figs 15-22): composite and CF composite adaptation,
the outer loop over a vendor PID position loop."""
import numpy as np
import pytest
from pydrake.multibody.tree import JointIndex

from dynmod_drake.control.composite import Composite, momentum_split
from dynmod_drake.control.dynamic import DynamicLoop
from dynmod_drake.control.regressors import DynamicRegressor
from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, load_scenario, variants


def test_momentum_split_against_the_plant(arm3, rng):
    """d/dt (Y_p a) + Y_r a = M q'' + C q' + B q' + g along q(t) = q0 + t v + t^2/2 vd,
    with d/dt by a central difference in time and the right side from Drake."""
    Y = DynamicRegressor(arm3)
    ctx = arm3.CreateDefaultContext()
    q0, v0, vd = rng.normal(size=(3, 3))
    h = 1e-5

    def Y_p_a(t):
        q, v = q0 + t * v0 + 0.5 * t * t * vd, v0 + t * vd
        return momentum_split(Y, q, v)[0] @ Y.a_true

    lhs = (Y_p_a(h) - Y_p_a(-h)) / (2 * h) + momentum_split(Y, q0, v0)[1] @ Y.a_true
    arm3.SetPositions(ctx, q0)
    arm3.SetVelocities(ctx, v0)
    B = np.array([arm3.get_joint(JointIndex(i)).GetDampingVector(ctx)[0] for i in range(3)])
    rhs = (arm3.CalcMassMatrix(ctx) @ vd + arm3.CalcBiasTerm(ctx) + B * v0
           - arm3.CalcGravityGeneralizedForces(ctx))
    np.testing.assert_allclose(lhs, rhs, rtol=1e-6, atol=1e-6)


def _composite_loop(arm3, cf):
    Y = DynamicRegressor(arm3)
    return DynamicLoop(regressor=Y, period=0.02, Lambda=0.5, Gamma_d=0.5, Lambda_I=100.0,
                       composite=Composite(cf=cf, Lambda_bar=1.0, Gamma_bar=1.0,
                                                           Lambda_I_bar=200.0))


def test_composite_options_are_checked(arm3):
    Y = DynamicRegressor(arm3)
    with pytest.raises(ValueError, match="PI velocity"):
        DynamicLoop(regressor=Y, period=0.02, Lambda=0.5, Gamma_d=0.5, Lambda_I=1.0,
                    vendor="pid_position", K_c=1.0, Lambda_P=1.0, composite=Composite())
    with pytest.raises(ValueError, match="upper bounds"):
        DynamicLoop(regressor=Y, period=0.02, Lambda=2.0, Gamma_d=0.5, Lambda_I=1.0,
                    composite=Composite(cf=True, Lambda_bar=1.0))


@pytest.fixture(scope="module")
def joint_runs(cached_run):
    out = {}
    for name in ("joint_direct", "joint_composite", "joint_composite_cf", "joint_pid"):
        runs = variants(load_scenario(EXPERIMENTS_DIR / f"{name}.yaml"))
        for key in (name, name + "_fast", name + "_kinematic"):
            if key.endswith("_kinematic") and name != "joint_pid":
                continue
            out[key] = cached_run(runs[key])
    return out




@pytest.mark.slow
def test_composite_is_smoother_and_converges_further_in_the_theorems_regime(joint_runs):
    """The paper's claim (Figs 15-17 vs 12-14): smoother errors and estimates
    and better convergence. Checked at the 2 ms outer period (the near-
    continuous regime of the theorems, both with the paper's gains)."""
    direct, composite = joint_runs["joint_direct_fast"], joint_runs["joint_composite_fast"]
    d, c = direct.metrics, composite.metrics
    assert not c["diverged"]
    assert c["rms_error_last_10s"] < d["rms_error_last_10s"]
    for name in ("w_hat", "w_I_hat", "a_d_hat"):                  # total variation: how much each wanders
        assert c[f"total_variation_{name}"] < d[f"total_variation_{name}"], name
    variation = lambda r: np.abs(np.diff(r.log["error"], axis=0)).sum()
    assert variation(composite) < variation(direct)               # the joint errors too


@pytest.mark.slow
def test_composite_at_20ms_converges(joint_runs):
    m = joint_runs["joint_composite"].metrics
    assert not m["diverged"]
    assert m["max_error_last_5s"] < 0.1 * m["max_error_first_5s"]


@pytest.mark.slow
def test_cf_gains_stay_diagonal_and_within_bounds(joint_runs):
    for key in ("joint_composite_cf", "joint_composite_cf_fast"):
        r = joint_runs[key]
        assert not r.metrics["diverged"]
        scn = variants(load_scenario(EXPERIMENTS_DIR / "joint_composite_cf.yaml"))[key]
        g = scn.gains
        L, LI, G = r.log["Lambda_gain"], r.log["Lambda_I_gain"], r.log["Gamma_d_gain"]
        assert np.all(L > 0) and np.all(L <= g.Lambda_bar * (1 + 1e-12))
        assert np.all(LI > 0) and np.all(LI <= g.Lambda_I_bar * (1 + 1e-12))
        p = int(round(np.sqrt(G.shape[1])))
        for row in G[:: max(1, len(G) // 50)]:
            Gm = row.reshape(p, p)
            np.testing.assert_allclose(Gm, Gm.T, atol=1e-12)
            eig = np.linalg.eigvalsh(Gm)
            assert eig.min() > 0 and eig.max() <= g.Gamma_bar * (1 + 1e-9)
        assert np.ptp(L[:, 0]) > 0 and np.ptp(LI[:, 0]) > 0      # they do vary
        # Lambda and Lambda_I are diagonal by construction (stored as vectors); the
        # off-diagonal structure of Gamma_d is free and is allowed to fill in.
        assert r.metrics["max_error_last_5s"] < 0.2 * r.metrics["max_error_first_5s"]


@pytest.mark.slow
def test_joint_pid_tracks_with_bounded_compensation(joint_runs):
    r, k = joint_runs["joint_pid"], joint_runs["joint_pid_kinematic"]
    m = r.metrics
    assert not m["diverged"] and not joint_runs["joint_pid_fast"].metrics["diverged"]
    assert m["max_error_last_5s"] < 0.1 * m["max_error_first_5s"]
    assert k.metrics["max_error_last_5s"] > 5 * m["max_error_last_5s"]
    d = np.abs(r.log["q_c"] - r.log["q_r"])
    t = r.log["t"]
    assert d[t > 10].max() <= d[t <= 10].max()           # q_c - q_r bounded (Fig 22)
    assert not m["warnings"]                              # K_c passes eq. (58)
