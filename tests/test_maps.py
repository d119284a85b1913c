"""The maps (``dynmod map``): the sweep engine on Dask and the quick maps."""
import csv
import json

import pytest

from dynmod_drake.harness import engine

from dynmod_drake.studies import maps
from dynmod_drake.app.cli import main
from dynmod_drake.app.report import write_maps_section, write_report
from dynmod_drake.harness.scenarios import load_scenario, variants
from dynmod_drake.version import code_version
from dynmod_drake.studies.sweep import apply_overrides, make_cell, read_csv, run_cell, run_sweep


@pytest.fixture(scope="module")
def eng():
    with engine.start(2) as e:       # LocalCluster on 127.0.0.1, processes=True
        yield e


@pytest.fixture(scope="module")
def quick_outer(eng, tmp_path_factory):
    out = tmp_path_factory.mktemp("maps")
    summary, stats = maps.run_map("outer_rate", out, quick=True, engine=eng, progress=False)
    return out, summary, stats


def _rows(out, name):
    return read_csv(out / "maps" / f"{name}.csv")


def _by(rows, *keys):
    return {tuple(r[k] for k in keys): r for r in rows}


def test_apply_overrides_sets_and_scales():
    scn = variants(load_scenario(maps.SCENARIO_FILE))["joint_direct"]
    new = apply_overrides(scn, {"schedule.period": 0.005, "simulator.max_step_size": 0.00025, "duration": 3.0},
                          {"gains.Lambda": 2.0, "robot.vendor.K_P": [1.0, 2.0, 0.5],
                           "robot.motor_gain": [2.0, 1.0, 1.0]})
    assert new.schedule.period == 0.005 and new.duration == 3.0
    assert new.simulator.max_step_size == 0.00025
    assert new.gains.Lambda == [pytest.approx(0.02)]
    assert new.robot.vendor.K_P == [30.0, 60.0, 15.0]
    assert new.robot.motor_gain == [120.0, 30.0, 10.0]
    assert scn.schedule.period == 0.02 and scn.robot.vendor.K_P == [30.0]    # the original is untouched
    with pytest.raises(ValueError, match="no_such"):
        apply_overrides(scn, {"gains.no_such": 1.0})
    with pytest.raises(ValueError, match="no field 'period' in Gains; a run's period is robot.vendor.period or "
                                         "schedule.period$"):
        apply_overrides(scn, {"gains.period": 0.01})
    with pytest.raises(ValueError, match=r"gains.law_substeps of the earlier layout is schedule.adaptation_period"):
        apply_overrides(scn, {"gains.law_substeps": 2})
    with pytest.raises(ValueError, match="cannot scale"):
        apply_overrides(scn, scale={"controller": 2.0})


def test_a_failing_cell_is_a_row_not_an_exception():
    cell = make_cell("test", {"case": "bad"}, scenario_yaml=maps.scenario_yaml(),
                     variant="joint_direct", set={"gains.no_such_gain": 1.0})
    row = run_cell(cell)
    assert row["status"] == "failed" and "no_such_gain" in row["error"]
    assert row["id"] == cell["id"] and row["case"] == "bad"


@pytest.mark.slow
def test_quick_outer_rate_map(quick_outer):
    out, summary, stats = quick_outer
    cells = maps.outer_rate_cells(quick=True)
    rows = _rows(out, "outer_rate")
    assert stats["executed"] == len(cells) and stats["skipped"] == 0
    assert len(rows) == len(cells) and {r["id"] for r in rows} == {c["id"] for c in cells}
    statuses = {r["status"] for r in rows}
    assert {"converged", "diverged"} <= statuses and "failed" not in statuses
    grid = _by([r for r in rows if r["law"] == "paper"], "period", "gain_scale")
    # docs/sampled_data.md: the paper's gains diverge at 20 ms and converge at 2 ms
    assert grid[(0.02, 1.0)]["status"] == "diverged"
    assert grid[(0.002, 1.0)]["status"] == "converged"
    # and the index predicts the outcome: every cell whose predicted T Lambda tau^2 is far
    # below 2 converges, every cell where it is far above 2 diverges (both kinds are in the map)
    paper = [r for r in rows if r["law"] == "paper"]
    predicted = maps.outer_rate_predictions(paper)
    index = {r["id"]: predicted[r["id"]]["index_max"] for r in paper}
    far_below = [r for r in paper if index[r["id"]] is not None and index[r["id"]] < 0.5]
    far_above = [r for r in paper if index[r["id"]] is not None and index[r["id"]] > 10.0]
    assert far_below and all(r["status"] == "converged" for r in far_below)
    assert far_above and all(r["status"] == "diverged" for r in far_above)
    assert summary["boundary"]["1"]["max_converged_period"] < summary["boundary"]["1"]["min_diverged_period"]
    assert summary["agreement_max_index"] is not None and summary["agreement_max_index"] >= 0.75
    assert (out / "maps" / "outer_rate.png").stat().st_size > 10_000
    assert json.loads((out / "maps" / "outer_rate.json").read_text())["cells"] == len(cells) // 2
    # the second panel: the same cells with the robust law converge, the paper's gains included
    robust = _by([r for r in rows if r["law"] == "robust"], "period", "gain_scale")
    assert set(robust) == set(grid)
    assert all(r["status"] == "converged" for r in robust.values()), \
        {k: r["status"] for k, r in robust.items()}
    assert summary["robust"]["converged"] == summary["robust"]["cells"] == len(robust)


