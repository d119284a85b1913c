"""``dynmod faults``: every fault of the scenario's ``faults:`` section
(dynmod_drake/robot/faults.py) at three levels on ``joint_direct``,
``observer_tracking`` and ``ur10_tracking``, for three controllers on the
same robot, fault and seed:

* ``paper``: the proposed controller with the paper's adaptation laws (the
  experiment's main run ``NAME``: its retuned gains where it has them);
* ``robust``: the robust sampled-data law (``law.type: robust``,
  docs/robust_law.md) with the paper's gains at the paper's period (the run
  ``NAME_robust``);
* ``kinematic``: the conventional kinematic controller
  (``kinematic_baseline: true``, the run ``NAME_kinematic``).

Each run is judged by the RMS of its *true* tracking error norm over the
second half of the run (the harness replaces the logged error of a run with
faults by the one from the true state); the table gives it, whether the run
diverged, and the ratio of each proposed controller's to the kinematic
one's at the same fault and level. Durations (:data:`DURATIONS`) are chosen
so the whole study runs in under 10 minutes on 2 cores; they are short for
the adaptation on the UR10 (README: it needs about a minute to change the
error at all), so the UR10 rows say how the controllers *tolerate* a fault
over 12 s, not what adaptation eventually makes of it.
"""
import csv
import dataclasses
from pathlib import Path

import numpy as np

from ..harness.engine import Interrupted, Task, run_stored, scenario_cost
from ..harness.files import csv_text, write_figure, write_text
from ..harness.metrics import fmt_number
from ..harness.scenarios import EXPERIMENTS_DIR, FaultConfig, config_hash, override, scenario_runs

EXPERIMENTS = ("joint_direct", "observer_tracking", "ur10_tracking")
DURATIONS = {"joint_direct": 8.0, "observer_tracking": 6.0, "ur10_tracking": 12.0}
CONTROLLERS = {"paper": "", "robust": "_robust", "kinematic": "_kinematic"}   # the run NAME + this
SEED = 1
FOLDER = "faults"
CSV = "faults.csv"
RUNS_FOLDER = "runs"      # each finished run (harness.engine.TaskStore), in FOLDER
NOT_FINISHED = "not finished (interrupted)"
FIELDS = ("experiment", "fault", "level", "setting", "controller", "diverged", "diverged_at", "late_rms",
          "units", "ratio_to_kinematic", "error")
TASK_ONLY = ("task_noise", "task_delay")


def _period(scn):
    """The shortest outer period of a scenario (jitter included)."""
    return scn.schedule.period * (1.0 - scn.schedule.jitter)


def fault_levels(scn):
    """{fault: [three FaultConfig field dicts, mild to severe]} for a scenario
    (levels in the units of the scenario's robot; command delays as a share
    of its shortest outer period, payloads of its size)."""
    ur10 = "ur10" in scn.robot.model
    T = _period(scn)
    sample = scn.robot.vendor.period
    payload = (2.5, 5.0, 10.0) if ur10 else (0.5, 1.0, 2.0)          # kg (the UR10's rated payload: 10 kg)
    delays = (0.05, 0.1, 0.2) if ur10 else (0.01, 0.02, 0.04)          # s, task-space sensor latency
    levels = {
        "joint_position_noise": [dict(joint_position_noise=s) for s in (1e-4, 1e-3, 1e-2)],       # rad
        "joint_velocity_noise": [dict(joint_velocity_noise=s) for s in (1e-3, 1e-2, 1e-1)],       # rad/s
        "encoder_quantization": [dict(encoder_quantization=2 * np.pi / 2 ** b) for b in (16, 12, 8)],  # bits/turn
        "task_noise": [dict(task_noise=s) for s in (1e-4, 1e-3, 1e-2)],                           # m
        "task_delay": [dict(task_delay=round(d / sample) * sample) for d in delays],
        "drop_probability": [dict(drop_probability=p) for p in (0.05, 0.2, 0.5)],
        "drop_burst": [dict(drop_probability=p, drop_burst=5) for p in (0.02, 0.05, 0.1)],
        "command_delay": [dict(command_delay_max=f * T) for f in (0.25, 0.5, 0.9)],
        "missed_ticks": [dict(missed_tick_probability=p) for p in (0.05, 0.2, 0.5)],
        "payload": [dict(payload_mass=m, payload_time=0.0) for m in payload],
        "controller_model": [dict(controller_length_scale=s) for s in (1.05, 1.1, 1.2)],
    }
    if scn.controller not in ("filter_regulation", "observer_regulation", "observer_tracking"):
        for name in TASK_ONLY:
            del levels[name]
    return levels


