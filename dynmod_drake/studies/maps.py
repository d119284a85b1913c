"""Stability and accuracy maps (``dynmod map NAME``): where the fast-inner-loop
assumption breaks.

Every map sweeps ``experiments/joint_direct.yaml`` (joint-space direct
adaptive control over the vendor PI velocity loop) with the engine of
:mod:`dynmod_drake.studies.sweep` and writes ``DIR/maps/NAME.csv`` (one row per cell,
streamed), ``DIR/maps/NAME.png`` and ``DIR/maps/NAME.json`` (the summary);
the report gets a "Maps" section (:func:`dynmod_drake.app.report.write_maps_section`).

* ``outer_rate``: outer period T (0.5-200 ms) against a factor s on the
  paper's Lambda and Gamma_d (the ``joint_direct_paper_gains`` run; s = 1 is
  the paper). Cell: converged / diverged and the max error over the last 5 s.
  Overlay: the sampled-data bound of docs/sampled_data.md,
  T Lambda (Y_d a_d_hat)_i^2 < 2, with the (Y_d a_d_hat) seen on the runs:
  for each cell the index max_t T Lambda_i tau_hat_i^2 of the converged cell
  of the same s nearest in T, scaled by T / T_ref (a diverged run's own
  tau_hat is that of the blow-up, not a prediction); predicted unstable where
  it is >= 2. The summary gives the fraction of cells where the prediction
  agrees with the simulation, with the max-over-the-run index and with the
  sustained (last 5 s) index. Second panel: the same grid with the robust
  law (``joint_direct_robust``, docs/robust_law.md), cells with ``law``
  ``robust``; the summary's ``robust`` entry counts its converged cells.
* ``inner_bandwidth``: vendor speed factor f (K_P, K_I times f, vendor period
  0.5 ms / f) against T, for the kinematic controller
  (``joint_direct_kinematic``) and the adaptive one (``joint_direct``, the
  gains retuned for 20 ms, with Lambda and Gamma_d times min(1, 20 ms / T):
  the outer-loop designer knows T, not the vendor). Cell: tracking error.
* ``two_rate``: outer period T (5-200 ms) against adaptation period T_a
  (0.5 ms to T; T_a = T is the one-rate loop) with the paper's gains
  (``joint_direct_multirate``: the robust law, left panel; the paper's law,
  right panel; docs/two_rate.md). Cell: converged / diverged and the max
  error over the last 5 s; the summary's ``one_rate`` and ``best`` entries
  compare each T's one-rate cell with its best two-rate cell.
* ``vendor_uncertainty``: vendor K_P, K_I and motor gains K drawn at random
  (seeded, per joint, log-uniform in ``VENDOR_RANGES`` times the nominal;
  unknown to the controller), the adaptive controller against the kinematic
  one on the same draw: distribution of the error ratio.

``quick`` shrinks every map of ``MAPS`` to a coarse grid and 10 simulated
seconds.

Each worker builds one diagram per structure (``harness.runner.built_for``:
the cells that differ only in the dynamic loop's gains, the outer_rate map's
gain scales at one period and law, share it, each with a context of its own;
the vendor's gains are structure, so every vendor_uncertainty and
inner_bandwidth cell builds its own; docs/drake_notes.md, "Gains in the
Context").

``dynmod map speedup`` (:func:`measure_speedup`) runs one small sweep on a
LocalCluster of 1 and of 2 workers in the same invocation and writes
``DIR/maps/speedup.json``.
"""
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Tuple

import numpy as np

from ..harness import engine as _engine
from ..harness.files import write_figure, write_json
from ..harness.scenarios import EXPERIMENTS_DIR, files_digest, input_files, load_scenario
from .sweep import UNRESOLVED, cell_scenario, make_cell, read_csv, row_failed, run_sweep

SCENARIO_FILE = EXPERIMENTS_DIR / "joint_direct.yaml"
BOUND = 2.0                    # T Lambda tau^2 < 2 (docs/sampled_data.md)
QUICK_DURATION = 10.0          # s: "max error over the last 5 s" still defined
NOMINAL_VENDOR_PERIOD = 0.0005
NOMINAL_MAX_STEP = 0.0005
REFERENCE_PERIOD = 0.02        # the period the main run's gains were tuned for

OUTER_RATE_PERIODS = (0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2)
OUTER_RATE_SCALES = (0.125, 0.18, 0.25, 0.35, 0.5, 0.7, 1.0, 1.4, 2.0, 2.8)
OUTER_RATE_QUICK = ((0.002, 0.005, 0.02, 0.05), (0.5, 1.0, 2.0))

TWO_RATE_PERIODS = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2)
TWO_RATE_ADAPTATION = (0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2)
TWO_RATE_QUICK = ((0.02, 0.2), (0.002, 0.02, 0.2))

INNER_SPEEDS = (0.1, 0.2, 0.5, 1.0, 2.0)           # vendor periods 5, 2.5, 1, 0.5, 0.25 ms
INNER_PERIODS = (0.005, 0.01, 0.02, 0.05, 0.1)      # multiples of every vendor period
INNER_QUICK = ((0.2, 1.0), (0.005, 0.02, 0.1))

