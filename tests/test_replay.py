"""replay.html: each run of ``dynmod reproduce`` writes a self-contained Meshcat
recording of the robot with the desired and the actual tool path. The file is
read back as the browser would: the msgpack commands embedded in it."""
import base64
import json
import re

import msgpack
import numpy as np
import pytest

from dynmod_drake.app import replay
from dynmod_drake.app.cli import main
from dynmod_drake.models import RobotModel, load_plant
from dynmod_drake.harness.scenarios import experiment_files, load_scenario, variants

DURATION = 0.5
RUNS = {"joint_direct_kinematic": ("arm3", ["link1", "link2", "link3", "tool"]),
        "ur10_tracking_kinematic": ("ur10", ["shoulder_link", "upper_arm_link", "forearm_link",
                                             "wrist_1_link", "wrist_2_link", "wrist_3_link"])}


def commands(html):
    """The Meshcat commands a replay.html replays, in order."""
    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)', html)
    return [msgpack.unpackb(base64.b64decode(b), strict_map_key=False) for b in blobs]


def line_points(cmds, path):
    [cmd] = [c for c in cmds if c["type"] == "set_object" and c["path"] == path]
    assert cmd["object"]["object"]["type"] == "Line"
    array = cmd["object"]["geometries"][0]["data"]["attributes"]["position"]["array"]
    return np.frombuffer(array.data, dtype=np.float32).reshape(-1, 3)


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("replay")
    assert main(["reproduce", *RUNS, "--out", str(out), "--duration", str(DURATION), "--jobs", "1"]) == 0
    return out


