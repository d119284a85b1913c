"""Where the commands write: output folders and run folders.

* **One writer per folder.** A command claims its ``--out`` folder
  (:func:`claim`: an exclusive ``flock`` on ``--out/.dynmod.lock``, held
  until the command ends, released by the system if it is killed); a second
  command on the same folder is refused before any work, naming the first.
  A folder the command created and left empty (its input refused after the
  claim, say) is removed again at the release.
* **A run folder is written whole** (:func:`replace_run_folder`): its files
  go to a temporary folder beside it (``.NAME.partial-...``, hidden: never a
  run's name), which replaces ``--out/NAME`` last. A command that is
  interrupted or killed while a run writes leaves the older run (or none),
  never a half-written one.
* **What a run folder holds** (:func:`run_state`): nothing, a run (its
  ``metrics.json`` or ``failed.json``, with the configuration hash), a
  damaged run (no readable metrics: written by an older version that was
  interrupted, or cut short), made again like a missing one; or something
  that is not a run (a file, a symbolic link, a folder of other files),
  which no command replaces.
"""
import errno
import fcntl
import json
import os
import shutil
import sys
import uuid
from pathlib import Path

import numpy as np

from ..validation import InputError
from ..version import code_version

LOCK_FILE = ".dynmod.lock"
RUN_METRICS = "metrics.json"     # NAME/metrics.json: one run's metrics, written when it finishes
RUN_FAILED = "failed.json"       # NAME/failed.json: the message of a run that raised
_CLAIMED = {}                    # resolved folder -> (the open lock file of this process, the folders it created)


def _without_parent_steps(path):
    """``path`` with its ``..`` taken as the system takes them (``a/../b`` is ``b``, and creating it
    creates no ``a``), relative if it was."""
    path = Path(path)
    if ".." not in path.parts:
        return path
    # the folder it is in, as the system finds it; its own name as given (a symbolic link stays one,
    # to be checked as such: a dangling one is refused, not followed to a target made on the way)
    real = (os.path.realpath(path) if path.name == ".." else
            os.path.join(os.path.realpath(path.parent), path.name))
    return Path(real if path.is_absolute() else os.path.relpath(real))


def _refuse_a_link_loop(path, flag, kind):
    """An InputError if ``path`` (or a folder on its way) is a loop of symbolic links: pathlib's
    resolve() raised a RuntimeError for it (Python 3.11), which no check of an OSError caught."""
    try:
        os.stat(path)
    except OSError as e:
        if e.errno == errno.ELOOP:
            raise InputError(f"{flag} {path}: a loop of symbolic links (give a {kind})") from None


def writable_dir(path, flag="--out"):
    """``path`` as a folder that exists (created) and can be written, checked
    by writing a file in it; else an InputError, before any work."""
    if isinstance(path, str) and not path.strip():
        raise InputError(f"{flag}: an empty path (give a folder; '.' for the working directory)")
    _refuse_a_link_loop(path, flag, "folder")          # (as given: the steps below drop a looping one before ..)
    path = _without_parent_steps(path)
    # (os.path: a path the file system cannot hold is absent, no OSError; mkdir says it below)
    if os.path.islink(path) and not os.path.exists(path):
        raise InputError(f"{flag} {path}: is a symbolic link to {os.readlink(path)}, which does not exist "
                         "(give a folder)")
    if os.path.exists(path) and not os.path.isdir(path):
        raise InputError(f"{flag} {path}: is a file, not a folder (give a folder)")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".dynmod_write_check_{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise InputError(f"{flag} {path}: cannot write there ({e.strerror or e}); "
                         "give a folder you can write") from None
    return path


def writable_file(path, flag="--out"):
    """``path`` as a file that can be written (its folder is checked as for
    :func:`writable_dir`; an existing folder is refused)."""
    if isinstance(path, str) and not path.strip():
        raise InputError(f"{flag}: an empty path (give a file name)")
    _refuse_a_link_loop(path, flag, "file")
    path = _without_parent_steps(path)
    if os.path.isdir(path):         # (os.path: a name too long is none; the write check says it)
        raise InputError(f"{flag} {path}: is a folder, not a file (give a file name)")
    folder = path.parent if str(path.parent) else Path(".")
    writable_dir(folder, flag=f"{flag} {path}: its folder")
    longest = os.pathconf(folder, "PC_NAME_MAX")
    if len(os.fsencode(path.name)) > longest:         # refused now, not when the file is written at the end
        raise InputError(f"{flag} {path}: a file name of {len(os.fsencode(path.name))} bytes, more than the "
                         f"{longest} the file system allows")
    return path


