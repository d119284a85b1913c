"""The conventional kinematic command blocks against the hand-written laws."""
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, VectorLogSink

from dynmod_drake.baselines import add_kinematic_baseline
from dynmod_drake.schedule import TickSchedule


def _simulate(schedule, *, position, K_c, u, q, q0, until):
    """The block alone with constant q_r' = u and q inputs; the command
    sampled just after each tick (ticks of the schedule up to ``until``)."""
    b = DiagramBuilder()
    u_in, y, q_in = add_kinematic_baseline(b, n=2, schedule=schedule, position=position, q0=q0, K_c=K_c)
    b.Connect(b.AddSystem(ConstantVectorSource(u)).get_output_port(), u_in)
    if q_in is not None:
        b.Connect(b.AddSystem(ConstantVectorSource(q)).get_output_port(), q_in)
    else:
        assert K_c is None
    diagram = b.Build()
    sim = Simulator(diagram)
    ticks = schedule.times(until)
    out = []
    for t in ticks:
        sim.AdvanceTo(t + 1e-3 * schedule.grid)          # just after the updates at t
        out.append(y.Eval(y.get_system().GetMyContextFromRoot(sim.get_context())).copy())
    return ticks, np.array(out)


@pytest.mark.parametrize("jitter", [0.0, 0.1])
def test_eq45_reference_against_the_hand_law(jitter):
    """Position command q_r with q_r' = q_r*' + K_c (q - q_r) (eq. 45), Euler
    over each actual tick interval, for the periodic (AffineSystem) and the
    jittered (KinematicCommand) realisations."""
    s = TickSchedule(period=0.2, jitter=jitter, seed=1)
    u, q, q0, K_c = np.array([0.3, -0.2]), np.array([1.0, -1.0]), np.array([0.1, 0.2]), np.array([0.8, 0.5])
    ticks, got = _simulate(s, position=True, K_c=K_c, u=u, q=q, q0=q0, until=1.0)
    x, expected = q0.copy(), []
    for j, t in enumerate(ticks):
        T = s.step_at(t)
        x = x + T * (u + K_c * (q - x))                   # eq. (45)
        expected.append(x.copy())
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("jitter", [0.0, 0.1])
def test_integrated_reference_and_velocity_hold(jitter):
    s = TickSchedule(period=0.2, jitter=jitter, seed=1)
    u, q0 = np.array([0.3, -0.2]), np.array([0.1, 0.2])
    ticks, got = _simulate(s, position=True, K_c=None, u=u, q=None, q0=q0, until=1.0)
    steps = np.array([s.step_at(t) for t in ticks])
    np.testing.assert_allclose(got, q0 + np.cumsum(steps)[:, None] * u, rtol=1e-12, atol=1e-14)
    _, held = _simulate(s, position=False, K_c=None, u=u, q=None, q0=q0, until=1.0)
    np.testing.assert_array_equal(held, np.tile(u, (len(ticks), 1)))


def test_eq45_needs_a_position_command():
    with pytest.raises(ValueError, match="position command"):
        add_kinematic_baseline(DiagramBuilder(), n=2, schedule=TickSchedule(period=0.2), position=False,
                               q0=np.zeros(2), K_c=np.ones(2))


@pytest.mark.parametrize("value, match", [("nope", "baseline_q_r must be"), ("eq45", "pid_position")])
def test_bad_baseline_q_r_is_rejected(value, match):
    from dynmod_drake.runner import build
    from dynmod_drake.scenarios import EXPERIMENTS_DIR, load_scenario, variants
    scn = variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))["joint_direct_kinematic"]
    scn.baseline_q_r = value                      # joint_direct runs over a PI velocity vendor
    with pytest.raises(ValueError, match=match):
        build(scn)


@pytest.mark.parametrize("K_c", [[-1.0], [0.0], [np.nan]])
@pytest.mark.parametrize("jitter", [0.0, 0.1])
def test_eq45_rejects_a_gain_that_is_not_positive(K_c, jitter):
    with pytest.raises(ValueError, match="K_c must be a positive"):
        add_kinematic_baseline(DiagramBuilder(), n=2, schedule=TickSchedule(period=0.2, jitter=jitter),
                               position=True, q0=np.zeros(2), K_c=K_c)


@pytest.mark.parametrize("jitter", [0.0, 0.1])
def test_eq45_baseline_reads_the_measured_joint_position(jitter):
    """In the UR10 recipe the q input of the eq. 45 block comes from the
    robot's position_measured port."""
    from dynmod_drake.runner import build
    from dynmod_drake.scenarios import EXPERIMENTS_DIR, load_scenario, variants
    scn = variants(load_scenario(EXPERIMENTS_DIR / "ur10_tracking.yaml"))["ur10_tracking_kinematic_eq45"]
    scn.gains.period_jitter = jitter
    diagram = build(scn).diagram
    name = "kinematic_baseline" if jitter else "kinematic_baseline_inputs"
    block = diagram.GetSubsystemByName(name)
    q_port = block.GetInputPort("q") if jitter else block.get_input_port(1)
    sources = {(dst.get_name(), port): (src.get_name(), src_port)
               for (dst, port), (src, src_port) in diagram.connection_map().items()}
    robot = diagram.GetSubsystemByName("robot")
    assert sources[(name, q_port.get_index())] == (
        "robot", robot.GetOutputPort("position_measured").get_index())


def test_extra_run_baseline_q_r_needs_a_kinematic_baseline():
    from dynmod_drake.scenarios import loads_scenario, variants
    scn = loads_scenario("name: x\nextra_runs:\n  odd:\n    baseline_q_r: eq45\n")
    with pytest.raises(ValueError, match="kinematic_baseline: true"):
        variants(scn)
