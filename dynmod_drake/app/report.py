"""report.md: for each experiment, its figures and a metrics table with the
six runs side by side."""
from pathlib import Path

from ..harness.files import write_text
from ..harness.metrics import fmt_number, physics_flags
from ..harness.recipes import ERROR_KIND
from ..harness.scenarios import at_duration, config_hash, experiment_files, load_scenario, names_in, variants
from ..version import code_version
from ..validation import InputError
from .outputs import REPORT_TITLE

_COLUMNS = (("final_error", "final |e|"), ("max_error_first_5s", "max |e| first 5 s"),
            ("max_error_last_5s", "max |e| last 5 s"), ("rms_error", "RMS |e|"),
            ("rms_error_after_first_period", "RMS |e| after the 1st period"),
            ("max_abs_qc_minus_qr", "max |q_c - q_r|"), ("sampled_data_index", "max T Lambda tau^2"),
            ("kinematic_sampled_data_index", "kinematic-loop index at q(0)"),
            ("wall_seconds", "wall s"))


def _counterpart(name, run, all_runs):
    """The proposed run that a kinematic-baseline run is compared with: the
    run named without ``_kinematic`` (``NAME_X_kinematic`` -> ``NAME_X``,
    ``NAME_kinematic_X`` -> ``NAME_X``) if the experiment has one, else the
    main run ``NAME`` if it runs as long and at the same outer period, else
    None (nothing to compare with); only a run whose error is of the same kind."""
    candidates = []
    if run.endswith("_kinematic"):
        candidates.append(run[:-len("_kinematic")])
    if run.startswith(name + "_kinematic_"):
        candidates.append(name + "_" + run[len(name + "_kinematic_"):])
    kin = all_runs[run]

    def alike(c):       # a proposed run whose error is of the same kind (joint or task space)
        return (c in all_runs and not all_runs[c].kinematic_baseline
                and ERROR_KIND[all_runs[c].controller] == ERROR_KIND[kin.controller])
    for c in candidates:
        if alike(c):
            return c
    main = all_runs[name]
    if alike(name) and main.duration == kin.duration and main.schedule.period == kin.schedule.period:
        return name
    return None


def _kinematic_ratios(name, all_runs, runs, metrics):
    """``proposed / kinematic = ratio`` of rms_error_after_first_period for
    every kinematic-baseline run of an experiment on the simulated robot (not
    on an ideal inner loop), against its counterpart (:func:`_counterpart`).
    A diverged proposed run is compared period by period before it diverged
    (rms_error_per_period). Runs of another version of the code (their
    ``code``) are left out, as the comparisons leave them out."""
    key = "rms_error_after_first_period"
    out = []
    for run in runs:
        if not all_runs[run].kinematic_baseline or all_runs[run].robot.ideal_inner_loop:
            continue
        proposed = _counterpart(name, run, all_runs)
        if proposed is None or not all(metrics.get(r, {}).get("code") == code_version() for r in (run, proposed)):
            continue
        pm, km = metrics.get(proposed, {}), metrics[run]
        p, k = pm.get(key), km.get(key)
        if p is not None and k:
            out.append(f"`{proposed}` / `{run}` = {p / k:.3g}")
        elif pm.get("diverged") and pm.get("rms_error_per_period") and km.get("rms_error_per_period"):
            r = [a / b for a, b in zip(pm["rms_error_per_period"], km["rms_error_per_period"])
                 if a is not None and b]
            if r:
                out.append(f"`{proposed}` (diverged at {pm['diverged_at']:.3g} s) / `{run}`, per period "
                           f"before: {min(r):.3g} to {max(r):.3g} ({len(r)} periods)")
    return out


def _of_another_configuration(run, m):
    """Whether the run kept with metrics ``m`` was made from another configuration than the
    scenario ``run`` gives now (at the duration it was made with); False if it records none."""
    if not m.get("config_hash") or "hardware" in m:      # (dynmod run's hash covers its robot too)
        return False
    return config_hash(at_duration(run, m.get("duration"))) != m["config_hash"]


