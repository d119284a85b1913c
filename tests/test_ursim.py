"""The hardware path end to end with the real ur_rtde client (the wheel of
the ``test`` extra) against ``dynmod ursim`` on 127.0.0.1: the driver loop of
``dynmod run --robot ur`` through rtde_control / rtde_receive at 125 Hz
(CB3, 3.15) and 500 Hz (e-Series, 5.11) for a velocity (speedJ) and a
position (servoJ) scenario, compared with the lockstep simulation; the
faults on the wire; other RTDE clients, the dashboard and the script port.

The controller is a separate process (``python -m dynmod_drake.app.cli
ursim``), started fresh where the arm must start at q0. The ports are fixed:
the whole module holds the lock of ``loopback_ur_ports`` (conftest). Runs
are a few seconds long."""
import json
import math
from pathlib import Path
import re
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from dynmod_drake.hardware.loop import run_on_robot
from dynmod_drake.models import RobotModel
from dynmod_drake.hardware.session import prepare
from dynmod_drake.hardware.ur import ConnectionFailed, connect, disconnect
from dynmod_drake.harness.metrics import error_norms
from dynmod_drake.harness.runner import run
from dynmod_drake.harness.scenarios import load_scenario, variants

rtde_control = pytest.importorskip("rtde_control")
rtde_receive = pytest.importorskip("rtde_receive")
pytestmark = pytest.mark.usefixtures("loopback_ur_ports")

# the UR10 in velocity (speedJ: joint_direct on its six joints) and position (servoJ: the paper's experiment)
VELOCITY, POSITION = "experiments/examples/ur10_joint_direct.yaml", "experiments/ur10_tracking.yaml"
PERIOD = {"3.15": 0.008, "5.11": 0.002}


def _die_with_parent():
    """In a child process: killed when the test process dies (Linux), so no controller outlives a test run."""
    import ctypes
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)      # PR_SET_PDEATHSIG


class URSimProcess:
    """``dynmod ursim`` in a subprocess: its log lines as they come, and a
    deadline after which it is killed (so a client call waiting on it returns
    and a broken test fails instead of hanging)."""

    def __init__(self, scenario, *args, deadline=90.0):
        self.process = subprocess.Popen(
            [sys.executable, "-m", "dynmod_drake.app.cli", "ursim", scenario, *args],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1, preexec_fn=_die_with_parent)
        self.lines = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self._killer = threading.Timer(deadline, self.process.kill)
        self._killer.daemon = True
        self._killer.start()
        self.wait_for("listening on 127.0.0.1", 60.0)

    def _read(self):
        try:
            for line in self.process.stdout:
                self.lines.append((time.monotonic(), line.rstrip("\n")))
        except ValueError:                 # closed by stop()
            pass

    def wait_for(self, pattern, timeout, after=0.0):
        """The first log line after ``after`` (monotonic) matching ``pattern``: (time, line)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for t, line in list(self.lines):
                if t >= after and re.search(pattern, line):
                    return t, line
            if self.process.poll() is not None and not self._reader.is_alive():
                break
            time.sleep(0.01)
        raise AssertionError(f"no log line {pattern!r} within {timeout} s; log:\n" + self.text())

    def text(self):
        return "\n".join(line for _, line in self.lines)

    def stop(self):
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(15)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._killer.cancel()
        self._reader.join(5)
        self.process.stdout.close()
        return self.text()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def scenario(path, version, duration):
    """The scenario as ``dynmod run --period`` prepares it for the version's rate."""
    scn = variants(load_scenario(path))[load_scenario(path).name]
    if path == VELOCITY:
        # the lockstep model's vendor takes each velocity command at once; ur_rtde caps speedJ's
        # acceleration at 40 rad/s^2 (it refuses more): the largest it accepts
        scn.hardware.speed_acceleration = 40.0
        if version == "3.15":
            scn.schedule.period = 0.024              # 3 CB3 periods (20 ms is not a whole number of 8 ms)
    scn, _ = prepare(scn, period=PERIOD[version], duration=duration)
    scn.hardware.watchdog_frequency = 2.0         # tests share loaded cores; the stall tests set their own
    return scn


