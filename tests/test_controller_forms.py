"""The two packagings of one controller: the OuterLoopController Diagram and
its systems added straight into the robot's builder (OuterLoop, what the
recipes use) give the same run, bit for bit."""
import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from dynmod_drake.control.controller import OuterLoop, OuterLoopController, controller_arguments
from dynmod_drake.harness import runner
from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, load_scenario, variants


def _scenario(file, run, duration, **gains):
    scn = variants(load_scenario(EXPERIMENTS_DIR / file))[run]
    scn.duration = duration
    for name, value in gains.items():
        setattr(scn.gains, name, value)
    return scn


def _log(scn, nested):
    built = runner.build(scn, nested=nested)
    assert isinstance(built.controller, OuterLoopController if nested else OuterLoop)
    sim = runner.make_simulator(scn, built)
    runner.simulate(sim, built, scn.duration)
    return runner.collect_logs(built, sim)


@pytest.mark.parametrize("file, run, gains", [
    ("joint_direct.yaml", "joint_direct", {}),
    ("joint_direct.yaml", "joint_direct_kinematic", {}),
    ("joint_composite_cf.yaml", "joint_composite_cf", {}),
    ("observer_tracking.yaml", "observer_tracking", dict(period_jitter=0.2, jitter_seed=3)),
    ("filter_regulation.yaml", "filter_regulation", {}),
    ("ur10_tracking.yaml", "ur10_tracking_kinematic_eq45", {}),
])
def test_the_diagram_and_its_systems_give_the_same_run(file, run, gains):
    scn = _scenario(file, run, 1.0, **gains)
    flat, nested = _log(scn, nested=False), _log(scn, nested=True)
    assert flat.keys() == nested.keys()
    for name in flat:
        np.testing.assert_array_equal(flat[name], nested[name], err_msg=name)
    assert len(flat["t"]) > 10


def test_with_faults_the_two_forms_give_the_same_run():
    scn = _scenario("joint_direct.yaml", "joint_direct", 1.0)
    scn.faults.joint_position_noise, scn.faults.missed_tick_probability, scn.faults.seed = 1e-4, 0.2, 3
    flat, nested = _log(scn, nested=False), _log(scn, nested=True)
    for name in flat:
        np.testing.assert_array_equal(flat[name], nested[name], err_msg=name)


def test_outer_loop_has_the_diagrams_ports():
    scn = _scenario("observer_tracking.yaml", "observer_tracking", 1.0)
    arguments = controller_arguments(scn)
    diagram = OuterLoopController(**arguments)
    parts = OuterLoop(builder=DiagramBuilder(), prefix="c_", **arguments)
    assert list(parts.outputs) == [diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())]
    assert list(parts.inputs) == [diagram.get_input_port(i).get_name() for i in range(diagram.num_input_ports())]
    assert parts.log_outputs() == diagram.log_outputs()
    assert parts.GetSubsystemByName("observer").get_name() == "c_observer"
    assert parts.GetOutputPort("x_o").get_system().get_name() == "c_observer"


def test_outer_loop_bad_names():
    scn = _scenario("joint_direct.yaml", "joint_direct", 1.0)
    builder = DiagramBuilder()
    parts = OuterLoop(builder=builder, **controller_arguments(scn))
    with pytest.raises(ValueError, match="no output 'x_o'"):
        parts.GetOutputPort("x_o")
    with pytest.raises(ValueError, match="no input 'x_measured'"):
        parts.connect_input(builder, "x_measured", parts.GetOutputPort("error"))
    with pytest.raises(ValueError, match="no system 'observer'"):
        parts.GetSubsystemByName("observer")
    diagram = OuterLoopController(**controller_arguments(scn))
    with pytest.raises(ValueError, match="no input 'x_measured'"):
        diagram.connect_input(DiagramBuilder(), "x_measured", parts.GetOutputPort("error"))
