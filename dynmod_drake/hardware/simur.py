"""A simulated UR controller for rehearsals: a separate process that advances
the scenario's closed robot (:class:`.arm.SimulatedArm`: plant and hidden
vendor loop) in real time, one robot period per cycle, and answers the
ur_rtde calls the driver makes with the same meaning:

* ``RTDEReceive``: ``getActualQ``, ``getActualQd`` (the robot's six joints,
  the held ones at their angles), ``getTimestamp``, ``isProtectiveStopped``;
* ``RTDEControl``: ``speedJ`` (the PI velocity vendor's velocity command,
  reached at the given acceleration), ``servoJ`` (the PID position vendor's
  position command; lookahead and gain are recorded, the hidden vendor is the
  scenario's), ``speedStop`` / ``servoStop`` (decelerate to rest, hold),
  ``stopScript`` (the control script ends: the arm holds where it is and
  later commands return False), ``setWatchdog`` / ``kickWatchdog`` (no command
  and no kick for 1 / min_frequency s: the script stops the arm).

Transport: a ``multiprocessing`` Pipe (commands, one way, recorded with the
cycle they were applied in) and shared memory (the published state), on this
machine only. The server publishes the state of cycle k at the wall time
t0 + k dt (never ahead of real time) and applies the latest command it has at
the start of the cycle: a command sent during cycle k acts from cycle k + 1,
one robot period of latency, as on the real controller. Until the first call
the robot rests at its start (time does not run), as a real arm held by its
controller does while the driver builds its controller.
"""
import multiprocessing as mp
import time
import warnings

import numpy as np
from pydrake.common.yaml import yaml_dump_typed

from ..models import ModelWarning
from ..validation import type_name


class _State:
    """Shared memory of the published robot state."""

    def __init__(self, ctx, n):
        self.n = n
        self.array = ctx.Array("d", 2 * n + 2)          # q, qd, timestamp, cycle
        self.flags = ctx.Array("i", 4)                   # running, protective stop, watchdog tripped, ready


def _server(scn_yaml, state, conn, t0_value, q_start, faults):
    """The simulated controller's process: its loop (:func:`_serve`); an
    error there ends it with the arm stopped and the error sent as the last
    call ("server error", message), never a traceback on the terminal."""
    calls = []
    # the model's warnings are the command's to say (it loaded the same model): not again from here
    warnings.simplefilter("ignore", ModelWarning)
    try:
        _serve(scn_yaml, state, conn, t0_value, q_start, faults, calls)
    except BaseException as e:             # noqa: BLE001  (Ctrl-C of the terminal too: the parent reports)
        state.flags[0] = 0                 # the control script no longer runs: commands return False
        state.flags[3] = 1                 # and the parent, if it waits for the start, stops waiting
        message = "interrupted" if isinstance(e, KeyboardInterrupt) else f"{type_name(e)}: {e}"
        calls.append((-1, "server error", " ".join(message.split())[:300]))
    try:
        conn.send(calls)                   # what it received, its stops and its timing, on every way out
    except (OSError, ValueError):
        pass


def server_error(calls):
    """The message of the simulated controller's failure in its calls, or ""."""
    return next((c[2] for c in calls or [] if c[1] == "server error"), "")


def _serve(scn_yaml, state, conn, t0_value, q_start, faults, calls):
    """The simulated controller's loop (runs in its own process)."""
    import gc

    from pydrake.common.yaml import yaml_load_typed

    from ..harness.scenarios import Scenario
    from .arm import SimulatedArm
    from .realtime import real_time
    scn = yaml_load_typed(schema=Scenario, data=scn_yaml)
    dt = scn.hardware.robot_period
    arm = SimulatedArm(scn, period=dt, q_start=q_start, protective_stop_at=faults.get("protective_stop_at"))
    arm.events = calls                   # what it received, with what it did, in order
    gc.disable()
    real_time(scn.hardware.real_time_priority)     # (its own process: back to ordinary when it ends)
    state.array[:] = np.concatenate([arm.q_full, arm.qd_full, [0.0, 0]])
    state.flags[0] = 1
    state.flags[3] = 1
    conn.poll(None)          # at rest, held, until the first call: then the real-time clock starts
    t0 = time.monotonic()
    t0_value.value = t0
    late_cycles, max_late = 0, 0.0
    try:
        while True:
            deadline = t0 + arm.k * dt
            while True:                      # sleep, then spin the last half millisecond
                rest = deadline - time.monotonic()
                if rest <= 0:
                    break
                time.sleep(rest - 5e-4) if rest > 1e-3 else None
            late = time.monotonic() - deadline
            if late > dt:
                late_cycles += 1
            max_late = max(max_late, late)
            with state.array.get_lock():
                state.array[:] = np.concatenate([arm.q_full, arm.qd_full, [arm.k * dt, arm.k]])
            now = time.monotonic()
            while conn.poll():
                msg = conn.recv()
                name, args = msg[0], msg[1:]
                if name == "close":
                    return
                calls.append((arm.k, name) + tuple(args))
                if not arm.running:
                    continue
                arm.kick(now)          # every command of ur_rtde carries the register the watchdog watches
                if name == "speedJ":
                    arm.speed_j(args[0], args[1])
                elif name == "servoJ":
                    arm.servo_j(args[0])
                elif name in ("speedStop", "servoStop"):
                    arm.stop(args[0])
                elif name == "stopScript":
                    arm.end_script("script stopped")
                elif name == "setWatchdog":
                    arm.set_watchdog(args[0], now)
            arm.step(now)
            state.flags[0] = int(arm.running)
            state.flags[1] = int(arm.protective)
            state.flags[2] = int(arm.watchdog_tripped)
    finally:
        # the simulated robot's own real-time record: cycles that started over a period late
        calls.append((arm.k, "server timing", late_cycles, max_late))


