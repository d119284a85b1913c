"""The ``dynmod`` command line (a contract: scripts rely on its commands).

    dynmod [--debug] COMMAND ...
    dynmod list
    dynmod robots MODEL|SCENARIO.yaml [--joints J1,J2,...]
    dynmod reproduce [NAME ...] [--out DIR] [--jobs N] [--scheduler ADDRESS] [--duration SECONDS]
                     [--no-robustness] [--meshcat] [--force]
    dynmod robustness [--out DIR] [--jobs N] [--scheduler ADDRESS] [--robust-duration SECONDS] [--resume]
    dynmod faults [--out DIR] [--jobs N] [--scheduler ADDRESS] [--quick] [--resume]
    dynmod bench [--out FILE]
    dynmod map NAME [--out DIR] [--quick] [--resume] [--workers N] [--scheduler ADDRESS] [--duration S]
               [--no-progress]
    dynmod run SCENARIO --robot sim|ur [--host ADDRESS] [--dry-run] [--out DIR] [--name RUN] [--period S]
               [--duration S] [--speed-acceleration A] [--lockstep] [--force]
    dynmod ursim SCENARIO [--version 3.15|5.11] [--name RUN] [--protective-stop-at S] [--joint-speed-limit W]
    dynmod convert SCENARIO.yaml [--out NEW.yaml]

SCENARIO: a scenario file, a shipped experiment's name or run, or ``FILE::RUN``.

Runs go to the engine of :mod:`dynmod_drake.harness.engine`: one worker process per
core by default (``--jobs``/``--workers``; 1: in this process), or the
workers of a running Dask scheduler (``--scheduler``). Each run prints a line
as it finishes (and writes its own ``DIR/NAME/metrics.json``); a run that
fails is reported (and the exit code is 1), the others go on. Bad input is
refused before any work with one line and exit code 2 (``--debug``: the
traceback before it, the same exit code); Ctrl-C exits with 130, keeping every finished run, and SIGTERM
(SIGHUP) does the same with 143 (129). Each command claims its output folder
(one writer per folder) and writes each run's folder whole (docs/reliability.md).
"""
import argparse
import errno
import functools
import json
import math
import os
import signal
import sys
import threading
import time
import traceback
import warnings
from pathlib import Path

import numpy as np

from ..harness import stopping
from ..harness.engine import Task, TaskStore, default_workers, run_tasks, scenario_cost
from ..harness.files import naming, write_json
from ..harness.scenarios import (at_duration, check_fits_run, config_hash, default_runs, experiment_files, load_scenario,
                                 names_in, scenario_path, scenario_runs)
from ..version import code_version
from ..validation import InputError
from .outputs import (RUN_FAILED, RUN_METRICS, claim, clear_leftovers, collect_runs, kept_run, release,
                      remove_run, replace_run_folder, run_hash, run_state, writable_file)


class UsageError(Exception):
    pass


def _write_json(path, data):
    """Write JSON whole (an interrupted write leaves the old file or none; a failed one names the file)."""
    write_json(path, data, indent=2, sort_keys=True)


def _is_path(name, known=()):
    """Whether a name on the command line is a scenario file: a .yaml/.yml
    suffix (any case), a path with a folder, or a file that exists and is
    not the name of a shipped run."""
    return Path(name).suffix.lower() in (".yaml", ".yml") or os.sep in name or (
        name not in known and os.path.isfile(name))      # (os.path: False for a name too long, no OSError)


def _shipped_names():
    """{run name or alias: (file, experiment, run name)} of the shipped experiments."""
    valid = {}
    for exp, path in experiment_files().items():
        _, runs, aliases = names_in(path)        # (the files of the runs named are loaded below)
        for name, run_name in [(run_name, run_name) for run_name in runs] + list(aliases.items()):
            if name in valid:
                raise InputError(f"{path.name}: the run name or alias {name!r} is also used by "
                                 f"{valid[name][0].name}")
            valid[name] = (path, exp, run_name)
    return valid


def _close(name, valid):
    """"; did you mean A, B?" with the names of ``valid`` close to ``name`` (of any case), or ""."""
    import difflib
    by_lower = {}
    for v in sorted(valid):
        by_lower.setdefault(v.lower(), v)
    close = [by_lower[c] for c in difflib.get_close_matches(name.lower(), list(by_lower), n=5, cutoff=0.6)]
    return f"; did you mean {', '.join(close)}?" if close else ""


def _unknown(name, valid):
    """The UsageError of a name that is not one of ``valid``: the close ones named."""
    return UsageError(f"unknown experiment {name!r}{_close(name, valid)}"
                      " (dynmod list shows every experiment and run; or give the path of a scenario .yaml file)")


#: FILE::RUN on the command line: the run RUN (or alias) of the scenario file FILE alone
RUN_OF_A_FILE = "::"
#: the runs a message lists of a file (its six variants and a few extra runs)
RUNS_LISTED = 12


def _names_a_run_of_a_file(name):
    """Whether ``name`` is FILE::RUN (not a file whose own name holds "::")."""
    return RUN_OF_A_FILE in name and not os.path.isfile(name)


def _run_of_a_file(name):
    """(the scenario file, the run's name) of a FILE::RUN name (RUN may be an
    alias); a run the file does not make is a UsageError naming the close ones."""
    file, _, run = name.rpartition(RUN_OF_A_FILE)
    if not file or not run:
        raise UsageError(f"{name!r}: give a scenario file and one of its runs as FILE::RUN")
    shipped = experiment_files()
    # EXPERIMENT::RUN too: a shipped experiment's name is the experiment, as on its own (_is_path)
    path = shipped[file] if file in shipped and not _is_path(file, shipped) else scenario_path(file)
    scn = load_scenario(path)           # a missing, unreadable or bad file: its own message
    runs = {r: r for r in scenario_runs(path)} | dict(scn.aliases)
    if run not in runs:
        names = list(scenario_runs(path))
        listed = ", ".join(names[:RUNS_LISTED]) + (f", and {len(names) - RUNS_LISTED} more" if len(names) > RUNS_LISTED
                                                   else "")
        raise UsageError(f"{file} has no run {run!r}{_close(run, runs)} (its runs: {listed})")
    return path, runs[run]


def _resolve(names):
    """Map requested names to [(scenario file, [run names] or None: its
    default runs)], in order. A file or an experiment named makes its
    default runs, and every run named besides (those marked ``on_demand``
    too), whatever the order of the names; FILE::RUN makes that run of the
    file (and no other unless named)."""
    files = experiment_files()
    if not names:
        return [(path, None) for path in files.values()]
    valid = _shipped_names()
    shipped = set(valid)
    for name in names:         # the scenario files named: their runs (on-demand ones, aliases) are named too
        if not _names_a_run_of_a_file(name) and _is_path(name, shipped):
            path = scenario_path(name)
            scn = load_scenario(path)           # a missing, unreadable or bad file: its own message
            for run_name, target in [(r, r) for r in scenario_runs(path)] + list(scn.aliases.items()):
                # a shipped run of that name stays the shipped one (a file of a shipped experiment's
                # name in the same command is then refused: two files of one name)
                valid.setdefault(run_name, (path.resolve(), scn.name, target))
    plan = {}                  # path -> [whole experiment?, runs named]
    for name in names:
        if _names_a_run_of_a_file(name):       # FILE::RUN: that run of the file alone
            path, run_name = _run_of_a_file(name)
            entry = plan.setdefault(path.resolve(), [False, []])
            if run_name not in entry[1]:
                entry[1].append(run_name)
            continue
        if _is_path(name, shipped):
            plan.setdefault(scenario_path(name).resolve(), [False, []])[0] = True
            continue
        if name not in valid:
            raise _unknown(name, valid)
        path, exp, run_name = valid[name]
        entry = plan.setdefault(path, [False, []])
        if run_name == exp:
            entry[0] = True
        elif run_name not in entry[1]:
            entry[1].append(run_name)
    resolved = []
    for path, (whole, named) in plan.items():
        if whole and named:
            made = scenario_runs(path)
            defaults = default_runs(load_scenario(path), made)
            named = defaults + [r for r in made if r in named and r not in defaults]
        resolved.append((path, named if named else None))
    return resolved


