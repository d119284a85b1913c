"""A Universal Robots arm through ur_rtde (pip ``ur-rtde``, the ``[ur]``
extra): its RTDEReceiveInterface reads the robot's state at the robot's
rate (the loop starts a period at each new state), its RTDEControlInterface
(which uploads ur_rtde's control script and takes control) takes ``speedJ``
/ ``servoJ``, the watchdog and the stops.

The calls the loop makes, with ur_rtde 1.6's signatures, are listed in
``CONTROL_CALLS`` / ``RECEIVE_CALLS`` (a test checks them against the
installed wheel). With ``dry_run`` only the receive interface connects:
nothing is uploaded and no command can be sent."""
import contextlib
import os
import sys
import tempfile

# name -> the argument names the loop passes (positionally), in order
CONTROL_CALLS = {
    "speedJ": ("qd", "acceleration", "time"),
    "servoJ": ("q", "speed", "acceleration", "time", "lookahead_time", "gain"),
    "speedStop": ("a",),
    "servoStop": ("a",),
    "stopScript": (),
    "setWatchdog": ("min_frequency",),
    "disconnect": (),
}
RECEIVE_CALLS = {
    "getTimestamp": (),
    "getActualQ": (),
    "getActualQd": (),
    "isProtectiveStopped": (),
    "disconnect": (),
}


class ConnectionFailed(RuntimeError):
    """The robot could not be reached (one line, with what to check)."""


#: how to install ur_rtde for ``--robot ur``
INSTALL = "pip install ur-rtde (in a checkout of this project: pip install -e '.[ur]')"
NOT_INSTALLED = f"ur_rtde (the pip package ur-rtde) is not installed: {INSTALL}"


def installed():
    """Whether ur_rtde's two modules can be imported (without importing them)."""
    import importlib.util
    return all(importlib.util.find_spec(m) is not None for m in ("rtde_control", "rtde_receive"))


def _import():
    try:
        import rtde_control
        import rtde_receive
    except ImportError:
        raise ConnectionFailed(NOT_INSTALLED) from None
    return rtde_control, rtde_receive


def no_delay(port=30004):
    """TCP_NODELAY on this process's sockets connected to ``port`` (the RTDE
    connections of ur_rtde's interfaces); returns how many. ur_rtde 1.6.5
    sets the option before connecting, and its connect closes and reopens
    the socket, which loses it: Nagle's algorithm then holds each command
    until the robot's next data package acknowledges the previous one, and
    the command acts a controller cycle later (measured against ``dynmod
    ursim``: a lag of two cycles instead of one for 35-100 % of the
    commands). Linux only (elsewhere: 0)."""
    import socket
    count = 0
    try:
        fds = [int(fd) for fd in os.listdir("/proc/self/fd")]
    except OSError:
        return 0
    for fd in fds:
        try:
            sock = socket.socket(fileno=os.dup(fd))
        except OSError:
            continue
        try:
            if sock.family in (socket.AF_INET, socket.AF_INET6) and sock.type == socket.SOCK_STREAM \
                    and sock.getpeername()[1] == port:
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                count += 1
        except OSError:
            pass
        finally:
            sock.close()
    return count


def connect(host, *, period, dry_run=False):
    """(control or None, receive) interfaces of the UR at ``host``, at the
    robot's control frequency 1 / period (500 Hz e-Series, 125 Hz CB3); their
    RTDE sockets with TCP_NODELAY (:func:`no_delay`). What ur_rtde's C++
    code writes to stderr meanwhile is in the one line of a connection that
    fails (:class:`ConnectionFailed`), and passed on to stderr otherwise."""
    rtde_control, rtde_receive = _import()
    frequency = 1.0 / period
    said = []
    try:
        with _driver_lines(said):
            receive = rtde_receive.RTDEReceiveInterface(host, frequency)
    except Exception as e:                         # noqa: BLE001  ur_rtde raises RuntimeError (and others)
        raise _cannot_connect(host, e, said) from None
    if not receive.isConnected():
        # the controller refused the output setup (a CB3 at 500 Hz): ur_rtde's receive interface
        # returns unconnected, and its control interface would retry the same setup for ever
        with _driver_lines(said):
            receive.disconnect()
        raise ConnectionFailed(
            f"the UR at {host} refused RTDE data at {frequency:g} Hz (the robot period {period:g} s): "
            "a CB3 controller runs at 125 Hz (give --period 0.008), an e-Series at up to 500 Hz"
            + _driver_said(said))
    _pass_on(said)                    # (connected: its tries' connect lines are no news)
    said = []
    try:
        with _driver_lines(said):
            control = None if dry_run else rtde_control.RTDEControlInterface(host, frequency)
    except Exception as e:                         # noqa: BLE001
        with _driver_lines(said):
            receive.disconnect()
        raise _cannot_connect(host, e, said) from None
    _pass_on(said)
    no_delay()
    return control, receive


