"""The hardware path rehearsed against the simulated UR controller (a separate
process on this machine, dynmod_drake.hardware.simur): the same driver loop
as on a real UR, compared with the lockstep simulation, and the safety stops,
each asserting what the robot received. Rehearsals are a few seconds long."""
import signal
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from dynmod_drake.hardware.joints import JointMap
from dynmod_drake.models import RobotModel
from dynmod_drake.hardware.loop import StartRefused, run_on_robot
from dynmod_drake.hardware.simur import SimulatedUR
from dynmod_drake.harness.metrics import error_norms
from dynmod_drake.harness.runner import run
from dynmod_drake.harness.scenarios import load_scenario, variants


def joint_direct(duration):
    scn = variants(load_scenario("experiments/joint_direct.yaml"))["joint_direct"]
    scn.duration = duration
    scn.hardware.robot_period = 0.002          # e-Series, 500 Hz: the 20 ms outer loop every 10 periods
    # the lockstep model's vendor takes each velocity command at once: an acceleration that never binds
    scn.hardware.speed_acceleration = 1000.0
    # tests share loaded cores: a watchdog that tolerates a 0.5 s stall, except where the stall is the test
    scn.hardware.watchdog_frequency = 2.0
    return scn


def once_from(k0, action):
    """on_period: ``action()`` in the first period k >= k0 (periods can be missed)."""
    done, sent = [], []

    def hook(k):
        sent.append(k)                    # one call per period whose command was sent
        if k >= k0 and not done:
            done.append(k)
            hook.sent_before = len(sent)
            action()
    hook.done = done
    return hook


def rehearse(scn, **kwargs):
    faults = kwargs.pop("faults", None)
    q_start = kwargs.pop("q_start", None)
    with SimulatedUR(scn, faults=faults, q_start=q_start) as ur:
        try:
            result = run_on_robot(scn, ur.control, ur.receive, **kwargs)
            qd_end = np.array(ur.receive.getActualQd())
        finally:
            calls = ur.close()
    return result, calls, qd_end


def names(calls):
    return [c[1] for c in calls if c[1] != "server timing"]


@pytest.mark.slow                     # seconds of real time
def test_rehearsal_matches_lockstep():
    """3 s of joint_direct in real time against the lockstep run of the same
    scenario. The rehearsal applies each command one robot period (2 ms) after
    the lockstep simulation would, and a loaded machine delays periods (the
    driver's and the simulated robot's); over a delay D the joints, at
    |q_d'| <= 2 rad/s each, move by at most 2 sqrt(3) D rad. The error norms
    must agree within that for D = 2 periods + the worst lateness measured on
    both sides, and never looser than 1 deg (four periods of delay: 0.8 deg)."""
    scn = joint_direct(3.0)
    with SimulatedUR(scn) as ur:
        result = run_on_robot(scn, ur.control, ur.receive)
        calls = ur.close()
    lock = run(scn)
    assert result.reason == "completed"
    a = error_norms(result.log, "joint")
    b = np.interp(result.log["t"], lock.log["t"], error_norms(lock.log, "joint"))
    assert result.log["t"][-1] > 2.9
    hw = result.metrics["hardware"]
    server_late = [c[3] for c in calls if c[1] == "server timing"][0]
    delay = 2 * scn.hardware.robot_period + hw["lateness_max_ms"] * 1e-3 + server_late
    tolerance = max(1.0, np.degrees(2.0 * np.sqrt(3) * delay))
    assert np.max(np.abs(a - b)) < tolerance
    assert hw["periods"] + hw["missed_periods"] >= 1400
    # the robot got a speedJ in each period (each one kicks the watchdog: no kickWatchdog,
    # which would overwrite the command on a UR), then the stop
    assert names(calls)[:2] == ["setWatchdog", "speedJ"]
    assert names(calls).count("speedJ") == hw["periods"]
    assert "kickWatchdog" not in names(calls)
    assert names(calls)[-3:] == ["speedStop", "stopScript", "script stopped"]


