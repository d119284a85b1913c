"""timing.png: how the real-time loop kept its periods."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..harness.files import write_figure  # noqa: E402


def plot_timing(timing, summary, path, *, title):
    """Three panels: lateness of each period's start over time (missed
    periods marked), the distribution of period lengths, and of compute time
    against the robot period."""
    dt = summary["robot_period"]
    ms = 1e3
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    t, late = timing["start"], timing["lateness"] * ms
    ax = axes[0]
    ax.plot(t, late, ".", ms=2, label="lateness")
    missed = timing["missed"] > 0
    at_end = summary.get("missed_at_end", 0)       # no period follows them: not marked
    ax.plot(t[missed], late[missed], "rx", ms=4, label=f"after missed periods ({summary['missed_periods'] - at_end})"
            + (f"; {at_end} more missed at the end" if at_end else ""))
    ax.axhline(dt * ms, color="k", lw=0.8, ls="--", label="one robot period")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("start after nominal (ms)")
    ax.legend(fontsize=7)
    stats = (f"p50 {summary.get('lateness_p50_ms', float('nan')):.3f} ms, "
             f"p99 {summary.get('lateness_p99_ms', float('nan')):.3f} ms, "
             f"max {summary.get('lateness_max_ms', float('nan')):.3f} ms")
    ax.set_title(f"lateness: {stats}", fontsize=8)
    for ax, key, label in ((axes[1], "length", "period length (ms)"), (axes[2], "compute", "compute time (ms)")):
        x = timing[key] * ms
        if len(x):
            ax.hist(x, bins=np.linspace(0, max(2.5 * dt * ms, float(np.max(x))), 80), log=True)
        ax.axvline(dt * ms, color="k", lw=0.8, ls="--")
        ax.set_xlabel(label)
        ax.set_ylabel("periods")
    axes[2].set_title(f"overruns (compute > period): {summary['overruns']} of {summary['periods']}", fontsize=8)
    axes[1].set_title(f"robot period {dt * ms:g} ms ({1 / dt:g} Hz)", fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    write_figure(path, fig, dpi=110)
    plt.close(fig)
