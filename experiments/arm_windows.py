"""The four arms of example-robot-data (the files of tests/test_arms.py: the
model, the driven joints, q0 and a vendor bandwidth, the rest the defaults)
over a longer run: the largest joint error of the default controller over
the kinematic controller's in the 5 s before every ``--every`` seconds, and
each joint's errors at the end, and the default controller's w_hat along the
run (docs/own_robot.md section 4)::

    python experiments/arm_windows.py --duration 240 [--arms panda,z1] [--bandwidths 10]
"""
import argparse
import importlib.util
import sys
import tempfile
from pathlib import Path

import numpy as np

from dynmod_drake.harness.runner import run_many

ROOT = Path(__file__).resolve().parent.parent


def _arm_files():
    """tests/test_arms.py as a module (its ARMS, BANDWIDTHS and scenario_text)."""
    spec = importlib.util.spec_from_file_location("test_arms", ROOT / "tests" / "test_arms.py")
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(ROOT / "tests"))        # (it imports the tests' conftest)
    spec.loader.exec_module(module)
    return module


def largest_in_window(result, end, span=5.0):
    """Each joint's largest |error| over (end - span, end]."""
    t, e = np.asarray(result.log["t"]), np.abs(np.asarray(result.log["error"]))
    return np.max(e[(t > end - span - 1e-9) & (t <= end + 1e-9)], axis=0)


def main(argv=None):
    arms = _arm_files()
    p = argparse.ArgumentParser(description=__doc__.split("::")[0], formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--duration", type=float, default=240.0)
    p.add_argument("--every", type=float, default=30.0)
    p.add_argument("--arms", default=",".join(arms.ARMS))
    p.add_argument("--bandwidths", default=",".join(f"{b:g}" for b in arms.BANDWIDTHS))
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: one per core)")
    args = p.parse_args(argv)
    pairs = [(a, float(b)) for a in args.arms.split(",") for b in args.bandwidths.split(",")]
    with tempfile.TemporaryDirectory() as folder:
        jobs = []
        for arm, bw in pairs:
            path = Path(folder) / f"{arm}_{bw:g}hz.yaml"
            path.write_text(arms.scenario_text(arm, bw))
            jobs += [(path, f"{arm}_{bw:g}hz", args.duration), (path, f"{arm}_{bw:g}hz_kinematic", args.duration)]
        results = run_many(jobs, processes=args.jobs)
    ends = np.arange(args.every, args.duration + 1e-9, args.every)
    print("largest joint error over the 5 s before t, default / kinematic")
    print(f"{'arm':8s} {'vendor':>7s} " + " ".join(f"{end:7g}s" for end in ends) + "   diverged")
    for k, (arm, bw) in enumerate(pairs):
        default, kinematic = results[2 * k], results[2 * k + 1]
        ratios = [largest_in_window(default, end).max() / largest_in_window(kinematic, end).max() for end in ends]
        print(f"{arm:8s} {bw:5g}Hz " + " ".join(f"{r:8.3f}" for r in ratios)
              + f"   {default.metrics['diverged']}/{kinematic.metrics['diverged']}")
    print(f"\neach joint's largest error (deg) over the last 5 s, default / kinematic, at t = {args.duration:g} s")
    for k, (arm, bw) in enumerate(pairs):
        a, b = (np.degrees(largest_in_window(r, args.duration)) for r in results[2 * k:2 * k + 2])
        print(f"{arm:8s} {bw:5g}Hz " + "  ".join(f"{x:.3f}/{y:.3f}" for x, y in zip(a, b)))
    print(f"\nthe default controller's w_hat per joint at t = {', '.join(f'{end:g}' for end in ends[1::2])} s")
    for k, (arm, bw) in enumerate(pairs):
        t, w = np.asarray(results[2 * k].log["t"]), np.asarray(results[2 * k].log["w_hat"])
        rows = [w[np.searchsorted(t, end, side="right") - 1] for end in ends[1::2]]
        print(f"{arm:8s} {bw:5g}Hz " + " | ".join(" ".join(f"{x:.4f}" for x in row) for row in rows))


if __name__ == "__main__":
    main()