def _run_one(path, run_name, out, duration, expected_hash=None, live=False):
    """Task: run one variant, write its plots, log and metrics
    (``out/NAME/metrics.json``, with its configuration hash) whole (a
    temporary folder, renamed last: outputs.replace_run_folder), return its
    metrics and log. ``live``: show the robot moving on this process's
    Meshcat during the run (``--meshcat``)."""
    from .plotting import plot_run
    from ..harness.runner import run
    scn = at_duration(scenario_runs(path)[run_name], duration)
    digest = config_hash(scn)
    if expected_hash is not None and digest != expected_hash:
        raise RuntimeError(f"{path} or a file it reads changed since the command started (its run {run_name} "
                           "is another configuration now)")
    if live:
        from .replay import LiveView
        result = run(scn, on_sample=LiveView(scn))
    else:
        result = run(scn)
    final = Path(out) / run_name

    def fill(folder):
        from ..harness.recipes import ERROR_KIND
        from .replay import write_replay
        with naming(final / "log.npz"):
            np.savez_compressed(folder / "log.npz", **result.log)
        with naming(final):
            result.metrics["figures"] = plot_run(result.log, title=run_name, error_kind=ERROR_KIND[scn.controller],
                                                 outdir=folder, joint_units=result.metrics.get("joint_units"))
        with naming(final / "replay.html"):
            result.metrics["replay"] = write_replay(scn, result.log, folder)
        result.metrics["config_hash"] = digest
        result.metrics["code"] = code_version()
        result.metrics["scenario_file"] = str(path)
        with naming(final / RUN_METRICS):
            _write_json(folder / RUN_METRICS, result.metrics)
    replace_run_folder(out, run_name, fill)
    return result


def _run_line(result):
    """The line printed for a finished run."""
    from ..harness.metrics import fmt_number, physics_flags
    m = result.metrics
    status = f"diverged at {m['diverged_at']:.3f} s" if m["diverged"] else "ok"
    line = (f"{status:22s} final {fmt_number(m['final_error'])} {m['units']}, "
            f"max last 5 s {fmt_number(m['max_error_last_5s'])}")
    if m["diverged"] and m.get("diverged_reason"):     # the numbers are of the last sample before it
        line += f" (diverged: {' '.join(str(m['diverged_reason']).split())[:160]})"
    flags = physics_flags(m)
    if flags:
        line += "; " + "; ".join(flags)
    if m.get("warnings"):
        line += f"\n    warning{'s' if len(m['warnings']) > 1 else ''}: " + " | ".join(m["warnings"])
    skipped = (m.get("replay") or {}).get("skipped")
    if skipped:
        line += f"\n    {skipped}"
    for note in (m.get("replay") or {}).get("notes", []):
        line += f"\n    replay: {note}"
    return line


def _run_task(path, run, run_name, out, duration, live=False):
    """The task of one run (``run``: the run's scenario; ``duration``: --duration)."""
    run = at_duration(run, duration)
    if duration is not None:
        try:
            check_fits_run(run, "--duration")
        except InputError as e:
            raise InputError(f"{Path(path).name}: {e} (in the run {run_name})") from None
    return Task(run_name, _run_one, (str(path), run_name, str(out), duration, config_hash(run), live),
                cost=scenario_cost(run), line=_run_line)


def check_reuse(out, tasks, force):
    """Refuse (InputError) to write a run where something that is not a run
    is (a file, a symbolic link, a folder of other files), or into a folder
    that holds a run of another configuration; with ``force``, those runs
    are removed first (a user's own files in their folders stay, and move
    into the new runs). A damaged run (no readable metrics) is made again."""
    clash = []
    for t in tasks:
        state, seen = run_state(out / t.key)
        if state == "other":
            raise InputError(f"--out {out}: {seen}, where the run {t.key} goes: remove it or give another --out")
        if state == "run" and seen != t.args[4]:
            clash.append(t.key)
    if clash and not force:
        raise InputError(
            f"--out {out}: {len(clash)} run folder(s) hold results of another configuration "
            f"({', '.join(clash[:3])}{', ...' if len(clash) > 3 else ''}): give another --out, "
            "or --force to replace them")
    for name in clash:          # before any run starts (an interrupted command mixes no configurations)
        try:
            remove_run(out / name)
        except OSError as e:        # (a read-only mount, a file of another user's)
            raise InputError(f"--out {out}: cannot remove the run {name} of another configuration that --force "
                             f"replaces ({e.strerror}: {e.filename}): give a folder you can write") from None
    clear_leftovers(out, [t.key for t in tasks])


def _check_names(out, experiments, tasks):
    """One experiment name and one run name per file in a command, and no
    run named like a folder that a study writes in ``out``."""
    from ..studies import faults, robustness
    owners, files = {}, {}
    for path, scn in experiments:
        if owners.setdefault(scn.name, path) != path:
            raise InputError(f"{path}: its name {scn.name} is that of {owners[scn.name]} too, in the same "
                             "command (their runs would share folders): run them into different --out folders")
    for t in tasks:
        if files.setdefault(t.key, t.args[0]) != t.args[0]:
            raise InputError(f"{t.args[0]}: its run {t.key} is a run of {files[t.key]} too, in the same command: "
                             "run them into different --out folders")
    studies = {robustness.RUNS_FOLDER: "robustness", faults.FOLDER: "faults", "maps": "map"}
    for t in tasks:
        if t.key in studies:
            raise InputError(f"--out {out}: the run {t.key} would write where dynmod {studies[t.key]} writes; "
                             "rename the experiment")
        if t.key in REPORT_FILES:
            raise InputError(f"--out {out}: the run {t.key} would be a folder where this command writes its "
                             f"{t.key}; rename the experiment")


def _keep_failure(out):
    """The engine's handler: a failed run's message in ``out/NAME/failed.json``
    (the folder replaced: its older results removed); the worker wrote a
    finished run's folder. A failure that cannot be recorded is a line, and
    the other runs go on."""
    def handle(d):
        if d.error and d.task.fn is _run_one:
            try:
                replace_run_folder(out, d.task.key, lambda folder: _write_json(
                    folder / RUN_FAILED, {"error": d.error, "config_hash": d.task.args[4]}))
            except OSError as e:
                print(f"dynmod: could not record the failure of {d.task.key} in {out / d.task.key} "
                      f"({e.strerror or e})", file=sys.stderr)
    return handle


#: the entries of metrics.json that list the figures of several runs, {experiment: figure(s)}
COMPARISON_KEYS = ("_comparisons", "_error_panels", "_rms_per_period")


def _on_disk(folder, listed):
    """Of ``listed`` (a figure's name, or a list of them), those in ``folder``; None if none is."""
    if isinstance(listed, str):
        return listed if (folder / listed).is_file() else None
    kept = [f for f in listed if isinstance(f, str) and (folder / f).is_file()] if isinstance(listed, list) else []
    return kept or None


