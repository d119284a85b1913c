"""models/arm3.sdf against the numbers the paper prints (Sec. V-A, V-C)."""
import numpy as np
from pydrake.multibody.tree import JointActuatorIndex

Q0 = np.array([np.pi / 6, np.pi / 3, -5 * np.pi / 6])
M0_PAPER = np.array([[18.9058, 0, 0], [0, 18.9290, 9.4327], [0, 9.4327, 5.1205]])
D_R = np.diag([0.6, 0.3, 0.1])


def test_tool_tip_at_q0(arm3):
    ctx = arm3.CreateDefaultContext()
    arm3.SetPositions(ctx, Q0)
    x = arm3.GetFrameByName("tool_tip").CalcPoseInWorld(ctx).translation()
    np.testing.assert_allclose(x, [-0.7500, 1.2990, 0.5196], atol=5e-5)


def test_mass_matrix_without_and_with_rotor_inertia(arm3):
    ctx = arm3.CreateDefaultContext()
    arm3.SetPositions(ctx, np.zeros(3))
    M = arm3.CalcMassMatrix(ctx)
    for i in range(arm3.num_actuators()):
        arm3.get_joint_actuator(JointActuatorIndex(i)).SetRotorInertia(ctx, 0.0)
    M0 = arm3.CalcMassMatrix(ctx)
    np.testing.assert_allclose(M0, M0_PAPER, atol=5e-5)
    np.testing.assert_allclose(np.linalg.eigvalsh(M0), [0.3352, 18.9058, 23.7143], atol=5e-5)
    np.testing.assert_allclose(M, M0 + D_R, atol=1e-12)


def test_damping_and_forward_kinematics_formula(arm3, rng):
    ctx = arm3.CreateDefaultContext()
    damping = [arm3.GetJointByName(f"joint{i}").GetDampingVector(ctx)[0] for i in (1, 2, 3)]
    np.testing.assert_allclose(damping, [0.20, 0.15, 0.10])
    delta, l1, l2, l3, lE = np.pi / 6, 1.8, 1.8, 1.8, 1.2
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, 3)
        arm3.SetPositions(ctx, q)
        x = arm3.GetFrameByName("tool_tip").CalcPoseInWorld(ctx).translation()
        q23 = q[1] + q[2]
        r = l2 * np.cos(q[1]) + l3 * np.cos(q23) + lE * np.cos(q23 + delta)
        z = l1 + l2 * np.sin(q[1]) + l3 * np.sin(q23) + lE * np.sin(q23 + delta)
        np.testing.assert_allclose(x, [-r * np.sin(q[0]), r * np.cos(q[0]), z], atol=1e-12)
