"""The parallel engine of every command (dynmod_drake/harness/engine.py)."""
import pytest

from dynmod_drake.harness import engine
from dynmod_drake.harness.engine import Task


def _tasks():
    # builtins, so that worker processes can unpickle them: int("x") raises
    return [Task("small", int, ("3",), cost=1.0), Task("bad", int, ("x",), cost=2.0),
            Task("large", int, ("7",), cost=5.0)]


def _http_hosts(dask_scheduler=None, dask_worker=None):
    server = dask_scheduler or dask_worker
    return {sock.getsockname()[0] for sock in server.http_server._sockets.values()}


def _check(done):
    assert [d.task.key for d in done] == ["small", "bad", "large"]        # in the order given
    assert [d.value for d in done] == [3, None, 7]
    assert done[0].error == done[2].error == ""
    assert done[1].error.startswith("ValueError: invalid literal for int()")
    assert all(d.wall_seconds >= 0 for d in done)


def test_in_process_a_task_that_raises_is_a_failed_result_and_the_largest_runs_first(capsys):
    seen = []
    with engine.start(1) as e:
        assert e.client is None and e.workers == 1
        done = e.run(_tasks(), handle=lambda d: seen.append(d.task.key))
    _check(done)
    assert seen == ["large", "bad", "small"]
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("large") and "7" in out[0] and out[0].endswith(" s)")
    assert out[1].startswith("bad") and "failed: ValueError" in out[1]
    assert out[-1].startswith("3 runs in") and "1 failed" in out[-1]


def test_an_error_names_its_type_with_its_module_when_the_name_alone_says_nothing():
    import struct
    try:
        struct.pack("B", 256)
    except struct.error as e:
        line = engine.error_message(e)
    assert line.startswith("struct.error: ") and "test_engine.py:" in line
    try:
        int("x")
    except ValueError as e:
        assert engine.error_message(e).startswith("ValueError: invalid literal")


@pytest.mark.slow
def test_on_a_local_cluster_the_same():
    with engine.start(2) as e:
        assert e.workers == 2
        addr = e.client.scheduler.address
        assert addr.startswith("tcp://127.0.0.1:")
        assert all(w.startswith("tcp://127.0.0.1:") for w in e.client.nthreads())
        assert set(e.client.nthreads().values()) == {1}
        # the HTTP servers (no dashboard) listen on loopback too
        assert e.client.run_on_scheduler(_http_hosts) == {"127.0.0.1"}
        assert set(map(frozenset, e.client.run(_http_hosts).values())) == {frozenset({"127.0.0.1"})}
        _check(e.run(_tasks(), lines=False))


def _sleep(seconds):
    import time
    time.sleep(seconds)
    return seconds


@pytest.mark.slow
def test_a_stop_asked_for_while_dask_workers_run_ends_the_command_before_their_task_ends():
    """A Ctrl-C whose exception was dropped (recorded by dynmod's handler) while
    the main thread waits for the workers: acted on at once, not after the task,
    and the busy workers are ended with it (Dask's close alone waits seconds
    for each)."""
    import threading
    import time
    import logging

    import distributed  # noqa: F401  (its import sets its logger's level: the level to be kept is that one)
    from dynmod_drake.harness import stopping
    dask_level = logging.getLogger("distributed").level
    with pytest.raises(KeyboardInterrupt):
        with engine.start(2, in_process=False) as e:
            e.run([Task(f"warm{i}", _sleep, (0.0,)) for i in range(2)], lines=False)
            timer = threading.Timer(0.5, stopping.request, (2,))
            start = time.monotonic()
            timer.start()
            try:
                e.run([Task(f"long{i}", _sleep, (30.0,)) for i in range(2)], lines=False)
            finally:
                timer.cancel()
                stopping.clear()
                stopped = time.monotonic() - start
    closed = time.monotonic() - start
    assert stopped < 5.0 and closed - stopped < 2.0         # 0.04 s here; Dask's close alone, 4 s
    # Dask was kept quiet while it dropped the tasks, and only then
    assert logging.getLogger("distributed").level == dask_level


def test_keys_must_be_unique():
    with pytest.raises(ValueError, match="unique"):
        engine.Engine().run([Task("a", int), Task("a", int)])


def test_default_workers_is_the_cores_of_this_process():
    import os
    assert engine.default_workers() == len(os.sched_getaffinity(0))


def test_the_stiff_flexible_runs_cost_the_most_of_the_default_runs():
    """The cost estimate (simulated seconds over the integrator step, plus the
    ticks) puts first what takes longest: of what ``dynmod reproduce`` runs by
    default, the five flexible_stiff runs (RK3 at 0.025 ms); a run 22.5 times
    as long costs 22.5 times as much."""
    from dynmod_drake.harness.scenarios import default_runs, experiment_files, load_scenario, variants
    costs = {}
    for path in experiment_files().values():
        scn = load_scenario(path)
        costs.update({r: engine.scenario_cost(variants(scn)[r]) for r in default_runs(scn)})
    top = sorted(costs, key=costs.get, reverse=True)[:5]
    assert set(top) == {f"flexible_stiff{s}" for s in ("", "_kinematic", "_paper_gains", "_fast", "_robust")}
    ur10 = variants(load_scenario(experiment_files()["ur10_tracking"]))
    long, short = ur10["ur10_tracking_kinematic_long_periodic"], ur10["ur10_tracking_kinematic"]
    assert long.duration == 22.5 * short.duration
    assert engine.scenario_cost(long) == pytest.approx(22.5 * engine.scenario_cost(short), rel=0.02)


