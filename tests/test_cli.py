"""The dynmod command line (DESIGN.md contract)."""
import json
import subprocess
import sys

import numpy as np
import pytest

from dynmod_drake.cli import main


def test_list_names_every_experiment(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "joint_direct" in out and "Figs 12-14" in out


def test_unknown_name_exits_2_and_lists_valid_names(capsys):
    assert main(["reproduce", "no_such_experiment"]) == 2
    err = capsys.readouterr().err
    assert "no_such_experiment" in err and "joint_direct_kinematic" in err


def test_console_script_exit_code(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "dynmod_drake.cli", "reproduce", "bogus",
                           "--out", str(tmp_path)], capture_output=True, text=True)
    assert proc.returncode == 2


@pytest.mark.slow
def test_reproduce_writes_the_contract_outputs(tmp_path):
    out = tmp_path / "res"
    assert main(["reproduce", "joint_direct", "--out", str(out), "--jobs", "2",
                 "--duration", "1.0"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    runs = ["joint_direct", "joint_direct_kinematic", "joint_direct_paper_gains", "joint_direct_fast"]
    for name in runs:
        m = metrics[name]
        for key in ("error_kind", "units", "final_error", "max_error_last_5s", "rms_error",
                    "sim_seconds", "wall_seconds", "diverged"):
            assert key in m, (name, key)
        assert m["error_kind"] == "joint" and m["units"] == "deg"
        assert (out / name / "log.npz").is_file()
        assert (out / name / "errors.png").is_file()
        log = np.load(out / name / "log.npz")
        assert log["t"].size == log["error"].shape[0]
    for name in ("joint_direct", "joint_direct_fast"):
        assert "max_abs_qc_minus_qr" in metrics[name]
        for png in ("w_hat.png", "w_I_hat.png"):
            assert (out / name / png).is_file()
    assert metrics["joint_direct_paper_gains"]["diverged"] is True
    report = (out / "report.md").read_text()
    assert "joint_direct_kinematic" in report and "comparison.png" in report
    # a single variant adds to the existing results without losing the others
    assert main(["reproduce", "joint_direct_kinematic", "--out", str(out), "--duration", "0.5"]) == 0
    metrics2 = json.loads((out / "metrics.json").read_text())
    assert set(runs) <= set(metrics2)
    assert metrics2["joint_direct_kinematic"]["sim_seconds"] == pytest.approx(0.5)
    assert metrics2["joint_direct"] == metrics["joint_direct"]
