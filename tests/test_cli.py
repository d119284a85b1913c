"""The dynmod command line: its commands, options and exit codes are a contract
(scripts and the README rely on them)."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dynmod_drake.app.cli import main


def test_list_names_every_experiment(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "joint_direct" in out and "Figs 12-14" in out
    # what runs by default and what by name only: the diagnostics and long runs by name only
    from dynmod_drake.harness.scenarios import default_runs, experiment_files, load_scenario, variants
    for name in ("joint_direct", "observer_tracking", "ur10_tracking"):
        scn = load_scenario(experiment_files()[name])
        named = [r for r in variants(scn) if r not in default_runs(scn)]
        assert f"by name only: {', '.join(named)}" in out
        assert all(f"{name}_{k}" in named for k in ("paper_gains_substeps", "long_periodic")
                   if f"{name}_{k}" in variants(scn))
    for run in ("joint_direct_paper_gains_substeps", "ur10_tracking_long_periodic"):
        assert run not in [r for s in map(load_scenario, experiment_files().values()) for r in default_runs(s)]


def test_unknown_name_exits_2_and_names_the_close_ones(capsys):
    assert main(["reproduce", "no_such_experiment"]) == 2
    err = capsys.readouterr().err
    assert "no_such_experiment" in err and "dynmod list shows every experiment" in err
    assert main(["reproduce", "joint_direct_kinematc"]) == 2
    assert "did you mean joint_direct_kinematic" in capsys.readouterr().err
    assert main(["reproduce", "JOINT_DIRECT"]) == 2           # another case: the name as it is spelled
    assert "did you mean joint_direct," in capsys.readouterr().err


@pytest.mark.filterwarnings("always::UserWarning")        # the command's own warning line is the check
def test_a_scenario_path_not_in_the_working_folder_is_the_shipped_file(tmp_path, monkeypatch, capsys):
    """The README's paths (experiments/..., experiments/examples/...) from any
    folder; a file of the working folder comes first."""
    from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, scenario_path
    monkeypatch.chdir(tmp_path)
    with pytest.warns(UserWarning, match="joint_direct.yaml is not in the working folder: the shipped .* is read"):
        assert scenario_path("experiments/joint_direct.yaml") == EXPERIMENTS_DIR / "joint_direct.yaml"
    with pytest.warns(UserWarning):
        assert scenario_path("joint_direct.yaml") == EXPERIMENTS_DIR / "joint_direct.yaml"
    with pytest.warns(UserWarning):
        assert scenario_path("experiments/examples/ur10_joint_direct.yaml").is_file()
    assert main(["robots", "experiments/examples/ur10_joint_direct.yaml"]) == 0
    out = capsys.readouterr()
    assert "shoulder_pan_joint" in out.out and out.err.count("is not in the working folder") == 1
    # only experiments/... and bare names: another relative path is the user's own
    assert scenario_path("tests/data/two_link.urdf") == Path("tests/data/two_link.urdf")
    (tmp_path / "experiments").mkdir()
    (tmp_path / "experiments" / "joint_direct.yaml").write_text("name: mine\n")
    assert scenario_path("experiments/joint_direct.yaml") == Path("experiments/joint_direct.yaml")
    assert scenario_path("experiments/nothing.yaml") == Path("experiments/nothing.yaml")
    assert main(["reproduce", "experiments/nothing.yaml"]) == 2
    assert "experiments/nothing.yaml: cannot read the scenario file" in capsys.readouterr().err


@pytest.mark.parametrize("argv, expected", [
    (["joint_direct"], ("joint_direct.yaml", "joint_direct")),
    (["joint_direct", "--name", "joint_direct_kinematic"], ("joint_direct.yaml", "joint_direct_kinematic")),
    (["joint_direct_kinematic"], ("joint_direct.yaml", "joint_direct_kinematic")),
    (["ur10_kinematic"], ("ur10_tracking.yaml", "ur10_tracking_kinematic")),        # an alias
    (["ur10_tracking", "--name", "ur10_kinematic"], ("ur10_tracking.yaml", "ur10_tracking_kinematic")),
    (["ur10_kinematic", "--name", "ur10_kinematic"], ("ur10_tracking.yaml", "ur10_tracking_kinematic")),
    (["experiments/joint_pid.yaml", "--name", "joint_pid_fast"], ("joint_pid.yaml", "joint_pid_fast")),
    (["experiments/joint_pid.yaml::joint_pid_fast"], ("joint_pid.yaml", "joint_pid_fast")),       # FILE::RUN
    (["ur10_tracking::ur10_kinematic", "--name", "ur10_tracking_kinematic"],
     ("ur10_tracking.yaml", "ur10_tracking_kinematic")),
])
def test_dynmod_run_and_ursim_take_a_shipped_experiments_or_runs_name(argv, expected, tmp_path, monkeypatch):
    from types import SimpleNamespace

    from dynmod_drake.app.cli import _scenario_run
    monkeypatch.chdir(tmp_path)
    name = argv[argv.index("--name") + 1] if "--name" in argv else None
    import warnings
    with warnings.catch_warnings():      # (the shipped file of a path is read with a warning)
        warnings.simplefilter("ignore")
        path, run, scn = _scenario_run(SimpleNamespace(scenario=argv[0], name=name))
    assert (path.name, run) == expected and scn.name == run


def test_dynmod_run_of_a_run_name_with_another_name_or_an_unknown_name_is_refused(tmp_path, capsys):
    argv = ["run", "joint_direct_kinematic", "--name", "joint_direct_fast", "--robot", "sim", "--out", tmp_path / "o"]
    assert main([str(a) for a in argv]) == 2
    assert "joint_direct_kinematic is the run joint_direct_kinematic of joint_direct.yaml" in capsys.readouterr().err
    assert main(["run", "Joint_Direct", "--robot", "sim", "--out", str(tmp_path / "o")]) == 2
    assert "unknown experiment 'Joint_Direct'; did you mean joint_direct," in capsys.readouterr().err
    argv = ["run", "joint_direct::joint_direct_kinematic", "--name", "joint_direct_fast", "--robot", "sim", "--out",
            str(tmp_path / "o")]
    assert main(argv) == 2
    assert "is the run joint_direct_kinematic of joint_direct.yaml, --name joint_direct_fast another" in \
        capsys.readouterr().err
    assert main(["run", "joint_direct::joint_direct_kinematc", "--robot", "sim", "--out", str(tmp_path / "o")]) == 2
    assert "has no run 'joint_direct_kinematc'; did you mean joint_direct_kinematic" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_a_broken_file_the_report_reads_is_refused_before_the_runs(tmp_path, monkeypatch, capsys):
    """A run kept in --out whose experiment file does not load any more: the
    command is refused (exit 2, one line) before it runs anything, not after
    its runs when the report is written."""
    from dynmod_drake.app import cli, report
    from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR
    broken = tmp_path / "joint_pid.yaml"
    broken.write_text((EXPERIMENTS_DIR / "joint_pid.yaml").read_text() + "bogus: 1\n")
    files = {"joint_direct": EXPERIMENTS_DIR / "joint_direct.yaml", "joint_pid": broken}
    monkeypatch.setattr(cli, "experiment_files", lambda: files)
    monkeypatch.setattr(report, "experiment_files", lambda: files)
    out = tmp_path / "res"
    (out / "joint_pid_fast").mkdir(parents=True)          # a run kept from before the file broke
    (out / "joint_pid_fast" / "metrics.json").write_text('{"config_hash": "earlier"}')
    assert main(["reproduce", "joint_direct_fast", "--out", str(out), "--jobs", "1", "--duration", "0.05"]) == 2
    err = capsys.readouterr().err
    assert "joint_pid.yaml" in err and "bogus" in err and len(err.strip().splitlines()) == 1, err
    assert not (out / "joint_direct_fast").exists()


def test_console_script_exit_code(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "dynmod_drake.app.cli", "reproduce", "bogus",
                           "--out", str(tmp_path)], capture_output=True, text=True)
    assert proc.returncode == 2


@pytest.mark.slow
def test_reproduce_writes_the_contract_outputs(tmp_path, capsys):
    import re
    from dynmod_drake.app.cli import PLANT_UNITS_FROM
    out = tmp_path / "res"
    assert main(["reproduce", "joint_direct", "--out", str(out), "--jobs", "1",
                 "--duration", "1.0"]) == 0
    # the last line: the wall time, and in plant units only for a command of PLANT_UNITS_FROM s or more
    last = capsys.readouterr().out.strip().splitlines()[-1]
    wall = float(re.match(r"total wall time ([0-9.]+) s", last).group(1))
    assert ("plant units" in last) == (wall >= PLANT_UNITS_FROM), last
    metrics = json.loads((out / "metrics.json").read_text())
    runs = ["joint_direct", "joint_direct_kinematic", "joint_direct_paper_gains", "joint_direct_fast",
            "joint_direct_robust"]
    for name in runs:
        m = metrics[name]
        for key in ("error_kind", "units", "final_error", "max_error_last_5s", "rms_error",
                    "sim_seconds", "wall_seconds", "diverged"):
            assert key in m, (name, key)
        assert m["error_kind"] == "joint" and m["units"] == "deg"
        assert (out / name / "log.npz").is_file()
        assert (out / name / "errors.png").is_file()
        log = dict(np.load(out / name / "log.npz"))
        assert log["t"].size == log["error"].shape[0]
    for name in ("joint_direct", "joint_direct_fast"):
        assert "max_abs_qc_minus_qr" in metrics[name]
        for png in ("w_hat.png", "w_I_hat.png"):
            assert (out / name / png).is_file()
    assert metrics["joint_direct_paper_gains"]["diverged"] is True
    report = (out / "report.md").read_text()
    assert "joint_direct_kinematic" in report and "comparison.png" in report
    assert "errors_same_scale.png" in report and (out / "joint_direct" / "errors_same_scale.png").is_file()
    # a single variant adds to the existing results without losing the others; another
    # configuration of it (another duration) is refused, or replaces it with --force
    assert main(["reproduce", "joint_direct_kinematic", "--out", str(out), "--duration", "1.0"]) == 0
    assert main(["reproduce", "joint_direct_kinematic", "--out", str(out), "--duration", "0.5"]) == 2
    assert main(["reproduce", "joint_direct_kinematic", "--out", str(out), "--duration", "0.5", "--force"]) == 0
    metrics2 = json.loads((out / "metrics.json").read_text())
    assert set(runs) <= set(metrics2)
    assert metrics2["joint_direct_kinematic"]["sim_seconds"] == pytest.approx(0.5)
    # two variants only, into a new folder: the comparison goes to the experiment's folder
    other = tmp_path / "variants"
    assert main(["reproduce", "joint_direct_fast", "joint_direct_robust", "--out", str(other),
                 "--duration", "0.3"]) == 0
    assert (other / "joint_direct" / "comparison.png").is_file()
    assert metrics2["joint_direct"] == metrics["joint_direct"]


def test_error_panels_share_one_scale_and_leave_out_diverged_runs(tmp_path):
    import matplotlib.pyplot as plt
    from dynmod_drake.app import plotting
    from dynmod_drake.harness.runner import RunResult

    t = np.linspace(0.0, 1.0, 11)
    def result(name, scale, diverged=False):
        return RunResult(name=name, metrics={"diverged": diverged},
                         log={"t": t, "error": scale * np.c_[t, -t, 0 * t]})
    seen = {}
    original = plt.Figure.savefig
    def capture(fig, *a, **k):
        seen["ylims"] = [ax.get_ylim() for ax in fig.axes]
        seen["titles"] = [ax.get_title() for ax in fig.axes]
        return original(fig, *a, **k)
    plt.Figure.savefig = capture
    try:
        name = plotting.plot_error_panels([result("a", 1.0), result("b", 5.0), result("c", 1e3, True)],
                                          title="x", error_kind="task", outfile=tmp_path / "p.png")
    finally:
        plt.Figure.savefig = original
    assert name == "p.png" and (tmp_path / "p.png").is_file()
    assert seen["titles"] == ["a", "b"]                       # the diverged run is left out
    assert seen["ylims"][0] == seen["ylims"][1] and seen["ylims"][0][1] >= 5.0
    assert plotting.plot_error_panels([result("c", 1.0, True)], title="x", error_kind="task",
                                      outfile=tmp_path / "q.png") is None


def test_an_alias_runs_its_variant():
    """The kinematic run of the paper's Fig 25 has the alias ``ur10_kinematic``."""
    from dynmod_drake.app.cli import _resolve
    [(path, runs)] = _resolve(["ur10_kinematic"])
    assert path.name == "ur10_tracking.yaml" and runs == ["ur10_tracking_kinematic"]
    [(_, runs)] = _resolve(["ur10_kinematic", "ur10_tracking_kinematic"])
    assert runs == ["ur10_tracking_kinematic"]               # once, not twice