@pytest.mark.parametrize("run", RUNS)
def test_the_replay_holds_the_robot_recorded_frame_by_frame_and_the_two_paths(results, run):
    model, links = RUNS[run]
    html = (results / run / "replay.html").read_text()
    cmds = commands(html)
    [anim] = [c for c in cmds if c["type"] == "set_animation"]
    tracks = {a["path"]: a["clip"] for a in anim["animations"]}
    frames = int(DURATION * replay.FPS) + 1          # t = k / 32 s, k = 0 ... 16
    for link in links:
        clip = tracks[f"/drake/visualizer/{model}/{link}"]
        assert clip["fps"] == replay.FPS
        for track in clip["tracks"]:
            assert [k["time"] for k in track["keys"]] == list(range(frames)), (link, track["name"])
    # the links' geometry is there to be moved
    drawn = {c["path"].split("/")[4] for c in cmds if c["type"] == "set_object" and "/visualizer/" in c["path"]}
    assert set(links) <= drawn
    # the frames are the logged q at the frame times: the last link's recorded position
    log = dict(np.load(results / run / "log.npz"))
    scn = variants(load_scenario(experiment_files()[run.rsplit("_", 1)[0]]))[run]
    plant = load_plant(RobotModel.from_config(scn.robot))
    context = plant.CreateDefaultContext()
    nq = plant.num_positions()
    rows = [int(np.searchsorted(log["t"], k / replay.FPS + 1e-9, side="right")) - 1 for k in range(frames)]
    position = {t["name"]: t["keys"] for t in tracks[f"/drake/visualizer/{model}/{links[-1]}"]["tracks"]}
    for k in (0, frames // 2, frames - 1):
        plant.SetPositions(context, log["state"][rows[k], :nq])
        expected = plant.GetBodyByName(links[-1]).EvalPoseInWorld(context).translation()
        np.testing.assert_allclose(position[".position"][k]["value"], expected, atol=1e-12)
    # the two tool paths, one point per frame time: the logged x_d and x, or the task frame at q_d and q
    def tool(q):
        plant.SetPositions(context, q[:nq])
        return plant.GetFrameByName(scn.robot.task_frame).CalcPoseInWorld(context).translation()
    for name, x_key, q_key in (("desired", "x_d", "q_d"), ("actual", "x", "state")):
        points = line_points(cmds, "/drake/paths/" + name)
        expected = log[x_key][rows] if x_key in log else [tool(q) for q in log[q_key][rows]]
        np.testing.assert_allclose(points, expected, atol=1e-5)
        assert np.ptp(points, axis=0).max() > 1e-4, name      # the path moves
    assert not re.search(r'src="https?://', html)    # self-contained: no script or data from the net


def _z_up(v):
    """Drake's z-up world from Meshcat's three.js y-up coordinates."""
    return np.array([v[0], -v[2], v[1]])


@pytest.mark.parametrize("run", RUNS)
def test_the_replay_opens_with_the_robot_and_its_paths_in_view(results, run):
    """The camera the file sets (its position and target) sees every link
    origin of every frame and every point of the two paths inside Meshcat's
    field of view (75 degrees vertical; the wider horizontal one not used),
    in front of it and not too small: the sphere they fill spans at least a
    third of the view."""
    cmds = commands((results / run / "replay.html").read_text())
    [camera] = [_z_up(c["value"]) for c in cmds if c["type"] == "set_property"
                and c["path"] == "/Cameras/default/rotated/<object>" and c["property"] == "position"]
    [target] = [_z_up(c["value"]) for c in cmds if c["type"] == "set_target"]
    [anim] = [c for c in cmds if c["type"] == "set_animation"]
    links = [k["value"] for a in anim["animations"] for t in a["clip"]["tracks"] if t["name"] == ".position"
             for k in t["keys"]]
    paths = [line_points(cmds, "/drake/paths/" + name) for name in ("desired", "actual")]
    points = np.vstack([np.array(links, float)] + paths)
    axis = (target - camera) / np.linalg.norm(target - camera)
    rays = points - camera
    angles = np.degrees(np.arccos(np.clip(rays @ axis / np.linalg.norm(rays, axis=1), -1, 1)))
    assert np.all(rays @ axis > 0) and angles.max() < replay.FIELD_OF_VIEW / 2, angles.max()
    assert angles.max() > replay.FIELD_OF_VIEW / 6
    assert camera[2] > target[2]                                  # looking down at the robot


def test_a_replay_starts_no_meshcat_that_stays_and_prints_no_listening_line(tmp_path, caplog):
    """Without a live view a replay is written by a Meshcat of its own that
    is gone when the file is: no process-wide Meshcat is made, and Drake's
    "Meshcat listening" line is not logged."""
    import logging
    caplog.set_level(logging.INFO, logger="drake")
    scn = variants(load_scenario(experiment_files()["joint_direct"]))["joint_direct"]
    t = np.arange(11) * 0.02
    q = 0.1 * np.c_[t, -t, t]
    live = replay._meshcat
    replay._meshcat = None
    try:
        replay.write_replay(scn, {"t": t, "state": np.c_[q, 0 * q], "q_d": q}, tmp_path)
        assert replay._meshcat is None
    finally:
        replay._meshcat = live
    assert (tmp_path / "replay.html").is_file()
    assert not [r for r in caplog.records if "Meshcat listening" in r.getMessage()]
    from pydrake.geometry import Meshcat, MeshcatParams
    Meshcat(MeshcatParams(host="localhost", port=0))           # the oracle: an unfiltered one logs it
    assert [r for r in caplog.records if "Meshcat listening" in r.getMessage()]


def test_the_live_view_logs_no_listening_line_of_its_own(caplog):
    """``--meshcat`` prints the live view's address itself: Drake's "Meshcat
    listening" line would say it a second time."""
    import logging
    caplog.set_level(logging.INFO, logger="drake")
    live = replay._meshcat
    replay._meshcat = None
    try:
        assert replay.meshcat().web_url().startswith("http://127.0.0.1:")
    finally:
        replay._meshcat = live
    assert not [r for r in caplog.records if "Meshcat listening" in r.getMessage()]
    from pydrake.geometry import Meshcat, MeshcatParams
    Meshcat(MeshcatParams(host="localhost", port=0))           # the oracle: an unfiltered one logs it
    assert [r for r in caplog.records if "Meshcat listening" in r.getMessage()]


def test_the_metrics_and_the_report_name_the_replay(results):
    metrics = json.loads((results / "metrics.json").read_text())
    report = (results / "report.md").read_text()
    for run in RUNS:
        r = metrics[run]["replay"]
        assert r["file"] == "replay.html" and r["frames"] == int(DURATION * replay.FPS) + 1
        assert r["bytes"] == (results / run / "replay.html").stat().st_size
        assert f"({run}/replay.html)" in report


def test_one_meshcat_per_process_on_the_loopback_address(results):
    mc = replay.meshcat()
    assert mc is replay.meshcat()
    assert mc.web_url().startswith("http://127.0.0.1:")


def test_long_runs_are_sampled_at_a_halved_rate():
    rate = (lambda d: replay.frame_rate(d, replay.MAX_FRAMES))
    assert rate(20.0) == 32.0 and replay.num_frames(20.0, 32.0) == 641
    assert rate(120.0) == 16.0
    assert rate(450.0) == 4.0 and replay.num_frames(450.0, 4.0) == 1801
    assert all(replay.num_frames(d, rate(d)) <= replay.MAX_FRAMES for d in (60, 450, 1800, 1e5))


def test_a_diverged_run_is_replayed_up_to_its_last_finite_state(tmp_path):
    scn = variants(load_scenario(experiment_files()["joint_direct"]))["joint_direct"]
    t = np.arange(51) * 0.02
    q = 0.1 * np.c_[t, -t, t]
    state = np.c_[q, 0 * q]
    state[t > 0.5 + 1e-9] = np.nan
    r = replay.write_replay(scn, {"t": t, "state": state, "q_d": q}, tmp_path)
    assert r["frames"] == int(0.5 * replay.FPS) + 1 and (tmp_path / "replay.html").is_file()


@pytest.mark.parametrize("model, links", RUNS.values())
def test_the_models_geometry_is_visual_only(model, links):
    """Every moving link is drawn; nothing collides (the simulated plant, parsed
    without a SceneGraph, never sees the geometry at all)."""
    from pydrake.geometry import Role
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from dynmod_drake.models import add_model
    plant, scene_graph = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.0)
    add_model(plant, {"arm3": "models/arm3.sdf", "ur10": "models/ur10.urdf"}[model])
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    assert inspector.NumGeometriesWithRole(Role.kProximity) == 0
    drawn = {plant.GetBodyFromFrameId(inspector.GetFrameId(g)).name()
             for g in inspector.GetAllGeometryIds(Role.kIllustration)}
    assert set(links) <= drawn


