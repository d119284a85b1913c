"""What a real controller would flag: the model file's joint
limits, the vendor's voltage limit, the units of a joint from its type. The
expected values are computed here from the log, independently of the metrics."""
import numpy as np
import pytest

from dynmod_drake.harness.metrics import compute_metrics, limit_metrics, units_of
from dynmod_drake.harness.runner import run
from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, load_scenario, validate, variants
from dynmod_drake.models import ARM3_SDF, ModelWarning, load_plant, velocity_units

LIMITED_JOINT1 = ("<limit><lower>-1.0</lower><upper>0.5</upper><effort>1e6</effort>"
                  "<velocity>1.0</velocity></limit>")


def _joint_direct(name="joint_direct_kinematic", duration=1.0):
    scn = variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))[name]
    scn.duration = duration
    return scn


def test_joint_limits_of_the_model_file_are_counted_and_warned(tmp_path):
    sdf = ARM3_SDF.read_text()
    model = tmp_path / "arm3_limited.sdf"
    model.write_text(sdf.replace("<limit><effort>1e6</effort></limit>", LIMITED_JOINT1, 1))
    scn = _joint_direct()
    scn.robot.model = str(model)
    result = run(validate(scn, "test", resolved=True))
    log, m = result.log, result.metrics
    period = 0.02                                  # the logging period here (outer period 20 ms)
    assert np.allclose(np.diff(log["t"]), period)
    q1, v1 = log["state"][:, 0], log["state"][:, 3]
    pos, vel = m["joint_limits"]["position"], m["joint_limits"]["velocity"]
    outside = (q1 > 0.5) | (q1 < -1.0)
    assert outside.any() and pos["seconds_outside"] == pytest.approx(outside.sum() * period)
    assert pos["max_excess"] == pytest.approx(np.degrees(q1.max() - 0.5))
    assert pos["joints"] == [0] and pos["units"] == "deg"
    fast = np.abs(v1) > 1.0
    assert fast.any() and vel["seconds_outside"] == pytest.approx(fast.sum() * period)
    assert vel["max_excess"] == pytest.approx(np.degrees(np.abs(v1).max() - 1.0)) and vel["units"] == "deg/s"
    assert pos["max_excess_per_joint"] == pytest.approx([pos["max_excess"], 0.0, 0.0])
    assert f"joint position limits of {model} exceeded for {pos['seconds_outside']:.3g} s: joint1 by up to " \
           f"{pos['max_excess']:.3g} deg" in m["warnings"]
    assert f"joint velocity limits of {model} exceeded for {vel['seconds_outside']:.3g} s: joint1 by up to " \
           f"{vel['max_excess']:.3g} deg/s" in m["warnings"]


def test_the_shipped_arm_has_no_limits_and_nothing_is_flagged():
    m = run(_joint_direct(duration=0.2)).metrics
    assert m["joint_limits"]["position"]["seconds_outside"] == 0.0 and m["warnings"] == []
    assert "voltage_saturated_fraction" not in m


def test_the_time_at_the_voltage_limit_is_in_the_metrics():
    scn = _joint_direct()
    scn.robot.vendor.voltage_limit = [1.5]
    result = run(scn)
    u = np.abs(result.log["voltage"])              # the vendor's saturated output at each sample
    assert u.max() <= 1.5 + 1e-12
    at_limit = np.isclose(u, 1.5, rtol=0, atol=1e-9)
    expected = np.mean(at_limit.any(axis=1))
    assert 0 < expected < 1
    assert result.metrics["voltage_saturated_fraction"] == pytest.approx(expected)
    assert result.metrics["voltage_saturated_fraction_per_joint"] == pytest.approx(at_limit.mean(axis=0))
    assert any("voltage limit was active" in w for w in result.metrics["warnings"])