@pytest.mark.parametrize("argv, expected", [([], True), (["--no-robustness"], False),
                                             (["--duration", "1"], False), (["joint_direct"], False)])
def test_the_whole_job_includes_the_ur10_robustness_pairs(tmp_path, monkeypatch, argv, expected):
    from dynmod_drake.app import cli
    from dynmod_drake.studies import robustness
    calls = []
    monkeypatch.setattr(cli, "_resolve", lambda names: [])           # no experiment runs here
    monkeypatch.setattr(robustness, "tasks", lambda: calls.append(1) or [])   # submitted with the runs
    assert main(["reproduce", "--out", str(tmp_path)] + argv) == 0
    assert bool(calls) == expected


@pytest.mark.slow
def test_a_run_that_raises_is_reported_and_the_command_finishes(tmp_path, capsys, monkeypatch):
    from dynmod_drake.harness import runner
    from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR
    bad = tmp_path / "bad.yaml"
    bad.write_text((EXPERIMENTS_DIR / "joint_direct.yaml").read_text().replace("name: joint_direct", "name: bad"))
    real_run = runner.run

    def run(scn):                     # a run that fails late (after the others), not bad input
        if scn.name == "bad":
            raise RuntimeError("late failure")
        return real_run(scn)
    monkeypatch.setattr(runner, "run", run)
    from dynmod_drake.app import cli
    monkeypatch.setattr(cli, "PLANT_UNITS_FROM", 0.0)      # (a long command's last line)
    assert main(["reproduce", str(bad), "--out", str(tmp_path / "res"), "--jobs", "1",
                 "--duration", "0.1"]) == 1
    out = capsys.readouterr().out
    assert "bad_kinematic" in out and "failed: " in out and "total wall time" in out
    # the command's wall time in plant units, the unit measured in the same command
    import re
    [(wall, units, unit)] = re.findall(r"total wall time ([0-9.]+) s = ([0-9]+) plant units \(10 s of the bare "
                                       r"3-DOF plant, RK3 at 0.5 ms, no controller: ([0-9.]+) s now\)", out)
    assert 0.0 < float(unit) < float(wall) and abs(float(wall) / float(unit) - int(units)) <= 0.5 + 1e-9
    metrics = json.loads((tmp_path / "res" / "metrics.json").read_text())
    assert "bad" in metrics["_failed"] and "bad" not in metrics
    # every run that finished is kept, each in its own metrics.json
    kept = {p.parent.name for p in (tmp_path / "res").glob("*/metrics.json")}
    assert kept == set(metrics) - {"_failed", "_comparisons", "_error_panels", "_rms_per_period"}
    from dynmod_drake.harness.scenarios import default_runs, loads_scenario
    runs = default_runs(loads_scenario(bad.read_text()))
    assert "bad_kinematic" in kept and kept == set(runs) - {"bad"}          # all but the one that failed
    assert "## Failed runs" in (tmp_path / "res" / "report.md").read_text()


