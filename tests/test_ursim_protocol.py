"""The pieces of the simulated UR controller without sockets: RTDE framing
and recipes (against struct packing written out by hand), the field table's
version rules, the script port's cutting of programs and the recognition of
ur_rtde's control script, the control script's register handshake on the
simulated arm, and the dashboard's answers."""
import struct

import numpy as np
import pytest

from dynmod_drake.hardware import dashboard, rtde
from dynmod_drake.hardware.arm import SimulatedArm
from dynmod_drake.hardware.control_script import DONE, READY, ControlScript, read_programs, recognize
from dynmod_drake.harness.scenarios import load_scenario, variants


def test_framer_cuts_messages_split_anywhere():
    a = rtde.message(rtde.GET_URCONTROL_VERSION)
    b = rtde.message(rtde.DATA_PACKAGE, b"\x01" + struct.pack(">d", 1.5))
    stream = a + b
    framer = rtde.Framer()
    got = []
    for i in range(len(stream)):                      # one byte at a time
        got += framer.feed(stream[i:i + 1])
    assert got == [(118, b""), (85, b"\x01" + struct.pack(">d", 1.5))]
    assert struct.unpack(">HB", b[:3]) == (3 + 9, 85)
    with pytest.raises(rtde.Malformed):
        rtde.Framer().feed(b"\x00\x02U")


def test_only_a_clients_unreadable_package_is_malformed():
    """What a client sent that cannot be read is Malformed (the controller closes that
    connection); an error of the controller's own is not, so it is not logged as the
    client's fault."""
    with pytest.raises(rtde.Malformed, match="7 bytes where 8 are read"):
        rtde.parse_output_setup(b"\x40\x5f\x40\x00\x00\x00\x00")
    with pytest.raises(rtde.Malformed, match="1 bytes where 2 are read"):
        rtde.unpack_from(">H", b"\x00")
    from dynmod_drake.hardware.ursim import _RTDEClient

    class Server:
        lines = []

        def log(self, line):
            self.lines.append(line)

        def _closed(self, client):
            pass

        def _rtde_message(self, client, kind, payload, now):
            if kind == rtde.REQUEST_PROTOCOL_VERSION:
                rtde.unpack_from(">H", payload)
            raise ValueError("a bug of the controller's")

    class Socket:
        def setblocking(self, flag):
            pass

        def setsockopt(self, *option):
            pass

        def close(self):
            pass

    server = Server()
    client = _RTDEClient(server, Socket(), ("127.0.0.1", 1))
    client.receive(rtde.message(rtde.REQUEST_PROTOCOL_VERSION, b"\x00"), 0.0)
    assert not client.open and "a malformed RTDE package of type 86" in server.lines[-1]
    client = _RTDEClient(server, Socket(), ("127.0.0.1", 2))
    with pytest.raises(ValueError, match="a bug of the controller's"):
        client.receive(rtde.message(rtde.GET_URCONTROL_VERSION), 0.0)


def test_a_trailing_comma_ends_the_list_it_is_not_a_name():
    assert rtde.split_names("timestamp,actual_q,") == ["timestamp", "actual_q"]
    assert rtde.split_names("timestamp,actual_q") == ["timestamp", "actual_q"]
    assert rtde.split_names("timestamp,,actual_q") == ["timestamp", "", "actual_q"]    # an empty name: NOT_FOUND
    frequency, names = rtde.parse_output_setup(struct.pack(">d", 125.0) + b"actual_q,runtime_state,")
    assert frequency == 125.0 and names == ["actual_q", "runtime_state"]


