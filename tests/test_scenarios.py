"""Scenario files: typed loading, errors that name the field, the four runs."""
from pathlib import Path

import numpy as np
import pytest
import yaml

from dynmod_drake.control.config import ScheduleConfig
from dynmod_drake.harness import scenarios
from dynmod_drake.harness.scenarios import (EXPERIMENTS_DIR, config_hash, convert_earlier_layout, experiment_files,
                                            load_scenario, loads_scenario, names_in, override, scenario_runs,
                                            variants)

DESIRED = "desired: {bias: [0.0, 0.0, 0.0]}\n"     # every run needs a target (the arm's 3 joints)


def test_every_shipped_scenario_loads():
    files = experiment_files()
    assert "joint_direct" in files
    for name, path in files.items():
        scn = load_scenario(path)
        assert scn.name == name
        assert scn.figures
    load_scenario(EXPERIMENTS_DIR / "examples" / "ur10_joint_direct.yaml")


def test_paper_values_of_joint_direct():
    scn = load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml")
    g = scn.gains
    assert (scn.schedule.period, g.alpha_bar, g.Lambda, g.Gamma_d, g.Lambda_I) == (0.02, 2.0, [0.5], [0.5], [100.0])
    assert scn.robot.vendor.K_P == [30.0] and scn.robot.vendor.K_I == [15.0]
    assert scn.robot.motor_gain == [60.0, 30.0, 10.0]


@pytest.mark.parametrize("text, field", [
    ("name: x\nbogus: 1", "'bogus'"),
    ("name: x\ngains: {Lambda: hello}", "gains.Lambda must be 1 or 3 finite numbers > 0, got 'hello'"),
    ("name: x\nschedule: {period: fast}", "schedule.period must be a finite number > 0, got 'fast'"),
    ("name: x\nlaw: {robust: {kappa: []}}", r"law.robust.kappa must be a finite number >= 1, got \[\]"),
    ("name: x\nrobot: {vendor: {K_PP: [1]}}", "'robot.vendor.K_PP'"),
    ("name: x\nkinematic_baseline: 3", "kinematic_baseline must be true or false, got 3"),
    ("name: x\nrobot: [1, 2]", "robot"),
    ("name: x\naliases: {a: 3}", "aliases.a"),
])
def test_bad_fields_are_named(text, field):
    with pytest.raises(ValueError, match=field):
        loads_scenario(text)


def test_a_file_of_the_earlier_layout_is_refused_saying_where_its_fields_went():
    """One flat ``gains`` (the schedule, the law and its settings, the
    diagnostics among the paper's gains), flat ``retuned`` and
    ``extra_runs.X.gains``: one line naming every field that moved."""
    with pytest.raises(ValueError) as e:
        loads_scenario("""
name: old
gains: {period: 0.2, period_jitter: 0.1, tick_grid: 0.005, Lambda: [0.5], law: robust, e_mod: 0.5}
retuned: {Lambda: [0.01], period: 0.02, reason: old}
extra_runs:
  x: {ideal_inner_loop: true, gains: {law_substeps: 40, Gamma_d: [0.1]}}
""", source="old.yaml")
    assert str(e.value) == (
        "old.yaml: the controller's fields are in sections gains, law, schedule and diagnostics now "
        "(docs/scenarios.md); move gains.period to schedule.period, gains.period_jitter to schedule.jitter, "
        "gains.tick_grid to schedule.grid, gains.law to law.type, gains.e_mod to law.robust.e_mod, "
        "retuned.Lambda to retuned.gains.Lambda, retuned.period to retuned.schedule.period, "
        "extra_runs.x.gains.law_substeps to extra_runs.x.schedule.adaptation_period (the period / N), "
        "extra_runs.x.ideal_inner_loop to extra_runs.x.robot.ideal_inner_loop (dynmod convert FILE makes "
        "every move)")


