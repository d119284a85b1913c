"""Loading any fixed-base arm: RobotModel and load_plant on small model files
written here and on arms of example-robot-data (a test dependency), against
Drake's own parse of the same file (the oracle: the same bodies, joints and
dynamics where nothing was changed, the held joints' poses, the welds)."""
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from conftest import example_robot_data
from dynmod_drake.models import (MODELS_DIR, ModelError, ModelWarning, RobotModel, assumed_rotor_inertia, joint_names,
                                 load_model, load_plant, model_packages)


def erd(path):
    """A file of the installed example-robot-data package."""
    return str(example_robot_data() / "robots" / path)


PANDA = [f"panda_joint{i}" for i in range(1, 8)]


def quiet_load(model):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        plant, info = load_model(model)
    return plant, info, [str(w.message) for w in caught if issubclass(w.category, ModelWarning)]


def test_package_uris_resolve_through_the_enclosing_package_xml():
    plant, info, notes = quiet_load(erd("ur_description/urdf/ur10_robot.urdf"))     # package://example-robot-data/...
    assert joint_names(plant) == ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
                                  "wrist_2_joint", "wrist_3_joint"]
    assert not notes and info["added_actuators"] == [] and info["welded_roots"] == []
    # its URIs name the package after its folder, its package.xml example_robot_descriptions: both are known
    packages = model_packages(erd("ur_description/urdf/ur10_robot.urdf"))
    assert packages["example-robot-data"] == packages["example_robot_descriptions"] == str(Path(erd("")).parent)
    # the project's own models are the package dynmod_drake
    assert load_plant("package://dynmod_drake/ur10.urdf").num_positions() == 6
    assert model_packages("models/arm3.sdf")["dynmod_drake"] == str(MODELS_DIR)


def _with_scene_graph(model):
    """Load into a plant with a SceneGraph (as the replays do): the visual
    geometry's URIs are resolved then."""
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder
    from dynmod_drake.models import add_model
    plant, _ = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelWarning)
        add_model(plant, model)
    plant.Finalize()
    return plant