def _split(said):
    """(ur_rtde's ``connect:`` lines, its other lines) of ``said``."""
    return [line for line in said if line.startswith("connect:")], [line for line in said
                                                                    if not line.startswith("connect:")]


def _pass_on(said):
    """What ur_rtde wrote while an interface connected, to stderr (its
    ``connect:`` lines left out: the interface connected)."""
    others = _split(said)[1]
    if others:
        print("\n".join(others), file=sys.stderr, flush=True)


@contextlib.contextmanager
def _driver_lines(said):
    """While an interface connects (or disconnects), the lines ur_rtde's C++
    code writes to the process's stderr (``connect: Connection refused``
    before its exception, ``Unable to start synchronization``) go to a file,
    and then into the list ``said`` (for the caller's one line or
    :func:`_pass_on`); a stop (Ctrl-C, SIGTERM) meanwhile passes them on
    to stderr itself."""
    sys.stderr.flush()
    saved = os.dup(2)
    stopped = False
    with tempfile.TemporaryFile() as file:
        os.dup2(file.fileno(), 2)
        try:
            yield
        except BaseException as e:
            stopped = not isinstance(e, Exception)
            raise
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            file.seek(0)
            said += [line.strip() for line in file.read().decode(errors="replace").splitlines() if line.strip()]
            if stopped and said:
                print("\n".join(said), file=sys.stderr, flush=True)


def _driver_said(said):
    """The end of a one-line error: what ur_rtde wrote, each line once, or ''."""
    return f" (ur_rtde said: {'; '.join(dict.fromkeys(said))})" if said else ""


def _cannot_connect(host, error, said=()):
    first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
    connect_lines, others = _split(said)
    first = "; ".join([first, *dict.fromkeys(connect_lines)])
    return ConnectionFailed(f"cannot connect to the UR at {host} ({first}): check the address, the network "
                            "(ping it), that the robot is on, in Remote Control and not protective-stopped"
                            + _driver_said(others))


_ABANDONED = []


def disconnect(control, receive, *, silent=False):
    """Disconnect both interfaces; after the robot went silent (``silent``),
    keep them instead: ur_rtde 1.6.5's control interface then reconnects
    from its own receive thread, starting another such thread at each
    reconnect, and its disconnect() (or destructor) can crash the process;
    the receive interface's disconnect waits for a robot that may not
    answer. Such a process should end with os._exit (``dynmod run`` does)."""
    if silent:
        _ABANDONED.append((control, receive))
        return
    for interface in (control, receive):
        if interface is not None:
            try:
                interface.disconnect()
            except Exception:                      # noqa: BLE001
                pass


# The waiter a command becomes after the robot went silent (outlive_the_driver): the child's exit status
_WAIT_FOR = ("import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); "
             "_, status = os.waitpid(int(sys.argv[1]), 0); code = os.waitstatus_to_exitcode(status); "
             "sys.exit(code if code >= 0 else 128 - code)")


def outlive_the_driver():
    """For a command whose robot went silent (its interfaces abandoned, see
    :func:`disconnect`): ur_rtde 1.6.5's threads keep reconnecting, and once
    the robot answers again they can crash the process (SIGSEGV) at any
    moment, the outputs half written. Fork: the child (the calling thread
    alone, none of the wheel's threads) returns and carries on, and ends
    with ``os._exit``; this process becomes (exec, which ends the wheel's
    threads at once) a waiter that exits with the child's status, so the
    command's exit code is the child's. Only for a command's own process
    (``dynmod run``), never in a library caller's; where there is no fork
    (not POSIX) it returns and nothing changes."""
    if not hasattr(os, "fork"):
        return
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:
        return
    try:
        os.execv(sys.executable, [sys.executable, "-I", "-S", "-c", _WAIT_FOR, str(pid)])
    except OSError:
        _, status = os.waitpid(pid, 0)
        code = os.waitstatus_to_exitcode(status)
        os._exit(code if code >= 0 else 128 - code)
