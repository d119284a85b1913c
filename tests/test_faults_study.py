"""``dynmod faults`` (studies/faults.py): its levels, its table and figures
on a cut-down study, and the report section."""
import dataclasses

import pytest

from dynmod_drake.harness.engine import Task
from dynmod_drake.harness.scenarios import FaultConfig, variants, load_scenario, EXPERIMENTS_DIR
from dynmod_drake.studies import faults


@pytest.mark.parametrize("experiment", faults.EXPERIMENTS)
def test_every_fault_has_three_increasing_levels_of_valid_fields(experiment):
    scn = variants(load_scenario(EXPERIMENTS_DIR / f"{experiment}.yaml"))[experiment]
    levels = faults.fault_levels(scn)
    expected = {"joint_position_noise", "joint_velocity_noise", "encoder_quantization", "drop_probability",
                "drop_burst", "command_delay", "missed_ticks", "payload", "controller_model"}
    if scn.controller == "observer_tracking":
        expected |= {"task_noise", "task_delay"}
    assert set(levels) == expected
    for name, three in levels.items():
        assert len(three) == 3
        configs = [dataclasses.replace(FaultConfig(), **fields) for fields in three]
        assert all(c.any() for c in configs)
        severity = [sum(abs(v - getattr(FaultConfig(), k)) for k, v in f.items() if k not in ("drop_burst",))
                    for f in three]
        assert severity == sorted(severity) and len(set(severity)) == 3, name
        # each level's run builds (e.g. a command delay below the outer period)
        s = faults.scenario(experiment, "paper", three[-1], 1.0)
        assert s.faults.seed == faults.SEED


def test_survived_and_the_table_from_made_up_rows():
    table = []
    for level, diverged in ((1, False), (2, True), (3, False)):
        for c in faults.CONTROLLERS:
            table.append({"experiment": "x", "fault": "f", "level": level, "setting": f"f {level}",
                          "controller": c, "diverged": diverged and c == "paper", "diverged_at": 1.0,
                          "late_rms": None if diverged and c == "paper" else 0.5, "units": "m",
                          "ratio_to_kinematic": None if c == "kinematic" else 1.0, "error": ""})
    s = faults.survived(table)
    assert s[("x", "paper")] == {"f": 1} and s[("x", "kinematic")] == {"f": 3}
    md = faults.markdown_table(table)
    assert len(md) == 2 + 3 and "diverged at 1 s" in md[3]
    clean = [dict(r, fault="none", level=0, setting="") for r in table if r["level"] == 1]
    compact = faults.compact_table(clean + table)
    assert compact[2] == "| x | f | 1.00 / 1.00 (0.5) | 1.00 / 1.00 (0.5) | D / 1.00 (0.5) | 1.00 / 1.00 (0.5) |"


def test_a_cut_down_study_writes_its_table_figure_and_report_section(tmp_path, monkeypatch):
    monkeypatch.setattr(faults, "fault_levels", lambda scn: {"drop_probability": [dict(drop_probability=0.5)]})
    table = faults.run_faults(tmp_path, jobs=1, experiments=("joint_direct",),
                              durations={"joint_direct": 0.5}, progress=False)
    assert len(table) == 2 * 3 and not any(r["error"] for r in table)
    assert (tmp_path / "faults" / "faults.csv").is_file()
    assert (tmp_path / "faults" / "drop_probability.png").stat().st_size > 1000
    kin = {r["fault"]: r["late_rms"] for r in table if r["controller"] == "kinematic"}
    for r in table:
        if r["controller"] != "kinematic" and r["late_rms"] is not None:
            assert r["ratio_to_kinematic"] == pytest.approx(r["late_rms"] / kin[r["fault"]])
    section = "\n".join(faults.report_section(tmp_path))
    assert "## Faults" in section and "faults/drop_probability.png" in section
    assert faults.report_section(tmp_path / "nothing") == []


def test_the_runs_differ_only_by_controller_and_fault():
    fields = dict(drop_probability=0.2)
    runs = {c: faults.scenario("ur10_tracking", c, fields, 3.0) for c in faults.CONTROLLERS}
    assert runs["kinematic"].kinematic_baseline and not runs["paper"].kinematic_baseline
    assert runs["robust"].law.type == "robust" and runs["paper"].law.type == "paper"
    assert all(r.faults == runs["paper"].faults and r.duration == 3.0 for r in runs.values())
    tasks = faults.tasks(("joint_direct",), {"joint_direct": 1.0})
    assert len({t.key for t in tasks}) == len(tasks) and all(isinstance(t, Task) for t in tasks)


def test_the_cli_runs_the_study_and_writes_the_report(tmp_path, monkeypatch, capsys):
    from dynmod_drake.app import cli
    seen = {}

    def fake(out, **kw):
        seen.update(kw, out=out)
        return [{"experiment": "x", "fault": "f", "level": 1, "controller": c, "diverged": False, "error": ""}
                for c in faults.CONTROLLERS]
    monkeypatch.setattr(faults, "run_faults", fake)
    assert cli.main(["faults", "--out", str(tmp_path), "--jobs", "1", "--quick"]) == 0
    assert seen["jobs"] == 1 and seen["durations"] == {e: 2.0 for e in faults.EXPERIMENTS}
    assert "x, paper: highest level survived: f 1" in capsys.readouterr().out
    assert (tmp_path / "report.md").is_file()


@pytest.mark.slow
def test_ctrl_c_keeps_the_finished_runs_and_resume_runs_only_the_rest(tmp_path, monkeypatch, capsys):
    from dynmod_drake.app import cli
    monkeypatch.setattr(faults, "fault_levels", lambda scn: {"drop_probability": [dict(drop_probability=0.5)]})
    calls = []

    def fake(experiment, controller, fields, duration):
        calls.append((controller, bool(fields)))
        if len(calls) == 3 and not calls_resumed:
            raise KeyboardInterrupt
        return {"diverged": False, "diverged_at": None, "late_rms": 1.0 + len(calls), "units": "deg",
                "t": [0.0, 1.0], "e": [1.0, 0.5]}
    calls_resumed = False
    monkeypatch.setattr(faults, "_run", fake)
    assert cli.main(["faults", "--out", str(tmp_path), "--jobs", "1", "--quick"]) == 130
    err = capsys.readouterr().err
    runs = tmp_path / "faults" / "runs"
    assert (f"dynmod: interrupted; 2 of 18 runs finished and kept in {runs} "
            f"({tmp_path / 'faults' / 'faults.csv'} written from them; run again with --resume to go on)") in err
    table = faults._read(tmp_path)
    assert len(table) == 18 and sum(r["error"] == faults.NOT_FINISHED for r in table) == 16
    assert len(list(runs.glob("*.json"))) == 2
    assert not list((tmp_path / "faults").glob("*.png"))     # the figures wait for the whole study
    calls.clear()
    calls_resumed = True
    assert cli.main(["faults", "--out", str(tmp_path), "--jobs", "1", "--quick", "--resume"]) == 0
    assert len(calls) == 16                       # the 2 kept runs were not run again
    table = faults._read(tmp_path)
    assert len(table) == 18 and not any(r["error"] for r in table)
    assert (tmp_path / "faults" / "drop_probability.png").is_file()