def test_joint_map_of_the_ur10():
    scn = variants(load_scenario("experiments/ur10_tracking.yaml"))["ur10_tracking"]
    joints = JointMap(RobotModel.from_config(scn.robot))
    assert joints.n_full == 6 and joints.n == 3
    full = joints.full_q0(scn.q0)
    assert np.allclose(joints.reduce(full), scn.q0)
    assert np.allclose(full[3:], [0.0, -1.57, 0.0])
    assert np.all(np.isfinite(joints.velocity_limit)) and np.all(joints.velocity_limit > 0)


@pytest.mark.slow                     # seconds of real time
def test_cli_run_sim_writes_log_metrics_figures_and_timing(tmp_path):
    import json

    from dynmod_drake.app.cli import main
    code = main(["run", "experiments/joint_direct.yaml", "--robot", "sim", "--duration", "1.0",
                 "--out", str(tmp_path)])
    assert code == 0
    out = tmp_path / "joint_direct"
    for name in ("log.npz", "timing.npz", "timing.png", "errors.png", "metrics.json"):
        assert (out / name).is_file(), name
    metrics = json.loads((out / "metrics.json").read_text())
    hw = metrics["hardware"]
    for key in ("lateness_p50_ms", "lateness_p99_ms", "lateness_max_ms", "missed_periods", "clamped_total"):
        assert key in hw
    assert hw["stop_reason"] == "completed" and hw["robot_period"] == 0.002
    timing = dict(np.load(out / "timing.npz"))
    assert len(timing["length"]) == hw["periods"]
    # the command's round trip is a part of the period's compute time
    assert np.all(timing["sent"] > 0) and np.all(timing["sent"] <= timing["compute"])
    assert 0 < hw["command_p99_ms"] <= hw["compute_p99_ms"]


def test_cli_run_ur_without_host_is_an_error(capsys):
    from dynmod_drake.app.cli import main
    assert main(["run", "experiments/joint_direct.yaml", "--robot", "ur", "--dry-run"]) == 2   # bad input
    assert "--host" in capsys.readouterr().err


# -- safety stops, each on the rehearsal, asserting what the robot received --------------

def _after(calls, name):
    """The calls after the first ``name``."""
    i = names(calls).index(name)
    return calls[i + 1:]


def test_far_start_is_refused_and_nothing_is_sent():
    scn = joint_direct(1.0)
    q_start = np.array(scn.q0) + [0.0, 0.3, 0.0]
    with SimulatedUR(scn, q_start=q_start) as ur:
        with pytest.raises(StartRefused, match=r"joint2 is \+0.300 rad from q0.*Move the robot to q0"):
            run_on_robot(scn, ur.control, ur.receive)
        calls = ur.close()
    assert names(calls) == []


def test_stall_trips_the_watchdog():
    """The controller stalls 0.5 s at t = 0.5 s; the watchdog (4 Hz) stops
    the arm 0.25 s into the stall; the next command is refused and the run ends
    with the stop calls; the arm is at rest."""
    import time
    scn = joint_direct(2.0)
    scn.hardware.watchdog_frequency = 4.0       # 0.25 s: tripped by the 0.5 s stall, not by a loaded machine's
    hook = once_from(250, lambda: time.sleep(0.5))
    result, calls, qd_end = rehearse(scn, on_period=hook)
    trip = [c for c in calls if c[1] == "watchdog stop"]
    assert len(trip) == 1 and hook.done, result.reason
    dt, timeout = scn.hardware.robot_period, 1.0 / scn.hardware.watchdog_frequency
    # checked once per cycle of the simulated controller, later when that runs late itself
    server_late = [c[3] for c in calls if c[1] == "server timing"][0]
    assert timeout <= trip[0][2] <= timeout + 2 * dt + server_late
    before = names(calls)[: names(calls).index("watchdog stop")]
    assert before.count("speedJ") == hook.sent_before          # during the stall, after the stalled period's command
    assert "refused" in result.reason
    assert names(_after(calls, "watchdog stop"))[-2:] == ["speedStop", "stopScript"]
    assert np.max(np.abs(qd_end)) < 0.05


