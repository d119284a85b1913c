"""The UR driver against the installed ur_rtde wheel (the ``[ur]`` extra;
skipped without it): every call the loop makes exists with a compatible
signature, and a connection to 127.0.0.1, where nothing listens, fails fast
with one line. Only the loopback address is ever used here."""
import re
import time

import pytest

from dynmod_drake.hardware import simur
from dynmod_drake.hardware.ur import CONTROL_CALLS, RECEIVE_CALLS, ConnectionFailed, connect

rtde_control = pytest.importorskip("rtde_control")
rtde_receive = pytest.importorskip("rtde_receive")


def _parameters(method):
    """[(name, has default)] of a pybind11 method from its signature line (without self)."""
    line = method.__doc__.strip().splitlines()[0]
    inside = line[line.index("(") + 1: line.rindex(") ->") if ") ->" in line else line.rindex(")")]
    params = []
    for part in re.split(r",\s*(?![^\[]*\])", inside):
        name = part.split(":")[0].strip()
        if name and name != "self":
            params.append((name, "=" in part))
    return params


@pytest.mark.parametrize("cls, calls", [(rtde_control.RTDEControlInterface, CONTROL_CALLS),
                                        (rtde_receive.RTDEReceiveInterface, RECEIVE_CALLS)])
def test_every_call_exists_with_a_compatible_signature(cls, calls):
    for name, passed in calls.items():
        assert hasattr(cls, name), f"{cls.__name__}.{name} is not in the installed ur_rtde"
        params = _parameters(getattr(cls, name))
        required = [p for p, has_default in params if not has_default]
        assert len(required) <= len(passed) <= len(params), (name, params, passed)
        for (p, _), ours in zip(params, passed):     # where the wheel names them, the names agree
            assert re.fullmatch(r"arg\d+", p) or p == ours, (name, p, ours)


def test_the_rehearsal_answers_the_same_calls():
    for name, passed in CONTROL_CALLS.items():
        assert hasattr(simur._Control, name), name
    for name in RECEIVE_CALLS:
        assert hasattr(simur._Receive, name), name


@pytest.mark.parametrize("dry_run", [False, True])
def test_connecting_to_loopback_with_nothing_listening_fails_fast(dry_run, loopback_ur_ports):
    start = time.monotonic()
    with pytest.raises(ConnectionFailed) as info:
        connect("127.0.0.1", period=0.002, dry_run=dry_run)
    assert time.monotonic() - start < 2.0
    message = str(info.value)
    assert "\n" not in message and "127.0.0.1" in message


def test_cli_run_ur_on_loopback_fails_with_one_line(capfd, loopback_ur_ports):
    """One line on the process's stderr: ur_rtde's own C++ line (``connect:
    Connection refused``) goes into dynmod's."""
    from dynmod_drake.app.cli import main
    from dynmod_drake.harness.scenarios import load_scenario
    scenario = "experiments/examples/ur10_joint_direct.yaml"     # a model with joint limits (a real UR's)
    load_scenario(scenario)                       # read and checked once (the timing below is the connection's)
    start = time.monotonic()
    assert main(["run", scenario, "--robot", "ur", "--host", "127.0.0.1", "--duration", "1"]) == 1
    assert time.monotonic() - start < 2.0        # it connects before building the controller
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dynmod: cannot connect to the UR at 127.0.0.1"), err
    assert "Connection refused" in err[0]


def test_what_the_driver_writes_while_it_connects_is_kept_in_every_ending(monkeypatch, capfd):
    """ur_rtde's C++ code writes to the process's stderr while it connects. Those lines are in
    the one line of a connection that fails, passed on to stderr once it connects (its
    connect lines left out), and passed on when a Ctrl-C stops the connecting (they had been
    dropped then). Fake interfaces that write as the wheel does stand in for it."""
    import os
    from dynmod_drake.hardware import ur

    def interfaces(receive_says, control_says, control_raises=None):
        class Receive:
            def __init__(self, host, frequency):
                os.write(2, receive_says)

            def isConnected(self):
                return True

            def disconnect(self):
                pass

        class Control:
            def __init__(self, host, frequency):
                os.write(2, control_says)
                if control_raises is not None:
                    raise control_raises

        return type("control", (), {"RTDEControlInterface": Control}), type(
            "receive", (), {"RTDEReceiveInterface": Receive})
    monkeypatch.setattr(ur, "no_delay", lambda: 0)
    monkeypatch.setattr(ur, "_import", lambda: interfaces(b"connect: Connection refused\nReconnected\n",
                                                          b"Control script sent\n"))
    capfd.readouterr()
    ur.connect("127.0.0.1", period=0.002)
    assert capfd.readouterr().err.splitlines() == ["Reconnected", "Control script sent"]
    monkeypatch.setattr(ur, "_import", lambda: interfaces(b"Reconnected\n", b"Unable to start synchronization\n",
                                                          RuntimeError("RTDE control script failed")))
    with pytest.raises(ConnectionFailed) as e:
        ur.connect("127.0.0.1", period=0.002)
    assert "(RTDE control script failed)" in str(e.value)
    assert str(e.value).endswith("(ur_rtde said: Unable to start synchronization)")
    assert capfd.readouterr().err.splitlines() == ["Reconnected"]      # the receive interface's, once it connected
    monkeypatch.setattr(ur, "_import", lambda: interfaces(b"", b"Reconnecting...\n", KeyboardInterrupt()))
    with pytest.raises(KeyboardInterrupt):
        ur.connect("127.0.0.1", period=0.002)
    assert capfd.readouterr().err.splitlines() == ["Reconnecting..."]
