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
