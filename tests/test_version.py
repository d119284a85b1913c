"""The version of dynmod's code each run records (dynmod_drake/version.py)."""
import os
import re
import shutil
from pathlib import Path

from dynmod_drake import __version__, version
from dynmod_drake.version import code_version


def test_the_code_version_is_the_package_version_and_a_digest_of_every_source_file(tmp_path):
    """code_version: the same for the same sources, another for an edit of any .py file of the
    package (any folder), for a file renamed or added; nothing else (a data file, the installed
    experiments' scripts, a cache, an editor's hidden lock or backup file) counts."""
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
    (tree / "control" / ".#laws.py").symlink_to("root@host.1234:1700000000")    # an editor's lock: dangling
    (tree / "control" / ".backup.py").write_text("# hidden")
    assert version_of(tree) == last
    with open(os.path.join(os.fsencode(tree / "app"), b"caf\xe9.py"), "w"):     # a name that is not UTF-8
        pass
    assert version_of(tree) != last


def test_the_front_door_imports_its_names_and_parts_at_first_use():
    """``import dynmod_drake`` imports neither pydrake nor numba (the command line's entry catches
    the stop signals before they load); its names and its modules are there when first used."""
    import subprocess
    import sys
    code = ("import sys, dynmod_drake as d; loaded = [m for m in ('pydrake', 'numba') if m in sys.modules]; "
            "print(loaded, d.OuterLoopController.__name__, d.models.RobotModel.__name__, d.__version__, "
            "sorted(set(d.__all__) - set(dir(d))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out[:4] == ["[]", "OuterLoopController", "RobotModel", __version__] and out[4] == "[]"