def run_folder_around(path):
    """The folder of one run that ``path`` is or lies in (its
    ``metrics.json`` or ``failed.json`` is one run's: it has the run's
    ``config_hash``), or None. A result folder's own ``metrics.json`` (the
    runs by name) is not one run's."""
    here = Path(path).resolve()
    for folder in (here, *here.parents):
        for name in (RUN_METRICS, RUN_FAILED):
            try:
                data = json.loads((folder / name).read_text())
            except (OSError, ValueError):
                continue
            if isinstance(data, dict) and isinstance(data.get("config_hash"), str):
                return folder
    return None


def claim(path, flag="--out", *, files=(), folders=()):
    """:func:`writable_dir` ``path``, locked for this process until
    :func:`release` (another command writing there: an InputError naming
    it). ``files`` and ``folders``: names in it that the command writes, each
    absent or of that kind (checked now, not after the runs). A ``path``
    that is or lies in one run's folder is refused: that run's files would
    be overwritten, or removed with the folder when the run is written again."""
    if not (isinstance(path, str) and not path.strip()):
        _refuse_a_link_loop(path, flag, "folder")
        path = _without_parent_steps(path)
        run = run_folder_around(path)
        if run is not None:
            where = "is" if run == Path(path).resolve() else "lies in"
            raise InputError(f"{flag} {path}: {where} the folder of the run {run.name} (its own files; a rerun "
                             f"replaces that folder whole): give the result folder that holds it, {run.parent}, "
                             f"or another {flag}")
    created = _absent_folders(path)
    path = writable_dir(path, flag)
    key = str(path.resolve())
    if key not in _CLAIMED:
        try:
            lock = open(path / LOCK_FILE, "a+")
        except OSError as e:
            raise InputError(f"{flag} {path}: cannot open its lock file {path / LOCK_FILE} ({e.strerror or e}): "
                             f"remove it or give another {flag}") from None
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.seek(0)
            holder = " ".join(lock.read().split())[:200] or "another process"
            lock.close()
            raise InputError(f"{flag} {path}: another dynmod command writes there ({holder}); wait until it "
                             f"ends or give another {flag}") from None
        lock.seek(0)
        lock.truncate()
        lock.write(f"pid {os.getpid()}: dynmod {' '.join(sys.argv[1:])}"[:200] + "\n")
        lock.flush()
        _CLAIMED[key] = lock, created
    for name in files:
        if (path / name).is_symlink() or (path / name).exists() and not (path / name).is_file():
            raise InputError(f"{flag} {path}: {path / name} is not a file (this command writes that file); "
                             f"remove it or give another {flag}")
        problem = _not_dynmods(path / name) if (path / name).is_file() else None
        if problem:
            raise InputError(f"{flag} {path}: {path / name} {problem} (this command writes that file): move it "
                             f"or give another {flag}")
    for name in folders:
        if (path / name).is_symlink() or (path / name).exists() and not (path / name).is_dir():
            raise InputError(f"{flag} {path}: {path / name} is not a folder (this command writes in it); "
                             f"remove it or give another {flag}")
    return path


def _absent_folders(path):
    """The folders that creating ``path`` creates, innermost first."""
    absent, path = [], Path(path).absolute()
    while not os.path.lexists(path) and path != path.parent:
        absent.append(path)
        path = path.parent
    return absent


def release():
    """Release every folder this process claimed; one it created that holds
    nothing but the lock is removed (and so are the folders created for it)."""
    for key, (lock, created) in _CLAIMED.items():
        try:
            if created and {p.name for p in Path(key).iterdir()} == {LOCK_FILE}:
                (Path(key) / LOCK_FILE).unlink()
                for folder in created:
                    folder.rmdir()             # only if empty: stops at anything put there meanwhile
        except OSError:
            pass
        lock.close()
    _CLAIMED.clear()