VENDOR_RANGES = {"kp": (0.5, 2.0), "ki": (0.5, 2.0), "motor": (0.5, 2.0)}   # factors on the nominal
VENDOR_DRAWS, VENDOR_QUICK_DRAWS, VENDOR_SEED = 40, 8, 20261213

SPEEDUP_CELLS, SPEEDUP_QUICK_CELLS = 16, 8


def scenario_yaml():
    """The text of the maps' scenario, and (a comment) the digest of the
    files it reads, so that a cell's configuration covers the model file's
    content too."""
    digest = files_digest(input_files(load_scenario(SCENARIO_FILE)))
    return SCENARIO_FILE.read_text() + f"\n# the content of its model file: {digest}\n"


def _cost(cell):
    """Relative cost of a cell (for submitting the expensive ones first)."""
    s = cell["set"]
    return _engine.run_cost(s.get("duration", 20.0), s.get("simulator.max_step_size", NOMINAL_MAX_STEP),
                            s.get("schedule.period", 0.02))


def _common(duration, period, vendor_period=NOMINAL_VENDOR_PERIOD):
    """The overrides every cell sets. The vendor period must divide the outer
    period (the outer loop counts vendor ticks) and the integrator step must
    not exceed the vendor period."""
    ticks = period / vendor_period
    if vendor_period > period * (1 + 1e-9) or abs(ticks - round(ticks)) > 1e-6:
        raise ValueError(f"the vendor period {vendor_period:g} s must divide the outer period {period:g} s")
    return {"duration": float(duration), "schedule.period": float(period),
            "robot.vendor.period": float(vendor_period),
            "simulator.max_step_size": float(min(vendor_period, NOMINAL_MAX_STEP))}


# ---------------------------------------------------------------------------
# cells
# ---------------------------------------------------------------------------
def outer_rate_cells(quick=False, duration=None):
    periods, scales = OUTER_RATE_QUICK if quick else (OUTER_RATE_PERIODS, OUTER_RATE_SCALES)
    duration = duration or (QUICK_DURATION if quick else 20.0)
    y = scenario_yaml()
    return [make_cell("outer_rate", {"period": T, "gain_scale": s, "law": law}, scenario_yaml=y,
                      variant=f"joint_direct_{variant}", set=_common(duration, T),
                      scale={"gains.Lambda": s, "gains.Gamma_d": s})
            for law, variant in (("paper", "paper_gains"), ("robust", "robust"))
            for s in scales for T in periods]


def two_rate_cells(quick=False, duration=None):
    """The cells of ``two_rate``: every (T, T_a) of the grid with T a whole
    multiple of T_a (T_a = T: one rate), for both laws."""
    periods, adaptation = TWO_RATE_QUICK if quick else (TWO_RATE_PERIODS, TWO_RATE_ADAPTATION)
    duration = duration or (QUICK_DURATION if quick else 20.0)
    y = scenario_yaml()
    cells = []
    for law, variant in (("robust", "multirate"), ("paper", "paper_gains")):
        for T in periods:
            for Ta in adaptation:
                ratio = T / Ta
                if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
                    continue
                cells.append(make_cell("two_rate", {"period": T, "adaptation_period": Ta, "law": law},
                                       scenario_yaml=y, variant=f"joint_direct_{variant}",
                                       set=dict(_common(duration, T), **{"schedule.adaptation_period": Ta})))
    return cells


def _law_rows(rows, law):
    """The rows of one law of the outer_rate map (rows without a law: the paper's)."""
    return [r for r in rows if (r.get("law") or "paper") == law]


def adaptive_gain_factor(period):
    """The adaptive controller's factor on Lambda and Gamma_d at outer period T
    (inner_bandwidth, vendor_uncertainty): the 20 ms tuning, slowed in
    proportion for longer periods."""
    return min(1.0, REFERENCE_PERIOD / period)


def inner_bandwidth_cells(quick=False, duration=None):
    speeds, periods = INNER_QUICK if quick else (INNER_SPEEDS, INNER_PERIODS)
    duration = duration or (QUICK_DURATION if quick else 20.0)
    y = scenario_yaml()
    cells = []
    for controller, variant in (("kinematic", "joint_direct_kinematic"), ("adaptive", "joint_direct")):
        for f in speeds:
            h = round(NOMINAL_VENDOR_PERIOD / f, 9)
            for T in periods:
                scale = {"robot.vendor.K_P": f, "robot.vendor.K_I": f}
                if controller == "adaptive":
                    c = adaptive_gain_factor(T)
                    scale.update({"gains.Lambda": c, "gains.Gamma_d": c})
                cells.append(make_cell(
                    "inner_bandwidth", {"controller": controller, "vendor_speed": f,
                                        "vendor_period": h, "period": T},
                    scenario_yaml=y, variant=variant, set=_common(duration, T, h), scale=scale))
    return cells


def vendor_draws(n, seed=VENDOR_SEED, joints=3):
    """``n`` seeded draws of per-joint factors {kp, ki, motor} (log-uniform)."""
    rng = np.random.default_rng(seed)
    draws = []
    for _ in range(n):
        d = {}
        for key, (lo, hi) in VENDOR_RANGES.items():
            d[key] = [float(x) for x in np.exp(rng.uniform(math.log(lo), math.log(hi), joints))]
        draws.append(d)
    return draws