def _of_another_code(runs, metrics):
    """The report's lines on the ``runs`` made by another version of dynmod's code than the one
    writing it (metrics ``code``; none recorded before dynmod recorded it)."""
    other = {}
    for run in runs:
        other.setdefault(metrics[run].get("code"), []).append(run)
    other.pop(code_version(), None)
    if not other:
        return []
    return [f"Made by another version of dynmod's code than this report's (`{code_version()}`), which may "
            "compute other numbers for them; the comparisons leave them out (`dynmod reproduce` makes them "
            "again): " + "; ".join(f"{f'`{code}`' if code else 'no version recorded'}: {', '.join(names)}"
                                   for code, names in sorted(other.items(), key=lambda item: str(item[0])))
            + ".", ""]


def shipped_scenarios(run_names):
    """{name: Scenario} of the shipped experiments with a run among
    ``run_names``, in the order of ``experiment_files``: what the report
    reads of them (a file that does not load is an InputError)."""
    return {name: load_scenario(path) for name, path in experiment_files().items()
            if any(run in run_names for run in names_in(path)[1])}


def write_report(out, metrics, extra_scenarios=()):
    """Write ``out/report.md`` from ``metrics`` (all runs known so far)."""
    out = Path(out)
    scenarios = shipped_scenarios(metrics)
    for m in metrics.values():          # a run from a user's file: that file's description
        source = m.get("scenario_file") if isinstance(m, dict) else None
        if source and Path(source).is_file() and Path(source).resolve() not in {
                p.resolve() for p in experiment_files().values()}:
            try:
                user = load_scenario(source)
            except InputError:          # the file changed since (a fresh run of it would say how)
                continue
            scenarios[user.name] = user
    for scn in extra_scenarios:         # the files of this command come first
        scenarios[scn.name] = scn
    lines = [REPORT_TITLE, "",
             "Each experiment of the paper is run six ways: `NAME` (the outer period with gains",
             "stable there), `NAME_kinematic` (the conventional kinematic controller),",
             "`NAME_paper_gains` (the paper's gains at the paper's period, reported as they come",
             "out), `NAME_fast` (the paper's gains at a fast outer period), `NAME_robust` (the",
             "paper's gains at the paper's period with the robust sampled-data law, docs/robust_law.md)",
             "and `NAME_multirate` (`NAME_robust` with the laws on every 2 ms measurement and the",
             "command at the paper's period, docs/two_rate.md).",
             "`max T Lambda tau^2` is the sampled-data index of docs/sampled_data.md",
             "(the w_hat loop is stable under Euler sampling only below 2); the kinematic-loop",
             "index at q(0) is T (beta + gamma) lambda_max(J_hat J_hat^T) for the observer (stable",
             "below 2) and max |1 + T s| of the filter loop's poles (stable below 1).", ""]
    for name, scn in scenarios.items():
        all_runs = variants(scn)
        runs = [r for r in all_runs if r in metrics]
        if not runs:
            continue
        units = metrics[runs[0]]["units"]
        lines += [f"## {name}" + (f" ({scn.figures})" if scn.figures else ""), "", scn.description, ""]
        if scn.retuned.reason:
            lines += [f"Main-run gains: {scn.retuned.reason}", ""]
        comparisons = metrics.get("_comparisons", {}).get(name) or []
        for comparison in [comparisons] if isinstance(comparisons, str) else comparisons:
            if (out / name / comparison).is_file():
                lines += [f"![{name}: all runs]({name}/{comparison})", ""]
        panels = metrics.get("_error_panels", {}).get(name) or []
        for panel in [panels] if isinstance(panels, str) else panels:
            if (out / name / panel).is_file():
                lines += [f"![{name}: errors on one scale]({name}/{panel})", ""]
        per_period = metrics.get("_rms_per_period", {}).get(name)
        if per_period and (out / name / per_period).is_file():
            lines += [f"![{name}: RMS error per period]({name}/{per_period})", ""]
        with_units = ("final_error", "rms_error", "rms_error_after_first_period")
        lines += ["| run | status | " + " | ".join(f"{h} ({units})" if k in with_units else h
                                                   for k, h in _COLUMNS) + " |",
                  "|---" * (len(_COLUMNS) + 2) + "|"]
        for run in runs:
            m = metrics[run]
            status = f"diverged at {m['diverged_at']:.3f} s" if m["diverged"] else "ok"
            status = "; ".join([status] + physics_flags(m) + ([f"errors in {m['units']}"] if m["units"] != units
                                                               else []))
            lines.append(f"| {run} | {status} | " + " | ".join(fmt_number(m.get(k)) for k, _ in _COLUMNS) + " |")
        lines.append("")
        durations = {}
        for run in runs:
            durations.setdefault(metrics[run].get("duration"), []).append(run)
        if len(durations) > 1:         # (a run made again with another --duration and --force, or a long extra run)
            lines += ["The runs here are of different durations: " + "; ".join(
                f"{'unknown' if d is None else fmt_number(d) + ' s'}: {', '.join(names)}" for d, names in sorted(
                    durations.items(), key=lambda item: (item[0] is None, item[0] or 0))) + ".", ""]
        stale = [run for run in runs if _of_another_configuration(all_runs[run], metrics[run])]
        if stale:                      # (a run made again with --force after the file changed)
            which = ("Every run here was" if len(stale) == len(runs) else
                     f"The run {stale[0]} was" if len(stale) == 1 else f"The runs {', '.join(stale)} were")
            lines += [which + " made from another version of the experiment's file (or of a file it reads) than "
                      "it is now" + ("" if len(stale) == len(runs) else ", the others from the file as it is")
                      + ".", ""]
        lines += _of_another_code(runs, metrics)
        ratios = _kinematic_ratios(name, all_runs, runs, metrics)
        if ratios:
            lines += ["RMS error after the first period of the desired trajectory, proposed / kinematic: "
                      + "; ".join(ratios) + ".", ""]
        notes = [f"* `{r}`: {all_runs[r].description}" for r in runs
                 if all_runs[r].description and all_runs[r].description != scn.description]
        warned = [f"* `{r}`: " + "; ".join(metrics[r]["warnings"]) for r in runs if metrics[r].get("warnings")]
        if notes:
            lines += ["Further runs:", ""] + notes + [""]
        if warned:
            lines += ["Warnings at construction or during the run:", ""] + warned + [""]
        for run in runs:
            figs = metrics[run].get("figures", [])
            replay = metrics[run].get("replay")
            replay = replay if replay and replay.get("file") and (out / run / replay["file"]).is_file() else None
            if figs or replay:
                lines += [f"### {run}", ""] + [f"![{run} {f}]({run}/{f})" for f in figs] + [""]
            if replay:
                lines += [f"[{run}/{replay['file']}]({run}/{replay['file']}): Meshcat replay of the robot "
                          f"with the desired and the actual tool path ({replay['frames']} frames at "
                          f"{replay['fps']:g} fps, {replay['bytes'] / 1e6:.1f} MB; opens offline in a browser)", ""]
    if metrics.get("_failed"):
        lines += ["## Failed runs", "", "These runs raised (their earlier results, if any, were removed):", ""]
        lines += [f"* `{name}`: {error}" for name, error in sorted(metrics["_failed"].items())] + [""]
    from ..studies.robustness import report_section
    lines += report_section(out)
    from ..studies.faults import report_section as faults_section
    lines += faults_section(out)
    write_text(out / "report.md", "\n".join(lines) + "\n")
    if _has_maps(out):
        write_maps_section(out)


