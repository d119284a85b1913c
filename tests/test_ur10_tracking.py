"""The simulated UR10 of paper Sec. VI: reduced model, friction, jittered
outer loop, and the tracking experiment."""
import numpy as np
import pytest

from dynmod_drake.models import load_plant
from dynmod_drake.harness.runner import run, run_many
from dynmod_drake.control.schedule import TickSchedule
from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, load_scenario, variants

HELD = {"wrist_1_joint": 0.0, "wrist_2_joint": -1.57, "wrist_3_joint": 0.0}


def test_reduced_model_matches_the_full_model_with_joints_held(ur10, rng):
    red = load_plant("models/ur10.urdf", held_joints=HELD)
    assert red.num_positions() == 3 and red.num_actuators() == 3
    cf, cr = ur10.CreateDefaultContext(), red.CreateDefaultContext()
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 3)
        ur10.SetPositions(cf, np.r_[q, 0.0, -1.57, 0.0])
        red.SetPositions(cr, q)
        np.testing.assert_allclose(red.GetFrameByName("tool0").CalcPoseInWorld(cr).GetAsMatrix4(),
                                   ur10.GetFrameByName("tool0").CalcPoseInWorld(cf).GetAsMatrix4(), atol=1e-12)
        # the link inertia of the moving joints: the full model's block, plus nothing else
        np.testing.assert_allclose(red.CalcMassMatrix(cr), ur10.CalcMassMatrix(cf)[:3, :3], atol=1e-10)
        np.testing.assert_allclose(red.CalcGravityGeneralizedForces(cr),
                                   ur10.CalcGravityGeneralizedForces(cf)[:3], atol=1e-10)
    with pytest.raises(ValueError, match="cannot hold"):
        load_plant("models/ur10.urdf", held_joints={"nope": 0.0})


def test_jittered_schedule(rng):
    s = TickSchedule(period=0.2, jitter=0.1, seed=3)
    t = s.times(100.0)
    d = np.diff(t)
    assert np.all(d >= 0.18 - 1e-9) and np.all(d <= 0.22 + 1e-9)
    assert np.std(d) > 0.005 and abs(np.mean(d) - 0.2) < 0.005
    # the j-th interval is the j-th draw of default_rng(seed).uniform(-jitter, jitter), on the grid
    draws = np.random.default_rng(3).uniform(-0.1, 0.1, size=20)
    np.testing.assert_allclose(d[:20], np.maximum(1, np.round(0.2 * (1 + draws) / s.grid)) * s.grid, rtol=1e-12)
    for j in range(20):
        assert s.interval_counts(j) * s.grid == pytest.approx(d[j])
    np.testing.assert_array_equal(TickSchedule(period=0.2, jitter=0.1, seed=3).times(100.0), t)
    assert not np.array_equal(TickSchedule(period=0.2, jitter=0.1, seed=4).times(100.0)[:20], t[:20])
    assert s.times(100.0, seed=4)[:20] == pytest.approx(TickSchedule(period=0.2, jitter=0.1, seed=4).times(100.0)[:20])


@pytest.mark.slow
def test_ur10_tracking_runs_both_controllers():
    """Both controllers (and the kinematic one with the q_r of eq. 45, and
    on an ideal inner loop) track the circle on the simulated UR10 without
    diverging, with bounded estimates. (The paper's claim that the proposed
    controller is clearly better does NOT hold over these 20 s on this
    simulated UR10: the two are level. See docs/ur10_tracking.md and the
    long runs below. The ratio is
    reported, not asserted.)"""
    runs = {k: run(v) for k, v in variants(load_scenario(EXPERIMENTS_DIR / "ur10_tracking.yaml")).items()
            if k in ("ur10_tracking", "ur10_tracking_kinematic", "ur10_tracking_kinematic_eq45",
                     "ur10_tracking_kinematic_ideal")}
    for r in runs.values():
        assert not r.metrics["diverged"]
        t, e = r.log["t"], np.linalg.norm(r.log["error"], axis=1)
        assert np.sqrt(np.mean(e[t > 2 * np.pi] ** 2)) < 0.05        # within 5 cm of a 10 cm circle
    # The explanation in docs/ur10_tracking.md: most of the kinematic
    # controller's error is the outer loop's own sampling, i.e. it stays on an ideal inner loop
    # (q = the vendor's reference), and the simulated vendor adds the smaller part.
    rms = {k: r.metrics["rms_error_after_first_period"] for k, r in runs.items()}
    assert 0.5 * rms["ur10_tracking_kinematic"] < rms["ur10_tracking_kinematic_ideal"] < rms["ur10_tracking_kinematic"]
    a = runs["ur10_tracking"].log
    for key in ("w_hat", "w_P_hat", "w_I_hat", "a_d_hat"):
        assert np.all(np.isfinite(a[key]))
    assert np.all(a["w_P_hat"] > 0) and np.all(a["w_I_hat"] > 0)
    # the outer loop really ran on the jittered schedule: q_c changes at irregular intervals
    changes = a["t"][1:][np.any(np.diff(a["q_c"], axis=0) != 0, axis=1)]
    gaps = np.diff(changes)
    assert gaps.min() < 0.2 - 0.005 and gaps.max() > 0.2 + 0.005