def _stored(path):
    """The configuration hash in a run's JSON file ("" if it has none); None if unreadable."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data.get("config_hash", "") if isinstance(data, dict) else None


#: the first line of every report.md dynmod writes
REPORT_TITLE = "# dynmod_drake: reproduction report"


def _not_dynmods(path):
    """None if the summary file ``path`` (``report.md``, ``metrics.json``;
    any other name: None) is one a dynmod command wrote (a report under its
    title, a JSON object of runs, each an object, and of ``_`` entries),
    else what it is instead."""
    path = Path(path)
    if path.name not in ("report.md", "metrics.json"):
        return None
    own = "is a file of your own, not dynmod's"
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError):
        return "cannot be read as text (not dynmod's)"
    if path.name == "report.md":
        return None if text.split("\n", 1)[0].strip() == REPORT_TITLE else own
    try:
        data = json.loads(text)
    except ValueError:
        return "is not JSON that can be read (damaged, or not dynmod's)"
    ours = isinstance(data, dict) and all(isinstance(v, dict) for k, v in data.items() if not k.startswith("_"))
    return None if ours else own


def run_state(folder):
    """What ``folder`` (``--out/NAME``) holds: ("absent", None), ("run",
    its configuration hash; "" from an older version without one),
    ("damaged", None) (a run without readable metrics: rerun it), or
    ("other", what it is) (not a run: never replaced)."""
    folder = Path(folder)
    if folder.is_symlink():
        return "other", f"{folder} is a symbolic link, not a run folder"
    if not folder.exists():
        return "absent", None
    if not folder.is_dir():
        return "other", f"{folder} is a file, not a run folder"
    for name in (RUN_METRICS, RUN_FAILED):
        f = folder / name
        if f.is_symlink() or f.exists() and not f.is_file():
            return "other", f"{f} is not a file"
        if f.is_file():
            digest = _stored(f)
            return ("damaged", None) if digest is None else ("run", digest)
    if (folder / "log.npz").is_file():
        return "damaged", None
    inside = sorted(p.name for p in folder.iterdir() if not _comparison_figure(p.name))
    if inside:
        return "other", f"{folder} holds files that are not a dynmod run ({', '.join(inside[:3])}" \
                        f"{', ...' if len(inside) > 3 else ''})"
    return "absent", None


def _comparison_figure(name):
    """A figure that ``dynmod reproduce`` draws of an experiment's runs into
    its main run's folder (there without that run when only variants ran)."""
    return name == "rms_per_period.png" or (name.startswith(("comparison", "errors_same_scale"))
                                             and name.endswith(".png"))


def run_hash(folder):
    """The configuration hash of the run kept in ``folder``, or None (no run, damaged or not a run)."""
    state, digest = run_state(folder)
    return digest if state == "run" else None


def _leftovers(out, name):
    return list(Path(out).glob(f".{name}.partial-*")) + list(Path(out).glob(f".{name}.old-*"))


def clear_leftovers(out, names):
    """Remove the temporary folders that commands killed while writing the runs ``names`` left."""
    for name in names:
        for p in _leftovers(out, name):
            shutil.rmtree(p, ignore_errors=True)