MAPS_HEADER = "## Maps"


def _map_csvs(out):
    from ..studies.maps import MAP_NAMES
    d = Path(out) / "maps"
    return [name for name in MAP_NAMES if (d / f"{name}.csv").is_file()]


def _has_maps(out):
    """Whether ``out/maps`` holds what the Maps section shows: a map's CSV or the sweep's speed-up."""
    return bool(_map_csvs(out)) or (Path(out) / "maps" / "speedup.json").is_file()


def _ms(x):
    return "n/a" if x is None else f"{x * 1e3:.3g} ms"


def maps_section(out):
    """The lines of the "Maps" section for the map CSVs in ``out/maps``."""
    import json

    from ..studies import maps
    out = Path(out)
    d = out / "maps"
    lines = [MAPS_HEADER, "",
             "Where the fast-inner-loop assumption breaks (`dynmod map NAME`, swept on Dask): each map",
             "is `maps/NAME.csv` (one row per cell: its parameters, converged / diverged / failed",
             "with the reason, the errors in deg and the sampled-data index), `maps/NAME.png`",
             "and `maps/NAME.json` (the summary below). Scenario: `experiments/joint_direct.yaml`.", ""]
    for name in _map_csvs(out):
        rows = maps.read_csv(d / f"{name}.csv")
        summary = maps.MAPS[name].summarize(rows)
        durations = sorted({r.get("sim_seconds") for r in rows if r.get("status") == "converged"})
        lines += [f"### {name}: {maps.MAPS[name].title}", ""]
        if (d / f"{name}.png").is_file():
            lines += [f"![{name}](maps/{name}.png)", ""]
        lines += [f"{len(rows)} cells" + (f", {durations[-1]:g} s simulated" if durations else "")
                  + (f", {summary['failed']} failed" if summary.get("failed") else "") + ".", ""]
        lines += _MAP_TEXT[name](summary)
    speed = d / "speedup.json"
    if speed.is_file():
        r = json.loads(speed.read_text())
        lines += ["### Sweep speed-up", "",
                  f"The same sweep of {r['cells']} cells ({r['duration_s']:g} s simulated each) on a "
                  f"LocalCluster of 1 and of 2 worker processes, in one run (best of {r['repeats']}): "
                  f"{r['wall_seconds_1_worker']:.1f} s and {r['wall_seconds_2_workers']:.1f} s, "
                  f"speed-up **{r['speedup']:.2f}x** (target {r['target']:g}x, "
                  f"{'met' if r['met'] else 'not met'}; {r['cpu_count']} cores).", ""]
    return lines