def test_a_replay_on_a_worker_thread_leaves_the_process_to_exit_cleanly(tmp_path):
    """A Dask worker runs its tasks on a worker thread; a Meshcat made there
    and destroyed at interpreter exit (on the main thread) aborts the process
    ("terminate called ... IsThread(main_thread_id_)")."""
    import subprocess
    import sys
    code = f"""
import threading
import numpy as np
from dynmod_drake.app import replay
from dynmod_drake.harness.scenarios import experiment_files, load_scenario, variants
scn = variants(load_scenario(experiment_files()["joint_direct"]))["joint_direct"]
t = np.arange(11) * 0.02
q = 0.1 * np.c_[t, -t, t]
log = {{"t": t, "state": np.c_[q, 0 * q], "q_d": q}}
worker = threading.Thread(target=replay.write_replay, args=(scn, log, {str(tmp_path)!r}))
worker.start(); worker.join()
print("written")
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and "written" in done.stdout, done.stderr[-2000:]
    assert "terminate called" not in done.stderr
    assert (tmp_path / "replay.html").is_file()


def test_the_live_view_poses_the_robot_at_recorded_states_while_it_runs():
    """``--meshcat``: the robot moves on the process's Meshcat during the run,
    throttled to the view's rate in wall-clock time."""
    import time as _time

    from dynmod_drake.harness.runner import run
    scn = variants(load_scenario(experiment_files()["joint_direct"]))["joint_direct_kinematic"]
    scn.duration = 1.0
    view = replay.LiveView(scn, rate=1000.0)
    poses = []
    shown = view.__call__

    def spy(t, samples):
        before = view.frames
        shown(t, samples)
        if view.frames > before:
            poses.append(view._plant.GetPositions(view._plant_context).copy())
    start = _time.perf_counter()
    result = run(scn, on_sample=spy)
    wall = _time.perf_counter() - start
    states = np.asarray(result.log["state"])[:, :3]
    assert 2 <= view.frames <= wall * 1000.0 + 1
    assert all(np.min(np.abs(states - p).max(axis=1)) == 0.0 for p in poses)   # each a recorded q
    assert replay.meshcat().HasPath("/drake/visualizer")
    slow = replay.LiveView(scn, rate=1e-3)                     # at most one frame in 1000 s
    run(scn, on_sample=slow)
    assert slow.frames == 1


