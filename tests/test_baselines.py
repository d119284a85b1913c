"""The conventional kinematic command blocks against the hand-written laws."""
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from dynmod_drake.control.baselines import KinematicCommand
from dynmod_drake.control.schedule import TickSchedule


def _simulate(schedule, *, position, K_c, u, q, until):
    """The block alone with constant q_r' = u and measured state [q; 0]; the
    command sampled just after each tick (ticks of the schedule up to ``until``)."""
    b = DiagramBuilder()
    block = b.AddSystem(KinematicCommand(n=2, schedule=schedule, mode="position" if position else "velocity",
                                         K_c=K_c))
    b.Connect(b.AddSystem(ConstantVectorSource(u)).get_output_port(), block.GetInputPort("q_r_dot"))
    if position:
        b.Connect(b.AddSystem(ConstantVectorSource(np.concatenate([q, np.zeros(2)]))).get_output_port(),
                  block.GetInputPort("state"))
    diagram = b.Build()
    sim = Simulator(diagram)
    y = block.GetOutputPort("command")
    ticks = schedule.times(until)
    out = []
    for t in ticks:
        sim.AdvanceTo(t + 1e-3 * schedule.grid)          # just after the updates at t
        out.append(y.Eval(block.GetMyContextFromRoot(sim.get_context())).copy())
    return ticks, np.array(out)


def _steps(schedule, count):
    return np.array([schedule.interval_counts(j) * schedule.grid for j in range(count)])


@pytest.mark.parametrize("jitter", [0.0, 0.1])
def test_eq45_reference_against_the_hand_law(jitter):
    """Position command q_r with q_r' = q_r*' + K_c (q - q_r) (eq. 45), Euler
    over each actual tick interval, q_r(0) the measured q."""
    s = TickSchedule(period=0.2, jitter=jitter, seed=1)
    u, q, K_c = np.array([0.3, -0.2]), np.array([1.0, -1.0]), np.array([0.8, 0.5])
    ticks, got = _simulate(s, position=True, K_c=K_c, u=u, q=q + 0.0, until=1.0)
    x, expected = q.copy(), []
    for T in _steps(s, len(ticks)):
        x = x + T * (u + K_c * (q - x))                   # eq. (45)
        expected.append(x.copy())
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("jitter", [0.0, 0.1])
def test_integrated_reference_and_velocity_hold(jitter):
    s = TickSchedule(period=0.2, jitter=jitter, seed=1)
    u, q0 = np.array([0.3, -0.2]), np.array([0.1, 0.2])
    ticks, got = _simulate(s, position=True, K_c=None, u=u, q=q0, until=1.0)
    np.testing.assert_allclose(got, q0 + np.cumsum(_steps(s, len(ticks)))[:, None] * u, rtol=1e-12, atol=1e-14)
    _, held = _simulate(s, position=False, K_c=None, u=u, q=None, until=1.0)
    np.testing.assert_array_equal(held, np.tile(u, (len(ticks), 1)))


def test_eq45_needs_a_position_command():
    with pytest.raises(ValueError, match="position command"):
        KinematicCommand(n=2, schedule=TickSchedule(period=0.2), mode="velocity", K_c=np.ones(2))


@pytest.mark.parametrize("value, match", [("nope", "baseline_q_r must be"), ("eq45", "pid_position")])
def test_bad_baseline_q_r_is_rejected(value, match):
    from dynmod_drake.harness.runner import build
    from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, load_scenario, variants
    scn = variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))["joint_direct_kinematic"]
    scn.baseline_q_r = value                      # joint_direct runs over a PI velocity vendor
    with pytest.raises(ValueError, match=match):
        build(scn)


@pytest.mark.parametrize("K_c", [[-1.0], [0.0], [np.nan]])
@pytest.mark.parametrize("jitter", [0.0, 0.1])
def test_eq45_rejects_a_gain_that_is_not_positive(K_c, jitter):
    with pytest.raises(ValueError, match="K_c must be a positive"):
        KinematicCommand(n=2, schedule=TickSchedule(period=0.2, jitter=jitter), mode="position", K_c=K_c)


