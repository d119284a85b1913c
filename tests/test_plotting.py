"""The figures: the comparison plot's axis (a run that starts on the desired trajectory
(zero error at t = 0) does not stretch the log scale down to its clip), and a run far diverged."""
import json
from types import SimpleNamespace

import matplotlib
import numpy as np

matplotlib.use("Agg")

from dynmod_drake.app import plotting  # noqa: E402


def test_comparison_axis_starts_below_the_smallest_error_after_t0(tmp_path, monkeypatch):
    seen = {}
    original = plotting.plt.close

    def keep_limits(fig):
        seen["ylim"] = fig.axes[0].get_ylim()
        original(fig)

    monkeypatch.setattr(plotting.plt, "close", keep_limits)
    t = np.linspace(0.0, 1.0, 11)
    error = np.zeros((11, 2))
    error[1:, 0] = np.geomspace(1e-2, 1e-4, 10)          # radians: 0 at t = 0, then 1e-2 ... 1e-4
    runs = [SimpleNamespace(name=name, log={"t": t, "error": scale * error}, metrics={"diverged": False})
            for name, scale in (("a", 1.0), ("b", 10.0))]
    plotting.plot_comparison(runs, title="x", error_kind="joint", outfile=tmp_path / "c.png")
    assert (tmp_path / "c.png").is_file()
    smallest = np.degrees(1e-4)
    np.testing.assert_allclose(seen["ylim"][0], 0.5 * smallest, rtol=1e-9)


def test_the_figures_of_a_run_that_diverged_far_are_drawn_without_numpy_warnings(tmp_path):
    """A desired position of 1e308 deg: the run diverges at once with errors of 1e306 rad, where
    matplotlib's tick placement overflows; its figures are written, and no numpy warning (an error
    under this suite's filterwarnings) reaches the command."""
    from dynmod_drake.app.cli import main
    from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR
    text = (EXPERIMENTS_DIR / "joint_direct.yaml").read_text()
    assert "  bias: [36.0, 0.0, 0.0]" in text
    path = tmp_path / "big.yaml"
    path.write_text(text.replace("name: joint_direct", "name: big").replace("  bias: [36.0, 0.0, 0.0]",
                                                                            "  bias: [1.0e+308, 0.0, 0.0]")
                    .replace("models/arm3.sdf", str(EXPERIMENTS_DIR.parent / "models" / "arm3.sdf")))
    out = tmp_path / "o"
    assert main(["reproduce", f"{path}::big", f"{path}::big_kinematic", "--out", str(out), "--jobs", "1",
                 "--duration", "0.1"]) == 0
    for run in ("big", "big_kinematic"):
        assert (out / run / "errors.png").is_file()
        assert json.loads((out / run / "metrics.json").read_text())["diverged"]
    assert (out / "big" / "comparison.png").is_file()


def test_a_run_of_many_joints_is_plotted_without_a_layout_warning(tmp_path):
    """32 joints (a humanoid's): the legend of one column was taller than the figure, and
    matplotlib's "Tight layout not applied" reached the console (an error under this suite's
    filterwarnings)."""
    t = np.linspace(0.0, 1.0, 51)
    n = 32
    log = {"t": t, "error": np.outer(np.sin(t), np.arange(n)) * 1e-3}
    runs = [SimpleNamespace(name=f"run{k}", log=log, metrics={"diverged": False}) for k in range(2)]
    assert plotting.plot_error_panels(runs, title="many", error_kind="joint",
                                      outfile=tmp_path / "panels.png") == "panels.png"
