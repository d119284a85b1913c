"""replay.html: a self-contained Meshcat recording of a finished run, built
from its log (never inside the timed simulation).

The robot of the scenario's model file (its visual geometry) is posed at the
logged q frame by frame, at ``FPS`` frames per second of simulated time
(fewer for long runs, see :func:`frame_rate`), and the desired and the actual
tool path are drawn as two lines: the logged x_d and x of a task-space run,
or the task frame's position at the logged q_d and q where x_d or x is not
logged (joint-space runs). The HTML
holds Meshcat's viewer and the recording, so it plays offline in a browser.

The replay opens with its camera on the robot and its paths: the view
target at the centre of the sphere around every link origin and path point
of the replay, the camera on a fixed three-quarter direction at the
distance where that sphere fits Meshcat's 75 degree field of view
(:func:`camera_pose`).

Drake's Meshcat always serves its viewer (there is no way to make one
without its server in Drake 1.51), so a replay makes a Meshcat of its own on
127.0.0.1 at a free port (port 0), writes the file and destroys it before
it returns, without the "Meshcat listening" line: nothing listens once the
file is written. Only a live view (``dynmod reproduce --meshcat``,
:func:`meshcat`) keeps a Meshcat for the whole command, and its replays are
then loaded there too. Drake's Meshcat must be destroyed on the thread that
made it (a Dask worker runs its tasks on a worker thread; one destroyed at
interpreter exit on another thread aborts the process).
"""
import contextlib
import gc
import logging
import math
import threading
import time
import traceback
import warnings
from pathlib import Path

import numpy as np
from pydrake.geometry import Rgba

from ..validation import type_name

FPS = 32.0          # about 30 frames per second; 1/32 s is exact in binary, so frame k is at t = k / FPS
MAX_FRAMES = 2048   # longer runs: FPS halved until the frames fit (a 450 s run: 4 fps, 1801 frames)
MAX_LINE_POINTS = 8192   # the same rule for the points of each path line
LINES = (("paths/desired", Rgba(0.1, 0.7, 0.2, 1.0)), ("paths/actual", Rgba(0.85, 0.1, 0.1, 1.0)))   # green, red
FIELD_OF_VIEW = 75.0        # degrees, vertical: Meshcat's default perspective camera
VIEW_SIDE = np.array([1.0, -1.0, 1.0])    # of the two sides of the path's plane, the camera takes this one
VIEW_ELEVATION = (20.0, 50.0)   # degrees: the camera looks down at the target between these angles
VIEW_MARGIN = 1.15          # the sphere around the points spans 1 / VIEW_MARGIN of the field of view

_meshcat = None


def meshcat():
    """This process's Meshcat for a live view (created on first use,
    listening on 127.0.0.1 only; its address is ``web_url()``: the command
    prints it, Drake's own log line is dropped)."""
    global _meshcat
    if _meshcat is None:
        from pydrake.geometry import Meshcat, MeshcatParams
        with _without_listening_line():
            _meshcat = Meshcat(MeshcatParams(host="127.0.0.1"))
    return _meshcat


def _is_listening_line(record):
    return not record.getMessage().startswith("Meshcat listening for connections")


@contextlib.contextmanager
def _without_listening_line():
    """Drop Drake's "Meshcat listening for connections" log line meanwhile."""
    logger = logging.getLogger("drake")
    logger.addFilter(_is_listening_line)
    try:
        yield
    finally:
        logger.removeFilter(_is_listening_line)


def _recorder_meshcat():
    """A Meshcat for writing one replay: 127.0.0.1, a free port, no log line."""
    from pydrake.geometry import Meshcat, MeshcatParams
    with _without_listening_line():
        return Meshcat(MeshcatParams(host="127.0.0.1", port=0))