def vendor_uncertainty_cells(quick=False, duration=None):
    n = VENDOR_QUICK_DRAWS if quick else VENDOR_DRAWS
    duration = duration or (QUICK_DURATION if quick else 20.0)
    y = scenario_yaml()
    cells = []
    for i, d in enumerate(vendor_draws(n)):
        params = {"draw": i, "seed": VENDOR_SEED}
        for key in VENDOR_RANGES:
            params.update({f"{key}_{j + 1}": round(v, 6) for j, v in enumerate(d[key])})
        scale = {"robot.vendor.K_P": d["kp"], "robot.vendor.K_I": d["ki"], "robot.motor_gain": d["motor"]}
        for controller, variant in (("kinematic", "joint_direct_kinematic"), ("adaptive", "joint_direct")):
            cells.append(make_cell("vendor_uncertainty", dict(params, controller=controller),
                                   scenario_yaml=y, variant=variant,
                                   set=_common(duration, REFERENCE_PERIOD), scale=scale))
    return cells


# ---------------------------------------------------------------------------
# analysis
# ---------------------------------------------------------------------------
def _ok(r):
    return r.get("status") in ("converged", "diverged")


def _grid_lookup(rows, *keys):
    return {tuple(r[k] for k in keys): r for r in rows}


def outer_rate_predictions(rows):
    """Per row: the predicted index (max-over-run and sustained variants) from
    the converged cell of the same gain scale nearest in log T, scaled by
    T / T_ref, and whether it predicts divergence (index >= 2)."""
    out = {}
    by_scale = {}
    for r in rows:
        if r.get("status") == "converged" and r.get("sampled_data_index") is not None:
            by_scale.setdefault(r["gain_scale"], []).append(r)
    for r in rows:
        refs = by_scale.get(r["gain_scale"], [])
        p = {"ref_period": None, "index_max": None, "index_sustained": None}
        if refs and r.get("period"):
            ref = min(refs, key=lambda q: (abs(math.log(q["period"] / r["period"])), -q["period"]))
            k = r["period"] / ref["period"]
            p["ref_period"] = ref["period"]
            p["index_max"] = ref["sampled_data_index"] * k
            if ref.get("index_last_5s") is not None:
                p["index_sustained"] = ref["index_last_5s"] * k
        out[r["id"]] = p
    return out


def _agreement(rows, preds, key):
    pairs = [(preds[r["id"]][key] >= BOUND, r["status"] == "diverged")
             for r in rows if _ok(r) and preds[r["id"]][key] is not None]
    if not pairs:
        return None, 0, []
    wrong = [i for i, (a, b) in enumerate(pairs) if a != b]
    return 1.0 - len(wrong) / len(pairs), len(pairs), pairs


def outer_rate_boundary(rows):
    """Per gain scale: the largest converged period, the smallest diverged
    one, and the period where the predicted (max-over-run) index reaches 2
    (from the converged cell of the largest period)."""
    out = {}
    for s in sorted({r["gain_scale"] for r in rows}):
        sel = [r for r in rows if r["gain_scale"] == s and _ok(r)]
        conv = [r for r in sel if r["status"] == "converged"]
        div = [r for r in sel if r["status"] == "diverged"]
        b = {"max_converged_period": max((r["period"] for r in conv), default=None),
             "min_diverged_period": min((r["period"] for r in div), default=None),
             "predicted_period": None, "predicted_period_sustained": None}
        refs = [r for r in conv if r.get("sampled_data_index")]
        if refs:
            ref = max(refs, key=lambda r: r["period"])
            b["predicted_period"] = BOUND * ref["period"] / ref["sampled_data_index"]
            if ref.get("index_last_5s"):
                b["predicted_period_sustained"] = BOUND * ref["period"] / ref["index_last_5s"]
        out[s] = b
    return out


