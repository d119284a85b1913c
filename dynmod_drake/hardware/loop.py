"""The scenario's OuterLoopController in a real-time loop clocked by a robot.

:class:`ControllerRunner` runs the controller Diagram alone, in a Simulator
of its own: its ``state_measured`` input (and ``x_measured`` in task space,
from the model's forward kinematics) is a fixed input value set before each
robot period, and ``AdvanceTo`` of the period's end performs the discrete
updates due in the period, exactly as the lockstep simulation does (where
``AdvanceTo(t)`` leaves the updates at t to the next call). The controller's
own schedule (periodic or jittered, on its tick grid) decides when it ticks;
the grid is a whole number of robot periods, so it ticks every N periods.

:func:`run_on_robot` is the loop, for any robot with ur_rtde's calls (the UR
driver of :mod:`.ur` or the rehearsal of :mod:`.simur`). It is clocked by
the robot: a period starts when the robot's next state arrives (its
timestamp changes); read q, q'; controller; clamp; ``speedJ`` / ``servoJ``
(each command kicks the robot's watchdog: a ``kickWatchdog`` after it would
overwrite the command register the control script reads once per cycle).
The run ends when the robot's state stops coming (no new state for the
watchdog's period). Python's garbage
collector is off during the loop (``gc.freeze`` after a collection first),
and the loop's threads (ur_rtde's included) run on the real-time scheduler
at ``hardware.real_time_priority`` where the system permits
(:mod:`.realtime`; the metrics say which: ``hardware.real_time_priority``).
Every way out of the loop (the end, divergence, an exception, Ctrl-C, a
protective stop, the robot refusing commands) sends ``speedStop`` /
``servoStop`` and ``stopScript`` and keeps the log; a silent robot gets one
command that does not wait for it instead.
"""
import gc
import math
import time
from dataclasses import dataclass, field
from datetime import timedelta

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import PassThrough

from ..control.controller import TASK_CONTROLLERS, OuterLoopController
from ..control.schedule import TickSchedule
from ..harness import stopping
from ..harness.metrics import compute_metrics
from ..harness.recipes import ERROR_KIND, LOG_PERIOD, controller_model
from ..harness.recording import add_signal_log
from ..models import PlantKinematics, RobotModel
from ..harness.scenarios import validate
from ..validation import DivergedError, InputError, type_name
from .joints import JointMap
from .realtime import ordinary, real_time


class StartRefused(RuntimeError):
    """The robot is not at rest near the scenario's q0."""


