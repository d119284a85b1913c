"""The sweeps of the maps (``dynmod map``): cells, rows and their CSV, run
on the engine of :mod:`dynmod_drake.harness.engine` (Dask).

A *cell* is plain, picklable data (no Drake object crosses a process): the
scenario as YAML text, the name of one of its variants (``variants(scn)``),
and the overrides to apply to that variant::

    {"id": "outer_rate|gain_scale=1|period=0.02",   # unique, stable: the name of the cell
     "map": "outer_rate",
     "config": "cfg-...",       # config_hash of the run: a resumed sweep reuses a row only with both
     "params": {"period": 0.02, "gain_scale": 1.0},  # the CSV's parameter columns
     "scenario_yaml": "...", "variant": "joint_direct_paper_gains",
     "set": {"schedule.period": 0.02, "simulator.max_step_size": 0.0005, "duration": 10.0},
     "scale": {"gains.Lambda": 1.0, "gains.Gamma_d": 1.0}}

``run_cell`` (the task every worker runs) rebuilds the Scenario from the YAML,
applies ``set`` (dotted field paths, values as in the YAML) and then
``scale`` (a factor, or one factor per entry, on a number or a list of
numbers) as one change of ``scenarios.override`` (:func:`cell_scenario`), runs :func:`dynmod_drake.harness.runner.run` (with ``reuse``:
cells that differ only in the gains a context takes, ``runner.parameter_fields``,
share one built diagram per worker process) and returns one flat row of
plain numbers and strings. It never raises: an exception is a row with
``status: failed`` and the message; a run that diverges is a row with
``status: diverged`` and its reason.

:func:`run_sweep` runs the cells on an :class:`~dynmod_drake.harness.engine.Engine`
(:mod:`dynmod_drake.harness.engine`: a ``LocalCluster`` with one single-threaded
worker process per core, or a running scheduler), prints a line per cell and
a progress bar, and appends each row to the CSV as soon as it arrives, so an
interrupted sweep keeps what it has; with ``resume`` the cells already in the
CSV are skipped (except those whose worker was lost, ``status: lost``) if
they were made with the same configuration (``config``: ``scenarios.config_hash``
of the resolved run, the identity ``dynmod reproduce`` and the studies use
too: another ``--duration`` runs again) and by the same version of the code
(``code``: ``version.code_version``).
"""
import csv
import functools
import math
import os
import time
from pathlib import Path

from ..harness.engine import Task, error_message
from ..harness.scenarios import where_else, override
from ..version import code_version

#: statuses of a row; "lost" (the task, not the cell, failed: worker died,
#: cancelled) is retried by a resumed sweep, the others are final results.
STATUSES = ("converged", "diverged", "failed", "lost")

#: the result columns of every row, after the cell's parameter columns
RESULT_COLUMNS = ("status", "diverged", "diverged_at", "reason", "max_error_last_5s",
                  "rms_error_last_5s", "final_error", "sampled_data_index", "index_last_5s", "index_crossed_at",
                  "Lambda", "sim_seconds", "wall_seconds", "cpu_seconds", "error")


def cell_id(map_name, params):
    """The stable id of a cell: map name and sorted parameters."""
    def fmt(v):
        return f"{v:.6g}" if isinstance(v, float) else str(v)
    return "|".join([map_name] + [f"{k}={fmt(v)}" for k, v in sorted(params.items())])


@functools.lru_cache(maxsize=8)
def _variant(scenario_yaml, variant):
    from ..harness.scenarios import loads_scenario, variants
    return variants(loads_scenario(scenario_yaml))[variant]


def cell_scenario(cell, *, source=None):
    """The resolved Scenario of a cell: its variant with ``set`` and ``scale``
    applied, validated (an InputError naming ``source``, default the cell's id)."""
    from ..harness.scenarios import validate
    scn = apply_overrides(_variant(cell["scenario_yaml"], cell["variant"]), cell.get("set"), cell.get("scale"))
    return validate(scn, source or cell["id"], resolved=True)


#: the start of the config of a cell that cannot be resolved (it fails when run, saying why)
UNRESOLVED = "cfg-unresolved-"


def cell_config(scenario_yaml, variant, set=None, scale=None):
    """The identity of what a cell runs: ``scenarios.config_hash`` of its
    resolved scenario (a resumed sweep reuses a row only if it was made with
    the same run); a cell that cannot be resolved (it will fail and say why)
    is identified by its inputs."""
    import hashlib
    import json
    from ..harness.scenarios import config_hash
    cell = {"scenario_yaml": scenario_yaml, "variant": variant, "set": set, "scale": scale, "id": "cell"}
    try:
        return "cfg-" + config_hash(cell_scenario(cell))
    except Exception:       # the run will fail with the reason; the row keeps what was asked
        text = json.dumps([scenario_yaml, variant, set or {}, scale or {}], sort_keys=True)
        return UNRESOLVED + hashlib.sha256(text.encode()).hexdigest()[:16]


