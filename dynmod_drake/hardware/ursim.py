"""``dynmod ursim``: a simulated UR controller on 127.0.0.1 that the real
ur_rtde client drives on its own protocol: RTDE on port 30004
(:mod:`.rtde`), the dashboard server on 29999 (:mod:`.dashboard`) and the
script port 30003 (:mod:`.control_script`), with the scenario's closed robot
(:class:`.arm.SimulatedArm`, the same simulation as the rehearsal robot)
advanced in real time behind them, one controller period per cycle: 8 ms
for a CB3 (``--version 3.15``), 2 ms for an e-Series (``5.11``).

One thread, one loop: at each cycle it publishes the state of that cycle to
the RTDE clients whose recipe is due, runs one pass of the emulated control
script on the input registers received so far (a command sent during a
cycle acts from the next, as on a controller), advances the arm one period,
computes the costly values of the state it leaves (published at the next
cycle's start), and serves the sockets until the next cycle. The arm rests where it starts
(held, not simulated) until the control script's first speedJ or servoJ
(it is released one cycle before that command is read); from then on it runs
until the server stops. What it emulates and what not: docs/hardware.md."""
import errno
import gc
import selectors
import socket
import struct
import time

import numpy as np

from . import dashboard, rtde
from .arm import SimulatedArm
from .control_script import SERVOJ, SPEEDJ, ControlScript, command_name, read_programs, recognize
from .realtime import describe, ordinary, real_time

HOST = "127.0.0.1"
RTDE_PORT, DASHBOARD_PORT, SCRIPT_PORT = 30004, 29999, 30003
# --version: the controller version it reports, and its control rate
VERSIONS = {"3.15": ((3, 15, 7, 0), 125.0), "5.11": ((5, 11, 1, 0), 500.0)}
RUNTIME_STOPPED, RUNTIME_PLAYING = 1, 2
SAFETY_NORMAL, SAFETY_PROTECTIVE_STOP = 1, 3
ROBOT_MODE_RUNNING, JOINT_MODE_RUNNING = 7, 253
# Fields the simulation has no value for: documented constants
CONSTANTS = {
    "joint_temperatures": [25.0] * 6, "actual_joint_voltage": [48.0] * 6, "actual_main_voltage": 48.0,
    "actual_robot_voltage": 48.0, "actual_robot_current": 0.0, "speed_scaling": 1.0, "target_speed_fraction": 1.0,
    "payload": 0.0, "payload_cog": [0.0] * 3, "payload_inertia": [0.0] * 6, "actual_TCP_force": [0.0] * 6,
    "ft_raw_wrench": [0.0] * 6, "tcp_force_scalar": 0.0, "actual_digital_input_bits": 0,
    "actual_digital_output_bits": 0, "analog_io_types": 0, "standard_analog_input0": 0.0,
    "standard_analog_input1": 0.0, "standard_analog_output0": 0.0, "standard_analog_output1": 0.0,
    "io_current": 0.0, "tool_mode": 0, "tool_analog_input_types": 0, "tool_analog_input0": 0.0,
    "tool_analog_input1": 0.0, "tool_output_voltage": 0, "tool_output_current": 0.0, "tool_temperature": 25.0,
    "output_bit_registers0_to_31": 0, "output_bit_registers32_to_63": 0, "script_control_line": 0,
    "robot_mode": ROBOT_MODE_RUNNING, "joint_mode": [JOINT_MODE_RUNNING] * 6,
    **{f"output_bit_register_{i}": False for i in range(64, 128)},
}
GRAVITY = np.array([0.0, 0.0, 9.81])
# The values a cycle computes for the next one's publish (URSim._prepare): the costly ones
PREPARED = ("_actual", "_target", "_torque")
STALL = 0.25        # s: a cycle later than this drops the missed cycles instead of catching up


class PortTaken(OSError):
    """A port the controller needs is already taken on 127.0.0.1."""


def _six(vector, fill=0.0):
    """A joint vector on the wire: six entries (a model with fewer joints moves the first ones)."""
    out = np.full(6, fill)
    out[: len(vector)] = vector
    return out


