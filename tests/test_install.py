"""An installed package is complete: a wheel built with ``pip wheel .``,
installed in a fresh virtual environment and run from a folder outside the
checkout, has the models (a Drake package: package://dynmod_drake/...), the
experiments and the command line. The fresh environment sees the test
environment's dependencies (drake, numpy, ...) through a .pth file, not its
editable dynmod_drake, so that nothing is downloaded."""
import json
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _run(args, cwd, timeout=600):
    out = subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, f"{args}: {out.stdout[-2000:]}\n{out.stderr[-2000:]}"
    return out.stdout


@pytest.mark.slow
def test_a_wheel_installed_in_a_fresh_venv_runs_outside_the_checkout(tmp_path):
    wheels = tmp_path / "wheels"
    _run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-q", "-w", str(wheels)], cwd=tmp_path)
    wheel, = wheels.glob("dynmod_drake-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    data = [p.relative_to(ROOT).as_posix() for folder in ("models", "experiments") for p in (ROOT / folder).rglob("*")
            if p.suffix in (".sdf", ".urdf", ".yaml", ".xml")]
    assert "experiments/data/ur10_oracle_estimates.yaml" in data        # (a file an experiment includes)
    for shipped in data + ["experiments/examples/own_robot.py"]:
        assert f"dynmod_drake/data/{shipped}" in names, shipped
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)], cwd=tmp_path)
    python = venv / "bin" / "python"
    purelib = _run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=tmp_path)
    (Path(purelib.strip()) / "test_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run([str(python), "-m", "pip", "install", "-q", "--no-deps", str(wheel)], cwd=tmp_path)
    work = tmp_path / "elsewhere"
    work.mkdir()
    where = _run([str(python), "-c", "import dynmod_drake.models as m; print(m.__file__); print(m.MODELS_DIR)"],
                 cwd=work).split()
    assert all(str(venv) in w for w in where) and not any(str(ROOT) in w for w in where)
    dynmod = str(venv / "bin" / "dynmod")
    listing = _run([dynmod, "list"], cwd=work)
    assert "joint_direct" in listing and "ur10_tracking" in listing
    example = work / "mine.yaml"      # a shipped experiment and a user's file of the shipped example, in one command
    example.write_text((ROOT / "experiments" / "examples" / "ur10_joint_direct.yaml").read_text())
    _run([dynmod, "reproduce", "joint_direct", str(example), "--duration", "1", "--jobs", "1", "--out", "res"],
         cwd=work)
    for run in ("joint_direct", "ur10_joint_direct"):
        assert (work / "res" / run / "metrics.json").is_file()
    # the installed code is the checkout's: the same version of the code (its experiments' scripts aside)
    from dynmod_drake.version import code_version
    assert json.loads((work / "res" / "joint_direct" / "metrics.json").read_text())["code"] == code_version()
    assert "## ur10_joint_direct" in (work / "res" / "report.md").read_text()
    # the README's scenario paths are the shipped files where the working folder has none
    assert "shoulder_pan_joint" in _run([dynmod, "robots", "experiments/examples/ur10_joint_direct.yaml"], cwd=work)
    ran = _run([dynmod, "run", "joint_direct", "--robot", "sim", "--duration", "0.1", "--out", "hw"], cwd=work)
    assert "joint_direct on sim: completed" in ran and (work / "hw" / "joint_direct" / "metrics.json").is_file()
    script = work / "own_robot.py"
    script.write_text((ROOT / "experiments" / "examples" / "own_robot.py").read_text())
    printed = _run([str(python), str(script), "package://dynmod_drake/ur10.urdf", "1"], cwd=work)
    assert "max |q_i - q_d,i| =" in printed and "at t = 1 s" in printed
