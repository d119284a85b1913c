"""All state in the Context: one built diagram serves several Simulators, a
re-initialized context runs again identically, the controller starts from
the measured state, jitter works in every recipe, and Drake's
MonteCarloSimulation runs over jitter seeds and q0 on one diagram."""
import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.symbolic import Variable
from pydrake.systems.analysis import MonteCarloSimulation, RandomSimulation, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import MatrixGain, RandomSource
from pydrake.common import RandomDistribution

from dynmod_drake.harness import runner
from dynmod_drake.control.controller import OuterLoopController
from dynmod_drake.harness.recipes import add_robot
from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, load_scenario, variants


def _scenario(file, run, duration):
    scn = variants(load_scenario(EXPERIMENTS_DIR / file))[run]
    scn.duration = duration
    return scn


def _run(scn, built, sim):
    runner.simulate(sim, built, scn.duration)
    return runner.collect_logs(built, sim)


def _assert_same(a, b):
    assert a.keys() == b.keys()
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


@pytest.mark.parametrize("file, run", [("ur10_tracking.yaml", "ur10_tracking"),
                                       ("observer_tracking.yaml", "observer_tracking")])
def test_one_diagram_under_two_simulators_gives_identical_logs(file, run):
    scn = _scenario(file, run, 1.0)
    built = runner.build(scn)
    first, second = runner.make_simulator(scn, built), runner.make_simulator(scn, built)
    # interleaved: each simulator's state lives in its own context only
    runner.simulate(first, built, 0.4)
    log2 = _run(scn, built, second)
    log1 = _run(scn, built, first)
    _assert_same(log1, log2)
    assert len(log1["t"]) == round(scn.duration / built.signals.period) + 1


def test_initialize_twice_gives_identical_runs():
    scn = _scenario("ur10_tracking.yaml", "ur10_tracking", 1.0)
    built = runner.build(scn)
    sim = runner.make_simulator(scn, built)
    log1 = _run(scn, built, sim)
    context = sim.get_mutable_context()
    built.diagram.SetDefaultContext(context)
    built.signals.clear(context)
    runner.set_initial_state(scn, built, context)
    sim.Initialize()
    _assert_same(log1, _run(scn, built, sim))


def test_a_cloned_context_continues_the_run_with_its_initialization_events_suppressed():
    """A Context cloned halfway (its log in it) and advanced in a Simulator of
    its own gives the uninterrupted run bit for bit when its initialization
    events are suppressed; with them the sampled blocks start again from the
    measurement and the run is another one (docs/drake_notes.md)."""
    from pydrake.systems.analysis import ApplySimulatorConfig, InitializeParams
    scn = _scenario("joint_direct.yaml", "joint_direct", 1.0)
    built = runner.build(scn)
    sim = runner.make_simulator(scn, built)
    runner.simulate(sim, built, 0.5)
    halfway = sim.get_context().Clone()
    whole = _run(scn, built, sim)
    for suppress in (True, False):
        continued = Simulator(built.diagram, halfway.Clone())
        ApplySimulatorConfig(scn.simulator, continued)           # (sets the time to start_time)
        continued.get_mutable_context().SetTime(0.5)
        continued.Initialize(InitializeParams(suppress_initialization_events=suppress))
        log = _run(scn, built, continued)
        if suppress:
            _assert_same(whole, log)
        else:
            assert not np.array_equal(whole["q_r"], log["q_r"])


def test_the_controller_starts_wherever_the_robot_is():
    """q_r(0) = q_c(0) = the measured q, whatever the scenario's q0."""
    scn = _scenario("joint_direct.yaml", "joint_direct", 0.1)
    built = runner.build(scn)
    sim = Simulator(built.diagram)
    context = sim.get_mutable_context()
    q_start = np.array([0.3, -0.2, 0.5])
    built.robot.set_initial_state(built.robot.GetMyMutableContextFromRoot(context), q_start)
    sim.Initialize()
    log = _run(scn, built, sim)
    np.testing.assert_array_equal(log["q_r"][0], q_start)
    np.testing.assert_array_equal(log["q_c"][0], q_start)
    np.testing.assert_array_equal(log["state"][0][:3], q_start)


@pytest.mark.parametrize("file, run, blocks", [
    ("observer_tracking.yaml", "observer_tracking", ("dynamic_loop", "observer", "kinematic_adaptation")),
    ("filter_regulation.yaml", "filter_regulation_kinematic", ("adaptive_filter", "kinematic_baseline"))])
def test_jitter_works_in_every_recipe(file, run, blocks):
    """A jittered outer loop on the arm's task-space loops: every sampled
    block ticks at the same irregular times."""
    scn = _scenario(file, run, 2.0)
    scn.schedule.jitter, scn.schedule.jitter_seed = 0.2, 5
    built = runner.build(scn)
    sim = runner.make_simulator(scn, built)
    runner.simulate(sim, built, scn.duration)
    ticks = built.schedule.times(scn.duration)
    assert np.std(np.diff(ticks)) > 0.001
    for name in blocks:
        block = built.controller.GetSubsystemByName(name)
        state = block.GetMyContextFromRoot(sim.get_context()).get_discrete_state(block._tick_state).value()
        assert state[0] == np.count_nonzero(ticks < sim.get_context().get_time()), name


