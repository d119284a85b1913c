"""ur_rtde's control script, emulated: what arrives on the script port (30003)
and what the script does with the RTDE registers once it runs.

ur_rtde's control interface writes its control script (a URScript program
``def rtde_control(): ... end`` of about 40 KB) to port 30003 and then talks
to it through RTDE registers only. :func:`read_programs` cuts what arrives
into programs and lines, :func:`recognize` tells that script from any other
text (which is refused: URScript is not interpreted here), and
:class:`ControlScript` does, once per controller cycle, what the script's
main loop does: read the command id in ``input_int_register_0`` (plus the
register offset the script was given: 0, or 24 with the upper-range flag),
act on it, and answer in ``output_int_register_0``: 1 ready for a command,
2 done with it. docs/hardware.md has the handshake."""
import math
import re

READY, DONE = 1, 2

# The script's real-time commands: processed every cycle they are in the register, answered 1.
REALTIME = {6, 9, 10, 11, 24, 25, 26, 27, 38, 58, 66, 67, 68, 69, 70, 71}
# The commands emulated here, by the id ur_rtde gives them
SPEEDJ, SERVOJ, SPEED_STOP, SERVO_STOP, SET_WATCHDOG, STOP_SCRIPT = 9, 11, 15, 16, 35, 255
NAMES = {1: "moveJ", 2: "moveJ_IK", 3: "moveL", 4: "moveL_FK", 6: "forceMode", 7: "forceModeStop",
         8: "zeroFtSensor", 9: "speedJ", 10: "speedL", 11: "servoJ", 12: "servoC", 13: "setStandardDigitalOut",
         14: "setToolDigitalOut", 15: "speedStop", 16: "servoStop", 17: "setPayload", 18: "teachMode",
         19: "endTeachMode", 24: "servoL", 25: "toolContact", 26: "getStepTime",
         27: "getActualJointPositionsHistory", 29: "setTcp", 31: "triggerProtectiveStop", 33: "stopL",
         34: "stopJ", 35: "setWatchdog", 38: "getJointTorques", 41: "jogStart", 42: "jogStop",
         45: "moveJ/moveL path", 47: "isSteady", 51: "moveUntilContact", 52: "freedriveMode", 255: "stopScript"}

# The input double registers each emulated command reads: speedJ's six speeds and acceleration (its
# time too), servoJ's six positions, a stop's deceleration, the watchdog's frequency.
ARGUMENTS = {SPEEDJ: 8, SERVOJ: 6, SPEED_STOP: 1, SERVO_STOP: 1, SET_WATCHDOG: 1}


def _wrong_argument(cmd, arguments, position_mode=False):
    """What in a command's arguments a script could not act on, or "" (a value that is not
    finite would reach the simulated arm; a velocity arm's stop of deceleration 0 or less
    would never end, a watchdog of 0 Hz or less divide by zero; a position arm's stop ends
    at once whatever its deceleration)."""
    for i, value in enumerate(arguments):
        if not math.isfinite(value):
            return f"argument {i + 1} {value!r}, not a finite number"
    if cmd == SET_WATCHDOG and not arguments[0] > 0:
        return f"frequency {arguments[0]:g}, not above 0"
    if cmd in (SPEED_STOP, SERVO_STOP) and not position_mode and not arguments[0] > 0:
        return f"deceleration {arguments[0]:g}, not above 0"
    if cmd == SPEEDJ and not arguments[6] >= 0:
        return f"acceleration {arguments[6]:g}, below 0"
    return ""


_PROGRAM_START = re.compile(r"(def|sec)\s+(\w+)\s*\(\s*\)\s*:")
_MARKERS = ("def rtde_cmd():", "def signal_ready():", "def process_cmd(cmd):")
_OFFSET = re.compile(r"# int register offset\n\s*(\d+)")


def read_programs(buffer):
    """Cut complete units off the front of ``buffer`` (str): a program (a
    first line ``def NAME():`` or ``sec NAME():`` up to the first line that is
    ``end`` at the start of a line) or one line of anything else. Returns
    (units, the rest still incomplete)."""
    units = []
    while True:
        stripped = buffer.lstrip()
        if not stripped:
            return units, ""
        if _PROGRAM_START.match(stripped):
            end = re.search(r"^end[ \t\r]*(\n|$)", stripped, re.MULTILINE)
            if end is None or not end.group(1):
                return units, stripped
            units.append(stripped[: end.end()])
            buffer = stripped[end.end():]
        else:
            line, newline, rest = stripped.partition("\n")
            if not newline:
                return units, stripped
            units.append(line + "\n")
            buffer = rest


