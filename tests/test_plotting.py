"""The comparison plot's axis: a run that starts on the desired trajectory
(zero error at t = 0) does not stretch the log scale down to its clip."""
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
