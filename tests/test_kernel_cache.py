"""numba's cache of the compiled kernels follows the sources of the whole
control package: an edit of one file (laws.py) clears the cached kernels of
the others (dynamic.py calls into it), which numba alone would keep."""
from pathlib import Path

import pytest

from dynmod_drake.control import kernel_cache, laws


def _files(folder, names):
    for name in names:
        (folder / name).write_text("x")


def test_a_stamp_of_other_sources_clears_the_package_kernels_and_only_them(tmp_path):
    ours = ["dynamic._update-279.py311.1.nbc", "dynamic._update-279.py311.nbi", "laws._matvec-37.py311.nbi",
            "regressors.regressor_kernel-342.py311.1.nbc", "trajectories._stacked_value-132.py311.nbi"]
    others = ["mymodule.f-3.py311.nbi", "dynamic.cpython-311.pyc", "notes.txt"]
    _files(tmp_path, ours + others)
    assert kernel_cache.clear_if_stale(tmp_path, "a" * 64) == len(ours)           # no stamp yet: stale
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(others + [kernel_cache.STAMP])
    assert (tmp_path / kernel_cache.STAMP).read_text().strip() == "a" * 64
    _files(tmp_path, ours)
    assert kernel_cache.clear_if_stale(tmp_path, "a" * 64) is None                  # current: kept
    assert all((tmp_path / name).exists() for name in ours)
    assert kernel_cache.clear_if_stale(tmp_path, "b" * 64) == len(ours)             # other sources: cleared
    assert not any((tmp_path / name).exists() for name in ours)


def test_the_digest_covers_every_file_of_the_folder(tmp_path):
    for name in ("dynamic.py", "laws.py"):
        (tmp_path / name).write_text(f"# {name}\n")
    before = kernel_cache.sources_digest(tmp_path)
    (tmp_path / "laws.py").write_text("# laws.py, edited\n")
    edited = kernel_cache.sources_digest(tmp_path)
    (tmp_path / "new.py").write_text("")
    assert len({before, edited, kernel_cache.sources_digest(tmp_path)}) == 3


def test_the_cache_folder_of_the_kernels_holds_the_stamp_of_these_sources():
    """Importing the compiled modules checked their cache folder: its stamp
    is the digest of the control package as it is now."""
    folder = Path(laws._matvec._cache.cache_path)
    assert (folder / kernel_cache.STAMP).read_text().strip() == kernel_cache.sources_digest()


_TAKE_LOCK = """
import pathlib, sys, time
from dynmod_drake.control import kernel_cache
pathlib.Path(sys.argv[1], "ready").touch()
start = time.monotonic()
with kernel_cache.compiling(sys.argv[1]):
    print(time.monotonic() - start)
"""


def test_a_second_process_waits_for_the_compile_lock(tmp_path):
    """While one process compiles (holds the lock of the cache folder),
    another one that wants to compile waits for it; nested blocks in one
    process take the lock once (no deadlock)."""
    import subprocess
    import sys
    import time
    with kernel_cache.compiling(tmp_path):
        with kernel_cache.compiling(tmp_path):      # nested: already held
            waiter = subprocess.Popen([sys.executable, "-c", _TAKE_LOCK, str(tmp_path)], stdout=subprocess.PIPE,
                                      text=True)
            deadline = time.monotonic() + 60
            while not (tmp_path / "ready").exists() and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(1.0)
            assert waiter.poll() is None             # still waiting
    out, _ = waiter.communicate(timeout=60)
    assert waiter.returncode == 0
    assert float(out) >= 0.9
    assert (tmp_path / kernel_cache.LOCK).exists()
    # free again: taken at once
    waiter = subprocess.run([sys.executable, "-c", _TAKE_LOCK, str(tmp_path)], capture_output=True, text=True,
                            timeout=60, check=True)
    assert float(waiter.stdout) < 1.0


def test_without_a_cache_folder_the_block_runs_unlocked(tmp_path):
    missing = tmp_path / "not_there"
    ran = []
    with kernel_cache.compiling(missing):
        ran.append(True)
    assert ran and not missing.exists()


_TRY_LOCK = """
import fcntl, sys
with open(sys.argv[1], "a") as handle:
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        print("held")
    else:
        print("free")
"""


def _lock_state(lock):
    """"held" or "free": the lock file ``lock`` as another process finds it."""
    import subprocess
    import sys
    return subprocess.run([sys.executable, "-c", _TRY_LOCK, str(lock)], capture_output=True, text=True,
                          timeout=60, check=True).stdout.strip()


def test_building_a_dynamic_loop_compiles_under_the_lock_of_the_package_cache(arm3, monkeypatch):
    """The lock is that of the cache folder the package's kernels use, and
    a DynamicLoop takes it for its warm-up (its first tick compiled or
    loaded): seen from another process, the lock file is held then."""
    from dynmod_drake.control.dynamic import DynamicLoop
    from dynmod_drake.control.regressors import DynamicRegressor
    lock = Path(laws._matvec._cache.cache_path) / kernel_cache.LOCK
    seen = []
    original = DynamicLoop._tick

    def tick(self, *args):
        seen.append(_lock_state(lock))
        return original(self, *args)

    monkeypatch.setattr(DynamicLoop, "_tick", tick)
    DynamicLoop(regressor=DynamicRegressor(arm3), period=0.02, Lambda=0.5, Gamma_d=0.5, Lambda_I=100.0)
    assert seen[:1] == ["held"]
    assert _lock_state(lock) == "free"