class _Kinematics:
    """Pose and velocity of the tool frame (the scenario's task frame, else
    the last body) and the arm's momentum, on the full plant of the model
    (a :class:`JointMap`'s)."""

    def __init__(self, scn, joints):
        self.plant = joints.full_plant
        self.context = self.plant.CreateDefaultContext()
        name = scn.robot.task_frame
        if name and self.plant.HasFrameNamed(name):
            self.frame = self.plant.GetFrameByName(name)
        else:                                  # the body the last joint moves
            joints = [self.plant.get_joint(i) for i in self.plant.GetJointIndices()]
            self.frame = [j for j in joints if j.num_positions() == 1][-1].child_body().body_frame()
        self.n = self.plant.num_positions()

    def evaluate(self, q, qd):
        """At (q, q'): the tool frame's pose [x, y, z, rx, ry, rz] (position and
        rotation vector in the base frame), its rotation matrix, its velocity
        [v; w] in the world, and the norm of the arm's linear momentum."""
        self.plant.SetPositions(self.context, q[: self.n])
        self.plant.SetVelocities(self.context, qd[: self.n])
        X = self.frame.CalcPoseInWorld(self.context)
        aa = X.rotation().ToAngleAxis()
        V = self.frame.CalcSpatialVelocityInWorld(self.context)
        momentum = self.plant.CalcSpatialMomentumInWorldAboutPoint(self.context, np.zeros(3)).translational()
        return dict(pose=np.concatenate([X.translation(), aa.axis() * aa.angle()]), R=X.rotation().matrix(),
                    speed=np.concatenate([V.translational(), V.rotational()]),
                    momentum=float(np.linalg.norm(momentum)))


#: the recipes one RTDE connection may set up of each kind (a recipe id is one byte, 0 refuses)
MOST_RECIPES = 255
#: the most controller cycles between two data packages of an output recipe (its frequency's floor)
MOST_CYCLES = 2 ** 31


class _Connection:
    """A client socket: non-blocking, what could not be sent yet kept in order."""

    def __init__(self, server, sock, address, kind):
        self.server, self.sock, self.kind = server, sock, kind
        self.name = f"{kind} client {address[0]}:{address[1]}"
        self.pending = bytearray()
        self.open = True
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def send(self, data):
        if not self.open:
            return
        if self.pending:
            self.pending += data
            return
        try:
            sent = self.sock.send(data)
        except BlockingIOError:
            sent = 0
        except OSError:
            self.close()
            return
        if sent < len(data):
            self.pending += data[sent:]
            self.server._watch(self, write=True)

    def flush(self):
        try:
            sent = self.sock.send(self.pending)
        except BlockingIOError:
            return
        except OSError:
            self.close()
            return
        del self.pending[:sent]
        if not self.pending:
            self.server._watch(self, write=False)

    def close(self):
        if self.open:
            self.open = False
            self.server._closed(self)
            self.sock.close()


class _RTDEClient(_Connection):
    """One RTDE connection: its recipes and whether it is synchronizing."""

    def __init__(self, *args):
        super().__init__(*args, "RTDE")
        self.framer = rtde.Framer()
        self.outputs = []                 # [(Recipe, send every N cycles)]
        self.inputs = {}                  # recipe id -> Recipe
        self.received = {}                # recipe id -> data packages received
        self.started = False

    def receive(self, data, now):
        try:
            messages = self.framer.feed(data)
        except rtde.Malformed as e:
            self.server.log(f"{self.name}: {e}; closing the connection")
            self.close()
            return
        for kind, payload in messages:
            try:
                self.server._rtde_message(self, kind, payload, now)
            except rtde.Malformed as e:       # a client's package (a server's error is no client's fault)
                self.server.log(f"{self.name}: a malformed RTDE package of type {kind} ({e}); closing the connection")
                self.close()
                return


class _DashboardClient(_Connection):
    def __init__(self, *args):
        super().__init__(*args, "dashboard")
        self.buffer = ""
        self.send((dashboard.WELCOME + "\n").encode())

    def receive(self, data, now):
        self.buffer += data.decode("utf-8", "replace")
        while "\n" in self.buffer and self.open:
            line, self.buffer = self.buffer.split("\n", 1)
            reply = dashboard.answer(line, self.server)
            self.send((reply + "\n").encode())
            if reply == "Disconnected":
                self.close()


