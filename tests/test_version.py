"""The version of dynmod's code each run records (dynmod_drake/version.py)."""
import re
import shutil
from pathlib import Path

from dynmod_drake import __version__, version
from dynmod_drake.version import code_version


def test_the_code_version_is_the_package_version_and_a_digest_of_every_source_file(tmp_path):
    """code_version: the same for the same sources, another for an edit of any .py file of the
    package (any folder), for a file renamed or added; nothing else (a data file, the installed
    experiments' scripts, a cache) counts."""
    here = code_version()
    assert here == code_version() and re.fullmatch(re.escape(__version__) + r"\+[0-9a-f]{12}", here)

    def version_of(tree):
        version._CODE_VERSIONS.pop(tree, None)
        return code_version(tree)

    tree = tmp_path / "pkg"
    shutil.copytree(Path(version.__file__).parent, tree, ignore=shutil.ignore_patterns("__pycache__", "data"))
    assert version_of(tree) == here                 # the same files elsewhere: the same version
    seen = {here}
    for change in (lambda: (tree / "robot" / "vendor.py").write_text((tree / "robot" / "vendor.py").read_text()
                                                                      + "\n# an edit\n"),
                   lambda: (tree / "robot" / "vendor.py").rename(tree / "robot" / "vendor2.py"),
                   lambda: (tree / "app" / "new.py").write_text("")):
        change()
        seen.add(version_of(tree))
    assert len(seen) == 4
    last = version_of(tree)
    (tree / "models_note.txt").write_text("not code")
    (tree / "data" / "experiments").mkdir(parents=True)
    (tree / "data" / "experiments" / "bench.py").write_text("# an experiment's script, installed as data")
    (tree / "control" / "x.nbi").write_bytes(b"cache")
    assert version_of(tree) == last
