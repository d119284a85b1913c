"""Oracle tests of the regressors against the plant's own dynamics and kinematics."""
import os

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces

from dynmod_drake.control.kinematics import Arm3Kinematics
from dynmod_drake.models import PlantKinematics
from dynmod_drake.control.regressors import DynamicRegressor


def plant_side(plant, q, v, zeta, zeta_dot):
    """M zeta' + C(q, v) zeta + B zeta + g from Drake (C the Christoffel form,
    from the bias term by polarization), the independent oracle."""
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    M = plant.CalcMassMatrix(ctx)
    g = -plant.CalcGravityGeneralizedForces(ctx)
    plant.SetVelocities(ctx, v + zeta)
    c_plus = plant.CalcBiasTerm(ctx)
    plant.SetVelocities(ctx, v - zeta)
    c_minus = plant.CalcBiasTerm(ctx)
    B = np.zeros(plant.num_velocities())
    for index in plant.GetJointIndices():
        j = plant.get_joint(index)
        if j.num_velocities():
            B[j.velocity_start():j.velocity_start() + j.num_velocities()] = j.GetDampingVector(ctx)
    return M @ zeta_dot + (c_plus - c_minus) / 4 + B * zeta + g


@pytest.mark.parametrize("model", ["arm3", "ur10"])
def test_Yd_times_a_d_equals_plant_dynamics(model, request, rng):
    plant = request.getfixturevalue(model)
    Y = DynamicRegressor(plant)
    n = plant.num_velocities()
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, n)
        v, zeta, zeta_dot = rng.normal(size=(3, n))
        expected = plant_side(plant, q, v, zeta, zeta_dot)
        scale = max(1.0, np.abs(expected).max())
        np.testing.assert_allclose(Y(q, v, zeta, zeta_dot) @ Y.a_true, expected, atol=1e-10 * scale)
        np.testing.assert_allclose(Y.full(q, v, zeta, zeta_dot) @ Y.a_true_full, expected,
                                   atol=1e-10 * scale)


def test_Yd_reduces_to_inverse_dynamics_when_zeta_is_v(arm3, rng):
    """With zeta = q', zeta' = q'', Y_d a_d is Drake's inverse dynamics plus
    gravity and damping."""
    Y = DynamicRegressor(arm3)
    ctx = arm3.CreateDefaultContext()
    forces = MultibodyForces(arm3)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 3)
        v, vd = rng.normal(size=(2, 3))
        arm3.SetPositions(ctx, q)
        arm3.SetVelocities(ctx, v)
        arm3.CalcForceElementsContribution(ctx, forces)
        tau = arm3.CalcInverseDynamics(ctx, vd, forces)
        np.testing.assert_allclose(Y(q, v, v, vd) @ Y.a_true, tau, atol=1e-10)


@pytest.mark.parametrize("model", ["arm3", "ur10"])
def test_christoffel_C_makes_Mdot_minus_2C_skew(model, request, rng):
    plant = request.getfixturevalue(model)
    Y = DynamicRegressor(plant)
    n = plant.num_velocities()
    ctx = plant.CreateDefaultContext()
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, n)
        v = rng.normal(size=n)
        # C(q, v) column by column from the regressor: Y(q, v, e_j, 0) a - Y(q, 0, e_j, 0) a
        # (the second term removes g and B e_j).
        C = np.zeros((n, n))
        for j in range(n):
            e = np.eye(n)[j]
            C[:, j] = (Y(q, v, e, np.zeros(n)) - Y(q, np.zeros(n), e, np.zeros(n))) @ Y.a_true
        h = 1e-6
        plant.SetPositions(ctx, q + h * v)
        Mp = plant.CalcMassMatrix(ctx)
        plant.SetPositions(ctx, q - h * v)
        Mm = plant.CalcMassMatrix(ctx)
        Mdot = (Mp - Mm) / (2 * h)
        S = Mdot - 2 * C
        np.testing.assert_allclose(S, -S.T, atol=1e-6 * max(1.0, np.abs(Mdot).max()))
        # and C q' is the plant's bias term
        plant.SetPositions(ctx, q)
        plant.SetVelocities(ctx, v)
        np.testing.assert_allclose(C @ v, plant.CalcBiasTerm(ctx), atol=1e-9 * max(1, np.abs(C).max()))


