"""The paper's plots of a run, and the side-by-side comparison of the six runs
of an experiment. Each function writes PNG files and returns their names."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..harness.files import write_figure  # noqa: E402
from ..harness.metrics import error_norms, in_units, units_of  # noqa: E402

_ERROR_LABELS = {"joint": "joint error q - q_d", "task": "task error x - x_d"}


def _series(ax, t, y, label, ylabel, units=""):
    y = np.atleast_2d(np.asarray(y).T).T
    for i in range(y.shape[1]):
        ax.plot(t, y[:, i], label=f"{label}{i + 1}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel + (f" ({units})" if units else ""))
    ax.grid(True, alpha=0.3)
    # in columns of at most 8 for many joints: one column of 32 was taller than the figure
    ax.legend(loc="best", fontsize=8 if y.shape[1] <= 8 else 6, ncol=-(-y.shape[1] // 8))


def plot_run(log, *, title, error_kind, outdir, joint_units=None):
    """Errors, w_hat, w_I_hat, a_d_hat and q_c - q_r of one run (``joint_units``:
    "deg" or "m" per joint, from the joint types; None: deg)."""
    outdir.mkdir(parents=True, exist_ok=True)
    t = log["t"]
    written = []

    def save(fig, name):
        with np.errstate(over="ignore", invalid="ignore"):      # (the ticks of a far diverged run: write_figure)
            fig.tight_layout()
        write_figure(outdir / name, fig, dpi=110)
        plt.close(fig)
        written.append(name)

    e = in_units(log["error"], error_kind, joint_units)
    fig, ax = plt.subplots(figsize=(7, 3.6))
    _series(ax, t, e, "e", _ERROR_LABELS[error_kind], units_of(error_kind, joint_units))
    ax.set_title(f"{title}: tracking errors")
    save(fig, "errors.png")
    for key, label, ylabel in (("w_hat", "w", "scale estimate w_hat"),
                               ("w_I_hat", "wI", "estimate w_I_hat"),
                               ("w_P_hat", "wP", "estimate w_P_hat"),
                               ("a_d_hat", "a", "dynamic parameter estimate a_d_hat"),
                               ("a_k_hat", "ak", "kinematic estimate a_k_hat (m)")):
        if key in log:
            fig, ax = plt.subplots(figsize=(7, 3.6))
            _series(ax, t, log[key], label, ylabel)
            if key == "a_d_hat":
                ax.get_legend().remove()
            ax.set_title(f"{title}: {key}")
            save(fig, f"{key}.png")
    if "q_c" in log and "q_r" in log:
        fig, ax = plt.subplots(figsize=(7, 3.6))
        _series(ax, t, log["q_c"] - log["q_r"], "j", "q_c - q_r", "rad")
        ax.set_title(f"{title}: injected compensation q_c - q_r")
        save(fig, "qc_minus_qr.png")
    return written


def plot_comparison(results, *, title, error_kind, outfile):
    """Error norm of every run of an experiment on one log-scale axis."""
    fig, ax = plt.subplots(figsize=(10, 3.8))
    lowest = []
    for i, r in enumerate(results):
        norms = error_norms(r.log, error_kind, r.metrics.get("joint_units"))
        label = r.name + (f" (diverged at {r.metrics['diverged_at']:.2f} s)"
                          if r.metrics["diverged"] else "")
        # the colour cycle has ten colours: the next ten runs are dashed
        ax.semilogy(r.log["t"], np.maximum(norms, 1e-10), label=label, linestyle=("-", "--", ":")[i // 10 % 3])
        after_start = norms[1:][np.isfinite(norms[1:]) & (norms[1:] > 0)]   # a run may start on q_d
        if after_start.size:
            lowest.append(after_start.min())
    if lowest:
        ax.set_ylim(bottom=max(0.5 * min(lowest), 1e-10))
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"|error| ({units_of(error_kind, results[0].metrics.get('joint_units') if results else None)})")
    ax.set_title(f"{title}: all runs")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))      # beside the curves, not on them
    fig.tight_layout()
    write_figure(outfile, fig, dpi=110)
    plt.close(fig)
    return outfile.name


def plot_error_panels(results, *, title, error_kind, outfile):
    """The tracking errors of the runs that did not diverge, one panel per
    run, on shared axes (the same error scale for the proposed and the
    kinematic controllers)."""
    kept = [r for r in results if not r.metrics["diverged"]]
    if not kept:
        return None
    fig, axes = plt.subplots(len(kept), 1, figsize=(7, 1.2 + 2.0 * len(kept)), sharex=True, sharey=True,
                             squeeze=False)
    for ax, r in zip(axes[:, 0], kept):
        e = in_units(r.log["error"], error_kind, r.metrics.get("joint_units"))
        _series(ax, r.log["t"], e, "e", "error", units_of(error_kind, r.metrics.get("joint_units")))
        ax.set_title(r.name, fontsize=9)
        ax.label_outer()
    fig.suptitle(f"{title}: {_ERROR_LABELS[error_kind]}, same scale")
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.35 / (1.2 + 2.0 * len(kept))))   # room for the title
    write_figure(outfile, fig, dpi=110)
    plt.close(fig)
    return outfile.name


def plot_rms_per_period(results, *, title, error_kind, period, outfile):
    """RMS error over each period of a periodic desired trajectory, one line
    per run (metrics ``rms_error_per_period``): whether the accuracy improves
    as the estimates adapt (a logarithmic scale: values that are not
    positive are left out). Returns None when no run has a complete period
    with a positive RMS."""
    def positive(values):
        rms = np.array([np.nan if x is None else x for x in values], float)
        return np.where(rms > 0, rms, np.nan)
    kept = [r for r in results if np.any(positive(r.metrics.get("rms_error_per_period") or []) > 0)]
    if not kept:
        return None
    fig, ax = plt.subplots(figsize=(10, 4.2))
    colors = plt.get_cmap("tab20")(np.linspace(0.0, 1.0, 20))
    for i, r in enumerate(kept):
        rms = positive(r.metrics["rms_error_per_period"])
        label = r.name + (f" (diverged at {r.metrics['diverged_at']:.1f} s)" if r.metrics["diverged"] else "")
        ax.semilogy(period * np.arange(1, len(rms) + 1), rms, marker="o", markersize=3, label=label,
                    color=colors[(2 * i) % 20 + (2 * i) // 20 % 2])
    ax.set_xlabel("end of the period (s)")
    ax.set_ylabel(f"RMS |error| over the period "
                  f"({units_of(error_kind, results[0].metrics.get('joint_units') if results else None)})")
    ax.set_title(f"{title}: RMS error per period of the desired trajectory ({period:.3g} s)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    write_figure(outfile, fig, dpi=110)
    plt.close(fig)
    return outfile.name