def make_cell(map_name, params, *, scenario_yaml, variant, set=None, scale=None):
    """A cell (plain data) with its id and the hash of its configuration."""
    return {"id": cell_id(map_name, params), "map": map_name, "params": dict(params),
            "config": cell_config(scenario_yaml, variant, set, scale),
            "scenario_yaml": scenario_yaml, "variant": variant,
            "set": dict(set or {}), "scale": dict(scale or {})}


def _current(scn, path):
    """The value of the dotted field path ``path`` of ``scn``, checked."""
    obj = scn
    for part in path.split("."):
        if part.startswith("_") or not hasattr(obj, part) or callable(getattr(obj, part)):
            raise ValueError(f"override {path!r}: no field {part!r} in {type(obj).__name__}{where_else(part)}")
        obj = getattr(obj, part)
    return obj


def apply_overrides(scn, set=None, scale=None):
    """A copy of Scenario ``scn`` with ``set`` (dotted path -> value) and then
    ``scale`` (dotted path -> factor or list of factors) applied, as one
    change of ``scenarios.override``. An unknown field or a non-numeric
    scaled field is a ValueError."""
    changes = {}

    def put(path, value):
        node = changes
        *parents, name = path.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[name] = value

    for path, value in (set or {}).items():
        old = _current(scn, path)
        if isinstance(old, list) and not isinstance(value, list):
            raise ValueError(f"override {path!r} must be a list, got {value!r}")
        put(path, list(value) if isinstance(value, list) else value)
    for path, factor in (scale or {}).items():
        old = (set or {}).get(path, _current(scn, path))
        if isinstance(old, list):
            values = [float(v) for v in old]
            if isinstance(factor, list):
                if len(values) == 1:
                    values = values * len(factor)
                if len(values) != len(factor):
                    raise ValueError(f"override {path!r}: {len(factor)} factors for {len(values)} entries")
                new = [v * float(f) for v, f in zip(values, factor)]
            else:
                new = [v * float(factor) for v in values]
        elif isinstance(old, (int, float)) and not isinstance(old, bool) and not isinstance(factor, list):
            new = float(old) * float(factor)
        else:
            raise ValueError(f"override {path!r}: cannot scale {old!r} by {factor!r}")
        put(path, new)
    return override(scn, changes, where="override")


