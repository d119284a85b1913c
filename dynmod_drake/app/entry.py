"""The ``dynmod`` console script: :func:`dynmod_drake.app.cli.main`, with the
stop signals caught from its first instant. Importing the command line
(pydrake, numba, Dask) takes a second or more; Ctrl-C, SIGTERM or SIGHUP
then ends the command as it does later, in one line with exit code 128 + the
signal's number. A signal during the import is acted on when the import is
done (interrupted in its midst, pydrake's initialization logs a critical
line with a trace of its own, and a module whose initialization is cut short
is an ImportError); a second one acts at once. Once the command is done, a
stop while the process exits (Python's logging shuts down, Dask's threads
end) is ignored. This module imports nothing else until the signals are
caught."""
import signal
import sys

#: the signals that stop a command (the command line's STOP_SIGNALS, not imported yet)
_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def main(argv=None):
    stopped, state = [], ["importing"]

    def stop(signum, _frame):
        if state[0] == "done":                       # the command has returned: nothing to stop
            return
        stopped.append(signum)
        if state[0] != "importing" or len(stopped) > 1:
            raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")

    # a signal this process was started ignoring stays ignored (nohup; SIGINT in a background job);
    # one a handler outside Python set (getsignal: None) is left to it
    previous = {s: signal.signal(s, stop) for s in _STOP_SIGNALS
                if signal.getsignal(s) not in (signal.SIG_IGN, None)}
    try:
        from .cli import main as command
        state[0] = "running"
        if not stopped:
            code = command(argv)          # (it catches the signals itself, and puts these handlers back)
            state[0] = "done"
            if argv is None:
                # the process's own command: it exits now. Python puts its own handlers back to the
                # default while it finalizes (a Ctrl-C then ended the process by SIGINT, silently),
                # so the stops are ignored from here on (SIGKILL still ends a hung exit)
                previous = {s: signal.SIG_IGN for s in previous}
            return code
    except BaseException as e:
        if not (stopped or isinstance(e, KeyboardInterrupt)):
            raise
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    print("dynmod: interrupted", file=sys.stderr)
    return 128 + (stopped[0] if stopped else signal.SIGINT)