CALLS = []


def _counted(x):
    CALLS.append(x)
    if x == "stop":
        raise KeyboardInterrupt
    return {"x": x, "twice": 2 * x}


def test_the_store_keeps_each_finished_task_and_a_resumed_run_takes_only_those_of_the_same_task(tmp_path):
    tasks = [Task("a", _counted, (1,), cost=3.0), Task("b", _counted, (2,), cost=2.0)]
    CALLS.clear()
    done = engine.run_stored(tasks, tmp_path, workers=1, lines=False, progress=False)
    assert [d.value for d in done] == [{"x": 1, "twice": 2}, {"x": 2, "twice": 4}] and CALLS == [1, 2]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.json"]
    # resumed: a is taken from the store; b's arguments changed (another digest), so it runs again
    tasks[1] = Task("b", _counted, (5,), cost=2.0)
    CALLS.clear()
    again = engine.run_stored(tasks, tmp_path, resume=True, workers=1, lines=False, progress=False)
    assert CALLS == [5] and [d.value["x"] for d in again] == [1, 5]
    # a stored task made by another version of the code is not taken either
    import json
    stored = json.loads((tmp_path / "a.json").read_text())
    (tmp_path / "a.json").write_text(json.dumps({**stored, "code": "0.1.0+000000000000"}))
    CALLS.clear()
    engine.run_stored(tasks, tmp_path, resume=True, workers=1, lines=False, progress=False)
    assert CALLS == [1]
    # without resume everything runs
    CALLS.clear()
    engine.run_stored(tasks, tmp_path, workers=1, lines=False, progress=False)
    assert CALLS == [1, 5]


def test_ctrl_c_in_a_stored_run_raises_interrupted_with_the_finished_tasks(tmp_path):
    tasks = [Task("first", _counted, (1,), cost=3.0), Task("stop", _counted, ("stop",), cost=2.0),
             Task("never", _counted, (3,), cost=1.0)]
    CALLS.clear()
    with pytest.raises(engine.Interrupted) as stop:
        engine.run_stored(tasks, tmp_path, workers=1, lines=False, progress=False)
    assert stop.value.total == 3 and [d.task.key for d in stop.value.done] == ["first"]
    assert stop.value.done[0].value == {"x": 1, "twice": 2} and CALLS == [1, "stop"]


def _stop_asked(how):
    from dynmod_drake.harness import stopping
    stopping.request(2)                 # as dynmod's handler records a Ctrl-C (SIGINT)
    if how == "raised as another exception":
        raise RuntimeError("a library turned the KeyboardInterrupt into its own error")
    return "finished"                   # the KeyboardInterrupt itself was dropped


@pytest.mark.parametrize("how", ["raised as another exception", "dropped"])
def test_a_stop_asked_for_during_a_task_ends_the_command_after_it(tmp_path, how):
    from dynmod_drake.harness import stopping
    tasks = [Task("first", _stop_asked, (how,), cost=3.0), Task("never", _counted, (3,), cost=1.0)]
    CALLS.clear()
    try:
        with pytest.raises(engine.Interrupted) as stop:
            engine.run_stored(tasks, tmp_path, workers=1, lines=False, progress=False)
    finally:
        stopping.clear()
    assert CALLS == []                  # the next task did not start
    finished = [d.task.key for d in stop.value.done]
    # a task that finished is kept; one that a Ctrl-C made fail is not a failed result
    assert finished == (["first"] if how == "dropped" else [])
    assert sorted(p.name for p in tmp_path.iterdir()) == (["first.json"] if how == "dropped" else [])


def test_without_resume_nothing_of_an_earlier_command_is_mixed_in(tmp_path):
    tasks = [Task("first", _counted, (1,), cost=3.0), Task("stop", _counted, ("stop",), cost=2.0),
             Task("old", _counted, (3,), cost=1.0)]
    store = engine.TaskStore(tmp_path)
    for t in tasks:                       # an earlier command finished all three, same digests
        store(engine.Done(t, {"x": "earlier"}))
    CALLS.clear()
    with pytest.raises(engine.Interrupted) as stop:
        engine.run_stored(tasks, tmp_path, workers=1, lines=False, progress=False)
    assert [d.task.key for d in stop.value.done] == ["first"] and stop.value.done[0].value["x"] == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["first.json"]


def test_the_digest_covers_the_config_and_refuses_arguments_it_cannot_hash_exactly():
    import numpy as np
    a = Task("a", _counted, (1,), config="scenario hash 1")
    assert engine.TaskStore.digest(a) != engine.TaskStore.digest(Task("a", _counted, (1,), config="2"))
    assert engine.TaskStore.digest(a) == engine.TaskStore.digest(Task("a", _counted, (1,), config="scenario hash 1"))
    x, y = np.zeros(3), np.zeros(3)
    y[1] = 1e-12                           # a repr of 8 digits would not tell them apart
    assert (engine.TaskStore.digest(Task("a", _counted, (x,)))
            != engine.TaskStore.digest(Task("a", _counted, (y,))))
    with pytest.raises(TypeError, match="JSON data"):
        engine.TaskStore.digest(Task("a", _counted, (object(),)))