def test_a_moved_field_among_the_retuned_gains_is_refused_saying_where_it_went():
    """``retuned.gains`` holds what ``gains`` holds: a robust setting, the
    schedule or a diagnostic there is named with its place, as under
    ``gains`` and ``extra_runs.X.gains``."""
    with pytest.raises(ValueError) as e:
        loads_scenario("""
name: moved
retuned: {gains: {Lambda: [0.01], e_mod: 2.0, law_integration: exact}, reason: moved}
""", source="moved.yaml")
    assert str(e.value) == (
        "moved.yaml: the controller's fields are in sections gains, law, schedule and diagnostics now "
        "(docs/scenarios.md); move retuned.gains.e_mod to retuned.law.robust.e_mod, "
        "retuned.gains.law_integration to retuned.diagnostics.law_integration (dynmod convert FILE makes "
        "every move)")


EARLIER = Path(__file__).parent / "data" / "earlier_layout_joint_direct.yaml"


def test_convert_gives_the_earlier_file_the_runs_of_its_hand_converted_successor():
    """joint_direct.yaml as it was before the sections (a flat gains, a
    retuned and four diagnostics with their fields among the gains, one of
    them law_substeps) converted: every run of the result is the same
    configuration as the same-named run of the shipped joint_direct.yaml,
    which was converted by hand; the text fields are kept."""
    text = EARLIER.read_text()
    converted, moves = convert_earlier_layout(text, source=str(EARLIER))
    assert len(moves) == 8 and ("gains.period", "schedule.period") in moves
    runs = variants(loads_scenario(converted, source="converted.yaml"))
    shipped = variants(load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml"))
    assert set(runs) == set(shipped)
    for name, run in runs.items():
        assert config_hash(run) == config_hash(shipped[name]), name
    assert runs["joint_direct_paper_gains_substeps"].schedule.adaptation_period == 0.02 / 40
    assert loads_scenario(converted).retuned.reason == yaml.safe_load(text)["retuned"]["reason"]
    assert convert_earlier_layout(converted) == (None, [])           # the current layout: nothing to do


def test_convert_takes_law_substeps_from_the_period_of_its_run_and_renames_held_joints():
    """law_substeps N becomes the period of its own run (the extra run's, the
    retuned one's, the file's or the default 20 ms) over N; N = 1 is the
    one-rate loop (no adaptation period; 0 in an extra run, which would
    otherwise take its main run's); robot.held_joints is robot.hold; a move
    onto a field given already is refused."""
    converted, _ = convert_earlier_layout(DESIRED + """
name: old
robot: {held_joints: {j3: 0.5}}
gains: {period: 0.01, law_substeps: 4, Lambda: [0.5]}
extra_runs:
  own: {gains: {period: 0.04, law_substeps: 8}}
  main: {gains: {law_substeps: 2}}
  one: {gains: {law_substeps: 1}}
  paper_gains: {ideal_inner_loop: true}
""")
    data = yaml.safe_load(converted)
    assert data["robot"] == {"hold": {"j3": 0.5}} and data["gains"] == {"Lambda": [0.5]}
    assert data["schedule"] == {"period": 0.01, "adaptation_period": 0.01 / 4}
    assert data["extra_runs"]["own"]["schedule"] == {"period": 0.04, "adaptation_period": 0.04 / 8}
    assert data["extra_runs"]["main"]["schedule"] == {"adaptation_period": 0.01 / 2}
    assert data["extra_runs"]["one"]["schedule"] == {"adaptation_period": 0.0}
    converted, _ = convert_earlier_layout(DESIRED + "name: old\ngains: {period: 0.02, law_substeps: 10}\n"
                                          "extra_runs:\n  one: {gains: {law_substeps: 1}}\n")
    runs = variants(loads_scenario(converted, source="new.yaml"))
    assert runs["old"].schedule.adaptation_period == 0.002 and runs["old_one"].schedule.adaptation_period == 0.0
    assert data["extra_runs"]["paper_gains"] == {"robot": {"ideal_inner_loop": True}}      # its own move
    converted, _ = convert_earlier_layout("name: old\ngains: {law_substeps: 4}\n")
    assert yaml.safe_load(converted)["schedule"] == {"adaptation_period": ScheduleConfig().period / 4}
    with pytest.raises(ValueError, match="old.yaml: cannot move a field to schedule.period: it is given already"):
        convert_earlier_layout("name: old\ngains: {period: 0.01}\nschedule: {period: 0.02}\n", source="old.yaml")


def test_an_extra_run_is_its_main_run_with_the_changes_it_names():
    """Every section can change in an extra run; unset fields keep the main
    run's values (the retuned gains too), and the source is untouched."""
    scn = loads_scenario(DESIRED + """
name: x
gains: {Lambda: [0.5], Gamma_d: [0.5]}
schedule: {period: 0.02}
retuned: {gains: {Lambda: [0.01]}}
extra_runs:
  diag:
    gains: {Gamma_d: [0.2]}
    law: {type: robust, robust: {kappa: 2.0}}
    schedule: {jitter: 0.1, jitter_seed: 4}
    diagnostics: {law_integration: exact}
    robot: {ideal_inner_loop: false, vendor: {K_P: [20.0]}}
""")
    run = variants(scn)["x_diag"]
    assert run.gains.Lambda == [0.01] and run.gains.Gamma_d == [0.2]
    assert run.law.type == "robust" and run.law.robust.kappa == 2.0 and run.law.robust.e_mod == 1.5
    assert (run.schedule.period, run.schedule.jitter, run.schedule.jitter_seed) == (0.02, 0.1, 4)
    assert run.diagnostics.law_integration == "exact" and run.schedule.adaptation_period == 0.0
    assert run.robot.vendor.K_P == [20.0] and run.robot.vendor.K_I == [15.0]
    assert scn.gains.Gamma_d == [0.5] and scn.law.type == "paper" and scn.robot.vendor.K_P == [30.0]


def test_malformed_yaml_is_a_clear_error():
    with pytest.raises(ValueError, match="malformed YAML"):
        loads_scenario("name: [1, 2")


def test_six_runs_derived_from_one_file():
    scn = loads_scenario(DESIRED + """
name: demo
gains: {Lambda: [0.5], Gamma_d: [0.5]}
schedule: {period: 0.02}
retuned: {gains: {Lambda: [0.01]}, reason: test}
fast_period: 0.002
""")
    runs = variants(scn)
    assert list(runs) == ["demo", "demo_kinematic", "demo_paper_gains", "demo_fast", "demo_robust",
                          "demo_multirate"]
    assert runs["demo"].gains.Lambda == [0.01] and runs["demo"].gains.Gamma_d == [0.5]
    assert runs["demo_kinematic"].kinematic_baseline and runs["demo_kinematic"].gains.Lambda == [0.01]
    assert runs["demo_paper_gains"].gains.Lambda == [0.5] and runs["demo_paper_gains"].schedule.period == 0.02
    assert runs["demo_fast"].gains.Lambda == [0.5] and runs["demo_fast"].schedule.period == 0.002
    robust = runs["demo_robust"]          # the paper's gains and period, the robust law
    assert robust.law.type == "robust" and robust.gains.Lambda == [0.5] and robust.schedule.period == 0.02
    multirate = runs["demo_multirate"]    # the same as a two-rate loop: the laws every 2 ms
    assert multirate.law.type == "robust" and multirate.gains.Lambda == [0.5]
    assert (multirate.schedule.period, multirate.schedule.adaptation_period) == (0.02, 0.002)
    assert all(runs[r].law.type == "paper" for r in runs if r not in ("demo_robust", "demo_multirate"))
    assert all(runs[r].schedule.adaptation_period == 0.0 for r in runs if r != "demo_multirate")
    assert not runs["demo"].kinematic_baseline
    assert scn.gains.Lambda == [0.5]          # the source scenario is untouched


@pytest.mark.parametrize("schedule, fast, multirate", [
    # (period, adaptation period, grid) of NAME_fast (2 ms) and NAME_multirate (2 ms adaptation)
    ("{period: 0.02, adaptation_period: 0.02}", (0.002, 0.0, 0.0), (0.02, 0.002, 0.0)),    # one rate
    ("{period: 0.02, adaptation_period: 0.004}", (0.002, 0.0, 0.0), (0.02, 0.002, 0.0)),   # slower than 2 ms
    ("{period: 0.02, adaptation_period: 0.001}", (0.002, 0.001, 0.0), (0.02, 0.002, 0.0)),  # divides 2 ms: kept
    ("{period: 0.02, jitter: 0.1, grid: 0.0005}", (0.002, 0.0, 0.0), (0.02, 0.002, 0.0)),   # 0.2 ms of jitter
    ("{period: 0.02, jitter: 0.5, grid: 0.0005}", (0.002, 0.0, 0.0005), (0.02, 0.002, 0.0)),  # 1 ms: kept
    ("{period: 0.02, jitter: 0.5, grid: 0.004}", (0.002, 0.0, 0.0), (0.02, 0.002, 0.004)),   # 2 x 2 ms: kept
    ("{period: 0.001}", (0.002, 0.0, 0.0), (0.001, 0.0, 0.0)),       # adaptation above the period: one rate
    # an adaptation period below the fast period that does not divide it: one rate there
    ("{period: 0.01, adaptation_period: 0.002}\nfast_period: 0.003", (0.003, 0.0, 0.0), (0.01, 0.002, 0.0)),
    # with jitter, the grid's default (the adaptation period) too coarse at the fast period: both defaults
    ("{period: 0.01, jitter: 0.2, adaptation_period: 0.002}\nfast_period: 0.005", (0.005, 0.0, 0.0),
     (0.01, 0.002, 0.0)),
    # a grid a hair off the adaptation period (TickSchedule's tolerance): the default
    ("{period: 0.01, jitter: 0.3, grid: 0.0020000002}", (0.002, 0.0, 0.0), (0.01, 0.002, 0.0)),
])
def test_a_schedule_that_fits_the_files_period_fits_its_variants(schedule, fast, multirate):
    """NAME_fast changes the period, NAME_multirate the adaptation period; an
    adaptation period or a grid that no longer fits takes its default, the
    file's own runs keep the file's schedule, and the variants run (each
    variant's schedule is one TickSchedule takes)."""
    from dynmod_drake.harness.runner import run
    text = DESIRED + f"name: demo\ngains: {{Lambda: [0.5], Gamma_d: [0.5]}}\nschedule: {schedule}\n"
    runs = variants(loads_scenario(text))
    for name, expected in (("demo_fast", fast), ("demo_multirate", multirate)):
        s = runs[name].schedule
        assert (s.period, s.adaptation_period, s.grid) == expected, name
        assert s.jitter == loads_scenario(text).schedule.jitter
    assert runs["demo"].schedule == runs["demo_paper_gains"].schedule == loads_scenario(text).schedule
    for name in ("demo_fast", "demo_multirate"):
        runs[name].duration = 0.03
        assert not run(runs[name]).metrics["diverged"]


def test_the_names_of_a_files_runs_read_from_its_document_are_those_of_its_runs(tmp_path, monkeypatch):
    """names_in (what the command line finds the runs in) against the loaded
    files (variants), for every shipped file; an odd document is loaded whole,
    which refuses it; naming one run loads only the file that holds it."""
    from conftest import example_robot_data
    monkeypatch.setenv("EXAMPLE_ROBOT_DATA", str(example_robot_data()))     # (the Panda example's model)
    files = [*experiment_files().values(), *sorted((EXPERIMENTS_DIR / "examples").glob("*.yaml"))]
    for path in files:
        scn = load_scenario(path)
        assert names_in(path) == (scn.name, list(scenario_runs(path)), scn.aliases), path
    assert any(load_scenario(p).extra_runs for p in files) and any(load_scenario(p).aliases for p in files)
    for text in ("", "name: ''\n", "name: x\nextra_runs: {b: {duration: 1.0}, a: {duration: 2.0}}\n"):
        (tmp_path / "mine.yaml").write_text(DESIRED + text)        # no name, an empty one: the file's stem
        scn = load_scenario(tmp_path / "mine.yaml")
        assert names_in(tmp_path / "mine.yaml") == (scn.name, list(scenario_runs(tmp_path / "mine.yaml")), {})
    for text, match in (("name: [x]\n", "name"),                                      # not a name
                        ("name: x\naliases: {x_kinematic: x}\n", "aliases.x_kinematic"),   # an alias is a run
                        ("name: x\nextra_runs: {fast: {duration: 1.0}}\n", "taken"),    # x_fast is one of six
                        ("name: ~\n", "name"), ("name: x\naliases: ~\n", "aliases")):     # null: not the default
        (tmp_path / "odd.yaml").write_text(DESIRED + text)
        with pytest.raises(ValueError, match=match):
            names_in(tmp_path / "odd.yaml")
    from dynmod_drake.app.cli import _resolve
    monkeypatch.setattr(scenarios, "_LOADED", {})
    assert _resolve(["joint_direct_fast"]) == [(EXPERIMENTS_DIR / "joint_direct.yaml", ["joint_direct_fast"])]
    assert scenarios._LOADED == {}
    [(path, runs)] = _resolve(["ur10_tracking", "ur10_tracking_long"])     # its default runs, and one more
    assert path.name == "ur10_tracking.yaml" and runs[-1] == "ur10_tracking_long" and len(runs) > 6
    assert [Path(key[0]).name for key in scenarios._LOADED] == ["ur10_tracking.yaml"]


def test_aliases_must_name_a_run():
    assert "ur10_kinematic" in load_scenario(EXPERIMENTS_DIR / "ur10_tracking.yaml").aliases
    for target in ("x_nope", "x"):
        with pytest.raises(ValueError, match="aliases.x_kinematic"):      # when the file is read
            loads_scenario(DESIRED + f"name: x\naliases: {{x_kinematic: {target}}}\n")
    assert variants(loads_scenario(DESIRED + "name: x\naliases: {fig: x_kinematic}\n"))


def test_extra_run_duration_and_start_holding():
    runs = variants(loads_scenario(DESIRED + """
name: x
duration: 20.0
robot: {start_holding: true}
extra_runs:
  long: {duration: 120.0}
  same: {kinematic_baseline: true}
"""))
    assert runs["x_long"].duration == 120.0 and runs["x_same"].duration == 20.0 and runs["x"].duration == 20.0
    assert all(r.robot.start_holding for r in runs.values())
    assert not loads_scenario(DESIRED + "name: x\n").robot.start_holding       # the paper's simulations: off
    with pytest.raises(ValueError, match="extra_runs.bad.duration"):
        loads_scenario(DESIRED + "name: x\nextra_runs: {bad: {duration: -1.0}}\n")
    with pytest.raises(ValueError, match="extra_runs.bad.duration"):
        loads_scenario(DESIRED + "name: x\nextra_runs: {bad: {duration: .nan}}\n")
    with pytest.raises(ValueError, match="start_holding"):        # when the file is read, not at the build
        loads_scenario(DESIRED + """
name: x
robot: {start_holding: true, flexible: {stiffness: [10000.0]}}
""")


def test_on_demand_extra_runs_are_run_by_name_only():
    from dynmod_drake.harness.scenarios import default_runs
    scn = loads_scenario(DESIRED + """
name: demo
extra_runs:
  long: {duration: 100.0, on_demand: true}
  short: {duration: 2.0}
""")
    assert "demo_long" in variants(scn) and variants(scn)["demo_long"].duration == 100.0
    assert "demo_long" not in default_runs(scn) and "demo_short" in default_runs(scn)
    ur10 = load_scenario(EXPERIMENTS_DIR / "ur10_tracking.yaml")
    long_runs = [r for r in variants(ur10) if "1800s" in r or "600s" in r]   # and the section-5 diagnostics
    pairs = {f"ur10_tracking_{k}" for k in ("1800s", "kinematic_1800s", "1800s_periodic", "kinematic_1800s_periodic")}
    assert pairs <= set(long_runs) and not set(long_runs) & set(default_runs(ur10))
    assert variants(ur10)["ur10_tracking_1800s"].law.type == "robust"


def test_the_layout_of_docs_scenarios_md_loads():
    """The example of docs/scenarios.md is a valid scenario whose runs are
    what the page says."""
    import re
    text = (EXPERIMENTS_DIR.parent / "docs" / "scenarios.md").read_text()
    scn = loads_scenario(re.search(r"```yaml\n(.*?)```", text, re.S).group(1))
    runs = variants(scn)
    assert runs["joint_direct"].gains.Lambda == [0.01] and runs["joint_direct_paper_gains"].gains.Lambda == [0.5]
    assert runs["joint_direct_paper_gains_exact"].diagnostics.law_integration == "exact"
    assert runs["joint_direct_robust"].law.type == "robust" and runs["joint_direct_fast"].schedule.period == 0.002


def test_an_extra_run_includes_a_file_of_changes_under_its_own(tmp_path):
    """``include``: the changes of a YAML file (data written by a command),
    merged under the run's own when the scenario is loaded; a missing file
    or one that is not a mapping is refused naming the field."""
    (tmp_path / "estimates.yaml").write_text("gains: {w0: [0.1, 0.2, 0.3], Lambda: [0.7]}\n")
    text = DESIRED + """
name: x
extra_runs:
  oracle:
    include: estimates.yaml
    gains: {Lambda: [0.9]}
    diagnostics: {freeze_estimates: true}
"""
    path = tmp_path / "x.yaml"
    path.write_text(text)
    run = variants(load_scenario(path))["x_oracle"]
    assert run.gains.w0 == [0.1, 0.2, 0.3] and run.gains.Lambda == [0.9] and run.diagnostics.freeze_estimates
    (tmp_path / "estimates.yaml").write_text("[1, 2]\n")
    with pytest.raises(ValueError, match="extra_runs.oracle.include: .* must be a mapping of changes"):
        load_scenario(path)
    path.write_text(text.replace("estimates.yaml", "nowhere.yaml"))
    with pytest.raises(ValueError, match="extra_runs.oracle.include: no file 'nowhere.yaml'"):
        load_scenario(path)


def test_a_field_an_include_file_gives_wrong_is_refused_naming_that_file(tmp_path):
    """Where the user must look: a field of the included changes that is unknown or not allowed names
    the include file; another error of the run says the run takes changes from it; a field of the
    run's own (also one that overrides the file's) does not name it."""
    text = DESIRED + "\nname: x\nextra_runs:\n  oracle:\n    include: changes.yaml\n"
    path = tmp_path / "x.yaml"
    path.write_text(text)
    file = tmp_path / "changes.yaml"
    for changes, message, note in (
            ("gains: {Lambdaa: [0.1]}", "unknown field 'extra_runs.oracle.gains.Lambdaa'", "from"),
            ("gains: {Lambda: [-1.0]}", "extra_runs.oracle.gains.Lambda must be", "from"),
            ("schedule: {adaptation_period: 0.003}", "(in the run x_oracle)", "the run takes changes from")):
        file.write_text(changes + "\n")
        with pytest.raises(ValueError) as refused:
            load_scenario(path)
        assert message in str(refused.value), str(refused.value)
        assert str(refused.value).endswith(f" ({note} extra_runs.oracle.include: {file})"), str(refused.value)
    file.write_text("gains: {Lambda: [0.5]}\n")
    for own in ("    gains: {Lambda: [-1.0]}\n", "    gains: 3\n"):       # the run's own, over the file's
        path.write_text(text + own)
        with pytest.raises(ValueError) as refused:
            load_scenario(path)
        assert "extra_runs.oracle.gains" in str(refused.value) and "changes.yaml" not in str(refused.value)


def test_the_oracle_estimates_are_written_from_the_best_circle(tmp_path):
    """experiments/oracle_estimates.py: the estimates of the robust run at
    the last log sample of the circle (from --start on) where its RMS error
    is the smallest fraction of the kinematic run's; the file it writes is
    what the oracle runs of ur10_tracking include."""
    import importlib.util
    import json
    spec = importlib.util.spec_from_file_location("oracle", EXPERIMENTS_DIR / "oracle_estimates.py")
    oracle = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(oracle)
    P = 2 * np.pi
    rms = {"ur10_tracking_1800s": [0.1, 0.5, 0.9, 0.6], "ur10_tracking_kinematic_1800s": [1.0, 1.0, 1.0, 1.0]}
    for name, per_circle in rms.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "metrics.json").write_text(json.dumps({"rms_error_per_period": per_circle}))
    t = np.arange(0.0, 4 * P, 0.02)
    log = {"t": t, "w_hat": np.c_[t, t, t], "a_d_hat": np.c_[t, -t], "w_I_hat": np.c_[t, t, t],
           "w_P_hat": np.c_[t, t, t]}
    np.savez(tmp_path / "ur10_tracking_1800s" / "log.npz", **log)
    out = tmp_path / "estimates.yaml"
    oracle.main([str(tmp_path), "--start", str(P), "--out", str(out)])   # circle 0 is before the start
    last = t[t < 2 * P][-1]                  # the best circle from P on is circle 1, [P, 2P)
    changes = yaml.safe_load(out.read_text())["gains"]
    assert changes == {"w0": [last] * 3, "a_d0": [last, -last], "w_I0": [last] * 3, "w_P0": [last] * 3}
    shipped = yaml.safe_load((EXPERIMENTS_DIR / "data" / "ur10_oracle_estimates.yaml").read_text())
    assert sorted(shipped["gains"]) == sorted(changes)
    ur10 = variants(load_scenario(EXPERIMENTS_DIR / "ur10_tracking.yaml"))
    for name in ("ur10_tracking_oracle_600s", "ur10_tracking_oracle_600s_periodic"):
        assert ur10[name].gains.w0 == shipped["gains"]["w0"] and ur10[name].diagnostics.freeze_estimates


