"""The gain scan of docs/two_rate.md, section 4: the UR10 two-rate run
(``ur10_tracking_1800s_multirate``: robust law, 8 ms adaptation, about 0.2 s
command with +-10 % jitter) with its four adaptation gains Lambda, Gamma_d,
Lambda_P, Lambda_I at c times the paper's, for ``--duration`` seconds, against
the kinematic controller on the same 8 ms tick grid
(``ur10_tracking_kinematic_1800s_multirate``, same duration)::

    python experiments/two_rate_gain_scan.py RESULTS [--scales 1 2 5 10 20 30 50 100 200 1000] [--one-rate 1 20] [--duration 300]

Each run's per-circle RMS errors go to ``RESULTS/gain_scan.json`` (a scale
already there with the same duration is not run again); the table (one row a
scale: the per-circle ratio against the kinematic controller) is printed and
written to ``RESULTS/gain_scan.md``.
"""
import argparse
import json
from pathlib import Path


from dynmod_drake.harness.runner import run
from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, load_scenario, override, variants
from per_circle import LIMIT, first_holding, ratios

RUN, PAIR = "ur10_tracking_1800s_multirate", "ur10_tracking_kinematic_1800s_multirate"
ADAPTATION_GAINS = ("Lambda", "Gamma_d", "Lambda_P", "Lambda_I")


def scenario(scale, duration, one_rate=False):
    """The two-rate run with its adaptation gains at ``scale`` times the
    paper's (None: the kinematic pair), ``duration`` seconds; ``one_rate``:
    the same at one rate (the laws at the outer ticks only, on the same 8 ms
    tick grid)."""
    runs = variants(load_scenario(EXPERIMENTS_DIR / "ur10_tracking.yaml"))
    if scale is None:
        scn = runs[PAIR]
    else:
        paper = runs["ur10_tracking_paper_gains"].gains
        scn = override(runs[RUN], {"gains": {g: [scale * x for x in getattr(paper, g)] for g in ADAPTATION_GAINS}})
        if one_rate:
            scn = override(scn, {"schedule": {"adaptation_period": 0.0, "grid": scn.schedule.adaptation_period}})
    scn.duration = duration
    return scn


def measure(scale, duration, one_rate=False):
    m = run(scenario(scale, duration, one_rate)).metrics
    return {k: m.get(k) for k in ("diverged", "diverged_at", "rms_error_per_period", "max_abs_w_hat",
                                  "max_abs_a_d_hat")}


def row(label, runs, key):
    v, kin = runs[key], runs["kinematic"]
    if v["diverged"]:
        return f"| {label} | diverged at {v['diverged_at']:.1f} s | | | | |"
    r = ratios(v, kin)
    last10 = r[-10:]
    return (f"| {label} | {r[-1]:.3f} | {last10.mean():.3f} / {last10.max():.3f} | "
            f"{first_holding(r) or 'none'} | {v['max_abs_w_hat']:.3g} | {v['max_abs_a_d_hat']:.3g} |")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path, help="output folder")
    parser.add_argument("--scales", type=float, nargs="+", default=[1, 2, 5, 10, 20, 30, 50, 100, 200, 1000])
    parser.add_argument("--one-rate", type=float, nargs="*", default=[1, 20],
                        help="scales also run at one rate (the laws at the outer ticks only)")
    parser.add_argument("--duration", type=float, default=300.0)
    args = parser.parse_args(argv)
    args.results.mkdir(parents=True, exist_ok=True)
    store = args.results / "gain_scan.json"
    runs = json.loads(store.read_text()) if store.is_file() else {}
    if runs.get("duration") != args.duration:
        runs = {"duration": args.duration}
    todo = ([("kinematic", None, False)] + [(f"{s:g}", s, False) for s in args.scales]
            + [(f"{s:g} one rate", s, True) for s in args.one_rate])
    for key, scale, one_rate in todo:
        if key not in runs:
            runs[key] = measure(scale, args.duration, one_rate)
            store.write_text(json.dumps(runs))
            print(f"{key}: done", flush=True)
    n = len(runs["kinematic"]["rms_error_per_period"])
    lines = [f"| c | circle {n} | circles {n - 9}-{n}: mean / max | first circle from which every later one "
             f"(to {n}) is <= {LIMIT} | max abs w_hat | max abs a_d_hat |", "|---|---|---|---|---|---|"]
    lines += [row(key, runs, key) for key, scale, _ in todo[1:]]
    text = "\n".join(lines) + "\n"
    (args.results / "gain_scan.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
