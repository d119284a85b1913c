"""Benchmark: getting a simulator ready for the cells of a task-space study.

Eight cells of ``observer_tracking`` over the kinematic loop's beta and gamma
(1 simulated second each, not simulated here), in this process with warm
caches, two rounds: the seconds from a cell's scenario to its Simulator
with a diagram built per cell (``harness.recipes.build``) and with one
diagram per structure (``harness.runner.built_for``, the cell's gains
written into its context). Prints the means and medians, and how many
structures the cells have.

Usage::

    python experiments/bench_task_cells.py
"""
import statistics
import time
import warnings

from dynmod_drake.harness import runner
from dynmod_drake.harness.recipes import build
from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, load_scenario, variants
from dynmod_drake.studies.sweep import apply_overrides


def main():
    warnings.simplefilter("ignore")       # the gains' conditions are not what is measured
    base = variants(load_scenario(EXPERIMENTS_DIR / "observer_tracking.yaml"))["observer_tracking"]
    cells = [apply_overrides(base, {"duration": 1.0}, {"gains.beta": beta, "gains.gamma": gamma})
             for beta in (0.6, 0.8, 1.0, 1.2) for gamma in (0.5, 0.8)]
    runner.make_simulator(cells[0], build(cells[0]))         # the compiled kernels loaded
    for round_ in range(2):
        runner.clear_built()
        own, shared = [], []
        for cell in cells:
            start = time.perf_counter()
            runner.make_simulator(cell, build(cell))
            own.append(time.perf_counter() - start)
        for cell in cells:
            start = time.perf_counter()
            runner.make_simulator(cell, runner.built_for(cell), parameters=True)
            shared.append(time.perf_counter() - start)
        print(f"round {round_ + 1}: a diagram per cell {statistics.mean(own):.3f} s (mean); one diagram per "
              f"structure {statistics.mean(shared):.3f} s (mean), {statistics.median(shared):.3f} s (median; "
              f"the first cell builds)")
    print(f"{len({runner.structure_key(cell) for cell in cells})} structures for {len(cells)} cells")


if __name__ == "__main__":
    main()