def test_jitter_seed_per_context():
    scn = _scenario("ur10_tracking.yaml", "ur10_tracking", 1.0)
    built = runner.build(scn)
    sims = [runner.make_simulator(scn, built) for _ in range(2)]
    built.controller.set_jitter_seed(sims[1].get_mutable_context(), scn.schedule.jitter_seed + 1)
    logs = [_run(scn, built, sim) for sim in sims]
    assert not np.array_equal(logs[0]["q_c"], logs[1]["q_c"])
    other = _scenario("ur10_tracking.yaml", "ur10_tracking", 1.0)
    other.schedule.jitter_seed += 1
    built2 = runner.build(other)
    _assert_same(logs[1], _run(other, built2, runner.make_simulator(other, built2)))


def test_missed_tick_seed_per_context():
    scn = _scenario("joint_direct.yaml", "joint_direct", 1.0)
    scn.faults.missed_tick_probability, scn.faults.seed = 0.3, 4
    built = runner.build(scn)
    sims = [runner.make_simulator(scn, built) for _ in range(2)]
    built.controller.set_missed_seed(sims[1].get_mutable_context(), 5)
    logs = [_run(scn, built, sim) for sim in sims]
    assert not np.array_equal(logs[0]["q_c"], logs[1]["q_c"])
    other = _scenario("joint_direct.yaml", "joint_direct", 1.0)
    other.faults.missed_tick_probability, other.faults.seed = 0.3, 5
    built2 = runner.build(other)
    _assert_same(logs[1], _run(other, built2, runner.make_simulator(other, built2)))


def _monte_carlo_diagram():
    """joint_direct with a jittered outer loop; the jitter seed from a
    RandomSource and q0 from the plant's random joint distributions: both
    drawn by SetRandomContext, so one diagram serves every sample. (The
    vendor's integral keeps its default, the scenario's q0 = 0: the robot
    starts up to 0.05 rad off its vendor's hold point, a disturbed start;
    the controller starts from the measured q.)"""
    scn = _scenario("joint_direct.yaml", "joint_direct", 1.0)
    scn.schedule.jitter = 0.2
    builder = DiagramBuilder()
    robot = add_robot(builder, scn, scn.schedule.period)
    plant = robot.plant()
    for i, name in enumerate(("joint1", "joint2", "joint3")):   # q0 within +-0.05 rad of the scenario's
        plant.GetJointByName(name).set_random_angle_distribution(
            scn.q0[i] - 0.05 + 0.1 * Variable(f"w{i}", Variable.Type.RANDOM_UNIFORM))
    controller = builder.AddSystem(OuterLoopController.from_scenario(scn))
    seeds = builder.AddSystem(RandomSource(RandomDistribution.kUniform, 1, 1e6))
    scale = builder.AddSystem(MatrixGain(np.array([[1e9]])))
    builder.Connect(seeds.get_output_port(), scale.get_input_port())
    builder.Connect(scale.get_output_port(), controller.GetInputPort("jitter_seed"))
    builder.Connect(robot.GetOutputPort("state_measured"), controller.GetInputPort("state_measured"))
    builder.Connect(controller.GetOutputPort("command"), robot.GetInputPort("command"))
    return builder.Build(), robot, controller


def test_monte_carlo_over_jitter_seeds_and_q0_on_one_diagram():
    diagram, robot, controller = _monte_carlo_diagram()
    loop = controller.dynamic_loop
    seen = []

    def make_simulator(generator):
        return Simulator(diagram)

    def output(system, context):
        q0 = loop.GetMyContextFromRoot(context)
        seed = q0.get_discrete_state(loop._tick_state).GetAtIndex(2)
        error = controller.GetOutputPort("error").Eval(controller.GetMyContextFromRoot(context))
        seen.append(seed)
        return float(np.linalg.norm(error))

    results = MonteCarloSimulation(make_simulator=make_simulator, output=output, final_time=1.0,
                                   num_samples=3, generator=RandomGenerator(11))
    errors = [r.output for r in results]
    assert all(np.isfinite(errors)) and max(errors) < 0.2          # rad: the runs track
    assert len(set(seen)) == 3 and len(set(np.round(errors, 12))) == 3
    # a sample is reproduced exactly from its generator snapshot
    again = RandomSimulation(make_simulator=make_simulator, output=output, final_time=1.0,
                             generator=results[1].generator_snapshot)
    assert again == errors[1] and seen[-1] == seen[1]
    # and the controller started from each sample's own q0
    sim = Simulator(diagram)
    diagram.SetRandomContext(sim.get_mutable_context(), RandomGenerator(3))
    sim.Initialize()
    context = sim.get_context()
    q = robot.GetOutputPort("state_measured").Eval(robot.GetMyContextFromRoot(context))[:3]
    q_r = loop.GetOutputPort("q_r").Eval(loop.GetMyContextFromRoot(context))
    assert np.any(q != 0) and np.max(np.abs(q)) <= 0.05
    np.testing.assert_array_equal(q_r, q)
