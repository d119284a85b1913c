"""Simulator tests of the task-space outer loops (Thms 1-3, Figs 3-11)."""
import dataclasses

import numpy as np
import pytest

from dynmod_drake.harness import lyapunov
from conftest import flip_law, rise, simulate
from dynmod_drake.models import load_plant
from dynmod_drake.control.regressors import DynamicRegressor
from dynmod_drake.harness.runner import run
from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, load_scenario, variants

pytestmark = pytest.mark.slow


def _runs(name, keep, duration=None):
    out = {}
    for run_name, scn in variants(load_scenario(EXPERIMENTS_DIR / f"{name}.yaml")).items():
        if run_name in keep:
            if duration:
                scn.duration = duration
            out[run_name] = run(scn)
    return out


@pytest.fixture(scope="module")
def regulation():
    runs = _runs("filter_regulation", {"filter_regulation", "filter_regulation_kinematic"}, 10.0)
    runs.update(_runs("observer_regulation", {"observer_regulation"}, 10.0))
    runs.update(_runs("observer_regulation", {"observer_regulation_no_box", "observer_regulation_box"}, 20.0))
    return runs


@pytest.fixture(scope="module")
def tracking():
    return _runs("observer_tracking", {"observer_tracking", "observer_tracking_kinematic",
                                       "observer_tracking_known_kinematics",
                                       "observer_tracking_known_kinematics_kinematic"})


def _error_norm(r):
    return np.linalg.norm(r.log["error"], axis=1)


@pytest.mark.parametrize("name", ["filter_regulation", "observer_regulation"])
def test_regulators_converge_with_bounded_estimates(regulation, name):
    r = regulation[name]
    assert not r.metrics["diverged"]
    e = _error_norm(r)
    assert e[-1] < 1e-3 * e[0]
    t = r.log["t"]
    for key in ("w_hat", "w_I_hat", "a_d_hat", "a_k_hat"):
        x = np.abs(r.log[key])
        assert np.all(np.isfinite(x)) and x[t > 5].max() <= 1.5 * x[t <= 5].max()


def test_kinematic_regulation_baseline_also_converges(regulation):
    """For regulation the vendor's integral action removes the steady error of
    the kinematic controller too; with the paper's small Lambda and Gamma_d the
    dynamic compensation stays small and the two runs nearly coincide (the
    report says so)."""
    k, a = regulation["filter_regulation_kinematic"], regulation["filter_regulation"]
    assert _error_norm(k)[-1] < 1e-3 * _error_norm(k)[0]
    assert abs(_error_norm(k)[-1] - _error_norm(a)[-1]) < 0.1 * _error_norm(a)[-1]


def test_projection_of_a_k_removes_the_spurious_equilibrium(regulation):
    """Without the box, a_k_hat turns unphysical and the observer regulator
    settles with x far from x_d while J_hat^T (x_o - x_d) ~ 0; with the box it
    converges (docs/sampled_data.md, section 7)."""
    no_box, box = regulation["observer_regulation_no_box"], regulation["observer_regulation_box"]
    assert not no_box.metrics["diverged"]
    e_no_box, e_box = _error_norm(no_box), _error_norm(box)
    assert np.min(no_box.log["a_k_hat"][-1]) < 0                  # a length turned negative
    assert e_no_box[-1] > 0.1 * e_no_box[0]                       # stuck far from x_d
    t = no_box.log["t"]
    assert e_no_box[-1] > 0.9 * e_no_box[t <= 5.0][-1]           # ... and not getting closer
    assert e_box[-1] < 1e-3 * e_no_box[-1]
    assert np.all(box.log["a_k_hat"] >= 0.3 - 1e-12)


def _peaks_per_period(r, period):
    t, e = r.log["t"], _error_norm(r)
    edges = np.arange(0.0, t[-1] + 1e-9, period)
    return np.array([e[(t >= lo) & (t < lo + period)].max() for lo in edges[:-1]])