def rebuild_metrics(out, extra=None):
    """``out/metrics.json`` from the runs kept on disk (and the figures of
    the comparisons, ``extra``, plus those of earlier commands); returns it."""
    metrics_file = out / "metrics.json"
    try:
        old = json.loads(metrics_file.read_text()) if metrics_file.is_file() else {}
    except ValueError:
        old = {}
    runs, failed = collect_runs(out)
    metrics = {k: v for k, v in (old if isinstance(old, dict) else {}).items()
               if k.startswith("_") and k != "_failed"}
    for key, value in (extra or {}).items():
        metrics.setdefault(key, {}).update(value)
    for key in COMPARISON_KEYS:        # the figures of several runs that are on disk (a run made again removes them)
        figures = metrics.get(key)
        if isinstance(figures, dict):       # (None: the experiment has no such figure)
            kept = {name: None if listed is None else _on_disk(out / name, listed) for name, listed in figures.items()}
            metrics[key] = {name: f for name, f in kept.items() if f is not None or figures[name] is None}
    metrics.update(runs)
    if failed:
        metrics["_failed"] = failed
    _write_json(metrics_file, metrics)
    return metrics


#: what a command that writes a report finds at the top of its --out (absent or of this kind)
REPORT_FILES = ("metrics.json", "report.md")


def cmd_list(_args):
    print("dynmod reproduce runs every experiment's 'runs' (each paper figure with its comparisons, "
          "the robust law, the two-rate loop and the extra runs a finding needs) and the UR10 robustness "
          "pairs; 'by name only': diagnostics and long characterizations, run with dynmod reproduce RUN_NAME.")
    for name, path in experiment_files().items():
        scn, runs = load_scenario(path), scenario_runs(path)
        defaults = default_runs(scn, runs)
        print(f"{name:24s} {scn.figures:14s} {scn.description}")
        print(f"{'':24s} runs: " + ", ".join(defaults))
        named_only = [r for r in runs if r not in defaults]
        if named_only:
            print(f"{'':24s} by name only: " + ", ".join(named_only))
        if scn.aliases:
            print(f"{'':24s} also: " + ", ".join(f"{a} = {r}" for a, r in scn.aliases.items()))
    return 0


def cmd_convert(args):
    """A scenario file of the earlier layout (one flat ``gains``) in the
    current one (docs/scenarios.md, "The earlier layout"), on stdout or into
    a new file; the moves on stderr; then the result is loaded as
    ``dynmod reproduce`` would load it."""
    from ..harness.files import write_bytes, write_text
    from ..harness.scenarios import convert_earlier_layout, loads_scenario, variants
    path = scenario_path(args.scenario)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: cannot read the scenario file ({getattr(e, 'strerror', None) or e})") from None
    if args.out is not None and not args.out.strip():
        raise InputError("--out: an empty path (give a new file name, or leave --out out to print the result)")
    out = Path(args.out) if args.out else None
    if out is not None and os.path.lexists(out):         # (os.path: a name too long is none; writing says it)
        raise InputError(f"--out {out}: exists already (give a new file: nothing is overwritten)")
    if out is not None and not out.parent.is_dir():
        raise InputError(f"--out {out}: no folder {out.parent} to write it in")
    converted, moves = convert_earlier_layout(text, source=str(path))

    def put(data):
        """Text, or the file's own bytes, on stdout or into --out."""
        if out is None:             # (the bytes decoded: their line ends as they are, "\r\n" too)
            sys.stdout.write(data.decode("utf-8", "surrogateescape") if isinstance(data, bytes) else data)
            return
        try:
            (write_bytes if isinstance(data, bytes) else write_text)(out, data)
        except OSError as e:
            raise InputError(f"--out {out}: cannot write it ({e.strerror or e})") from None
    if converted is None:           # a scenario of the current layout, or not a scenario: the loader says
        loads_scenario(text, source=str(path), name=path.stem, folder=path.parent)
        try:                        # (byte for byte: a script converts any file the same way)
            put(path.read_bytes())
        except OSError as e:
            raise InputError(f"{path}: cannot read the scenario file ({e.strerror or e})") from None
        _tell(f"dynmod: {path} is in the current layout: nothing to convert; "
              f"{'written to ' + str(out) if out else 'printed'} unchanged")
        return 0
    put(f"# {path.name} in the sectioned layout (dynmod convert; its comments are not kept)\n" + converted)
    print(f"dynmod: moved {len(moves)} field{'s' if len(moves) > 1 else ''}: "
          + ", ".join(f"{old} to {new}" for old, new in moves), file=sys.stderr)
    where = out or "the converted file"
    try:
        scn = loads_scenario(converted, source=str(where), name=path.stem, folder=path.parent)
    except InputError as e:
        hint = ""
        if "adaptation_period" in str(e) and any(new.startswith("schedule.adaptation_period") for _, new in moves):
            hint = ("; gains.law_substeps: N gave N laws per outer period to every run, the _fast run's too, "
                    "and its conversion, schedule.adaptation_period, is one period in seconds for every run: "
                    "keep it in the runs it is meant for (retuned, extra_runs)")
        raise InputError(f"{e} (every move is made in {where}; this needs a change by hand{hint})") from None
    # law_substeps: N gave the _fast run N laws per tick too; an adaptation period that does not fit its
    # period leaves it one rate (scenarios.variant_schedule)
    if scn.schedule.adaptation_period and any(new.startswith("schedule.adaptation_period") for _, new in moves):
        fast = variants(scn)[f"{scn.name}_fast"].schedule
        if not fast.adaptation_period:
            n = round(scn.schedule.period / scn.schedule.adaptation_period)
            print(f"dynmod: note: {scn.name}_fast (period {fast.period:g} s) takes the laws at every tick: "
                  f"schedule.adaptation_period = {scn.schedule.adaptation_period:g} s does not divide its period "
                  f"(gains.law_substeps: {n} gave it {n} laws per tick)", file=sys.stderr)
    return 0


def cmd_robots(args):
    """What a model file offers (joints, actuators, limits, frames, the
    sizing inertia): a model file, or a scenario file's robot."""
    from ..models import ModelError, RobotModel
    from .robots import describe, print_description
    path = Path(args.model)
    if path.suffix.lower() in (".yaml", ".yml"):
        if args.joints is not None:
            raise UsageError("--joints is for a model file; a scenario file's robot names its own joints")
        model = RobotModel.from_config(load_scenario(scenario_path(path)).robot)
    else:
        joints = [j for j in (args.joints or "").split(",") if j]
        model = RobotModel(file=args.model, joints=joints)
    try:
        print_description(describe(model))
    except ModelError as e:
        text = " ".join(str(e).split())
        if e.field == "model":                 # the file, unless the message names it
            field = "" if model.file in text else f"{model.file}: "
        else:
            field = f"{'--joints' if e.field == 'joints' else e.field}: "
        raise InputError(f"{field}{text[:400]}") from None
    return 0