def test_base_parameter_set(arm3, ur10, rng):
    """The full set is 10 inertial parameters of every body but the world
    (mass, first moments, rotational inertia) and a rotor inertia and a
    damping of every moving joint; the kept columns are independent and fewer."""
    for plant in (arm3, ur10):
        Y = DynamicRegressor(plant)
        n = plant.num_velocities()
        assert Y.num_full == 10 * (plant.num_bodies() - 1) + 2 * n        # arm3: 4 * 10 + 6
        assert Y.num_params < Y.num_full
        Ys = np.vstack([Y(*(rng.uniform(-3, 3, n), *rng.normal(size=(3, n)))) for _ in range(30)])
        assert np.linalg.matrix_rank(Ys) == Y.num_params      # the kept columns are independent
        assert len(Y.names) == Y.num_params == Y.a_true.size
    assert DynamicRegressor(arm3).num_params == 19             # 16 inertial (with rotor) + 3 damping


@pytest.mark.skipif((os.cpu_count() or 1) < 2,
                    reason="one core: OpenBLAS runs one thread whatever it is asked")
def test_the_base_parameters_and_the_sized_gains_do_not_depend_on_the_blas_threads(ur10):
    """A process of two BLAS threads (the command's own, --jobs 1) and a Dask worker of one
    compute the same bits: they enter the run and its identity (config_hash)."""
    from threadpoolctl import threadpool_limits
    from dynmod_drake.control.sizing import size_gains
    from dynmod_drake.control.trajectories import swing
    got = []
    for threads in (1, 2, 1):
        with threadpool_limits(limits=threads, user_api="blas"):
            Y = DynamicRegressor(ur10)
            fields, _ = size_gains(regressor=Y, desired=swing(np.zeros(6)), period=0.02)
        got.append((Y.a_true.tobytes(), Y.base_map.tobytes(), repr(fields)))
    assert got[0] == got[1] == got[2]


@pytest.mark.parametrize("model", ["arm3", "ur10"])
def test_base_regressor_is_the_folded_full_regressor(model, request, rng):
    """The base regressor is the kept columns of full(), and full() = Y base_map
    (Y_dropped = Y_kept beta), with and without Coulomb columns; every call
    returns a new array."""
    plant = request.getfixturevalue(model)
    n = plant.num_velocities()
    for coulomb in (False, True):
        Y = DynamicRegressor(plant, coulomb=coulomb, coulomb_true=np.ones(n) if coulomb else None)
        kept = [Y.full_names.index(name.rstrip("*")) for name in Y.names]
        previous = None
        for _ in range(10):
            s = (rng.uniform(-np.pi, np.pi, n), *rng.normal(size=(3, n)))
            Yb, Yf = Y(*s), Y.full(*s)
            assert Yb.shape == (n, Y.num_params) and Yf.shape == (n, Y.num_full)
            scale = max(1.0, np.abs(Yf).max())
            np.testing.assert_allclose(Yb, Yf[:, kept], rtol=0, atol=1e-13 * scale)
            np.testing.assert_allclose(Yb @ Y.base_map, Yf, rtol=0, atol=1e-9 * scale)
            if previous is not None:
                assert not np.shares_memory(Yb, previous)
            previous = Yb


def svd_rank_scan(plant, rng, samples=40):
    """The base set by a greedy rank scan with numpy's SVD: the full columns at
    random states, those of bodies with mass first (a massless helper body is
    folded into its link, not the other way round), each kept iff it raises
    the rank of the kept ones (numerically zero columns never); a kept
    parameter is marked * iff the least-squares fit of the dropped columns on
    the kept ones gives it a nonzero coefficient."""
    Y = DynamicRegressor(plant, base=False)
    n = plant.num_velocities()
    Ys = np.vstack([Y.full(rng.uniform(-np.pi, np.pi, n), *rng.normal(size=(3, n))) for _ in range(samples)])
    norms = np.linalg.norm(Ys, axis=0)
    owner = [name.split(".")[0] for name in Y.full_names]
    massless = [plant.HasBodyNamed(o) and plant.GetBodyByName(o).default_mass() == 0.0 for o in owner]
    kept = []
    for j in sorted(range(Y.num_full), key=lambda j: massless[j]):          # (a stable sort)
        if norms[j] > 1e-9 * norms.max() and np.linalg.matrix_rank(Ys[:, kept + [j]] / norms[kept + [j]]) > len(kept):
            kept.append(j)
    kept.sort()
    dropped = [j for j in range(Y.num_full) if j not in kept]
    beta = np.linalg.lstsq(Ys[:, kept], Ys[:, dropped], rcond=None)[0]
    return [Y.full_names[j] + ("*" if np.any(np.abs(row) > 1e-9) else "") for j, row in zip(kept, beta)]


