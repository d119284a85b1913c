"""ClosedArchitectureRobot's user ports and the recipes' choice of sensors."""
import numpy as np
import pytest

from dynmod_drake.models import ARM3_SDF, load_plant
from dynmod_drake.robot.closed import ClosedArchitectureRobot
from dynmod_drake.harness.runner import build
from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, load_scenario, variants

VENDOR = {"type": "pi_velocity", "K_P": [30.0] * 3, "K_I": [15.0] * 3, "period": 0.0005}


def _ports(system):
    return ({system.get_input_port(i).get_name() for i in range(system.num_input_ports())},
            {system.get_output_port(i).get_name() for i in range(system.num_output_ports())})


def test_joint_sensors_split_the_measured_state(rng):
    full = ClosedArchitectureRobot(load_plant(ARM3_SDF), motor_gain=[60.0, 30.0, 10.0], vendor=VENDOR)
    lean = ClosedArchitectureRobot(load_plant(ARM3_SDF), motor_gain=[60.0, 30.0, 10.0], vendor=VENDOR,
                                   joint_sensors=False)
    assert _ports(full) == ({"command"}, {"position_measured", "velocity_measured", "state_measured"})
    assert _ports(lean) == ({"command"}, {"state_measured"})
    assert len(lean.GetSystems()) == len(full.GetSystems()) - 1
    ctx = full.CreateDefaultContext()
    q, v = rng.normal(size=(2, 3))
    full.set_initial_state(ctx, q, v)
    state = full.GetOutputPort("state_measured").Eval(ctx)
    np.testing.assert_array_equal(state, np.r_[q, v])
    np.testing.assert_array_equal(full.GetOutputPort("position_measured").Eval(ctx), q)
    np.testing.assert_array_equal(full.GetOutputPort("velocity_measured").Eval(ctx), v)


def test_recipes_never_split_the_joint_sensors():
    """The controller reads state_measured, also the position baseline."""
    def has_split(file, run):
        robot = build(variants(load_scenario(EXPERIMENTS_DIR / file))[run]).diagram.GetSubsystemByName("robot")
        return robot.HasOutputPort("position_measured")
    assert not has_split("joint_direct.yaml", "joint_direct")
    assert not has_split("joint_direct.yaml", "joint_direct_kinematic")
    assert not has_split("joint_pid.yaml", "joint_pid")
    assert not has_split("joint_pid.yaml", "joint_pid_kinematic")


@pytest.mark.parametrize("vendor, message", [
    (dict(type="pi_velocity", bandwidth=float("nan")), "vendor bandwidth must be a finite number of Hz > 0"),
    (dict(type="pi_velocity", bandwidth=-5.0), "vendor bandwidth must be a finite number of Hz > 0"),
    (dict(type="pi_velocity", bandwidth=True), "vendor bandwidth must be a finite number of Hz > 0"),
    (dict(type="pi_velocity", bandwidth=0.0), "give its bandwidth .* or its gains K_P, K_I; missing K_P, K_I"),
    (dict(type="pid_position", K_P=[30.0], K_I=[15.0]), "or its gains K_D, K_P, K_I; missing K_D"),
    (dict(type="pi_velocity", bandwith=5.0), r"unknown settings \['bandwith'\] of a pi_velocity vendor"),
])
def test_the_vendor_settings_of_the_python_api_are_checked_in_one_message(vendor, message):
    """ClosedArchitectureRobot(vendor=dict): what a scenario file's loader
    refuses is refused here too, naming the setting (not a KeyError of
    another one, a LinAlgError or a math domain error)."""
    with pytest.raises(ValueError, match=message):
        ClosedArchitectureRobot(load_plant(ARM3_SDF), motor_gain=[60.0, 30.0, 10.0], vendor=vendor)


def _flexible():
    from dynmod_drake.robot.flexible import FlexibleJointRobot
    return FlexibleJointRobot(load_plant(ARM3_SDF), motor_gain=[60.0, 30.0, 10.0], stiffness=[6e4, 3e4, 1e4],
                              rotor_damping=[0.0] * 3, vendor=VENDOR)


def _ideal():
    from dynmod_drake.robot.closed import IdealInnerLoopRobot
    return IdealInnerLoopRobot(load_plant(ARM3_SDF), period=0.0005, command_period=0.02)


@pytest.mark.parametrize("make", [
    lambda: ClosedArchitectureRobot(load_plant(ARM3_SDF), motor_gain=[60.0, 30.0, 10.0], vendor=VENDOR),
    _flexible, _ideal], ids=["closed", "flexible", "ideal"])
@pytest.mark.parametrize("q0, v0, named", [
    ([0.1, 0.2], None, "q0 must be 3 finite numbers"), ([0.1, np.nan, 0.2], None, "q0 must be 3 finite numbers"),
    ("abc", None, "q0 must be 3 finite numbers"), ([0.1, 0.2, 0.3], [1.0, 2.0], "v0 must be 3 finite numbers")])
def test_a_wrong_initial_state_is_a_value_error_naming_it(make, q0, v0, named):
    """Drake's own check (SetPositions) would end the interpreter (SystemExit)."""
    robot = make()
    with pytest.raises(ValueError, match=named):
        robot.set_initial_state(robot.CreateDefaultContext(), q0, v0)


@pytest.mark.parametrize("limits", [True, False])
def test_the_drive_limits_clamp_the_torque_and_the_velocity_command_or_nothing(tmp_path, limits):
    """The two-link arm with 0.5 N m actuators and 3 rad/s joints, commanded
    10 rad/s: with limits the command reaches the vendor at 3 rad/s and the
    plant takes at most 0.5 N m whatever the vendor asks (Drake's clamp of
    the actuation input); without, the vendor gets 10 rad/s and the plant
    its whole torque."""
    from pathlib import Path

    from pydrake.systems.analysis import Simulator
    text = (Path(__file__).parent / "data" / "two_link.urdf").read_text().replace('effort="100"', 'effort="0.5"')
    (tmp_path / "weak.urdf").write_text(text)
    robot = ClosedArchitectureRobot(load_plant(str(tmp_path / "weak.urdf")), vendor=dict(type="pi_velocity",
                                    K_P=[2.0], K_I=[1.0]), limits=limits, joint_sensors=False)
    context = robot.CreateDefaultContext()
    robot.GetInputPort("command").FixValue(context, [10.0, 10.0])
    Simulator(robot, context).AdvanceTo(0.05)
    plant, vendor = robot.plant(), robot.GetSubsystemByName("vendor")
    asked = vendor.GetOutputPort("torque").Eval(vendor.GetMyContextFromRoot(context))
    taken = plant.get_net_actuation_output_port().Eval(plant.GetMyContextFromRoot(context))
    command = vendor.GetInputPort("command").Eval(vendor.GetMyContextFromRoot(context))
    assert np.all(np.abs(asked) > 1.0)                   # the vendor asks for more than 0.5 N m
    if limits:
        np.testing.assert_array_equal(command, [3.0, 3.0])
        np.testing.assert_array_equal(np.abs(taken), [0.5, 0.5])
    else:
        np.testing.assert_array_equal(command, [10.0, 10.0])
        np.testing.assert_array_equal(taken, asked)