def test_divergence_sends_a_stop():
    scn = joint_direct(2.0)
    scn.divergence_limit = 0.01            # rad: the tracking error passes it within the first second
    result, calls, _ = rehearse(scn)
    assert result.metrics["diverged"] and result.reason.startswith("diverged")
    assert result.metrics["diverged_at"] < 1.0
    assert names(calls)[-3:] == ["speedStop", "stopScript", "script stopped"]
    assert len(result.log["t"]) >= 1            # the log up to the stop is kept


def test_ctrl_c_sends_a_stop():
    scn = joint_direct(2.0)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        hook = once_from(200, lambda: signal.raise_signal(signal.SIGINT))
        result, calls, _ = rehearse(scn, on_period=hook)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert result.reason == "interrupted (Ctrl-C)"
    assert names(calls)[-3:] == ["speedStop", "stopScript", "script stopped"]
    assert result.log["t"][-1] == pytest.approx(hook.done[0] * scn.hardware.robot_period, abs=0.05)


def test_a_ctrl_c_the_loop_acted_on_does_not_stop_what_follows():
    """With dynmod's own handlers (which keep a stop that Python drops), the
    rehearsal's Ctrl-C ends the run, and the lockstep comparison that
    ``dynmod run --lockstep`` simulates afterwards still runs."""
    from dynmod_drake.app.cli import _catch_signals, _restore_signals
    from dynmod_drake.hardware.session import compare_with_lockstep
    scn = joint_direct(1.0)
    terminal = signal.signal(signal.SIGINT, signal.default_int_handler)    # CI's shell ignores SIGINT
    previous = _catch_signals()
    try:
        result, _, _ = rehearse(scn, on_period=once_from(200, lambda: signal.raise_signal(signal.SIGINT)))
        assert result.reason == "interrupted (Ctrl-C)"
        assert compare_with_lockstep(scn, result)["max_abs_difference"] >= 0
    finally:
        _restore_signals(previous)
        signal.signal(signal.SIGINT, terminal)


def test_a_stop_turned_into_another_error_in_the_loop_is_an_interruption_and_acted_on():
    """A Ctrl-C that a library turned into its own error (the stop recorded by
    dynmod's handler, harness/stopping.py) ends the run as an interruption,
    and the stop is cleared for what follows (the outputs, the lockstep run)."""
    from dynmod_drake.harness import stopping

    def converted():
        stopping.request(signal.SIGINT)
        raise RuntimeError("a library's own error for the KeyboardInterrupt")
    try:
        result, calls, _ = rehearse(joint_direct(1.0), on_period=once_from(100, converted))
        assert result.reason == "interrupted (Ctrl-C)" and not stopping.requested()
        assert names(calls)[-3:] == ["speedStop", "stopScript", "script stopped"]
    finally:
        stopping.clear()


def test_a_sigterm_is_recorded_as_one():
    """dynmod's handler of SIGTERM (a service manager's stop) ends the
    rehearsal as Ctrl-C does, and the run says which signal it was."""
    from dynmod_drake.app.cli import _catch_signals, _restore_signals
    previous = _catch_signals()
    try:
        result, calls, _ = rehearse(joint_direct(1.0), on_period=once_from(100, lambda: signal.raise_signal(
            signal.SIGTERM)))
    finally:
        _restore_signals(previous)
    assert result.reason == "interrupted (SIGTERM)"
    assert names(calls)[-3:] == ["speedStop", "stopScript", "script stopped"]