def test_base_parameter_names(arm3, ur10, rng):
    """The base set (names, order, the * of a parameter that absorbed others)
    is the one a greedy SVD rank scan finds; arm3's first link, turning about
    its fixed vertical axis, keeps only its inertia about that axis; the
    UR10's has none on the massless hub / tool bodies or the world-welded
    base."""
    for plant in (arm3, ur10):
        assert DynamicRegressor(plant).names == svd_rank_scan(plant, rng)
    assert [name for name in DynamicRegressor(arm3).names if name.startswith("link1.")] == ["link1.Izz*"]
    owners = {name.split(".")[0] for name in DynamicRegressor(ur10).names}
    assert not owners & {"base_link", "upper_arm_hub_link", "forearm_hub_link", "tool0"}


def test_coulomb_columns(arm3, rng):
    D = np.array([1.0, 2.0, 3.0])
    Y = DynamicRegressor(arm3, coulomb=True, coulomb_true=D)
    Y0 = DynamicRegressor(arm3)
    assert Y.num_params == Y0.num_params + 3
    q, v, zeta, zeta_dot = rng.normal(size=(4, 3))
    np.testing.assert_allclose(Y(q, v, zeta, zeta_dot) @ Y.a_true,
                               Y0(q, v, zeta, zeta_dot) @ Y0.a_true + D * np.sign(zeta), atol=1e-10)
    with pytest.raises(ValueError, match="coulomb_true"):
        DynamicRegressor(arm3, coulomb=True, coulomb_true=[1.0])


def test_kinematic_regressor_against_plant_jacobian(arm3, rng):
    kin = Arm3Kinematics()
    known = PlantKinematics(arm3, "tool_tip")
    ctx = arm3.CreateDefaultContext()
    frame = arm3.GetFrameByName("tool_tip")
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 3)
        psi = rng.normal(size=3)
        arm3.SetPositions(ctx, q)
        J = arm3.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, frame, np.zeros(3),
                                                   arm3.world_frame(), arm3.world_frame())
        np.testing.assert_allclose(kin.Y_k(q, psi) @ kin.a_true, J @ psi, atol=1e-12)
        np.testing.assert_allclose(kin.jacobian(q, kin.a_true), J, atol=1e-12)
        np.testing.assert_allclose(known.jacobian(q), J, atol=1e-12)
        x = frame.CalcPoseInWorld(ctx).translation()
        np.testing.assert_allclose(kin.position(q, kin.a_true), x, atol=1e-12)
        np.testing.assert_allclose(known.position(q), x, atol=1e-12)
        # J_hat is linear in a_k_hat: J(q; a) psi = Y_k(q, psi) a for any a.
        a = rng.uniform(0.5, 5, 3)
        np.testing.assert_allclose(kin.jacobian(q, a) @ psi, kin.Y_k(q, psi) @ a, atol=1e-12)
        # Its column j is Y_k(q, e_j) a, the same operations: equal bit for bit.
        by_columns = np.column_stack([kin.Y_k(q, e) @ a for e in np.eye(3)])
        assert kin.jacobian(q, a).shape == (3, 3) and kin.jacobian(q, a).tobytes() == by_columns.tobytes()
    with pytest.raises(ValueError, match="size 3"):
        kin.Y_k(np.zeros(4), np.zeros(3))
    with pytest.raises(ValueError, match="no frame"):
        PlantKinematics(arm3, "nope")


def _link(name, pose, mass, com, inertia):
    ixx, iyy, izz, ixy, ixz, iyz = inertia
    return f"""
    <link name="{name}"><pose>{pose}</pose><inertial><mass>{mass}</mass><pose>{com} 0 0 0</pose>
      <inertia><ixx>{ixx}</ixx><iyy>{iyy}</iyy><izz>{izz}</izz><ixy>{ixy}</ixy><ixz>{ixz}</ixz>
      <iyz>{iyz}</iyz></inertia></inertial></link>"""