def cmd_reproduce(args):
    from .report import shipped_scenarios, write_report
    from ..studies import robustness
    start_time = time.perf_counter()
    plan = _resolve(args.names)
    out = claim(args.out, files=REPORT_FILES, folders=(robustness.RUNS_FOLDER,))
    tasks, experiments = [], []
    for path, runs in plan:
        scn, made = load_scenario(path), scenario_runs(path)
        tasks += [_run_task(path, made[run_name], run_name, out, args.duration, live=args.meshcat)
                  for run_name in runs or default_runs(scn, made)]
        experiments.append((path, scn))
    _check_names(out, experiments, tasks)
    check_reuse(out, tasks, args.force)
    shipped_scenarios(collect_runs(out)[0])     # the files the report reads for the runs kept: refused now, not after
    # the whole job: the UR10 robustness pairs belong to the report too, on the same workers
    pairs = robustness.tasks() if not args.names and args.duration is None and not args.no_robustness else []
    workers = args.jobs
    if args.meshcat:
        from .replay import meshcat
        print(f"Meshcat: {meshcat().web_url()} (shows each run's robot moving while it is simulated, "
              "then its replay; the runs go one at a time in this process)", flush=True)
        workers = 1
    keep_failure, pair_store, pairs_finished = _keep_failure(out), TaskStore(out / robustness.RUNS_FOLDER), []
    for t in pairs:
        pair_store.remove(t)
    unit_at_start = _unit_at_start(tasks + pairs)

    def handle(d):          # each finished run is on disk as soon as it finishes
        keep_failure(d)
        if d.task.fn is not _run_one:
            pair_store(d)
            pairs_finished.append(d)
    try:
        done = run_tasks(tasks + pairs, workers=workers, scheduler=None if args.meshcat else args.scheduler,
                         desc="reproduce", handle=handle)
        _summarize(args, out, experiments, tasks, pairs, done)
    except KeyboardInterrupt:          # during the runs, or while their figures and the report are written
        if pairs:           # the CSV from the pairs' runs that finished (the others: not finished)
            robustness.write_csv(out, robustness.rows(pairs_finished))
        metrics = rebuild_metrics(out)
        write_report(out, metrics, [scn for _, scn in experiments])
        kept = sum(run_hash(out / t.key) == t.args[4] and (out / t.key / RUN_METRICS).is_file()
                   for t in tasks)
        _tell(f"dynmod: interrupted; {kept} of {len(tasks)} runs finished and kept in {out} "
              f"({out / 'metrics.json'}, {out / 'report.md'})")
        return 130
    return _finish(sum(bool(d.error) for d in done), start_time, in_plant_units=True, unit_at_start=unit_at_start)


def _summarize(args, out, experiments, tasks, pairs, done):
    """After the runs of ``dynmod reproduce``: the comparisons of each
    experiment, metrics.json, the robustness table and the report."""
    from .plotting import plot_comparison, plot_error_panels, plot_rms_per_period
    from ..harness.recipes import ERROR_KIND
    from .report import write_report
    from ..studies import robustness
    runs_done, pairs_done = done[:len(tasks)], done[len(tasks):]
    results = [d.value for d in runs_done if not d.error]
    metrics = {}
    by_name = {r.name: r for r in results}
    for path, scn in experiments:
        # this command's runs and those an earlier one kept in --out with the configuration this one
        # would give them: the comparisons show every run of the experiment that is there
        unreadable = []
        all_runs = [by_name[n] if n in by_name else _kept(out, n, run, args.duration, unreadable)
                    for n, run in scenario_runs(path).items()]
        all_runs = [r for r in all_runs if r is not None]
        if unreadable:
            one = len(unreadable) == 1
            _tell(f"dynmod: note: {scn.name}'s comparisons leave out {', '.join(unreadable)}, kept in {out}: "
                  f"{'its' if one else 'their'} metrics.json or log.npz cannot be read (a dynmod reproduce that names "
                  f"{'it' if one else 'them'} makes {'it' if one else 'them'} again)")
        # one set of figures per kind of error (a joint-space file's task-space extra run: its own)
        kind = ERROR_KIND[scn.controller]
        kinds = sorted({r.metrics["error_kind"] for r in all_runs}, key=lambda k: k != kind)
        for error_kind in kinds:
            runs = [r for r in all_runs if r.metrics["error_kind"] == error_kind]
            if len(runs) < 2:
                continue
            tag = "" if error_kind == kind else f"_{error_kind}"
            title = scn.name if error_kind == kind else f"{scn.name}, its {error_kind}-space runs"
            (out / scn.name).mkdir(parents=True, exist_ok=True)   # absent when only variants ran
            metrics.setdefault("_comparisons", {}).setdefault(scn.name, []).append(plot_comparison(
                runs, title=title, error_kind=error_kind, outfile=out / scn.name / f"comparison{tag}.png"))
            # one figure per duration (a 450 s run would squeeze the 20 s ones)
            main_duration = args.duration if args.duration is not None else scn.duration
            panels = metrics.setdefault("_error_panels", {}).setdefault(scn.name, [])
            for d in sorted({r.metrics["duration"] for r in runs}, key=lambda d: (d != main_duration, d)):
                suffix = "" if d == main_duration else f"_{d:g}s"
                panels.append(plot_error_panels(
                    [r for r in runs if r.metrics["duration"] == d], title=title, error_kind=error_kind,
                    outfile=out / scn.name / f"errors_same_scale{tag}{suffix}.png"))
            panels[:] = [p for p in panels if p]
            if error_kind == kind and scn.desired.period() is not None:
                metrics.setdefault("_rms_per_period", {})[scn.name] = plot_rms_per_period(
                    runs, title=scn.name, error_kind=error_kind,
                    period=scn.desired.period(), outfile=out / scn.name / "rms_per_period.png")
    metrics = rebuild_metrics(out, metrics)
    metrics_file = out / "metrics.json"
    if pairs:
        rows = robustness.rows(pairs_done)
        robustness.write_csv(out, rows)
        _print_robustness(rows)
    write_report(out, metrics, [scn for _, scn in experiments])
    print(f"wrote {metrics_file} and {out / 'report.md'}")


def _kept(out, name, run, duration, unreadable):
    """The run ``name`` of scenario ``run`` as an earlier command kept it in ``out``, if of the
    configuration this command would give it (``duration``: --duration), else None; ``name`` is
    appended to ``unreadable`` if it is there but its files cannot be read (a metrics.json that is
    no JSON, or one of this configuration and code whose log is missing or damaged)."""
    f = out / name / RUN_METRICS
    if not f.is_file():        # (no run there: its hash is not computed)
        return None
    digest = config_hash(at_duration(run, duration))
    kept = kept_run(out / name, digest)
    if kept is None:
        try:
            metrics = json.loads(f.read_text())
            ours = not isinstance(metrics, dict) or (metrics.get("config_hash") == digest and
                                                     metrics.get("code") == code_version())
        except (OSError, ValueError):
            ours = True
        if ours:
            unreadable.append(name)
    return kept


def _read_metrics(out):
    """``out/metrics.json`` as it is ({} if absent or unreadable)."""
    try:
        metrics = json.loads((out / "metrics.json").read_text())
    except (OSError, ValueError):
        return {}
    return metrics if isinstance(metrics, dict) else {}


#: a command of at least this many seconds of wall reports them in plant units too (measuring
#: the unit takes 0.5 s or more: a large part of a quick check, and a number its noise swamps)
PLANT_UNITS_FROM = 30.0


#: a command whose runs cost at least this many times the plant unit's own run (engine.run_cost:
#: integrator steps and ticks; the default set about 600, one experiment's six runs 17-65; a
#: minute or more of wall) measures the unit before its runs too: the machine's speed moves
#: within a long command, and the unit measured at its end alone can be off by a fifth
#: (docs/performance.md, "The main command")
UNIT_AT_START_FROM = 50.0