def test_protective_stop_ends_the_run():
    scn = joint_direct(2.0)
    result, calls, _ = rehearse(scn, faults={"protective_stop_at": 0.6})
    assert result.reason == "protective stop"
    after = names(_after(calls, "protective stop"))
    assert after[-2:] == ["speedStop", "stopScript"]
    assert after.count("speedJ") <= 2            # sent before the flag was read
    assert result.log["t"][-1] < 0.7


@pytest.mark.slow                     # seconds of real time
def test_a_protective_stop_of_dynmod_run_says_what_the_simulated_arm_saw():
    """The run's stop reason was "protective stop" alone, though the simulated arm knew why."""
    from dynmod_drake.hardware.session import run_session
    result, _ = run_session(joint_direct(1.0), robot="sim", sim_options={"faults": {"protective_stop_at": 0.4}})
    assert result.reason == result.metrics["hardware"]["stop_reason"] == "protective stop (injected at 0.4 s)"

def test_dry_run_sends_nothing():
    from dynmod_drake.hardware.session import run_session
    scn = joint_direct(0.5)
    result, calls = run_session(scn, robot="sim", dry_run=True)
    assert result.reason == "completed" and result.metrics["hardware"]["dry_run"]
    assert names(calls) == []                    # not even the watchdog: nothing reached the robot
    assert len(result.log["t"]) > 10 and np.all(np.isfinite(result.log["q_c"]))


def test_a_tick_grid_off_the_robot_periods_is_refused_naming_the_field_that_sets_it():
    """The outer ticks fall on robot periods: a periodic loop's grid is its
    schedule.period, a jittered loop's its schedule.grid; the refusal names
    that field (schedule.grid does nothing without jitter)."""
    from dynmod_drake.hardware.loop import check_periods
    from dynmod_drake.harness.scenarios import override
    from dynmod_drake.validation import InputError
    periodic = override(joint_direct(1.0), {"hardware": {"robot_period": 0.003}})       # 20 ms / 3 ms
    with pytest.raises(InputError, match=r"tick grid \(0.02 s: schedule.period\) .* set schedule.period "):
        check_periods(periodic)
    ur10 = variants(load_scenario("experiments/ur10_tracking.yaml"))["ur10_tracking"]
    assert ur10.schedule.jitter and not ur10.schedule.grid          # the grid: period / 40 = 5 ms
    jittered = override(ur10, {"hardware": {"robot_period": 0.002}})                     # 5 ms / 2 ms
    with pytest.raises(InputError, match=r"tick grid \(0.005 s: schedule.grid\) .* set schedule.grid "):
        check_periods(jittered)
    assert check_periods(override(ur10, {"hardware": {"robot_period": 0.0025}})) == 2


def test_prepare_gives_a_changed_copy_and_leaves_the_scenario_as_it_was():
    """dynmod run's command line (--period, --duration, --speed-acceleration)
    and the two-rate loop's adaptation period at the robot period reach the
    run through the one override mechanism: a new scenario with those values
    and a note for the derived change; the loaded scenario is not touched (so
    that the lockstep comparison and a second session start from the file)."""
    from dynmod_drake.hardware.session import prepare
    from dynmod_drake.harness.scenarios import config_hash
    scn = variants(load_scenario("experiments/ur10_tracking.yaml"))["ur10_tracking_multirate"]
    assert scn.schedule.adaptation_period and scn.hardware.robot_period != 0.008
    before = config_hash(scn)
    new, notes = prepare(scn, period=0.008, duration=3.0, speed_acceleration=20.0)
    assert config_hash(scn) == before and config_hash(new) != before
    assert (new.hardware.robot_period, new.duration, new.hardware.speed_acceleration) == (0.008, 3.0, 20.0)
    assert new.schedule.adaptation_period == 0.008
    assert len(notes) == 1 and "schedule.adaptation_period" in notes[0]
    same, notes = prepare(scn)
    assert config_hash(same) == before and notes == []


