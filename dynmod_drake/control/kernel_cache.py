"""numba's cache of this package's compiled kernels, kept consistent with the sources.

numba invalidates a function's cached machine code when the file that
defines it changes, not when a compiled function it calls from another file
does (numba's documentation, "Notes on caching"): after an edit of
``laws.py`` the tick of ``dynamic.py``, cached before, would go on running
the old laws. So the cache folder of the compiled functions of this package
(``control/__pycache__``, or their folder under ``NUMBA_CACHE_DIR``) holds a
stamp, the SHA-256 of every ``control/*.py`` file; when the sources are not
those of the stamp, the package's cached kernels are deleted (the next call
compiles them again, seconds: README, "First run") and the stamp is written
anew. :func:`check` runs once per process, when the first module with
compiled functions is imported, before anything is loaded from the cache.
"""
import hashlib
import os
from pathlib import Path

#: the file in the cache folder that names the sources its kernels were compiled from
STAMP = "dynmod_sources.sha256"
#: the modules of this package with compiled functions (numba's cache files start with their name)
MODULES = ("dynamic", "laws", "regressors", "trajectories")
FOLDER = Path(__file__).parent
_checked = []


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