def test_packages_given_by_name(tmp_path):
    folder = tmp_path / "meshes"
    folder.mkdir()
    (folder / "lower.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    text = (Path(__file__).parent / "data" / "two_link.urdf").read_text()
    (tmp_path / "arm.urdf").write_text(text.replace('<link name="lower">', '<link name="lower"><visual><geometry>'
                                                    '<mesh filename="package://my_robot/lower.obj"/></geometry>'
                                                    '</visual>'))
    with pytest.raises(ModelError, match="my_robot"):
        _with_scene_graph(str(tmp_path / "arm.urdf"))
    _with_scene_graph(RobotModel(str(tmp_path / "arm.urdf"), packages={"my_robot": str(folder)}))
    with pytest.raises(ModelError, match="packages.nope: no folder") as e:
        load_plant(RobotModel(str(tmp_path / "arm.urdf"), packages={"nope": str(tmp_path / "absent")}))
    assert e.value.field == "packages.nope"


def test_panda_gets_actuators_and_a_weld_and_holds_its_fingers():
    plant, info, notes = quiet_load(RobotModel(erd("panda_description/urdf/panda.urdf"), joints=PANDA))
    assert joint_names(plant) == PANDA and plant.num_actuators() == 7
    assert info["added_actuators"] == PANDA and info["welded_roots"] == ["panda_link0"]
    assert info["held"] == {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}   # and their mimic coupling
    assert any("no actuator" in n for n in notes) and any("not attached to the world" in n for n in notes)
    assert not plant.GetFloatingBaseBodies() and plant.num_constraints() == 0
    # the effort limits come from the file's <limit effort>, the rotor inertia is assumed from them
    efforts = [plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices()]
    assert efforts == [87.0] * 4 + [12.0] * 3
    assert [info["rotor_inertia"][j] for j in PANDA] == [[assumed_rotor_inertia(e), "assumed"] for e in efforts]
    # by default every revolute and prismatic joint is driven but both joints of a mimic pair, which are
    # held (they were driven, and the model refused, blaming robot.joints, a field the file did not give)
    plant, info, notes = quiet_load(erd("panda_description/urdf/panda.urdf"))
    assert joint_names(plant) == PANDA and info["held"] == {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
    assert any("the joints of its mimic pairs ['panda_finger_joint1', 'panda_finger_joint2'] are held" in n
               for n in notes)
    # a driven joint of a mimic pair, named, is refused
    with pytest.raises(ModelError, match="mimics") as e:
        quiet_load(RobotModel(erd("panda_description/urdf/panda.urdf"), joints=PANDA + ["panda_finger_joint1"]))
    assert e.value.field == "joints"


def _drake_plant(path, weld_root=None):
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    parser.package_map().PopulateFromFolder(erd(""))
    parser.AddModels(path)
    if weld_root:
        plant.WeldFrames(plant.world_frame(), plant.GetBodyByName(weld_root).body_frame())
    plant.Finalize()
    return plant


def test_held_joints_are_welds_at_their_positions(rng):
    """z1 with its gripper held at -0.7 rad and kinova (floating in the file)
    against Drake's own parse with every joint free: the same tip pose and
    link inertia, the held joint fixed at its position."""
    z1 = RobotModel(erd("z1_description/urdf/z1.urdf"), joints=[f"joint{i}" for i in range(1, 7)],
                    hold={"jointGripper": -0.7}, rotor_inertia=[0.0])
    plant, info, _ = quiet_load(z1)
    full = _drake_plant(erd("z1_description/urdf/z1.urdf"))
    assert info["held"] == {"jointGripper": -0.7} and plant.num_positions() == 6 and full.num_positions() == 7
    c, cf = plant.CreateDefaultContext(), full.CreateDefaultContext()
    for _ in range(3):
        q = rng.uniform(-1, 1, 6)
        plant.SetPositions(c, q)
        full.SetPositions(cf, np.r_[q, -0.7])
        for frame in ("gripperMover", "link06"):
            np.testing.assert_allclose(plant.GetFrameByName(frame).CalcPoseInWorld(c).GetAsMatrix4(),
                                       full.GetFrameByName(frame).CalcPoseInWorld(cf).GetAsMatrix4(), atol=1e-12)
        np.testing.assert_allclose(plant.CalcGravityGeneralizedForces(c), full.CalcGravityGeneralizedForces(cf)[:6],
                                   atol=1e-10)
    kinova = RobotModel(erd("kinova_description/robots/kinova.urdf"), base_pose=[0.1, 0.2, 0.3, 0.0, 0.0, 0.5],
                        rotor_inertia=[0.0])
    plant, info, notes = quiet_load(kinova)
    assert info["welded_roots"] == ["base"] and plant.num_positions() == 6 and any("welded" in n for n in notes)
    X = plant.GetFrameByName("base").CalcPoseInWorld(plant.CreateDefaultContext())
    np.testing.assert_allclose(X.translation(), [0.1, 0.2, 0.3])
    ref = _drake_plant(erd("kinova_description/robots/kinova.urdf"), weld_root="base")
    c, cr = plant.CreateDefaultContext(), ref.CreateDefaultContext()
    q = rng.uniform(-1, 1, 6)
    plant.SetPositions(c, q)
    ref.SetPositions(cr, q)
    np.testing.assert_allclose(plant.CalcMassMatrix(c), ref.CalcMassMatrix(cr), atol=1e-12)


def test_rotor_inertia_given_or_from_the_file():
    plant, info, _ = quiet_load(RobotModel("models/arm3.sdf"))
    assert [info["rotor_inertia"][j][1] for j in joint_names(plant)] == ["file"] * 3
    plant, info, _ = quiet_load(RobotModel("models/arm3.sdf", rotor_inertia=[0.2, 0.3, 0.4]))
    reflected = [plant.get_joint_actuator(i).default_reflected_inertia() for i in plant.GetJointActuatorIndices()]
    np.testing.assert_allclose(reflected, [0.2, 0.3, 0.4])
    with pytest.raises(ModelError, match="rotor_inertia must have 1 or 3"):
        load_plant(RobotModel("models/arm3.sdf", rotor_inertia=[0.1, 0.2]))


FLOATING = """<mujoco model="m"><worldbody>
  <body name="a"><joint name="free" type="free"/><inertial pos="0 0 0" mass="1" diaginertia="0.1 0.1 0.1"/>
    <body name="b" pos="0 0 0.5"><joint name="j" type="hinge" axis="0 0 1" range="-1 1"/>
      <inertial pos="0 0 0" mass="1" diaginertia="0.1 0.1 0.1"/></body></body>
</worldbody></mujoco>
"""
PLANAR = """<?xml version="1.0"?>
<robot name="r">
  <link name="world"/>
  <link name="a"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j" type="planar"><parent link="world"/><child link="a"/><axis xyz="0 0 1"/></joint>
</robot>
"""


def test_joints_that_cannot_be_driven_are_refused_by_name(tmp_path):
    path = tmp_path / "floating.xml"          # MJCF: a free joint is a free body to Drake
    path.write_text(FLOATING)
    with pytest.raises(ModelError, match="cannot drive 'a': it is a free body") as e:
        load_plant(RobotModel(str(path), joints=["a", "j"]))
    assert e.value.field == "joints"
    plant, info, notes = quiet_load(RobotModel(str(path), joints=["j"]))     # welded, actuated
    assert info["welded_roots"] == ["a"] and info["added_actuators"] == ["j"] and len(notes) == 2
    path = tmp_path / "planar.urdf"
    path.write_text(PLANAR)
    with pytest.raises(ModelError, match="cannot drive 'j': it is a planar joint"):
        load_plant(RobotModel(str(path), joints=["j"]))
    with pytest.raises(ModelError, match="cannot drive 'nope': no joint of that name"):
        load_plant(RobotModel(str(path), joints=["nope"]))
    with pytest.raises(ModelError, match="cannot hold 'nope'"):
        load_plant(RobotModel("models/arm3.sdf", hold={"nope": 0.0}))
    with pytest.raises(ModelError, match="model's order"):
        load_plant(RobotModel("models/arm3.sdf", joints=["joint2", "joint1", "joint3"]))


LOOP = """<?xml version="1.0"?>
<sdf version="1.7"><model name="loop">
  <link name="a"><inertial><mass>1</mass></inertial></link>
  <link name="b"><inertial><mass>1</mass></inertial></link>
  <link name="c"><inertial><mass>1</mass></inertial></link>
  <joint name="ja" type="revolute"><parent>world</parent><child>a</child><axis><xyz>0 0 1</xyz></axis></joint>
  <joint name="jb" type="revolute"><parent>a</parent><child>b</child><axis><xyz>0 0 1</xyz></axis></joint>
  <joint name="jc" type="revolute"><parent>a</parent><child>c</child><axis><xyz>0 0 1</xyz></axis></joint>
  <joint name="closing" type="revolute"><parent>b</parent><child>c</child><axis><xyz>0 0 1</xyz></axis></joint>
</model></sdf>
"""


def test_a_closed_kinematic_loop_is_refused(tmp_path):
    path = tmp_path / "loop.sdf"
    path.write_text(LOOP)
    with pytest.raises(ModelError, match="'closing' closes a kinematic loop"):
        load_plant(str(path))


@pytest.mark.parametrize("inertial, drake_says", [
    ('<mass value="-1.0"/>', "mass > 0"),
    ('<inertia ixx="0.001" iyy="0.001" izz="0.5" ixy="0" ixz="0" iyz="0"/>', "triangle inequality"),
])
def test_an_inertia_drake_replaces_is_a_model_warning(tmp_path, inertial, drake_says):
    """Drake replaces a physically invalid inertia of a file with its own and
    says so in its log; loading the model passes that on as a ModelWarning
    (before, the parser's log was silenced and the run used Drake's values
    without a word)."""
    text = (Path(__file__).parent / "data" / "two_link.urdf").read_text()
    old = '<mass value="1.0"/>' if "mass" in inertial else \
        '<inertia ixx="0.02" iyy="0.02" izz="0.005" ixy="0" ixz="0" iyz="0"/>'
    assert text.count(old) == 1
    (tmp_path / "arm.urdf").write_text(text.replace(old, inertial))
    with pytest.warns(ModelWarning, match=r"Drake found an inertia physically invalid .*" + re.escape(drake_says)):
        load_plant(RobotModel(str(tmp_path / "arm.urdf")))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_plant(RobotModel(str(Path(__file__).parent / "data" / "two_link.urdf")))   # a valid file: none
    assert not [w for w in caught if "inertia physically invalid" in str(w.message)]


@pytest.mark.parametrize("limit, drake_says", [
    ('lower="3" upper="-3" effort="100" velocity="3"', "pos_lower_limits"),
    ('lower="-3" upper="3" effort="100" velocity="-3"', "set_velocity_limits"),
])
def test_limits_drake_refuses_are_a_model_error_naming_the_joint(tmp_path, limit, drake_says):
    """pydrake raises a Drake assertion as SystemExit (not an Exception): it is a ModelError."""
    text = (Path(__file__).parent / "data" / "two_link.urdf").read_text()
    old = '<limit lower="-3" upper="3" effort="100" velocity="3"/><dynamics damping="0.3"/>'
    assert text.count(old) == 1
    (tmp_path / "arm.urdf").write_text(text.replace(old, f'<limit {limit}/><dynamics damping="0.3"/>'))
    with pytest.raises(ModelError, match=rf"Drake cannot load .*arm.urdf: .*{drake_says}.*joint 'elbow' has <limit"):
        load_plant(RobotModel(str(tmp_path / "arm.urdf")))


def test_a_note_of_drakes_parser_configures_no_logging(tmp_path):
    """pydrake's first log message calls logging.basicConfig when the root logger has no
    handler, and then every INFO record of Dask's loggers was printed: loading leaves it alone."""
    text = (Path(__file__).parent / "data" / "two_link.urdf").read_text()
    old = '<dynamics damping="0.3"/>'
    (tmp_path / "arm.urdf").write_text(text.replace(old, old + '<safety_controller k_velocity="1"/>'))
    code = ("import logging, sys; from dynmod_drake.models import RobotModel, load_plant; "
            "load_plant(RobotModel(sys.argv[1])); print(len(logging.root.handlers))")
    done = subprocess.run([sys.executable, "-c", code, str(tmp_path / "arm.urdf")], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.strip() == "0" and done.stderr == "", (done.stdout, done.stderr)


def test_a_joint_held_outside_its_limits_is_a_model_warning():
    """A held joint is welded, so no limit check of the run sees it (a q0
    outside the limits is flagged by the run); loading says so instead."""
    urdf = str(Path(__file__).parent / "data" / "two_link.urdf")          # both joints in [-3, 3] rad
    with pytest.warns(ModelWarning, match=re.escape("holds joint 'elbow' at 10 rad, outside its limits [-3, 3] rad")):
        load_plant(RobotModel(urdf, hold={"elbow": 10.0}))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_plant(RobotModel(urdf, hold={"elbow": 3.0}))                 # on the limit: inside
    assert not [w for w in caught if "outside its limits" in str(w.message)]


def test_the_files_an_sdformat_model_includes_are_its_input_files(tmp_path):
    """A run's configuration hash covers the files its model <include>s (here
    through a package.xml above it): editing one is another configuration,
    as editing the model file is."""
    from dynmod_drake.harness.scenarios import config_hash, input_files, loads_scenario
    from dynmod_drake.models import included_files
    arm = Path(__file__).resolve().parents[1] / "models" / "arm3.sdf"
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / "arm.sdf").write_text(arm.read_text())
    (tmp_path / "package.xml").write_text('<?xml version="1.0"?><package format="2"><name>mine</name></package>')
    for uri in ("package://mine/parts/arm.sdf",):
        top = tmp_path / "top.sdf"
        top.write_text(f'<?xml version="1.0"?><sdf version="1.9"><model name="top"><include><uri>{uri}</uri>'
                       '<name>arm</name></include></model></sdf>')
        assert included_files(RobotModel(str(top))) == [tmp_path / "parts" / "arm.sdf"]
        scn = loads_scenario(f"name: t\nrobot:\n  model: {top}\n")
        assert input_files(scn) == [top, tmp_path / "parts" / "arm.sdf"]
        before = config_hash(scn)
        part = tmp_path / "parts" / "arm.sdf"
        part.write_text(part.read_text().replace("<mass>", "<mass>2", 1))         # a link 2x (and more) heavier
        assert config_hash(scn) != before
    assert included_files(RobotModel(str(arm))) == []          # the shipped model includes nothing


def test_scaled_copies_of_two_files_of_one_name_do_not_overwrite_each_other(tmp_path):
    from dynmod_drake.models import scaled_model
    a, b = tmp_path / "a" / "arm.urdf", tmp_path / "b" / "arm.urdf"
    for path, mass in ((a, "1.0"), (b, "2.0")):
        path.parent.mkdir()
        path.write_text((Path(__file__).parent / "data" / "two_link.urdf").read_text()
                        .replace('<mass value="1.0"/>', f'<mass value="{mass}"/>', 1))
    out_a, out_b = (scaled_model(p, length_scale=1.1, folder=tmp_path / "copies") for p in (a, b))
    assert out_a != out_b and out_a.read_text() != out_b.read_text()
    assert scaled_model(a, length_scale=1.1, folder=tmp_path / "copies") == out_a


def test_a_kinematics_only_file_and_a_floating_joint_are_said(tmp_path):
    """A file without <inertial>: its joints move no mass, which the model
    warning names (the run's dynamics would be the rotor inertia alone); a
    URDF floating joint (no joint in Drake, its <origin> dropped by Drake's
    parser) is named in the weld's warning; the shipped arms say neither."""
    limit = '<limit lower="-2" upper="2" effort="10" velocity="2"/>'
    inertial = '<inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>'
    bare = tmp_path / "bare.urdf"
    bare.write_text(f'<robot name="k"><link name="world"/><link name="a"/><link name="b">{inertial}</link>'
                    f'<link name="c"/>'
                    f'<joint name="j1" type="revolute"><parent link="world"/><child link="a"/><axis xyz="0 0 1"/>{limit}</joint>'
                    f'<joint name="j2" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 1 0"/>{limit}</joint>'
                    f'<joint name="j3" type="revolute"><parent link="b"/><child link="c"/><axis xyz="0 1 0"/>{limit}</joint>'
                    '</robot>')
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_plant(str(bare))
    said = [str(w.message) for w in caught if "move no mass" in str(w.message) or "moves no mass" in str(w.message)]
    assert said == [f"{bare}: the joint j3 moves no mass (the links past it have no <inertial> or a mass of 0): "
                    "the dynamics there are the rotor inertia alone"]     # j1 and j2 move b
    floating = tmp_path / "floating.urdf"
    floating.write_text(f'<robot name="f"><link name="world"/><link name="base">{inertial}</link>'
                        f'<link name="l1">{inertial}</link>'
                        '<joint name="float" type="floating"><parent link="world"/><child link="base"/>'
                        '<origin xyz="0 0 0.5"/></joint>'
                        f'<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 1 0"/>'
                        f'{limit}</joint></robot>')
    with pytest.warns(ModelWarning, match=r"the file's floating joint of 'base' is no joint in Drake, and its "
                                          r"<origin> is not kept: robot.base_pose places the robot"):
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*have no actuator in the file")
            load_plant(str(floating))
    for shipped in ("arm3.sdf", "ur10.urdf"):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            load_plant(str(MODELS_DIR / shipped))
