"""report.md: for each experiment, its figures and a metrics table with the
four runs side by side."""
from pathlib import Path

from .scenarios import experiment_files, load_scenario, variants

_COLUMNS = (("final_error", "final |e|"), ("max_error_first_5s", "max |e| first 5 s"),
            ("max_error_last_5s", "max |e| last 5 s"), ("rms_error", "RMS |e|"),
            ("max_abs_qc_minus_qr", "max |q_c - q_r|"), ("sampled_data_index", "max T Lambda tau^2"),
            ("wall_seconds", "wall s"))


def _fmt(x):
    if x is None:
        return "n/a"
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


def write_report(out, metrics, extra_scenarios=()):
    """Write ``out/report.md`` from ``metrics`` (all runs known so far)."""
    out = Path(out)
    scenarios = {name: load_scenario(path) for name, path in experiment_files().items()}
    for scn in extra_scenarios:
        scenarios.setdefault(scn.name, scn)
    lines = ["# dynmod_drake: reproduction report", "",
             "Each experiment of the paper is run four ways: `NAME` (the outer period with gains",
             "stable there), `NAME_kinematic` (the conventional kinematic controller),",
             "`NAME_paper_gains` (the paper's gains at the paper's period, reported as they come",
             "out) and `NAME_fast` (the paper's gains at a fast outer period).",
             "`max T Lambda tau^2` is the sampled-data index of shared/FACTS.md section 6",
             "(the w_hat loop is stable under Euler sampling only below 2).", ""]
    for name, scn in scenarios.items():
        all_runs = variants(scn)
        runs = [r for r in all_runs if r in metrics]
        if not runs:
            continue
        units = metrics[runs[0]]["units"]
        lines += [f"## {name} ({scn.figures})", "", scn.description, ""]
        if scn.retuned.reason:
            lines += [f"Main-run gains: {scn.retuned.reason}", ""]
        comparison = metrics.get("_comparisons", {}).get(name)
        if comparison and (out / name / comparison).is_file():
            lines += [f"![{name}: the four runs]({name}/{comparison})", ""]
        lines += ["| run | status | " + " | ".join(f"{h} ({units})" if k.endswith("error") or k == "rms_error"
                                                   else h for k, h in _COLUMNS) + " |",
                  "|---" * (len(_COLUMNS) + 2) + "|"]
        for run in runs:
            m = metrics[run]
            status = f"diverged at {m['diverged_at']:.3f} s" if m["diverged"] else "ok"
            lines.append(f"| {run} | {status} | " + " | ".join(_fmt(m.get(k)) for k, _ in _COLUMNS) + " |")
        lines.append("")
        notes = [f"* `{r}`: {all_runs[r].description}" for r in runs if all_runs[r].description]
        warned = [f"* `{r}`: " + "; ".join(metrics[r]["warnings"]) for r in runs if metrics[r].get("warnings")]
        if notes:
            lines += ["Further runs:", ""] + notes + [""]
        if warned:
            lines += ["Warnings at construction or during the run:", ""] + warned + [""]
        for run in runs:
            figs = metrics[run].get("figures", [])
            if figs:
                lines += [f"### {run}", ""] + [f"![{run} {f}]({run}/{f})" for f in figs] + [""]
    (out / "report.md").write_text("\n".join(lines) + "\n")
