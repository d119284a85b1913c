import contextlib
import ctypes
import fcntl
import os
import pickle

import numba
import numpy as np
import pytest

import dynmod_drake.control.dynamic as dynamic
import dynmod_drake.control.references as kinematic
from dynmod_drake.validation import DivergedError

from dynmod_drake.models import ARM3_SDF, UR10_URDF, load_plant


@pytest.fixture(scope="session")
def cached_run(tmp_path_factory):
    """``run(scn)`` once per configuration (``config_hash``: the whole
    resolved run and the content of its files) in a test session, whichever
    worker asks first; the others wait for it and read its result (the same
    run: runs are deterministic). Only for the code as it is: never under a
    monkeypatched law (flip_law), whose runs have the same configuration."""
    from dynmod_drake.harness.runner import run
    from dynmod_drake.harness.scenarios import config_hash
    root = tmp_path_factory.getbasetemp()
    folder = (root.parent if os.environ.get("PYTEST_XDIST_WORKER") else root) / "runs"
    folder.mkdir(exist_ok=True)

    def cached(scn):
        path = folder / f"{config_hash(scn)}.pkl"
        with open(path.with_suffix(".lock"), "a") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if path.exists():
                return pickle.loads(path.read_bytes())
            result = run(scn)
            partial = path.with_suffix(".partial")
            partial.write_bytes(pickle.dumps(result))
            partial.replace(path)                    # whole, or not there
            return result
    return cached


@pytest.fixture(scope="session")
def arm3():
    return load_plant(ARM3_SDF)


@pytest.fixture(scope="session")
def ur10():
    return load_plant(UR10_URDF)


def example_robot_data():
    """The folder of the installed example-robot-data package (a test
    dependency: arms this project did not write; its files are read where
    pip put them, never copied)."""
    import importlib.metadata
    from pathlib import Path
    return Path(importlib.metadata.distribution("example-robot-data").locate_file(
        "cmeel.prefix/share/example-robot-data"))


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


def flip_law(monkeypatch, law):
    """Introduce a sign error in one adaptation law ("w_hat", "a_d_hat",
    "w_I_hat" of the dynamic loop, or "a_k_hat" of the kinematic loop)."""
    if law == "a_k_hat":
        original_rate = kinematic.AdaptiveJacobian._rate
        monkeypatch.setattr(kinematic.AdaptiveJacobian, "_rate", lambda self, c: -original_rate(self, c))
        return
    # The compiled tick binds the laws when it is compiled, and each caller its callees: the
    # chain is compiled again with the laws' rates multiplied by signs it reads at every call
    # (_SIGNS, through a ctypes callback), once in a process for the three laws: the first test
    # that flips a law compiles it, under this patch, and the next ones flip another sign.
    if not _FLIPPED:
        original = dynamic.adaptation_rates

        @numba.njit
        def flipped(Y, tau_hat, s, q_c_minus_q_r, Lambda, Gamma_d, Lambda_I, sigma=None, Lambda_P=None,
                    composite=None):
            r = original(Y, tau_hat, s, q_c_minus_q_r, Lambda, Gamma_d, Lambda_I, sigma, Lambda_P, composite)
            return _sign(0) * r[0], _sign(1) * r[1], _sign(2) * r[2], r[3]

        # (each with the options of the original, inline="always" too; not cached)
        _FLIPPED.update({"adaptation_rates": flipped, **{
            name: numba.jit(**getattr(dynamic, name).targetoptions)(getattr(dynamic, name).py_func)
            for name in ("_rates", "_step", "_update", "_diagnostic_step")}})
    monkeypatch.setitem(_SIGNS, ("w_hat", "a_d_hat", "w_I_hat").index(law), -1.0)   # (back to 1 after the test)
    for name, function in _FLIPPED.items():
        monkeypatch.setattr(dynamic, name, function)
    # the flipped chain is compiled in this process alone, never cached: not under the lock that
    # lets one process at a time compile what the others then load (kernel_cache.compiling)
    monkeypatch.setattr(dynamic.kernel_cache, "compiling", contextlib.nullcontext)


_FLIPPED = {}               # name -> the compiled chain with the laws' signs of _SIGNS
_SIGNS = {0: 1.0, 1: 1.0, 2: 1.0}    # the sign of the rate of w_hat, a_d_hat, w_I_hat in the flipped chain


@ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_int)
def _sign(i):
    return _SIGNS[i]


def simulate(scn, duration):
    """Build and simulate a scenario for ``duration`` seconds without the
    divergence limit; a run that blows up stops at DivergedError. Returns
    (built, logs)."""
    from dynmod_drake.harness import runner
    scn.divergence_limit = 1e6
    built = runner.build(scn)
    sim = runner.make_simulator(scn, built)
    try:
        runner.simulate(sim, built, duration)
    except DivergedError:
        pass
    return built, runner.collect_logs(built, sim)


def rise(V):
    """Largest increase of V above its running minimum (inf if V blew up)."""
    return float(np.max(np.nan_to_num(V - np.minimum.accumulate(V), nan=np.inf)))


def started_context(system, q0, v0=None):
    """A context of a sampled block whose initialization event has run with
    the measured state [q0; v0] on its ``state`` input (v0 default 0), as
    Simulator.Initialize does."""
    import numpy as np
    q0 = np.asarray(q0, float)
    context = system.CreateDefaultContext()
    system.GetInputPort("state").FixValue(context, np.concatenate([q0, np.zeros_like(q0) if v0 is None else v0]))
    system.ExecuteInitializationEvents(context)
    return context


@pytest.fixture(scope="module")
def loopback_ur_ports():
    """The UR's ports on 127.0.0.1 (RTDE 30004, dashboard 29999, script 30003)
    are fixed (the ur_rtde client has them built in), and the test files run
    in parallel processes: the tests that use them take turns, holding a lock
    on a file of the system's temporary directory for their whole module."""
    import fcntl
    import os
    import tempfile
    with open(os.path.join(tempfile.gettempdir(), "dynmod-ur-ports-127.0.0.1.lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


# The files whose simulations take longest (measured with --durations), first: with
# --no-loadscope-reorder pytest-xdist hands the files to its workers in the collection's order,
# so the long ones start at once and the short ones fill in; the workers end together. Only the
# order changes: every test still runs, alone in its process as before.
LONGEST_FIRST = ("test_ur10_tracking.py", "test_taskspace.py", "test_arms.py", "test_reliability.py",
                 "test_maps.py", "test_joint_direct.py", "test_joint_family.py", "test_cli.py", "test_install.py",
                 "test_ursim.py", "test_flexible_experiments.py", "test_hardware.py", "test_outputs.py")


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))      # (stable: the rest in order)


# Real-time tests (the UR client against a simulated controller, the rehearsal robot) keep both
# cores; every other test runs on its worker's own core, so that the two workers do not take
# each other's core, and a command that sizes its engine to the cores it may run on
# (engine.default_workers) runs in its process instead of starting a cluster on a core it
# shares. Tests that want a cluster ask for one.
REAL_TIME = ("test_ursim.py", "test_hardware.py", "test_ursim_protocol.py")


@pytest.fixture(autouse=True)
def _one_core_per_worker(request):
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    if not worker.startswith("gw") or request.path.name in REAL_TIME or not hasattr(os, "sched_setaffinity"):
        yield
        return
    cores = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cores[int(worker[2:]) % len(cores)]})
    try:
        yield
    finally:
        os.sched_setaffinity(0, cores)