def _unit_at_start(tasks):
    """The plant unit measured now (the median of three) if the ``tasks``
    cost UNIT_AT_START_FROM times the unit's own run or more, else None."""
    from ..harness.engine import run_cost
    from ..studies.bench import PLANT_UNIT_SECONDS, bench_scenario, plant_unit
    unit_run = run_cost(PLANT_UNIT_SECONDS, bench_scenario(PLANT_UNIT_SECONDS).simulator.max_step_size, math.inf)
    if sum(t.cost for t in tasks) < UNIT_AT_START_FROM * unit_run:       # (the plant alone: no ticks)
        return None
    return plant_unit(3)


def _finish(failed, start_time, in_plant_units=False, unit_at_start=None):
    """Print the total wall time (and the failures), with ``in_plant_units``
    also in plant units if the command took PLANT_UNITS_FROM seconds or
    more: the unit measured now (``bench.plant_unit``: the median of three
    for a command of a minute or more, one for a shorter one), or with
    ``unit_at_start`` (the unit measured before the runs) the mean of the
    two; the exit code."""
    wall = round(time.perf_counter() - start_time, 1)        # as printed: the line's numbers agree
    units = ""
    if in_plant_units and wall >= PLANT_UNITS_FROM:
        from ..studies.bench import PLANT_UNIT_SECONDS, plant_unit
        at_end = plant_unit(3 if wall >= 60.0 else 1)
        unit = round(at_end if unit_at_start is None else 0.5 * (unit_at_start + at_end), 3)
        when = " now" if unit_at_start is None else \
            f", the mean of {unit_at_start:.3f} s before the runs and {at_end:.3f} s after them"
        units = (f" = {wall / unit:.0f} plant units ({PLANT_UNIT_SECONDS:g} s of the bare 3-DOF plant, "
                 f"RK3 at 0.5 ms, no controller: {unit:.3f} s{when})")
    print(f"total wall time {wall:.1f} s{units}"
          + (f"; {failed} failed (their messages are above)" if failed else ""))
    return 1 if failed else 0


def _interrupted(stop, table, runs):
    """Ctrl-C in a study: one line (how many runs were kept, where), exit code 130."""
    from ..harness.engine import Interrupted
    if not isinstance(stop, Interrupted):     # before the runs started, or while writing the table
        _tell(f"dynmod: interrupted (the finished runs are in {runs})")
        return 130
    _tell(f"dynmod: interrupted; {len(stop.done)} of {stop.total} runs finished and kept in {runs} "
          f"({table} written from them; run again with --resume to go on)")
    return 130


def _print_robustness(rows):
    from ..studies.robustness import summary
    print("UR10 robustness, proposed against q_r = q(0) + int q_r*':", summary(rows))
    print("UR10 robustness, proposed against the q_r of eq. (45):", summary(rows, "ratio_eq45"))
    if rows and rows[0].get("robust_duration"):
        print(f"UR10 robustness, robust law against kinematic over {rows[0]['robust_duration']:g} s "
              "(RMS over the second half):", summary(rows, "ratio_robust"))
        print(f"UR10 robustness, the two-rate loop against kinematic over {rows[0]['robust_duration']:g} s "
              "(RMS over the second half):", summary(rows, "ratio_multirate"))


def cmd_robustness(args):
    from .report import write_report
    from ..studies.robustness import run_robustness
    start_time = time.perf_counter()
    from ..studies.robustness import RUNS_FOLDER
    out = claim(args.out, files=REPORT_FILES + ("ur10_robustness.csv",), folders=(RUNS_FOLDER,))
    try:
        rows = run_robustness(out, jobs=args.jobs, scheduler=args.scheduler,
                              robust_duration=args.robust_duration or None, resume=args.resume)
    except KeyboardInterrupt as stop:
        return _interrupted(stop, out / "ur10_robustness.csv", out / RUNS_FOLDER)
    _print_robustness(rows)
    write_report(out, _read_metrics(out))
    print(f"wrote {out / 'ur10_robustness.csv'} and {out / 'report.md'}")
    return _finish(sum(bool(r["error"]) for r in rows), start_time)


def cmd_faults(args):
    from .report import write_report
    from ..studies import faults
    start_time = time.perf_counter()
    out = claim(args.out, files=REPORT_FILES, folders=(faults.FOLDER,))
    durations = {name: 2.0 for name in faults.EXPERIMENTS} if args.quick else None
    try:
        table = faults.run_faults(out, jobs=args.jobs, scheduler=args.scheduler, durations=durations,
                                  resume=args.resume)
    except KeyboardInterrupt as stop:
        return _interrupted(stop, out / faults.FOLDER / faults.CSV, out / faults.FOLDER / faults.RUNS_FOLDER)
    for (experiment, controller), levels in sorted(faults.survived(table).items()):
        print(f"{experiment}, {controller}: highest level survived: "
              + ", ".join(f"{f} {lv}" for f, lv in levels.items()))
    write_report(out, _read_metrics(out))
    print(f"wrote {out / faults.FOLDER / faults.CSV}, a figure per fault there, and {out / 'report.md'}")
    return _finish(sum(bool(r["error"]) for r in table), start_time)


def cmd_bench(args):
    from ..studies.bench import run_bench
    run_bench(str(writable_file(args.out)))
    return 0


MAP_CHOICES = ("outer_rate", "two_rate", "inner_bandwidth", "vendor_uncertainty", "all", "speedup")


def cmd_map(args):
    from ..studies import maps
    from .report import write_maps_section
    start_time = time.perf_counter()
    if args.name not in MAP_CHOICES:
        raise UsageError(f"unknown map {args.name!r}; valid: {', '.join(MAP_CHOICES)}")
    names = list(maps.MAP_NAMES) if args.name == "all" else [args.name]
    maps.check_duration(names, quick=args.quick, duration=args.duration)
    out = claim(args.out, files=("report.md",), folders=("maps",))
    if args.name == "speedup":
        r = maps.measure_speedup(out, quick=args.quick, duration=args.duration,
                                 progress=not args.no_progress)
        print(f"speed-up with 2 workers: {r['speedup']:.2f}x ({r['wall_seconds_1_worker']:.1f} s "
              f"with 1, {r['wall_seconds_2_workers']:.1f} s with 2; {r['cells']} cells); "
              f"wrote {maps.maps_dir(out) / 'speedup.json'}")
        write_maps_section(out)
        return 0
    try:
        results = maps.run_maps(names, out, quick=args.quick, resume=args.resume, workers=args.workers,
                                scheduler=args.scheduler, duration=args.duration,
                                progress=not args.no_progress)
    except KeyboardInterrupt:
        _tell(f"dynmod: interrupted; the finished cells are in {maps.maps_dir(out)}/*.csv "
              "(run again with --resume to go on)")
        return 130
    for name in names:
        _, stats = results[name]
        print(f"{name}: {stats['executed']} cells run, {stats['skipped']} kept from the CSV, "
              f"{stats['failed']} failed, {stats['wall_seconds']:.1f} s; wrote {maps.maps_dir(out) / (name + '.csv')} and .png")
    write_maps_section(out)
    print(f"wrote the Maps section of {out / 'report.md'}")
    return _finish(0, start_time)     # a failed cell is a row of the map (status failed)