def setting(fields):
    """A fault level as a short text (its non-default fields)."""
    return ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in fields.items())


def scenario(experiment, controller, fields, duration):
    """The run of one (experiment, controller, fault level)."""
    runs = scenario_runs(EXPERIMENTS_DIR / f"{experiment}.yaml")
    fields = dict(fields)
    if "payload_time" in fields:
        fields["payload_time"] = duration / 3.0       # the tool is picked up a third into the run
    faults = dataclasses.asdict(dataclasses.replace(FaultConfig(), seed=SEED, **fields))   # every field
    return override(runs[experiment + CONTROLLERS[controller]], {"duration": duration, "faults": faults},
                    where="")


def _trace(result):
    """The error norm every 0.1 s (for the figures)."""
    t, e = result.log["t"], np.linalg.norm(np.asarray(result.log["error"]), axis=1)
    if result.metrics["error_kind"] == "joint":
        e = np.degrees(e)
    keep = np.unique(np.searchsorted(t, np.arange(0.0, t[-1] + 1e-9, 0.1))) if len(t) else []
    return t[keep].tolist(), e[keep].tolist()


def _run(experiment, controller, fields, duration):
    """One run (a task of the engine): the numbers of its row."""
    from ..harness.runner import run
    from .robustness import late_rms
    r = run(scenario(experiment, controller, fields, duration))
    late = late_rms(r)
    if late is not None and r.metrics["error_kind"] == "joint":
        late = float(np.degrees(late))
    t, e = _trace(r)
    return {"diverged": r.metrics["diverged"], "diverged_at": r.metrics["diverged_at"], "late_rms": late,
            "units": r.metrics["units"], "t": t, "e": e}


def _cases(experiments, durations):
    for experiment in experiments:
        base = scenario_runs(EXPERIMENTS_DIR / f"{experiment}.yaml")[experiment]
        yield experiment, "none", 0, {}
        for fault, levels in fault_levels(base).items():
            for level, fields in enumerate(levels, start=1):
                yield experiment, fault, level, fields


def _key(experiment, fault, level, controller):
    return f"faults_{experiment}_{fault}_{level}_{controller}"


def line(value):
    if value["diverged"]:
        return f"diverged at {value['diverged_at']:.3g} s"
    return f"ok, late RMS {fmt_number(value['late_rms'])} {value['units']}"


def tasks(experiments=EXPERIMENTS, durations=None):
    durations = {**DURATIONS, **(durations or {})}
    out = []
    for experiment, fault, level, fields in _cases(experiments, durations):
        for controller in CONTROLLERS:
            args = (experiment, controller, fields, durations[experiment])
            scn = scenario(*args)
            out.append(Task(_key(experiment, fault, level, controller), _run, args,
                            cost=scenario_cost(scn), line=line, config=config_hash(scn)))
    return out


def rows(done, experiments=EXPERIMENTS, durations=None):
    """The table's rows (one per experiment, fault, level and controller)
    from the engine's Done of :func:`tasks`, and the traces by key (a run
    not in ``done``, e.g. after Ctrl-C: no numbers, error NOT_FINISHED)."""
    durations = {**DURATIONS, **(durations or {})}
    by_key = {d.task.key: d for d in done}
    out, traces = [], {}
    for experiment, fault, level, fields in _cases(experiments, durations):
        values = {c: by_key.get(_key(experiment, fault, level, c)) for c in CONTROLLERS}
        kin = values["kinematic"].value if values["kinematic"] is not None else None
        for controller, d in values.items():
            v = (d.value if d is not None else None) or {}
            late = v.get("late_rms")
            ratio = (late / kin["late_rms"] if late is not None and kin and kin.get("late_rms") else None)
            out.append({"experiment": experiment, "fault": fault, "level": level, "setting": setting(fields),
                        "controller": controller, "diverged": v.get("diverged"),
                        "diverged_at": v.get("diverged_at"), "late_rms": late, "units": v.get("units"),
                        "ratio_to_kinematic": ratio if controller != "kinematic" else None,
                        "error": d.error if d is not None else NOT_FINISHED})
            if v:
                traces[(experiment, fault, level, controller)] = (v["t"], v["e"])
    return out, traces


