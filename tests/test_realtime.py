"""The loops' real-time scheduling (hardware/realtime.py): what the system
reports for the thread afterwards is the oracle."""
import os
import threading

import pytest

from dynmod_drake.hardware.realtime import describe, ordinary, real_time
from dynmod_drake.harness.scenarios import loads_scenario
from dynmod_drake.validation import InputError

pytestmark = pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="no scheduler interface here")


def _in_a_thread(function):
    """function() and the thread's scheduler afterwards, in a thread of its own
    (so that the test process's threads keep theirs)."""
    out = {}

    def body():
        out["got"] = function()
        out["policy"], out["priority"] = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
        ordinary()
        out["after"] = os.sched_getscheduler(0)
    thread = threading.Thread(target=body)
    thread.start()
    thread.join()
    return out


def test_the_thread_is_on_the_fifo_scheduler_at_the_priority_or_the_answer_says_not():
    out = _in_a_thread(lambda: real_time(7))
    if out["got"]:                                   # permitted here (root, or CAP_SYS_NICE)
        assert (out["got"], out["policy"], out["priority"]) == (7, os.SCHED_FIFO, 7)
        assert "priority 7 (SCHED_FIFO)" in describe(out["got"])
    else:                                            # refused: nothing changed
        assert out["policy"] == os.SCHED_OTHER and "ordinary scheduler" in describe(0)
    assert out["after"] == os.SCHED_OTHER            # and back
    assert os.sched_getscheduler(0) == os.SCHED_OTHER     # the test's own thread was not touched


def test_zero_asks_for_nothing():
    out = _in_a_thread(lambda: real_time(0))
    assert out["got"] == 0 and out["policy"] == os.SCHED_OTHER


@pytest.mark.parametrize("value", ["-1", "100", "2.5", "true"])
def test_a_priority_outside_the_fifo_range_is_one_line(value):
    text = "name: f\nq0: [0, 0, 0]\nrobot: {model: models/arm3.sdf}\n"
    with pytest.raises(InputError, match=r"^f.yaml: hardware\.real_time_priority must be"):
        loads_scenario(text + f"hardware: {{real_time_priority: {value}}}\n", source="f.yaml")
