"""Robustness of the UR10 claim (paper Figs 24-25): the proposed controller
and the kinematic one over a seeded set of hidden vendor gains and outer-loop
jitter levels. Each pair runs on the same vendor, jitter and seed; the result
is the ratio of their RMS task errors after the first circle (2 pi s).
Two kinematic controllers are compared: q_r = q(0) + int q_r*' (``kinematic``)
and the q_r of eq. (45) (``kinematic_eq45``, the proposed controller's own
q_r without the compensation).

With ``robust_duration`` each pair also runs the robust law
(``ur10_tracking_robust``, docs/robust_law.md) against the kinematic
controller for that long (default of ``dynmod robustness``: 120 s), compared
by the RMS error over the second half of the run: on the UR10 the
adaptation needs about a minute before it changes the error at all (over
the first 20 s the estimates have barely moved), so a 20 s pair says
nothing about an adaptive law. The same for the two-rate loop with its sized
gains (``ur10_tracking_1800s_multirate`` for that long, docs/two_rate.md)
against the kinematic controller on its 8 ms tick grid."""
import csv
from pathlib import Path

import numpy as np

from ..harness.engine import Interrupted, Task, run_stored, scenario_cost
from ..harness.files import csv_text, write_text
from ..harness.metrics import fmt_number
from ..harness.scenarios import EXPERIMENTS_DIR, check_fits_run, config_hash, override, scenario_runs

SCENARIO = EXPERIMENTS_DIR / "ur10_tracking.yaml"
JITTERS = (0.0, 0.1, 0.2)
RUNS_FOLDER = "ur10_robustness_runs"     # each finished run (harness.engine.TaskStore)
NOT_FINISHED = "not finished (interrupted)"
FIELDS = ("gain_set", "K_D_scale", "K_P_scale", "K_I_scale", "jitter", "rms_proposed", "rms_kinematic",
          "ratio", "diverged_proposed", "diverged_kinematic", "rms_kinematic_eq45", "ratio_eq45",
          "diverged_kinematic_eq45", "robust_duration", "rms_robust_late", "rms_kinematic_late",
          "ratio_robust", "diverged_robust", "diverged_kinematic_late", "rms_multirate_late",
          "rms_kinematic_multirate_late", "ratio_multirate", "diverged_multirate",
          "diverged_kinematic_multirate_late", "error")
ROLES = (("proposed", "ur10_tracking"), ("kinematic", "ur10_tracking_kinematic"),
         ("kinematic_eq45", "ur10_tracking_kinematic_eq45"))


def gain_sets(count=5, seed=2024):
    """Scale factors on the scenario's hidden K_D, K_P, K_I: the scenario's own
    set first, then ``count - 1`` drawn log-uniformly in [1/3, 3] (K_D) and
    [1/4, 4] (K_P, K_I), seeded."""
    rng = np.random.default_rng(seed)
    sets = [(1.0, 1.0, 1.0)]
    while len(sets) < count:
        sets.append((float(np.exp(rng.uniform(np.log(1 / 3), np.log(3)))),
                     float(np.exp(rng.uniform(np.log(1 / 4), np.log(4)))),
                     float(np.exp(rng.uniform(np.log(1 / 4), np.log(4))))))
    return sets


def _scenario_of(name, gains, jitter, seed, duration):
    """The run ``name`` with its hidden vendor gains scaled by ``gains`` (K_D,
    K_P, K_I), the outer loop's jitter and seed (and ``duration`` if not None),
    through the one override mechanism (``harness.scenarios.override``)."""
    scn = scenario_runs(SCENARIO)[name]
    v = scn.robot.vendor
    kd, kp, ki = gains
    changes = {"robot": {"vendor": {"K_D": [g * kd for g in v.K_D], "K_P": [g * kp for g in v.K_P],
                                    "K_I": [g * ki for g in v.K_I]}},
               "schedule": {"jitter": jitter, "jitter_seed": seed}}
    if duration is not None:
        changes["duration"] = duration
    return override(scn, changes, where="robustness")


def late_rms(result):
    """RMS of the error norm over the second half of a run (None if it diverged)."""
    if result.metrics["diverged"]:
        return None
    t, e = result.log["t"], np.linalg.norm(result.log["error"], axis=1)
    sel = t >= 0.5 * result.metrics["sim_seconds"]
    return float(np.sqrt(np.mean(e[sel] ** 2)))