def _scenario_run(args):
    """(path, name, scenario) of ``args.scenario`` (a scenario file, a
    shipped experiment's or run's name, or FILE::RUN) and ``args.name``
    (default: the file's main run, or the run named)."""
    valid, run_name = _shipped_names(), None
    if _names_a_run_of_a_file(args.scenario):
        path, run_name = _run_of_a_file(args.scenario)
        experiment = load_scenario(path).name
    elif _is_path(args.scenario, valid):
        path = scenario_path(args.scenario)
    elif args.scenario not in valid:
        raise _unknown(args.scenario, valid)
    else:
        path, experiment, run_name = valid[args.scenario]
        if run_name == experiment:          # an experiment's name: its main run, or --name
            run_name = None
    scn = load_scenario(path)
    name = scn.aliases.get(args.name, args.name)         # (an alias: its run)
    if run_name is not None:                 # a run's name (or an alias) names its run
        if name is not None and name != run_name:
            raise UsageError(f"{args.scenario} is the run {run_name} of {path.name}, --name {args.name} another; "
                             f"give the experiment ({experiment}) with --name, or the run alone")
        name = run_name
    runs, name = scenario_runs(path), name or scn.name
    if name not in runs:
        raise UsageError(f"unknown run {name!r} of {path.name}; valid: {', '.join(sorted(runs))}")
    return path, name, runs[name]


def cmd_run(args):
    """One scenario on a robot in real time (docs/hardware.md). Everything is
    checked before the robot is connected: the file, the options, the output
    folder (claimed; ``--out/NAME`` holds no other run)."""
    from .plotting import plot_run
    from ..hardware.loop import StartRefused
    from ..hardware.session import compare_with_lockstep, prepare, run_session, write_metrics, write_outputs
    from ..hardware import ur
    from ..hardware.ur import ConnectionFailed, outlive_the_driver
    from ..harness.metrics import fmt_number
    from ..harness.recipes import ERROR_KIND
    from ..harness.scenarios import validate
    if args.robot == "ur" and not args.host:
        raise UsageError("--robot ur needs --host ADDRESS (the robot's IP address)")
    if args.robot == "ur" and not ur.installed():
        raise UsageError(f"--robot ur needs ur_rtde, the pip package ur-rtde, which is not installed: {ur.INSTALL}")
    if args.dry_run and args.lockstep:
        raise UsageError("--lockstep compares the tracking with a simulation of it; a --dry-run moves nothing "
                         "(it checks the connection, the start check and the timing): give one of them")
    if args.robot == "sim" and args.host:
        raise UsageError("--host is the address of a real robot (--robot ur); the rehearsal (--robot sim) "
                         "runs on this machine")
    path, name, scn = _scenario_run(args)
    scn, notes = prepare(scn, period=args.period, duration=args.duration, speed_acceleration=args.speed_acceleration)
    options = " ".join(f"{flag} {value:g}" for flag, value in (
        ("--period", args.period), ("--duration", args.duration), ("--speed-acceleration", args.speed_acceleration))
        if value is not None)
    validate(scn, f"{path}{' with ' + options if options else ''}", resolved=True)
    digest = config_hash(scn, context=f"dynmod run --robot {args.robot}{' --dry-run' if args.dry_run else ''}")
    out = claim(args.out)
    state, seen = run_state(out / name)
    if state == "other":
        raise InputError(f"--out {out}: {seen}, where this run goes: remove it or give another --out")
    if state == "run" and seen != digest and not args.force:
        raise InputError(f"--out {out}: {out / name} holds a run of another configuration (another command, "
                         "scenario, robot or option): give another --out, or --force to replace it")
    clear_leftovers(out, [name])
    for note in notes:
        print(f"note: {note}")
    try:
        result, _ = run_session(scn, robot=args.robot, host=args.host, dry_run=args.dry_run)
    except (StartRefused, ConnectionFailed) as e:
        _tell(f"dynmod: {e}")
        return 1
    if result.silent and args.robot == "ur":
        outlive_the_driver()       # the outputs written where the wheel's threads cannot crash the writing
    final = out / name

    def fill(folder):
        with naming(final):
            figures = write_outputs(result, folder)
            if len(result.log["t"]) > 1:
                figures += plot_run(result.log, title=f"{name} ({args.robot})",
                                    error_kind=ERROR_KIND[scn.controller], outdir=folder,
                                    joint_units=result.metrics["joint_units"])
        result.metrics["figures"] = figures
        if args.lockstep:
            result.metrics["lockstep"] = compare_with_lockstep(scn, result)
        result.metrics["config_hash"] = digest
        result.metrics["code"] = code_version()
        result.metrics["scenario_file"] = str(path)
        with naming(final / RUN_METRICS):
            write_metrics(result.metrics, folder)
    replace_run_folder(out, name, fill)
    hw = result.metrics["hardware"]
    print(f"{name} on {args.robot}{' (dry run)' if args.dry_run else ''}: {result.reason}; "
          f"{hw['periods']} periods of {hw['robot_period'] * 1e3:g} ms, {hw['missed_periods']} missed, lateness "
          f"p50/p99/max {hw.get('lateness_p50_ms', 0):.3f}/{hw.get('lateness_p99_ms', 0):.3f}/"
          f"{hw.get('lateness_max_ms', 0):.3f} ms; {hw['clamped_total']} clamped commands; "
          f"max error last 5 s {fmt_number(result.metrics['max_error_last_5s'])} {result.metrics['units']} -> "
          f"{final}")
    if args.lockstep:
        c = result.metrics["lockstep"]
        f = fmt_number
        print(f"lockstep: error norms differ by at most {f(c['max_abs_difference'])} {c['units']} (at t = {c['at']:g} "
              f"s); RMS {f(c['rms_error']['run'])} vs {f(c['rms_error']['lockstep'])}, max last 5 s "
              f"{f(c['max_error_last_5s']['run'])} vs {f(c['max_error_last_5s']['lockstep'])}")
    if result.reason.startswith("interrupted"):
        _tell(f"dynmod: interrupted; the run until then is kept in {final}")
        code = 130
    else:
        code = 0 if result.reason == "completed" else 1
    if result.silent and args.robot == "ur":
        # the robot went silent: ur_rtde's interfaces were left connected (their disconnect and
        # destructors can crash after the client's own reconnects, docs/hardware.md): the child of
        # outlive_the_driver ends here, without them
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def cmd_ursim(args):
    """A simulated UR controller on 127.0.0.1 for the real ur_rtde client (docs/hardware.md)."""
    from ..hardware.session import check_six_joints
    from ..hardware.ursim import PortTaken, run_ursim
    _, _, scn = _scenario_run(args)
    check_six_joints(scn)
    try:
        return run_ursim(scn, version=args.version, protective_stop_at=args.protective_stop_at,
                         joint_speed_limit=args.joint_speed_limit)
    except PortTaken as e:
        _tell(f"dynmod: error: {e}")
        return 1


def _count(text):
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {n}")
    return n


def _seconds(text, *, zero=False):
    """A finite number of seconds > 0 (>= 0 with ``zero``)."""
    try:
        x = float(text)
    except ValueError:
        x = float("nan")
    if not (math.isfinite(x) and (x >= 0 if zero else x > 0)):
        raise argparse.ArgumentTypeError(
            f"must be a finite number of seconds {'>= 0' if zero else '> 0'}, got {text!r}")
    return x