def _joint(name, kind, parent, child, axis="", pose="0 0 0 0 0 0", damping=0.0):
    axis_xml = (f"<axis><xyz>{axis}</xyz><dynamics><damping>{damping}</damping></dynamics>"
                f"<limit><lower>-10</lower><upper>10</upper></limit></axis>") if axis else ""
    return f"""<joint name="{name}" type="{kind}"><pose>{pose}</pose><parent>{parent}</parent>
      <child>{child}</child>{axis_xml}</joint>"""


def _tree_plant(joints):
    """A plant from an SDF string with tilted joint frames, off-axis centres
    of mass and full inertia matrices (bodies added in a non-topological
    order)."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    links = (_link("l3", "0.2 0.9 0.4 0.3 -0.2 0.5", 1.5, "0.05 0.1 -0.02", (0.03, 0.04, 0.02, 0.002, -0.001, 0.003))
             + _link("l1", "0.1 0.0 0.3 0 0 0.2", 2.0, "0.1 -0.05 0.2", (0.05, 0.06, 0.04, 0.001, 0.002, -0.003))
             + _link("tool", "0.3 1.0 0.2 0.1 0.2 0.3", 0.4, "0.0 0.03 0.05", (0.002, 0.003, 0.001, 0.0, 0.0001, 0.0))
             + _link("l2", "0.1 0.5 0.35 -0.1 0.4 0.0", 1.2, "-0.03 0.2 0.01", (0.02, 0.015, 0.03, -0.002, 0.0, 0.001)))
    sdf = f'<?xml version="1.0"?><sdf version="1.7"><model name="tree">{links}{joints}</model></sdf>'
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(sdf, "sdf")
    plant.Finalize()
    return plant


TREE_JOINTS = (_joint("j1", "revolute", "world", "l1", "0.2 -0.3 0.93", "0.01 0.02 -0.03 0.1 0.2 -0.1", 0.3)
               + _joint("j2", "prismatic", "l1", "l2", "0.6 0.0 0.8", "0.0 -0.1 0.05 0.3 0 0.2", 0.5)
               + _joint("j3", "revolute", "l2", "l3", "0 1 0", "0.05 0.0 0.1 0 0.4 0", 0.2)
               + _joint("tool_weld", "fixed", "l3", "tool"))


def test_Yd_on_a_tree_with_prismatic_joint_and_tilted_frames(rng):
    """The recursive pass handles prismatic joints, joint frames that are not
    the link frames, tilted axes and welds, against the plant's own dynamics;
    and the regressor does not hold the plant (it is read once)."""
    plant = _tree_plant(TREE_JOINTS)
    assert [plant.get_joint(j).type_name() for j in plant.GetJointIndices()] == [
        "revolute", "prismatic", "revolute", "weld"]
    Y = DynamicRegressor(plant)
    for _ in range(20):
        q = rng.uniform(-2, 2, 3)
        v, zeta, zeta_dot = rng.normal(size=(3, 3))
        expected = plant_side(plant, q, v, zeta, zeta_dot)
        np.testing.assert_allclose(Y(q, v, zeta, zeta_dot) @ Y.a_true, expected,
                                   atol=1e-10 * max(1.0, np.abs(expected).max()))


def test_unsupported_joint_types_are_refused():
    joints = (_joint("j1", "ball", "world", "l1")
              + _joint("j2", "revolute", "l1", "l2", "0 0 1")
              + _joint("j3", "revolute", "l2", "l3", "0 1 0")
              + _joint("tool_weld", "fixed", "l3", "tool"))
    plant = _tree_plant(joints)
    with pytest.raises(ValueError, match=r"revolute, prismatic and weld joints; joint 'j1' is 'ball_rpy'"):
        DynamicRegressor(plant)


def test_Yd_rejects_wrong_sizes(arm3):
    Y = DynamicRegressor(arm3)
    with pytest.raises(ValueError, match="3 entries each"):
        Y(np.zeros(3), np.zeros(3), np.zeros(2), np.zeros(3))


# The compiled kernel against the Drake-only implementation (backend="drake":
# the columns from Drake's AutoDiffXd inverse dynamics), column by column.
UR10_HELD = {"wrist_1_joint": 0.0, "wrist_2_joint": -1.57, "wrist_3_joint": 0.0}   # as in Sec. VI


def _reference_plant(name, request):
    from dynmod_drake.models import UR10_URDF, load_plant
    if name == "ur10_held":
        return load_plant(UR10_URDF, held_joints=UR10_HELD)
    if name == "tree":
        return _tree_plant(TREE_JOINTS)
    if name == "tree_prismatic_root":      # a prismatic joint on the world, a weld mid-chain
        return _tree_plant(_joint("j1", "prismatic", "world", "l1", "0.3 0.4 -0.2", "0.1 0 0 0.2 0 0", 0.1)
                           + _joint("j2", "revolute", "l1", "l2", "1 0 0", "0 0.1 0 0 0 0.3", 0.2)
                           + _joint("weld", "fixed", "l2", "l3", pose="0.1 0.2 0 0.3 0.1 0")
                           + _joint("j3", "revolute", "l3", "tool", "0 -0.6 0.8", damping=0.05))
    return request.getfixturevalue(name)


@pytest.mark.parametrize("model", ["arm3", "ur10", "ur10_held", "tree", "tree_prismatic_root"])
def test_compiled_Yd_equals_the_drake_reference(model, request, rng):
    """Same full columns at random states (to 1e-10 of their size), hence the
    same base set, base map and base columns, with and without Coulomb columns."""
    plant = _reference_plant(model, request)
    n = plant.num_velocities()
    for coulomb in (False, True):
        Y = DynamicRegressor(plant, coulomb=coulomb)
        R = DynamicRegressor(plant, coulomb=coulomb, backend="drake")
        assert (Y.backend, R.backend) == ("compiled", "drake")
        assert R.full_names == Y.full_names and R.names == Y.names
        np.testing.assert_allclose(R.base_map, Y.base_map, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(R.a_true_full, Y.a_true_full)
        for _ in range(20):
            s = (rng.uniform(-np.pi, np.pi, n), *rng.normal(size=(3, n)))
            full = R.full(*s)
            scale = np.abs(full).max()
            np.testing.assert_allclose(Y.full(*s), full, rtol=0, atol=1e-10 * scale)
            np.testing.assert_allclose(Y(*s), R(*s), rtol=0, atol=1e-10 * scale)


def test_drake_backend_takes_any_joint_type(rng):
    """backend="drake" is not limited to the kernel's joint types: ball (rpy),
    universal and screw joints, against the plant's own dynamics."""
    joints = (_joint("j1", "ball", "world", "l1")
              + _joint("j2", "universal", "l1", "l2", "0.2 0 1", "0 0.1 0 0.1 0 0").replace(
                  "</joint>", "<axis2><xyz>0 1 0</xyz></axis2></joint>")
              + _joint("j3", "screw", "l2", "l3", "0 0.6 0.8", damping=0.1)
              + _joint("tool_weld", "fixed", "l3", "tool"))
    plant = _tree_plant(joints)
    assert [plant.get_joint(j).type_name() for j in plant.GetJointIndices()] == [
        "ball_rpy", "universal", "screw", "weld"]
    with pytest.raises(ValueError, match="backend='drake'"):
        DynamicRegressor(plant)
    Y = DynamicRegressor(plant, backend="drake")
    n = plant.num_velocities()
    assert n == 6 and Y.num_params < Y.num_full
    for _ in range(10):
        q = rng.uniform(-1.2, 1.2, n)
        v, zeta, zeta_dot = rng.normal(size=(3, n))
        expected = plant_side(plant, q, v, zeta, zeta_dot)
        scale = max(1.0, np.abs(expected).max())
        np.testing.assert_allclose(Y(q, v, zeta, zeta_dot) @ Y.a_true, expected, atol=1e-10 * scale)
        np.testing.assert_allclose(Y.full(q, v, zeta, zeta_dot) @ Y.a_true_full, expected,
                                   atol=1e-10 * scale)
    with pytest.raises(ValueError, match="backend"):
        DynamicRegressor(plant, backend="numba")


def test_the_compiled_kernel_has_one_signature(arm3, rng):
    """The kernel is compiled once (a fresh checkout's first run pays its
    compile once): read-only, writable, strided and list inputs all use
    the one explicit signature."""
    from dynmod_drake.control import regressors
    Y = DynamicRegressor(arm3, coulomb=True)
    s = rng.normal(size=(4, 3))
    expected = Y(*s)
    readonly = s.copy()
    readonly.setflags(write=False)
    strided = np.repeat(s, 2, axis=1)[:, ::2]
    for args in (readonly, strided, s.tolist()):
        np.testing.assert_array_equal(Y(*args), expected)
    assert regressors.regressor_kernel.signatures == [regressors._KERNEL_SIGNATURE.args]
