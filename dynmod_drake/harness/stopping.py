"""A stop asked for by a signal (Ctrl-C, SIGTERM, SIGHUP), kept until it is acted on.

Python runs a signal's handler in the main thread, between two bytecodes,
wherever that thread is. When it is inside a weakref callback or a
``__del__`` (the garbage collector runs them at any allocation), the
KeyboardInterrupt the handler raises is printed as "Exception ignored" and
dropped, and the command would go on as if Ctrl-C had not been pressed.
So the command line's handler also records the stop here (:func:`request`),
and the places a command passes through often look at it
(:func:`raise_if_requested`): the engine between two tasks, and each run's
:class:`~dynmod_drake.harness.recording.SignalLog` at each sample. Nothing
records a stop unless a handler was installed (``dynmod``'s); a library
user's Python keeps its own Ctrl-C.

Where an exception in its midst would leave something half made (a Dask
cluster whose workers are starting: Dask's own close at exit then fails on a
worker still starting, with a traceback), the stop waits for the end of that
block (:func:`deferred`).
"""
import contextlib
import signal

_requested = [0]      # the signal's number, 0: no stop asked for
_deferred = [0]       # the depth of deferred() blocks


def request(signum):
    """Record that signal ``signum`` asked the command to stop."""
    _requested[0] = int(signum)


def requested():
    """The number of the signal that asked for a stop, 0 if none did."""
    return _requested[0]


def interruption():
    """A stop in words, for a run's record: ``interrupted (Ctrl-C)``, or
    with the signal's name (``interrupted (SIGTERM)``, ``(SIGHUP)``)."""
    signum = _requested[0]
    return ("interrupted (Ctrl-C)" if signum in (0, signal.SIGINT) else
            f"interrupted ({signal.Signals(signum).name})")


def clear():
    """Forget the stop (a new command starts)."""
    _requested[0] = 0


def raise_if_requested():
    """Raise KeyboardInterrupt if a signal asked for a stop."""
    if _requested[0]:
        raise KeyboardInterrupt(f"signal {signal.Signals(_requested[0]).name}")


@contextlib.contextmanager
def deferred():
    """A block in which a stop is recorded but not raised (the command line's
    handler asks :func:`deferring`; a second Ctrl-C is raised at once); at
    its end a recorded stop is raised."""
    _deferred[0] += 1
    try:
        yield
    finally:
        _deferred[0] -= 1
    raise_if_requested()


def deferring():
    """Whether a stop is to wait for the end of a :func:`deferred` block."""
    return _deferred[0] > 0