def camera_pose(points, path):
    """(camera position, target) in the world frame for a view of
    ``points`` (3 x N, the robot and its path) that shows ``path`` (3 x M)
    as much face on as a view from above allows: the target at the centre of
    the points' bounding box; the camera towards the normal of the plane the
    path spreads least across (its smallest principal axis, on the VIEW_SIDE
    side; VIEW_SIDE for a path in a horizontal plane), its elevation clipped
    to VIEW_ELEVATION, at the distance where the sphere around the box spans
    1 / VIEW_MARGIN of Meshcat's vertical field of view."""
    points, path = np.asarray(points, float), np.asarray(path, float)
    low, high = points.min(axis=1), points.max(axis=1)
    target = (low + high) / 2
    radius = max(np.linalg.norm(high - low) / 2, 0.1)
    normal = np.linalg.svd(path - path.mean(axis=1, keepdims=True), full_matrices=False)[0][:, -1]
    normal = normal if normal @ VIEW_SIDE >= 0 else -normal
    side = normal if np.hypot(*normal[:2]) > 0.1 else VIEW_SIDE
    azimuth = math.atan2(side[1], side[0])
    elevation = math.radians(np.clip(math.degrees(math.atan2(normal[2], np.hypot(*normal[:2]))),
                                     *VIEW_ELEVATION))
    direction = np.array([math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth),
                          math.sin(elevation)])
    distance = VIEW_MARGIN * radius / math.sin(math.radians(FIELD_OF_VIEW / 2))
    return target + distance * direction, target


def frame_rate(t_end, max_frames):
    """FPS, halved until frames at 0, 1/fps, ..., t_end number at most ``max_frames``."""
    fps = FPS
    while num_frames(t_end, fps) > max_frames:
        fps /= 2
    return fps


def num_frames(t_end, fps):
    """Frames at k / fps for k = 0, 1, ... up to ``t_end``."""
    return int(np.floor(t_end * fps + 1e-9)) + 1


def _sample(t, max_count):
    """(fps, times, log rows): the times k / fps up to the log's end (at most
    ``max_count`` of them) and, for each, the last log row at or before it."""
    fps = frame_rate(t[-1], max_count)
    times = np.arange(num_frames(t[-1], fps)) / fps
    return fps, times, np.searchsorted(t, times + 1e-9, side="right") - 1


def _tool_paths(log, rows, kinematics, nq):
    """(desired, actual) tool positions at ``rows``, 3 x len(rows) each: the
    logged x_d and x where the run logs them, else the task frame at the
    logged q_d and q."""
    def path(x_key, q_key):
        if x_key in log:
            return np.asarray(log[x_key])[rows].T
        return np.array([kinematics.position(q) for q in np.asarray(log[q_key])[rows, :nq]]).T
    return path("x_d", "q_d"), path("x", "state")


def write_replay(scn, log, outdir):
    """Write ``outdir/replay.html`` for a run of scenario ``scn`` with log
    ``log`` and return what it holds: {"file", "frames", "fps", "bytes",
    "seconds"} (the wall time to build it). A diverged run is replayed up to
    its last finite state. With a live view (:func:`meshcat`) on this thread
    the replay is loaded there; otherwise it is written with a Meshcat of its
    own, destroyed before this returns."""
    if _meshcat is not None and threading.current_thread() is threading.main_thread():
        mc = meshcat()
        mc.Delete()
        mc.DeleteRecording()
        return _write_replay(scn, log, outdir, mc)
    mc = _recorder_meshcat()
    try:
        return _write_replay(scn, log, outdir, mc)
    except BaseException as e:
        traceback.clear_frames(e.__traceback__)     # the frames must not keep mc beyond this thread
        raise
    finally:
        del mc          # the last reference: this Meshcat is destroyed here, on its own thread
        gc.collect()    # and so is anything a reference cycle kept


def _viewer(scn, mc, publish_period):
    """The scenario's robot (its model file's visual geometry) on Meshcat
    ``mc``: (diagram, plant, root context, plant context, visualizer)."""
    from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from ..models import ModelError, RobotModel, add_model
    # the file's visual geometry alone; if that text does not parse (a file the stripping cut
    # wrongly), the file as it is
    for visual_only in (True, False):
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        try:
            with warnings.catch_warnings():    # what the model needed is in the run's own warnings
                warnings.simplefilter("ignore")
                add_model(plant, RobotModel.from_config(scn.robot), visual_only=visual_only)
            break
        except ModelError:
            if not visual_only:
                raise
    plant.Finalize()
    visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, mc,
                                                MeshcatVisualizerParams(publish_period=publish_period))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    return diagram, plant, context, plant.GetMyMutableContextFromRoot(context), visualizer