_COLD_BUILD = """
import json
from dynmod_drake.control import laws, regressors
from dynmod_drake.control.dynamic import DynamicLoop
from dynmod_drake.control.regressors import DynamicRegressor
from dynmod_drake.models import ARM3_SDF, load_plant
laws.compile_tick_laws = lambda: None       # the laws compiled as the tick asks for them
DynamicLoop(regressor=DynamicRegressor(load_plant(ARM3_SDF)), period=0.02, Lambda=0.5, Gamma_d=0.5, Lambda_I=100.0)
stats = regressors.regressor_kernel.stats
print(json.dumps(dict(
    asked={name: sorted(map(str, getattr(laws, name).signatures)) for name in laws.TICK_SIGNATURES},
    declared={name: sorted(str(tuple(s)) for s in sigs) for name, sigs in laws.TICK_SIGNATURES.items()},
    kernel_hits=sum(stats.cache_hits.values()), kernel_misses=sum(stats.cache_misses.values()))))
"""


@pytest.mark.slow
def test_a_cold_cache_compiles_the_regressor_kernel_in_a_helper_and_the_laws_the_tick_asks_for(tmp_path):
    """With an empty cache, a helper process compiles the regressor kernel
    (this process loads it: a cache hit, no miss), and the laws that
    compile_tick_laws compiles beforehand are exactly those the tick asks for."""
    import json
    import os
    import subprocess
    import sys
    out = subprocess.run([sys.executable, "-c", _COLD_BUILD], capture_output=True, text=True, timeout=600,
                         env=dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path)))
    assert out.returncode == 0, out.stderr
    seen = json.loads(out.stdout.splitlines()[-1])
    assert seen["asked"] == seen["declared"]
    assert (seen["kernel_hits"], seen["kernel_misses"]) == (1, 0)


_AHEAD_REST = """
import pathlib, sys, time
from dynmod_drake.control import kernel_cache
kernel_cache._folder[:] = [pathlib.Path({folder!r})]
kernel_cache.inherited()
with kernel_cache.compiling():          # held already: taken once, no deadlock
    kernel_cache.wait_for_kernel()
    pathlib.Path({folder!r}, "rest").write_text(repr(time.time()))
"""


def test_compile_ahead_hands_each_lock_to_its_helper_and_the_rest_waits_for_the_kernel(tmp_path, monkeypatch):
    """The two helpers of compile_ahead hold their locks from the start (the
    command's own first build, and any other process, waits for them); the
    one that compiles the rest waits until the kernel's has ended; a second
    compile_ahead meanwhile starts nothing; end() stops a helper, freeing
    its lock."""
    import time
    monkeypatch.setattr(kernel_cache, "_folder", [tmp_path])
    kernel = f"import pathlib, time; time.sleep(2.0); pathlib.Path({str(tmp_path)!r}, 'kernel').write_text(repr(time.time()))"
    helpers = kernel_cache.compile_ahead(kernel, _AHEAD_REST.format(folder=str(tmp_path)))
    try:
        assert len(helpers) == 2
        assert _lock_state(tmp_path / kernel_cache.KERNEL_LOCK) == "held"
        assert _lock_state(tmp_path / kernel_cache.LOCK) == "held"
        assert kernel_cache.compile_ahead(kernel, "pass") == []          # busy: left to them
        for helper in helpers:
            assert helper.wait(120) == 0
    finally:
        for helper in helpers:
            kernel_cache.end(helper)
    assert float((tmp_path / "rest").read_text()) >= float((tmp_path / "kernel").read_text())
    assert _lock_state(tmp_path / kernel_cache.KERNEL_LOCK) == _lock_state(tmp_path / kernel_cache.LOCK) == "free"
    # a helper ended while it holds its lock frees it
    sleeper, other = kernel_cache.compile_ahead("import time; time.sleep(60)", "pass")
    other.wait(60)
    assert _lock_state(tmp_path / kernel_cache.KERNEL_LOCK) == "held"
    start = time.monotonic()
    kernel_cache.end(sleeper)
    assert time.monotonic() - start < 10 and _lock_state(tmp_path / kernel_cache.KERNEL_LOCK) == "free"
    # a cache that holds a tick: nothing to compile ahead
    (tmp_path / "dynamic._update-299.py311.nbi").write_text("x")
    assert kernel_cache.compile_ahead(kernel, "pass") == []


_COLD_REPRODUCE = """
import json, sys
from dynmod_drake.app.cli import main
from dynmod_drake.control import dynamic, regressors
assert main(["reproduce", "joint_direct_robust", "observer_tracking_robust", "--duration", "0.05", "--jobs", "1",
             "--out", sys.argv[1]]) == 0
stats = {name: (sum(f.stats.cache_hits.values()), sum(f.stats.cache_misses.values()))
         for name, f in (("tick", dynamic._update), ("kernel", regressors.regressor_kernel))}
print(json.dumps(stats))
"""


@pytest.mark.slow
def test_a_cold_cache_is_compiled_ahead_of_the_first_build_of_dynmod_reproduce(tmp_path):
    """With an empty cache, ``dynmod reproduce`` starts the helpers of
    compile_ahead at once: its own builds load the tick and the regressor
    kernel from the cache (hits, no miss), a joint-space and a task-space run
    alike (the tick's one signature)."""
    import json
    import os
    import subprocess
    import sys
    out = subprocess.run([sys.executable, "-c", _COLD_REPRODUCE, str(tmp_path / "out")], capture_output=True,
                         text=True, timeout=600, env=dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache")))
    assert out.returncode == 0, out.stderr
    stats = json.loads(out.stdout.splitlines()[-1])
    assert stats["tick"][1] == 0 and stats["tick"][0] >= 1, stats
    assert stats["kernel"] == [1, 0], stats