def test_tracking_error_falls_period_after_period(tracking):
    """The largest task error of each period of x_d falls from one period to
    the next, and the last is below half the first. With adaptive kinematics
    from the second period on; with the kinematics known the error is near
    its floor after one period (its second and third peaks are level, within
    about 1 %), and it falls from the third period on."""
    for name, start in (("observer_tracking", 1), ("observer_tracking_known_kinematics", 2)):
        r = tracking[name]
        assert not r.metrics["diverged"]
        peaks = _peaks_per_period(r, 6.0)                 # x_d has period 2 pi / (pi / 3) = 6 s
        assert len(peaks) == 5
        assert np.all(np.diff(peaks[start:]) < 0), (name, peaks)
        assert peaks[-1] < 0.5 * peaks[0], (name, peaks)
        for key in ("w_hat", "w_I_hat", "a_d_hat"):
            assert np.all(np.isfinite(r.log[key]))


def test_tracking_beats_the_kinematic_controller(tracking):
    """With adaptive kinematics the benefit is modest (the kinematic adaptation
    dominates); with the kinematics known it is large."""
    m = {k: v.metrics for k, v in tracking.items()}
    assert m["observer_tracking"]["rms_error_last_5s"] < m["observer_tracking_kinematic"]["rms_error_last_5s"]
    known, known_k = m["observer_tracking_known_kinematics"], m["observer_tracking_known_kinematics_kinematic"]
    assert known["rms_error_last_5s"] < 0.5 * known_k["rms_error_last_5s"]


# ---------------------------------------------------------------------------
# Theory: Lyapunov functions with the outer period equal to the vendor period.
# Gains for these tests are chosen so that every adaptation law moves its
# estimate noticeably within the run while the sampled-data indices stay far
# below 2 (the theorems hold for any positive gains and initial estimates).
# ---------------------------------------------------------------------------
K_STAR = np.array([1800.0, 900.0, 300.0])     # K K_P of the simulated arm, for w_hat(0) only


def _theorem1_run(law="paper", duration=5.0):
    scn = variants(load_scenario(EXPERIMENTS_DIR / "filter_regulation.yaml"))["filter_regulation"]
    scn.gains = dataclasses.replace(scn.gains, K1=[5.0], K2=[1.0], Lambda=[0.5], Gamma_d=[0.05],
                                    Lambda_I=[1e4], w_I0=[0.1], w0=list(1.0 / K_STAR))
    scn.schedule.period, scn.law.type = scn.robot.vendor.period, law
    built, log = simulate(scn, duration)
    g = scn.gains
    return lyapunov.V_theorem1(log, built, K1=g.K1, K2=g.K2, alpha=g.alpha, Gamma_k=g.Gamma_k)


# V may rise only by the discretization error of the loop sampled at 0.5 ms.
V1_TOLERANCE = 1e-5


@pytest.mark.parametrize("law", ["paper", "robust"])
def test_theorem1_lyapunov_V_does_not_increase(law):
    V = _theorem1_run(law)
    assert rise(V) <= V1_TOLERANCE * V[0]
    assert V[-1] < V[0]


# The robust variant's dynamic laws are sign-tested on joint_direct (test_joint_direct.py): at
# these gains (Lambda_I = 1e4 at 0.5 ms) its implicit step slows the w_hat law so much that a
# flipped w_hat raises V by only about 2e-6 V(0) in 5 s, below the tolerance.
# Each over the horizon its error needs (as for Theorem 2 below): a flipped w_hat makes the run
# diverge within 0.1 s, a flipped a_d_hat or a_k_hat raises V within 40 ms, a flipped w_I_hat
# only after about 2 s (the horizon 3 s).
@pytest.mark.parametrize("law, variant, duration", [("w_hat", "paper", 5.0), ("a_d_hat", "paper", 0.25),
                                                    ("w_I_hat", "paper", 3.0), ("a_k_hat", "paper", 0.25),
                                                    ("a_k_hat", "robust", 0.25)])