class LiveView:
    """The robot of a run moving on this process's Meshcat while it is
    simulated (``dynmod reproduce --meshcat``): an ``on_sample`` callback of
    :func:`dynmod_drake.harness.runner.run` that poses the robot at the
    recorded q, at most ``rate`` times per wall-clock second (the simulation
    is not slowed to real time: the motion is shown as fast as it is
    computed; the replay written after the run plays it at its own pace)."""

    def __init__(self, scn, rate=30.0):
        mc = meshcat()
        mc.Delete()
        mc.DeleteRecording()
        from ..models import drake_log_collected
        self._quiet = drake_log_collected      # what Drake says of the view: the replay's notes say it
        with self._quiet():
            self._diagram, self._plant, self._context, self._plant_context, _ = _viewer(scn, mc, 1.0 / rate)
        self._nq = self._plant.num_positions()
        self._interval, self._last = 1.0 / rate, -np.inf
        self.frames = 0

    def __call__(self, t, samples):
        now = time.perf_counter()
        if self._interval is None or now - self._last < self._interval:
            return
        q = np.asarray(samples["state"])[:self._nq]
        if not np.all(np.isfinite(q)):
            return
        self._last = now
        try:
            self._context.SetTime(t)
            self._plant.SetPositions(self._plant_context, q)
            with self._quiet():
                self._diagram.ForcedPublish(self._context)
        except Exception as e:       # the view, not the run: warn once and stop showing
            self._interval = None
            warnings.warn(f"the live Meshcat view stopped at t = {t:g} s: {type_name(e)}: {e}",
                          RuntimeWarning, stacklevel=2)
            return
        self.frames += 1


def _write_replay(scn, log, outdir, mc):
    from pydrake.multibody.tree import BodyIndex

    from ..models import PlantKinematics

    start = time.perf_counter()
    state = np.asarray(log["state"])
    bad = ~np.all(np.isfinite(state), axis=1)
    t = np.asarray(log["t"])[:np.argmax(bad) if bad.any() else len(state)]   # up to the first non-finite state
    fps, times, rows = _sample(t, MAX_FRAMES)
    from ..models import ModelError, drake_log_collected
    # what Drake says of the view (e.g. that Meshcat does not display a HalfSpace, a ground plane)
    # goes into the replay's "notes", which the run's line shows, not on stderr; its other lines
    # (on contact, which a replay has none of) are dropped, as the model's parse drops them
    with drake_log_collected() as noted:
        try:
            diagram, plant, context, plant_context, visualizer = _viewer(scn, mc, 1 / fps)
        except ModelError as e:      # a file Drake's geometry cannot load: no replay, the run stands
            return dict(file=None, skipped=f"no replay: {' '.join(str(e).split())[:300]}")
        nq = plant.num_positions()

        bodies = [plant.get_body(BodyIndex(i)) for i in range(plant.num_bodies())]
        seen = []                                   # every body origin in every frame
        visualizer.StartRecording(set_transforms_while_recording=True)
        for time_k, row in zip(times, rows):
            context.SetTime(time_k)
            plant.SetPositions(plant_context, state[row, :nq])
            diagram.ForcedPublish(context)
            seen += [body.EvalPoseInWorld(plant_context).translation() for body in bodies]
        visualizer.StopRecording()
        visualizer.PublishRecording()
    notes = sorted({text for text in (" ".join(record.getMessage().split()) for record in noted) if "Meshcat" in text})

    seen_points = np.array(seen).T
    if plant.HasFrameNamed(scn.robot.task_frame):      # the task frame's path (a model may have no such frame)
        _, _, line_rows = _sample(t, MAX_LINE_POINTS)
        paths = _tool_paths(log, line_rows, PlantKinematics(plant, scn.robot.task_frame), nq)
        for (path, rgba), points in zip(LINES, paths):
            mc.SetLine(path, np.asfortranarray(points, dtype=float), 2.0, rgba)
        path = np.hstack([p[:, np.all(np.isfinite(p), axis=0)] for p in paths])
    else:
        path = seen_points
    mc.SetCameraPose(*camera_pose(np.hstack([seen_points, path]), path))

    out = Path(outdir) / "replay.html"
    out.write_text(mc.StaticHtml())
    return {"file": out.name, "frames": len(times), "fps": fps, "bytes": out.stat().st_size,
            "seconds": time.perf_counter() - start, **({"notes": notes} if notes else {})}