def replace_run_folder(out, name, fill):
    """Write the run folder ``out/name`` whole: ``fill(folder)`` writes its
    files into a temporary folder beside it, which then takes its place (the
    older one, if any, removed). Returns what ``fill`` returns; if it raises,
    ``out/name`` is as it was."""
    out = Path(out)
    tag = f"{os.getpid()}-{uuid.uuid4().hex[:8]}"
    tmp = out / f".{name}.partial-{tag}"
    tmp.mkdir()
    try:
        result = fill(tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    final, old = out / name, None
    if final.is_symlink() or final.exists():
        old = out / f".{name}.old-{tag}"
        os.rename(final, old)
    os.rename(tmp, final)
    if old is not None:
        if old.is_dir() and not old.is_symlink():
            for entry in not_the_runs(old):      # a user's own files (notes) stay with the run
                if not (final / entry).exists():
                    os.rename(old / entry, final / entry)
            shutil.rmtree(old, ignore_errors=True)
        else:
            old.unlink()
    return result


#: the files every run folder may hold besides its figures and replay (``dynmod run``: timing.npz)
RUN_FILES = (RUN_METRICS, RUN_FAILED, "log.npz", "timing.npz")


def not_the_runs(folder):
    """The names in a run folder that neither its run (its fixed files, the
    figures and the replay its metrics list) nor a command's figures of
    several runs wrote: a user's own files. A failed run wrote its
    ``failed.json`` alone, and a folder without a run's files (what
    :func:`remove_run` leaves) holds nothing of a run; of a folder whose
    metrics cannot be read but that holds a run's log, every file a run
    could have written (figures, logs, replays) counts as the run's."""
    folder = Path(folder)
    try:
        metrics = json.loads((folder / RUN_METRICS).read_text())
    except (OSError, ValueError):
        metrics = None
    if isinstance(metrics, dict):
        replay = metrics.get("replay") if isinstance(metrics.get("replay"), dict) else {}
        written = set(metrics.get("figures") or []) | {replay.get("file")}
        theirs = lambda name: name in written           # noqa: E731
    elif not any((folder / name).exists() for name in (RUN_METRICS, "log.npz")):
        theirs = lambda name: False                     # noqa: E731  (failed.json, if any, is in RUN_FILES)
    else:
        theirs = lambda name: name.endswith((".png", ".npz", ".html", ".json"))     # noqa: E731
    return sorted(p.name for p in Path(folder).iterdir()
                  if not (p.name in RUN_FILES or _comparison_figure(p.name) or theirs(p.name)))


def remove_run(folder):
    """Remove what a run wrote in its ``folder``; a user's own files
    (:func:`not_the_runs`) stay there, to move into the run made next (the
    folder goes if nothing else is in it). An OSError names the whole path
    of what could not be removed."""
    folder = Path(folder)
    own = set(not_the_runs(folder))
    if not own:
        _remove_tree(folder)
        return
    for p in folder.iterdir():
        if p.name not in own:
            _remove_tree(p) if p.is_dir() and not p.is_symlink() else p.unlink()


def _remove_tree(path):
    """shutil.rmtree, its OSError naming the whole path (its own names an
    entry of the folder it was in: 'replay.html')."""
    def failed(_function, name, error):
        error = error if isinstance(error, BaseException) else error[1]
        if isinstance(error, OSError):
            raise OSError(error.errno, error.strerror, str(name)) from None
        raise error
    shutil.rmtree(path, **({"onexc": failed} if sys.version_info >= (3, 12) else {"onerror": failed}))


#: what the comparisons read of a kept run's metrics and log
KEPT_METRICS = ("error_kind", "duration", "diverged", "diverged_at", "units")
KEPT_LOG = ("t", "error")


def kept_run(folder, digest):
    """The run an earlier command kept in ``folder`` (a RunResult of its
    metrics and log) if it is of the configuration ``digest`` and was made
    by this version of the code (``code``), with what the comparisons read
    of it, else None."""
    from ..harness.runner import RunResult
    folder = Path(folder)
    try:
        metrics = json.loads((folder / RUN_METRICS).read_text())
        if (not isinstance(metrics, dict) or metrics.get("config_hash") != digest
                or metrics.get("code") != code_version() or not all(k in metrics for k in KEPT_METRICS)):
            return None
        with open(folder / "log.npz", "rb") as file, np.load(file) as log:
            if not all(k in log.files for k in KEPT_LOG):
                return None
            return RunResult(folder.name, metrics, {k: log[k] for k in log.files})
    except Exception:       # noqa: BLE001  (a damaged file, of any kind: no kept run, the command goes on)
        return None


def collect_runs(out):
    """{run name: metrics} and {run name: error} of every run kept in ``out``
    (hidden folders, the temporary ones, are not runs)."""
    runs, failed = {}, {}
    for d in sorted(p for p in Path(out).iterdir() if p.is_dir() and not p.name.startswith(".")):
        for name, into in ((RUN_METRICS, runs), (RUN_FAILED, failed)):
            try:
                data = json.loads((d / name).read_text())
            except (OSError, ValueError):
                continue
            if isinstance(data, dict):
                into[d.name] = data if into is runs else data.get("error", "")
    return runs, failed