def test_a_failing_sample_hook_is_not_read_as_a_divergence_and_a_failing_view_only_warns():
    from dynmod_drake.harness.recording import SampleHookError
    from dynmod_drake.harness.runner import run
    scn = variants(load_scenario(experiment_files()["joint_direct"]))["joint_direct_kinematic"]
    scn.duration = 0.3

    def hook(t, samples):
        if t > 0.1:
            raise RuntimeError("boom")
    with pytest.raises(SampleHookError, match="boom"):
        run(scn, on_sample=hook)
    view = replay.LiveView(scn, rate=1000.0)

    class Broken:
        def ForcedPublish(self, context):
            raise RuntimeError("no meshcat")
    view._diagram = Broken()
    result = run(scn, on_sample=view)
    assert not result.metrics["diverged"] and view.frames == 0
    assert any("live Meshcat view stopped" in w for w in result.metrics["warnings"])


def _replayed(tmp_path, model_file, n):
    """write_replay of a short made-up log of a scenario of ``model_file``."""
    from dynmod_drake.harness.scenarios import loads_scenario
    scn = variants(loads_scenario(f"name: own\nduration: 0.2\nrobot:\n  model: {model_file}\n  vendor: "
                                  "{type: pi_velocity, bandwidth: 5.0}\n", source="own.yaml"))["own"]
    t = np.arange(11) * 0.02
    q = 0.1 * np.outer(t, np.ones(n))
    return replay.write_replay(scn, {"t": t, "state": np.c_[q, 0 * q], "q_d": q}, tmp_path)


def test_a_model_whose_collision_meshes_drake_cannot_hull_is_replayed_from_its_visual_geometry(tmp_path):
    """Drake's SceneGraph makes a convex hull of every collision mesh and
    cannot for STL: the replay leaves the collision geometry out (the file's
    relative mesh references still found), and the dynamics are the file's."""
    import warnings

    from pydrake.geometry import Role
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from dynmod_drake.models import add_model
    from pathlib import Path
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "link.obj").write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\n"
                                                 "f 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    (tmp_path / "meshes" / "link.stl").write_text("solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n"
                                                 "vertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n")
    geometry = ('<visual><geometry><mesh filename="meshes/link.obj"/></geometry></visual>'
                '<collision><geometry><mesh filename="meshes/link.stl"/></geometry></collision>')
    text = (Path(__file__).parent / "data" / "two_link.urdf").read_text()
    for link in ("upper", "lower"):
        text = text.replace(f'<link name="{link}">', f'<link name="{link}">{geometry}')
    (tmp_path / "arm").mkdir()
    model = tmp_path / "arm" / "mesh_arm.urdf"
    text = text.replace('filename="meshes/', 'filename="../meshes/')
    model.write_text(text.replace('filename="../meshes/link.obj"', "filename='../meshes/link.obj'", 1))  # either quote
    plant, scene_graph = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.0)
    with pytest.raises(Exception, match="convex hull|MakeConvexHull|stl"):    # Drake's own parse of the file
        add_model(plant, str(model))
    plant, scene_graph = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.0)
    add_model(plant, str(model), visual_only=True)
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    assert inspector.NumGeometriesWithRole(Role.kProximity) == 0
    assert inspector.NumGeometriesWithRole(Role.kIllustration) == 2
    (tmp_path / "out").mkdir()
    r = _replayed(tmp_path / "out", model, 2)
    assert r["file"] == "replay.html" and (tmp_path / "out" / "replay.html").is_file()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dynamics = load_plant(str(model))
    assert dynamics.CalcTotalMass(dynamics.CreateDefaultContext()) == 3.0      # the links' 2 kg and 1 kg


