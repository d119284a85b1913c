"""The dynamic loop's gains as a numeric parameter of the Context and the
jitter seed per context: one diagram, a context per study cell."""
import numpy as np
import pytest
from conftest import started_context

from dynmod_drake.control.regressors import DynamicRegressor
from dynmod_drake.control.dynamic import DynamicLoop, GainConditionWarning
from dynmod_drake.harness import runner
from dynmod_drake.harness.recipes import build
from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, load_scenario, variants
from dynmod_drake.studies.sweep import apply_overrides



def tick(system, context):
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))


def test_the_dynamic_loops_gains_in_a_context_follow_the_hand_written_laws(arm3, rng):
    """Two contexts of one block, the second with other Lambda, Gamma_d,
    Lambda_I: each tick is eqs. (25), (16), (17) with that context's gains."""
    Y = DynamicRegressor(arm3)
    p = Y.num_params
    loop = DynamicLoop(regressor=Y, period=0.02, Lambda=[0.5, 0.4, 0.3], Gamma_d=0.5, Lambda_I=[100.0, 90.0, 80.0],
                       w0=[0.01, 0.02, 0.03], a_d0=np.linspace(-1, 1, p))
    q0 = np.array([0.1, 0.2, 0.3])
    contexts = [started_context(loop, q0), started_context(loop, q0)]
    other = dict(Lambda=np.array([2.0, 0.1, 0.7]), Gamma_d=np.linspace(0.2, 3.0, p), Lambda_I=np.array([5.0, 50.0, 500.0]))
    loop.set_gains(contexts[1], **other)
    gains = [dict(Lambda=np.array([0.5, 0.4, 0.3]), Gamma_d=np.full(p, 0.5), Lambda_I=np.array([100.0, 90.0, 80.0])),
             other]
    np.testing.assert_array_equal(loop.gains(contexts[0])["Lambda"], gains[0]["Lambda"])
    np.testing.assert_array_equal(loop.gains(contexts[1])["Gamma_d"], np.diag(other["Gamma_d"]))
    inputs = rng.normal(size=(2, 4, 3))
    for ctx, g in zip(contexts, gains):
        q_r = q_c = q0
        w, a, wI = np.array([0.01, 0.02, 0.03]), np.linspace(-1, 1, p), np.ones(3)
        for q, v, qrd, qrdd in inputs:
            for port, value in (("state", np.r_[q, v]), ("q_r_dot", qrd), ("q_r_ddot", qrdd)):
                loop.GetInputPort(port).FixValue(ctx, value)
            tick(loop, ctx)
            Yd, s = Y(q, v, qrd, qrdd), v - qrd
            tau = Yd @ a
            q_c_dot = qrd + wI * (q_r - q_c) + w * tau
            q_r, q_c, w, a, wI = (q_r + 0.02 * qrd, q_c + 0.02 * q_c_dot, w - 0.02 * g["Lambda"] * tau * s,
                                  a - 0.02 * g["Gamma_d"] * (Yd.T @ s),
                                  np.maximum(wI + 0.02 * g["Lambda_I"] * (q_c - q_r) * s, 1e-3))
        for name, value in (("w_hat", w), ("a_d_hat", a), ("w_I_hat", wI)):
            np.testing.assert_allclose(loop.GetOutputPort(name).Eval(ctx), value, rtol=1e-12, atol=1e-14)
    assert not np.allclose(loop.GetOutputPort("w_I_hat").Eval(contexts[0]),
                           loop.GetOutputPort("w_I_hat").Eval(contexts[1]))
    with pytest.raises(ValueError, match="PID position form"):
        loop.set_gains(contexts[0], K_c=1.0)
    with pytest.raises(ValueError, match="unknown dynamic-loop gains"):
        loop.set_gains(contexts[0], Gamma=1.0)


