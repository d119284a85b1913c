"""The one parallel engine of every command (``dynmod reproduce``,
``robustness``, ``faults``, ``map``) and of :func:`dynmod_drake.harness.runner.run_many`.

A :class:`Task` is a module-level function with picklable arguments, a key
(its name in the output) and a relative cost. :func:`start` gives an
:class:`Engine`: a Dask ``Client`` on a running scheduler (``scheduler``
address), or on a ``LocalCluster`` of ``workers`` single-threaded worker
processes (default: one per core, :func:`default_workers`; it listens on
127.0.0.1 only, no dashboard), or, for one worker, this process (no cluster).
The workers must see the same file system as the command (scenario files and
output folders are passed as paths).

:meth:`Engine.run` starts the most expensive tasks first (so that the wall
time is not a long task started last), hands each result to ``handle`` as it
completes, prints one line per task (its key; the status and numbers its
``line`` makes of its value, or the error; its wall time) and at the end the
number of tasks, how many failed and the wall time, with a progress bar (the
share of the cost done, and an ETA) on stderr when stderr is a terminal. A
task that raises (or whose worker is lost) is a :class:`Done` with ``error``
set to its message, never an exception of the command.
"""
import contextlib
import hashlib
import json
import logging
import math
import os
import socket
import signal
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from ..version import code_version
from . import stopping
from .files import write_json
from ..validation import type_name


#: where a local cluster listens: loopback only, a free port
LOOPBACK_ANY_PORT = "127.0.0.1:0"
#: seconds to wait for a running scheduler (``--scheduler``) to answer
SCHEDULER_TIMEOUT = 10.0
#: seconds between two looks at the tasks on Dask workers (and at a stop asked for)
POLL_SECONDS = 0.05


