"""The gains as numeric parameters of the Context: the dynamic loop's, the
vendor's and the motor gain; one diagram, a context per study cell."""
import numpy as np
import pytest
from conftest import ARM3_SDF, started_context

from dynmod_drake.control.regressors import DynamicRegressor
from dynmod_drake.control.dynamic import DynamicLoop
from dynmod_drake.harness import runner
from dynmod_drake.harness.recipes import build
from dynmod_drake.models import load_plant
from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, load_scenario, variants
from dynmod_drake.robot.closed import ClosedArchitectureRobot
from dynmod_drake.robot.vendor import PIDPositionVendor, PIVelocityVendor
from dynmod_drake.studies.sweep import apply_overrides

H = 5e-4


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


def test_a_vendors_gains_in_a_context_give_the_hand_derived_pi_and_pid_step(rng):
    """One tick of eq. (6) and of eq. (42) ("difference") with the gains of
    the context, not the constructor's."""
    n = 3
    pi = PIVelocityVendor(K_P=[30.0, 20.0, 10.0], K_I=[15.0, 12.0, 5.0], period=H)
    pid = PIDPositionVendor(K_D=[30.0, 25.0, 20.0], K_P=[15.0, 14.0, 13.0], K_I=[10.0, 9.0, 8.0], period=H)
    K_P, K_I, K_D = np.array([3.0, 70.0, 0.5]), np.array([1.0, 40.0, 90.0]), np.array([7.0, 0.2, 60.0])
    q0 = rng.normal(size=n)
    for vendor, gains in ((pi, dict(K_P=K_P, K_I=K_I)), (pid, dict(K_D=K_D, K_P=K_P, K_I=K_I))):
        ctx = vendor.CreateDefaultContext()
        vendor.set_gains(ctx, **gains)
        assert {k: v.tolist() for k, v in vendor.gains(ctx).items()} == {k: v.tolist() for k, v in gains.items()}
        assert vendor.gains(vendor.CreateDefaultContext())["K_P"].tolist() == vendor.K_P.tolist()
        vendor.set_initial_command_position(ctx, q0)
        command, q, v = rng.normal(size=(3, n))
        vendor.GetInputPort("command").FixValue(ctx, command)
        vendor.GetInputPort("measured_state").FixValue(ctx, np.r_[q, v])
        tick(vendor, ctx)
        if vendor is pi:     # u = -K_P (q' - q_c') - K_I (q - q_c), q_c = q0 before the tick
            expected = -K_P * (v - command) - K_I * (q - q0)
        else:                # r = c, r' = (c - c_prev) / h with c_prev = q0; S = 0 before the tick
            expected = -K_D * (v - (command - q0) / H) - K_P * (q - command)
        np.testing.assert_allclose(vendor.GetOutputPort("voltage").Eval(ctx), expected, rtol=1e-12)
    with pytest.raises(ValueError, match="unknown vendor gains"):
        pi.set_gains(pi.CreateDefaultContext(), K_D=[1.0] * n)


def test_the_robots_hidden_gains_in_a_context_change_its_closed_loop_as_eq_6_predicts():
    """A robot held at q0 by its vendor: with another K and K_I in the
    context the holding voltage is g(q0) / K (the plant's own gravity) and
    the vendor's integral q0 + u0 / K_I; one tick with a velocity command
    gives u = K_P q_c' + u0 and the torque K u; gains that make the loop
    unstable are refused."""
    robot = ClosedArchitectureRobot(load_plant(ARM3_SDF),       # the robot owns its plant
                                    vendor=dict(type="pi_velocity", K_P=[30.0] * 3, K_I=[15.0] * 3, period=H),
                                    limits=False)
    ctx = robot.CreateDefaultContext()
    K, K_P, K_I = np.array([0.6, 1.7, 1.2]), np.array([45.0, 20.0, 12.0]), np.array([9.0, 25.0, 6.0])
    robot.set_hidden_gains(ctx, vendor=dict(K_P=K_P, K_I=K_I), motor_gain=K)
    q0 = np.array([0.3, -0.4, 0.8])
    robot.set_initial_state(ctx, q0, holding=True)
    plant = robot.plant()
    plant_ctx = robot.GetSubsystemContext(plant, ctx)
    u0 = -plant.CalcGravityGeneralizedForces(plant_ctx) / K
    vendor = robot.GetSubsystemByName("vendor")
    vendor_ctx = robot.GetMutableSubsystemContext(vendor, ctx)
    np.testing.assert_allclose(vendor.get_held_voltage(vendor_ctx), u0, rtol=1e-12)
    np.testing.assert_allclose(vendor.get_command_position(vendor_ctx), q0 + u0 / K_I, rtol=1e-12)
    command = np.array([0.2, -0.1, 0.05])
    robot.GetInputPort("command").FixValue(ctx, command)
    vendor_ctx.SetDiscreteState(vendor.EvalUniquePeriodicDiscreteUpdate(vendor_ctx))
    u = vendor.get_held_voltage(vendor_ctx)
    np.testing.assert_allclose(u, K_P * command + u0, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(vendor.GetOutputPort("torque").Eval(vendor_ctx), K * u, rtol=1e-12)
    assert robot.hidden_truth(ctx)["K_I"].tolist() == K_I.tolist()
    assert robot.hidden_truth()["K_I"] == [15.0] * 3
    with pytest.raises(ValueError, match="unstable"):
        robot.set_hidden_gains(robot.CreateDefaultContext(), vendor=dict(K_P=[3e4] * 3))


def scenario(name="joint_direct", **changes):
    scn = variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))[name]
    return apply_overrides(scn, dict({"duration": 1.0}, **changes.get("set", {})), changes.get("scale"))


def test_one_diagram_two_contexts_give_the_runs_of_two_diagrams():
    """Two cells that differ in the vendor's and the motor gains, the
    dynamic loop's Lambda, Gamma_d and the jitter seed: one built diagram,
    two contexts advanced in turn, give the logs of two separately built
    runs bit for bit."""
    jittered = {"schedule.jitter": 0.2}
    cells = [scenario(set=jittered),
             scenario(set=dict(jittered, **{"schedule.jitter_seed": 7}),
                      scale={"robot.vendor.K_P": [1.5, 0.6, 0.9], "robot.vendor.K_I": [0.7, 1.8, 1.1],
                             "robot.motor_gain": [0.6, 1.4, 1.9], "gains.Lambda": 0.4, "gains.Gamma_d": 2.0})]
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
    assert runner.structure_key(scenario(scale={"gains.Lambda_I": 3.0, "robot.vendor.K_I": 2.0})) == key
    assert runner.structure_key(scenario(set={"schedule.period": 0.01})) != key
    assert runner.structure_key(scenario(scale={"gains.w_I0": 2.0})) != key       # an initial estimate: the state
    kinematic = scenario("joint_direct_kinematic")
    assert "gains.Lambda" not in runner.parameter_fields(kinematic)
    assert "robot.vendor.K_P" in runner.parameter_fields(kinematic)
    sized = apply_overrides(base, {"robot.vendor.bandwidth": 10.0, "robot.vendor.K_P": [], "robot.vendor.K_I": []})
    assert not any(f.startswith("robot.") for f in runner.parameter_fields(sized))