def summarize_outer_rate(rows):
    robust = _law_rows(rows, "robust")
    rows = _law_rows(rows, "paper")
    preds = outer_rate_predictions(rows)
    agree_max, n_max, _ = _agreement(rows, preds, "index_max")
    agree_sus, n_sus, _ = _agreement(rows, preds, "index_sustained")
    own = [r for r in rows if r.get("status") == "converged" and r.get("sampled_data_index") is not None]
    boundary = outer_rate_boundary(rows)
    mism = [r["id"] for r in rows if _ok(r) and preds[r["id"]]["index_max"] is not None
            and (preds[r["id"]]["index_max"] >= BOUND) != (r["status"] == "diverged")]
    div = [r for r in rows if r.get("status") == "diverged"]
    flagged = [r for r in div if r.get("index_crossed_at") is not None
               and r["index_crossed_at"] <= r["diverged_at"]]
    leads = [r["diverged_at"] - r["index_crossed_at"] for r in flagged]
    return {
        "monitor": {"diverged_flagged": len(flagged), "diverged": len(div),
                    "median_lead_s": float(np.median(leads)) if leads else None,
                    "max_lead_s": float(np.max(leads)) if leads else None,
                    "converged_flagged": sum(r.get("index_crossed_at") is not None for r in own)},
        "cells": len(rows), "converged": sum(r.get("status") == "converged" for r in rows),
        "diverged": sum(r.get("status") == "diverged" for r in rows),
        "failed": sum(map(row_failed, rows)),
        "agreement_max_index": agree_max, "agreement_cells": n_max,
        "agreement_sustained_index": agree_sus, "agreement_cells_sustained": n_sus,
        "converged_with_own_index_above_bound": sum(r["sampled_data_index"] >= BOUND for r in own),
        "mismatches_max_index": mism,
        "boundary": {f"{s:g}": b for s, b in boundary.items()},
        "paper_gains": {f"{T * 1e3:g} ms": r["status"] for (T, s), r in
                        sorted(_grid_lookup(rows, "period", "gain_scale").items()) if s == 1.0},
        "robust": {
            "cells": len(robust), "converged": sum(r.get("status") == "converged" for r in robust),
            "diverged": [r["id"] for r in robust if r.get("status") == "diverged"],
            "failed": sum(map(row_failed, robust)),
            "paper_gains": {f"{T * 1e3:g} ms": _cell_value(r) for (T, s), r in
                            sorted(_grid_lookup(robust, "period", "gain_scale").items()) if s == 1.0}},
    }


def summarize_two_rate(rows):
    """Per law: converged cells, and per outer period the one-rate cell
    (T_a = T) against the best two-rate cell (smallest max error)."""
    out = {"cells": len(rows), "failed": sum(map(row_failed, rows))}
    for law in ("robust", "paper"):
        sel = _law_rows(rows, law)
        per = {}
        for T in sorted({r["period"] for r in sel}):
            cells = [r for r in sel if r["period"] == T]
            one = next((r for r in cells if abs(r["adaptation_period"] - T) <= 1e-12 * T), None)
            two = [r for r in cells if r is not one and isinstance(_cell_value(r), float)]
            best = min(two, key=_cell_value) if two else None
            per[_ms(T) + " ms"] = {"one_rate": _cell_value(one),
                                   "best": None if best is None else _cell_value(best),
                                   "best_adaptation_ms": None if best is None else best["adaptation_period"] * 1e3,
                                   "two_rate_converged": len(two), "two_rate_cells": len(cells) - (one is not None)}
        out[law] = {"cells": len(sel), "converged": sum(r.get("status") == "converged" for r in sel),
                    "diverged": sum(r.get("status") == "diverged" for r in sel), "by_period": per}
    return out


def summarize_inner_bandwidth(rows):
    look = _grid_lookup(rows, "controller", "vendor_speed", "period")
    cells = []
    for (c, f, T), r in sorted(look.items()):
        if c != "kinematic":
            continue
        a = look.get(("adaptive", f, T))
        cells.append({"vendor_speed": f, "period": T,
                      "kinematic": _cell_value(r), "adaptive": _cell_value(a) if a else None})
    holds = [c for c in cells if isinstance(c["adaptive"], float) and isinstance(c["kinematic"], float)
             and c["adaptive"] < c["kinematic"]]
    return {"cells": len(rows),
            "diverged": {k: sum(r.get("status") == "diverged" for r in rows if r["controller"] == k)
                         for k in ("kinematic", "adaptive")},
            "failed": sum(map(row_failed, rows)),
            "adaptive_better": len(holds), "pairs": len(cells), "table": cells}


def _cell_value(r):
    """A cell's max error over the last 5 s, or its status if it has none."""
    if r is None:
        return None
    if r.get("status") == "converged" and r.get("max_error_last_5s") is not None:
        return float(r["max_error_last_5s"])
    return r.get("status")


def vendor_ratios(rows):
    look = _grid_lookup(rows, "draw", "controller")
    out = []
    for d in sorted({r["draw"] for r in rows}):
        k, a = look.get((d, "kinematic")), look.get((d, "adaptive"))
        if not (k and a):
            continue
        ek, ea = _cell_value(k), _cell_value(a)
        ratio = ea / ek if isinstance(ek, float) and isinstance(ea, float) and ek > 0 else None
        out.append({"draw": d, "kinematic": ek, "adaptive": ea, "ratio": ratio})
    return out


def summarize_vendor_uncertainty(rows):
    pairs = vendor_ratios(rows)
    ratios = np.array([p["ratio"] for p in pairs if p["ratio"] is not None])
    q = (lambda p: float(np.percentile(ratios, p)) if ratios.size else None)
    return {"draws": len(pairs), "ranges": {k: list(v) for k, v in VENDOR_RANGES.items()},
            "seed": VENDOR_SEED, "ratio_min": q(0), "ratio_median": q(50), "ratio_max": q(100),
            "ratio_p10": q(10), "ratio_p90": q(90),
            "adaptive_better": int(np.sum(ratios < 1.0)) if ratios.size else 0,
            "adaptive_diverged": sum(p["adaptive"] == "diverged" for p in pairs),
            "kinematic_diverged": sum(p["kinematic"] == "diverged" for p in pairs),
            "failed": sum(map(row_failed, rows)), "pairs": pairs}