def default_workers():
    """The number of cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:          # not on Linux
        return os.cpu_count() or 1


def run_cost(duration, step, period):
    """Relative cost of a simulation: its integrator steps and its outer ticks
    (an outer tick costs about seven integrator steps); 0 for an invalid
    step or period (the run will fail and say why)."""
    return duration * (1.0 / step + 7.0 / period) if step > 0 and period > 0 else 0.0


def scenario_cost(scn):
    """:func:`run_cost` of a Scenario (the step is the integrator's or the
    vendor's, whichever is shorter)."""
    return run_cost(scn.duration, min(scn.simulator.max_step_size, scn.robot.vendor.period),
                    scn.schedule.period)


@dataclass
class Task:
    key: str                 # unique within a run of the engine; shown in the output
    fn: Callable             # module-level (picklable) function
    args: tuple = ()
    cost: float = 1.0        # relative; the most expensive tasks start first
    line: Callable = str     # value -> the status and numbers printed for it
    config: str = ""         # what the arguments do not say (e.g. a hash of the resolved scenario); in the digest
    failed: Callable = None  # value -> True for a value that records a failure (a map's failed cell)


@dataclass
class Done:
    task: Task
    value: Any = None
    error: str = ""          # "" if the task returned, else what it raised (or why it was lost)
    wall_seconds: float = float("nan")


def error_message(exc):
    """``Type: message (file:line)`` of an exception, where it was raised
    (the type as :func:`~dynmod_drake.validation.type_name` names it)."""
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" ({Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
    return f"{type_name(exc)}: {exc}{where}"


def call(fn, args):
    """Run on a worker: ``(value, error message or "", wall seconds)``."""
    start = time.perf_counter()
    try:
        return fn(*args), "", time.perf_counter() - start
    except Exception as e:      # a failed task is a result,
        stopping.raise_if_requested()   # unless a Ctrl-C made it fail (stopping.py): then the command stops
        return None, error_message(e), time.perf_counter() - start


class Engine:
    """Runs tasks on a Dask ``client``, or in this process if it is None."""

    def __init__(self, client=None):
        self.client = client

    @property
    def workers(self):
        return len(self.client.nthreads()) if self.client is not None else 1

    def run(self, tasks, *, handle=None, lines=True, progress=True, desc="runs", unit="run"):
        """Run ``tasks``; returns their :class:`Done` in the order of ``tasks``.
        ``handle(done)`` is called as each completes. With ``lines``, a line
        is printed for each: its key, ``task.line(value)`` (the status and
        numbers) or "failed: message" (the task raised or was lost), its wall
        time; and one at the end."""
        tasks = list(tasks)
        if len({t.key for t in tasks}) != len(tasks):
            raise ValueError("the keys of the tasks must be unique")
        order = sorted(tasks, key=lambda t: -t.cost)
        from tqdm import tqdm
        bar = tqdm(total=sum(t.cost for t in tasks), desc=desc, file=sys.stderr, dynamic_ncols=True,
                   disable=not (progress and tasks and sys.stderr.isatty()),
                   bar_format="{desc}: {percentage:3.0f}%|{bar}| [{elapsed}<{remaining}{postfix}]")
        width = max((len(t.key) for t in tasks), default=0)
        done, failed, start = {}, 0, time.perf_counter()

        def finish(d):
            nonlocal failed
            done[d.task.key] = d
            failed += bool(d.error) or bool(d.task.failed and d.task.failed(d.value))
            if handle is not None:
                handle(d)
            if lines:
                text = f"failed: {d.error}" if d.error else d.task.line(d.value)
                wall = "" if math.isnan(d.wall_seconds) else f"  ({d.wall_seconds:.1f} s)"
                head, sep, rest = text.partition("\n")       # further lines (warnings) after the time
                bar.write(f"{d.task.key:{width}s}  {head}{wall}{sep}{rest}", file=sys.stdout)
            bar.set_postfix_str(f"{len(done)}/{len(tasks)} {unit}s, {failed} failed", refresh=False)
            bar.update(d.task.cost)
            stopping.raise_if_requested()       # a Ctrl-C whose exception was dropped (stopping.py)

        try:
            if self.client is None:
                for t in order:
                    finish(Done(t, *call(t.fn, t.args)))
            else:
                self._run_dask(order, finish)
        finally:
            bar.close()
        if lines:
            print(f"{len(tasks)} {unit}{'s' if len(tasks) != 1 else ''} in {time.perf_counter() - start:.1f} s on {self.workers} "
                  f"worker{'s' if self.workers > 1 else ''}, {failed} failed")
        return [done[t.key] for t in tasks]

    def _run_dask(self, order, finish):
        from dask.distributed import as_completed
        # Dask starts the task of highest priority first: the priority is the cost
        futures = [self.client.submit(call, t.fn, t.args, pure=False, priority=t.cost) for t in order]
        task_of = {f.key: t for f, t in zip(futures, order)}
        try:
            pending = as_completed(futures)
            while not pending.is_empty():
                ready = pending.next_batch(block=False)
                if not ready:
                    # a Ctrl-C whose exception was dropped (stopping.py) stops the command now, not
                    # when the next task ends
                    stopping.raise_if_requested()
                    time.sleep(POLL_SECONDS)
                for fut in ready:
                    try:
                        d = Done(task_of[fut.key], *fut.result())
                    except Exception as e:          # the task, not its function, failed: worker lost, ...
                        d = Done(task_of[fut.key], error=f"lost: {error_message(e)}")
                    fut.release()
                    finish(d)
        finally:
            self.client.cancel(futures)


def _refused(address):
    """Whether a tcp:// address refuses a connection at once (nothing listens
    there: Dask's client would retry until its timeout)."""
    from urllib.parse import urlsplit
    try:
        url = urlsplit(address if "://" in address else f"tcp://{address}")
        host, port = url.hostname, url.port
    except ValueError:
        return False
    if url.scheme != "tcp" or not host or not port:
        return False
    try:
        with socket.create_connection((host, port), timeout=SCHEDULER_TIMEOUT):
            return False
    except ConnectionRefusedError:
        return True
    except OSError:                       # (no answer, no route: Dask's own timeout says so)
        return False


@contextlib.contextmanager
def start(workers=None, scheduler=None, *, in_process=None):
    """An :class:`Engine`: on the Dask scheduler at ``scheduler`` if given;
    else in this process for one worker (``in_process=False``: a cluster of
    one); else on a LocalCluster of ``workers`` (default: one per core)
    single-threaded worker processes on 127.0.0.1, without a dashboard."""
    from dask.distributed import Client, LocalCluster
    if scheduler:
        if _refused(scheduler):
            from ..validation import InputError
            raise InputError(f"--scheduler {scheduler}: no Dask scheduler answers there (nothing listens on that "
                             "port: the connection is refused); start one (README) or leave --scheduler out")
        try:
            client = Client(scheduler, timeout=SCHEDULER_TIMEOUT)
        except (OSError, TimeoutError, ValueError, TypeError) as e:
            from ..validation import InputError
            raise InputError(f"--scheduler {scheduler}: no Dask scheduler answers there within "
                             f"{SCHEDULER_TIMEOUT:g} s ({' '.join(str(e).split())[:160]}); start one (README) "
                             "or leave --scheduler out") from None
        with client:
            yield Engine(client)
        return
    n = int(workers or default_workers())
    if n <= 1 and in_process is not False:
        yield Engine()
        return
    # one thread per process; keep numerical libraries from oversubscribing the cores
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    # The scheduler always serves HTTP (health, metrics) and would take 127.0.0.1:8787 without an
    # address (":0" would be every interface): a free loopback port, no dashboard on it.
    dask_log = logging.getLogger("distributed")
    level = dask_log.level
    try:
        with contextlib.ExitStack() as opened:
            cluster = None
            try:
                with stopping.deferred():       # a stop while the workers start: once they have started
                    cluster = opened.enter_context(LocalCluster(
                        n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                        scheduler_kwargs={"dashboard": False, "dashboard_address": LOOPBACK_ANY_PORT},
                        silence_logs=40))
                    client = opened.enter_context(Client(cluster))
                yield Engine(client)
            except KeyboardInterrupt:
                # a stop: what Dask says of the tasks it drops ("Couldn't gather keys") is not news
                dask_log.setLevel(logging.CRITICAL + 1)
                if cluster is not None:
                    _kill_workers(cluster)
                raise
    finally:
        dask_log.setLevel(level)


def _kill_workers(cluster):
    """End a LocalCluster's worker processes at once (a stop: what they run is
    dropped). Dask's close would wait seconds for each busy worker: a worker in
    a simulation does not answer until its run ends, and the nanny's timeout
    then kills it; ``dynmod faults`` took 12 s to exit after SIGTERM. Each
    nanny is told first that its worker is not to be restarted (it started a
    new one, which the close then waited for: about 1.3 s)."""
    for nanny in list(cluster.workers.values()):
        pid = getattr(nanny, "pid", None)
        if pid:
            with contextlib.suppress(AttributeError):
                nanny.close_gracefully(reason="dynmod: stopped")
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)


