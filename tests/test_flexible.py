"""Tests of dynmod_drake.robot.flexible: the flexible-joint robot (paper eq. (72)).

Oracles are independent of the diagram: a separately loaded arm3 plant with
its rotor inertia set to 0 in the context (M0, C q', g, joint damping B from
Drake's own calls) and the hand-written rotor equation; the rigid
ClosedArchitectureRobot for the K_s -> infinity limit.
"""
import math

import numpy as np
import pytest

from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from dynmod_drake.robot.flexible import (
    EXPLICIT_STEP_LIMITS,
    FlexibleJointRobot,
    fastest_mode,
    recommended_simulator_config,
    vendor_loop_spectral_radius,
)
from dynmod_drake.models import ARM3_SDF, load_plant
from dynmod_drake.robot.closed import ClosedArchitectureRobot

K = np.array([60.0, 30.0, 10.0])                 # motor gain
D_R = np.array([0.6, 0.3, 0.1])                  # arm3's rotor inertia
B_R = np.array([0.30, 0.20, 0.15])               # paper Sec. V-C
B_LINK = np.array([0.20, 0.15, 0.10])            # arm3's joint damping
SHAPE = np.array([6.0, 3.0, 1.0])                # K_s = k * diag[6, 3, 1]
Q0_PAPER = np.array([np.pi / 6, np.pi / 3, -5 * np.pi / 6])
M0_PAPER = np.array([[18.9058, 0, 0], [0, 18.9290, 9.4327], [0, 9.4327, 5.1205]])
# refinement tolerance on the link position (rad); the runs move ~0.06 rad
REFINE_TOL = 1e-6


def vendor(period=5e-4):
    return dict(type="pi_velocity", K_P=np.full(3, 30.0), K_I=np.full(3, 15.0), period=period)


def flexible(k, D_r=D_R, *, B_r=B_R, period=5e-4, task_frame=None):
    return FlexibleJointRobot(load_plant(ARM3_SDF), motor_gain=K, stiffness=k * SHAPE,
                              rotor_damping=B_r, rotor_inertia=D_r, vendor=vendor(period),
                              task_frame=task_frame)


def oracle_plant():
    """arm3 with rotor inertia 0 set in the context (not the default)."""
    plant = load_plant(ARM3_SDF)
    ctx = plant.CreateDefaultContext()
    for i in plant.GetJointActuatorIndices():
        plant.get_joint_actuator(i).SetRotorInertia(ctx, 0.0)
    return plant, ctx


def continuous_layout(robot, ctx):
    """Indices of q, v, theta, theta' in the robot's continuous state, found by
    writing distinct values into the subsystem contexts."""
    n = robot.n
    plant = robot.plant()
    pc = robot.GetMutableSubsystemContext(plant, ctx)
    plant.SetPositionsAndVelocities(pc, np.arange(1.0, 2 * n + 1))
    robot.GetMutableSubsystemContext(robot.rotor(), ctx).SetContinuousState(
        np.arange(2 * n + 1.0, 4 * n + 1))
    x = ctx.get_continuous_state_vector().CopyToVector()
    return [int(np.flatnonzero(x == v)[0]) for v in np.arange(1.0, 4 * n + 1)]


def hold_voltage(robot, ctx, u, q_c):
    """Write the vendor's held voltage u and command integral q_c."""
    v = robot.vendor()
    vc = robot.GetMutableSubsystemContext(v, ctx)
    core = v.GetSubsystemByName("pi_law")
    v.GetMutableSubsystemContext(core, vc).SetDiscreteState(np.concatenate([u, q_c]))