def _role(name, gains, jitter, seed, duration):
    """One run of a pair (a task): the numbers the row needs."""
    from ..harness.runner import run
    r = run(_scenario_of(name, gains, jitter, seed, duration))
    return {"rms": r.metrics["rms_error_after_first_period"],      # t > 2 pi, None if diverged
            "late": late_rms(r), "diverged": r.metrics["diverged"]}


def _roles(robust_duration):
    """(role, run name, duration, the value it reports) of each run of a pair."""
    roles = [(role, name, None, "rms") for role, name in ROLES]
    if robust_duration:
        roles += [("robust", "ur10_tracking_robust", robust_duration, "late"),
                  ("kinematic_late", "ur10_tracking_kinematic", robust_duration, "late"),
                  ("multirate", "ur10_tracking_1800s_multirate", robust_duration, "late"),
                  ("kinematic_multirate_late", "ur10_tracking_kinematic_1800s_multirate", robust_duration, "late")]
    return roles


def _key(index, jitter, role):
    return f"robustness_{index}_jitter_{jitter:g}_{role}"


def tasks(*, count=5, jitters=JITTERS, robust_duration=None):
    """The engine's tasks (:mod:`dynmod_drake.harness.engine`): every run of every pair."""
    out = []
    for index, gains in enumerate(gain_sets(count)):
        for jitter in jitters:
            for role, name, duration, _ in _roles(robust_duration):
                args = (name, gains, jitter, index, duration)
                scn = _scenario_of(*args)
                if duration is not None:     # (refused here, before the pairs run: the run would fail)
                    check_fits_run(scn, "--robust-duration")
                out.append(Task(_key(index, jitter, role), _role, args, cost=scenario_cost(scn), line=line,
                                config=config_hash(scn)))
    return out


def line(value):
    """The line printed for a finished run of a pair."""
    if value["diverged"]:
        return "diverged"
    return (f"ok, RMS after the first circle {fmt_number(value['rms'])} m, over the second half "
            f"{fmt_number(value['late'])} m")


def _ratio(p, k):
    return p / k if p is not None and k is not None else None


def rows(done, *, count=5, jitters=JITTERS, robust_duration=None):
    """The CSV rows (one a pair) from the :class:`~dynmod_drake.harness.engine.Done`
    of :func:`tasks` (a failed run: its numbers None, its message in
    ``error``; a run not in ``done``, e.g. after Ctrl-C: NOT_FINISHED)."""
    by_key = {d.task.key: d for d in done}
    out = []
    for index, (kd, kp, ki) in enumerate(gain_sets(count)):
        for jitter in jitters:
            row = {"gain_set": index, "K_D_scale": kd, "K_P_scale": kp, "K_I_scale": ki, "jitter": jitter}
            errors = []
            for role, _, _, value in _roles(robust_duration):
                d = by_key.get(_key(index, jitter, role))
                v = (d.value if d is not None else None) or {value: None, "diverged": None}
                row[f"rms_{role}_late" if role in ("robust", "multirate") else f"rms_{role}"] = v[value]
                row[f"diverged_{role}"] = v["diverged"]
                if d is None:
                    errors.append(f"{role}: {NOT_FINISHED}")
                elif d.error:
                    errors.append(f"{role}: {d.error}")
            row["error"] = "; ".join(errors)
            row["ratio"] = _ratio(row["rms_proposed"], row["rms_kinematic"])
            row["ratio_eq45"] = _ratio(row["rms_proposed"], row["rms_kinematic_eq45"])
            if robust_duration:
                row["robust_duration"] = robust_duration
                row["ratio_robust"] = _ratio(row["rms_robust_late"], row["rms_kinematic_late"])
                row["ratio_multirate"] = _ratio(row["rms_multirate_late"], row["rms_kinematic_multirate_late"])
            out.append(row)
    return out


def write_csv(out, rows):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "ur10_robustness.csv", csv_text(FIELDS, rows))


def run_robustness(out, *, jobs=None, scheduler=None, count=5, jitters=JITTERS, robust_duration=None,
                   progress=True, resume=False):
    """Run the pairs on the engine (``jobs`` workers, default one per core, or
    the Dask scheduler at ``scheduler``; with ``robust_duration``: also the
    robust law against the kinematic controller over that many seconds),
    write ``out/ur10_robustness.csv`` and return the rows. Every finished run
    is stored as it finishes in ``out/RUNS_FOLDER`` (``resume``: take the
    stored runs of the same configuration instead of running them again); on
    Ctrl-C the CSV is written from the finished runs and the engine's
    ``Interrupted`` raised again."""
    kw = dict(count=count, jitters=jitters, robust_duration=robust_duration)
    try:
        done = run_stored(tasks(**kw), Path(out) / RUNS_FOLDER, resume=resume, workers=jobs,
                          scheduler=scheduler, progress=progress, desc="robustness")
    except Interrupted as stop:
        write_csv(out, rows(stop.done, **kw))
        raise
    result = rows(done, **kw)
    write_csv(out, result)
    return result


