"""Metrics of a run: the entries of metrics.json (their names are a contract:
the report, the maps and user scripts read them)."""
import math

import numpy as np

UNITS = {"joint": "deg", "task": "m"}
#: the unit of a joint coordinate in the report, by joint type (rad shown in deg)
JOINT_UNITS = {"revolute": "deg", "prismatic": "m"}


def units_of(error_kind, joint_units=None):
    """The report's unit of an error: "m" in task space; in joint space "deg"
    (revolute joints, or ``joint_units`` None), "m" (prismatic) or "deg, m"."""
    if error_kind != "joint" or not joint_units:
        return UNITS[error_kind]
    kinds = sorted(set(joint_units))
    return kinds[0] if len(kinds) == 1 else "deg, m"


def in_units(values, error_kind, joint_units=None):
    """Joint-space values (rows of per-joint rad or m, or their rates) in the
    report's units: the revolute joints' in degrees."""
    x = np.asarray(values, float)
    if error_kind != "joint":
        return x
    if not joint_units:
        return np.degrees(x)
    scale = np.array([180.0 / np.pi if u == "deg" else 1.0 for u in joint_units])
    return x * scale


def _finite_or_none(x):
    x = float(x)
    return x if math.isfinite(x) else None


def error_norms(log, error_kind, joint_units=None):
    """Norm of the tracking error at each logged time, in the report's units
    (``joint_units``: "deg" or "m" per joint, from the joint types; None: deg)."""
    e = in_units(log["error"], error_kind, joint_units)
    with np.errstate(over="ignore"):              # a huge error of a diverged run: inf
        return np.linalg.norm(e, axis=1) if e.size else np.zeros(0)


def rms_per_period(t, norms, period, t_end):
    """RMS of the error norm over each complete period [k P, (k+1) P) of the
    desired trajectory that ended by ``t_end`` (a diverged run: the periods
    before it diverged): how the accuracy evolves while the estimates adapt.
    A period with a non-finite sample gives None; one with fewer than two
    samples ends the list (the log samples too coarsely for that period)."""
    out = []
    k = 0
    while (k + 1) * period <= t_end + 1e-9:
        sel = (t >= k * period) & (t < (k + 1) * period)
        if np.count_nonzero(sel) < 2:
            break
        with np.errstate(over="ignore", invalid="ignore"):
            out.append(_finite_or_none(np.sqrt(np.mean(norms[sel] ** 2))))
        k += 1
    return out


def compute_metrics(log, *, error_kind, duration, sim_seconds, wall_seconds,
                    diverged, diverged_at=None, reason="", first_period=None, joint_units=None):
    """The metrics of one run. ``first_period``: the period of the desired
    trajectory, for ``rms_error_after_first_period`` (None: not periodic,
    or the run diverged) and ``rms_error_per_period``; ``joint_units``: the
    unit of each joint ("deg" revolute, "m" prismatic; None: all deg)."""
    t = np.asarray(log.get("t", []), float)
    norms = error_norms(log, error_kind, joint_units)
    ok = np.isfinite(norms)
    t_ok, n_ok = t[ok], norms[ok]

    def window_max(lo, hi):
        sel = (t_ok >= lo) & (t_ok <= hi)
        return _finite_or_none(n_ok[sel].max()) if np.any(sel) else None

    t_end = float(sim_seconds)
    last = t_ok >= t_end - 5.0 - 1e-9
    last10 = t_ok >= t_end - 10.0 - 1e-9
    m = {
        "error_kind": error_kind,
        "units": units_of(error_kind, joint_units),
        "final_error": _finite_or_none(n_ok[-1]) if n_ok.size else None,
        "max_error_last_5s": window_max(t_end - 5.0 - 1e-9, t_end),
        "max_error_first_5s": window_max(0.0, 5.0),
        "rms_error": _finite_or_none(np.sqrt(np.mean(n_ok ** 2))) if n_ok.size else None,
        "rms_error_last_5s": _finite_or_none(np.sqrt(np.mean(n_ok[last] ** 2))) if np.any(last) else None,
        "rms_error_last_10s": _finite_or_none(np.sqrt(np.mean(n_ok[last10] ** 2))) if np.any(last10) else None,
        "sim_seconds": t_end,
        "duration": float(duration),
        "wall_seconds": float(wall_seconds),
        "diverged": bool(diverged),
        "diverged_at": None if diverged_at is None else float(diverged_at),
        "diverged_reason": reason,
        "rms_error_after_first_period": None,
    }
    if first_period is not None and not diverged:
        after = t_ok > first_period
        if np.any(after):
            m["rms_error_after_first_period"] = _finite_or_none(np.sqrt(np.mean(n_ok[after] ** 2)))
    if first_period is not None:
        m["rms_error_per_period"] = rms_per_period(t, norms, first_period, t_end)
    if "q_c" in log and "q_r" in log:
        d = np.abs(np.asarray(log["q_c"]) - np.asarray(log["q_r"]))
        d = d[np.all(np.isfinite(d), axis=1)]
        m["max_abs_qc_minus_qr"] = _finite_or_none(d.max()) if d.size else None
    for name in ("w_hat", "w_I_hat", "a_d_hat"):
        if name in log:
            x = np.asarray(log[name])
            x = x[np.all(np.isfinite(x), axis=1)]
            m[f"max_abs_{name}"] = _finite_or_none(np.abs(x).max()) if x.size else None
            # total variation (sum of |increments|, all entries): how much an estimate wanders
            m[f"total_variation_{name}"] = _finite_or_none(np.abs(np.diff(x, axis=0)).sum()) if len(x) > 1 else None
    return m