def test_a_long_command_measures_the_plant_unit_before_its_runs_and_after(tmp_path, capsys, monkeypatch):
    """A command whose runs cost UNIT_AT_START_FROM plant units or more
    measures the unit before its first run and after its last, and reports
    its wall time in the mean of the two (the machine's speed moves within a
    long command); a shorter one only after."""
    import re
    from dynmod_drake.app import cli
    from dynmod_drake.harness import runner
    from dynmod_drake.studies import bench
    events, units = [], iter([0.4, 0.6, 0.5])
    real_run = runner.run

    def run(scn):
        events.append("run")
        return real_run(scn)

    def plant_unit(repeats=3):
        events.append("unit")
        return next(units)
    monkeypatch.setattr(runner, "run", run)
    monkeypatch.setattr(bench, "plant_unit", plant_unit)
    monkeypatch.setattr(cli, "PLANT_UNITS_FROM", 0.0)
    monkeypatch.setattr(cli, "UNIT_AT_START_FROM", 0.0)
    args = ["reproduce", "joint_direct_kinematic", "--jobs", "1", "--duration", "0.05"]
    assert main(args + ["--out", str(tmp_path / "long")]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert events == ["unit", "run", "unit"], events
    [(wall, count)] = re.findall(r"total wall time ([0-9.]+) s = ([0-9]+) plant units \(", last)
    assert "0.500 s, the mean of 0.400 s before the runs and 0.600 s after them)" in last, last
    assert abs(float(wall) / 0.5 - int(count)) <= 0.5 + 1e-9
    monkeypatch.setattr(cli, "UNIT_AT_START_FROM", 1e9)        # a short command: after its runs only
    events.clear()
    assert main(args + ["--out", str(tmp_path / "short")]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert events == ["run", "unit"] and "0.500 s now)" in last, (events, last)


def _metric_numbers(metrics):
    """Every metric but the wall and CPU times (and the time the replay took to write)."""
    def numbers(m):
        out = {k: v for k, v in m.items() if "wall" not in k and "cpu" not in k}
        if "replay" in out:
            out["replay"] = {k: v for k, v in out["replay"].items() if k != "seconds"}
        return out
    return {run: numbers(m) for run, m in metrics.items() if not run.startswith("_")}


@pytest.mark.slow
def test_reproduce_on_a_running_scheduler_gives_the_local_numbers(tmp_path):
    """A Dask scheduler and two workers in processes of their own (127.0.0.1 only)."""
    import os
    import time
    from pathlib import Path

    import dynmod_drake
    from dask.distributed import Client
    env = dict(os.environ, PYTHONPATH=str(Path(dynmod_drake.__file__).parents[1]))   # this checkout
    info = tmp_path / "scheduler.json"
    # loopback only: without --dashboard-address their HTTP servers would listen on every interface
    local = ["--host", "127.0.0.1", "--no-dashboard", "--dashboard-address", "127.0.0.1:0"]
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--port", "0",
                               "--scheduler-file", str(info)] + local, env=env, cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        for _ in range(600):
            if info.is_file() and info.stat().st_size:
                break
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        procs += [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                                    "--no-nanny"] + local, env=env, cwd=tmp_path,
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for _ in range(2)]
        with Client(address) as client:
            client.wait_for_workers(2, timeout=120)
            pids = set(client.run(os.getpid).values())
        assert len(pids) == 2 and os.getpid() not in pids
        runs = ["joint_direct_fast", "joint_direct_kinematic"]
        common = runs + ["--duration", "0.5"]
        assert main(["reproduce", *common, "--out", str(tmp_path / "local"), "--jobs", "1"]) == 0
        assert main(["reproduce", *common, "--out", str(tmp_path / "remote"), "--scheduler", address]) == 0
    finally:
        for p in procs[1:] + procs[:1]:          # the workers first, while their scheduler is there
            p.terminate()
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    local, remote = (_metric_numbers(json.loads((tmp_path / d / "metrics.json").read_text()))
                     for d in ("local", "remote"))
    assert set(local) == set(runs)
    assert local == remote
    assert (tmp_path / "remote" / "joint_direct_fast" / "log.npz").is_file()