def drive(scn, **kwargs):
    """run_on_robot through the real client on 127.0.0.1."""
    control, receive = connect("127.0.0.1", period=scn.hardware.robot_period)
    try:
        return run_on_robot(scn, control, receive, **kwargs)
    finally:
        disconnect(control, receive)


def late_ms(log_text):
    """The simulated controller's own worst lateness, from its last line (ms)."""
    return float(re.search(r"the longest ([0-9.]+) ms", log_text).group(1))


def received(log_text):
    """{input recipe: data packages} of the control interface's connection (its disconnect line)."""
    line = [line for line in log_text.splitlines() if "data packages by input recipe" in line][-1]
    return {int(i): int(n) for i, n in re.findall(r"(\d+): (\d+)", line.split("input recipe:")[1])}


def processed(log_text, name):
    """Cycles in which the control script processed ``name`` (its end-of-script line)."""
    m = re.search(rf"{name} in (\d+) cycles", log_text)
    return int(m.group(1)) if m else 0


# -- the scenario through the real client, against the lockstep simulation ---------------------------

@pytest.mark.slow                     # seconds of real time
@pytest.mark.parametrize("path, version", [(VELOCITY, "5.11"), (VELOCITY, "3.15"), (POSITION, "5.11"),
                                           (POSITION, "3.15")])
def test_real_client_tracks_like_lockstep(path, version):
    """2 s through rtde_control / rtde_receive. The loop's clock is not in
    phase with the controller's cycle (as with a real UR): the state it reads
    is up to one period old, its command waits up to one period for the
    next cycle and then acts for one, so the loop sees the arm up to three
    controller periods later than the lockstep simulation does, later when
    either side runs late; and speedJ ramps at 40 rad/s^2 where the lockstep
    vendor steps (up to 2 / 40 s for a change of 2 rad/s: a bound for any
    run that keeps its velocities within 2 rad/s). Over a delay D the
    error norm moves by at most the speed of what it measures (|q'| of the
    lockstep run, or its tool speed) times D: the two agree within that, with
    D = 3 periods + both sides' worst lateness (+ the ramp), and never
    looser than 1 deg / 0.5 cm."""
    scn = scenario(path, version, 2.0)
    dt = scn.hardware.robot_period
    with URSimProcess(path, "--version", version) as ur:
        result = drive(scn)
        log = ur.stop()
    assert result.reason == "completed", log
    hw = result.metrics["hardware"]
    assert hw["periods"] + hw["missed_periods"] >= 0.99 * 2.0 / dt
    recipe = 13 if path == VELOCITY else 2                      # ur_rtde's input recipes of speedJ, servoJ
    assert received(log).get(recipe) == hw["periods"], log      # every command reached the controller
    assert "watchdog stop" not in log
    stops = [line for line in log.splitlines() if "arm at" in line]
    assert stops[-1].endswith("script stopped")                 # speedStop / servoStop, then stopScript
    delay = 3 * dt + hw["lateness_max_ms"] * 1e-3 + late_ms(log) * 1e-3
    lock = run(scn)
    t = lock.log["t"]
    if path == VELOCITY:
        n = lock.log["state"].shape[1] // 2
        speed = np.degrees(np.max(np.linalg.norm(lock.log["state"][:, n:], axis=1)))      # deg/s
        tolerance = max(1.0, speed * (delay + 2.0 / 40.0))
        kind = "joint"
    else:
        speed = np.max(np.linalg.norm(np.diff(lock.log["x"], axis=0), axis=1) / np.diff(t))  # m/s
        tolerance = max(0.005, speed * delay)
        kind = "task"
    a = error_norms(result.log, kind)
    b = np.interp(result.log["t"], t, error_norms(lock.log, kind))
    assert result.log["t"][-1] > 1.9
    assert np.max(np.abs(a - b)) < tolerance, (np.max(np.abs(a - b)), tolerance, hw)