def simulate(robot, config, T, *, q0=np.zeros(3), command=np.zeros(3), log_period=1e-3,
             damping=None):
    """Run robot under a constant velocity command; return (t, link states)."""
    builder = DiagramBuilder()
    builder.AddNamedSystem("robot", robot)
    src = builder.AddSystem(ConstantVectorSource(np.asarray(command, float)))
    builder.Connect(src.get_output_port(), robot.GetInputPort("command"))
    log = LogVectorOutput(robot.GetOutputPort("state_measured"), builder, log_period)
    diagram = builder.Build()
    sim = Simulator(diagram)
    ApplySimulatorConfig(config, sim)
    ctx = sim.get_mutable_context()
    robot.set_initial_state(robot.GetMyMutableContextFromRoot(ctx), q0)
    if damping is not None:   # rigid reference: joint damping B + B_r
        plant = robot.plant()
        pc = plant.GetMyMutableContextFromRoot(ctx)
        for i, b in enumerate(damping):
            plant.GetJointByName(f"joint{i + 1}").SetDamping(pc, b)
    sim.Initialize()
    sim.AdvanceTo(T)
    data = log.FindLog(sim.get_context())
    return data.sample_times(), data.data().T


def refined(config, factor=10):
    return SimulatorConfig(integration_scheme=config.integration_scheme,
                           max_step_size=config.max_step_size / factor,
                           use_error_control=False, target_realtime_rate=0.0,
                           publish_every_time_step=False)


# ---------------------------------------------------------------------------
# structure
# ---------------------------------------------------------------------------
def test_ports_and_interface_match_the_rigid_robot():
    flex = flexible(1e6, task_frame="tool_tip")
    rigid = ClosedArchitectureRobot(load_plant(ARM3_SDF), motor_gain=K, vendor=vendor(),
                                    task_frame="tool_tip")
    names = lambda s, kind: [getattr(s, f"get_{kind}_port")(i).get_name()
                             for i in range(getattr(s, f"num_{kind}_ports")())]
    assert names(flex, "input") == names(rigid, "input") == ["command"]
    assert names(flex, "output") == names(rigid, "output")
    for port in ("position_measured", "velocity_measured", "state_measured", "x_measured"):
        assert flex.GetOutputPort(port).size() == rigid.GetOutputPort(port).size()
    assert flex.n == 3 and flex.vendor_type == "pi_velocity"
    truth = flex.hidden_truth()
    np.testing.assert_array_equal(truth["motor_gain"], K)
    np.testing.assert_array_equal(truth["stiffness"], 1e6 * SHAPE)
    np.testing.assert_array_equal(truth["rotor_damping"], B_R)


def test_pid_position_vendor_on_the_motor():
    """The PID position vendor (eq. (42)) also plugs onto the rotor state:
    held at q0 with command q0 and a preloaded spring, it stays put for
    0.1 s up to the gravity sag."""
    robot = FlexibleJointRobot(
        load_plant(ARM3_SDF), motor_gain=K, stiffness=1e6 * SHAPE, rotor_damping=B_R,
        vendor=dict(type="pid_position", K_D=np.full(3, 30.0), K_P=np.full(3, 15.0),
                    K_I=np.full(3, 10.0), period=5e-4))
    assert robot.vendor_type == "pid_position"
    cfg = recommended_simulator_config(1e6 * SHAPE, D_R)
    _, x = simulate(robot, cfg, 0.1, q0=Q0_PAPER, command=Q0_PAPER)
    assert np.all(np.isfinite(x)) and np.max(np.abs(x[:, :3] - Q0_PAPER)) < 0.05


def test_rotor_inertia_is_read_from_the_model_and_removed_from_the_plant():
    robot = FlexibleJointRobot(load_plant(ARM3_SDF), motor_gain=K, stiffness=1e6 * SHAPE,
                               rotor_damping=B_R, vendor=vendor())
    np.testing.assert_allclose(robot.hidden_truth()["rotor_inertia"], D_R, rtol=0, atol=1e-15)
    plant = robot.plant()
    M = plant.CalcMassMatrix(plant.CreateDefaultContext())
    np.testing.assert_allclose(M, M0_PAPER, atol=5e-5)          # docs/arm3_model.md
    oracle, octx = oracle_plant()
    for q in ([0.3, -0.7, 1.1], Q0_PAPER):
        ctx = plant.CreateDefaultContext()
        plant.SetPositions(ctx, q)
        oracle.SetPositions(octx, q)
        np.testing.assert_allclose(plant.CalcMassMatrix(ctx), oracle.CalcMassMatrix(octx),
                                   rtol=0, atol=1e-13)