def _number(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def base_row(cell):
    """The parameter part of a row."""
    row = {"id": cell["id"], "map": cell["map"], "config": cell.get("config", ""), "code": code_version()}
    row.update(cell["params"])
    return row


def run_cell(cell):
    """The task: run one cell and return its row (never raises)."""
    row = base_row(cell)
    start, cpu = time.perf_counter(), time.process_time()
    try:
        from ..harness.runner import run
        scn = cell_scenario(cell)
        result = run(scn, reuse=True)     # one diagram per structure and process, a context per cell
        m = result.metrics
        row.update(
            status="diverged" if m["diverged"] else "converged", diverged=bool(m["diverged"]),
            diverged_at=_number(m["diverged_at"]), reason=m.get("diverged_reason", ""),
            max_error_last_5s=_number(m["max_error_last_5s"]),
            rms_error_last_5s=_number(m["rms_error_last_5s"]),
            final_error=_number(m["final_error"]),
            sampled_data_index=_number(m.get("sampled_data_index")),
            **_index_series(result.log, scn, m),
            Lambda=None if scn.kinematic_baseline else float(max(scn.gains.Lambda)),
            sim_seconds=_number(m["sim_seconds"]), error="")
    except Exception as e:      # a failed cell is a result
        row.update(status="failed", diverged=None, error=error_message(e))
    row["wall_seconds"] = time.perf_counter() - start
    row["cpu_seconds"] = time.process_time() - cpu
    return row


def _index_series(log, scn, metrics):
    """From the logged tau_hat: the sustained index (max over the last 5 s of
    T Lambda_i tau_hat_i^2) and the first time the index reached 2 (what an
    online monitor of the sampled-data bound would flag)."""
    import numpy as np
    out = {"index_last_5s": None, "index_crossed_at": None}
    if scn.kinematic_baseline or "tau_hat" not in log or len(log["t"]) < 2:
        return out
    t, tau = np.asarray(log["t"]), np.asarray(log["tau_hat"], float)
    lam = np.resize(np.asarray(scn.gains.Lambda, float), tau.shape[1])
    with np.errstate(over="ignore", invalid="ignore"):
        index = np.max(scn.schedule.period * lam * tau ** 2, axis=1)
    index = np.where(np.isfinite(index), index, np.inf)
    sel = (t >= metrics["sim_seconds"] - 5.0 - 1e-9) & np.isfinite(index)
    if np.any(sel):
        out["index_last_5s"] = float(np.max(index[sel]))
    crossed = np.nonzero(index >= 2.0)[0]
    if crossed.size:
        out["index_crossed_at"] = float(t[crossed[0]])
    return out


def lost_row(cell, error):
    row = base_row(cell)
    row.update(status="lost", error=error)
    return row


def row_failed(row):
    """A cell's row that records a failure (the cell's run raised, or its task was lost)."""
    return row.get("status") in ("failed", "lost")


def row_line(row):
    """The line printed for a finished cell."""
    if row_failed(row):
        return f"{row['status']}: {row['error']}"
    if row["status"] == "diverged":
        return f"diverged at {row['diverged_at']:.3g} s"
    last = row["max_error_last_5s"]
    return f"converged, max error last 5 s {'n/a' if last is None else f'{last:.4g}'}"


# ---------------------------------------------------------------------------
# CSV
# ---------------------------------------------------------------------------
def fieldnames(param_names):
    return ["id", "map", "config", "code"] + list(param_names) + list(RESULT_COLUMNS)


def _parse(value):
    if value in ("", None):
        return None
    if value in ("True", "False"):
        return value == "True"
    try:
        return int(value)
    except ValueError:
        pass
    try:
        return float(value)
    except ValueError:
        return value


def read_csv(path):
    """The rows of a map CSV, values parsed back to numbers / booleans / None
    (a row cut short, the last one of a command killed while writing it, is
    left out: its cell runs again)."""
    path = Path(path)
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        return [{k: _parse(v) for k, v in r.items()} for r in csv.DictReader(f)
                if None not in r and None not in r.values()]


class CsvStream:
    """Rows appended (and flushed) one at a time."""

    def __init__(self, path, columns, keep=()):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.columns = list(columns)
        tmp = self.path.with_suffix(".csv.tmp")
        with tmp.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self.columns, extrasaction="ignore")
            w.writeheader()
            for row in keep:
                w.writerow(row)
        os.replace(tmp, self.path)
        self._file = self.path.open("a", newline="")
        self._writer = csv.DictWriter(self._file, fieldnames=self.columns, extrasaction="ignore")

    def write(self, row):
        self._writer.writerow({k: ("" if v is None else v) for k, v in row.items()})
        self._file.flush()

    def close(self):
        self._file.close()


def run_sweep(cells, csv_path, *, param_names, engine, resume=False, progress=True, order=None):
    """Run ``cells`` on ``engine`` (:func:`dynmod_drake.harness.engine.start`),
    streaming rows to ``csv_path``.

    Returns ``(rows, stats)``: every row of the CSV (kept from a resumed file
    and new) and ``{"cells", "skipped", "executed", "failed", "wall_seconds"}``
    (``failed``: rows of the CSV that record a failure). The
    cost ``order(cell)`` (default: equal) decides which cells start first
    (the expensive ones, for a better finish)."""
    keep = []
    if resume:      # a row is reused only if made with the same configuration (duration, scenario, ...)
        wanted = {(c["id"], c.get("config", "")) for c in cells}     # and by this version of the code
        keep = [r for r in read_csv(csv_path)
                if r.get("status") in STATUSES and r["status"] != "lost"
                and (r.get("id"), r.get("config") or "") in wanted and r.get("code") == code_version()]
    done = {r["id"] for r in keep}
    todo = [c for c in cells if c["id"] not in done]
    stream = CsvStream(csv_path, fieldnames(param_names), keep=(
        {k: ("" if v is None else v) for k, v in r.items()} for r in keep))
    rows = list(keep)

    def handle(d):
        row = lost_row(d.task.args[0], d.error) if d.error else d.value
        stream.write(row)
        rows.append(row)

    start = time.perf_counter()
    try:
        engine.run([Task(c["id"], run_cell, (c,), cost=order(c) if order else 1.0, line=row_line,
                         failed=row_failed) for c in todo],
                   handle=handle, progress=progress, desc=Path(csv_path).stem, unit="cell")
    finally:
        stream.close()
    stats = {"cells": len(cells), "skipped": len(done), "executed": len(todo),
             "failed": sum(map(row_failed, rows)), "wall_seconds": time.perf_counter() - start}
    return rows, stats


__all__ = ["make_cell", "cell_id", "apply_overrides", "run_cell", "run_sweep", "read_csv",
           "STATUSES", "RESULT_COLUMNS"]
