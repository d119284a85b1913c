"""``dynmod run``: one scenario on a robot (``ur``: a UR through ur_rtde;
``sim``: the rehearsal against the simulated UR controller) in real time,
and what it writes: the same log.npz and metrics.json as a lockstep run,
plus the loop's timing (timing.npz, timing.png)."""
from pathlib import Path

import numpy as np

from ..control.schedule import TickSchedule
from ..harness.files import write_json
from ..harness.scenarios import override
from ..models import RobotModel
from ..validation import InputError
from .loop import check_periods, run_on_robot

#: the most robot periods one ``dynmod run`` takes (5.6 h at 2 ms): its timing log is allocated at the start
MAX_ROBOT_PERIODS = 10_000_000
#: rad/s^2: the largest speedJ acceleration ur_rtde takes (its wrapper raises above it, on the first command)
UR_SPEED_ACCELERATION_MAX = 40.0


def prepare(scn, *, period=None, duration=None, speed_acceleration=None):
    """The scenario as it runs on the robot, and the notes on what was
    changed: its robot period (``period`` overrides hardware.robot_period,
    ``speed_acceleration`` hardware.speed_acceleration, ``duration`` the
    file's); with a two-rate loop (``schedule.adaptation_period``) the
    adaptation period set to the robot period (every measurement feeds the
    laws); with a jittered outer loop whose tick grid is not a whole number
    of robot periods, the tick grid set to the robot period (each a note;
    the lockstep comparison must use the same scenario). Every change goes
    through ``harness.scenarios.override``; ``scn`` is left as it was."""
    if scn.robot.ideal_inner_loop:
        raise InputError(f"robot.ideal_inner_loop: the run {scn.name} replaces the robot by the vendor's "
                         "reference (an analysis in simulation); dynmod run needs a run with a robot")
    notes, changes = [], {}
    if period:
        changes["hardware"] = {"robot_period": float(period)}
    if speed_acceleration is not None:
        changes.setdefault("hardware", {})["speed_acceleration"] = float(speed_acceleration)
    if duration is not None:
        changes["duration"] = float(duration)
    scn = override(scn, changes, where="")
    where = f"--period {period:g}" if period else "hardware.robot_period"
    dt, sc = scn.hardware.robot_period, scn.schedule
    periods = scn.duration / dt
    length = f"--duration {duration:g}" if duration is not None else f"duration {scn.duration:g}"
    rate = f"--period {period:g}" if period else f"hardware.robot_period {dt:g}"
    if periods < 1:
        raise InputError(f"{length} s is shorter than one robot period ({rate} s): the run would take no "
                         "measurement")
    if not periods <= MAX_ROBOT_PERIODS:
        raise InputError(f"{length} s at {rate} s is {periods:.3g} robot periods; a run takes at most "
                         f"{MAX_ROBOT_PERIODS} (its timing log is kept in memory, 32 bytes a period)")
    if TickSchedule.from_config(sc).adaptation_ratio and sc.adaptation_period != dt:     # two rates
        scn = override(scn, {"schedule": {"adaptation_period": dt}}, where="")
        notes.append(f"schedule.adaptation_period set to the robot period {dt:g} s (the laws adapt on every "
                     "measurement)")
    try:
        check_periods(scn)
    except InputError as e:
        if not scn.schedule.jitter:
            raise InputError(f"{where}: {e}") from None
        scn = override(scn, {"schedule": {"grid": scn.hardware.robot_period}}, where="")
        notes.append(f"schedule.grid set to the robot period {scn.hardware.robot_period:g} s "
                     "(the jittered ticks fall on robot periods)")
        try:
            check_periods(scn)
        except InputError as e:
            raise InputError(f"{where}: {e}") from None
    return scn, notes


def check_six_joints(scn, joints=None):
    """A UR arm has six joints (its RTDE state and commands carry six): a
    model of more is an InputError (one of fewer moves the first ones)."""
    from .joints import JointMap
    joints = joints or JointMap(RobotModel.from_config(scn.robot))
    if joints.n_full > 6:
        raise InputError(f"robot.model: {scn.robot.model} has {joints.n_full} joints; a UR arm has 6 (its RTDE "
                         "state and commands carry six): run this model with dynmod reproduce")