def test_theorem1_sign_error_breaks_V(law, variant, duration, monkeypatch):
    flip_law(monkeypatch, law)
    V = _theorem1_run(variant, duration)
    assert rise(V) > V1_TOLERANCE * V[0]


def _theorem2_run(law="paper", duration=4.0):
    scn = variants(load_scenario(EXPERIMENTS_DIR / "observer_regulation.yaml"))["observer_regulation"]
    h = 0.00025                                   # vendor and outer period for this test
    scn.robot.vendor.period = h
    scn.simulator.max_step_size = h
    scn.desired.bias = [-0.8, 1.4, 0.6]           # a target near x(0): moderate q_r'' at the start
    a_d = DynamicRegressor(load_plant(scn.robot.model)).a_true
    scn.gains = dataclasses.replace(scn.gains, beta=1.0, gamma=1.0, Lambda=[0.01], Gamma_d=[0.05],
                                    Lambda_I=[3000.0], w_I0=[0.1], w0=list(0.5 / K_STAR), a_d0=list(0.5 * a_d))
    scn.schedule.period, scn.law.type = h, law
    built, log = simulate(scn, duration)
    g = scn.gains
    s = lyapunov.observer_s(log, built, gamma=g.gamma, trajectory=scn.desired)
    V_star = lyapunov.dynamic_terms(log, built, s)
    V_star_star = lyapunov.V_star_star(log, built, beta=g.beta, gamma=g.gamma, Gamma_k=g.Gamma_k, s=s)
    return V_star, V_star_star


# At 0.25 ms the sampled loop lets V* rise by about 1e-6 of V*(0); V** by nothing measurable.
V2_TOLERANCE, V2_STAR_STAR_TOLERANCE = 5e-6, 1e-4


@pytest.mark.parametrize("law", ["paper", "robust"])
def test_theorem2_lyapunov_functions_do_not_increase(law):
    V_star, V_star_star = _theorem2_run(law)
    assert rise(V_star) <= V2_TOLERANCE * V_star[0]
    assert rise(V_star_star) <= V2_STAR_STAR_TOLERANCE * abs(V_star_star[0])
    assert V_star[-1] < V_star[0] and V_star_star[-1] < V_star_star[0]


# The horizon of each sign error: the claim is that V* or V** rises somewhere, and any horizon
# over which one does shows it. A flipped w_hat, a_d_hat or a_k_hat raises them within
# tens of ms; a flipped w_I_hat (the integral term, Lambda_I w_I0 small) only after seconds.
@pytest.mark.parametrize("law, duration", [("w_hat", 0.25), ("a_d_hat", 0.25), ("w_I_hat", 4.0), ("a_k_hat", 0.25)])
def test_theorem2_sign_error_breaks_V_star_or_V_star_star(law, duration, monkeypatch):
    flip_law(monkeypatch, law)
    V_star, V_star_star = _theorem2_run(duration=duration)
    assert (rise(V_star) > V2_TOLERANCE * V_star[0]
            or rise(V_star_star) > V2_STAR_STAR_TOLERANCE * abs(V_star_star[0]))


def test_taskspace_pid_converges_with_bounded_compensation():
    """Thm 4: filter-based regulation over a vendor PID position loop."""
    runs = _runs("taskspace_pid", {"taskspace_pid", "taskspace_pid_kinematic"}, 20.0)
    r = runs["taskspace_pid"]
    assert not r.metrics["diverged"]
    e = _error_norm(r)
    assert e[-1] < 1e-3 * e[0]
    d = np.abs(r.log["q_c"] - r.log["q_r"])
    t = r.log["t"]
    assert d[t > 10].max() <= d[t <= 10].max()                        # q_c - q_r stays bounded
    assert np.all(r.log["w_P_hat"] > 0) and np.all(r.log["w_I_hat"] > 0)
    assert not r.metrics["warnings"]                                  # K_c passes eq. (58)