def test_fields_by_controller_version():
    assert rtde.output_type("actual_q", (3, 15, 7)) == "VECTOR6D"
    assert rtde.output_type("payload_inertia", (3, 15, 7)) == "VECTOR6D"
    assert rtde.output_type("payload_inertia", (3, 14, 0)) == rtde.NOT_FOUND
    assert rtde.output_type("ft_raw_wrench", (3, 15, 7)) == rtde.NOT_FOUND      # e-Series only
    assert rtde.output_type("ft_raw_wrench", (5, 11, 1)) == "VECTOR6D"
    assert rtde.output_type("payload", (5, 5, 1)) == "DOUBLE"
    assert rtde.output_type("payload", (5, 5, 0)) == rtde.NOT_FOUND
    assert rtde.output_type("no_such_field", (5, 11, 1)) == rtde.NOT_FOUND
    assert rtde.output_type("", (5, 11, 1)) == rtde.NOT_FOUND


def test_recipe_packs_as_struct_does():
    names = ["timestamp", "actual_q", "robot_mode", "joint_mode", "runtime_state", "actual_digital_input_bits",
             "actual_tool_accelerometer", "output_bit_register_64"]
    types = [rtde.OUTPUTS[n] for n in names]
    recipe = rtde.Recipe(3, names, types)
    q = [0.1, -0.2, 0.3, -0.4, 0.5, -0.6]
    values = [12.5, q, 7, [253] * 6, 2, 2 ** 40 + 3, [0.0, 0.0, 9.81], True]
    payload = recipe.pack(values)
    assert payload == struct.pack(">Bd6di6iIQ3d?", 3, 12.5, *q, 7, *[253] * 6, 2, 2 ** 40 + 3, 0.0, 0.0, 9.81, True)
    back = recipe.unpack(payload)
    assert back["actual_q"] == tuple(q) and back["runtime_state"] == 2 and back["output_bit_register_64"] is True


def test_script_port_cuts_programs_and_lines():
    program = "def rtde_control():\n  if x:\n    y = 1\n  end\nend\n"
    units, rest = read_programs(program[:20])
    assert units == [] and rest == program[:20]
    units, rest = read_programs(program + "movej([0,0,0,0,0,0])\n" + "def other():\n  textmsg(1)\n")
    assert units == [program, "movej([0,0,0,0,0,0])\n"]      # the indented "end" closes a block, not the program
    assert rest.startswith("def other():")


def _fake_control_script(offset_text="0"):
    return ("def rtde_control():\n# HEADER_BEGIN\n    global reg_offset_float = # float register offset\n"
            f"{offset_text}    global reg_offset_int = # int register offset\n{offset_text}"
            "    def signal_ready():\n    end\n    def rtde_cmd():\n    end\n    def process_cmd(cmd):\n    end\nend\n")


def test_the_control_script_is_recognized_with_its_register_offset():
    assert recognize(_fake_control_script("0")) == (0, None)
    assert recognize(_fake_control_script("24")) == (24, None)
    offset, why = recognize("def rtde_control():\n  textmsg(1)\nend\n")
    assert offset is None and "not ur_rtde's control script" in why
    offset, why = recognize("def mine():\n  movej([0,0,0,0,0,0])\nend\n")
    assert offset is None and "'mine'" in why
    offset, why = recognize("stopj(2)\n")
    assert offset is None and "a line of URScript" in why


@pytest.fixture(scope="module")
def joint_direct():
    return variants(load_scenario("experiments/joint_direct.yaml"))["joint_direct"]


def _registers():
    inputs = {name: 0.0 if kind == "DOUBLE" else 0 for name, kind in rtde.INPUTS.items()}
    outputs = {f"output_int_register_{i}": 0 for i in range(48)}
    return inputs, outputs


def _send(inputs, cmd, doubles=(), offset=0):
    inputs[f"input_int_register_{offset}"] = cmd
    for i, x in enumerate(doubles):
        inputs[f"input_double_register_{i + offset}"] = x