def write(out, table, traces, *, figures=True):
    """``out/faults/faults.csv`` and (``figures``) one figure per fault (``out/faults/FAULT.png``)."""
    folder = Path(out) / FOLDER
    folder.mkdir(parents=True, exist_ok=True)
    write_text(folder / CSV, csv_text(FIELDS, table))
    for fault in sorted({r["fault"] for r in table} - {"none"}) if figures else ():
        plot_fault(folder / f"{fault}.png", fault, table, traces)


COLORS = {"paper": "tab:blue", "robust": "tab:green", "kinematic": "tab:red"}


def plot_fault(path, fault, table, traces):
    """One figure per fault: a column per experiment, the late RMS error
    against the level (0: no fault; a cross at the top: diverged) and, below,
    the error norm over time at the severest level."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    experiments = [e for e in EXPERIMENTS if any(r["experiment"] == e and r["fault"] == fault for r in table)]
    fig, axes = plt.subplots(2, len(experiments), figsize=(4.2 * len(experiments), 7.5), squeeze=False)
    for col, experiment in enumerate(experiments):
        ax, ax_t = axes[0, col], axes[1, col]
        mine = [r for r in table if r["experiment"] == experiment and r["fault"] in ("none", fault)]
        units = next((r["units"] for r in mine if r["units"]), "")
        finite = [r["late_rms"] for r in mine if r["late_rms"]]
        top = 2.0 * max(finite) if finite else 1.0
        for controller, color in COLORS.items():
            pts = sorted((r["level"], r["late_rms"], bool(r["diverged"])) for r in mine
                         if r["controller"] == controller)
            ok = [(lv, v) for lv, v, _ in pts if v is not None]
            if ok:
                ax.plot(*zip(*ok), "o-", color=color, label=controller)
            shift = 0.08 * (list(COLORS).index(controller) - 1)   # side by side: no marker hides another
            bad = [lv for lv, v, diverged in pts if v is None and diverged]
            if bad:
                ax.plot([lv + shift for lv in bad], [top] * len(bad), "x", color=color, markersize=10)
            failed = sorted(r["level"] for r in mine if r["controller"] == controller and r["error"]
                            and r["error"] != NOT_FINISHED)      # raised; not finished: nothing drawn
            if failed:
                ax.plot([lv + shift for lv in failed], [top] * len(failed), "s", color=color, markersize=7,
                        fillstyle="none")
            tr = traces.get((experiment, fault, 3, controller))
            if tr and tr[0]:
                ax_t.semilogy(tr[0], np.maximum(tr[1], 1e-12), color=color, label=controller)
        settings = [r["setting"] for r in mine if r["controller"] == "kinematic" and r["fault"] == fault]
        ax.set_yscale("log")
        ax.set_xticks([0, 1, 2, 3])
        ax.set_ylabel(f"RMS error, second half ({units})")
        ax.set_title(experiment, fontsize=9)
        ax.set_xlabel("level (0: no fault)\n" + "\n".join(f"{i + 1}: {s}" for i, s in enumerate(settings)),
                      fontsize=7)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        peaks = [max(tr[1]) for c in COLORS for tr in [traces.get((experiment, fault, 3, c))] if tr and tr[1]]
        if peaks and np.isfinite(max(peaks)) and max(peaks) > 0:
            ax_t.set_ylim(bottom=1e-4 * max(peaks))
        ax_t.set_xlabel("t (s)")
        ax_t.set_ylabel(f"error norm at level 3 ({units})")
    fig.suptitle(f"fault: {fault} (x: diverged, square: the run failed)")
    fig.tight_layout()
    write_figure(path, fig, dpi=90)
    plt.close(fig)


def run_faults(out, *, jobs=None, scheduler=None, experiments=EXPERIMENTS, durations=None, progress=True,
               resume=False):
    """Run the study on the engine, write the table and the figures, return
    the rows. Every finished run is stored as it finishes in
    ``out/FOLDER/RUNS_FOLDER`` (``resume``: take the stored runs of the same
    configuration instead of running them again); on Ctrl-C the table is
    written from the finished runs (the figures, seconds of drawing, wait for
    the study to finish: ``--resume``) and the engine's ``Interrupted``
    raised again."""
    try:
        done = run_stored(tasks(experiments, durations), Path(out) / FOLDER / RUNS_FOLDER, resume=resume,
                          workers=jobs, scheduler=scheduler, progress=progress, desc="faults")
    except Interrupted as stop:
        write(out, *rows(stop.done, experiments, durations), figures=False)
        raise
    table, traces = rows(done, experiments, durations)
    write(out, table, traces)
    return table


def _read(out):
    path = Path(out) / FOLDER / CSV
    if not path.is_file():
        return []
    num = lambda v: None if v in ("", "None") else float(v)
    with open(path) as f:
        return [{**r, "level": int(r["level"]), "late_rms": num(r["late_rms"]),
                 "ratio_to_kinematic": num(r["ratio_to_kinematic"]), "diverged": r["diverged"] == "True"}
                for r in csv.DictReader(f)]


def survived(table):
    """{(experiment, controller): {fault: highest level (0-3) up to which no
    level diverged}}."""
    out = {}
    for r in table:
        if r["fault"] == "none":
            continue
        d = out.setdefault((r["experiment"], r["controller"]), {}).setdefault(r["fault"], [])
        d.append((r["level"], bool(r["diverged"]) or bool(r.get("error"))))
    result = {}
    for key, faults in out.items():
        result[key] = {}
        for fault, levels in faults.items():
            ok = 0
            for level, bad in sorted(levels):
                if bad:
                    break
                ok = level
            result[key][fault] = ok
    return result


def markdown_table(table):
    """The table as Markdown: a row per experiment, fault and level; per
    controller the late RMS (or "diverged at t") and the ratio to kinematic."""
    lines = ["| experiment | fault | level | setting | paper law | ratio | robust law | ratio | kinematic |",
             "|---|---|---|---|---|---|---|---|---|"]
    fmt = lambda r: (f"diverged at {float(r['diverged_at']):.3g} s" if r["diverged"] else
                     "failed" if r.get("error") else f"{r['late_rms']:.3g} {r['units']}")
    ratio = lambda r: "-" if r["ratio_to_kinematic"] is None else f"{r['ratio_to_kinematic']:.3g}"
    groups = {}
    for r in table:
        groups.setdefault((r["experiment"], r["fault"], r["level"]), {})[r["controller"]] = r
    for (experiment, fault, level), g in groups.items():
        lines.append(f"| {experiment} | {fault} | {level} | {g['kinematic']['setting'] or '-'} | {fmt(g['paper'])} | "
                     f"{ratio(g['paper'])} | {fmt(g['robust'])} | {ratio(g['robust'])} | {fmt(g['kinematic'])} |")
    return lines


def report_section(out):
    """Markdown for report.md from ``out/faults/faults.csv`` if present."""
    table = _read(out)
    if not table:
        return []
    lines = ["## Faults: proposed (paper and robust law) vs kinematic", "",
             "`dynmod faults`: every fault at three levels (RMS of the true error norm over the second half "
             "of the run; ratio: to the kinematic controller at the same fault and level). Highest level "
             "survived without divergence:", ""]
    for (experiment, controller), faults in sorted(survived(table).items()):
        lines.append(f"- `{experiment}`, {controller}: " + ", ".join(f"{f} {lv}" for f, lv in faults.items()))
    lines += ["", "In short (per level: paper law / robust law, each as a ratio to the kinematic controller; "
              "D: diverged; in brackets the kinematic controller's RMS):", "", *compact_table(table), "",
              "Every run:", "", *markdown_table(table), ""]
    lines += [f"![{f}]({FOLDER}/{f}.png)" for f in sorted({r["fault"] for r in table} - {"none"})]
    return lines + [""]


def compact_table(table):
    """The table in one row per experiment and fault: per level, the ratio to
    the kinematic controller of the paper law / of the robust law ("D": it
    diverged; "kD": the kinematic controller diverged) and the kinematic
    controller's late RMS."""
    groups = {}
    for r in table:
        groups.setdefault((r["experiment"], r["fault"]), {}).setdefault(r["level"], {})[r["controller"]] = r

    def cell(g):
        k = g["kinematic"]
        part = lambda r: ("D" if r["diverged"] or r.get("error") else
                          "kD" if r["ratio_to_kinematic"] is None else f"{r['ratio_to_kinematic']:.2f}")
        kin = "D" if k["diverged"] or k.get("error") else f"{k['late_rms']:.3g}"
        return f"{part(g['paper'])} / {part(g['robust'])} ({kin})"
    lines = ["| experiment | fault | no fault | level 1 | level 2 | level 3 |", "|---|---|---|---|---|---|"]
    for (experiment, fault), levels in groups.items():
        if fault == "none":
            continue
        clean = groups[(experiment, "none")][0]
        lines.append(f"| {experiment} | {fault} | {cell(clean)} | "
                     + " | ".join(cell(levels[lv]) if lv in levels else "-" for lv in (1, 2, 3)) + " |")
    return lines