class ControllerRunner:
    """The controller Diagram of a scenario, stepped one robot period at a time."""

    def __init__(self, scn):
        builder = DiagramBuilder()
        # the loop checks the scenario's divergence limit itself (its recorder), and stops the robot
        controller = builder.AddNamedSystem("controller", OuterLoopController.from_scenario(scn, error_limit=None))
        n = self.n = controller.n
        state = builder.AddNamedSystem("state_measured", PassThrough(2 * n))
        builder.ExportInput(state.get_input_port(), "state_measured")
        builder.Connect(state.get_output_port(), controller.GetInputPort("state_measured"))
        ports = {name: controller.GetOutputPort(name) for name in controller.log_outputs()}
        ports["state"] = state.get_output_port()
        self._kinematics = None
        if scn.controller in TASK_CONTROLLERS:
            x = builder.AddNamedSystem("x_measured", PassThrough(3))
            builder.ExportInput(x.get_input_port(), "x_measured")
            builder.Connect(x.get_output_port(), controller.GetInputPort("x_measured"))
            ports["x"] = x.get_output_port()
            self._kinematics = PlantKinematics(controller_model(scn), scn.robot.task_frame)
            self._scratch = self._kinematics.new_scratch()
        self.controller = controller
        # sampled by this loop (ForcedPublish) after it sets the measured inputs
        self.signals = add_signal_log(builder, ports, period=None, limit=scn.divergence_limit,
                                      splitters=controller.log_splitters)
        self.sample_period = min(scn.schedule.period, LOG_PERIOD)
        self.diagram = builder.Build()
        self.simulator = Simulator(self.diagram)
        self.context = self.simulator.get_mutable_context()
        self._command = controller.GetOutputPort("command")
        self._controller_context = controller.GetMyContextFromRoot(self.context)
        self._signals_context = self.signals.GetMyContextFromRoot(self.context)
        self._next_sample = 0.0

    def _set_inputs(self, q, v):
        self._state.GetMutableData().get_mutable_value().SetFromVector(np.concatenate([q, v]))
        if self._kinematics is not None:
            self._x.GetMutableData().get_mutable_value().SetFromVector(self._kinematics.position(q, self._scratch))

    def start(self, q, v):
        """Fix the measured state and initialize (the blocks start from it)."""
        self.context.SetTime(0.0)
        self._state = self.diagram.GetInputPort("state_measured").FixValue(
            self.context, np.concatenate([q, v]))
        if self._kinematics is not None:
            self._x = self.diagram.GetInputPort("x_measured").FixValue(self.context, np.zeros(3))
        self._set_inputs(q, v)
        self.simulator.Initialize()
        # one tick on a copy first: the compiled kernels load before the loop, not in its first period
        warm = Simulator(self.diagram, self.context.Clone())
        warm.AdvanceTo(2 * self.controller.schedule.period)
        self._command.Eval(self.controller.GetMyContextFromRoot(warm.get_context()))

    def step(self, t, t_next, q, v):
        """The command for [t, t_next) from the state measured at t (the
        context is at t): record when a sample is due, then the updates."""
        self._set_inputs(q, v)
        if t >= self._next_sample - 1e-9:
            try:
                self.signals.ForcedPublish(self._signals_context)
            except RuntimeError:
                stop = self.signals.stop(self.context)
                if stop is None:
                    raise
                raise DivergedError(*stop) from None
            self._next_sample = (math.floor(t / self.sample_period + 1e-9) + 1) * self.sample_period
        self.simulator.AdvanceTo(t_next)
        command = self._command.Eval(self._controller_context)
        if not np.all(np.isfinite(command)):     # never sent: the limits' clamps let NaN through to a robot
            raise DivergedError(t, f"the controller's command is not finite ({np.array2string(command)[:120]})")
        return command

    def log(self):
        return self.signals.log(self.context)


class CommandLimits:
    """Per-joint position and velocity limits (the model file's, velocity
    scaled by ``hardware.velocity_limit_scale``) applied to every command;
    counts each clamped joint command."""

    def __init__(self, joints, hw, outer_period):
        self.lower, self.upper = joints.position_lower, joints.position_upper
        self.velocity = joints.velocity_limit * hw.velocity_limit_scale
        self.outer_period = outer_period
        self.count = np.zeros(joints.n, int)

    def velocity_command(self, v, q):
        out = np.clip(v, -self.velocity, self.velocity)
        out = np.where((q >= self.upper) & (out > 0) | (q <= self.lower) & (out < 0), 0.0, out)
        self.count += out != v
        return out

    def position_command(self, q_c, q):
        # the vendor moves to q_c over an outer period: keep that within the velocity limit
        step = self.velocity * self.outer_period
        out = np.clip(np.clip(q_c, q - step, q + step), self.lower, self.upper)
        self.count += out != q_c
        return out


def check_start(joints, scn, q_full, qd_full):
    """Refuse (StartRefused) unless at rest within hardware.start_tolerance of q0."""
    hw = scn.hardware
    target = joints.full_q0(scn.q0)
    q_full, qd_full = np.asarray(q_full, float), np.asarray(qd_full, float)
    far = np.abs(q_full - target) > hw.start_tolerance
    moving = np.abs(qd_full) > hw.rest_velocity
    if far.any() or moving.any():
        what = [f"{joints.names[i]} is {q_full[i] - target[i]:+.3f} rad from q0" for i in np.flatnonzero(far)]
        what += [f"{joints.names[i]} moves at {qd_full[i]:+.3f} rad/s" for i in np.flatnonzero(moving)]
        raise StartRefused(
            "refusing to start: " + "; ".join(what) + f" (tolerance {hw.start_tolerance} rad, at rest below "
            f"{hw.rest_velocity} rad/s). Move the robot to q0 = [{', '.join(f'{x:.4f}' for x in target)}] rad "
            "(all its joints, in this order: " + ", ".join(joints.names) + ") with the teach pendant or a "
            "moveJ, let it come to rest, and run again.")