def _positive(text):
    """A finite number > 0."""
    try:
        x = float(text)
    except ValueError:
        x = float("nan")
    if not (math.isfinite(x) and x > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return x


def _scheduler(text):
    """A Dask scheduler's address: [PROTOCOL://]HOST:PORT (tcp, tls, ws, wss; port 1-65535)."""
    from distributed.comm.addressing import parse_address, parse_host_port
    try:
        protocol, location = parse_address(text)
        host, port = parse_host_port(location)
    except ValueError:
        protocol, host, port = None, "", 0
    if protocol not in ("tcp", "tls", "ws", "wss") or not host or not 1 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"must be the address of a Dask scheduler, [tcp://]HOST:PORT with a port "
                                         f"in 1-65535, got {text!r}")
    return text


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``dynmod: error: ...``, exit 2)."""

    def error(self, message):
        self.exit(2, f"dynmod: error: {self.prog.split(' ', 1)[-1] + ': ' if ' ' in self.prog else ''}"
                     f"{' '.join(message.split())} (see {self.prog} --help)\n")


def _add_engine_options(parser, workers_flag):
    parser.add_argument(workers_flag, type=_count, default=None, dest=workers_flag[2:],
                        help=f"worker processes (default: one per core, {default_workers()} here; "
                             "1: in this process)")
    parser.add_argument("--scheduler", type=_scheduler, default=None, metavar="ADDRESS",
                        help="run on the workers of a running Dask scheduler (e.g. tcp://127.0.0.1:8786; "
                             "they must see this file system)")


def _closed_streams_to_devnull():
    """A standard descriptor (0, 1, 2) closed when the process started
    (``dynmod list >&-``; Python's stream is None then) becomes /dev/null,
    so that the command runs, writes its files and prints nowhere, and no
    file it opens later takes that descriptor (what Drake, numba or a worker
    writes to 2 would go into it)."""
    for fd, name in ((0, "stdin"), (1, "stdout"), (2, "stderr")):
        try:
            os.fstat(fd)
        except OSError:
            devnull = os.open(os.devnull, os.O_RDWR)      # (the lowest free descriptor: fd itself, in order)
            if devnull != fd:
                os.dup2(devnull, fd)
                os.close(devnull)
            if getattr(sys, name) is None:
                setattr(sys, name, os.fdopen(fd, "r" if fd == 0 else "w"))


def make_parser():
    """The command line's parser: every subcommand and option (``main`` parses with it; the tests
    parse each command line the README and docs/ show)."""
    parser = _Parser(prog="dynmod", description=__doc__.splitlines()[0])
    parser.add_argument("--debug", action="store_true",
                        help="show the Python traceback of an error (default: one line)")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="every experiment with its paper figures").set_defaults(func=cmd_list)
    rb = sub.add_parser("robots", help="what a model file offers: joints, actuators, limits, frames, sizing inertia")
    rb.add_argument("model", help="a URDF, SDFormat or MJCF file (a path or package:// URI), or a scenario .yaml")
    rb.add_argument("--joints", default=None, help="the driven joints, comma-separated (default: every revolute "
                                                     "and prismatic joint but those of mimic pairs)")
    rb.set_defaults(func=cmd_robots)
    rep = sub.add_parser("reproduce", help="run experiments and write plots, metrics and a report")
    rep.add_argument("names", nargs="*", help="experiments, single runs or FILE::RUN (one run of a scenario file; default: all)")
    rep.add_argument("--out", default="results", help="output folder (default: results/)")
    _add_engine_options(rep, "--jobs")
    rep.add_argument("--duration", type=_seconds, default=None,
                     help="override the simulated seconds (quick checks; > 0)")
    rep.add_argument("--force", action="store_true",
                     help="replace the runs in --out that were made with another configuration "
                          "(default: refuse to mix them)")
    rep.add_argument("--no-robustness", action="store_true",
                     help="skip the UR10 robustness pairs (run by default with all experiments)")
    rep.add_argument("--meshcat", action="store_true",
                     help="serve a live Meshcat on 127.0.0.1 and print its URL: each run's robot moves there while "
                          "it is simulated (as fast as it is computed), then its replay is loaded; the runs "
                          "go one at a time in this process")
    rep.set_defaults(func=cmd_reproduce)
    rob = sub.add_parser("robustness", help="UR10: proposed vs kinematic over hidden vendor gains and jitter")
    rob.add_argument("--out", default="results", help="output folder (default: results/)")
    _add_engine_options(rob, "--jobs")
    rob.add_argument("--robust-duration", type=lambda t: _seconds(t, zero=True), default=120.0,
                     help="seconds of the robust-law pairs (RMS over the second half; 0: skip them; "
                          "default 120: the UR10's adaptation needs about a minute to act)")
    rob.add_argument("--resume", action="store_true",
                     help="take the runs already finished in DIR/ur10_robustness_runs (same configuration)")
    rob.set_defaults(func=cmd_robustness)
    flt = sub.add_parser("faults", help="every fault at three levels: proposed (paper, robust law) vs kinematic")
    flt.add_argument("--out", default="results", help="output folder (default: results/; writes DIR/faults/)")
    _add_engine_options(flt, "--jobs")
    flt.add_argument("--quick", action="store_true", help="2 s runs (a check that it works, not a result)")
    flt.add_argument("--resume", action="store_true",
                     help="take the runs already finished in DIR/faults/runs (same configuration)")
    flt.set_defaults(func=cmd_faults)
    bench = sub.add_parser("bench", help="performance benchmark (every ratio measured in this one command)")
    bench.add_argument("--out", default="bench.json", help="JSON output file (default bench.json)")
    bench.set_defaults(func=cmd_bench)
    mp = sub.add_parser("map", help="stability and accuracy maps swept on Dask (writes DIR/maps/)")
    mp.add_argument("name", help="outer_rate, two_rate, inner_bandwidth, vendor_uncertainty, all, or speedup "
                                 "(the same small sweep with 1 and 2 workers)")
    mp.add_argument("--out", default="results", help="output folder (default: results/)")
    mp.add_argument("--quick", action="store_true", help="coarse grids, 10 simulated seconds")
    mp.add_argument("--resume", action="store_true",
                    help="skip the cells already in the CSV with the same configuration (config column)")
    _add_engine_options(mp, "--workers")
    mp.add_argument("--duration", type=_seconds, default=None, help="override the simulated seconds (> 0)")
    mp.add_argument("--no-progress", action="store_true", help="no progress bar")
    mp.set_defaults(func=cmd_map)
    hw = sub.add_parser("run", help="run a scenario's controller on a robot in real time (sim: the rehearsal)")
    hw.add_argument("scenario", help="scenario .yaml file, a shipped experiment's or run's name, or FILE::RUN")
    hw.add_argument("--robot", required=True, choices=("sim", "ur"),
                    help="ur: a UR through ur_rtde; sim: a simulated UR controller in another process")
    hw.add_argument("--host", default=None, help="the UR's IP address (--robot ur)")
    hw.add_argument("--dry-run", action="store_true", help="connect, read and compute the commands; send none")
    hw.add_argument("--out", default="results", help="output folder (default: results/; writes DIR/NAME/)")
    hw.add_argument("--name", default=None, help="which run of the file (default: its main run)")
    hw.add_argument("--period", type=_seconds, default=None,
                    help="robot period in s (default hardware.robot_period: 0.002; CB3: 0.008)")
    hw.add_argument("--duration", type=_seconds, default=None, help="seconds (default: the scenario's)")
    hw.add_argument("--speed-acceleration", type=_positive, default=None,
                    help="speedJ acceleration, rad/s^2 (default hardware.speed_acceleration)")
    hw.add_argument("--force", action="store_true",
                    help="replace a run in DIR/NAME made with another configuration (default: refuse)")
    hw.add_argument("--lockstep", action="store_true",
                    help="also simulate the same scenario in lockstep and compare (metrics.json: lockstep)")
    hw.set_defaults(func=cmd_run)
    urs = sub.add_parser("ursim", help="a simulated UR controller on 127.0.0.1 for the real ur_rtde client "
                                       "(RTDE 30004, dashboard 29999, script port 30003)")
    urs.add_argument("scenario", help="scenario .yaml file, a shipped experiment's or run's name, or FILE::RUN "
                     "(its closed robot is the arm)")
    urs.add_argument("--name", default=None, help="which run of the file (default: its main run)")
    urs.add_argument("--version", default="5.11", choices=("3.15", "5.11"),
                     help="the controller: 3.15 a CB3 at 125 Hz, 5.11 an e-Series at 500 Hz (default)")
    urs.add_argument("--protective-stop-at", type=_seconds, default=None, metavar="S",
                     help="raise a protective stop S seconds after the arm starts")
    urs.add_argument("--joint-speed-limit", type=_positive, default=None, metavar="W",
                     help="safety limit of every joint's speed, rad/s (default: the model file's velocity limits): "
                          "above it, a protective stop")
    urs.set_defaults(func=cmd_ursim)
    cv = sub.add_parser("convert", help="a scenario file of the earlier layout (one flat gains) in the current one")
    cv.add_argument("scenario", help="scenario .yaml file")
    cv.add_argument("--out", default=None, help="a new file to write (default: stdout); comments are not kept")
    cv.set_defaults(func=cmd_convert)
    return parser


def main(argv=None):
    _closed_streams_to_devnull()
    stdout, sys_showwarning, args = sys.stdout, warnings.showwarning, None
    previous = _catch_signals()         # (a stop from here on: one line, and all of this put back)
    try:
        sys.stdout = _ClosedPipeSafe(stdout)
        args = make_parser().parse_args(argv)       # (--help, a usage error: argparse's SystemExit)
        if not args.debug:
            warnings.showwarning = functools.partial(_show_warning, set())
        code = args.func(args)
        return 128 + _STOPPED_BY[0] if code == 130 and _STOPPED_BY[0] else code
    # --debug adds the traceback before the line; the exit code is the same
    except (UsageError, InputError) as e:         # bad input: refused before any work
        _traceback(args)
        _tell(f"dynmod: error: {e}")
        return 2
    except KeyboardInterrupt:
        _traceback(args)
        print("dynmod: interrupted", file=sys.stderr)
        return 128 + (_STOPPED_BY[0] or signal.SIGINT)
    except Exception as e:
        _traceback(args)
        if _STOPPED_BY[0]:      # what a stop signal broke (a module whose import it interrupted, ...)
            print("dynmod: interrupted", file=sys.stderr)
            return 128 + _STOPPED_BY[0]
        if isinstance(e, OSError) and e.errno == errno.ENAMETOOLONG:     # a path given: bad input
            name = str(e.filename or "")
            print(f"dynmod: error: a path longer than the file system allows ({len(name)} characters; a name in "
                  f"it of more than 255 bytes, or all of it more than 4096): {name[:60]!r}"
                  + ("..." if len(name) > 60 else ""), file=sys.stderr)
            return 2
        from ..harness.engine import error_message
        _tell(f"dynmod: error: {error_message(e)}" + ("" if _debug(args) else " (--debug shows the traceback)"))
        return 1
    finally:
        warnings.showwarning = sys_showwarning
        release()
        _restore_signals(previous)
        sys.stdout.flush()          # what is still buffered, while a closed pipe is still caught
        sys.stdout = stdout


def _tell(message):
    """Print a line of dynmod's on stderr: one line, a line break in it (a path with a newline in
    its name) shown as \\n."""
    print(str(message).replace("\r", "\\r").replace("\n", "\\n"), file=sys.stderr)


def _debug(args):
    """Whether --debug was given (no arguments parsed yet: not)."""
    return bool(getattr(args, "debug", False))


def _traceback(args):
    if _debug(args):
        traceback.print_exc(file=sys.stderr)


def _show_warning(shown, message, category, filename, lineno, file=None, line=None):
    """A warning that reaches the command line (one the runs did not keep in their metrics): one
    line in dynmod's words, each message once (``--debug``: Python's own, with its source line)."""
    text = " ".join(str(message).split())
    if text not in shown:
        shown.add(text)
        print(f"dynmod: warning: {text}", file=sys.stderr if file is None else file, flush=True)


class _ClosedPipeSafe:
    """``sys.stdout`` for a command whose reader may stop reading
    (``dynmod reproduce | head -1``): once the pipe is closed, what the
    command prints goes nowhere and the command goes on (its runs, its
    metrics.json and report.md), instead of failing at its next line."""

    def __init__(self, stream):
        self._stream, self._dropping = stream, False

    def _closed(self):
        """The stream's descriptor made /dev/null (its own flush at exit goes
        there too); without one, what it is given is dropped here."""
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            try:
                os.dup2(devnull, self._stream.fileno())
            finally:
                os.close(devnull)
        except (OSError, ValueError, AttributeError):
            self._dropping = True

    def write(self, text):
        if self._dropping:
            return len(text)
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            self._closed()
            return len(text)

    def flush(self):
        if self._dropping:
            return
        try:
            self._stream.flush()
        except BrokenPipeError:
            self._closed()
            try:
                self._stream.flush()        # what was buffered, into /dev/null now
            except (OSError, ValueError):
                self._dropping = True

    def __getattr__(self, name):
        return getattr(self._stream, name)


#: SIGTERM (a service manager, ``kill``) and SIGHUP (the terminal closed) end a command as Ctrl-C
#: (SIGINT) does: the finished runs kept, one line; the exit code is 128 + the signal's number
#: (130 Ctrl-C, 143 SIGTERM, 129 SIGHUP)
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
_STOPPED_BY = [0]


def _stop(signum, _frame):
    if _STOPPED_BY[0] and signum != signal.SIGINT:   # once: the cleanup that follows is not
        return                                       # interrupted again (a second Ctrl-C does)
    first = not _STOPPED_BY[0]
    _STOPPED_BY[0] = _STOPPED_BY[0] or signum
    stopping.request(signum)        # kept, if the exception below is dropped (harness/stopping.py)
    if first and stopping.deferring():      # raised at the end of the block that defers it
        return
    raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")


def _catch_signals():
    """Catch the stop signals, but not one this process was started ignoring
    (``nohup``; SIGINT in a shell's background job)."""
    _STOPPED_BY[0] = 0
    stopping.clear()
    if threading.current_thread() is not threading.main_thread():
        return {}
    previous = {sig: signal.signal(sig, _stop) for sig in STOP_SIGNALS      # (None: a handler set outside Python)
                if signal.getsignal(sig) not in (signal.SIG_IGN, None)}
    report = previous["unraisablehook"] = sys.unraisablehook

    def quiet(unraisable):
        """Python's "Exception ignored" report, but not of the KeyboardInterrupt of a
        stop that was recorded (harness/stopping.py): the command stops, in one line."""
        if not (issubclass(unraisable.exc_type, KeyboardInterrupt) and stopping.requested()):
            report(unraisable)
    sys.unraisablehook = quiet
    return previous


def _restore_signals(previous):
    for sig, handler in previous.items():
        if sig == "unraisablehook":
            sys.unraisablehook = handler
        else:
            signal.signal(sig, handler)
    stopping.clear()


if __name__ == "__main__":
    sys.exit(main())
