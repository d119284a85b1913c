"""Benchmark: the controller's cost per robot period as ``dynmod run`` steps it.

The scenario is prepared as ``dynmod run`` prepares it (``--period``: the robot
period; a two-rate run adapts on every robot period), simulated once in lockstep
for its measured states, and then its controller Diagram (the
``ControllerRunner`` of ``dynmod run``) is stepped one robot period at a time on
those states (linearly interpolated from the log to each period), outside real
time and without a robot: the cost of the controller alone, without the
transport and the waiting of the real-time loop. Each step is timed by the wall
clock and by the thread's CPU time (which a preemption by another process does
not count); prints p50 / p99 / max of both and the share of steps longer than
the robot period.

Usage::

    python experiments/bench_step.py SCENARIO.yaml [--name RUN] [--period 0.002] [--duration 20]
"""
import argparse
import gc
import time

import numpy as np

from dynmod_drake.hardware.loop import ControllerRunner
from dynmod_drake.hardware.session import prepare
from dynmod_drake.harness.runner import run
from dynmod_drake.harness.scenarios import load_scenario, variants


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario")
    parser.add_argument("--name", help="which run of the file (default: its main run)")
    parser.add_argument("--period", type=float, default=0.002, help="robot period (s)")
    parser.add_argument("--duration", type=float, default=20.0)
    args = parser.parse_args(argv)
    scn = load_scenario(args.scenario)
    runs, name = variants(scn), args.name or scn.name
    if name not in runs:
        parser.error(f"--name {name}: no such run of {args.scenario} (its runs: {', '.join(runs)})")
    scn, notes = prepare(runs[name], period=args.period, duration=args.duration)
    for note in notes:
        print("note:", note)
    log = run(scn).log
    t, state = np.asarray(log["t"]), np.asarray(log["state"])
    dt = args.period
    steps = int(round(args.duration / dt))
    times = np.arange(steps) * dt
    states = np.column_stack([np.interp(times, t, state[:, j]) for j in range(state.shape[1])])
    runner = ControllerRunner(scn)
    n = runner.n
    runner.start(states[0, :n], states[0, n:])
    wall, cpu = np.zeros(steps), np.zeros(steps)
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        for k in range(steps):
            w, c = time.perf_counter(), time.thread_time()
            runner.step(k * dt, (k + 1) * dt, states[k, :n], states[k, n:])
            cpu[k], wall[k] = time.thread_time() - c, time.perf_counter() - w
    finally:
        gc.enable()
        gc.unfreeze()
    ms = 1e3
    for label, x in (("wall", wall), ("thread CPU", cpu)):
        print(f"{scn.name}, robot period {dt * ms:g} ms, {steps} steps, {label} per step: "
              f"p50 {np.percentile(x, 50) * ms:.3f} ms, p99 {np.percentile(x, 99) * ms:.3f} ms, "
              f"max {x.max() * ms:.3f} ms, longer than the period: {np.mean(x > dt) * 100:.2f} %")


if __name__ == "__main__":
    main()
