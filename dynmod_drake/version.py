"""The version of dynmod's code: the package's version (the one place it is
set; pyproject.toml reads it) and :func:`code_version`, that version with a
digest of the sources, which each run records."""
import hashlib
import os
from pathlib import Path

__version__ = "0.1.0"


def code_version(root=None):
    """The version of dynmod's code that makes a run: ``VERSION+DIGEST``,
    the package's version and the first 12 hex digits of a SHA-256 of every
    ``*.py`` file of the package (``root``: its folder), path and content,
    but those of its ``data`` folder (the experiments' scripts, installed).
    Recorded in each run's metrics (``code``), so that a comparison never
    mixes runs of two versions of the code and the report names runs kept
    from another one (the configuration hash covers what the run is given,
    not the code that computes it). Computed once per process, when this
    module is imported."""
    root = Path(root) if root is not None else Path(__file__).resolve().parent
    if root not in _CODE_VERSIONS:
        digest = hashlib.sha256()
        for name in sorted(f.relative_to(root).as_posix() for f in root.rglob("*.py")):
            parts = name.split("/")
            if parts[0] == "data" or any(part.startswith(".") for part in parts):
                continue            # (an editor's lock or backup file, .#x.py, is no source)
            try:
                if (root / name).is_file():
                    digest.update(os.fsencode(name) + b"\0" + (root / name).read_bytes() + b"\0")
            except OSError:         # (a file that went away, or cannot be read, is none)
                pass
        _CODE_VERSIONS[root] = f"{__version__}+{digest.hexdigest()[:12]}"
    return _CODE_VERSIONS[root]


_CODE_VERSIONS = {}
code_version()          # at the import, of the code this process loads (the files may change later)