def at_rest(seconds=1.0):
    """After ``seconds``, read by a receive interface of its own: whether the
    controller's target velocity is zero and |q'| < 0.1 rad/s (stopped: a PI
    velocity loop still settles under gravity, a few 0.01 rad/s decaying over
    seconds), and the runtime state (1: the program stopped)."""
    time.sleep(seconds)
    receive = rtde_receive.RTDEReceiveInterface("127.0.0.1", 125.0)
    try:
        stopped = not np.any(receive.getTargetQd()) and np.max(np.abs(receive.getActualQd())) < 0.1
        return stopped, receive.getRuntimeState()
    finally:
        receive.disconnect()


def watchdog_trip(log_text):
    """Seconds since the last input when the watchdog stopped the arm (its log line)."""
    return float(re.search(r"watchdog stop \(([0-9.]+)\)", log_text).group(1))


# -- faults on the wire --------------------------------------------------------------------------------------

@pytest.mark.slow                     # seconds of real time
def test_a_stalled_driver_is_stopped_by_the_watchdog():
    """The driver stalls 0.6 s at t = 0.5 s; the controller's watchdog (4 Hz)
    ends the control script 0.25 s after the last command arrived (checked
    once per controller cycle); the next command is refused, the run ends
    with the stop calls and the log up to the stall; the arm comes to rest."""
    scn = scenario(VELOCITY, "5.11", 2.0)
    scn.hardware.watchdog_frequency = 4.0
    stalled = []
    with URSimProcess(VELOCITY, "--version", "5.11") as ur:
        result = drive(scn, on_period=lambda k: k >= 250 and not stalled and (stalled.append(k), time.sleep(0.6)))
        stopped, runtime = at_rest(0.5)
        log = ur.stop()
    assert stalled and "refused" in result.reason, (result.reason, log)
    tripped = watchdog_trip(log)
    assert 0.25 <= tripped <= 0.25 + 2 * 0.002 + late_ms(log) * 1e-3
    assert abs(result.log["t"][-1] - stalled[0] * 0.002) < 0.05
    assert stopped and runtime == 1                         # at rest; the program stopped


def _scenario_file(tmp_path, watchdog_frequency):
    """The velocity scenario with the test's hardware fields, for a ``dynmod run`` in a process of its own."""
    path = tmp_path / Path(VELOCITY).name
    path.write_text(Path(VELOCITY).read_text() + f"\nhardware: {{speed_acceleration: 40.0, watchdog_frequency: "
                                             f"{watchdog_frequency}}}\n")
    return path