def wait_for_state(receive, last, until):
    """The timestamp of a robot state newer than ``last``, polled every 0.1
    ms; None if none has come by ``until`` (monotonic seconds)."""
    while True:
        stamp = receive.getTimestamp()
        if stamp != last:
            return stamp
        if time.monotonic() > until:
            return None
        time.sleep(1e-4)


class LocalClock:
    """initPeriod / waitPeriod as ur_rtde's: a dry run paces itself (nothing is sent, and the
    rehearsal robot's clock starts only at the first command)."""

    def __init__(self, period):
        self._dt = period

    def initPeriod(self):
        return timedelta(seconds=time.monotonic())

    def waitPeriod(self, t_start):
        deadline = t_start.total_seconds() + self._dt
        while (rest := deadline - time.monotonic()) > 0:
            if rest > 1e-3:
                time.sleep(rest - 5e-4)


@dataclass
class HardwareResult:
    name: str
    metrics: dict
    log: dict
    timing: dict = field(default_factory=dict)    # per period: start, length, compute, lateness (s)
    reason: str = ""                               # why the loop ended
    silent: bool = False                           # it ended because the robot's state stopped coming


def check_periods(scn):
    """The robot period and the controller's tick grid: the grid a whole
    number of robot periods (the controller ticks every N periods); a
    two-rate loop adapts on every robot period's measurement (its
    adaptation period the robot period)."""
    dt = scn.hardware.robot_period
    if not (dt > 0 and math.isfinite(dt)):
        raise InputError(f"hardware.robot_period must be positive, got {dt!r}")
    try:
        schedule = TickSchedule.from_config(scn.schedule)
    except ValueError as e:
        raise InputError(str(e)) from None
    grid = schedule.event_period
    ratio = grid / dt
    if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        # the field that sets the grid: the period of a periodic loop, schedule.grid with jitter
        field = "schedule.period" if schedule.periodic else "schedule.grid"
        raise InputError(f"the controller's tick grid ({grid:g} s: {field}) must be a whole number of robot "
                         f"periods ({dt:g} s); set {field} or the robot period so that it is")
    if schedule.adaptation_ratio and abs(schedule.adaptation_period - dt) > 1e-9 * dt:
        raise InputError(f"schedule.adaptation_period ({schedule.adaptation_period:g} s) must be the robot period "
                         f"({dt:g} s): the two-rate loop adapts on every measurement")
    return int(round(ratio))