def check_command_limits(scn):
    """A real robot's commands are clamped to the model file's joint limits:
    every moving joint needs finite ones; and a velocity-commanded UR takes
    a speedJ acceleration of at most :data:`UR_SPEED_ACCELERATION_MAX` (an
    InputError otherwise, before anything connects)."""
    from .joints import JointMap
    joints = JointMap(RobotModel.from_config(scn.robot))
    check_six_joints(scn, joints)
    for kind, values in (("velocity", joints.velocity_limit), ("position", joints.position_lower),
                         ("position", joints.position_upper)):
        bad = [name for name, v in zip(joints.moving_names, values) if not np.isfinite(v)]
        if bad:
            raise InputError(f"robot.model: {scn.robot.model} gives no {kind} limit for the joints "
                             f"{', '.join(bad)}; the commands to a real robot are clamped to its limits")
    still = [name for name, v in zip(joints.moving_names, joints.velocity_limit) if not v > 0]
    if still:
        raise InputError(f"robot.model: {scn.robot.model} gives the joint{'s' * (len(still) > 1)} {', '.join(still)} "
                         "a velocity limit of 0 "
                         "(often a placeholder); the commands to a real robot are clamped to its limits, so they "
                         "would not move")
    a = scn.hardware.speed_acceleration
    if scn.robot.vendor.type == "pi_velocity" and a > UR_SPEED_ACCELERATION_MAX:
        raise InputError(f"hardware.speed_acceleration (or --speed-acceleration) must be at most "
                         f"{UR_SPEED_ACCELERATION_MAX:g} rad/s^2 on a UR (ur_rtde's speedJ range), got {a:g}")


def run_session(scn, *, robot, host=None, dry_run=False, sim_options=None):
    """Run ``scn`` on ``robot`` ("sim" or "ur"); returns (HardwareResult,
    the calls the simulated controller received or None)."""
    if robot == "sim":
        from .simur import SimulatedUR, server_error
        with SimulatedUR(scn, **(sim_options or {})) as ur:
            try:
                result = run_on_robot(scn, None if dry_run else ur.control, ur.receive, dry_run=dry_run)
            finally:
                calls = ur.close()
        for call in calls or []:
            if call[1] == "server timing":     # the simulated robot's own real-time record
                result.metrics["hardware"]["sim_server"] = dict(late_cycles=call[2], max_late_ms=call[3] * 1e3)
        failure = server_error(calls)
        if failure and failure != "interrupted":
            result.reason = f"the simulated robot failed: {failure}"
            result.metrics["hardware"]["stop_reason"] = result.reason
        why = next((c[2] for c in calls or [] if c[1] == "protective stop" and len(c) > 2), None)
        if result.reason == "protective stop" and why:      # what the simulated arm saw (a UR's log says it)
            result.reason = f"protective stop ({why})"
            result.metrics["hardware"]["stop_reason"] = result.reason
        return result, calls
    if robot != "ur":
        raise InputError(f"--robot must be sim or ur, got {robot!r}")
    if not host:
        raise InputError("--robot ur needs --host ADDRESS (the robot's IP address)")
    check_command_limits(scn)
    from .ur import connect, disconnect
    control, receive = connect(host, period=scn.hardware.robot_period, dry_run=dry_run)
    result = None
    try:
        result = run_on_robot(scn, control, receive, dry_run=dry_run)
        return result, None
    finally:
        disconnect(control, receive, silent=result is not None and result.silent)


def compare_with_lockstep(scn, result):
    """The lockstep simulation of the same scenario (same tick grid, same
    duration) against a real-time run: the error norms at the run's log
    times, their largest difference, and each side's RMS and max over the
    last 5 s (the lockstep metrics' units)."""
    from ..harness.metrics import error_norms
    from ..harness.recipes import ERROR_KIND
    from ..harness.runner import run
    lock = run(scn)
    kind = ERROR_KIND[scn.controller]
    t = result.log["t"]
    units = lock.metrics["joint_units"]
    ours = error_norms(result.log, kind, units)
    theirs = np.interp(t, lock.log["t"], error_norms(lock.log, kind, units))
    worst = int(np.argmax(np.abs(ours - theirs))) if len(t) else 0
    return dict(units=lock.metrics["units"], max_abs_difference=float(np.max(np.abs(ours - theirs))) if len(t) else None,
                at=float(t[worst]) if len(t) else None,
                rms_error=dict(run=result.metrics["rms_error"], lockstep=lock.metrics["rms_error"]),
                max_error_last_5s=dict(run=result.metrics["max_error_last_5s"],
                                       lockstep=lock.metrics["max_error_last_5s"]))


def write_outputs(result, outdir):
    """log.npz, timing.npz, timing.png; returns the figure names written."""
    from .timing import plot_timing
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(outdir / "log.npz", **result.log)
    np.savez_compressed(outdir / "timing.npz", **result.timing)
    plot_timing(result.timing, result.metrics["hardware"], outdir / "timing.png", title=result.name)
    return ["timing.png"]


def write_metrics(metrics, outdir):
    write_json(Path(outdir) / "metrics.json", metrics, indent=2, default=float)