def test_one_identity_of_a_run_for_every_store():
    """config_hash: what makes the run (its gains, schedule, duration, ...),
    not its texts nor the file's other runs; a map cell's config is that of
    its resolved run."""
    from dynmod_drake.harness.scenarios import config_hash
    from dynmod_drake.studies.sweep import cell_config, cell_scenario
    text = (EXPERIMENTS_DIR / "joint_direct.yaml").read_text()
    base = variants(loads_scenario(text))["joint_direct"]
    edited = text.replace("Diagnostic (a): the paper's gains", "Another text") + \
        "  another: {duration: 3.0}\n"
    same = variants(loads_scenario(edited))["joint_direct"]
    assert config_hash(same) == config_hash(base)
    other = override(base, {"gains": {"Gamma_d": [0.4]}})
    assert config_hash(other) != config_hash(base)
    cell = {"scenario_yaml": text, "variant": "joint_direct", "set": {"schedule.period": 0.01}, "scale": {},
            "id": "c"}
    assert cell_config(text, "joint_direct", {"schedule.period": 0.01}) == "cfg-" + config_hash(cell_scenario(cell))
    assert cell_config(text, "joint_direct", {"schedule.period": 0.01}) != cell_config(text, "joint_direct")
    assert cell_config(text, "joint_direct", {"gains.nothing": 1.0}).startswith("cfg-unresolved-")