@pytest.mark.slow
def test_resume_skips_finished_cells_and_reruns_missing_ones(quick_outer, eng):
    out, _, _ = quick_outer
    path = out / "maps" / "outer_rate.csv"
    summary, stats = maps.run_map("outer_rate", out, quick=True, resume=True, engine=eng,
                                  progress=False)
    assert stats["executed"] == 0 and stats["skipped"] == len(maps.outer_rate_cells(quick=True))
    # an interrupted sweep: drop two (fast, diverged) rows; a resumed sweep runs just those
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        header, rows = reader.fieldnames, list(reader)
    dropped = [r["id"] for r in rows if r["status"] == "diverged"][:2]
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=header)
        w.writeheader()
        w.writerows(r for r in rows if r["id"] not in dropped)
    _, stats = maps.run_map("outer_rate", out, quick=True, resume=True, engine=eng, progress=False)
    assert stats["executed"] == 2
    after = _rows(out, "outer_rate")
    assert len(after) == len(rows) and {r["id"] for r in after} == {r["id"] for r in rows}
    # a row made by another version of the code is made again
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["code"] for r in rows} == {code_version()}
    rows[0]["code"] = "0.1.0+000000000000"
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=header)
        w.writeheader()
        w.writerows(rows)
    _, stats = maps.run_map("outer_rate", out, quick=True, resume=True, engine=eng, progress=False)
    assert stats["executed"] == 1


@pytest.mark.slow
def test_failed_cell_in_a_sweep_is_recorded(eng, tmp_path, capsys):
    y = maps.scenario_yaml()
    good = make_cell("t", {"case": "good"}, scenario_yaml=y, variant="joint_direct",
                     set={"duration": 0.3})
    bad = make_cell("t", {"case": "bad"}, scenario_yaml=y, variant="joint_direct",
                    set={"robot.vendor.period": -1.0, "duration": 0.3})
    rows, stats = run_sweep([good, bad], tmp_path / "t.csv", param_names=("case",), engine=eng,
                            progress=False)
    assert stats["executed"] == 2 and stats["failed"] == 1
    # and the engine's summary line counts it (a failed cell is a row, not a task's exception)
    assert capsys.readouterr().out.splitlines()[-1].endswith(", 1 failed")
    got = {r["case"]: r for r in read_csv(tmp_path / "t.csv")}
    assert got["good"]["status"] == "converged"
    assert got["bad"]["status"] == "failed" and "period" in got["bad"]["error"]


@pytest.mark.slow
def test_quick_inner_bandwidth_and_vendor_uncertainty(eng, tmp_path):
    s_inner, _ = maps.run_map("inner_bandwidth", tmp_path, quick=True, engine=eng, progress=False)
    rows = _rows(tmp_path, "inner_bandwidth")
    assert len(rows) == len(maps.inner_bandwidth_cells(quick=True))
    grid = _by(rows, "controller", "vendor_speed", "period")
    # at the nominal vendor and 20 ms both converge, the adaptive one far more accurately
    k, a = grid[("kinematic", 1.0, 0.02)], grid[("adaptive", 1.0, 0.02)]
    assert k["status"] == a["status"] == "converged"
    assert a["max_error_last_5s"] < 0.3 * k["max_error_last_5s"]
    # a slower vendor costs the kinematic controller accuracy
    assert grid[("kinematic", 0.2, 0.02)]["max_error_last_5s"] > 2 * k["max_error_last_5s"]
    s_vendor, _ = maps.run_map("vendor_uncertainty", tmp_path, quick=True, engine=eng, progress=False)
    assert s_vendor["draws"] == maps.VENDOR_QUICK_DRAWS
    assert s_vendor["ratio_median"] is not None and s_vendor["ratio_median"] < 1.0
    for name in ("inner_bandwidth", "vendor_uncertainty"):
        assert (tmp_path / "maps" / f"{name}.png").stat().st_size > 10_000
    write_maps_section(tmp_path)
    report = (tmp_path / "report.md").read_text()
    assert "## Maps" in report and "maps/inner_bandwidth.png" in report
    assert "maps/vendor_uncertainty.png" in report


