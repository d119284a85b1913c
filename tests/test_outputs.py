"""Nothing is lost or mixed: each run's metrics are on disk
as soon as it finishes, Ctrl-C keeps them (exit 130), an output folder holds
runs of one configuration, a resumed map reuses only cells of the same one."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from dynmod_drake.app.cli import main
from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, config_hash, load_scenario, variants
from dynmod_drake.studies import sweep
from dynmod_drake.validation import InputError


@pytest.mark.slow
def test_ctrl_c_exits_130_and_keeps_the_finished_runs(tmp_path):
    from dynmod_drake.harness.scenarios import default_runs
    runs = len(default_runs(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml")))
    out = tmp_path / "res"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "dynmod_drake.app.cli", "reproduce", "joint_direct",
                             "--out", str(out), "--jobs", "1", "--duration", "0.5"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            # Ctrl-C as on a terminal (a test run in a shell's background ignores SIGINT)
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 240
    while not list(out.glob("*/metrics.json")) and time.time() < deadline and proc.poll() is None:
        time.sleep(0.2)
    assert proc.poll() is None, "the command ended before the first run finished"
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    kept = sorted(p.parent.name for p in out.glob("*/metrics.json"))
    assert 1 <= len(kept) < runs
    lines = [line for line in stderr.splitlines() if line.startswith("dynmod: interrupted")]
    assert lines == [f"dynmod: interrupted; {len(kept)} of {runs} runs finished and kept in {out} "
                     f"({out / 'metrics.json'}, {out / 'report.md'})"]
    metrics = json.loads((out / "metrics.json").read_text())
    assert sorted(k for k in metrics if not k.startswith("_")) == kept
    for name in kept:        # each run as its worker wrote it, with its configuration
        run = json.loads((out / name / "metrics.json").read_text())
        assert run == metrics[name]
        scn = variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))[name]
        scn.duration = 0.5
        assert run["config_hash"] == config_hash(scn)
    report = (out / "report.md").read_text()
    assert all(f"| {name} |" in report for name in kept)


def test_ctrl_c_after_the_runs_still_writes_metrics_and_the_report(tmp_path, capsys, monkeypatch):
    """A stop while the comparisons are drawn (the runs all finished): the
    one line with the runs kept, exit 130, metrics.json and report.md
    written from them; before, only "dynmod: interrupted" and neither file."""
    from dynmod_drake.app import plotting

    def stopped(*args, **kwargs):
        raise KeyboardInterrupt
    monkeypatch.setattr(plotting, "plot_comparison", stopped)
    out = tmp_path / "res"
    assert main(["reproduce", "joint_direct_kinematic", "joint_direct_robust", "--out", str(out), "--jobs", "1",
                 "--duration", "0.05"]) == 130
    assert capsys.readouterr().err.splitlines()[-1] == (
        f"dynmod: interrupted; 2 of 2 runs finished and kept in {out} ({out / 'metrics.json'}, {out / 'report.md'})")
    metrics = json.loads((out / "metrics.json").read_text())
    assert {"joint_direct_kinematic", "joint_direct_robust"} <= set(metrics)
    assert "| joint_direct_robust |" in (out / "report.md").read_text()


def test_a_figure_is_written_whole(tmp_path, monkeypatch):
    """A figure is saved under a temporary name and renamed: a save that
    stops leaves the older file (or none), never a cut-short one."""
    import matplotlib.pyplot as plt
    from dynmod_drake.harness.files import write_figure
    fig = plt.figure()
    write_figure(tmp_path / "a.png", fig, dpi=20)
    before = (tmp_path / "a.png").read_bytes()
    assert before[:8] == b"\x89PNG\r\n\x1a\n"

    def cut(self, fname, **kwargs):
        with open(fname, "wb") as f:
            f.write(b"\x89PNG")
        raise KeyboardInterrupt
    monkeypatch.setattr(type(fig), "savefig", cut)
    with pytest.raises(KeyboardInterrupt):
        write_figure(tmp_path / "a.png", fig, dpi=20)
    assert (tmp_path / "a.png").read_bytes() == before and os.listdir(tmp_path) == ["a.png"]
    plt.close(fig)


@pytest.mark.slow
def test_a_folder_with_runs_of_another_configuration_is_refused(tmp_path, capsys):
    out = tmp_path / "res"
    assert main(["reproduce", "joint_direct_fast", "--out", str(out), "--jobs", "1", "--duration", "0.1"]) == 0
    first = json.loads((out / "joint_direct_fast" / "metrics.json").read_text())
    capsys.readouterr()
    assert main(["reproduce", "joint_direct_fast", "--out", str(out), "--jobs", "1", "--duration", "0.2"]) == 2
    assert capsys.readouterr().err == (
        f"dynmod: error: --out {out}: 1 run folder(s) hold results of another configuration "
        "(joint_direct_fast): give another --out, or --force to replace them\n")
    assert json.loads((out / "joint_direct_fast" / "metrics.json").read_text()) == first   # untouched
    # the same configuration again is no clash; --force replaces the other one
    assert main(["reproduce", "joint_direct_fast", "--out", str(out), "--jobs", "1", "--duration", "0.1"]) == 0
    assert main(["reproduce", "joint_direct_fast", "--out", str(out), "--jobs", "1", "--duration", "0.2",
                 "--force"]) == 0
    again = json.loads((out / "joint_direct_fast" / "metrics.json").read_text())
    assert again["duration"] == 0.2 and again["config_hash"] != first["config_hash"]


@pytest.mark.slow
def test_a_user_file_named_like_a_shipped_one_shows_its_own_description(tmp_path):
    text = (EXPERIMENTS_DIR / "joint_direct.yaml").read_text()
    mine = tmp_path / "joint_direct.yaml"
    mine.write_text(text.replace("Outer-loop direct adaptive control: joint errors, w_hat, w_I_hat.",
                                 "My own joint_direct, a user's description.")
                    .replace("on_demand: false", "on_demand: true"))
    out = tmp_path / "res"
    assert main(["reproduce", str(mine), "--out", str(out), "--jobs", "1", "--duration", "0.05"]) == 0
    report = (out / "report.md").read_text()
    assert "My own joint_direct, a user's description." in report
    assert "Outer-loop direct adaptive control: joint errors" not in report


def test_a_resumed_map_reuses_only_cells_of_the_same_configuration(tmp_path, monkeypatch):
    from dynmod_drake.harness.engine import Engine
    calls = []

    def fake_run_cell(cell):
        calls.append(cell["set"]["duration"])
        row = sweep.base_row(cell)
        row.update(status="converged", diverged=False, max_error_last_5s=1.0, error="")
        return row
    monkeypatch.setattr(sweep, "run_cell", fake_run_cell)
    csv = tmp_path / "m.csv"

    def cells(duration):
        return [sweep.make_cell("m", {"k": k}, scenario_yaml="name: x\n", variant="x",
                                set={"duration": duration}) for k in (1, 2)]
    sweep.run_sweep(cells(10.0), csv, param_names=["k"], engine=Engine(), progress=False)
    _, stats = sweep.run_sweep(cells(10.0), csv, param_names=["k"], engine=Engine(), resume=True, progress=False)
    assert stats["skipped"] == 2 and calls == [10.0, 10.0]
    rows, stats = sweep.run_sweep(cells(5.0), csv, param_names=["k"], engine=Engine(), resume=True,
                                  progress=False)
    assert stats["skipped"] == 0 and calls == [10.0, 10.0, 5.0, 5.0]
    assert {r["config"] for r in sweep.read_csv(csv)} == {c["config"] for c in cells(5.0)}


def test_an_out_with_parent_steps_is_the_folder_the_system_means_and_creates_no_other(tmp_path, monkeypatch):
    """``--out a/../b/`` is b (no folder a made on the way); through a symbolic link, its ``..`` is
    the link's target's parent, as for the system."""
    from pathlib import Path
    from dynmod_drake.app.outputs import claim, release, writable_file
    monkeypatch.chdir(tmp_path)
    (tmp_path / "real" / "x").mkdir(parents=True)
    (tmp_path / "lnk").symlink_to(tmp_path / "real" / "x")
    try:
        assert claim("a/../b/") == Path("b")
        assert writable_file("d/../e/x.json") == Path("e/x.json")         # (bench --out)
        assert claim(str(tmp_path / "lnk" / ".." / "c")).resolve() == (tmp_path / "real" / "c").resolve()
        assert sorted(p.name for p in tmp_path.iterdir()) == ["b", "e", "lnk", "real"]
        assert sorted(p.name for p in (tmp_path / "real").iterdir()) == ["c", "x"]
        (tmp_path / "dangling").symlink_to(tmp_path / "nowhere" / "target")
        with pytest.raises(InputError, match="is a symbolic link to .* which does not exist"):
            claim("real/../dangling")               # as claim("dangling") is: no target made on the way
        assert not (tmp_path / "nowhere").exists()
        assert claim("real/x/..") == Path("real")
    finally:
        release()


def test_a_damaged_kept_run_is_no_kept_run(tmp_path):
    """The comparisons take an earlier command's runs from --out; one whose log is cut short or
    garbled is left out (the command goes on), as a damaged run is made again; so is one made by
    another version of the code, or without what the comparisons read."""
    import numpy as np
    from dynmod_drake.app.outputs import kept_run
    from dynmod_drake.version import code_version
    folder = tmp_path / "r"
    folder.mkdir()
    metrics = {"config_hash": "abc", "code": code_version(), "error_kind": "joint", "duration": 1.0,
               "diverged": False, "diverged_at": None, "units": "deg"}
    (folder / "metrics.json").write_text(json.dumps(metrics))
    np.savez_compressed(folder / "log.npz", t=np.arange(3.0), error=np.zeros((3, 2)))
    kept = kept_run(folder, "abc")
    assert kept.name == "r" and np.array_equal(kept.log["t"], np.arange(3.0))
    assert kept_run(folder, "another") is None
    for change in ({"code": "0.1.0+000000000000"}, {"code": None}, {"error_kind": None}):
        (folder / "metrics.json").write_text(json.dumps({k: v for k, v in {**metrics, **change}.items()
                                                         if v is not None}))
        assert kept_run(folder, "abc") is None, change
    (folder / "metrics.json").write_text(json.dumps(metrics))
    np.savez_compressed(folder / "log.npz", t=np.arange(3.0))           # no error signal
    assert kept_run(folder, "abc") is None
    np.savez_compressed(folder / "log.npz", t=np.arange(3.0), error=np.zeros((3, 2)))
    data = (folder / "log.npz").read_bytes()
    middle = len(data) // 2
    for damaged in (data[:300], data[:middle] + bytes([data[middle] ^ 0xFF]) + data[middle + 1:]):
        (folder / "log.npz").write_bytes(damaged)
        assert kept_run(folder, "abc") is None