def test_a_model_file_beside_the_scenario_is_found_from_any_working_directory(tmp_path, monkeypatch):
    """robot.model and robot.packages given by a relative path are taken
    from the scenario file's folder when they are there (as an extra run's
    include); a path that is not there keeps its meaning (the working
    directory, then the project's models/)."""
    import shutil
    own = tmp_path / "my_robot"
    (own / "urdf").mkdir(parents=True)
    shutil.copy(Path(__file__).parent / "data" / "two_link.urdf", own / "urdf" / "arm2.urdf")
    shutil.copy(Path(__file__).parent / "data" / "two_link.urdf", own / "urdf" / "arm2b.urdf")
    path = own / "arm2.yaml"
    path.write_text("name: arm2\nq0: [0.1, 0.1]\nrobot:\n  model: urdf/arm2.urdf\n  packages: {mine: .}\n"
                    "  vendor: {type: pi_velocity, bandwidth: 5.0}\n"
                    "extra_runs:\n  other: {robot: {model: urdf/arm2b.urdf, packages: {theirs: urdf}}}\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    scn = scenarios.load_scenario(path)
    assert scn.robot.model == str((own / "urdf" / "arm2.urdf").resolve())
    assert scn.robot.packages == {"mine": str(own.resolve())}
    other = scenarios.variants(scn)["arm2_other"].robot          # an extra run's own model, too
    assert other.model == str((own / "urdf" / "arm2b.urdf").resolve())
    assert other.packages == {"mine": str(own.resolve()), "theirs": str((own / "urdf").resolve())}
    assert scenarios.load_scenario(EXPERIMENTS_DIR / "joint_direct.yaml").robot.model == "models/arm3.sdf"


def test_an_own_model_without_q0_starts_at_zero_and_without_a_motor_gain_is_told_what_to_give(tmp_path):
    """The paper arm's defaults do not pass for another model's: q0 left out
    is the model's zero configuration (its own number of joints), and the
    motor gain left out (with hand-given vendor gains) is refused saying it
    was not given and what to give."""
    model = str(Path(__file__).parent / "data" / "two_link.urdf")
    path = tmp_path / "arm2.yaml"
    path.write_text(f"name: arm2\nrobot:\n  model: {model}\n  vendor: {{type: pi_velocity, bandwidth: 5.0}}\n")
    assert scenarios.load_scenario(path).q0 == [0.0, 0.0]
    path.write_text(f"name: arm2\nq0: [0.1, 0.1]\nrobot:\n  model: {model}\n")
    with pytest.raises(scenarios.InputError, match=r"robot.motor_gain is not given and its default, the paper "
                                                   r"arm's \[60.0, 30.0, 10.0\], does not fit the 2 joints"):
        scenarios.load_scenario(path)


def test_a_scenario_pickles_with_its_simulator_config(tmp_path):
    """A Scenario goes to another process (multiprocessing, Dask) whole: Drake's SimulatorConfig
    in it did not pickle. Round trip here and into a fresh interpreter."""
    import pickle
    import subprocess
    import sys
    from dynmod_drake.harness.scenarios import config_hash
    scn = load_scenario(EXPERIMENTS_DIR / "flexible_stiff.yaml")
    assert scn.simulator.max_step_size != 0.0005            # not the default: the file's own
    back = pickle.loads(pickle.dumps(scn))
    assert config_hash(back) == config_hash(scn)
    assert back.simulator.max_step_size == scn.simulator.max_step_size
    assert back.simulator.integration_scheme == scn.simulator.integration_scheme
    out = subprocess.run([sys.executable, "-c", "import pickle, sys; s = pickle.load(sys.stdin.buffer); "
                          "print(s.simulator.integration_scheme, repr(s.simulator.max_step_size))"],
                         input=pickle.dumps(scn), capture_output=True, check=True).stdout.decode().split()
    assert out == [scn.simulator.integration_scheme, repr(scn.simulator.max_step_size)]
