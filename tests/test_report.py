"""metrics.json's RMS after the first period and the report's proposed / kinematic ratios."""
import numpy as np
import pytest

from dynmod_drake.harness.metrics import compute_metrics
from dynmod_drake.app.report import _kinematic_ratios
from dynmod_drake.version import code_version
from dynmod_drake.harness.scenarios import loads_scenario, variants
from dynmod_drake.control.trajectories import Sinusoid


def test_desired_period():
    assert Sinusoid(bias=[1.0], amplitude=[0.1], omega=2.0).period() == pytest.approx(np.pi)
    assert Sinusoid(bias=[1.0], amplitude=[0.0], omega=2.0).period() is None      # regulation
    assert Sinusoid(bias=[1.0], amplitude=[0.1], omega=0.0).period() is None


def test_rms_after_the_first_period_against_a_hand_computation():
    t = np.linspace(0.0, 10.0, 501)
    err = np.c_[np.where(t > 2.0, 0.1, 5.0), np.zeros_like(t)]        # 5 before t = 2 s, 0.1 after
    err[t > 6.0] = [0.3, 0.4]                                         # |e| = 0.5 after 6 s
    kw = dict(error_kind="task", duration=10.0, sim_seconds=10.0, wall_seconds=1.0)
    m = compute_metrics({"t": t, "error": err}, diverged=False, first_period=2.0, **kw)
    n = np.where(t > 6.0, 0.5, 0.1)[t > 2.0]
    assert m["rms_error_after_first_period"] == pytest.approx(np.sqrt(np.mean(n ** 2)), rel=1e-12)
    assert compute_metrics({"t": t, "error": err}, diverged=True, first_period=2.0,
                           **kw)["rms_error_after_first_period"] is None
    assert compute_metrics({"t": t, "error": err}, diverged=False, **kw)["rms_error_after_first_period"] is None


def test_rms_per_period_against_a_hand_computation():
    t = np.arange(0.0, 7.01, 0.5)                 # samples at 0, 0.5, ..., 7.0 s
    err = np.c_[np.where(t < 3.0, 2.0, 0.0), np.where(t < 3.0, 0.0, 1.0)]   # |e| = 2, then 1
    err[t == 2.5] = [3.0, 4.0]                    # |e| = 5 once
    kw = dict(error_kind="task", duration=7.0, wall_seconds=1.0)
    m = compute_metrics({"t": t, "error": err}, diverged=False, sim_seconds=7.0, first_period=3.0, **kw)
    # periods [0, 3) and [3, 6); [6, 9) is not complete at 7 s
    assert m["rms_error_per_period"] == pytest.approx([np.sqrt((5 * 4 + 25) / 6), 1.0], rel=1e-12)
    # a diverged run: the periods completed before it stopped; a non-finite sample: None
    err[t == 5.5] = np.inf
    m = compute_metrics({"t": t, "error": err}, diverged=True, sim_seconds=5.9, first_period=3.0, **kw)
    assert m["rms_error_per_period"] == pytest.approx([np.sqrt((5 * 4 + 25) / 6)], rel=1e-12)
    m = compute_metrics({"t": t, "error": err}, diverged=True, sim_seconds=7.0, first_period=3.0, **kw)
    assert m["rms_error_per_period"][0] == pytest.approx(np.sqrt((5 * 4 + 25) / 6), rel=1e-12)
    assert m["rms_error_per_period"][1] is None
    err[t == 5.5] = [1e200, 0.0]                  # finite, but its square overflows
    m = compute_metrics({"t": t, "error": err}, diverged=True, sim_seconds=7.0, first_period=3.0, **kw)
    assert m["rms_error_per_period"][1] is None
    assert "rms_error_per_period" not in compute_metrics({"t": t, "error": err}, diverged=False,
                                                         sim_seconds=7.0, **kw)


def test_a_period_the_log_samples_too_coarsely_gives_no_rms_and_no_figure(tmp_path, recwarn):
    """A desired period shorter than two log samples (omega = 1e6 rad/s
    against samples every 0.5 s) has no RMS over a period: the list is
    empty, not the one sample at t = 0, and the figure (log scale) is not drawn."""
    from types import SimpleNamespace
    from dynmod_drake.app.plotting import plot_rms_per_period
    t = np.arange(0.0, 7.01, 0.5)
    err = np.c_[np.zeros_like(t), np.ones_like(t)]
    err[0] = 0.0
    kw = dict(error_kind="task", duration=7.0, wall_seconds=1.0, sim_seconds=7.0, diverged=False)
    assert compute_metrics({"t": t, "error": err}, first_period=2 * np.pi / 1e6, **kw)["rms_error_per_period"] == []
    assert compute_metrics({"t": t, "error": err}, first_period=1.0, **kw)["rms_error_per_period"][0] \
        == pytest.approx(np.sqrt(0.5))                # two samples in [0, 1): |e| = 0 and 1
    zero = SimpleNamespace(name="zero", metrics={"rms_error_per_period": [0.0, None], "diverged": False})
    assert plot_rms_per_period([zero], title="x", error_kind="task", period=1.0, outfile=tmp_path / "r.png") is None
    one = SimpleNamespace(name="one", metrics={"rms_error_per_period": [0.0, 0.5], "diverged": False})
    assert plot_rms_per_period([zero, one], title="x", error_kind="task", period=1.0,
                               outfile=tmp_path / "r.png") == "r.png"
    assert not [w for w in recwarn if "log" in str(w.message)]


