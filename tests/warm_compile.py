"""Fill the numba cache before the test workers start (``conftest.py`` runs
this, in two processes, when the cache is empty, as in a fresh clone): one
short run of every distinct kind of controller the experiments hold (its
recipe, the law, the baseline, the two-rate loop, the vendor, the model),
the kinds split between the processes by ``part`` of ``parts``. Each worker
then reads the compiled kernels instead of compiling them again, and so does
every command a test starts.

    python tests/warm_compile.py PART PARTS
"""
import sys
import warnings


def kinds():
    """One scenario of each distinct kind, in a fixed order."""
    from dynmod_drake.harness.scenarios import experiment_files, load_scenario, variants
    seen = {}
    for path in experiment_files().values():
        for scn in variants(load_scenario(path)).values():
            key = (scn.controller, scn.kinematic_baseline, scn.law.type, scn.schedule.adaptation_period,
                   scn.robot.vendor.type, str(scn.robot.model))
            seen.setdefault(key, scn)
    return list(seen.values())


def main(part, parts):
    from dynmod_drake.harness.runner import run
    for i, scn in enumerate(kinds()):
        if i % parts == part:
            scn.duration = 2.5 * scn.schedule.period      # two outer ticks at least: every kernel is called
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                run(scn)


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]))