# ---------------------------------------------------------------------------
# plots
# ---------------------------------------------------------------------------
def _edges(values):
    """Cell edges on a log axis around sorted positive values."""
    v = np.log(np.asarray(sorted(values), float))
    if v.size == 1:
        return np.exp([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.exp(np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]]))


def _heat(ax, rows, xkey, ykey, *, norm, cmap, xfmt, yfmt, annotate=True, extra=None):
    """A heat map of max error last 5 s on log axes; diverged cells grey with
    the time of divergence, failed cells black."""
    import matplotlib
    from matplotlib.patches import Rectangle
    xs, ys = sorted({r[xkey] for r in rows}), sorted({r[ykey] for r in rows})
    look = _grid_lookup(rows, xkey, ykey)
    Z = np.full((len(ys), len(xs)), np.nan)
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            r = look.get((x, y))
            if r is not None and r.get("status") == "converged" and r.get("max_error_last_5s"):
                Z[i, j] = r["max_error_last_5s"]
    xe, ye = _edges(xs), _edges(ys)
    ax.set_facecolor("white")
    mesh = ax.pcolormesh(xe, ye, np.ma.masked_invalid(Z), norm=norm, cmap=cmap, shading="flat")
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            r = look.get((x, y))
            if r is None:
                continue
            corner, w, h = (xe[j], ye[i]), xe[j + 1] - xe[j], ye[i + 1] - ye[i]
            cx, cy = math.sqrt(xe[j] * xe[j + 1]), math.sqrt(ye[i] * ye[i + 1])
            if r["status"] == "diverged":
                ax.add_patch(Rectangle(corner, w, h, facecolor="0.55", hatch="//", edgecolor="0.35", lw=0))
                label = f"div\n{r['diverged_at']:.2g} s" if r.get("diverged_at") is not None else "div"
            elif row_failed(r):
                ax.add_patch(Rectangle(corner, w, h, facecolor="black", lw=0))
                label = r["status"]
            else:
                label = f"{r['max_error_last_5s']:.2g}" if r.get("max_error_last_5s") is not None else "?"
            if extra is not None and extra(r):
                label += "\n" + extra(r)
            color = "black"
            if row_failed(r):
                color = "white"
            elif r["status"] == "converged" and r.get("max_error_last_5s"):
                red, green, blue, _ = matplotlib.colormaps[cmap](norm(r["max_error_last_5s"]))
                color = "white" if 0.299 * red + 0.587 * green + 0.114 * blue < 0.45 else "black"
            if annotate:
                ax.text(cx, cy, label, ha="center", va="center", fontsize=6.5 if extra else 7, color=color)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(xe[0], xe[-1])
    ax.set_ylim(ye[0], ye[-1])
    ax.set_xticks(xs)
    ax.set_xticklabels([xfmt(x) for x in xs])
    ax.set_yticks(ys)
    ax.set_yticklabels([yfmt(y) for y in ys])
    ax.minorticks_off()
    return mesh, (xe, ye, xs, ys)


def _error_norm(rows):
    from matplotlib.colors import LogNorm
    vals = [r["max_error_last_5s"] for r in rows
            if r.get("status") == "converged" and r.get("max_error_last_5s")]
    lo, hi = (min(vals), max(vals)) if vals else (0.1, 10.0)
    if hi <= lo * 1.01:
        lo, hi = lo / 2, hi * 2
    return LogNorm(vmin=lo, vmax=hi)