class SimulatedUR:
    """Start the simulated UR controller of a scenario in its own process;
    ``control`` and ``receive`` are its ur_rtde-like interfaces.

    ``q_start``: the robot's six (full) joint angles at rest at the start
    (default: the scenario's q0 with the held joints at their angles).
    ``faults``: {"protective_stop_at": seconds} to rehearse a protective stop."""

    def __init__(self, scn, *, q_start=None, faults=None, start_timeout=120.0):
        from ..harness.scenarios import validate
        from ..models import RobotModel
        from .joints import JointMap
        validate(scn, resolved=True)
        joints = JointMap(RobotModel.from_config(scn.robot))
        q_start = joints.full_q0(scn.q0) if q_start is None else np.asarray(q_start, float)
        ctx = mp.get_context("spawn")
        self._state = _State(ctx, joints.n_full)
        self._conn, child = ctx.Pipe()
        self.period = scn.hardware.robot_period
        self._t0_value = ctx.Value("d", 0.0)
        self._process = ctx.Process(target=_server, daemon=True,
                                    args=(yaml_dump_typed(scn), self._state, child, self._t0_value, q_start, dict(faults or {})))
        self._process.start()
        deadline = time.monotonic() + start_timeout
        while not self._state.flags[3] or not self._state.flags[0]:
            failed = self._state.flags[3] and not self._state.flags[0]
            if failed or not self._process.is_alive() or time.monotonic() > deadline:
                calls = self._conn.recv() if self._conn.poll(5.0) else []
                self._process.join(10.0)
                raise RuntimeError("the simulated UR controller did not start"
                                   + (f": {server_error(calls)}" if server_error(calls) else ""))
            time.sleep(0.01)
        self.calls = None
        self.control = _Control(self)
        self.receive = _Receive(self)

    def send(self, *msg):
        self._conn.send(msg)

    def close(self):
        """Stop the server; ``self.calls`` is then what it received:
        (cycle, name, args...) tuples, and the stop events it made."""
        if self.calls is None:
            self.calls = []
            try:
                self._conn.send(("close",))
            except (BrokenPipeError, OSError):      # the server ended (it failed): its calls are sent
                pass
            try:
                if self._conn.poll(30.0):
                    self.calls = self._conn.recv()
            except (EOFError, OSError):
                pass
            self._process.join(10.0)
            if self._process.is_alive():
                self._process.kill()
        return self.calls

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class _Receive:
    """The RTDEReceiveInterface calls the driver makes."""

    def __init__(self, ur):
        self._ur = ur
        self._n = ur._state.n

    def _read(self):
        with self._ur._state.array.get_lock():
            return np.array(self._ur._state.array[:])

    def getActualQ(self):
        return list(self._read()[: self._n])

    def getActualQd(self):
        return list(self._read()[self._n: 2 * self._n])

    def getTimestamp(self):
        return float(self._read()[2 * self._n])

    def isProtectiveStopped(self):
        return bool(self._ur._state.flags[1])

    def isConnected(self):
        return self._ur._process.is_alive()

    def disconnect(self):
        pass


class _Control:
    """The RTDEControlInterface calls the driver makes (same names, arguments
    and return values as ur_rtde 1.6)."""

    def __init__(self, ur):
        self._ur = ur

    def _running(self):
        return bool(self._ur._state.flags[0])

    def speedJ(self, qd, acceleration=0.5, time=0.0):
        self._ur.send("speedJ", list(qd), float(acceleration), float(time))
        return self._running()

    def servoJ(self, q, speed, acceleration, time, lookahead_time, gain):
        self._ur.send("servoJ", list(q), float(speed), float(acceleration), float(time),
                      float(lookahead_time), float(gain))
        return self._running()

    def speedStop(self, a=10.0):
        self._ur.send("speedStop", float(a))
        return True

    def servoStop(self, a=10.0):
        self._ur.send("servoStop", float(a))
        return True

    def stopScript(self):
        self._ur.send("stopScript")

    def setWatchdog(self, min_frequency=10.0):
        self._ur.send("setWatchdog", float(min_frequency))
        return True

    def kickWatchdog(self):
        self._ur.send("kickWatchdog")
        return True

    def isProgramRunning(self):
        return self._running()

    def isConnected(self):
        return self._ur._process.is_alive()

    def disconnect(self):
        pass
