"""Write the estimates of the oracle runs (``ur10_tracking_oracle_600s``,
``ur10_tracking_oracle_600s_periodic``; docs/robust_law.md, section 5):
those of ``ur10_tracking_1800s`` at the end of its best circle against
``ur10_tracking_kinematic_1800s`` (the smallest ratio of the per-circle RMS
errors, from ``--start`` seconds on), to experiments/data/ur10_oracle_estimates.yaml::

    dynmod reproduce ur10_tracking_1800s ur10_tracking_kinematic_1800s --out RESULTS
    python experiments/oracle_estimates.py RESULTS
"""
import argparse
import json
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "data" / "ur10_oracle_estimates.yaml"
ESTIMATES = (("w0", "w_hat"), ("a_d0", "a_d_hat"), ("w_I0", "w_I_hat"), ("w_P0", "w_P_hat"))


def best_circle(results, start):
    """(circle index k, its end time, the ratio): the circle [k P, (k+1) P)
    from ``start`` on with the smallest ratio of the robust run's RMS error
    to the kinematic run's."""
    robust, kinematic = (json.loads((results / name / "metrics.json").read_text())
                         for name in ("ur10_tracking_1800s", "ur10_tracking_kinematic_1800s"))
    period = 2 * np.pi            # the desired circle's period (omega = 1 rad/s)
    ratios = [(a / b, k) for k, (a, b) in enumerate(zip(robust["rms_error_per_period"],
                                                       kinematic["rms_error_per_period"]))
              if k * period >= start - 1e-9 and a is not None and b]
    ratio, k = min(ratios)
    return k, (k + 1) * period, ratio


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path, help="the --out folder of the two 1800 s runs")
    parser.add_argument("--start", type=float, default=300.0, help="the first circle starts at or after this (s)")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    k, end, ratio = best_circle(args.results, args.start)
    log = dict(np.load(args.results / "ur10_tracking_1800s" / "log.npz"))
    i = int(np.searchsorted(log["t"], end, side="left")) - 1       # the last sample of the circle
    lines = ["# The estimates of ur10_tracking_1800s at the end of its best circle against the kinematic",
             f"# controller from {args.start:g} s on: circle {k} (t = {end:.1f} s, {ratio:.2f}x). Written by",
             "#   dynmod reproduce ur10_tracking_1800s ur10_tracking_kinematic_1800s --out RESULTS",
             "#   python experiments/oracle_estimates.py RESULTS",
             "# and read by the extra runs oracle_600s and oracle_600s_periodic of ur10_tracking.yaml.",
             "gains:"]
    for field, name in ESTIMATES:
        lines.append(f"  {field}: [{', '.join(repr(float(v)) for v in log[name][i])}]")
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}: circle {k}, t = {log['t'][i]:.2f} s, ratio {ratio:.3f}")


if __name__ == "__main__":
    main()