def test_robots_of_example_robot_data_with_stl_collision_meshes_are_replayed(tmp_path):
    from conftest import example_robot_data
    import warnings
    model = example_robot_data() / "robots" / "so_arm_description" / "urdf" / "so100.urdf"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        n = load_plant(str(model)).num_positions()
        r = _replayed(tmp_path, model, n)
    assert r["file"] == "replay.html" and (tmp_path / "replay.html").stat().st_size > 3e6   # its meshes inside


@pytest.mark.parametrize("mention", [
    "<!-- <collision> was here -->",                           # a comment: removed before the collisions
    "<gazebo><plugin name='p'><![CDATA[ <collision> ]]></plugin></gazebo>",   # the stripping cuts it wrongly
])
def test_a_model_that_mentions_a_collision_tag_is_replayed_with_its_links(tmp_path, mention):
    """A ``<collision`` in a comment or in CDATA ahead of a real collision
    element: the replay still draws the robot (from the visual geometry, or,
    if the stripped text does not parse, from the file as it is)."""
    from pathlib import Path
    box = ('<visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual>'
           '<collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision>')
    text = (Path(__file__).parent / "data" / "two_link.urdf").read_text()
    text = text.replace('<link name="upper">', f'{mention}<link name="upper">{box}')
    model = tmp_path / "mentions.urdf"
    model.write_text(text)
    r = _replayed(tmp_path, model, 2)
    assert r["file"] == "replay.html" and (tmp_path / "replay.html").is_file(), r


PLANE_ARM = """<mujoco model="plane_arm">
  <worldbody>
    <geom name="ground" type="plane" size="1 1 0.1"/>
    <body name="upper" pos="0 0 0.1">
      <joint name="shoulder" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="1"/>
      <body name="lower" pos="0.3 0 0">
        <joint name="elbow" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="0.5"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_what_drake_says_of_a_replays_view_is_in_the_runs_line_not_raw_on_stderr(tmp_path, capfd):
    """A model with a ground plane (a HalfSpace, which Meshcat does not display): Drake's log line
    while the replay is built is one of the replay's notes, shown under the run's line; stderr
    holds dynmod's own lines only."""
    (tmp_path / "plane_arm.xml").write_text(PLANE_ARM)
    (tmp_path / "own.yaml").write_text("name: own\nrobot:\n  model: plane_arm.xml\n"
                                       "  vendor: {type: pi_velocity, bandwidth: 2.0}\n")
    out = tmp_path / "o"
    assert main(["reproduce", f"{tmp_path / 'own.yaml'}::own", "--out", str(out), "--duration", "0.3",
                 "--jobs", "1"]) == 0
    captured = capfd.readouterr()
    assert [line for line in captured.err.splitlines() if not line.startswith("dynmod: ")] == []
    notes = json.loads((out / "own" / "metrics.json").read_text())["replay"]["notes"]
    assert len(notes) == 1 and "HalfSpace" in notes[0]
    assert f"\n    replay: {notes[0]}\n" in captured.out
    assert (out / "own" / "replay.html").is_file()
