"""Benchmark: what a cell of a quick map spends building and simulating.

For every cell of ``dynmod map NAME --quick`` (10 simulated seconds), in this
process, after two cells that load the compiled kernels: the seconds spent
getting a simulator ready (building the diagram, or with one diagram per
structure, ``harness.runner.built_for``, its context with the cell's gains)
and the seconds simulating; then every cell again end to end
(``studies.sweep.run_cell``, the task of a map's worker). Prints one JSON
line: the means, the medians and the sum.

Usage::

    python experiments/bench_cell_build.py outer_rate
    python experiments/bench_cell_build.py vendor_uncertainty
"""
import argparse
import json
import time

import numpy as np

from dynmod_drake.harness import runner
from dynmod_drake.studies import maps
from dynmod_drake.studies.sweep import cell_scenario, run_cell


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("map", choices=maps.MAP_NAMES)
    name = parser.parse_args().map
    cells = maps.MAPS[name].cells(quick=True)
    run_cell(cells[0])
    run_cell(cells[1])
    setup, simulate = [], []
    for cell in cells:
        scn = cell_scenario(cell)
        start = time.perf_counter()
        built = runner.built_for(scn)
        sim = runner.make_simulator(scn, built, initialize=False, parameters=True)
        ready = time.perf_counter()
        try:
            sim.Initialize()
            runner.simulate(sim, built, scn.duration, scn)
        except RuntimeError:        # a diverged cell: its time counts as well
            pass
        setup.append(ready - start)
        simulate.append(time.perf_counter() - ready)
    runner.clear_built()
    whole = []
    for cell in cells:
        start = time.perf_counter()
        run_cell(cell)
        whole.append(time.perf_counter() - start)
    print(json.dumps({"map": name, "cells": len(cells), "build_mean_s": float(np.mean(setup)),
                      "build_median_s": float(np.median(setup)), "simulate_mean_s": float(np.mean(simulate)),
                      "run_cell_mean_s": float(np.mean(whole)), "run_cell_sum_s": float(np.sum(whole))}))


if __name__ == "__main__":
    main()