def recognize(text):
    """(register offset, None) if ``text`` is ur_rtde's control script, else
    (None, the reason it is refused)."""
    start = _PROGRAM_START.match(text)
    if start is None:
        first = text.strip().splitlines()[0] if text.strip() else ""
        return None, f"a line of URScript ({first[:60]!r}), not a program"
    if start.group(2) != "rtde_control" or not all(m in text for m in _MARKERS):
        return None, f"a program {start.group(2)!r} of {len(text)} bytes that is not ur_rtde's control script"
    offset = _OFFSET.search(text)
    return (int(offset.group(1)) if offset else 0), None


def command_name(cmd):
    return NAMES.get(cmd, f"command {cmd}")


class ControlScript:
    """The emulated control script, running on a :class:`.arm.SimulatedArm`.

    ``inputs``: the controller's input register file (name -> value, shared by
    every RTDE connection); ``outputs``: its output registers (written here);
    ``log``: a function of one line. :meth:`cycle` is one pass of the
    script's main loop (it ends with ``sync()``: one controller period)."""

    def __init__(self, arm, inputs, outputs, *, offset=0, log=print):
        self.arm = arm
        self._inputs, self._outputs, self._log = inputs, outputs, log
        self.offset = offset
        self.command_register = f"input_int_register_{offset}"
        self.state_register = f"output_int_register_{offset}"
        self._executing = False
        self._stopping = None            # speedStop / servoStop: done when the arm is at rest
        self.commands = 0                # commands other than clear seen
        self.processed = {}              # command id -> the cycles it was processed in
        arm.start_script()               # the program plays from its first cycle
        self._outputs[self.state_register] = READY

    @property
    def playing(self):
        return self.arm.running

    def _doubles(self, first, count):
        return [self._inputs[f"input_double_register_{i + self.offset}"] for i in range(first, first + count)]

    def cycle(self, now):
        if not self.playing:
            return
        cmd = int(self._inputs[self.command_register])
        if self._stopping is not None:         # the script is inside stopj / stopl until the arm rests
            if self.arm.stop_finished():
                self._stopping = None
                self._outputs[self.state_register] = DONE
            return
        if cmd in REALTIME:
            self._process(cmd, now)
            if self.playing:
                self._outputs[self.state_register] = READY
        elif cmd == 0:
            self._executing = False
            self._outputs[self.state_register] = READY
        elif not self._executing:
            self._executing = True
            if self._process(cmd, now):
                self._outputs[self.state_register] = DONE

    def _process(self, cmd, now):
        """Act on one command; True if it is done at once."""
        self.commands += 1
        self.processed[cmd] = self.processed.get(cmd, 0) + 1
        arm = self.arm
        if cmd in (SPEEDJ, SERVOJ) and (cmd == SERVOJ) != arm.position_mode:
            # the simulated arm takes the command its vendor takes: velocity or position
            self._log(f"control script: {command_name(cmd)} is not emulated on this arm (its vendor loop takes a "
                      f"{'position' if arm.position_mode else 'velocity'} command: "
                      f"{'servoJ' if arm.position_mode else 'speedJ'}): the script stops")
            arm.end_script("not emulated", cmd)
            return False
        arguments = self._doubles(0, ARGUMENTS.get(cmd, 0))
        wrong = _wrong_argument(cmd, arguments, arm.position_mode)
        if wrong:
            # a URScript runtime error: the script ends, the client's call returns False
            self._log(f"control script: {command_name(cmd)} (id {cmd}) with {wrong}: the script stops, as on a "
                      "controller where the script fails on its argument")
            arm.end_script("invalid argument", cmd)
            return False
        if cmd == SPEEDJ:
            arm.speed_j(arguments[:6], arguments[6])
        elif cmd == SERVOJ:
            arm.servo_j(arguments)
        elif cmd in (SPEED_STOP, SERVO_STOP):
            arm.stop(arguments[0])
            self._stopping = cmd
            return False
        elif cmd == SET_WATCHDOG:
            frequency = arguments[0]
            arm.set_watchdog(frequency, now)
            self._log(f"control script: watchdog on {self.command_register} at {frequency:g} Hz "
                      f"(not updated for {1 / frequency:g} s: the script stops the arm)")
        elif cmd == STOP_SCRIPT:
            arm.end_script("script stopped")         # the program ends; nothing is answered
            return False
        else:
            self._log(f"control script: {command_name(cmd)} (id {cmd}) is not emulated: the script stops, as on "
                      "a controller where the script fails; the client's call returns False"
                      + (" (a real-time call: its next one)" if cmd in REALTIME else ""))
            arm.end_script("not emulated", cmd)
            return False
        return True