@pytest.mark.parametrize("changes, message", [
    (dict(period=1e-9), r"duration 0.5 s at --period 1e-09 s is 5e\+08 robot periods; a run takes at most 10000000"),
    (dict(duration=1e308), r"--duration 1e\+308 s at hardware.robot_period 0.002 s is inf robot periods"),
])
def test_a_run_longer_than_the_timing_log_holds_is_refused_before_anything_is_allocated(changes, message):
    """dynmod run allocates its timing log for every robot period at the
    start: a duration / period beyond MAX_ROBOT_PERIODS (a typo such as
    --period 1e-9) is one line naming the option, not a MemoryError."""
    from dynmod_drake.hardware.session import MAX_ROBOT_PERIODS, prepare
    from dynmod_drake.validation import InputError
    assert MAX_ROBOT_PERIODS * 32 <= 512 * 2 ** 20
    with pytest.raises(InputError, match=message):
        prepare(joint_direct(0.5), **changes)


class _SixJoints:
    """A simulated UR's interfaces seen as a real UR's: six joints, those past
    the model's at fixed angles ``extra``; the commands' entries for them are
    recorded (``sent``) and the model's entries go to the simulated robot."""

    def __init__(self, ur, extra):
        self._ur, self.extra, self.sent = ur, list(extra), []

    def __getattr__(self, name):
        return getattr(self._ur, name)

    def getActualQ(self):
        return self._ur.getActualQ() + self.extra

    def getActualQd(self):
        return self._ur.getActualQd() + [0.0] * len(self.extra)

    def _forward(self, name, values, *args):
        n = len(values) - len(self.extra)
        self.sent.append((name, list(values[n:])))
        return getattr(self._ur, name)(values[:n], *args)

    def servoJ(self, q, *args):
        return self._forward("servoJ", q, *args)

    def speedJ(self, qd, *args):
        return self._forward("speedJ", qd, *args)


@pytest.mark.parametrize("file, kept", [("joint_pid.yaml", "angles"), ("joint_direct.yaml", "velocity 0")])
def test_the_joints_past_a_smaller_model_keep_still(file, kept):
    """On a UR (six joints) a three-joint model drives the first three; the
    other three keep still: with position commands (servoJ) they are sent
    their angles at the start, never 0 rad; with velocity commands (speedJ)
    velocity 0."""
    scn = variants(load_scenario(f"experiments/{file}"))[file[:-5]]
    scn.duration, scn.hardware.robot_period, scn.hardware.watchdog_frequency = 0.2, 0.002, 2.0
    scn.hardware.speed_acceleration = 1000.0
    extra = [0.3, -0.2, 0.1]
    with SimulatedUR(scn) as ur:
        control, receive = _SixJoints(ur.control, extra), _SixJoints(ur.receive, extra)
        result = run_on_robot(scn, control, receive)
    assert result.reason == "completed"
    commands = [values for name, values in control.sent if name in ("servoJ", "speedJ")]
    assert len(commands) >= 50
    assert all(values == (extra if kept == "angles" else [0.0, 0.0, 0.0]) for values in commands), commands[:3]


def _gripper_arm(tmp_path):
    """The two-link arm unattached to the world, with a mimic pair of fingers on its lower link."""
    text = (Path(__file__).parent / "data" / "two_link.urdf").read_text()
    text = text.replace('<link name="world"/>', "").replace(
        '<joint name="fix" type="fixed"><parent link="world"/><child link="base"/></joint>', "")
    finger = ('<link name="{0}"><inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" '
              'ixz="0" iyz="0"/></inertial></link><joint name="{0}" type="prismatic"><parent link="lower"/>'
              '<child link="{0}"/><axis xyz="{1} 0 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/>'
              '{2}</joint>')
    text = text.replace("</robot>", finger.format("g1", 1, "") + finger.format(
        "g2", -1, '<mimic joint="g1" multiplier="1" offset="0"/>') + "</robot>")
    path = tmp_path / "gripper_arm.urdf"
    path.write_text(text)
    return str(path)