def test_a_name_used_by_two_scenario_files_is_an_error(tmp_path, monkeypatch):
    from dynmod_drake.app import cli
    desired = "desired: {bias: [0.0, 0.0, 0.0]}\n"
    (tmp_path / "a.yaml").write_text(desired + "name: a\naliases: {b_kinematic: a_kinematic}\n")
    (tmp_path / "b.yaml").write_text(desired + "name: b\n")
    monkeypatch.setattr(cli, "experiment_files", lambda: {"a": tmp_path / "a.yaml", "b": tmp_path / "b.yaml"})
    with pytest.raises(ValueError, match="b_kinematic"):
        cli._resolve(["a"])


def test_convert_writes_a_new_file_that_loads_and_refuses_to_overwrite(tmp_path, capsys):
    """dynmod convert: the earlier layout refused by the loader (the line
    names the command), converted into a new file that dynmod loads, the
    moves on stderr; --out that exists, and a file of the current layout,
    leave every file as it was."""
    from pathlib import Path
    from dynmod_drake.harness.scenarios import load_scenario
    old = Path(__file__).parent / "data" / "earlier_layout_joint_direct.yaml"
    assert main(["reproduce", str(old), "--duration", "0.1", "--out", str(tmp_path / "r")]) == 2
    assert "(dynmod convert FILE makes every move)" in capsys.readouterr().err
    new = tmp_path / "new.yaml"
    assert main(["convert", str(old), "--out", str(new)]) == 0
    err = capsys.readouterr().err
    assert "moved 8 fields: gains.period to schedule.period" in err
    assert load_scenario(new).schedule.period == 0.02
    before = new.read_text()
    assert main(["convert", str(old), "--out", str(new)]) == 2
    assert "exists already" in capsys.readouterr().err and new.read_text() == before
    assert main(["convert", str(old), "--out", str(tmp_path / "no_folder" / "x.yaml")]) == 2
    assert "no folder" in capsys.readouterr().err
    assert main(["convert", str(new)]) == 0      # a file of the current layout: as it is, on stdout
    captured = capsys.readouterr()
    assert "is in the current layout: nothing to convert; printed unchanged" in captured.err
    assert captured.out == new.read_text()
    again = tmp_path / "again.yaml"                # or into --out (a script converts every file alike)
    assert main(["convert", str(new), "--out", str(again)]) == 0
    assert f"written to {again} unchanged" in capsys.readouterr().err and again.read_bytes() == new.read_bytes()
    crlf = tmp_path / "crlf.yaml"                  # byte for byte: its line ends too
    crlf.write_bytes(b"name: crlf\r\nduration: 1.0\r\n")
    assert main(["convert", str(crlf), "--out", str(tmp_path / "crlf2.yaml")]) == 0
    assert (tmp_path / "crlf2.yaml").read_bytes() == crlf.read_bytes() and "unchanged" in capsys.readouterr().err
    assert main(["convert", str(crlf)]) == 0
    assert capsys.readouterr().out == "name: crlf\r\nduration: 1.0\r\n"
    for text in ("", "duration: [\n"):         # not a scenario at all: refused as reproduce refuses it
        bad = tmp_path / "bad.yaml"
        bad.write_text(text)
        assert main(["convert", str(bad)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith(f"dynmod: error: {bad}") and "nothing to convert" not in err
        assert main(["reproduce", str(bad), "--out", str(tmp_path / "r2")]) == 2
        assert capsys.readouterr().err == err


@pytest.mark.parametrize("substeps, adaptation", [(4, 0.005), (12, 0.02 / 12), (20, 0.001)])
def test_convert_says_what_law_substeps_of_every_run_became_in_the_fast_run(tmp_path, capsys, substeps, adaptation):
    """gains.law_substeps of the earlier layout was N laws per period of
    every run; converted to one schedule.adaptation_period (seconds). At
    N = 4 (5 ms) and N = 12 (1.67 ms) it does not divide the 2 ms _fast
    run's period, which is one rate then, and a note says so; at N = 20
    (1 ms) the _fast run takes it, and no note."""
    from dynmod_drake.harness.scenarios import load_scenario, variants
    old = (Path(__file__).parent / "data" / "earlier_layout_joint_direct.yaml").read_text()
    assert "  period: 0.02\n" in old
    path = tmp_path / "joint_direct.yaml"
    path.write_text(old.replace("  period: 0.02\n", f"  period: 0.02\n  law_substeps: {substeps}\n", 1)
                    .replace("models/arm3.sdf", str(Path(__file__).parents[1] / "models" / "arm3.sdf")))
    new = tmp_path / "new.yaml"
    assert main(["convert", str(path), "--out", str(new)]) == 0
    err = capsys.readouterr().err
    runs = variants(load_scenario(new))
    assert runs["joint_direct"].schedule.adaptation_period == pytest.approx(adaptation, rel=1e-15)
    if substeps == 20:
        assert runs["joint_direct_fast"].schedule.adaptation_period == 0.001 and "note" not in err
        return
    assert (f"joint_direct_fast (period 0.002 s) takes the laws at every tick: schedule.adaptation_period = "
            f"{adaptation:g} s does not divide its period (gains.law_substeps: {substeps} gave it {substeps} laws "
            "per tick)") in err
    assert runs["joint_direct_fast"].schedule.adaptation_period == 0.0


def test_the_runs_and_aliases_of_a_scenario_file_on_the_command_line_can_be_named(tmp_path):
    """A scenario file of one's own named on the command line: its on-demand
    runs and its aliases are names of the same command (before, only the
    shipped files' were: "unknown experiment")."""
    from pathlib import Path
    from dynmod_drake.app import cli
    from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR
    text = (EXPERIMENTS_DIR / "joint_direct.yaml").read_text()
    assert "\nextra_runs:\n" in text and "\naliases:" not in text
    path = tmp_path / "mine.yaml"
    path.write_text(text.replace("name: joint_direct", "name: mine")
                    .replace("models/arm3.sdf", str(Path(__file__).parents[1] / "models" / "arm3.sdf"))
                    .replace("\nextra_runs:\n", "\nextra_runs:\n  diag: {on_demand: true, gains: {Lambda: [0.02]}}\n")
                    + "aliases: {my_alias: mine_kinematic}\n")
    (resolved, runs), = cli._resolve([str(path), "mine_diag"])
    assert resolved == path.resolve() and "mine_diag" in runs and "mine" in runs
    (_, runs), = cli._resolve([str(path), "my_alias", "mine_diag"])
    assert runs.count("mine_kinematic") == 1 and "mine_diag" in runs
    with pytest.raises(cli.UsageError, match="unknown experiment 'mine_diag'"):
        cli._resolve(["mine_diag"])                     # without its file, the name is nobody's


def test_file_colon_colon_run_makes_that_run_of_the_file_alone(tmp_path, capsys):
    """FILE::RUN: that run (or the run of an alias) of a scenario file, and
    no other run of the file unless named; EXPERIMENT::RUN for a shipped
    experiment; a run the file does not make is one line naming the close
    ones and the file's runs."""
    from dynmod_drake.app import cli
    from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR
    text = (EXPERIMENTS_DIR / "joint_direct.yaml").read_text()
    path = tmp_path / "mine.yaml"
    path.write_text(text.replace("name: joint_direct", "name: mine")
                    .replace("models/arm3.sdf", str(Path(__file__).parents[1] / "models" / "arm3.sdf"))
                    + "aliases: {my_alias: mine_robust}\n")
    assert cli._resolve([f"{path}::mine_kinematic"]) == [(path.resolve(), ["mine_kinematic"])]
    assert cli._resolve([f"{path}::mine_kinematic", f"{path}::my_alias"]) == [
        (path.resolve(), ["mine_kinematic", "mine_robust"])]
    (_, runs), = cli._resolve([f"{path}::mine_kinematic", str(path)])      # the file too: all its runs
    assert "mine" in runs and "mine_multirate" in runs
    assert cli._resolve(["joint_direct::joint_direct_robust"]) == [
        ((EXPERIMENTS_DIR / "joint_direct.yaml").resolve(), ["joint_direct_robust"])]
    import os
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        (tmp_path / "joint_direct").mkdir()        # a folder named like the experiment (an --out): still the experiment
        assert cli._resolve(["joint_direct::joint_direct_robust"]) == [
            ((EXPERIMENTS_DIR / "joint_direct.yaml").resolve(), ["joint_direct_robust"])]
        odd = tmp_path / "my::mine.yaml"           # a file whose own name holds "::" is that file
        odd.write_text(path.read_text())
        (odd_path, odd_runs), = cli._resolve([str(odd)])
        assert odd_path == odd.resolve() and odd_runs is None
    finally:
        os.chdir(cwd)
    out = tmp_path / "out"
    assert main(["reproduce", f"{path}::mine_kinematic", "--out", str(out), "--jobs", "1", "--duration", "0.05"]) == 0
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["mine_kinematic"]
    assert "1 run in " in capsys.readouterr().out
    assert main(["reproduce", f"{path}::mine_kinematc"]) == 2
    err = capsys.readouterr().err
    assert "has no run 'mine_kinematc'; did you mean mine_kinematic" in err and "(its runs: mine, " in err
    assert len(err.strip().splitlines()) == 1
    for bad in ("::mine", f"{path}::"):
        assert main(["reproduce", bad]) == 2
        assert "give a scenario file and one of its runs as FILE::RUN" in capsys.readouterr().err


@pytest.mark.slow           # five commands
def test_the_comparisons_show_every_run_of_the_experiment_kept_in_out_of_this_configuration(tmp_path, monkeypatch):
    """Runs made by separate commands into one --out are compared as one experiment: the main run
    made again alone keeps the comparison of all of them (it was removed with the run's folder
    and not drawn again, while metrics.json still listed it); a run of another configuration is
    left out, and the report says which runs are of another version of the file; so is a run
    made by another version of the code; metrics.json lists only the figures that are on disk."""
    import json
    from dynmod_drake.app import plotting
    from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR
    compared = []
    drawn = plotting.plot_comparison
    monkeypatch.setattr(plotting, "plot_comparison", lambda runs, **kw: compared.append(
        sorted(r.name for r in runs)) or drawn(runs, **kw))
    text = (EXPERIMENTS_DIR / "joint_direct.yaml").read_text()
    path = tmp_path / "mine.yaml"
    path.write_text(text.replace("name: joint_direct", "name: mine")
                    .replace("models/arm3.sdf", str(Path(__file__).parents[1] / "models" / "arm3.sdf")))
    out = tmp_path / "out"
    short = ["--out", str(out), "--jobs", "1", "--duration", "0.05"]

    def listed_and_on_disk():
        metrics = json.loads((out / "metrics.json").read_text())
        figures = [f for key in ("_comparisons", "_error_panels") for f in metrics.get(key, {}).get("mine", [])]
        return figures, [f for f in figures if (out / "mine" / f).is_file()]

    assert main(["reproduce", f"{path}::mine_kinematic", f"{path}::mine_robust"] + short) == 0
    assert compared.pop() == ["mine_kinematic", "mine_robust"]
    assert main(["reproduce", f"{path}::mine"] + short) == 0
    assert compared.pop() == ["mine", "mine_kinematic", "mine_robust"]
    assert main(["reproduce", f"{path}::mine"] + short) == 0        # again: the same comparison
    assert compared.pop() == ["mine", "mine_kinematic", "mine_robust"]
    figures, on_disk = listed_and_on_disk()
    assert figures == on_disk == ["comparison.png", "errors_same_scale.png"]
    # a run kept from another version of dynmod's code: left out of the comparison, named in the report
    kept = out / "mine_robust" / "metrics.json"
    kept.write_text(json.dumps({**json.loads(kept.read_text()), "code": "0.0.9+000000000000"}))
    assert main(["reproduce", f"{path}::mine"] + short) == 0
    assert compared.pop() == ["mine", "mine_kinematic"]
    assert "another version of dynmod's code than this report's" in (out / "report.md").read_text()
    assert "`0.0.9+000000000000`: mine_robust." in (out / "report.md").read_text()
    assert main(["reproduce", f"{path}::mine_robust"] + short) == 0         # made again: compared again
    assert compared.pop() == ["mine", "mine_kinematic", "mine_robust"]
    assert "another version of dynmod's code" not in (out / "report.md").read_text()
    path.write_text(path.read_text().replace("alpha_bar: 2.0", "alpha_bar: 1.5"))     # every run another configuration
    assert main(["reproduce", f"{path}::mine", "--force"] + short) == 0
    assert compared == []                   # the two others are of the earlier configuration: no comparison
    figures, on_disk = listed_and_on_disk()
    assert figures == on_disk == []
    assert ("The runs mine_kinematic, mine_robust were made from another version of the experiment's file"
            in (out / "report.md").read_text())


@pytest.mark.slow           # three commands
def test_a_kept_run_whose_files_cannot_be_read_is_named_when_the_comparisons_leave_it_out(tmp_path, monkeypatch,
                                                                                           capsys):
    """A kept run's log.npz removed or cut short, or its metrics.json damaged: the comparison
    drawn again left it out without a word (its figure titled "all runs"); now a note names it."""
    from dynmod_drake.app import plotting
    from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR
    compared = []
    monkeypatch.setattr(plotting, "plot_comparison", lambda runs, **kw: compared.append(sorted(r.name for r in runs)))
    path = tmp_path / "mine.yaml"
    path.write_text((EXPERIMENTS_DIR / "joint_direct.yaml").read_text().replace("name: joint_direct", "name: mine")
                    .replace("models/arm3.sdf", str(Path(__file__).parents[1] / "models" / "arm3.sdf")))
    out = tmp_path / "out"
    short = ["--out", str(out), "--jobs", "1", "--duration", "0.05"]
    names = ["mine", "mine_robust", "mine_fast", "mine_kinematic"]
    assert main(["reproduce", *(f"{path}::{n}" for n in names[:3])] + short) == 0
    (out / "mine" / "log.npz").unlink()
    log = out / "mine_robust" / "log.npz"
    log.write_bytes(log.read_bytes()[:300])
    (out / "mine_fast" / "metrics.json").write_text('{"final_err')
    capsys.readouterr()
    compared.clear()
    assert main(["reproduce", f"{path}::mine_kinematic"] + short) == 0
    err = capsys.readouterr().err
    assert compared == []               # one run that can be read: nothing to compare it with
    assert (f"dynmod: note: mine's comparisons leave out mine, mine_fast, mine_robust, kept in {out}: their "
            "metrics.json or log.npz cannot be read (a dynmod reproduce that names them makes them again)") in err
    assert main(["reproduce", *(f"{path}::{n}" for n in names[:3])] + short) == 0       # made again
    assert "leave out" not in capsys.readouterr().err
    assert compared.pop() == sorted(names)

def test_the_modules_usage_lines_name_every_option_of_each_command():
    """The usage summary at the top of app/cli.py says what argparse takes."""
    import argparse
    from dynmod_drake.app import cli
    usage = {}
    for line in cli.__doc__.split("\n\n")[1].splitlines():
        words = line.split()
        if words[:2] == ["dynmod", "[--debug]"]:
            continue
        if words[0] == "dynmod":
            command = words[1]
        usage[command] = usage.get(command, "") + " " + line
    (sub,) = [a for a in cli.make_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    assert set(sub.choices) == set(usage)
    for command, parser in sub.choices.items():
        for action in parser._actions:
            for option in action.option_strings:
                if option not in ("-h", "--help"):
                    assert f"{option}" in usage[command].replace("[", " ").replace("]", " ").split(), (command, option)