def summary(rows, key="ratio"):
    """Wins and ratio statistics of ``key`` ("ratio": against the integrated
    q_r, "ratio_eq45": against the q_r of eq. 45)."""
    ratios = np.array([r.get(key) for r in rows if r.get(key) not in (None, "")], float)
    wins = int(np.sum(ratios < 1.0))
    return {"pairs": len(rows), "compared": int(ratios.size), "proposed_wins": wins,
            "median_ratio": float(np.median(ratios)) if ratios.size else None,
            "min_ratio": float(ratios.min()) if ratios.size else None,
            "max_ratio": float(ratios.max()) if ratios.size else None}


def report_section(out):
    """Markdown for report.md, from ``out/ur10_robustness.csv`` if present."""
    path = Path(out) / "ur10_robustness.csv"
    if not path.is_file():
        return []
    with open(path) as f:
        rows = [{k: (float(v) if k.startswith(("rms", "ratio", "K_", "jitter", "robust_duration"))
                     and v not in ("", "None")
                     else (None if v in ("", "None") else v)) for k, v in r.items()} for r in csv.DictReader(f)]
    def sentence(s, against):
        if not s["compared"]:
            return f"against {against}: no pair could be compared."
        return (f"against {against}: the proposed controller has the smaller RMS error after the "
                f"first circle in **{s['proposed_wins']} of {s['compared']}** pairs; ratio proposed / "
                f"kinematic: median {s['median_ratio']:.3g}, range {s['min_ratio']:.3g} to "
                f"{s['max_ratio']:.3g}.")
    lines = ["## UR10 robustness: proposed vs kinematic over vendor gains and jitter", "",
             f"{len(rows)} pairs (hidden vendor gain sets x outer-period jitter levels, `dynmod robustness`).", "",
             "- " + sentence(summary(rows), "the kinematic controller with q_r = q(0) + int q_r*'"),
             "- " + sentence(summary(rows, "ratio_eq45"),
                             "the kinematic controller with the q_r of eq. (45) (the proposed one's q_r, "
                             "no compensation)"),
             *(["- the robust law (docs/robust_law.md) over "
                f"{rows[0]['robust_duration']:g} s runs, RMS over the second half: "
                + sentence(summary(rows, "ratio_robust"), "the kinematic controller over the same runs"),
                "- the two-rate loop with its sized gains (docs/two_rate.md, 8 ms adaptation) over the same "
                "time: " + sentence(summary(rows, "ratio_multirate"),
                                    "the kinematic controller on the same 8 ms tick grid")]
               if rows and rows[0].get("robust_duration") else []), "",
             "| gain set | K_D, K_P, K_I scale | jitter | RMS proposed (m) | RMS kinematic (m) | ratio "
             "| RMS kinematic eq. 45 (m) | ratio eq. 45 | robust law, late RMS (m) | kinematic, late RMS (m) "
             "| ratio robust | two-rate, late RMS (m) | kinematic (8 ms grid), late RMS (m) | ratio two-rate |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    fmt = (lambda x: "diverged" if x is None else f"{x:.4g}")
    for r in rows:
        lines.append(f"| {r['gain_set']} | {r['K_D_scale']:.2f}, {r['K_P_scale']:.2f}, {r['K_I_scale']:.2f} | "
                     f"{r['jitter']:.2f} | {fmt(r['rms_proposed'])} | {fmt(r['rms_kinematic'])} | "
                     f"{fmt(r['ratio'])} | {fmt(r.get('rms_kinematic_eq45'))} | {fmt(r.get('ratio_eq45'))} | "
                     + (f"{fmt(r.get('rms_robust_late'))} | {fmt(r.get('rms_kinematic_late'))} | "
                        f"{fmt(r.get('ratio_robust'))} | {fmt(r.get('rms_multirate_late'))} | "
                        f"{fmt(r.get('rms_kinematic_multirate_late'))} | {fmt(r.get('ratio_multirate'))} |"
                        if r.get("robust_duration") else "- | - | - | - | - | - |"))
    return lines + [""]