def sampled_data_index(scn, log):
    """T Lambda tau_hat^2 along a run (docs/sampled_data.md), its largest
    joint at each sample."""
    tau = log["tau_hat"]
    return scn.schedule.period * scn.gains.Lambda[0] * np.max(tau ** 2, axis=1, initial=0.0, where=np.isfinite(tau))


@pytest.mark.slow
def test_ur10_long_run_improves_then_bursts():
    """Over the first 100 s of experiments/ur10_tracking.yaml's runs _long and
    _kinematic_long (120 s) the paper's gains at about 0.2 s do what the paper
    claims for a while: in some period of the circle the proposed controller's
    RMS error is well below the kinematic controller's in the same period.
    They are not stable for ever: the estimates keep adapting on the
    sampling's residual error until the sampled-data index T Lambda tau_hat^2
    (docs/sampled_data.md), below 2 for the first minute, passes 2; the index
    predicts what follows: no divergence before it passes 2, and after it the
    error grows past anything of the 20 s before."""
    runs = variants(load_scenario(EXPERIMENTS_DIR / "ur10_tracking.yaml"))
    prop, kin = run_many([(EXPERIMENTS_DIR / "ur10_tracking.yaml", name, 100.0) for name in
                          ("ur10_tracking_long", "ur10_tracking_kinematic_long")])
    assert not kin.metrics["diverged"]
    p, k = prop.metrics["rms_error_per_period"], kin.metrics["rms_error_per_period"]
    ratios = [a / b for a, b in zip(p[1:], k[1:])]
    assert len(ratios) >= 5 and min(ratios) < 0.7
    t, index = prop.log["t"], sampled_data_index(runs["ur10_tracking_long"], prop.log)
    assert np.all(index[t < 60.0] < 2.0) and np.any(index > 2.0)
    crossed = t[np.argmax(index > 2.0)]
    if prop.metrics["diverged"]:
        assert crossed < prop.metrics["diverged_at"]
    e = np.linalg.norm(prop.log["error"], axis=1)
    before, after = e[(t > crossed - 20.0) & (t <= crossed)], e[t > crossed]
    assert after.size and after.max() > before.max()


@pytest.mark.slow
def test_ur10_periodic_run_wins_for_minutes_once_adapted():
    """With an exactly periodic 0.2 s outer loop (the runs _long_periodic and
    _kinematic_long_periodic, their first 130 s) the paper's claim holds for
    minutes: after the first minute of adaptation and while the sampled-data
    index T Lambda tau_hat^2 (docs/sampled_data.md) stays below 2, the
    proposed controller is more accurate than the kinematic one in most
    periods of the circle, and over them as a whole. (The runs' later
    drift and divergence, after the index has passed 2, is the claim of
    test_ur10_long_run_improves_then_bursts, with jitter, where it comes
    sooner.)"""
    runs = variants(load_scenario(EXPERIMENTS_DIR / "ur10_tracking.yaml"))
    prop, kin = run_many([(EXPERIMENTS_DIR / "ur10_tracking.yaml", name, 130.0) for name in
                          ("ur10_tracking_long_periodic", "ur10_tracking_kinematic_long_periodic")])
    assert not kin.metrics["diverged"]
    t, index = prop.log["t"], sampled_data_index(runs["ur10_tracking_long_periodic"], prop.log)
    crossed = t[np.argmax(index >= 2.0)] if np.any(index >= 2.0) else np.inf
    period = runs["ur10_tracking_long_periodic"].desired.period()
    p, k = prop.metrics["rms_error_per_period"], kin.metrics["rms_error_per_period"]
    adapted = [i for i in range(min(len(p), len(k))) if i * period >= 60.0 and (i + 1) * period <= crossed]
    assert len(adapted) >= 10                                      # minutes of it
    ratios = np.array([p[i] / k[i] for i in adapted])
    assert np.median(ratios) < 1.0 and np.mean(ratios) < 1.0