def test_k_c_in_a_context_moves_q_r_as_eq_45_predicts(arm3, rng):
    """Over a PID position vendor: K_c set in a context gives
    q_r(T) = q_r(0) + T (q_r*' + K_c (q - q_r(0))) (eq. (45)); the default
    context keeps the constructor's K_c; a K_c below condition (58) is warned."""
    Y = DynamicRegressor(arm3)
    loop = DynamicLoop(regressor=Y, period=0.02, Lambda=0.5, Gamma_d=0.5, Lambda_I=100.0, vendor="pid_position",
                       K_c=[0.8, 0.9, 1.0], Lambda_P=100.0)
    q0 = np.array([0.1, -0.2, 0.3])
    q, v, qrd, qrdd = rng.normal(size=(4, 3))
    for K_c in (None, np.array([2.0, 3.5, 5.0])):
        ctx = started_context(loop, q0)
        if K_c is not None:
            loop.set_gains(ctx, K_c=K_c)
        for port, value in (("state", np.r_[q, v]), ("q_r_dot", qrd), ("q_r_ddot", qrdd)):
            loop.GetInputPort(port).FixValue(ctx, value)
        tick(loop, ctx)
        k = np.array([0.8, 0.9, 1.0]) if K_c is None else K_c
        np.testing.assert_allclose(loop.GetOutputPort("q_r").Eval(ctx), q0 + 0.02 * (qrd + k * (q - q0)), rtol=1e-13)
    with pytest.warns(GainConditionWarning, match=r"condition \(58\)"):
        loop.set_gains(started_context(loop, q0), K_c=0.01)


def scenario(name="joint_direct", **changes):
    scn = variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))[name]
    return apply_overrides(scn, dict({"duration": 1.0}, **changes.get("set", {})), changes.get("scale"))


def test_one_diagram_two_contexts_give_the_runs_of_two_diagrams():
    """Two cells that differ in the dynamic loop's Lambda, Gamma_d,
    Lambda_I and the jitter seed: one built diagram, two contexts advanced
    in turn, give the logs of two separately built runs bit for bit."""
    jittered = {"schedule.jitter": 0.2}
    cells = [scenario(set=jittered),
             scenario(set=dict(jittered, **{"schedule.jitter_seed": 7}),
                      scale={"gains.Lambda": [1.5, 0.4, 0.9], "gains.Gamma_d": 2.0, "gains.Lambda_I": 0.3})]
    assert runner.structure_key(cells[0]) == runner.structure_key(cells[1])
    built = runner.built_for(cells[0])
    assert runner.built_for(cells[1]) is built
    shared = [runner.make_simulator(scn, built, parameters=True) for scn in cells]
    separate = [(b, runner.make_simulator(scn, b)) for scn, b in ((scn, build(scn)) for scn in cells)]
    for t in (0.3, 0.7, 1.0):      # the two contexts of one diagram advanced in turn
        for sim in shared + [sim for _, sim in separate]:
            runner.simulate(sim, built, t)
    logs = [runner.collect_logs(built, sim) for sim in shared]
    for log, (b, sim) in zip(logs, separate):
        own = runner.collect_logs(b, sim)
        assert sorted(log) == sorted(own)
        for name in log:
            np.testing.assert_array_equal(log[name], own[name])
    assert not np.array_equal(logs[0]["state"], logs[1]["state"])
    fresh, again = runner.run(cells[1]), runner.run(cells[1], reuse=True)
    assert {k: v for k, v in again.metrics.items() if "wall" not in k} == \
        {k: v for k, v in fresh.metrics.items() if "wall" not in k}
    for name in fresh.log:
        np.testing.assert_array_equal(again.log[name], fresh.log[name])


def test_what_a_context_takes_and_what_is_structure():
    base = scenario()
    key = runner.structure_key(base)
    assert runner.structure_key(scenario(scale={"gains.Lambda_I": 3.0, "gains.Lambda": 0.2},
                                         set={"schedule.jitter_seed": 4})) == key
    assert runner.structure_key(scenario(set={"schedule.period": 0.01})) != key
    assert runner.structure_key(scenario(scale={"robot.vendor.K_I": 2.0})) != key   # the vendor's matrices
    assert runner.structure_key(scenario(scale={"gains.w_I0": 2.0})) != key       # an initial estimate: the state
    assert runner.parameter_fields(scenario("joint_direct_kinematic")) == ["schedule.jitter_seed"]