def run_on_robot(scn, control, receive, *, dry_run=False, duration=None, on_period=None):
    """Run the scenario's controller on a robot with ur_rtde's interface
    (``control``: RTDEControlInterface or None with ``dry_run``; ``receive``:
    RTDEReceiveInterface) for ``duration`` s (default the scenario's).
    ``on_period(k)``, if given, is called in each period after the command
    (fault rehearsals). Returns a HardwareResult; StartRefused before any
    command if the robot is not at rest near q0. The scenario is checked
    first, as the loader checks a file (``scenarios.validate``)."""
    validate(scn, resolved=True)
    hw = scn.hardware
    dt = hw.robot_period
    ticks_per_grid = check_periods(scn)
    duration = scn.duration if duration is None else duration
    joints = JointMap(RobotModel.from_config(scn.robot))
    runner = ControllerRunner(scn)
    limits = CommandLimits(joints, hw, scn.schedule.period)
    position_mode = scn.robot.vendor.type == "pid_position"
    q_full, qd_full = np.array(receive.getActualQ()), np.array(receive.getActualQd())
    # ur_rtde carries six joints: a model with fewer is the first of them, and the others keep
    # still: velocity 0, or (position commands) their angles at the start, never 0 rad
    n_full = joints.n_full
    if len(q_full) < n_full:
        raise ValueError(f"the robot reports {len(q_full)} joints, the model {scn.robot.model} has {n_full}")
    pad = [float(x) for x in q_full[n_full:]] if position_mode else [0.0] * (len(q_full) - n_full)
    q_full, qd_full = q_full[:n_full], qd_full[:n_full]
    check_start(joints, scn, q_full, qd_full)
    held_fill = q_full[joints.held]               # the held joints stay where they are
    runner.start(joints.reduce(q_full), joints.reduce(qd_full))
    clock = LocalClock(dt) if dry_run else None
    n_periods = int(round(duration / dt))
    starts, compute, sent, index = (np.full(n_periods + 1, np.nan) for _ in range(4))
    reason, diverged, diverged_at, silent = "completed", False, None, False
    gc.collect()
    gc.freeze()
    gc.disable()
    priority = real_time(hw.real_time_priority, every_thread=True)
    if not dry_run:
        control.setWatchdog(hw.watchdog_frequency)     # armed: from now on a stall stops the arm
        # ur_rtde sends a command only once its control script answers "ready", which after a
        # waiting command (setWatchdog) is two controller cycles away: let them pass, so that the
        # first period's command is not held up
        stamp = None
        for _ in range(3):
            stamp = wait_for_state(receive, stamp, time.monotonic() + 10 * dt)
    wall0 = time.perf_counter()
    k, i, origin, wall_k, missed_at_end = 0, 0, None, 0, 0
    catch_up = max(1, int(round(scn.schedule.period / dt)))
    # The robot's state must keep coming (a new timestamp every period; the loop waits for it, so
    # the controller never ticks on a stale one): none for the watchdog's period, the run ends (the
    # robot's watchdog, had it seen no command for as long, has stopped the arm).
    silent_after = 1.0 / hw.watchdog_frequency
    last_stamp, fresh_at = None, time.monotonic()
    try:
        while k < n_periods:
            if dry_run:                       # nothing is sent: the loop paces itself
                t_start = clock.initPeriod()
            else:
                # A period starts when the robot's next state arrives: the loop is clocked by the
                # robot, so its command reaches the controller early in the controller's cycle and
                # acts from the next one (a loop on its own clock, out of phase with the robot, reads
                # a state up to a period old and its command waits up to a period more).
                stamp = wait_for_state(receive, last_stamp, fresh_at + silent_after)
                if stamp is None:
                    reason = f"the robot is silent (no new state for {time.monotonic() - fresh_at:.3f} s)"
                    silent = True
                    break
                last_stamp, fresh_at = stamp, time.monotonic()
            w = time.monotonic()
            # The controller's time follows the robot's (the periods counted on the robot's
            # timestamps; in a dry run on the wall clock) but catches up at most one outer period at
            # once: after a longer stall it would tick several times on one stale measurement; the
            # excess is dropped.
            clock_now = w if dry_run else stamp
            if origin is not None:
                now_k = max(wall_k + 1, int(round((clock_now - origin) / dt)))
                if k + min(now_k - wall_k, catch_up) >= n_periods:
                    # the run's last periods, passed before the loop could run them
                    missed_at_end, k = n_periods - 1 - k, n_periods
                    break
                k += min(now_k - wall_k, catch_up)
                wall_k = now_k
            else:
                origin, wall_k = clock_now, 0
            if receive.isProtectiveStopped():
                reason = "protective stop"
                break
            q_full = np.array(receive.getActualQ())[:n_full]
            qd_full = np.array(receive.getActualQd())[:n_full]
            q, v = joints.reduce(q_full), joints.reduce(qd_full)
            command = runner.step(k * dt, (k + 1) * dt, q, v)
            send_at = time.monotonic()
            if position_mode:
                full = joints.expand(limits.position_command(command, q), held_fill)
                ok = dry_run or control.servoJ(list(full) + pad, 0.0, 0.0, dt, hw.servo_lookahead, hw.servo_gain)
            else:
                full = joints.expand(limits.velocity_command(command, q), 0.0)
                ok = dry_run or control.speedJ(list(full) + pad, hw.speed_acceleration, dt)
            sent[i] = time.monotonic() - send_at
            if not ok:
                # the receive interface's state may be a cycle behind the control interface's
                wait_for_state(receive, last_stamp, time.monotonic() + 3 * dt)
                reason = ("protective stop" if receive.isProtectiveStopped() else
                          "the robot refused the command (its control script is not running: watchdog or stop)")
                break
            if on_period is not None:
                on_period(k)
            starts[i], index[i], compute[i] = w, wall_k, time.monotonic() - w
            i += 1
            if dry_run:
                clock.waitPeriod(t_start)
    except DivergedError as e:
        reason, diverged, diverged_at = f"diverged: {e.reason}", True, e.time
    except KeyboardInterrupt:
        reason = stopping.interruption()
    except Exception as e:                    # noqa: BLE001  (stop the arm whatever happened)
        reason = f"exception: {type_name(e)}: {e}"
    finally:
        gc.enable()
        gc.unfreeze()
        ordinary(every_thread=True)
        if not dry_run:
            if silent:
                hold_robot(control, position_mode, hw, list(q_full) + pad)
            else:
                stop_robot(control, position_mode, hw)
    if stopping.requested():    # acted on (also one dropped, or turned into another error): the
        if not diverged:        # outputs and the lockstep comparison that follow run
            reason = stopping.interruption()
        stopping.clear()
    wall = time.perf_counter() - wall0
    log = runner.log()
    metrics = compute_metrics(log, error_kind=ERROR_KIND[scn.controller], duration=duration,
                              sim_seconds=k * dt, wall_seconds=wall, diverged=diverged,
                              diverged_at=diverged_at, reason=reason if diverged else "",
                              first_period=scn.desired.period(), joint_units=joints.units)
    metrics["joint_units"] = joints.units
    timing = period_timing(starts[:i], compute[:i], index[:i], dt, sent[:i])
    metrics["hardware"] = dict(
        robot_period=dt, ticks_per_grid=ticks_per_grid, dry_run=dry_run, stop_reason=reason,
        real_time_priority=priority,
        clamped=dict(zip(joints.moving_names, limits.count.tolist())), clamped_total=int(limits.count.sum()),
        **timing_summary(timing, dt, missed_at_end))
    return HardwareResult(name=scn.name, metrics=metrics, log=log, timing=timing, reason=reason, silent=silent)


