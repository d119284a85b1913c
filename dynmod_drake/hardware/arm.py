"""The simulated arm behind both simulated UR controllers (the rehearsal
robot of :mod:`.simur` and the RTDE server of :mod:`.ursim`): the scenario's
closed robot (plant and hidden vendor loop, ``harness.recipes.add_robot``)
advanced one controller period at a time, with the meaning a UR controller
gives to the commands of ur_rtde's control script.

* ``speed_j``: the PI velocity vendor's velocity command follows the target
  at the given acceleration (speedj); ``servo_j``: the PID position vendor's
  position command is the target (servoj; lookahead and gain are not
  modelled, the hidden vendor is the scenario's);
* ``stop``: speedStop / servoStop: the velocity command decelerates to zero
  (at the given deceleration), the position command follows the measured
  position (the arm comes to rest); a later ``speed_j`` / ``servo_j`` moves
  again;
* ``end_script``: the control script ends (stopScript, or a fault): the arm
  stops as above (at ``hardware.stop_deceleration``) and later commands are
  ignored;
* the watchdog (``set_watchdog`` / ``kick``): not kicked for 1 / min_frequency
  s, the script ends;
* a protective stop (the script ends, :attr:`protective` is set) when a
  moving joint leaves the model file's position limits or exceeds the joint
  speed limit (the model file's velocity limits unless given), or at an
  injected time (``protective_stop_at``, seconds of simulated time).

The caller owns the real-time clock: it calls :meth:`step` once per
controller period with the wall time, after the commands of that period.
What happened is appended to :attr:`events` as (cycle, name, details...)."""
import numpy as np

from ..models import RobotModel
from ..validation import per_joint
from .joints import JointMap