def test_each_kinematic_run_is_compared_with_its_own_proposed_run():
    runs = variants(loads_scenario("""
name: x
desired: {bias: [0.0, 0.0, 0.0]}
robot: {vendor: {type: pid_position, K_D: [1.0]}}     # the ideal inner loop follows this vendor's reference
extra_runs:
  known: {kinematics: known}
  known_kinematic: {kinematics: known, kinematic_baseline: true}
  other_kinematic: {kinematic_baseline: true}
  ideal_kinematic: {kinematic_baseline: true, robot: {ideal_inner_loop: true}}
  kinematic_fast: {kinematic_baseline: true, schedule: {period: 0.002}}
  long: {duration: 100.0}
  kinematic_long: {kinematic_baseline: true, duration: 100.0}
  kinematic_alone: {kinematic_baseline: true, duration: 50.0}
"""))
    rms = {"x": 1.0, "x_kinematic": 2.0, "x_known": 0.5, "x_known_kinematic": 4.0, "x_other_kinematic": 0.5,
           "x_paper_gains": None, "x_fast": 0.1, "x_ideal_kinematic": 0.7, "x_kinematic_fast": 0.4,
           "x_long": None, "x_kinematic_long": 2.0, "x_kinematic_alone": 1.0}
    metrics = {k: {"rms_error_after_first_period": v, "code": code_version()} for k, v in rms.items()}
    # a diverged proposed run: compared period by period before it diverged
    metrics["x_long"].update(diverged=True, diverged_at=42.0, rms_error_per_period=[1.0, 0.5, 3.0, None])
    metrics["x_kinematic_long"]["rms_error_per_period"] = [2.0, 2.0, 2.0, 2.0, 2.0]
    # the ideal inner loop is a reference point, not a kinematic controller to compare with, and
    # a kinematic run with no counterpart of its own duration and period is compared with nothing
    assert _kinematic_ratios("x", runs, list(runs), metrics) == [
        "`x` / `x_kinematic` = 0.5", "`x_known` / `x_known_kinematic` = 0.125", "`x` / `x_other_kinematic` = 2",
        "`x_fast` / `x_kinematic_fast` = 0.25",
        "`x_long` (diverged at 42 s) / `x_kinematic_long`, per period before: 0.25 to 1.5 (3 periods)"]
    # a counterpart that has not been run yet gives no line (it is not replaced by the main run)
    shown = [r for r in runs if r not in ("x_known", "x_fast", "x_long")]
    for r in ("x_known", "x_fast", "x_long"):
        del metrics[r]
    assert _kinematic_ratios("x", runs, shown, metrics) == [
        "`x` / `x_kinematic` = 0.5", "`x` / `x_other_kinematic` = 2"]
    # a run of another version of the code is compared with nothing, as the comparisons leave it out
    metrics["x_other_kinematic"]["code"] = "0.0.9+000000000000"
    assert _kinematic_ratios("x", runs, shown, metrics) == ["`x` / `x_kinematic` = 0.5"]
    del metrics["x"]["code"]
    assert _kinematic_ratios("x", runs, shown, metrics) == []


def test_a_report_written_again_keeps_the_maps_section_of_a_speedup_alone(tmp_path):
    """``dynmod map speedup`` writes maps/speedup.json and no map CSV; a later command's report
    (written from what is on disk) keeps its section."""
    import json
    from dynmod_drake.app.report import write_report
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "speedup.json").write_text(json.dumps(dict(
        cells=4, duration_s=0.1, repeats=1, wall_seconds_1_worker=2.0, wall_seconds_2_workers=1.25,
        speedup=1.6, target=1.6, met=True, cpu_count=2)))
    write_report(tmp_path, {})
    text = (tmp_path / "report.md").read_text()
    assert "### Sweep speed-up" in text and "speed-up **1.60x**" in text


def test_a_run_of_dynmod_run_is_not_said_to_be_of_another_version_of_the_file():
    """``dynmod run``'s configuration hash covers its robot (sim or ur) too: the report does not read
    it as a run made from another version of the file."""
    from dynmod_drake.app.report import _of_another_configuration
    from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, config_hash, scenario_runs
    run = scenario_runs(EXPERIMENTS_DIR / "joint_direct.yaml")["joint_direct_kinematic"]
    assert not _of_another_configuration(run, {"config_hash": config_hash(run), "duration": run.duration})
    assert _of_another_configuration(run, {"config_hash": "0" * 16, "duration": run.duration})
    assert not _of_another_configuration(run, {"config_hash": "0" * 16, "duration": run.duration,
                                               "hardware": {"robot": "sim"}})