def hold_robot(control, position_mode, hw, q_full):
    """The stop for a robot that has gone silent: one real-time command that
    returns at once (speedJ to zero velocity, or servoJ to the last measured
    q), and none that waits for the robot's answer (speedStop, servoStop and
    stopScript would wait for a state that does not come, up to minutes);
    the robot's watchdog ends its control script once the commands stop."""
    try:
        if position_mode:
            control.servoJ(q_full, 0.0, 0.0, hw.robot_period, hw.servo_lookahead, hw.servo_gain)
        else:
            control.speedJ([0.0] * len(q_full), hw.stop_deceleration, hw.robot_period)
    except Exception:                         # noqa: BLE001
        pass


def stop_robot(control, position_mode, hw):
    """speedStop (velocity commands) or servoStop (position), then stopScript;
    each tried even if the one before fails."""
    for call in (lambda: (control.servoStop if position_mode else control.speedStop)(hw.stop_deceleration),
                 control.stopScript):
        try:
            call()
        except Exception:                     # noqa: BLE001
            pass


def period_timing(starts, compute, index, dt, sent):
    """Per period: start (s from the first), length, compute time (from the
    state read to the command's return, ``sent`` included), the command's
    round trip ``sent`` (the speedJ / servoJ call: ur_rtde returns once the
    robot's control script has taken the command), lateness (start after
    the period's nominal start, one robot period after the previous start),
    and the robot periods missed before it."""
    length = np.diff(starts, prepend=starts[0] - dt) if len(starts) else np.zeros(0)
    missed = np.diff(index, prepend=index[0] - 1) - 1 if len(index) else np.zeros(0)
    return dict(start=starts - (starts[0] if len(starts) else 0.0), length=length, compute=compute, sent=sent,
                lateness=length - dt, missed=missed.astype(int), index=index.astype(int))


def timing_summary(timing, dt, missed_at_end=0):
    """The periods run and those missed (``missed_periods``): between two
    periods run (``timing["missed"]``) and the run's last periods when the
    robot's clock passed its end before the loop ran them (``missed_at_end``,
    counted in ``missed_periods`` too)."""
    def stats(x, key):
        if not len(x):
            return {}
        return {f"{key}_p50_ms": float(np.percentile(x, 50) * 1e3), f"{key}_p99_ms": float(np.percentile(x, 99) * 1e3),
                f"{key}_max_ms": float(np.max(x) * 1e3)}
    return dict(periods=int(len(timing["length"])), missed_periods=int(np.sum(timing["missed"])) + int(missed_at_end),
                missed_at_end=int(missed_at_end),
                overruns=int(np.sum(timing["compute"] > dt)),
                **stats(timing["lateness"], "lateness"), **stats(timing["compute"], "compute"),
                **stats(timing["sent"], "command"))