def test_the_nested_controller_takes_the_gains_of_a_context_too():
    scn, other = scenario(), scenario(scale={"gains.Lambda": 0.5, "gains.Gamma_d": 3.0})
    built = build(scn, nested=True)
    sims = [runner.make_simulator(s, built, initialize=False, parameters=True) for s in (scn, other)]
    dyn = built.controller.dynamic_loop
    gains = [dyn.gains(dyn.GetMyContextFromRoot(sim.get_context())) for sim in sims]
    np.testing.assert_array_equal(gains[1]["Lambda"], 0.5 * gains[0]["Lambda"])
    np.testing.assert_array_equal(gains[1]["Gamma_d"], 3.0 * gains[0]["Gamma_d"])
    with pytest.raises(ValueError, match="structure"):
        built.controller.set_gains(sims[0].get_mutable_context(),
                                   scenario(scale={"gains.w_I0": 2.0}).gains)


def test_the_lyapunov_function_of_a_shared_diagram_takes_its_contexts_gains():
    """V* along a run on a diagram built for other gains, with the gains of
    the run's context, is V* of the run on its own diagram."""
    from dynmod_drake.harness.lyapunov import V_star
    scn, other = scenario(), scenario(scale={"gains.Lambda": 0.5, "gains.Gamma_d": 3.0, "gains.Lambda_I": 2.0})
    shared, own = build(scn), build(other)
    V, logs = [], []
    for built, parameters in ((shared, True), (own, False)):
        sim = runner.make_simulator(other, built, parameters=parameters)
        runner.simulate(sim, built, 1.0)
        dyn = built.dynamic_loop
        gains = dyn.gains(dyn.GetMyContextFromRoot(sim.get_context()))
        logs.append(runner.collect_logs(built, sim))
        V.append(V_star(logs[-1], built, alpha_bar=other.gains.alpha_bar, trajectory=other.desired, gains=gains))
    np.testing.assert_array_equal(V[0], V[1])
    log = logs[0]                 # without the context's gains: the block's own, the wrong ones here
    assert not np.array_equal(V_star(log, own, alpha_bar=other.gains.alpha_bar, trajectory=other.desired),
                              V_star(log, shared, alpha_bar=other.gains.alpha_bar, trajectory=other.desired))


def task_scenario(experiment, name=None, **changes):
    scn = variants(load_scenario(EXPERIMENTS_DIR / f"{experiment}.yaml"))[name or experiment]
    return apply_overrides(scn, dict({"duration": 1.0}, **changes.get("set", {})), changes.get("scale"))


@pytest.mark.parametrize("experiment, scale", [
    ("observer_tracking", {"gains.beta": 1.3, "gains.gamma": 0.9, "gains.Gamma_k": 0.5, "gains.Lambda": 2.0}),
    ("filter_regulation", {"gains.K1": 0.5, "gains.K2": 1.5, "gains.alpha": 0.4, "gains.Gamma_k": 3.0}),
])
def test_the_kinematic_loops_gains_in_a_context_give_the_run_of_its_own_diagram(experiment, scale):
    """Task space: a cell that differs in the kinematic loop's gains (and the
    dynamic loop's) shares the diagram of the first; its context gives the
    log and the metrics of a diagram built for it, bit for bit, the
    kinematic loop's sampled-data index included."""
    first, cell = (task_scenario(experiment, set={"duration": 0.5}),
                   task_scenario(experiment, set={"duration": 0.5}, scale=scale))
    assert runner.structure_key(first) == runner.structure_key(cell)
    runner.clear_built()
    base = runner.run(first, reuse=True)
    again, fresh = runner.run(cell, reuse=True), runner.run(cell)
    assert runner.built_for(cell) is runner.built_for(first)
    assert {k: v for k, v in again.metrics.items() if "wall" not in k} == \
        {k: v for k, v in fresh.metrics.items() if "wall" not in k}
    for name in fresh.log:
        np.testing.assert_array_equal(again.log[name], fresh.log[name])
    assert not np.array_equal(again.log["error"], base.log["error"])
    assert fresh.metrics["kinematic_sampled_data_index"] != base.metrics["kinematic_sampled_data_index"]