def _outer_rate_text(s):
    agree = s["agreement_max_index"]
    sus = s["agreement_sustained_index"]
    pct = (lambda a: "n/a" if a is None else f"{100 * a:.0f}%")
    lines = [f"{s['converged']} converged, {s['diverged']} diverged. The paper's gains (s = 1): "
             + ", ".join(f"{k} {v}" for k, v in s["paper_gains"].items()) + ".", "",
             *([f"With the robust law (right panel, docs/robust_law.md): {s['robust']['converged']} of "
                f"{s['robust']['cells']} cells converged"
                + (f", diverged: {', '.join(s['robust']['diverged'])}" if s["robust"]["diverged"] else "")
                + ".", ""] if s.get("robust", {}).get("cells") else []),
             "Prediction: the sampled-data bound of docs/sampled_data.md, T Lambda (Y_d a_d_hat)_i^2 < 2,",
             "with (Y_d a_d_hat) as seen on the converged run of the same s nearest in T (the index",
             "scales with T). It agrees with the simulation in "
             f"**{pct(agree)}** of {s['agreement_cells']} cells with the index's maximum over the run, and in",
             f"{pct(sus)} with its sustained value (maximum over the last 5 s)."
             + (f" {s['converged_with_own_index_above_bound']} converged cells saw their own index above 2"
                " (a transient excursion the loop survives)." if s["converged_with_own_index_above_bound"]
                else ""),
             "As an online monitor (the run's own index reaching 2), it flagged "
             f"{s['monitor']['diverged_flagged']} of {s['monitor']['diverged']} diverged runs before the error "
             "limit tripped (median lead "
             + ("n/a" if s["monitor"]["median_lead_s"] is None else f"{s['monitor']['median_lead_s']:.2g} s")
             + f") and {s['monitor']['converged_flagged']} converged runs.", "",
             "| s (x paper Lambda, Gamma_d) | largest T converged | smallest T diverged | "
             "predicted T (max index = 2) | predicted T (sustained index = 2) |",
             "|---|---|---|---|---|"]
    for k, b in s["boundary"].items():
        lines.append(f"| {k} | {_ms(b['max_converged_period'])} | {_ms(b['min_diverged_period'])} | "
                     f"{_ms(b['predicted_period'])} | {_ms(b['predicted_period_sustained'])} |")
    if s["mismatches_max_index"]:
        lines += ["", "Cells where the prediction (max index) and the simulation disagree: "
                  + ", ".join(f"`{m.split('|', 1)[1]}`" for m in s["mismatches_max_index"]) + "."]
    return lines + [""]