PRISMATIC_URDF = """<?xml version="1.0"?>
<robot name="slider_arm">
  <link name="base"/>
  <link name="carriage"><inertial><mass value="2.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="arm"><inertial><origin xyz="0.2 0 0"/><mass value="1.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="world_base" type="fixed"><parent link="world"/><child link="base"/></joint>
  <joint name="slide" type="prismatic"><parent link="base"/><child link="carriage"/><axis xyz="1 0 0"/>
    <limit lower="-0.3" upper="0.3" effort="100" velocity="0.5"/></joint>
  <joint name="turn" type="revolute"><parent link="carriage"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="100" velocity="2"/></joint>
</robot>
"""


def test_units_follow_the_joint_type(tmp_path):
    urdf = tmp_path / "slider_arm.urdf"
    urdf.write_text(PRISMATIC_URDF)
    with pytest.warns(ModelWarning, match=r"joints \['slide', 'turn'\] have no actuator"):   # (a file without transmissions)
        assert velocity_units(load_plant(urdf)) == ["m", "deg"]
    assert velocity_units(load_plant(ARM3_SDF)) == ["deg", "deg", "deg"]
    t = np.arange(4) * 0.5
    error = np.array([[0.1, 0.0], [0.02, 0.01], [0.0, 0.3], [0.04, 0.0]])   # m, rad
    only_slide = compute_metrics({"t": t, "error": error[:, :1]}, error_kind="joint", duration=1.5,
                                 sim_seconds=1.5, wall_seconds=0.0, diverged=False, joint_units=["m"])
    assert only_slide["units"] == "m" and only_slide["final_error"] == pytest.approx(0.04)   # m, not deg
    both = compute_metrics({"t": t, "error": error}, error_kind="joint", duration=1.5, sim_seconds=1.5,
                           wall_seconds=0.0, diverged=False, joint_units=["m", "deg"])
    assert both["units"] == "deg, m"
    assert both["max_error_first_5s"] == pytest.approx(np.hypot(0.0, np.degrees(0.3)))
    assert units_of("joint") == "deg" and units_of("task", ["m"]) == "m"
    # a prismatic joint's limit excess in m (m/s), a revolute one's in deg
    lim = limit_metrics(np.array([[0.35, 0.0], [0.0, 3.1]]), np.array([-0.3, -3.0]), np.array([0.3, 3.0]),
                        period=0.5, joint_units=["m", "deg"])
    assert lim["seconds_outside"] == 1.0 and lim["joints"] == [0, 1]
    assert lim["max_excess"] == pytest.approx(max(0.05, np.degrees(0.1)))
    assert lim["max_excess_per_joint"] == pytest.approx([0.05, np.degrees(0.1)])     # each in its own unit


def test_a_limit_warning_names_each_joint_with_its_own_unit(tmp_path):
    """A prismatic joint's excess in m (m/s), a revolute one's in deg (deg/s): the warning had
    printed the model's union of units ("deg, m") after one number."""
    from types import SimpleNamespace

    from dynmod_drake.harness.runner import _flag_physics
    urdf = tmp_path / "slider_arm.urdf"
    urdf.write_text(PRISMATIC_URDF)
    with pytest.warns(ModelWarning):
        plant = load_plant(urdf)
    scn = SimpleNamespace(robot=SimpleNamespace(model=str(urdf), vendor=SimpleNamespace(voltage_limit=None)))
    state = np.array([[0.0, 0.0, 0.0, 0.0], [0.35, 0.0, 0.7, 0.0], [0.0, 3.1, 0.0, 2.5]])     # slide, turn; rates
    metrics = {}
    with pytest.warns(UserWarning) as said:
        _flag_physics(scn, plant, 0.5, {"state": state}, metrics, velocity_units(plant))
    lines = [str(w.message) for w in said]
    assert f"joint position limits of {urdf} exceeded for 1 s: slide by up to 0.05 m, turn by up to " \
           f"{np.degrees(0.1):.3g} deg" in lines
    assert f"joint velocity limits of {urdf} exceeded for 1 s: slide by up to 0.2 m/s, turn by up to " \
           f"{np.degrees(0.5):.3g} deg/s" in lines