class TaskStore:
    """Each finished task on disk, ``folder/KEY.json`` = its value (JSON),
    error, wall time and a digest of the task (its function, its arguments
    and its ``config``: the studies put the hash of the run's whole resolved
    scenario there, so an edited scenario file is another configuration),
    written as it finishes: a study that is interrupted or fails late keeps
    every finished task, and a rerun may take them instead of running them
    again (:func:`run_stored`). A stored task whose digest differs (another
    configuration under the same key) is not taken, nor one made by another
    version of the code (``code``: ``version.code_version``)."""

    def __init__(self, folder):
        self.folder = Path(folder)

    @staticmethod
    def digest(task):
        text = json.dumps(_canonical([task.fn.__module__, task.fn.__qualname__, task.args, task.config]),
                          sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def _path(self, task):
        return self.folder / f"{task.key}.json"

    def __call__(self, done):
        """Store one Done (the engine's ``handle``)."""
        self.folder.mkdir(parents=True, exist_ok=True)
        # a file is whole or absent, also if the command is killed
        write_json(self._path(done.task), {"digest": self.digest(done.task), "code": code_version(),
                                           "value": done.value, "error": done.error,
                                           "wall_seconds": done.wall_seconds})

    def remove(self, task):
        """Forget ``task``'s stored result, if any."""
        self._path(task).unlink(missing_ok=True)

    def load(self, task):
        """The stored Done of ``task`` (None if absent, unreadable, of another digest or code)."""
        try:
            stored = json.loads(self._path(task).read_text())
        except (OSError, ValueError):
            return None
        if (not isinstance(stored, dict) or stored.get("digest") != self.digest(task)
                or stored.get("code") != code_version() or not {"value", "error", "wall_seconds"} <= set(stored)):
            return None
        return Done(task, stored["value"], stored["error"], stored["wall_seconds"])


def _canonical(value):
    """``value`` as JSON-native data, exactly (numbers as they are, arrays as
    lists, dataclasses as dicts); anything else is a TypeError, never a
    repr that could lose digits or hold a memory address."""
    import dataclasses
    import numpy as np
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return _canonical(value.tolist())
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            raise TypeError(f"a task argument's dict keys must be strings, got {list(value)!r}")
        return {k: _canonical(v) for k, v in value.items()}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {"__dataclass__": type(value).__qualname__, **_canonical(dataclasses.asdict(value))}
    raise TypeError(f"a stored task's arguments must be JSON data, arrays or dataclasses; got {type(value)!r}")


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`run_stored`: ``done`` holds the tasks that had
    finished (from the store), ``total`` the number of tasks."""

    def __init__(self, done, total):
        super().__init__(f"{len(done)} of {total} tasks finished")
        self.done, self.total = done, total


def run_stored(tasks, folder, *, resume=False, **kwargs):
    """:func:`run_tasks` with every finished task stored in a
    :class:`TaskStore` at ``folder``; with ``resume``, the tasks stored there
    with the same digest and no error are taken instead of run (without it,
    their stored files are removed first: nothing of an earlier command is
    mixed in). Returns the Done in the order of ``tasks``; Ctrl-C raises
    :class:`Interrupted` with the ones this command took or finished."""
    tasks = list(tasks)
    store = TaskStore(folder)
    finished = {}
    for t in tasks:
        d = store.load(t) if resume else None
        if d is not None and not d.error:
            finished[t.key] = d
        else:
            store.remove(t)
    todo = [t for t in tasks if t.key not in finished]

    def handle(d):
        store(d)
        finished[d.task.key] = d
    try:
        if todo:
            run_tasks(todo, handle=handle, **kwargs)
    except KeyboardInterrupt:
        raise Interrupted([finished[t.key] for t in tasks if t.key in finished], len(tasks)) from None
    return [finished[t.key] for t in tasks]


def run_tasks(tasks, *, workers=None, scheduler=None, **kwargs):
    """:meth:`Engine.run` on an engine started for these tasks (in this process
    if there is only one and no scheduler)."""
    tasks = list(tasks)
    with start(min(int(workers or default_workers()), max(1, len(tasks))), scheduler) as engine:
        return engine.run(tasks, **kwargs)


def _import_stack():
    """Import the simulation stack (so that timings exclude it)."""
    from . import runner  # noqa: F401
    return os.getpid()


def warm_up(engine):
    """Import the simulation stack on every worker; returns the number of workers."""
    if engine.client is None:
        _import_stack()
        return 1
    return len(engine.client.run(_import_stack))