def test_what_a_task_space_context_takes():
    assert runner.parameter_fields(task_scenario("observer_tracking")) == [
        "schedule.jitter_seed", "gains.Lambda", "gains.Gamma_d", "gains.Lambda_I", "gains.gamma", "gains.beta",
        "gains.Gamma_k"]
    assert runner.parameter_fields(task_scenario("filter_regulation", "filter_regulation_kinematic"))[1:] == [
        "gains.K2", "gains.alpha", "gains.K1", "gains.Gamma_k"]
    known = task_scenario("observer_tracking", "observer_tracking_known_kinematics")
    assert runner.parameter_fields(known)[-2:] == ["gains.gamma", "gains.beta"]     # a_k not estimated: no Gamma_k
    measured = apply_overrides(known, {"task_feedback": "measured"})
    assert runner.parameter_fields(measured)[-1] == "gains.gamma"                  # x in place of the observer
    for scn in (task_scenario("observer_tracking"), known, measured,
                task_scenario("filter_regulation", "filter_regulation_kinematic"), scenario()):
        _every_field_a_context_takes_reaches_a_block(scn)
    assert runner.structure_key(task_scenario("observer_tracking", set={"gains.a_k0": [2.0, 2.0, 1.0]})) != \
        runner.structure_key(task_scenario("observer_tracking"))           # an initial estimate: the state


def _parameters(built, context):
    """Every numeric parameter of every system of the controller in ``context``."""
    out = []
    for system in built.controller.systems:
        sub = system.GetMyContextFromRoot(context)
        out += [np.array(sub.get_numeric_parameter(i).value()) for i in range(sub.num_numeric_parameter_groups())]
    return out


def _every_field_a_context_takes_reaches_a_block(scn):
    """Each gain of parameter_fields, changed alone, changes a numeric
    parameter of the built controller in the context (so that two cells of
    one structure never run with the same gains); a gain outside them is
    refused as structure."""
    import dataclasses
    built = build(scn)
    names = [f.split(".", 1)[1] for f in runner.parameter_fields(scn) if f.startswith("gains.")]
    assert names
    for name in names:
        context = built.diagram.CreateDefaultContext()
        before = _parameters(built, context)
        value = getattr(scn.gains, name)
        built.controller.set_gains(context, dataclasses.replace(scn.gains, **{name: _scaled(value)}))
        after = _parameters(built, context)
        assert any(not np.array_equal(a, b) for a, b in zip(before, after)), (scn.name, name)
    other = next(f.name for f in dataclasses.fields(scn.gains) if f.name not in names and f.name in (
        "K1", "beta", "Gamma_k", "alpha_bar"))
    with pytest.raises(ValueError, match="structure"):
        built.controller.set_gains(built.diagram.CreateDefaultContext(),
                                   dataclasses.replace(scn.gains, **{other: _scaled(getattr(scn.gains, other))}))


def _scaled(value):
    return [1.2 * v for v in value] if isinstance(value, list) else 1.2 * value


def test_a_contexts_kinematic_gains_are_checked_as_the_constructors_check_them():
    """Theorem 2's beta > 4 gamma / 9, a gain that is not positive, and the
    sampled loop's conditions warned (GainConditionWarning) per context."""
    from dynmod_drake.validation import InputError
    built = build(task_scenario("observer_tracking"))
    context = built.diagram.CreateDefaultContext()
    with pytest.raises(InputError, match=r"beta > 4 gamma / 9"):
        built.controller.set_gains(context, task_scenario("observer_tracking", set={"gains.beta": 0.1}).gains)
    with pytest.warns(GainConditionWarning, match="observer sampled-data condition violated"):
        built.controller.set_gains(context, task_scenario("observer_tracking", scale={"gains.beta": 4.0}).gains)
    assert built.controller.kinematic_index(context) >= 2.0
    filt = build(task_scenario("filter_regulation"))
    context = filt.diagram.CreateDefaultContext()
    with pytest.warns(GainConditionWarning, match="T K1 = 2.4 >= 2"):
        filt.controller.set_gains(context, task_scenario("filter_regulation", scale={"gains.K1": 2.0}).gains)
    block = filt.diagram.GetSubsystemByName("kinematic_loop")
    with pytest.raises(ValueError, match="alpha must be a positive finite number"):
        block.set_gains(block.GetMyMutableContextFromRoot(context), alpha=-1.0)