def test_joint_map_leaves_a_held_mimic_pair_out_of_the_robot_and_keeps_the_base_pose(tmp_path):
    """The robot's full vector is the joints a command drives: a held mimic
    pair is not in it (Drake refuses to drive a coupled joint), the fingers
    stay at their held position in the full plant, and that plant (the
    simulated UR's tool pose) stands at robot.base_pose as the controller's
    does. What the file lacks (its root's weld) is said once."""
    import warnings

    from dynmod_drake.hardware.ursim import _Kinematics
    from dynmod_drake.models import ModelWarning
    model = RobotModel(_gripper_arm(tmp_path), hold={"g1": 0.01, "g2": 0.01}, base_pose=[1.0, 2.0, 0.5, 0, 0, 0])
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        joints = JointMap(model)
    said = [str(w.message) for w in said if issubclass(w.category, ModelWarning)]
    assert len(said) == 1 and "not attached to the world" in said[0]
    assert joints.names == joints.moving_names == ["shoulder", "elbow"] and joints.n_full == joints.n == 2
    assert np.allclose(joints.full_q0([0.3, -0.2]), [0.3, -0.2])
    plant = joints.full_plant
    context = plant.CreateDefaultContext()
    finger = plant.GetBodyByName("g1").EvalPoseInWorld(context).translation()
    lower = plant.GetBodyByName("lower").EvalPoseInWorld(context).translation()
    assert np.allclose(lower, [1.0, 2.0, 0.0]) and np.allclose(finger - lower, [0.01, 0, 0])
    scn = SimpleNamespace(robot=SimpleNamespace(task_frame="lower"))
    assert np.allclose(_Kinematics(scn, joints).evaluate(np.zeros(6), np.zeros(6))["pose"][:3], [1.0, 2.0, 0.0])