@pytest.mark.slow
def test_report_maps_section(quick_outer, tmp_path):
    out, _, _ = quick_outer
    write_maps_section(out)
    write_maps_section(out)                 # replaced, not appended twice
    report = (out / "report.md").read_text()
    assert report.count("## Maps") == 1 and "![outer_rate](maps/outer_rate.png)" in report
    assert "T Lambda (Y_d a_d_hat)_i^2 < 2" in report
    # write_report keeps its behaviour without maps and adds the section with them
    write_report(tmp_path, {})
    assert "## Maps" not in (tmp_path / "report.md").read_text()
    write_report(out, {})
    assert (out / "report.md").read_text().count("## Maps") == 1


def test_unknown_map_exits_2_listing_the_names(capsys):
    assert main(["map", "no_such_map"]) == 2
    err = capsys.readouterr().err
    assert "no_such_map" in err
    for name in ("outer_rate", "inner_bandwidth", "vendor_uncertainty", "all"):
        assert name in err


@pytest.mark.slow
def test_speedup_writes_both_wall_times(tmp_path):
    r = maps.measure_speedup(tmp_path, quick=True, duration=0.5, repeats=1, progress=False)
    saved = json.loads((tmp_path / "maps" / "speedup.json").read_text())
    assert saved["cells"] == maps.SPEEDUP_QUICK_CELLS
    assert saved["wall_seconds_1_worker"] > 0 and saved["wall_seconds_2_workers"] > 0
    assert saved["speedup"] == pytest.approx(r["speedup"])


@pytest.mark.slow
def test_cli_map_on_a_running_scheduler(eng, tmp_path, capsys):
    address = eng.client.scheduler.address
    assert main(["map", "vendor_uncertainty", "--quick", "--duration", "0.5", "--scheduler", address,
                 "--out", str(tmp_path), "--no-progress"]) == 0
    assert f"{2 * maps.VENDOR_QUICK_DRAWS} cells run" in capsys.readouterr().out
    rows = _rows(tmp_path, "vendor_uncertainty")
    assert len(rows) == 2 * maps.VENDOR_QUICK_DRAWS and all(r["status"] == "converged" for r in rows)
    assert (tmp_path / "maps" / "vendor_uncertainty.png").is_file()
    assert "## Maps" in (tmp_path / "report.md").read_text()


def test_two_rate_cells_plot_and_summary(tmp_path):
    """two_rate: every (T, T_a) with T a whole multiple of T_a, both laws, the
    one-rate cell (T_a = T) included; the summary compares it with the best
    two-rate cell of each T (rows made up here: the plot and the arithmetic)."""
    cells = maps.two_rate_cells(quick=True)
    params = [(c["params"]["law"], c["params"]["period"], c["params"]["adaptation_period"]) for c in cells]
    assert sorted(params) == sorted((law, T, Ta) for law in ("robust", "paper") for T in (0.02, 0.2)
                                    for Ta in (0.002, 0.02, 0.2) if Ta <= T)
    for c in cells:
        scn = apply_overrides(variants(load_scenario(maps.SCENARIO_FILE))[c["variant"]], c["set"])
        assert scn.schedule.adaptation_period == c["params"]["adaptation_period"]
        assert scn.law.type == c["params"]["law"]
    errors = {(0.02, 0.002): 0.1, (0.02, 0.02): 0.4, (0.2, 0.002): 2.0, (0.2, 0.02): 3.0}
    rows = []
    for law, T, Ta in params:
        e = errors.get((T, Ta))
        rows.append({"id": f"{law}{T}{Ta}", "law": law, "period": T, "adaptation_period": Ta,
                     "status": "converged" if e else "diverged", "max_error_last_5s": e,
                     "diverged_at": None if e else 1.5})
    s = maps.summarize_two_rate(rows)
    assert s["robust"]["by_period"]["20 ms"] == {"one_rate": 0.4, "best": 0.1, "best_adaptation_ms": 2.0,
                                                 "two_rate_converged": 1, "two_rate_cells": 1}
    assert s["paper"]["by_period"]["200 ms"]["one_rate"] == "diverged"
    assert s["paper"]["by_period"]["200 ms"]["best"] == 2.0 and s["robust"]["converged"] == 4
    maps.plot_two_rate(rows, tmp_path / "two_rate.png")
    assert (tmp_path / "two_rate.png").stat().st_size > 10_000