def test_every_leaf_system_is_cpp():
    """No Python callback runs in the loop (task sensor off)."""
    def leaves(system):
        if isinstance(system, Diagram):
            for sub in system.GetSystems():
                yield from leaves(sub)
        else:
            yield system
    mods = {type(s).__module__ for s in leaves(flexible(1e6))}
    assert all(m.startswith("pydrake.") for m in mods), mods


def test_rejects_bad_arguments():
    with pytest.raises(ValueError, match="stiffness"):
        FlexibleJointRobot(load_plant(ARM3_SDF), motor_gain=K, stiffness=[1, -1, 1],
                           rotor_damping=B_R, vendor=vendor())
    with pytest.raises(ValueError, match="rotor_damping"):
        FlexibleJointRobot(load_plant(ARM3_SDF), motor_gain=K, stiffness=SHAPE,
                           rotor_damping=[0.1, 0.2], vendor=vendor())
    with pytest.raises(ValueError, match="vendor type"):
        FlexibleJointRobot(load_plant(ARM3_SDF), motor_gain=K, stiffness=SHAPE,
                           rotor_damping=B_R, vendor=dict(vendor(), type="torque"))


# ---------------------------------------------------------------------------
# 1. dynamics = eq. (72)
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("k", [1e4, 1e6, 1e8])
def test_derivatives_equal_eq72(k, rng):
    robot = flexible(k, D_R / 2 if k == 1e8 else D_R)
    truth = robot.hidden_truth()
    K_s, D_r, B_r = truth["stiffness"], truth["rotor_inertia"], truth["rotor_damping"]
    oracle, octx = oracle_plant()
    ctx = robot.CreateDefaultContext()
    layout = continuous_layout(robot, ctx)
    robot.GetInputPort("command").FixValue(ctx, rng.normal(size=3))   # no effect on derivatives
    for _ in range(5):
        q, v = rng.uniform(-np.pi, np.pi, 3), rng.normal(size=3)
        theta = q + rng.normal(scale=30.0, size=3) / K_s   # realistic deflection
        theta_dot = v + rng.normal(scale=0.1, size=3)
        u = rng.normal(scale=2.0, size=3)
        x = np.zeros(12)
        x[layout] = np.concatenate([q, v, theta, theta_dot])
        ctx.SetContinuousState(x)
        hold_voltage(robot, ctx, u, rng.normal(size=3))
        xdot = robot.EvalTimeDerivatives(ctx).CopyToVector()[layout]

        oracle.SetPositions(octx, q)
        oracle.SetVelocities(octx, v)
        M0 = oracle.CalcMassMatrix(octx)
        Cqdot = oracle.CalcBiasTerm(octx)
        g = -oracle.CalcGravityGeneralizedForces(octx)      # paper's g(q)
        B = np.array([oracle.GetJointByName(f"joint{i}").default_damping() for i in (1, 2, 3)])
        np.testing.assert_array_equal(B, B_LINK)
        spring = K_s * (theta - q)
        qdd = np.linalg.solve(M0, spring - Cqdot - B * v - g)
        thdd = (K * u - B_r * theta_dot - spring) / D_r
        expected = np.concatenate([v, qdd, theta_dot, thdd])
        # The diagram forms K_s theta - K_s q (C x + D w of the rotor
        # LinearSystem), the oracle K_s (theta - q): they differ by rounding
        # of K_s |theta| ~ 1e-16 K_s pi, amplified by D_r^-1 or M0^-1.
        amplify = max(np.max(1 / D_r), np.linalg.norm(np.linalg.inv(M0), 2))
        atol = 4e-16 * np.max(K_s) * np.pi * amplify
        np.testing.assert_allclose(xdot, expected, rtol=1e-12, atol=atol)