@pytest.mark.slow                     # a second of real time
def test_a_run_of_a_prismatic_and_a_revolute_joint_reports_m_and_deg(tmp_path, capsys):
    """dynmod run of an arm whose elbow slides: the revolute joint's error in
    degrees, the prismatic one's in metres (as dynmod reproduce reports it),
    in the metrics, the console line and the lockstep comparison."""
    import json

    from dynmod_drake.app.cli import main
    text = (Path(__file__).parent / "data" / "two_link.urdf").read_text()
    elbow = '<joint name="elbow" type="revolute">'
    assert elbow in text
    (tmp_path / "slide.urdf").write_text(text.replace(elbow, '<joint name="elbow" type="prismatic">').replace(
        '<limit lower="-3" upper="3" effort="100" velocity="3"/><dynamics damping="0.3"/>',
        '<limit lower="-0.3" upper="0.3" effort="100" velocity="1"/><dynamics damping="0.3"/>'))
    (tmp_path / "slide.yaml").write_text(f"name: slide\nduration: 0.5\nq0: [0.1, 0.0]\nrobot:\n  model: "
                                         f"{tmp_path / 'slide.urdf'}\n  vendor: {{type: pi_velocity, bandwidth: 5.0}}\n")
    assert main(["run", str(tmp_path / "slide.yaml"), "--robot", "sim", "--lockstep", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    metrics = json.loads((tmp_path / "slide" / "metrics.json").read_text())
    assert metrics["units"] == "deg, m" and metrics["joint_units"] == ["deg", "m"]
    log = dict(np.load(tmp_path / "slide" / "log.npz"))
    by_hand = np.hypot(np.degrees(log["error"][:, 0]), log["error"][:, 1])
    assert metrics["final_error"] == pytest.approx(by_hand[-1], rel=1e-12)
    assert " deg, m -> " in out.splitlines()[0] and "deg, m (at t = " in out.splitlines()[1]
    assert metrics["lockstep"]["units"] == "deg, m"


class _ClockJump:
    """A simulated UR's receive interface whose timestamps run ``jump``
    seconds ahead once ``start()`` is called: the loop sees periods pass that
    it did not run."""

    def __init__(self, receive, jump):
        self._receive, self._jump, self._offset = receive, jump, 0.0

    def __getattr__(self, name):
        return getattr(self._receive, name)

    def start(self):
        self._offset = self._jump

    def getTimestamp(self):
        return self._receive.getTimestamp() + self._offset


@pytest.mark.parametrize("at", [20, 48])
def test_periods_the_robot_clock_passed_are_counted_as_missed_also_at_the_end(at):
    """A run of 50 periods whose robot clock jumps two periods ahead after
    period ``at`` (the next state the loop reads is stamped two periods on):
    the period passed is missed, in the middle of the run and at its end
    (where the run stops without it), and the run covers its 50 periods
    (the periods run and missed count them)."""
    scn = joint_direct(0.1)
    dt = scn.hardware.robot_period
    with SimulatedUR(scn) as ur:
        receive = _ClockJump(ur.receive, 2 * dt)
        try:
            result = run_on_robot(scn, ur.control, receive, on_period=lambda k: k == at and receive.start())
        finally:
            ur.close()
    hw = result.metrics["hardware"]
    assert result.reason == "completed"
    # (more than 50 only after a stall of more than an outer period, whose excess the controller drops)
    assert hw["missed_periods"] >= 1 and hw["periods"] + hw["missed_periods"] >= 50, hw
    # a jump in the middle: missed between two periods run (marked in the timing), none at the end; a jump
    # at the end: missed at the end
    if at == 20:
        assert hw["missed_at_end"] == 0 and np.sum(result.timing["missed"]) >= 1, hw
    else:
        assert hw["missed_at_end"] >= 1, hw
    assert result.metrics["sim_seconds"] == pytest.approx(0.1)


def test_a_mimic_pair_is_held_by_default_and_a_default_outside_its_limits_is_said(tmp_path):
    """With robot.joints not given, both fingers of the pair are held (not driven: that was refused,
    blaming --joints); held at their default 0, below the lower limit 0.01 the file gives them,
    as an explicit robot.hold there is, the warnings say so."""
    import warnings

    from dynmod_drake.models import ModelWarning, load_plant
    path = tmp_path / "narrow.urdf"
    path.write_text(Path(_gripper_arm(tmp_path)).read_text().replace('lower="0" upper="0.04"',
                                                                       'lower="0.01" upper="0.04"'))
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        plant = load_plant(RobotModel(str(path)))
    said = [str(w.message) for w in said if issubclass(w.category, ModelWarning)]
    assert plant.num_velocities() == 2 and plant.num_constraints() == 0
    assert any("the joints of its mimic pairs ['g1', 'g2'] are held at their default positions" in w for w in said)
    for g in ("g1", "g2"):
        assert any(f"the default (a mimic pair) holds joint '{g}' at 0 m, outside its limits [0.01, 0.04] m" in w
                   for w in said), said


def test_a_command_that_is_not_finite_is_never_sent():
    """The command limits clamp with np.clip, which lets NaN through: the runner ends the run as
    diverged before the loop sends it."""
    from types import SimpleNamespace

    from dynmod_drake.hardware.loop import ControllerRunner
    from dynmod_drake.validation import DivergedError
    runner = ControllerRunner(joint_direct(1.0))
    q0 = np.zeros(runner.n)
    runner.start(q0, q0)
    assert np.all(np.isfinite(runner.step(0.0, 0.002, q0, q0)))
    runner._command = SimpleNamespace(Eval=lambda context: np.array([0.1, np.nan, 0.0]))
    with pytest.raises(DivergedError, match=r"the controller's command is not finite \(\[0.1 nan 0. \]\)"):
        runner.step(0.002, 0.004, q0, q0)