def _inner_bandwidth_text(s):
    def cell(v):
        return "n/a" if v is None else (f"{v:.3g}" if isinstance(v, float) else str(v))
    lines = ["Max |e| over the last 5 s (deg), kinematic / adaptive (Lambda, Gamma_d of the main run times",
             "min(1, 20 ms / T)); the adaptive controller is more accurate in "
             f"{s['adaptive_better']} of {s['pairs']} cells; diverged: kinematic "
             f"{s['diverged']['kinematic']}, adaptive {s['diverged']['adaptive']}.", ""]
    periods = sorted({c["period"] for c in s["table"]})
    speeds = sorted({c["vendor_speed"] for c in s["table"]})
    look = {(c["vendor_speed"], c["period"]): c for c in s["table"]}
    lines += ["| vendor speed f (vendor period) | " + " | ".join(f"T = {_ms(T)}" for T in periods) + " |",
              "|---" * (len(periods) + 1) + "|"]
    for f in speeds:
        row = [f"{cell(look[(f, T)]['kinematic'])} / {cell(look[(f, T)]['adaptive'])}"
               if (f, T) in look else "" for T in periods]
        lines.append(f"| {f:g} ({0.5 / f:g} ms) | " + " | ".join(row) + " |")
    return lines + [""]


def _vendor_uncertainty_text(s):
    f = (lambda x: "n/a" if x is None else f"{x:.3g}")
    rng = ", ".join(f"{k} x [{lo:g}, {hi:g}]" for k, (lo, hi) in s["ranges"].items())
    return [f"{s['draws']} draws (seed {s['seed']}; per joint, log-uniform: {rng}). Ratio of the max |e|",
            "over the last 5 s, adaptive / kinematic, same draw: "
            f"median {f(s['ratio_median'])}, 10-90% {f(s['ratio_p10'])} to {f(s['ratio_p90'])}, "
            f"range {f(s['ratio_min'])} to {f(s['ratio_max'])}; adaptive better in {s['adaptive_better']} "
            f"draws; diverged: adaptive {s['adaptive_diverged']}, kinematic {s['kinematic_diverged']}.", ""]


def _two_rate_text(s):
    def cell(v):
        return "n/a" if v is None else (f"{v:.3g}" if isinstance(v, float) else str(v))
    lines = []
    for law, what in (("robust", "the robust law (left)"), ("paper", "the paper's law (right)")):
        e = s.get(law)
        if not e or not e["cells"]:
            continue
        lines += [f"With {what}: {e['converged']} of {e['cells']} cells converged. Max |e| over the last 5 s "
                  "(deg), one rate (T_a = T) against the best two-rate cell:", "",
                  "| T | one rate | best two-rate (T_a) | two-rate cells converged |", "|---|---|---|---|"]
        for T, b in e["by_period"].items():
            best = "n/a" if b["best"] is None else f"{cell(b['best'])} ({b['best_adaptation_ms']:g} ms)"
            lines.append(f"| {T} | {cell(b['one_rate'])} | {best} | {b['two_rate_converged']} of "
                         f"{b['two_rate_cells']} |")
        lines.append("")
    return lines


_MAP_TEXT = {"outer_rate": _outer_rate_text, "two_rate": _two_rate_text, "inner_bandwidth": _inner_bandwidth_text,
             "vendor_uncertainty": _vendor_uncertainty_text}


def write_maps_section(out):
    """Append (or replace) the "Maps" section of ``out/report.md`` for the map
    CSVs present in ``out/maps``; creates report.md if there is none."""
    out = Path(out)
    path = out / "report.md"
    text = path.read_text() if path.is_file() else REPORT_TITLE + "\n"
    head = text.split("\n" + MAPS_HEADER + "\n", 1)[0].rstrip("\n")
    if not _has_maps(out):
        write_text(path, head + "\n")
        return
    write_text(path, head + "\n\n" + "\n".join(maps_section(out)) + "\n")