class SimulatedArm:
    """The scenario's closed robot, one controller period per :meth:`step`."""

    def __init__(self, scn, *, period, q_start=None, running=True, protective_stop_at=None,
                 joint_speed_limit=None):
        from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
        from pydrake.systems.framework import DiagramBuilder

        from ..harness.recipes import add_robot
        self.joints = joints = JointMap(RobotModel.from_config(scn.robot))
        self.period = float(period)
        self.stop_deceleration = scn.hardware.stop_deceleration
        builder = DiagramBuilder()
        robot = add_robot(builder, scn, scn.schedule.period)
        self._simulator = Simulator(builder.Build())
        ApplySimulatorConfig(scn.simulator, self._simulator)
        self._context = robot.GetMyMutableContextFromRoot(self._simulator.get_mutable_context())
        q_start = joints.full_q0(scn.q0) if q_start is None else np.asarray(q_start, float)
        robot.set_initial_state(self._context, joints.reduce(q_start), holding=scn.robot.start_holding)
        self.position_mode = scn.robot.vendor.type == "pid_position"
        self._command_port = robot.GetInputPort("command")
        self._state_port = robot.GetOutputPort("state_measured")
        self.n = n = joints.n
        self.motor_gain = per_joint("robot.motor_gain", scn.robot.motor_gain, n)     # torque = motor_gain x current
        self._simulator.Initialize()
        self._torque = None
        plant = robot.plant()
        try:                       # the torque the vendor applies (a plant without actuation input: none)
            plant_context = plant.GetMyContextFromRoot(self._simulator.get_context())
            port = plant.get_actuation_input_port()
            port.Eval(plant_context)
            self._torque = (port, plant_context, plant.MakeActuationMatrix())
        except RuntimeError:
            pass
        self.x = self._state_port.Eval(self._context).copy()
        self.command = self.x[:n].copy() if self.position_mode else np.zeros(n)
        self._target = self.command.copy()
        self._acceleration = np.inf
        self._stopping = None
        self.running = bool(running)
        self.protective = False
        self.watchdog_tripped = False
        self._watchdog = self._last_kick = None
        self._protective_at = protective_stop_at
        self._speed_limit = joints.velocity_limit if joint_speed_limit is None else \
            np.broadcast_to(np.asarray(joint_speed_limit, float), (n,))
        self.k = 0
        self.events = []

    # -- the robot's state --------------------------------------------------------

    @property
    def q_full(self):
        """The six (all the model's) joint angles, the held ones at their angles."""
        return self.joints.expand(self.x[: self.n], self.joints.held_values)

    @property
    def qd_full(self):
        return self.joints.expand(self.x[self.n:], 0.0)

    def joint_torque(self):
        """The torque the vendor loop applies to each moving joint (N m; zeros
        for a robot without simulated dynamics)."""
        if self._torque is None:
            return np.zeros(self.n)
        port, plant_context, B = self._torque
        return B @ port.Eval(plant_context)

    @property
    def time(self):
        """Simulated seconds since the start."""
        return self.k * self.period

    # -- commands --------------------------------------------------------------------

    def speed_j(self, qd_full, acceleration):
        if self.running:
            self._target = self.joints.reduce(qd_full)
            self._acceleration = float(acceleration)
            self._stopping = None

    def servo_j(self, q_full):
        if self.running:
            self._target = self.joints.reduce(q_full)
            self._stopping = None

    def stop(self, deceleration):
        if self.running:
            self._stopping = float(deceleration)

    def stop_finished(self):
        """A stop asked for has brought the command to rest."""
        return self.position_mode or not np.any(self.command)

    def start_script(self):
        """A new control script runs: it obeys commands; no watchdog, no stop yet."""
        self.running = True
        self._watchdog = self._last_kick = self._stopping = None
        self.events.append((self.k, "control script started"))

    def end_script(self, reason, *details):
        if self.running:
            self.running = False
            self.events.append((self.k, reason) + details)

    def set_watchdog(self, min_frequency, now):
        if self.running:
            self._watchdog, self._last_kick = 1.0 / float(min_frequency), now

    def kick(self, now):
        self._last_kick = now

    # -- one controller period ---------------------------------------------------------

    def _protective_reason(self):
        q, qd = self.x[: self.n], self.x[self.n:]
        j = self.joints
        for i in range(self.n):
            unit = "m" if j.units[i] == "m" else "rad"        # (a prismatic joint's in m)
            if not j.position_lower[i] <= q[i] <= j.position_upper[i]:
                return f"{j.moving_names[i]} at {q[i]:+.4f} {unit} is past its position limit"
            if abs(qd[i]) > self._speed_limit[i]:
                return (f"{j.moving_names[i]} at {qd[i]:+.3f} {unit}/s exceeds its speed limit "
                        f"{self._speed_limit[i]:g} {unit}/s")
        if self._protective_at is not None and self.time >= self._protective_at:
            at, self._protective_at = self._protective_at, None       # once
            return f"injected at {at:g} s"
        return None

    def check_watchdog(self, now):
        """Not kicked for longer than the watchdog's period: the script ends."""
        if self.running and self._watchdog is not None and now - self._last_kick > self._watchdog:
            self.watchdog_tripped = True
            self.end_script("watchdog stop", now - self._last_kick)   # seconds since the last kick arrived

    def step(self, now):
        """Check the watchdog and the safety limits, then advance one period."""
        n = self.n
        self.check_watchdog(now)
        reason = None if self.protective else self._protective_reason()
        if reason is not None:
            self.protective = True
            if self.running:
                self.end_script("protective stop", reason)
            else:
                self.events.append((self.k, "protective stop", reason))
        if not self.running or self._stopping is not None:
            # stop: the velocity command decelerates to zero; the position command holds q
            if self.position_mode:
                self._target = self.x[:n].copy()
            else:
                self._target = np.zeros(n)
                self._acceleration = self._stopping if self._stopping is not None else self.stop_deceleration
        if self.position_mode:
            self.command = np.asarray(self._target, float)
        else:
            step = self._acceleration * self.period
            self.command = self.command + np.clip(self._target - self.command, -step, step)
        self._command_port.FixValue(self._context, self.command)
        self._simulator.AdvanceTo((self.k + 1) * self.period)
        self.x = self._state_port.Eval(self._context).copy()
        self.k += 1

    def release_protective_stop(self):
        """The protective stop unlocked (the arm is at rest; the script stays ended)."""
        self.protective = False