class _ScriptClient(_Connection):
    def __init__(self, *args):
        super().__init__(*args, "script port")
        self.buffer = ""

    def receive(self, data, now):
        self.buffer += data.decode("utf-8", "replace")
        units, self.buffer = read_programs(self.buffer)
        for text in units:
            self.server._script_received(self, text)


class URSim:
    """The simulated UR controller of a scenario (``scn``, its closed robot
    and hardware fields) reporting ``version`` ("3.15" or "5.11").

    ``protective_stop_at`` (s after the arm starts) and ``joint_speed_limit``
    (rad/s, every joint; default the model file's velocity limits) raise a
    protective stop. ``log``: a function of one line (default: print). Binds
    the three ports at construction (:class:`PortTaken` if one is taken);
    :meth:`serve` runs the loop until :meth:`shutdown` (the dashboard's
    ``shutdown``, SIGINT / SIGTERM in ``dynmod ursim``) or ``duration`` s."""

    def __init__(self, scn, *, version="5.11", protective_stop_at=None, joint_speed_limit=None, log=None,
                 ports=(RTDE_PORT, DASHBOARD_PORT, SCRIPT_PORT)):
        if version not in VERSIONS:
            raise ValueError(f"--version must be one of {', '.join(VERSIONS)}, got {version!r}")
        self.version, self.rate = VERSIONS[version]
        self.period = 1.0 / self.rate
        self.real_time_priority = scn.hardware.real_time_priority
        self._print = log or (lambda line: print(line, flush=True))
        self._selector = selectors.SelectSelector()     # select(): timeouts finer than epoll's 1 ms
        self._connections = set()
        self._listeners = []
        self._t0 = time.monotonic()
        try:                              # the ports first: one that is taken fails at once
            for port, kind in zip(ports, (_RTDEClient, _DashboardClient, _ScriptClient)):
                self._listen(port, kind)
            self.arm = SimulatedArm(scn, period=self.period, running=False, protective_stop_at=protective_stop_at,
                                    joint_speed_limit=joint_speed_limit)
            self._kinematics = _Kinematics(scn, self.arm.joints)
        except BaseException:
            self.close()
            raise
        self.robot_model = "UR10" if "ur10" in str(scn.robot.model).lower() else \
            str(scn.robot.model).rsplit("/", 1)[-1].rsplit(".", 1)[0].upper()
        self.serial_number = "20000000001"
        self.inputs = {name: (0.0 if kind == "DOUBLE" else [0.0] * 6 if kind == "VECTOR6D" else 0)
                       for name, kind in rtde.INPUTS.items()}
        self.outputs = {**{f"output_int_register_{i}": 0 for i in range(48)},
                        **{f"output_double_register_{i}": 0.0 for i in range(48)}}
        self._owners = {}                 # input field -> the RTDE connection that set it up
        self.script = None
        self._reported = None             # the last script whose end was logged
        self.program_name = None
        self.engaged = False              # the arm runs from the control script's first speedJ / servoJ on
        self._events_logged = 0
        self._running = True
        self.cycles, self.late_cycles, self.dropped, self.max_late, self.execution_time = 0, 0, 0, 0.0, 0.0
        self._target_q = _six(self.arm.q_full)
        self._target_qd = np.zeros(6)
        self._target_qdd = np.zeros(6)
        self._k, self._cache, self._prepared = 0, {}, {}
        self._computers = self._make_computers()

    # -- sockets ---------------------------------------------------------------------------

    def _listen(self, port, kind):
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((HOST, port))
        except OSError as e:
            sock.close()
            if e.errno == errno.EADDRINUSE:
                raise PortTaken(f"port {port} on {HOST} is already taken (another dynmod ursim, a URSim or another "
                                "program listens there): stop it and start again") from None
            raise
        sock.listen(16)
        sock.setblocking(False)
        self._listeners.append(sock)
        self._selector.register(sock, selectors.EVENT_READ, ("listen", kind))

    def _watch(self, connection, *, write):
        events = selectors.EVENT_READ | (selectors.EVENT_WRITE if write else 0)
        self._selector.modify(connection.sock, events, ("client", connection))

    def _closed(self, connection):
        self._selector.unregister(connection.sock)
        self._connections.discard(connection)
        for name in [n for n, owner in self._owners.items() if owner is connection]:
            del self._owners[name]
        received = getattr(connection, "received", None)
        self.log(f"{connection.name} disconnected" + (" (data packages by input recipe: " + ", ".join(
            f"{i}: {n}" for i, n in sorted(received.items())) + ")" if received else ""))

    def _io(self, timeout, deadline):
        events = self._selector.select(timeout)
        if events and deadline is not None and time.monotonic() - deadline > STALL:
            # this process was stopped: what is queued was sent while it could not run, and
            # nothing arrived meanwhile as far as the watchdog knows (it trips before reading)
            self.arm.check_watchdog(time.monotonic())
        for key, events in events:
            what, obj = key.data
            if what == "listen":
                try:
                    sock, address = key.fileobj.accept()
                except BlockingIOError:
                    continue
                connection = obj(self, sock, address)
                self._connections.add(connection)
                self._selector.register(sock, selectors.EVENT_READ, ("client", connection))
                self.log(f"{connection.name} connected")
                continue
            if events & selectors.EVENT_WRITE and obj.open:
                obj.flush()
            if events & selectors.EVENT_READ and obj.open:
                try:
                    data = obj.sock.recv(65536)
                except (BlockingIOError, InterruptedError):
                    continue
                except OSError:
                    data = b""
                if not data:
                    obj.close()
                else:
                    obj.receive(data, time.monotonic())

    def close(self):
        for connection in list(self._connections):
            connection.close()
        for sock in self._listeners:
            try:
                self._selector.unregister(sock)
            except (KeyError, ValueError):
                pass
            sock.close()
        self._listeners = []

    # -- the loop --------------------------------------------------------------------------

    def log(self, line):
        self._print(f"ursim {time.monotonic() - self._t0:9.3f} s: {line}")

    def shutdown(self):
        self._running = False

    def serve(self, duration=None):
        """Run the controller's cycles in real time until :meth:`shutdown` (or
        ``duration`` s). A cycle that comes late runs at once, and the ones
        after it without waiting until the clock is caught up (the arm's time
        keeps to the wall clock, publishing only the last state); after a stall
        of more than STALL seconds (the process was not scheduled, or stopped)
        the missed cycles are dropped instead. The loop runs on the real-time
        scheduler at ``hardware.real_time_priority`` where the system permits
        (:mod:`.realtime`; its log says which), with the garbage collector off
        (a collection would pause a cycle for milliseconds)."""
        dt = self.period
        priority = real_time(self.real_time_priority)
        self.log("cycles on " + describe(priority))
        gc.collect()
        gc.freeze()
        gc.disable()
        self._t0 = t0 = time.monotonic()
        k = 0
        try:
            while self._running and (duration is None or k * dt < duration):
                deadline = t0 + k * dt
                while True:                   # serve the sockets until the cycle is due
                    rest = deadline - time.monotonic()
                    if rest <= 0:
                        break
                    self._io(rest, deadline)
                now = time.monotonic()
                late = now - deadline
                self.max_late = max(self.max_late, late)
                if late > dt:
                    self.late_cycles += 1
                if late > STALL:
                    self.dropped += int(late / dt)
                    k += int(late / dt)
                    self.log(f"stalled for {late:.3f} s: {int(late / dt)} cycles dropped")
                else:
                    self._io(0.0, deadline)   # what came in meanwhile
                self._cycle(k, now, publish=t0 + (k + 1) * dt > now)
                self.execution_time = time.monotonic() - now
                k += 1
        finally:
            gc.enable()
            gc.unfreeze()
            ordinary()
            self.log(f"stopped after {self.cycles} cycles of {dt * 1e3:g} ms; {self.late_cycles} started over a "
                     f"period late (the longest {self.max_late * 1e3:.2f} ms), {self.dropped} dropped in stalls; "
                     f"the arm ran {self.arm.time:.3f} s")
            self.close()

    def _cycle(self, k, now, publish=True):
        self._k, self._cache = k, self._prepared
        for client in [c for c in self._connections if isinstance(c, _RTDEClient) and c.started and publish]:
            if client.pending:
                continue                      # it has not read the last one: send the latest later
            for recipe, every in client.outputs:
                if k % every == 0:
                    client.send(rtde.message(rtde.DATA_PACKAGE, recipe.pack([self._value(n) for n in recipe.names])))
        if self.script is not None:
            motion = SERVOJ if self.arm.position_mode else SPEEDJ
            if not self.engaged and self.script.playing and self.inputs[self.script.command_register] == motion:
                # The first motion command was computed from the state published a cycle ago, and
                # arrived since: the arm was released then (one period at its resting command),
                # as the rehearsal robot starts its clock at the driver's first call.
                self.engaged = True
                self.log("the arm starts (the control script's first speedJ or servoJ)")
                self.arm.step(now)
            self.script.cycle(now)
        if not self.engaged:
            self.arm.check_watchdog(now)      # the arm rests, held; the watchdog runs
        else:
            q_before = self.arm.q_full
            self.arm.step(now)
            self._advance_targets(q_before)
        self.cycles += 1
        for event in self.arm.events[self._events_logged:]:
            self.log(f"arm at {event[0] * self.period:.3f} s: {event[1]}"
                     + "".join(f" ({x:.4f})" if isinstance(x, float) else f" ({x})" for x in event[2:]))
        self._events_logged = len(self.arm.events)
        self._prepare()
        if self._reported is not self.script and self.script is not None and not self.script.playing:
            self._reported = self.script
            self.log("the control script ended; it processed " + (", ".join(
                f"{command_name(c)} in {n} cycles" for c, n in sorted(self.script.processed.items())) or "nothing"))

    def _prepare(self):
        """The costly values of the state this cycle leaves (the kinematics,
        the torques: PREPARED), those the clients asked for in this cycle,
        computed now for the next cycle's publish (the state does not change
        until its arm step), so that the publish at its start is prompt."""
        asked = [name for name in PREPARED if name in self._cache]
        self._cache = {}
        for name in asked:
            self._value(name)
        self._prepared = self._cache

    def _advance_targets(self, q_before):
        """The controller's target joint positions, velocities and accelerations."""
        arm, dt = self.arm, self.period
        if arm.position_mode:
            q = _six(arm.joints.expand(arm.command, arm.joints.held_values))
            qd = (q - self._target_q) / dt
        else:
            qd = _six(arm.joints.expand(arm.command, 0.0))
            q = self._target_q + qd * dt if np.any(qd) else _six(arm.q_full)
        self._target_qdd = (qd - self._target_qd) / dt
        self._target_q, self._target_qd = q, qd

    # -- what the controller reports ---------------------------------------------------------

    @property
    def playing(self):
        return self.script is not None and self.script.playing

    @property
    def protective(self):
        return self.arm.protective

    def _value(self, name):
        value = self._cache.get(name)
        if value is None:
            value = self._cache[name] = self._computers[name]()
        return value

    def _make_computers(self):
        """name -> a function of nothing giving the field's value at this cycle."""
        arm, kin, value = self.arm, self._kinematics, self._value
        wire = lambda v, fill=0.0: _six(arm.joints.expand(v, fill))       # noqa: E731
        out = {name: (lambda c=c: c) for name, c in CONSTANTS.items()}
        out.update({name: (lambda name=name: self.outputs[name]) for name in self.outputs})
        out.update({name: (lambda name=name: self.inputs[name]) for name in rtde.OUTPUTS if name in self.inputs})
        torque = lambda: wire(value("_torque"))                            # noqa: E731
        current = lambda: wire(value("_torque") / arm.motor_gain)          # noqa: E731
        out.update({
            "timestamp": lambda: self._k * self.period,
            "actual_q": lambda: _six(arm.q_full), "actual_qd": lambda: _six(arm.qd_full),
            "target_q": lambda: self._target_q, "target_qd": lambda: self._target_qd,
            "target_qdd": lambda: self._target_qdd,
            "_torque": arm.joint_torque, "target_moment": torque, "actual_current_as_torque": torque,
            "target_current": current, "actual_current": current, "joint_control_output": current,
            "_actual": lambda: kin.evaluate(value("actual_q"), value("actual_qd")),
            "_target": lambda: kin.evaluate(self._target_q, self._target_qd),
            "actual_TCP_pose": lambda: value("_actual")["pose"], "target_TCP_pose": lambda: value("_target")["pose"],
            "actual_TCP_speed": lambda: value("_actual")["speed"], "target_TCP_speed": lambda: value("_target")["speed"],
            # gravity seen in the tool frame (the arm's own acceleration left out)
            "actual_tool_accelerometer": lambda: value("_actual")["R"].T @ GRAVITY,
            "actual_momentum": lambda: value("_actual")["momentum"],
            "actual_execution_time": lambda: self.execution_time * 1e3,
            "safety_mode": lambda: SAFETY_PROTECTIVE_STOP if arm.protective else SAFETY_NORMAL,
            "safety_status": lambda: SAFETY_PROTECTIVE_STOP if arm.protective else SAFETY_NORMAL,
            "runtime_state": lambda: RUNTIME_PLAYING if self.playing else RUNTIME_STOPPED,
            "robot_status_bits": lambda: 1 | (2 if self.playing else 0),     # power on, program running
            "safety_status_bits": lambda: 4 if arm.protective else 1,        # protective stop, else normal
        })
        missing = set(rtde.OUTPUTS) - set(out)
        assert not missing, f"output fields without a value: {sorted(missing)}"
        return out

    # -- RTDE ---------------------------------------------------------------------------------

    def _rtde_message(self, client, kind, payload, now):
        if kind == rtde.DATA_PACKAGE:
            recipe = client.inputs.get(payload[0]) if payload else None
            if recipe is None or len(payload) != recipe.struct.size:
                self.log(f"{client.name}: a data package for no input recipe of this size (id "
                         f"{payload[0] if payload else None}); ignored")
                return
            self.inputs.update(recipe.unpack(payload))
            client.received[recipe.id] = client.received.get(recipe.id, 0) + 1
            if self.script is not None and self.script.command_register in recipe.names:
                self.arm.kick(now)            # any package with the command register kicks the watchdog
            return
        if kind == rtde.REQUEST_PROTOCOL_VERSION:
            (version,) = rtde.unpack_from(">H", payload)
            ok = version == rtde.PROTOCOL_VERSION
            if not ok:
                self.log(f"{client.name} asks for RTDE protocol version {version}: only 2 is served")
            client.send(rtde.message(kind, struct.pack(">B", ok)))
        elif kind == rtde.GET_URCONTROL_VERSION:
            client.send(rtde.message(kind, struct.pack(">IIII", *self.version)))
        elif kind == rtde.SETUP_OUTPUTS:
            frequency, names = rtde.parse_output_setup(payload)
            types = [rtde.output_type(n, self.version) for n in names]
            missing = [n for n, t in zip(names, types) if t == rtde.NOT_FOUND]
            recipe_id = 0
            if missing:
                self.log(f"{client.name}: output setup refused: NOT_FOUND {', '.join(repr(n) for n in missing)}")
            elif not 0 < frequency <= self.rate or self.rate / frequency > MOST_CYCLES:
                self.log(f"{client.name}: output setup refused: frequency {frequency:g} Hz is not in "
                         f"[{self.rate / MOST_CYCLES:.3g}, {self.rate:g}]")
            elif len(client.outputs) >= MOST_RECIPES:
                self.log(f"{client.name}: output setup refused: {MOST_RECIPES} output recipes already (a recipe "
                         "id is one byte)")
            else:
                recipe_id = len(client.outputs) + 1
                client.outputs.append((rtde.Recipe(recipe_id, names, types), max(1, round(self.rate / frequency))))
                self.log(f"{client.name}: output recipe {recipe_id}: {len(names)} fields at {frequency:g} Hz")
            client.send(rtde.message(kind, struct.pack(">B", recipe_id) + ",".join(types).encode()))
        elif kind == rtde.SETUP_INPUTS:
            names = rtde.split_names(payload.decode("utf-8", "replace"))
            types = []
            for n in names:
                owner = self._owners.get(n)
                types.append(rtde.INPUTS.get(n, rtde.NOT_FOUND) if owner in (None, client) else rtde.IN_USE)
            recipe_id = 0
            if rtde.IN_USE in types or rtde.NOT_FOUND in types:
                bad = [f"{n} {t}" for n, t in zip(names, types) if t in (rtde.IN_USE, rtde.NOT_FOUND)]
                self.log(f"{client.name}: input setup refused: {', '.join(bad)}"
                         + (" (set up by another RTDE client: one client at a time drives the robot)"
                            if rtde.IN_USE in types else ""))
            elif len(client.inputs) >= MOST_RECIPES:
                self.log(f"{client.name}: input setup refused: {MOST_RECIPES} input recipes already (a recipe id "
                         "is one byte)")
            else:
                recipe_id = len(client.inputs) + 1
                client.inputs[recipe_id] = rtde.Recipe(recipe_id, names, types)
                for n in names:
                    self._owners[n] = client
            client.send(rtde.message(kind, struct.pack(">B", recipe_id) + ",".join(types).encode()))
        elif kind == rtde.START:
            client.started = bool(client.outputs or client.inputs)
            client.send(rtde.message(kind, struct.pack(">B", client.started)))
        elif kind == rtde.PAUSE:
            client.started = False
            client.send(rtde.message(kind, struct.pack(">B", 1)))
        elif kind == rtde.TEXT_MESSAGE:
            self.log(f"{client.name} says: {payload[1:].decode('utf-8', 'replace')!r}")
        else:
            self.log(f"{client.name}: unknown RTDE message type {kind}; ignored")

    # -- the script port and the dashboard --------------------------------------------------

    def _script_received(self, client, text):
        offset, refused = recognize(text)
        if self.playing:
            self.script.arm.end_script("replaced by a new program" if refused is None else "interrupted by a script")
        if refused is not None:
            self.log(f"{client.name}: refused {refused}: only ur_rtde's control script is emulated (URScript is not "
                     "interpreted); nothing runs" + ("" if not self.script else ", and the running program stopped"))
            return
        self.script = ControlScript(self.arm, self.inputs, self.outputs, offset=offset, log=self.log)
        self.program_name = "rtde_control"
        self.log(f"{client.name}: ur_rtde's control script ({len(text)} bytes, register offset {offset}) runs")

    def stop_program(self, reason):
        if self.playing:
            self.arm.end_script(reason)

    def release_protective_stop(self):
        self.arm.release_protective_stop()
        self.log("protective stop released (dashboard)")

    def add_to_log(self, message):
        self.log(f"dashboard log: {message}")


def run_ursim(scn, *, version, protective_stop_at=None, joint_speed_limit=None, duration=None):
    """``dynmod ursim``: serve until SIGINT / SIGTERM (or the dashboard's
    ``shutdown``); PortTaken if a port is taken. Returns the exit code: 0
    (shutdown, ``duration``), 128 + the signal's number (130 Ctrl-C, 143 SIGTERM)."""
    import signal
    server = URSim(scn, version=version, protective_stop_at=protective_stop_at, joint_speed_limit=joint_speed_limit)
    stopped_by = [0]

    def stop(signum, _frame):
        stopped_by[0] = stopped_by[0] or signum
        server.shutdown()
    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    server.log(f"UR controller {'.'.join(map(str, server.version))} ({server.rate:g} Hz) of {scn.name} listening "
               f"on {HOST}: RTDE {RTDE_PORT}, dashboard {DASHBOARD_PORT}, script {SCRIPT_PORT}")
    try:
        server.serve(duration)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    return 128 + stopped_by[0] if stopped_by[0] else 0