def limit_metrics(values, lower, upper, *, period, joint_units):
    """How far logged joint values (positions or velocities, one row per
    sample taken every ``period`` s) went outside [lower, upper] of the model
    file: ``seconds_outside`` (samples with any joint outside, times the
    period), ``max_excess`` (the largest distance beyond a limit, in the
    joints' units: deg or deg/s for a revolute joint, m or m/s for a
    prismatic one), ``max_excess_per_joint`` (each joint's, in its own unit),
    ``joints`` (the indices of those that went outside) and ``units``.
    Non-finite samples (a diverged run) are left out."""
    x = np.asarray(values, float)
    x = x[np.all(np.isfinite(x), axis=1)] if x.size else x.reshape(0, len(lower))
    with np.errstate(invalid="ignore"):
        excess = np.maximum(np.maximum(x - upper, lower - x), 0.0)
    excess = in_units(excess, "joint", joint_units)
    outside = np.any(excess > 0, axis=1)
    return {"seconds_outside": float(np.count_nonzero(outside) * period),
            "max_excess": float(excess.max()) if excess.size else 0.0,
            "max_excess_per_joint": [float(e) for e in excess.max(axis=0)] if excess.size else [0.0] * len(lower),
            "joints": [int(j) for j in np.nonzero(np.any(excess > 0, axis=0))[0]],
            "units": units_of("joint", joint_units)}


def saturation_metrics(voltage, limit):
    """The share of the logged samples in which the vendor's (saturated)
    voltage was at its limit on any joint, and per joint."""
    u = np.abs(np.asarray(voltage, float))
    u = u[np.all(np.isfinite(u), axis=1)]
    if not u.size:
        return None, []
    at = u >= np.asarray(limit, float) * (1 - 1e-12)
    return float(np.mean(np.any(at, axis=1))), [float(f) for f in np.mean(at, axis=0)]


def physics_flags(m):
    """Short texts of what a real controller would flag in a run's metrics
    (the console line and the report's status): the model's joint limits
    exceeded, the voltage limit active."""
    flags = []
    for kind in ("position", "velocity"):
        lim = (m.get("joint_limits") or {}).get(kind)
        if lim and lim["seconds_outside"] > 0:
            flags.append(f"{kind} limits exceeded {fmt_number(lim['seconds_outside'])} s "
                         f"(by {fmt_number(lim['max_excess'])} {lim['units']})")
    if m.get("voltage_saturated_fraction"):
        flags.append(f"voltage limit active {fmt_number(100 * m['voltage_saturated_fraction'])}% of the time")
    return flags


def fmt_number(x):
    """A metric for a table or a line: 4 significant digits, "n/a" for None."""
    if x is None:
        return "n/a"
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)