def test_register_handshake_of_the_control_script(joint_direct):
    """ur_rtde's handshake: 1 ready once the script runs; a real-time command
    (speedJ) is taken every cycle it is in the register and answered 1; a
    waiting one (setWatchdog) answered 2 until the client clears (0), then 1;
    speedStop answered 2 only once the arm is at rest; stopScript ends the
    program; a command not emulated ends it too, so the client's wait returns."""
    arm = SimulatedArm(joint_direct, period=0.002, running=False)
    inputs, outputs = _registers()
    lines = []
    script = ControlScript(arm, inputs, outputs, log=lines.append)
    assert script.playing and outputs["output_int_register_0"] == READY
    _send(inputs, 35, [5.0])                          # setWatchdog(5)
    script.cycle(0.0)
    assert outputs["output_int_register_0"] == DONE and "5 Hz" in lines[-1]
    script.cycle(0.0)
    assert outputs["output_int_register_0"] == DONE   # until cleared
    _send(inputs, 0)
    script.cycle(0.0)
    assert outputs["output_int_register_0"] == READY
    qd = [0.3, -0.2, 0.1, 0.0, 0.0, 0.0]
    _send(inputs, 9, qd + [40.0, 0.002])              # speedJ(qd, 40, 0.002)
    for k in range(50):
        script.cycle(0.002 * k)
        assert outputs["output_int_register_0"] == READY
        arm.step(0.002 * k)
    assert script.processed[9] == 50
    assert np.allclose(arm.command, qd[:3])           # reached at 40 rad/s^2 within 50 periods
    _send(inputs, 15, [10.0])                         # speedStop(10): 0.3 rad/s at 10 rad/s^2 takes 15 periods
    periods = 0
    while outputs["output_int_register_0"] != DONE:
        script.cycle(0.1 + 0.002 * periods)
        arm.step(0.1 + 0.002 * periods)
        periods += 1
        assert periods < 100
    assert 15 <= periods <= 17 and not np.any(arm.command)
    _send(inputs, 0)
    script.cycle(0.2)
    assert outputs["output_int_register_0"] == READY
    _send(inputs, 255)                                # stopScript
    script.cycle(0.2)
    assert not script.playing and arm.events[-1][1] == "script stopped"


def test_a_command_not_emulated_ends_the_script(joint_direct):
    arm = SimulatedArm(joint_direct, period=0.002, running=False)
    inputs, outputs = _registers()
    lines = []
    script = ControlScript(arm, inputs, outputs, offset=24, log=lines.append)
    _send(inputs, 1, [0.0] * 8, offset=24)            # moveJ, with the upper-range registers
    script.cycle(0.0)
    assert not script.playing
    assert "moveJ (id 1) is not emulated" in lines[-1] and "returns False" in lines[-1]
    assert outputs["output_int_register_24"] == READY and outputs["output_int_register_0"] == 0


class _Robot:
    version = (5, 11, 1, 0)
    serial_number = "20000000001"
    robot_model = "UR10"
    playing, protective, program_name = True, False, "rtde_control"

    def __init__(self):
        self.done = []

    def stop_program(self, reason):
        self.done.append(reason)
        self.playing = False

    def release_protective_stop(self):
        self.done.append("released")
        self.protective = False

    def add_to_log(self, message):
        self.done.append(message)

    def shutdown(self):
        self.done.append("shutdown")


def test_dashboard_answers():
    robot = _Robot()
    assert dashboard.answer("PolyscopeVersion\n", robot).startswith("URSoftware 5.11.1.0")
    assert dashboard.answer("get serial number", robot).isdigit()
    assert dashboard.answer("programState", robot) == "PLAYING rtde_control"
    assert dashboard.answer("stop", robot) == "Stopped" and robot.done == ["dashboard stop"]
    assert dashboard.answer("running", robot) == "Program running: false"
    assert dashboard.answer("safetymode", robot) == "Safetymode: NORMAL"
    assert dashboard.answer("unlock protective stop", robot).startswith("Failed to execute")
    robot.protective = True
    assert dashboard.answer("safetystatus", robot) == "Safetystatus: PROTECTIVE_STOP"
    assert dashboard.answer("unlock protective stop", robot) == "Protective stop releasing"
    assert dashboard.answer("play", robot) == "Failed to execute: play"
    assert dashboard.answer("power off", robot) == "could not understand: 'power off'"
    robot.version = (3, 15, 7, 0)
    assert dashboard.answer("get serial number", robot) == "could not understand: 'get serial number'"