@pytest.mark.parametrize("delay", [0, 7])
def test_ideal_inner_loop_follows_the_vendors_own_reference(ur10, rng, delay):
    """IdealInnerLoopRobot's q is the r of PIDPositionVendor("interpolate")
    driven by the same position commands, with the same command delay (the
    vendor itself is the oracle), and q' = (c_k - c_{k-N}) / T_c of the
    delayed command."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial
    from dynmod_drake.models import load_plant
    from dynmod_drake.robot.closed import IdealInnerLoopRobot
    from dynmod_drake.robot.vendor import PIDPositionVendor

    h, Tc, q0 = 0.0005, 0.2, np.array([0.1, -0.2, 0.3])
    plant = load_plant("models/ur10.urdf", held_joints=HELD)
    breaks = np.arange(0.0, 1.21, 0.2)
    values = q0[:, None] + np.cumsum(rng.normal(scale=0.1, size=(3, breaks.size)), axis=1)
    b = DiagramBuilder()
    command = b.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(breaks, values)))
    ideal = b.AddSystem(IdealInnerLoopRobot(plant, period=h, command_period=Tc, command_delay_steps=delay,
                                            task_frame="tool0"))
    vendor = b.AddSystem(PIDPositionVendor(K_D=[1.0] * 3, K_P=[1.0] * 3, K_I=[1.0] * 3, period=h,
                                           velocity_reference="interpolate", command_period=Tc,
                                           command_delay_steps=delay))
    b.Connect(command.get_output_port(), ideal.GetInputPort("command"))
    b.Connect(command.get_output_port(), vendor.GetInputPort("command"))
    b.Connect(b.AddSystem(ConstantVectorSource(np.zeros(6))).get_output_port(),
              vendor.GetInputPort("measured_state"))
    diagram = b.Build()
    sim = Simulator(diagram)
    root = sim.get_mutable_context()
    ideal.set_initial_state(ideal.GetMyMutableContextFromRoot(root), q0)
    vendor.set_initial_command_position(root, q0)
    moved = 0.0
    zoh = PiecewisePolynomial.ZeroOrderHold(breaks, values)
    for t in np.arange(0.0125, 1.0, 0.05):                # away from the command breaks
        sim.AdvanceTo(t)
        ictx = ideal.GetMyContextFromRoot(root)
        q = ideal.GetOutputPort("position_measured").Eval(ictx)
        np.testing.assert_allclose(q, vendor.get_reference_position(root), rtol=0, atol=1e-12)
        held = lambda s: q0 if s < 0 else zoh.value(s)[:, 0]    # the delays start full of q(0)
        c, c_old = held(t - delay * h), held(t - delay * h - Tc)
        np.testing.assert_allclose(ideal.GetOutputPort("velocity_measured").Eval(ictx), (c - c_old) / Tc,
                                   atol=1e-9)
        moved = max(moved, float(np.abs(q - q0).max()))
    assert moved > 0.05                                  # the commands did move it


def test_ideal_inner_loop_needs_an_interpolating_position_vendor():
    from dynmod_drake.harness.runner import build
    scn = variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))["joint_direct_kinematic"]
    scn.robot.ideal_inner_loop = True                 # joint_direct: a PI velocity vendor
    with pytest.raises(ValueError, match="interpolate"):
        build(scn)


@pytest.mark.parametrize("vendor_type", ["pid_position", "pi_velocity"])
def test_robot_can_start_holding_its_pose(vendor_type):
    """robot.start_holding: the vendor starts in the state that holds q0
    against gravity (a real robot at rest under its own controller), so at
    rest with a constant command the arm does not move; without it the arm
    first sags under gravity."""
    from pydrake.multibody.tree import MultibodyForces
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource
    from dynmod_drake.robot.closed import ClosedArchitectureRobot

    q0 = np.array([-1.118043, -1.174266, 1.336666])
    K = np.array([13.58, 14.30, 11.37])
    if vendor_type == "pid_position":
        vendor = dict(type="pid_position", K_D=[40.0] * 3, K_P=[500.0] * 3, K_I=[200.0] * 3,
                      velocity_reference="interpolate", command_period=0.2)
        command = q0
    else:
        vendor = dict(type="pi_velocity", K_P=[40.0] * 3, K_I=[200.0] * 3)
        command = np.zeros(3)

    def drift(holding):
        plant = load_plant("models/ur10.urdf", held_joints=HELD)
        # the oracle: the torque that holds q0 at rest is the inverse dynamics at v = v' = 0
        ctx = plant.CreateDefaultContext()
        plant.SetPositions(ctx, q0)
        forces = MultibodyForces(plant)
        plant.CalcForceElementsContribution(ctx, forces)       # gravity (and nothing else at rest)
        hold_torque = plant.CalcInverseDynamics(ctx, np.zeros(3), forces)
        b = DiagramBuilder()
        robot = b.AddSystem(ClosedArchitectureRobot(plant, motor_gain=K, vendor=vendor,
                                                    coulomb=[14.0, 17.0, 9.4]))
        src = b.AddSystem(ConstantVectorSource(command))
        b.Connect(src.get_output_port(), robot.GetInputPort("command"))
        sim = Simulator(b.Build())
        root = sim.get_mutable_context()
        robot.set_initial_state(robot.GetMyMutableContextFromRoot(root), q0, holding=holding)
        vctx = robot._vendor.GetMyContextFromRoot(root)
        if holding:
            np.testing.assert_allclose(K * robot._vendor.get_held_voltage(vctx), hold_torque, rtol=1e-9)
        sim.AdvanceTo(0.5)
        q = robot.GetOutputPort("position_measured").Eval(robot.GetMyContextFromRoot(root))
        return np.max(np.abs(q - q0))

    assert drift(True) < 1e-9
    assert drift(False) > 1e-3
    # a vendor that cannot hold q0 (voltage limit below the holding voltage) is warned about
    vendor["voltage_limit"] = 1.0
    with pytest.warns(RuntimeWarning, match="cannot hold q0"):
        assert drift(True) > 1e-3
    robot = ClosedArchitectureRobot(load_plant("models/ur10.urdf", held_joints=HELD), motor_gain=K,
                                    vendor=vendor)
    with pytest.raises(ValueError, match="at rest"):
        robot.set_initial_state(robot.CreateDefaultContext(), q0, [0.1, 0.0, 0.0], holding=True)


def test_the_ur10_scenario_starts_holding():
    """runner.make_simulator passes robot.start_holding on: the UR10
    scenario's vendor starts with K u = g(q0) (the plant's inverse dynamics
    at rest), a scenario without it at u = 0."""
    from pydrake.multibody.tree import MultibodyForces
    from dynmod_drake.harness import runner

    for holding in (True, False):
        scn = variants(load_scenario(EXPERIMENTS_DIR / "ur10_tracking.yaml"))["ur10_tracking"]
        assert scn.robot.start_holding
        scn.robot.start_holding = holding
        built = runner.build(scn)
        sim = runner.make_simulator(scn, built)
        robot = built.robot
        rctx = robot.GetMyContextFromRoot(sim.get_context())
        plant = robot.plant()
        pctx = robot.GetSubsystemContext(plant, rctx)
        forces = MultibodyForces(plant)
        plant.CalcForceElementsContribution(pctx, forces)
        hold = plant.CalcInverseDynamics(pctx, np.zeros(3), forces)
        u = robot._vendor.get_held_voltage(robot._vendor.GetMyContextFromRoot(sim.get_context()))
        K = robot.hidden_truth()["motor_gain"]
        np.testing.assert_allclose(K * u, hold if holding else 0.0, rtol=1e-9, atol=1e-12)
