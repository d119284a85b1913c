"""Benchmark: the floor of ``dynmod reproduce``, its robots alone.

For every run of the default ``dynmod reproduce`` (the figures' runs and the
UR10 robustness pairs), the wall time of its robot alone: the same
ClosedArchitectureRobot or FlexibleJointRobot, simulator configuration and
initial state, with a zero command and nothing else in the diagram (no
controller, no recording, no figures, no build counted;
``studies.bench.time_robot_only``), over the simulated seconds the run took
in a full ``dynmod reproduce --out DIR`` (its ``metrics.json``: a run that
diverged stops early) or, for the robustness pairs, their scenarios'
durations. The sum over two workers, in plant units measured in the same
process, is what the main command cannot go below on this machine whatever
the controller costs. Prints one line per run, then the sums per kind of
run and one JSON line.

Usage::

    dynmod reproduce --out /tmp/full
    python experiments/bench_floor.py /tmp/full/metrics.json
"""
import argparse
import json
import sys
from pathlib import Path

from dynmod_drake.harness.scenarios import default_runs, experiment_files, load_scenario, override, scenario_runs
from dynmod_drake.studies import robustness
from dynmod_drake.studies.bench import plant_unit, time_robot_only

#: the workers of ``dynmod reproduce`` on this machine's two cores
WORKERS = 2


def kind(name):
    """The kind of a run, for the sums: flexible joints, a 2 ms outer loop, the others."""
    if name.startswith("flexible_"):
        return "flexible joints"
    if name.endswith(("_fast", "_multirate")):
        return "2 ms outer loop (_fast, _multirate)"
    return "the others (20 ms)"


def figure_runs(metrics):
    """(run name, Scenario with the simulated seconds of the run) of every
    default run that ``metrics`` (a full reproduce's metrics.json) holds; None for a run that
    stopped at t = 0 (through the one override mechanism, ``scenarios.override``)."""
    for path in experiment_files().values():
        runs = scenario_runs(path)
        for name in default_runs(load_scenario(path), runs):
            if name not in metrics:
                sys.exit(f"{name}: not in the metrics file; give the metrics.json of a full dynmod reproduce")
            seconds = float(metrics[name]["sim_seconds"])
            yield name, (override(runs[name], {"duration": seconds}, where="") if seconds > 0 else None)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("metrics", type=Path, help="metrics.json of a full dynmod reproduce")
    metrics = json.loads(parser.parse_args().metrics.read_text())
    rows = []
    runs = list(figure_runs(metrics))
    missed = sorted(set(k for k in metrics if not k.startswith("_")) - {name for name, _ in runs})
    if missed:
        sys.exit(f"the metrics file holds runs the default set does not make ({', '.join(missed[:3])}, ...): "
                 "give the metrics.json of a full dynmod reproduce alone")
    for name, scn in runs:
        floor = time_robot_only(scn)[0] if scn is not None else 0.0       # None: stopped at once
        rows.append((kind(name), name, floor, metrics[name]["wall_seconds"]))
        print(f"{name:45s} robot alone {floor:7.2f} s   the run {metrics[name]['wall_seconds']:7.2f} s", flush=True)
    for task in robustness.tasks():
        floor = time_robot_only(robustness._scenario_of(*task.args))[0]
        rows.append(("UR10 robustness pairs", task.key, floor, None))
        print(f"{task.key:45s} robot alone {floor:7.2f} s", flush=True)
    unit = plant_unit()
    sums = {}
    for k, _, floor, wall in rows:
        s = sums.setdefault(k, [0, 0.0, 0.0])
        s[0] += 1
        s[1] += floor
        s[2] += wall or 0.0
    for k, (count, floor, wall) in sums.items():
        print(f"{k:38s} {count:3d} runs: robots alone {floor:6.1f} s" + (f", the runs {wall:6.1f} s" if wall else ""))
    total = sum(r[2] for r in rows)
    units = total / WORKERS / unit
    print(f"robots alone {total:.1f} s over {len(rows)} runs; on {WORKERS} workers {total / WORKERS:.1f} s "
          f"= {units:.0f} plant units (the unit now {unit:.3f} s)")
    print(json.dumps({"runs": len(rows), "robots_alone_s": total, "plant_unit_s": unit, "floor_plant_units": units,
                      "by_kind": {k: {"runs": c, "robots_alone_s": f} for k, (c, f, _) in sums.items()}}))


if __name__ == "__main__":
    main()