def _plain_log_axis(axis, subs=(1.0, 2.0, 5.0)):
    """Log-axis ticks at 1, 2, 5 x 10^k, labelled as plain numbers."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter
    axis.set_major_locator(LogLocator(base=10, subs=subs))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.3g}"))
    axis.set_minor_formatter(NullFormatter())


def _colorbar(fig, mesh, ax, label):
    cb = fig.colorbar(mesh, ax=ax, label=label)
    _plain_log_axis(cb.ax.yaxis)
    return cb


def _ms(x):
    return f"{x * 1e3:g}"


def _short(x):
    return f"{x:.0f}" if abs(x) >= 100 else f"{x:.2g}"


def plot_outer_rate(rows, png):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle
    robust = _law_rows(rows, "robust")
    norm = _error_norm(rows)
    rows = _law_rows(rows, "paper")
    preds = outer_rate_predictions(rows)

    def index_text(r):
        p = preds[r["id"]]["index_max"]
        return None if p is None else f"I={_short(p)}"
    ny = len({r["gain_scale"] for r in rows})
    fig, (ax, ax_r) = plt.subplots(1, 2, figsize=(17, 3.2 + 0.42 * ny))
    mesh, (xe, ye, xs, ys) = _heat(ax, rows, "period", "gain_scale", norm=norm,
                                   cmap="viridis", xfmt=_ms, yfmt=lambda y: f"{y:g}", extra=index_text)
    if robust:
        _heat(ax_r, robust, "period", "gain_scale", norm=norm, cmap="viridis", xfmt=_ms,
              yfmt=lambda y: f"{y:g}")
        n_ok = sum(r.get("status") == "converged" for r in robust)
        ax_r.set_title(f"the same gains with the robust law (docs/robust_law.md):\n"
                       f"{n_ok} of {len(robust)} cells converged (grey: diverged at t)", fontsize=10)
        ax_r.set_xlabel("outer period T (ms)")
        ax_r.axhline(1.0, color="white", lw=0.8, ls=":")
    else:
        ax_r.set_axis_off()
    _colorbar(fig, mesh, [ax, ax_r], "max |e| over the last 5 s (deg), converged cells")
    look = _grid_lookup(rows, "period", "gain_scale")
    for i, s in enumerate(ys):
        for j, T in enumerate(xs):
            r = look.get((T, s))
            if r is None or not _ok(r) or preds[r["id"]]["index_max"] is None:
                continue
            if (preds[r["id"]]["index_max"] >= BOUND) != (r["status"] == "diverged"):
                ax.add_patch(Rectangle((xe[j], ye[i]), xe[j + 1] - xe[j], ye[i + 1] - ye[i],
                                       fill=False, edgecolor="red", lw=2.0))
    # predicted boundary T* = 2 T_ref / index_ref per gain scale
    bnd = outer_rate_boundary(rows)
    pts = [(b["predicted_period"], s) for s, b in bnd.items() if b["predicted_period"]]
    if pts:
        p = np.array(sorted(pts, key=lambda q: q[1]))
        ax.plot(p[:, 0], p[:, 1], "r-o", lw=1.6, ms=4,
                label="predicted boundary: T Lambda (Y_d a_d_hat)^2 = 2 (index of the converged cell "
                      "of largest T, scaled with T)")
    ax.plot([], [], "s", mfc="none", mec="red", mew=2, ms=9, label="prediction (I >= 2) and simulation disagree")
    ax.axhline(1.0, color="white", lw=0.8, ls=":")
    ax.set_xlim(xe[0], xe[-1])
    ax.set_ylim(ye[0], ye[-1])
    s = summarize_outer_rate(rows)
    agree = s["agreement_max_index"]
    ax.set_title("outer_rate: joint_direct, paper gains x s (grey: diverged at t; "
                 "I: predicted max T Lambda tau^2)\n"
                 f"the prediction I >= 2 <=> diverged agrees with the simulation in "
                 f"{'n/a' if agree is None else f'{100 * agree:.0f}%'} of {s['agreement_cells']} cells",
                 fontsize=10)
    ax.set_xlabel("outer period T (ms)")
    ax.set_ylabel("factor s on Lambda and Gamma_d (1 = paper)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=1, fontsize=7.5, frameon=False)
    write_figure(png, fig, dpi=110, bbox_inches="tight")     # (a colorbar shared by two panels: no tight_layout)
    plt.close(fig)


def plot_two_rate(rows, png):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle
    norm = _error_norm(rows)
    fig, axes = plt.subplots(1, 2, figsize=(14, 5.2), sharey=True)
    mesh = None
    for ax, (law, title) in zip(axes, (("robust", "the robust law (joint_direct_multirate)"),
                                       ("paper", "the paper's law"))):
        sel = _law_rows(rows, law)
        if not sel:
            ax.set_axis_off()
            continue
        mesh, (xe, ye, xs, ys) = _heat(ax, sel, "period", "adaptation_period", norm=norm, cmap="viridis",
                                       xfmt=_ms, yfmt=_ms)
        for j, T in enumerate(xs):                                  # T_a = T: the one-rate loop
            if T in ys:
                i = ys.index(T)
                ax.add_patch(Rectangle((xe[j], ye[i]), xe[j + 1] - xe[j], ye[i + 1] - ye[i], fill=False,
                                       edgecolor="red", lw=1.8))
        n_ok = sum(r.get("status") == "converged" for r in sel)
        ax.set_title(f"{title}: {n_ok} of {len(sel)} cells converged", fontsize=10)
        ax.set_xlabel("outer period T (ms): the command")
    axes[0].set_ylabel("adaptation period T_a (ms): the laws\n(red frame: T_a = T, the one-rate loop)")
    if mesh is not None:
        _colorbar(fig, mesh, list(axes), "max |e| over the last 5 s (deg), converged cells")
    fig.suptitle("two_rate: joint_direct, the paper's gains; the laws on every measurement at T_a, "
                 "the command at T, held (grey: diverged at t)", fontsize=11)
    write_figure(png, fig, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_inner_bandwidth(rows, png):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    norm = _error_norm(rows)
    fig, axes = plt.subplots(1, 2, figsize=(12, 5), sharey=True)
    for ax, controller in zip(axes, ("kinematic", "adaptive")):
        sel = [r for r in rows if r["controller"] == controller]
        if not sel:
            continue
        mesh, _ = _heat(ax, sel, "period", "vendor_speed", norm=norm, cmap="viridis", xfmt=_ms,
                        yfmt=lambda f: f"{f:g}\n({NOMINAL_VENDOR_PERIOD / f * 1e3:g} ms)")
        ax.set_title(f"{controller}" + (" (Lambda, Gamma_d x min(1, 20 ms / T))"
                                        if controller == "adaptive" else " (vendor gets q_r')"),
                     fontsize=10)
        ax.set_xlabel("outer period T (ms)")
    axes[0].set_ylabel("vendor speed f: K_P, K_I x f, vendor period 0.5 ms / f")
    _colorbar(fig, mesh, list(axes), "max |e| over the last 5 s (deg)")
    fig.suptitle("inner_bandwidth: tracking error of joint_direct (grey: diverged at t)", fontsize=11)
    write_figure(png, fig, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_vendor_uncertainty(rows, png):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    s = summarize_vendor_uncertainty(rows)
    pairs = s["pairs"]
    ratios = np.array([p["ratio"] for p in pairs if p["ratio"] is not None])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.4))
    if ratios.size:
        bins = np.logspace(math.floor(np.log10(ratios.min()) * 4) / 4,
                           math.ceil(np.log10(ratios.max()) * 4) / 4 + 1e-9, 13)
        a1.hist(ratios, bins=bins, color="tab:blue", edgecolor="black")
        a1.set_xscale("log")
        _plain_log_axis(a1.xaxis)
        from matplotlib.ticker import MaxNLocator
        a1.yaxis.set_major_locator(MaxNLocator(integer=True))
        a1.axvline(1.0, color="red", ls="--", lw=1, label="ratio 1")
        a1.axvline(s["ratio_median"], color="black", lw=1.2, label=f"median {s['ratio_median']:.3g}")
        a1.legend(fontsize=8)
    a1.set_xlabel("max |e| last 5 s: adaptive / kinematic (same draw)")
    a1.set_ylabel("draws")
    rng_txt = ", ".join(f"{k} x [{lo:g}, {hi:g}]" for k, (lo, hi) in VENDOR_RANGES.items())
    a1.set_title(f"{len(pairs)} draws (seed {VENDOR_SEED}; per joint, log-uniform: {rng_txt})\n"
                 f"diverged: adaptive {s['adaptive_diverged']}, kinematic {s['kinematic_diverged']}",
                 fontsize=9)
    data = [[p[k] for p in pairs if isinstance(p[k], float)] for k in ("kinematic", "adaptive")]
    if any(data):
        a2.boxplot(data, tick_labels=["kinematic", "adaptive"], whis=(0, 100))
        for i, d in enumerate(data):
            a2.plot(np.full(len(d), i + 1) + np.linspace(-0.08, 0.08, len(d)), d, ".", color="tab:orange")
        a2.set_yscale("log")
        _plain_log_axis(a2.yaxis)
    a2.set_ylabel("max |e| over the last 5 s (deg)")
    a2.set_title("errors over the draws (converged runs)", fontsize=9)
    fig.suptitle("vendor_uncertainty: joint_direct at T = 20 ms, vendor gains and motor constants "
                 "unknown to the controller", fontsize=10)
    fig.tight_layout()
    write_figure(png, fig, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------
# the maps
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class MapSpec:
    name: str
    params: Tuple[str, ...]
    cells: Callable
    plot: Callable
    summarize: Callable
    title: str


MAPS = {
    "outer_rate": MapSpec("outer_rate", ("period", "gain_scale", "law"), outer_rate_cells,
                          plot_outer_rate, summarize_outer_rate,
                          "outer period against adaptation gain (paper gains x s)"),
    "two_rate": MapSpec("two_rate", ("period", "adaptation_period", "law"), two_rate_cells, plot_two_rate,
                        summarize_two_rate, "outer period against adaptation period (paper gains, two rates)"),
    "inner_bandwidth": MapSpec("inner_bandwidth", ("controller", "vendor_speed", "vendor_period", "period"),
                               inner_bandwidth_cells, plot_inner_bandwidth, summarize_inner_bandwidth,
                               "vendor loop speed against outer period, kinematic and adaptive"),
    "vendor_uncertainty": MapSpec(
        "vendor_uncertainty",
        ("draw", "seed", "controller") + tuple(f"{k}_{j}" for k in VENDOR_RANGES for j in (1, 2, 3)),
        vendor_uncertainty_cells, plot_vendor_uncertainty, summarize_vendor_uncertainty,
        "random vendor gains and motor constants, adaptive against kinematic"),
}
MAP_NAMES = tuple(MAPS)


def check_duration(names, *, quick=False, duration=None):
    """Refuse (InputError) a ``--duration`` that a cell of the maps ``names``
    cannot run for (its outer period or its vendor's command delay as long),
    before any cell runs (each such cell failed as a row of the map)."""
    from ..harness.scenarios import shortest_wait
    from ..validation import InputError
    if duration is None:
        return

    def cells_of(name, duration):
        return speedup_cells(quick, duration) if name == "speedup" else MAPS[name].cells(quick=quick,
                                                                                        duration=duration)
    for name in names:
        # a cell its making could not resolve (make_cell: cell_config) is resolved again for the reason
        for cell in (c for c in cells_of(name, duration) if c["config"].startswith(UNRESOLVED)):
            try:
                cell_scenario(cell)          # (checked as the loader checks a run: scenarios.check_fits_run)
            except InputError as e:
                # the longest wait of the cells at the map's own duration, if that is what stops this one
                waits = [max(shortest_wait(cell_scenario(c))) for c in cells_of(name, None)
                         if not c["config"].startswith(UNRESOLVED)]
                hint = (f"; its cells need a --duration above {max(waits):g} s"
                        if waits and max(waits) >= duration else "")
                raise InputError(f"map {name} with --duration {duration:g}: {e}{hint}") from None


def maps_dir(out):
    return Path(out) / "maps"


def finish_map(name, out):
    """Plot and summarize a map from its CSV; returns the summary."""
    spec = MAPS[name]
    d = maps_dir(out)
    rows = read_csv(d / f"{name}.csv")
    spec.plot(rows, d / f"{name}.png")
    summary = spec.summarize(rows)
    write_json(d / f"{name}.json", summary, indent=2, sort_keys=True, default=str)
    return summary


def run_map(name, out="results", *, quick=False, resume=False, workers=None, scheduler=None,
            duration=None, engine=None, progress=True):
    """Sweep one map (on ``engine``, else on one started with ``workers`` or
    ``scheduler``), write its CSV, PNG and summary JSON. Returns
    ``(summary, stats)`` with stats of the sweep (cells, skipped, executed)."""
    import contextlib
    spec = MAPS[name]
    cells = spec.cells(quick=quick, duration=duration)
    d = maps_dir(out)
    d.mkdir(parents=True, exist_ok=True)
    with (contextlib.nullcontext(engine) if engine is not None else _engine.start(workers, scheduler)) as e:
        _, stats = run_sweep(cells, d / f"{name}.csv", param_names=spec.params, engine=e,
                             resume=resume, progress=progress, order=_cost)
    summary = finish_map(name, out)
    return summary, stats


def speedup_cells(quick=False, duration=None):
    """A small sweep of equal-cost converging cells (main run's gains, 20 ms)."""
    n = SPEEDUP_QUICK_CELLS if quick else SPEEDUP_CELLS
    duration = duration or (QUICK_DURATION if quick else 20.0)
    y = scenario_yaml()
    scales = np.geomspace(0.25, 1.0, n)
    return [make_cell("speedup", {"period": REFERENCE_PERIOD, "gain_scale": round(float(s), 6)},
                      scenario_yaml=y, variant="joint_direct", set=_common(duration, REFERENCE_PERIOD),
                      scale={"gains.Lambda": float(s), "gains.Gamma_d": float(s)}) for s in scales]


def measure_speedup(out="results", *, quick=False, duration=None, repeats=2, progress=True):
    """Run the same small sweep on a LocalCluster of 1 and of 2 workers (both
    started and warmed up first, runs interleaved ``repeats`` times, the best
    of each kept) and write ``DIR/maps/speedup.json``."""
    import contextlib
    cells = speedup_cells(quick=quick, duration=duration)
    d = maps_dir(out)
    d.mkdir(parents=True, exist_ok=True)
    walls, utilization = {1: [], 2: []}, {1: [], 2: []}
    statuses = {}
    with contextlib.ExitStack() as stack:
        engines = {n: stack.enter_context(_engine.start(n, in_process=False)) for n in (1, 2)}
        for e in engines.values():
            _engine.warm_up(e)
        for _ in range(repeats):
            for n, e in engines.items():
                rows, stats = run_sweep(cells, d / f"speedup_{n}.csv", param_names=("period", "gain_scale"),
                                        engine=e, progress=progress)
                walls[n].append(stats["wall_seconds"])
                cpu = sum(r.get("cpu_seconds") or 0.0 for r in rows)
                utilization[n].append(cpu / (n * stats["wall_seconds"]))
                statuses[n] = sorted({r["status"] for r in rows})
    t1, t2 = min(walls[1]), min(walls[2])
    result = {"cells": len(cells), "duration_s": cells[0]["set"]["duration"], "quick": quick,
              "repeats": repeats, "wall_seconds_1_worker": t1, "wall_seconds_2_workers": t2,
              "all_walls": {str(k): v for k, v in walls.items()},
              "cpu_utilization": {str(k): v for k, v in utilization.items()}, "speedup": t1 / t2,
              "target": 1.8, "met": t1 / t2 >= 1.8, "cpu_count": os.cpu_count(),
              "load_average_after": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
              "statuses": {str(k): v for k, v in statuses.items()},
              "note": "wall time of the sweep only (clusters started and workers' imports done "
                      "before); cpu_utilization = CPU seconds of the cells / (workers x wall): well "
                      "below 1 means other processes shared the cores during that run"}
    write_json(d / "speedup.json", result, indent=2)
    return result


def run_maps(names, out="results", *, quick=False, resume=False, workers=None, scheduler=None,
             duration=None, progress=True):
    """Run several maps on one cluster; returns {name: (summary, stats)}."""
    results = {}
    start = time.perf_counter()
    with _engine.start(workers, scheduler) as engine:
        for name in names:
            results[name] = run_map(name, out, quick=quick, resume=resume, duration=duration,
                                    engine=engine, progress=progress)
    results["_wall_seconds"] = time.perf_counter() - start
    return results
