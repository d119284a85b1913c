"""Real-time scheduling of the loops that keep a robot's time (``dynmod run``
on a robot: the loop's thread and ur_rtde's; the simulated controllers: the
loop's thread) on the FIFO scheduler at ``hardware.real_time_priority``
where the system permits it (Linux, with the permission: root or
CAP_SYS_NICE / an rtprio limit), else on the ordinary scheduler as before.

A FIFO thread runs before every ordinary one on its core until it blocks;
the loops block between periods (a sleep or a select), so the rest of the
machine keeps the time they leave, and the kernel's real-time throttling
(by default 5 % of every second left to ordinary threads) bounds a loop that
stops blocking."""
import os


def _threads(every_thread):
    if not every_thread:
        return [0]                        # (0: the calling thread)
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


def real_time(priority, *, every_thread=False):
    """The calling thread (``every_thread``: every thread of this process)
    on SCHED_FIFO at ``priority`` (1-99); the priority got, or 0 (asked for
    0, or refused by the system)."""
    if not priority or not hasattr(os, "sched_setscheduler"):
        return 0
    try:
        for thread in _threads(every_thread):
            os.sched_setscheduler(thread, os.SCHED_FIFO, os.sched_param(int(priority)))
    except OSError:                       # no permission (or no such scheduler): all back to ordinary
        ordinary(every_thread=every_thread)
        return 0
    return int(priority)


def ordinary(*, every_thread=False):
    """The calling thread (``every_thread``: every thread of this process)
    back on the ordinary scheduler."""
    if not hasattr(os, "sched_setscheduler"):
        return
    for thread in _threads(every_thread):
        try:
            os.sched_setscheduler(thread, os.SCHED_OTHER, os.sched_param(0))
        except OSError:                   # (a thread that has ended meanwhile)
            pass


def describe(priority):
    """One line for a log: the priority got (from :func:`real_time`)."""
    return (f"real-time priority {priority} (SCHED_FIFO)" if priority else
            "the ordinary scheduler (real-time priority not asked for, or refused by the system)")