# ---------------------------------------------------------------------------
# 2. initial state
# ---------------------------------------------------------------------------
def test_static_preload_holds_the_link():
    """theta(0) = q0 + K_s^-1 g(q0): q''(0) = 0; the rotor feels -g(q0)
    (held voltage 0 before the first tick) and the first tick outputs
    u_0 = -K_I (theta(0) - q0) = -K_I K_s^-1 g(q0)."""
    robot = flexible(1e6)
    truth = robot.hidden_truth()
    K_s, D_r = truth["stiffness"], truth["rotor_inertia"]
    oracle, octx = oracle_plant()
    oracle.SetPositions(octx, Q0_PAPER)
    g = -oracle.CalcGravityGeneralizedForces(octx)
    assert np.max(np.abs(g)) > 10             # gravity matters at q0
    ctx = robot.CreateDefaultContext()
    layout = continuous_layout(robot, ctx)
    robot.GetInputPort("command").FixValue(ctx, np.zeros(3))
    robot.set_initial_state(ctx, Q0_PAPER)
    x = ctx.get_continuous_state_vector().CopyToVector()[layout]
    np.testing.assert_array_equal(x[:3], Q0_PAPER)
    np.testing.assert_allclose(x[6:9], Q0_PAPER + g / K_s, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(x[3:6], 0)
    np.testing.assert_array_equal(x[9:], 0)
    xdot = robot.EvalTimeDerivatives(ctx).CopyToVector()[layout]
    # q'' = M0^-1 (K_s (theta - q) - g): zero up to the rounding of theta (~1e-16 * K_s)
    np.testing.assert_allclose(xdot[3:6], 0, atol=1e-8)
    np.testing.assert_allclose(xdot[9:], -g / D_r, rtol=1e-8)
    np.testing.assert_allclose(robot.get_rotor_state(ctx), x[6:])
    # the first vendor tick
    vendor_sys = robot.vendor()
    ctx.SetDiscreteState(robot.EvalUniquePeriodicDiscreteUpdate(ctx))
    vc = robot.GetSubsystemContext(vendor_sys, ctx)
    np.testing.assert_allclose(vendor_sys.get_held_voltage(vc), -15.0 * g / K_s, rtol=1e-8)
    np.testing.assert_allclose(vendor_sys.get_command_position(vc), Q0_PAPER, rtol=0, atol=0)

    # without the preload the spring is relaxed and the link falls: q'' = -M0^-1 g
    robot.set_initial_state(ctx, Q0_PAPER, preload=False)
    xdot = robot.EvalTimeDerivatives(ctx).CopyToVector()[layout]
    np.testing.assert_allclose(xdot[3:6], -np.linalg.solve(oracle.CalcMassMatrix(octx), g),
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(xdot[9:], 0)


def test_the_springs_torque_is_not_clamped_at_the_motors_effort_limit():
    """The link plant's actuation input is the springs' torque, not a motor's:
    with 1 N m actuators (below the preload's g(q0), tens of N m) the
    preloaded link still starts at rest (Drake's plant clamps its actuation
    input at the actuators' effort limits; the robot's copy has none)."""
    plant = load_plant(ARM3_SDF)
    for i in plant.GetJointActuatorIndices():
        plant.get_mutable_joint_actuator(i).set_effort_limit(1.0)
    robot = FlexibleJointRobot(plant, motor_gain=K, stiffness=1e6 * SHAPE, rotor_damping=B_R, vendor=vendor())
    ctx = robot.CreateDefaultContext()
    robot.GetInputPort("command").FixValue(ctx, np.zeros(3))
    robot.set_initial_state(ctx, Q0_PAPER)
    xdot = robot.EvalTimeDerivatives(ctx).CopyToVector()[continuous_layout(robot, ctx)]
    np.testing.assert_allclose(xdot[3:6], 0, atol=1e-8)
    assert [plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices()] == [1.0] * 3


@pytest.mark.parametrize("limits", [True, False])
def test_the_motors_torque_is_clamped_at_its_effort_limit_unless_limits_are_off(limits):
    """The rotor's acceleration, D_r theta'' = K u - K_s (theta - q) - B_r theta'
    (eq. 72), with K u saturated at each actuator's effort limit (1 N m here,
    below the held voltages' K u of 6-18 N m), or not without limits."""
    plant = load_plant(ARM3_SDF)
    for i in plant.GetJointActuatorIndices():
        plant.get_mutable_joint_actuator(i).set_effort_limit(1.0)
    K_s = 1e6 * SHAPE
    robot = FlexibleJointRobot(plant, motor_gain=K, stiffness=K_s, rotor_damping=B_R, vendor=vendor(),
                               limits=limits)
    ctx = robot.CreateDefaultContext()
    layout = continuous_layout(robot, ctx)
    robot.GetInputPort("command").FixValue(ctx, np.zeros(3))
    robot.set_initial_state(ctx, Q0_PAPER, np.array([0.1, -0.2, 0.3]))
    u = np.array([0.1, -0.4, 1.8])
    hold_voltage(robot, ctx, u, Q0_PAPER)
    x = ctx.get_continuous_state_vector().CopyToVector()[layout]
    q, theta, theta_dot = x[:3], x[6:9], x[9:]
    torque = np.clip(K * u, -1.0, 1.0) if limits else K * u
    xdot = robot.EvalTimeDerivatives(ctx).CopyToVector()[layout]
    # up to the rounding of K_s (theta - q) (K_s ~ 1e6, theta ~ 1 rad: ~1e-10 N m, /D_r): the clamp moves
    # theta'' by 10-170 rad/s^2
    np.testing.assert_allclose(xdot[9:], (torque - K_s * (theta - q) - B_R * theta_dot) / D_R, rtol=0, atol=1e-8)
    assert np.all(np.abs(K * u) > 1.0)


def test_the_torque_limit_follows_each_joints_own_actuator_when_the_actuators_are_permuted(tmp_path):
    """The model's joints written in reverse order: Drake numbers the actuators
    in file order (joint3, joint2, joint1) and the velocities along the tree
    (joint1, joint2, joint3), so B_u is a permutation. Each joint gets its own
    effort limit (1, 2, 0.5 N m) and rotor inertia, so a mix-up of the two
    orders shows in the rotor accelerations (eq. 72)."""
    text = ARM3_SDF.read_text()
    blocks = {name: text[text.index(f'<joint name="{name}"'):text.index("</joint>", text.index(f'<joint name="{name}"'))
                         + len("</joint>")] for name in ("joint1", "joint2", "joint3")}
    limit = {"joint1": 1.0, "joint2": 2.0, "joint3": 0.5}
    reordered = text.replace(blocks["joint1"], "@1").replace(blocks["joint2"], "@2").replace(blocks["joint3"], "@3")
    for slot, name in (("@1", "joint3"), ("@2", "joint2"), ("@3", "joint1")):
        reordered = reordered.replace(slot, blocks[name].replace("<effort>1e6</effort>",
                                                                 f"<effort>{limit[name]}</effort>"))
    (tmp_path / "reversed.sdf").write_text(reordered)
    plant = load_plant(str(tmp_path / "reversed.sdf"))
    B_u = plant.MakeActuationMatrix()
    np.testing.assert_array_equal(B_u, np.eye(3)[::-1])          # actuator k drives joint 3 - k
    robot = FlexibleJointRobot(plant, motor_gain=K, stiffness=1e6 * SHAPE, rotor_damping=B_R, vendor=vendor())
    ctx = robot.CreateDefaultContext()
    layout = continuous_layout(robot, ctx)
    robot.GetInputPort("command").FixValue(ctx, np.zeros(3))
    robot.set_initial_state(ctx, Q0_PAPER, np.array([0.1, -0.2, 0.3]))
    u = np.array([0.1, -0.4, 1.8])           # K u = 6, -12, 18 N m: every joint at its limit
    hold_voltage(robot, ctx, u, Q0_PAPER)
    x = ctx.get_continuous_state_vector().CopyToVector()[layout]
    q, theta, theta_dot = x[:3], x[6:9], x[9:]
    effort = np.array([limit["joint1"], limit["joint2"], limit["joint3"]])      # joint order
    torque = np.clip(K * u, -effort, effort)
    xdot = robot.EvalTimeDerivatives(ctx).CopyToVector()[layout]
    np.testing.assert_allclose(xdot[9:], (torque - 1e6 * SHAPE * (theta - q) - B_R * theta_dot) / D_R,
                               rtol=0, atol=1e-8)
    # the springs' torque (joint order) reaches the plant's actuation input through B_u^-1
    np.testing.assert_allclose(robot.GetSubsystemByName("spring_to_actuators").D(), np.eye(3)[::-1])


def test_the_drives_velocity_limit_saturates_the_velocity_command(tmp_path):
    """Over a PI velocity vendor the command reaching the vendor is clamped at
    each joint's velocity limit (as on the rigid robot); without limits it is not."""
    limited = ARM3_SDF.read_text().replace("<limit><effort>1e6</effort></limit>",
                                          "<limit><effort>1e6</effort><velocity>0.5</velocity></limit>")
    assert limited.count("<velocity>0.5</velocity>") == 3          # arm3 (no mesh files)
    (tmp_path / "limited.sdf").write_text(limited)
    plant = load_plant(str(tmp_path / "limited.sdf"))
    for limits, expected in ((True, [0.5, -0.5, 0.2]), (False, [2.0, -3.0, 0.2])):
        robot = FlexibleJointRobot(plant, motor_gain=K, stiffness=1e6 * SHAPE, rotor_damping=B_R,
                                   vendor=vendor(), limits=limits)
        ctx = robot.CreateDefaultContext()
        robot.GetInputPort("command").FixValue(ctx, np.array([2.0, -3.0, 0.2]))
        vc = robot.GetSubsystemContext(robot.vendor(), ctx)
        np.testing.assert_array_equal(robot.vendor().GetInputPort("command").Eval(vc), expected)


def test_initial_velocity_moves_rotor_with_link():
    robot = flexible(1e4)
    ctx = robot.CreateDefaultContext()
    v0 = np.array([0.1, -0.2, 0.3])
    robot.set_initial_state(ctx, np.zeros(3), v0)
    np.testing.assert_array_equal(robot.get_rotor_state(ctx)[3:], v0)
    np.testing.assert_array_equal(robot.GetOutputPort("velocity_measured").Eval(ctx), v0)


# ---------------------------------------------------------------------------
# integration helpers
# ---------------------------------------------------------------------------
def linearized_frequencies(robot):
    """|eigenvalues| of the Jacobian of the robot's own time derivatives
    (central differences) at q = 0 at rest, the spring preloaded: the natural
    frequencies of the linearized link/spring/rotor system (the vendor's held
    voltage does not depend on the continuous state)."""
    ctx = robot.CreateDefaultContext()
    robot.GetInputPort("command").FixValue(ctx, np.zeros(3))
    robot.set_initial_state(ctx, np.zeros(3))
    x0 = ctx.get_continuous_state_vector().CopyToVector()
    eps = 1e-7
    A = np.zeros((x0.size, x0.size))
    for i in range(x0.size):
        for sign in (1.0, -1.0):
            ctx.SetContinuousState(x0 + sign * eps * np.eye(x0.size)[i])
            A[:, i] += sign * robot.EvalTimeDerivatives(ctx).CopyToVector() / (2 * eps)
    return np.abs(np.linalg.eigvals(A))


@pytest.mark.parametrize("k, D_r", [(1e6, D_R), (1e4, D_R), (1e8, D_R / 2)])
def test_fastest_mode_matches_the_linearization_at_q0(k, D_r):
    """At q = 0 the series-inertia formula is the highest frequency of the
    robot's own dynamics linearized there (case (a): 3772 rad/s; gravity's
    stiffness, which the formula leaves out, moves it by 3e-8 relative)."""
    w0 = fastest_mode(k * SHAPE, D_r, configurations=[np.zeros(3)])
    assert w0 == pytest.approx(linearized_frequencies(flexible(k, D_r)).max(), rel=1e-5)


def test_fastest_mode_is_a_max_over_configurations():
    """By default an estimate of the max over configurations: at least the
    best point of a 61 x 61 grid of (q2, q3) (arm3's link inertia does not
    depend on q1, the vertical axis: checked at q1 = 1), which random samples
    alone do not reach; omega scales as the square root of the spring scale."""
    grid = np.linspace(-np.pi, np.pi, 61)
    on_grid = [[0.0, a, b] for a in grid for b in grid]
    best = fastest_mode(1e6 * SHAPE, D_R, configurations=on_grid)
    turned = [[1.0, a, b] for _, a, b in on_grid]
    assert fastest_mode(1e6 * SHAPE, D_R, configurations=turned) == pytest.approx(best)
    assert fastest_mode(1e6 * SHAPE, D_R) >= best
    assert math.isclose(fastest_mode(1e8 * SHAPE, D_R / 2, configurations=[np.zeros(3)]),
                        math.sqrt(100) * fastest_mode(1e6 * SHAPE, D_R / 2, configurations=[np.zeros(3)]))


def test_recommended_config_steps():
    for k, D_r, hv in [(1e6, D_R, 5e-4), (1e4, D_R, 5e-4), (1e8, D_R / 2, 5e-5)]:
        cfg = recommended_simulator_config(k * SHAPE, D_r, vendor_period=hv)
        N = hv / cfg.max_step_size
        assert abs(N - round(N)) < 1e-9 and not cfg.use_error_control
        w = fastest_mode(k * SHAPE, D_r)
        assert w * cfg.max_step_size <= EXPLICIT_STEP_LIMITS["runge_kutta5"] + 1e-12
        assert round(N) == 1 or w * hv / (round(N) - 1) > EXPLICIT_STEP_LIMITS["runge_kutta5"]
    with pytest.raises(ValueError, match="scheme"):
        recommended_simulator_config(SHAPE, D_R, scheme="implicit_euler")


# ---------------------------------------------------------------------------
# 3. step refinement
# ---------------------------------------------------------------------------
def refinement_error(k, D_r, period, T):
    cfg = recommended_simulator_config(k * SHAPE, D_r, vendor_period=period)
    t1, x1 = simulate(flexible(k, D_r, period=period), cfg, T)
    t2, x2 = simulate(flexible(k, D_r, period=period), refined(cfg), T)
    assert len(t1) == len(t2) and np.all(np.isfinite(x1))
    motion = np.max(np.abs(x1[:, :3]))
    assert 0.003 < motion < 0.2                        # the arm sags under gravity, boundedly
    return np.max(np.abs(x1[:, :3] - x2[:, :3])), np.max(np.abs(x1[:, 3:] - x2[:, 3:]))


def test_step_refinement_case_a():
    """K_s = 1e6 diag[6,3,1], D_r = diag[0.6,0.3,0.1], vendor 0.5 ms, 0.3 s:
    the recommended step (RK5, 5 steps per tick) vs 10x finer."""
    eq, ev = refinement_error(1e6, D_R, 5e-4, 0.3)
    assert eq < REFINE_TOL and ev < 1e-4, (eq, ev)


@pytest.mark.slow
def test_step_refinement_case_d():
    """K_s = 1e8 diag[6,3,1], D_r halved, vendor at 0.05 ms (the paper's step;
    at 0.5 ms this case is unstable, see below), 0.1 s."""
    eq, ev = refinement_error(1e8, D_R / 2, 5e-5, 0.1)
    assert eq < REFINE_TOL and ev < 1e-4, (eq, ev)


# ---------------------------------------------------------------------------
# sampled-data stability of the vendor loop on the motor
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("k, D_r, period, unstable", [
    (1e6, D_R, 5e-4, False),          # (a)
    (1e4, D_R, 5e-4, False),          # (b)
    (1e6, D_R / 2, 5e-4, True),       # (c): rho = 2.31 per tick
    (1e8, D_R / 2, 5e-4, True),       # (d): rho = 1.035 per tick
    (1e8, D_R, 5e-4, True),           # stiffer spring, full rotor: rho = 1.016
    (1e6, D_R / 2, 5e-5, False),      # (c) with a 0.05 ms vendor
    (1e8, D_R / 2, 5e-5, False),      # (d) with a 0.05 ms vendor
])
def test_vendor_loop_spectral_radius(k, D_r, period, unstable):
    rho = vendor_loop_spectral_radius(flexible(k, D_r, period=period))
    assert (rho > 1.01) if unstable else (1 - 1e-3 < rho < 1), rho


def test_case_c_diverges_with_a_half_ms_vendor_and_not_with_a_fast_one():
    """The divergence is the sampled-data loop, not the integrator: the same
    fine RK5 step (omega_max h < 0.1) for both, 8.5 ms (the 0.5 ms vendor's
    run reaches NaN at about 9 ms: nothing clamps the springs' torque)."""
    def peak_speed(period):
        cfg = SimulatorConfig(integration_scheme="runge_kutta5", max_step_size=1.25e-5,
                              use_error_control=False, publish_every_time_step=False)
        _, x = simulate(flexible(1e6, D_R / 2, period=period), cfg, 0.0085)
        return np.max(np.abs(x[:, 3:]))
    assert peak_speed(5e-4) > 10.0       # rad/s: the arm is thrown around
    assert peak_speed(5e-5) < 0.1        # gravity sag only


def test_dissipative_integrator_hides_the_case_d_instability():
    """Case (d) with a 0.5 ms vendor: RK5 at the recommended step (44 steps
    per tick, omega_max h < 1) exceeds 1 rad/s after ~0.19 s as the spectral radius
    1.035 predicts; radau3 at one step per tick damps the aliased spring mode
    numerically and shows a smooth, stable (wrong) run."""
    robot = lambda: flexible(1e8, D_R / 2, period=5e-4)
    cfg = recommended_simulator_config(1e8 * SHAPE, D_R / 2, vendor_period=5e-4)
    assert round(5e-4 / cfg.max_step_size) == 44
    _, x = simulate(robot(), cfg, 0.25)
    assert np.max(np.abs(x[:, 3:])) > 1.0
    radau = SimulatorConfig(integration_scheme="radau3", max_step_size=5e-4,
                            use_error_control=False, publish_every_time_step=False)
    _, x = simulate(robot(), radau, 0.25)
    assert np.max(np.abs(x[:, 3:])) < 0.1


# ---------------------------------------------------------------------------
# 4. K_s -> infinity gives the rigid robot
# ---------------------------------------------------------------------------
@pytest.mark.slow
def test_approaches_the_rigid_robot_as_stiffness_grows():
    """Constant velocity command from the paper's q0, 0.2 s, vendor at
    0.05 ms for both robots (at 0.5 ms the K_s = 1e8 flexible loop is
    sampled-data unstable, rho = 1.016). The rigid arm3 has the rotor
    inertia D_r on the diagonal of M and joint damping B + B_r, which is
    the K_s -> infinity limit of eq. (72)."""
    period, T = 5e-5, 0.2
    command = np.array([0.2, -0.3, 0.4])
    fine = recommended_simulator_config(1e8 * SHAPE, D_R, vendor_period=period)
    rigid = ClosedArchitectureRobot(load_plant(ARM3_SDF), motor_gain=K, vendor=vendor(period))
    t_r, x_r = simulate(rigid, fine, T, q0=Q0_PAPER, command=command, damping=B_LINK + B_R)
    diffs = []
    for k in (1e4, 1e6, 1e8):
        cfg = recommended_simulator_config(k * SHAPE, D_R, vendor_period=period)
        t_f, x_f = simulate(flexible(k, period=period), cfg, T, q0=Q0_PAPER, command=command)
        assert len(t_f) == len(t_r)
        diffs.append(np.max(np.abs(x_f[:, :3] - x_r[:, :3])))
    # the arm really moves ...
    assert np.max(np.abs(x_r[-1, :3] - Q0_PAPER)) > 0.04
    # ... and the flexible run converges to the rigid one, roughly as 1/K_s
    assert diffs[0] > diffs[1] > diffs[2], diffs
    assert diffs[0] / diffs[1] > 20 and diffs[1] / diffs[2] > 20, diffs
    assert diffs[2] < 1e-6, diffs
