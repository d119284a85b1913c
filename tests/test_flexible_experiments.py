"""Flexible-joint experiments (Sec. IV-C, Figs 18-20) in closed loop with the
adaptive outer loop."""
import dataclasses

import numpy as np
import pytest

from dynmod_drake.robot.flexible import recommended_simulator_config, vendor_loop_spectral_radius
from dynmod_drake.harness.runner import build, collect_logs, make_simulator, run, simulate
from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, load_scenario, variants

pytestmark = pytest.mark.slow


def _main(name):
    return variants(load_scenario(EXPERIMENTS_DIR / f"{name}.yaml"))[name]


def test_small_rotor_is_reported_diverged_and_why():
    """D_r halved at K_s = 1e6 diag[6, 3, 1]: the run is detected as diverged
    (not a crash, the log kept), and the reason is the vendor's own sampled
    loop on the motor: its growth factor per tick exceeds 1, while with the
    full rotor inertia it does not."""
    scn = _main("flexible_small_rotor")
    r = run(scn)
    assert r.metrics["diverged"] and r.metrics["diverged_at"] < 1.0
    assert len(r.log["t"]) >= 1 and r.log["t"][-1] <= r.metrics["diverged_at"] + 1e-9
    small = build(scn).robot
    full = build(_main("flexible_joint")).robot
    assert vendor_loop_spectral_radius(small) > 1.0 > vendor_loop_spectral_radius(full)


def test_the_load_to_rotor_inertia_ratio_is_the_papers():
    """The paper's load/rotor inertia ratio at joint 2, lambda_max(M0(0)) /
    D_r,2 = 79, from the model file: M0 the link-only mass matrix at q = 0
    (rotor inertia removed in one context) and D_r,2 the reflected rotor
    inertia the flexible robot gets at joint 2."""
    from dynmod_drake.models import load_plant
    scn = _main("flexible_joint")
    plant = load_plant(scn.robot.model)
    context = plant.CreateDefaultContext()
    M = plant.CalcMassMatrix(context)
    for i in plant.GetJointActuatorIndices():
        plant.get_joint_actuator(i).SetRotorInertia(context, 0.0)
    M0 = plant.CalcMassMatrix(context)
    D_r = scn.robot.flexible.rotor_inertia_scale * np.diag(M - M0)
    assert np.linalg.eigvalsh(M0).max() / D_r[1] == pytest.approx(79, abs=0.5)


def test_flexible_joint_tracks_comparably_to_the_rigid_arm(cached_run):
    flex, rigid = run(_main("flexible_joint")).metrics, cached_run(_main("joint_direct")).metrics
    assert not flex["diverged"]
    assert flex["max_error_last_5s"] < 0.1 * flex["max_error_first_5s"]
    assert flex["max_error_last_5s"] < 2.0 * rigid["max_error_last_5s"]


def _closed_loop(scn, duration, rigid_damping=None):
    scn.duration = duration
    built = build(scn)
    sim = make_simulator(scn, built)
    if rigid_damping is not None:      # rigid limit of eq. (72): B + B_r on each joint
        plant = built.robot.plant()
        ctx = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
        for i, name in enumerate(("joint1", "joint2", "joint3")):
            plant.GetJointByName(name).SetDamping(ctx, rigid_damping[i])
    simulate(sim, built, duration)
    return collect_logs(built, sim)["state"][:, :3]


def test_flexible_result_approaches_the_rigid_one_as_K_s_grows():
    """The closed loop (adaptive outer loop, main gains) over 3 s: the link
    trajectory approaches that of the rigid arm (damping B + B_r, its K_s ->
    infinity limit) as K_s grows."""
    base = _main("flexible_joint")
    rigid = dataclasses.replace(base, robot=dataclasses.replace(
        base.robot, flexible=dataclasses.replace(base.robot.flexible, stiffness=[])))
    q_rigid = _closed_loop(rigid, 3.0, rigid_damping=[0.20 + 0.30, 0.15 + 0.20, 0.10 + 0.15])
    D_r = np.array([0.6, 0.3, 0.1])
    diffs = []
    for scale in (1e4, 1e5, 1e6):
        K_s = scale * np.array([6.0, 3.0, 1.0])
        scn = dataclasses.replace(base, robot=dataclasses.replace(
            base.robot, flexible=dataclasses.replace(base.robot.flexible, stiffness=list(K_s))),
            simulator=recommended_simulator_config(K_s, D_r))
        diffs.append(np.abs(_closed_loop(scn, 3.0) - q_rigid).max())
    assert diffs[0] > diffs[1] > diffs[2]
    assert diffs[2] < 0.05 * diffs[0]