@pytest.mark.parametrize("jitter", [0.0, 0.1])
def test_eq45_baseline_reads_the_measured_joint_position(jitter):
    """In the UR10 recipe the eq. 45 block reads the robot's state_measured;
    in the controller Diagram it reads the input state_measured."""
    from dynmod_drake.control.controller import OuterLoopController
    from dynmod_drake.harness.runner import build
    from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, load_scenario, variants
    scn = variants(load_scenario(EXPERIMENTS_DIR / "ur10_tracking.yaml"))["ur10_tracking_kinematic_eq45"]
    scn.schedule.jitter = jitter
    built = build(scn)
    block = built.controller.GetSubsystemByName("kinematic_baseline")
    sources = {(dst.get_name(), p): (src.get_name(), sp)
               for (dst, p), (src, sp) in built.diagram.connection_map().items()}
    assert sources[("kinematic_baseline", block.GetInputPort("state").get_index())] == (
        "robot", built.robot.GetOutputPort("state_measured").get_index())
    controller = OuterLoopController.from_scenario(scn)
    port = controller.GetInputPort("state_measured")
    fed = {(system.get_name(), index) for system, index in controller.GetInputPortLocators(port.get_index())}
    inner = controller.GetSubsystemByName("kinematic_baseline")
    assert ("kinematic_baseline", inner.GetInputPort("state").get_index()) in fed


def test_extra_run_baseline_q_r_needs_a_kinematic_baseline():
    from dynmod_drake.harness.scenarios import loads_scenario
    with pytest.raises(ValueError, match="kinematic_baseline: true"):       # when the file is read
        loads_scenario("name: x\ndesired: {bias: [0.0, 0.0, 0.0]}\nextra_runs:\n  odd:\n    baseline_q_r: eq45\n")


@pytest.mark.parametrize("mode", ["velocity", "position"])
def test_embedded_joint_reference_is_eq_60(mode, rng):
    """KinematicCommand built with alpha_bar holds (or integrates) the q_r' of
    the hand-written eq. (60) from its state and desired inputs."""
    from conftest import started_context
    alpha_bar, T = 1.5, 0.02
    block = KinematicCommand(n=2, schedule=TickSchedule(period=T), mode=mode, alpha_bar=alpha_bar)
    ctx = started_context(block, [0.3, -0.2])
    x = np.array([0.3, -0.2]) if mode == "position" else np.zeros(2)
    for _ in range(3):
        q, v, q_d, q_d_dot, q_d_ddot = rng.normal(size=(5, 2))
        block.GetInputPort("state").FixValue(ctx, np.r_[q, v])
        block.GetInputPort("desired").FixValue(ctx, np.r_[q_d, q_d_dot, q_d_ddot])
        np.testing.assert_array_equal(block.GetOutputPort("error").Eval(ctx), q - q_d)
        q_r_dot = q_d_dot - alpha_bar * (q - q_d)
        x = x + T * q_r_dot if mode == "position" else q_r_dot
        ctx.SetDiscreteState(block.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0).value())
        np.testing.assert_allclose(block.GetOutputPort("command").Eval(ctx), x, rtol=1e-15, atol=1e-15)


def test_embedded_joint_reference_with_eq45(rng):
    """With alpha_bar and K_c (eq. 45) the integrand is q_r' + K_c (q - q_r),
    q_r' from eq. (60) inside the block, q_r(0) the measured q."""
    from conftest import started_context
    alpha_bar, T, K_c = 1.5, 0.02, np.array([0.8, 0.5])
    block = KinematicCommand(n=2, schedule=TickSchedule(period=T), mode="position", K_c=K_c, alpha_bar=alpha_bar)
    x = np.array([0.3, -0.2])
    ctx = started_context(block, x)
    for _ in range(3):
        q, v, q_d, q_d_dot, q_d_ddot = rng.normal(size=(5, 2))
        block.GetInputPort("state").FixValue(ctx, np.r_[q, v])
        block.GetInputPort("desired").FixValue(ctx, np.r_[q_d, q_d_dot, q_d_ddot])
        x = x + T * (q_d_dot - alpha_bar * (q - q_d) + K_c * (q - x))
        ctx.SetDiscreteState(block.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0).value())
        np.testing.assert_allclose(block.GetOutputPort("command").Eval(ctx), x, rtol=1e-14, atol=1e-15)
