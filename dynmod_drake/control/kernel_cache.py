"""numba's cache of this package's compiled kernels, kept consistent with the sources.

numba invalidates a function's cached machine code when the file that
defines it changes, not when a compiled function it calls from another file
does (numba's documentation, "Notes on caching"): after an edit of
``laws.py`` the tick of ``dynamic.py``, cached before, would go on running
the old laws. So the cache folder of the compiled functions of this package
(``control/__pycache__``, or their folder under ``NUMBA_CACHE_DIR``) holds a
stamp, the SHA-256 of every ``control/*.py`` file; when the sources are not
those of the stamp, the package's cached kernels are deleted (the next call
compiles them again, seconds: docs/performance.md) and the stamp is written
anew. :func:`check` runs once per process, when the first module with
compiled functions is imported, before anything is loaded from the cache.

Processes that start together with a cold cache (the workers of ``dynmod
reproduce``, pytest's) would each compile the same kernels, each at the
speed of a shared core: :func:`compiling` lets one process at a time
compile (a lock file in the cache folder), so that the next one loads what
the first wrote.

numba compiles one function at a time in a process (its compiler lock), so
a first run with a cold cache compiled the regressor kernel, then the laws,
then the tick, on one core. :func:`in_a_helper` starts a process that
compiles the regressor kernel into the cache while this one compiles the
laws; this one then loads the kernel (the timings: docs/performance.md).
"""
import contextlib
import hashlib
import os
import subprocess
import sys
import threading
from pathlib import Path

try:
    import fcntl
except ImportError:           # no POSIX file locks: every process compiles for itself
    fcntl = None

#: the file in the cache folder that names the sources its kernels were compiled from
STAMP = "dynmod_sources.sha256"
#: the lock file in the cache folder held while a process compiles (:func:`compiling`)
LOCK = "dynmod_compile.lock"
#: the modules of this package with compiled functions (numba's cache files start with their name)
MODULES = ("dynamic", "laws", "regressors", "trajectories")
#: the longest a helper process of :func:`in_a_helper` is waited for, s (it compiles one kernel: seconds)
HELPER_TIMEOUT = 300.0
FOLDER = Path(__file__).parent
_checked = []
_folder = []          # the cache folder found by check (none: no cache)
_held = threading.local()   # .on: this thread holds the lock (compiling is re-entrant)


def sources_digest(folder=FOLDER):
    """The SHA-256 (hex) of the ``*.py`` files of ``folder``, names and contents."""
    digest = hashlib.sha256()
    for path in sorted(Path(folder).glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def clear_if_stale(folder, digest, modules=MODULES):
    """Delete the cache files of ``modules`` in ``folder`` unless its stamp is
    ``digest``, then write the stamp; returns the number of files deleted
    (None if the stamp was current). A folder that cannot be read or written
    is left as it is (numba then caches nowhere there either)."""
    folder = Path(folder)
    stamp = folder / STAMP
    try:
        if stamp.read_text().strip() == digest:
            return None
    except OSError:
        pass
    deleted = 0
    try:
        for path in folder.iterdir():
            if path.suffix in (".nbi", ".nbc") and path.name.split(".", 1)[0] in modules:
                path.unlink(missing_ok=True)
                deleted += 1
        tmp = folder / f".{STAMP}.tmp-{os.getpid()}"
        tmp.write_text(digest + "\n")
        os.replace(tmp, stamp)
    except OSError:
        pass
    return deleted


def check(dispatcher):
    """Once per process: clear the cache folder of ``dispatcher`` (a compiled
    function of this package) if it holds kernels of other sources."""
    if _checked:
        return
    _checked.append(True)
    folder = getattr(getattr(dispatcher, "_cache", None), "cache_path", None)
    if folder is None:            # no cache (numba's caching off)
        return
    try:
        Path(folder).mkdir(parents=True, exist_ok=True)
    except OSError:
        return
    clear_if_stale(folder, sources_digest())
    _folder.append(Path(folder))


@contextlib.contextmanager
def compiling(folder=None):
    """Hold the compile lock of the cache folder (``folder``, default the
    one :func:`check` found) while the block compiles kernels or loads them
    from the cache: another process waits, then loads from the cache what
    this one compiled. Without a cache folder, a lock file that cannot be
    opened or locked (a read-only folder, a file system without ``flock``)
    or POSIX file locks, the block runs unlocked; nested blocks of one
    thread take the lock once."""
    folder = folder if folder is not None else (_folder[0] if _folder else None)
    handle = None
    if folder is not None and fcntl is not None and not getattr(_held, "on", False):
        try:
            handle = open(Path(folder) / LOCK, "a")
            fcntl.flock(handle, fcntl.LOCK_EX)
        except OSError:
            if handle is not None:
                handle.close()
            handle = None
    if handle is None:
        yield
        return
    _held.on = True
    try:
        yield
    finally:
        _held.on = False
        fcntl.flock(handle, fcntl.LOCK_UN)
        handle.close()


def cached(module, function):
    """Whether the cache folder :func:`check` found holds numba's index of
    ``module.function`` (its file ``MODULE.FUNCTION-LINE.pyXY.nbi``); False
    without a cache folder."""
    if not _folder:
        return False
    try:
        return any(_folder[0].glob(f"{module}.{function}-*.nbi"))
    except OSError:
        return False


def in_a_helper(statement):
    """A process (``subprocess.Popen``) that runs the Python ``statement``
    beside this one, meant to compile kernels into the cache folder, with
    this package first on its path; None without a cache folder (nothing
    it compiled would reach this process) or if it cannot start. Its output
    is discarded: what it compiled, this process loads from the cache, and
    what it did not, this process compiles."""
    if not _folder:
        return None
    first = f"import sys; sys.path.insert(0, {str(Path(__file__).resolve().parents[2])!r}); "   # not the cwd's
    try:
        return subprocess.Popen([sys.executable, "-c", first + statement], stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:
        return None


def wait_for(helper, timeout=HELPER_TIMEOUT):
    """Wait for a helper of :func:`in_a_helper` (None: nothing); one that
    takes longer than ``timeout`` s is ended. Returns its exit code."""
    if helper is None:
        return None
    try:
        return helper.wait(timeout)
    except subprocess.TimeoutExpired:
        helper.kill()
        return helper.wait()


def end(helper):
    """End a helper of :func:`in_a_helper` that is not waited for (this
    process stops, or failed before it waited): none is left behind."""
    if helper is not None and helper.poll() is None:
        helper.kill()
        helper.wait()