def _dynmod_run(path, out, duration):
    return subprocess.Popen([sys.executable, "-m", "dynmod_drake.app.cli", "run", str(path), "--robot", "ur",
                             "--host", "127.0.0.1", "--period", "0.002", "--duration", str(duration), "--out",
                             str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_die_with_parent)


@pytest.mark.slow                     # seconds of real time
def test_a_second_controller_is_refused_and_a_killed_one_is_stopped_by_the_watchdog(tmp_path):
    """``dynmod run`` drives the arm (a process of its own); a second
    ``dynmod run`` is refused (the controller answers IN_USE to its input
    setup: one line, exit code 1) and the first drives on; then the first is
    killed (SIGKILL): its connections drop, no more commands come, and the
    watchdog (1 Hz: the first run must outlive the second's start on loaded
    cores) ends the control script within its period; the arm comes to
    rest."""
    path = _scenario_file(tmp_path, 1.0)
    with URSimProcess(VELOCITY, "--version", "5.11") as ur:
        first = _dynmod_run(path, tmp_path / "first", 30.0)
        try:
            started, _ = ur.wait_for("the arm starts", 60.0)
            second = _dynmod_run(path, tmp_path / "second", 2.0)
            out, err = second.communicate(timeout=60)
            assert second.returncode == 1, (out, err, ur.text())
            ours = [line for line in err.splitlines() if line.startswith("dynmod:")]
            assert len(ours) == 1 and "cannot connect to the UR at 127.0.0.1" in ours[0] and "in use" in ours[0], \
                (ours, ur.text())
            assert "Traceback" not in err
            ur.wait_for("input setup refused: .*IN_USE.*another RTDE client", 5.0)
            assert first.poll() is None and "watchdog stop" not in ur.text(), \
                (first.communicate(), ur.text())                                # the first drives on
            killed = time.monotonic()
            first.kill()
            tripped_at, _ = ur.wait_for(r"watchdog stop", 5.0, after=killed)
        finally:
            first.kill()
            first.communicate()
        stopped, runtime = at_rest(1.0)
        log = ur.stop()
    assert watchdog_trip(log) <= 1.0 + 2 * 0.002 + late_ms(log) * 1e-3
    assert tripped_at - killed < 1.0 + 0.2                        # (the test reads the log lines as they come)
    assert stopped and runtime == 1


@pytest.mark.slow                     # seconds of real time
def test_a_silent_robot_ends_the_run_without_waiting_for_it(tmp_path):
    """The controller process stops (SIGSTOP) for 3 s, longer than the
    client's 2.5 s deadline, under ``dynmod run`` (a process of its own). The
    loop waits for the next state (the controller does not tick meanwhile)
    and ends the run after the watchdog's period (0.5 s), with the stop that
    does not wait (one zero speedJ), the log
    and metrics kept, and exits (exit code 1, no crash: the wheel's
    interfaces are left to the end of the process, their disconnect can
    crash after the client's reconnects). Resumed, the controller has had no
    command for 3 s: its watchdog ends the script before it reads what was
    queued meanwhile, and the arm comes to rest."""
    path = _scenario_file(tmp_path, 2.0)
    with URSimProcess(VELOCITY, "--version", "5.11") as ur:
        driver = _dynmod_run(path, tmp_path, 6.0)
        try:
            ur.wait_for("the arm starts", 60.0)
            time.sleep(0.5)
            ur.process.send_signal(signal.SIGSTOP)
            time.sleep(3.0)
            ur.process.send_signal(signal.SIGCONT)
            out, err = driver.communicate(timeout=60)
        finally:
            ur.process.send_signal(signal.SIGCONT)
            driver.kill()
            driver.communicate()
        ur.wait_for("watchdog stop", 10.0)
        stopped, _ = at_rest(1.0)
        log = ur.stop()
    assert driver.returncode == 1, (driver.returncode, out, err)
    assert "the robot is silent (no new state for" in out
    name = load_scenario(VELOCITY).name
    metrics = json.loads((tmp_path / name / "metrics.json").read_text())
    assert metrics["hardware"]["stop_reason"].startswith("the robot is silent")
    t = dict(np.load(tmp_path / name / "log.npz"))["t"]
    assert 0.2 < t[-1] < 1.2                                   # the log up to the silence
    assert re.search(r"stalled for (2\.9|3\.[0-9])", log) and watchdog_trip(log) > 2.5
    assert stopped


@pytest.mark.slow                     # seconds of real time
@pytest.mark.parametrize("option, cause", [("--protective-stop-at=0.6", "injected at 0.6 s"),
                                           ("--joint-speed-limit=0.2", "exceeds its speed limit 0.2")])
def test_a_protective_stop_ends_the_run(option, cause):
    """A protective stop raised by the simulated arm (injected, or a joint
    over the safety speed limit): the client sees it, the run ends with the
    stop calls (refused at once: the program stopped) and the log kept; the
    dashboard reports it and unlocks it."""
    import dashboard_client
    scn = scenario(VELOCITY, "5.11", 2.0)
    with URSimProcess(VELOCITY, "--version", "5.11", option) as ur:
        start = time.monotonic()
        result = drive(scn)
        took = time.monotonic() - start
        dashboard = dashboard_client.DashboardClient("127.0.0.1")
        dashboard.connect()
        mode = dashboard.safetymode()
        dashboard.unlockProtectiveStop()
        after = dashboard.safetymode()
        dashboard.disconnect()
        log = ur.stop()
    assert result.reason == "protective stop", (result.reason, log)
    assert re.search(rf"arm at [0-9.]+ s: protective stop \(.*{cause}", log), log
    end = result.log["t"][-1]
    assert (abs(end - 0.6) < 0.1 if "injected" in cause else end < 1.9) and len(result.log["t"]) >= 2
    assert took < 8.0                                          # the stop calls did not wait
    assert mode == "Safetymode: PROTECTIVE_STOP" and after == "Safetymode: NORMAL"


_STUB = """
import socket, sys
server = socket.socket()
server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
server.bind(("127.0.0.1", 30004))
server.listen(4)
print("listening", flush=True)
while True:
    conn, _ = server.accept()
    if sys.argv[1] == "after the first request":
        conn.recv(64)
    conn.close()
"""


@pytest.mark.parametrize("behaviour", ["at once", "after the first request"])
def test_a_connection_dropped_at_start_is_one_line(behaviour, capfd):
    """A listener on 127.0.0.1:30004 (a process of its own: the client holds
    the GIL while it connects) that drops each connection at once, or after
    the client's first request: ``dynmod run`` fails with one line."""
    from dynmod_drake.app.cli import main
    stub = subprocess.Popen([sys.executable, "-c", _STUB, behaviour], stdout=subprocess.PIPE, text=True,
                            preexec_fn=_die_with_parent)
    try:
        assert stub.stdout.readline().strip() == "listening"
        start = time.monotonic()
        code = main(["run", VELOCITY, "--robot", "ur", "--host", "127.0.0.1", "--duration", "1"])
        took = time.monotonic() - start
    finally:
        stub.kill()
        stub.communicate()
    err = capfd.readouterr().err
    ours = [line for line in err.splitlines() if line.startswith("dynmod:")]
    assert code == 1 and len(ours) == 1 and ours[0].startswith("dynmod: cannot connect to the UR at 127.0.0.1")
    assert "Traceback" not in err and took < 5.0


def _serves_on(ur, q_full):
    """The controller still runs, and the real client reads the arm at q_full."""
    assert ur.process.poll() is None
    receive = rtde_receive.RTDEReceiveInterface("127.0.0.1", 125.0, ["timestamp", "actual_q"])
    try:
        assert np.allclose(receive.getActualQ(), q_full)
    finally:
        receive.disconnect()


@pytest.mark.slow                     # seconds of real time
def test_a_rate_the_controller_refuses_is_one_line_in_seconds(capfd):
    """A CB3 (125 Hz) asked for RTDE data at 500 Hz (the e-Series' default
    period) refuses the output setup: the connection fails at once, saying
    which period to give; before, ur_rtde's control interface retried the
    refused setup for ever and ignored Ctrl-C. What ur_rtde's C++ code wrote
    to stderr meanwhile is in that one line (it came raw before it)."""
    with URSimProcess(VELOCITY, "--version", "3.15") as ur:
        start = time.monotonic()
        capfd.readouterr()
        with pytest.raises(ConnectionFailed, match=r"refused RTDE data at 500 Hz .* \(give --period 0.008\)") as e:
            connect("127.0.0.1", period=PERIOD["5.11"])
        assert time.monotonic() - start < 10.0
        assert "(ur_rtde said: Unable to start synchronization" in str(e.value)
        assert "Unable to start synchronization" not in capfd.readouterr().err
        ur.wait_for(r"output setup refused: frequency 500 Hz", 5.0)
        control, receive = connect("127.0.0.1", period=PERIOD["3.15"])      # the CB3's own rate connects
        assert receive.isConnected()
        disconnect(control, receive)


def test_a_port_already_taken_is_a_clear_error():
    taken = socket.socket()
    taken.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    taken.bind(("127.0.0.1", 29999))
    taken.listen(1)
    try:
        done = subprocess.run([sys.executable, "-m", "dynmod_drake.app.cli", "ursim", VELOCITY],
                              capture_output=True, text=True, timeout=60)
    finally:
        taken.close()
    lines = [line for line in (done.stdout + done.stderr).splitlines() if line.strip()]
    assert done.returncode == 1 and len(lines) == 1, lines
    assert lines[0].startswith("dynmod: error: port 29999 on 127.0.0.1 is already taken")


# -- other clients, the dashboard and the script port, on one controller -------------------------------------

@pytest.fixture(scope="class")
def ur():
    with URSimProcess(POSITION, "--version", "5.11") as ur:
        yield ur


@pytest.fixture(scope="class")
def q0():
    from dynmod_drake.hardware.joints import JointMap
    scn = variants(load_scenario(POSITION))["ur10_tracking"]
    return scn, JointMap(RobotModel.from_config(scn.robot)).full_q0(scn.q0)


class TestOneController:
    """One ``dynmod ursim`` of ur10_tracking (e-Series) serves these in turn."""

    def test_a_custom_variable_list_gets_its_fields_or_not_found(self, ur, q0):
        scn, q_full = q0
        receive = rtde_receive.RTDEReceiveInterface("127.0.0.1", 125.0, ["timestamp", "actual_q", "runtime_state"])
        try:
            assert np.allclose(receive.getActualQ(), q_full) and receive.getTimestamp() > 0
        finally:
            receive.disconnect()
        with pytest.raises(RuntimeError, match=r"not found by the controller: \[no_such_field\]"):
            rtde_receive.RTDEReceiveInterface("127.0.0.1", 125.0, ["actual_q", "no_such_field"])
        ur.wait_for("output setup refused: NOT_FOUND 'no_such_field'", 5.0)

    def test_a_plain_rtde_client_and_several_at_once(self, ur, q0):
        """A client of the protocol alone (as UR's RTDE client: no trailing
        comma), beside a receive interface: its fields, at its rate; the tool
        pose is the model's forward kinematics of the task frame at q0."""
        from dynmod_drake.models import PlantKinematics, load_plant
        scn, q_full = q0
        receive = rtde_receive.RTDEReceiveInterface("127.0.0.1", 500.0)
        sock = socket.create_connection(("127.0.0.1", 30004), timeout=5.0)
        try:
            def request(kind, payload=b""):
                sock.sendall(struct.pack(">HB", 3 + len(payload), kind) + payload)
                return reply()

            def reply():
                size, kind = struct.unpack(">HB", _read(sock, 3))
                return kind, _read(sock, size - 3)
            assert request(86, struct.pack(">H", 2)) == (86, b"\x01")
            kind, payload = request(118)
            assert struct.unpack(">IIII", payload)[:3] == (5, 11, 1)
            kind, payload = request(79, struct.pack(">d", 125.0) + b"timestamp,actual_q,actual_TCP_pose,runtime_state")
            assert payload[0] == 1 and payload[1:] == b"DOUBLE,VECTOR6D,VECTOR6D,UINT32"
            assert request(83) == (83, b"\x01")
            packages = [struct.unpack(">Bd6d6dI", reply()[1]) for _ in range(4)]
            stamp = receive.getTimestamp()
        finally:
            sock.close()
            receive.disconnect()
        stamps = np.array([p[1] for p in packages])
        steps = np.diff(stamps) / 0.008                                   # 125 Hz of a 500 Hz controller
        assert np.allclose(steps, np.round(steps), atol=1e-6) and np.all(np.round(steps) >= 1)   # (late cycles skip some)
        assert abs(stamp - stamps[-1]) < 0.1                                # the same clock for both clients
        assert np.allclose(packages[-1][2:8], q_full)
        tool = PlantKinematics(load_plant(scn.robot.model), scn.robot.task_frame).position(q_full)
        assert np.allclose(packages[-1][8:11], tool, atol=1e-9)

    def test_malformed_rtde_packages_close_their_connection_only(self, ur, q0):
        """A client's malformed package (a protocol version request without its version, an output
        setup whose frequency is cut short, random bytes): the controller logs it and closes that
        connection (it ended with struct.error, exit 1); the real client reads the arm after them."""
        scn, q_full = q0
        for package in (struct.pack(">HB", 3, 86), struct.pack(">HB", 5, 79) + b"\x40\x5f"):
            with socket.create_connection(("127.0.0.1", 30004), timeout=5.0) as sock:
                sock.sendall(package)
                try:
                    assert sock.recv(64) == b""          # closed by the controller, nothing answered
                except ConnectionResetError:
                    pass
        with socket.create_connection(("127.0.0.1", 30004), timeout=5.0) as sock:
            sock.sendall(bytes(range(7, 250, 3)))       # random bytes, then the client goes away
        ur.wait_for(r"a malformed RTDE package of type 86 \(.*\); closing the connection", 5.0)
        ur.wait_for(r"a malformed RTDE package of type 79 \(.*\); closing the connection", 5.0)
        _serves_on(ur, q_full)

    def test_what_a_client_asks_beyond_the_limits_is_refused_and_the_controller_serves_on(self, ur, q0):
        """A client's 256th output (and input) setup on one connection: its recipe id did not fit its
        byte, and struct.pack's error ended the controller (it had been taken for a malformed
        package); an output frequency of 5e-324 Hz (in (0, 500]) overflowed its cycle count. Each
        is refused (recipe id 0) with a log line; the connection and the controller go on."""
        scn, q_full = q0
        with socket.create_connection(("127.0.0.1", 30004), timeout=5.0) as sock:
            def request(kind, payload):
                sock.sendall(struct.pack(">HB", 3 + len(payload), kind) + payload)
                size, kind = struct.unpack(">HB", _read(sock, 3))
                return _read(sock, size - 3)
            ids = [request(79, struct.pack(">d", 125.0) + b"timestamp")[0] for _ in range(256)]
            assert ids == list(range(1, 256)) + [0]
            ids = [request(73, f"input_double_register_{k % 48}".encode())[0] for k in range(256)]
            assert ids == list(range(1, 256)) + [0]
            assert request(79, struct.pack(">d", 5e-324) + b"timestamp")[0] == 0
        ur.wait_for("output setup refused: 255 output recipes already", 5.0)
        ur.wait_for("input setup refused: 255 input recipes already", 5.0)
        ur.wait_for(r"output setup refused: frequency 4.94066e-324 Hz is not in \[", 5.0)
        _serves_on(ur, q_full)

    def test_the_dashboard_through_the_real_client(self, ur):
        import dashboard_client
        dashboard = dashboard_client.DashboardClient("127.0.0.1")
        dashboard.connect()
        try:
            assert dashboard.polyscopeVersion() == "5.11.1.0"
            assert dashboard.getSerialNumber().isdigit()
            assert dashboard.robotmode() == "Robotmode: RUNNING"
            assert dashboard.safetymode() == "Safetymode: NORMAL"
            assert dashboard.running() is False
            with pytest.raises(RuntimeError, match="Failed to execute: play"):
                dashboard.play()
            dashboard.send("no such command\n")
            assert dashboard.receive() == "could not understand: 'no such command'"
        finally:
            dashboard.disconnect()

    def test_the_script_port_refuses_what_is_not_the_control_script(self, ur):
        with socket.create_connection(("127.0.0.1", 30003), timeout=5.0) as sock:
            sock.sendall(b"movej([0, -1.57, 0, 0, 0, 0])\ndef mine():\n  textmsg(\"hello\")\nend\n")
            ur.wait_for(r"refused a line of URScript \('movej.*only ur_rtde's control script is emulated", 5.0)
            ur.wait_for(r"refused a program 'mine' of [0-9]+ bytes that is not ur_rtde's control script", 5.0)

    def test_commands_not_emulated_are_refused_and_a_kick_after_a_command_overwrites_it(self, ur, q0):
        """moveJ (a waiting command) returns False at once and speedL (a
        real-time one) makes the next call return False; each stops the
        script with a log line. And the watchdog kick: sent after each servoJ
        it overwrites the command register before the script's next cycle
        reads it, so most servoJ are never seen; servoJ alone is seen every
        cycle (the reason the driver sends no kickWatchdog)."""
        scn, q_full = q0
        control = rtde_control.RTDEControlInterface("127.0.0.1", 500.0)
        try:
            start = time.monotonic()
            assert control.moveJ(list(q_full), 0.1, 0.1) is False
            assert time.monotonic() - start < 2.0
            ur.wait_for(r"moveJ \(id 1\) is not emulated", 5.0)
            assert control.reuploadScript()
            while not control.isProgramRunning():
                time.sleep(0.01)
            assert control.speedL([0.0] * 6, 0.5, 0.0) is True          # sent; the script stops on it
            ur.wait_for(r"speedL \(id 10\) is not emulated.*its next one", 5.0)
            time.sleep(0.05)
            assert control.speedStop(10.0) is False
            counts = []
            for kick in (True, False):
                assert control.reuploadScript()
                while not control.isProgramRunning():
                    time.sleep(0.01)
                control.setWatchdog(2.0)
                for k in range(200):
                    t = control.initPeriod()
                    control.servoJ(list(q_full), 0.0, 0.0, 0.002, 0.1, 300.0)     # hold q0
                    if kick:
                        control.kickWatchdog()
                    control.waitPeriod(t)
                control.servoStop(10.0)
                mark = time.monotonic()
                control.stopScript()
                _, line = ur.wait_for("the control script ended; it processed", 5.0, after=mark)
                counts.append(processed(line, "servoJ"))
        finally:
            control.disconnect()
        with_kick, alone = counts
        assert alone >= 200 and with_kick < 0.5 * 200, counts


    @pytest.mark.slow                 # three scripts uploaded, seconds of real time
    def test_a_command_of_an_argument_the_script_cannot_act_on_stops_the_script_not_the_controller(self, ur, q0):
        """A servoJ to NaN (it reached the simulated arm: Drake's NaN check ended the controller),
        a watchdog of 0 Hz (a division by zero ended it) or of NaN Hz (a watchdog that never
        trips): each stops the script
        with a log line, as a script's runtime error does, and the controller serves on (a velocity
        arm's stop of deceleration 0: test_the_arguments_a_script_cannot_act_on)."""
        scn, q_full = q0
        control = rtde_control.RTDEControlInterface("127.0.0.1", 500.0)
        try:
            assert control.servoJ([math.nan] + list(q_full[1:]), 0.0, 0.0, 0.002, 0.1, 300.0) is True   # real time
            ur.wait_for(r"servoJ \(id 11\) with argument 1 nan, not a finite number: the script stops", 5.0)
            time.sleep(0.05)
            assert control.servoStop(10.0) is False       # the script has stopped (and the register holds a stop)
            for call, line in ((lambda: control.setWatchdog(0.0), r"setWatchdog \(id 35\) with frequency 0, not above 0"),
                               (lambda: control.setWatchdog(math.nan), r"setWatchdog \(id 35\) with argument 1 nan")):
                assert control.reuploadScript()
                while not control.isProgramRunning():
                    time.sleep(0.01)
                start = time.monotonic()
                assert call() is False and time.monotonic() - start < 2.0
                ur.wait_for(line, 5.0)
            assert control.reuploadScript()
            while not control.isProgramRunning():
                time.sleep(0.01)
            assert control.servoStop(0.0) is True       # a position arm's stop ends at once, whatever its deceleration
        finally:
            control.disconnect()
        _serves_on(ur, q_full)


def test_the_arguments_a_script_cannot_act_on():
    """speedStop(0) on a velocity arm never ended (the client's call hung); on a position arm a
    stop ends at once whatever its deceleration."""
    from dynmod_drake.hardware.control_script import SERVOJ, SET_WATCHDOG, SPEED_STOP, SPEEDJ, _wrong_argument
    assert _wrong_argument(SPEED_STOP, [0.0]) == "deceleration 0, not above 0"
    assert _wrong_argument(SPEED_STOP, [0.0], position_mode=True) == ""
    assert _wrong_argument(SPEED_STOP, [2.0]) == ""
    assert _wrong_argument(SET_WATCHDOG, [-1.0]) == "frequency -1, not above 0"
    assert _wrong_argument(SPEEDJ, [0.0] * 6 + [-1.0, 0.002]) == "acceleration -1, below 0"
    assert _wrong_argument(SPEEDJ, [0.0] * 6 + [0.0, 0.002]) == ""
    assert _wrong_argument(SERVOJ, [0.0, math.inf, 0, 0, 0, 0]) == "argument 2 inf, not a finite number"

def _read(sock, n):
    data = b""
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        assert chunk, "the controller closed the connection"
        data += chunk
    return data


def test_ctrl_c_ends_the_controller_with_exit_code_130():
    """``dynmod ursim`` ended by Ctrl-C exits as every dynmod command does:
    128 + the signal's number (130; SIGTERM 143)."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        ur = URSimProcess(VELOCITY)
        ur.process.send_signal(sig)
        assert ur.process.wait(30) == 128 + sig, ur.text()
        ur.stop()
