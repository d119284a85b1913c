"""Quick test of dynmod_drake.studies.bench (shortened; no performance targets asserted,
the machine is noisy)."""
import json
import math

import numpy as np
import pytest

from dynmod_drake.studies.bench import run_bench

KEYS = (
    "bench_sim_seconds", "repeats", "scenario_wall_s", "robot_only_wall_s",
    "plant_only_wall_s", "plant_unit_s", "outer_overhead_ratio", "vendor_overhead_ratio",
    "outer_ticks", "outer_us_per_tick", "yd_eval_us_arm3", "yd_eval_us_ur10",
    "kinematic_wall_s", "kinematic_overhead_ratio", "dynamic_loop_us_per_tick",
    "python_leaf_us_per_step", "cpp_leaf_us_per_step",
    "idle_update_wall_s", "idle_update_overhead_ratio", "update_us_per_tick", "update_budget_us_per_tick",
    "regressor_update_wall_s", "regressor_update_overhead_ratio", "regressor_update_us_per_tick",
    "nested_wall_s", "nested_overhead_ratio", "diagram_level_us_per_step",
)


# differences of two short noisy runs: may come out at or below 0
DIFFERENCES = ("outer_us_per_tick", "dynamic_loop_us_per_tick", "python_leaf_us_per_step",
               "cpp_leaf_us_per_step",
               "update_us_per_tick", "update_budget_us_per_tick", "regressor_update_us_per_tick",
               "diagram_level_us_per_step")


@pytest.mark.slow
def test_run_bench_short(tmp_path, capsys):
    out = tmp_path / "bench.json"
    result = run_bench(out, duration=1.0, repeats=3)
    assert out.is_file()
    written = json.loads(out.read_text())
    for key in KEYS:
        assert key in result and key in written, key
        value = result[key]
        assert isinstance(value, (int, float)) and not isinstance(value, bool), key
        assert math.isfinite(value) and (value > 0 or key in DIFFERENCES), (key, value)
        assert written[key] == pytest.approx(value, rel=1e-12), key
    assert result["bench_sim_seconds"] == 1.0
    assert result["repeats"] == 3 and result["processes"] == 3
    runs = result["runs"]
    assert all(len(v) == 3 for v in runs.values()) and len(runs) == 9
    # every timed run is the same simulation length: 2000 integrator steps (RK3 at 0.5 ms) in 1 s,
    # which the per-step figures divide by (the plant alone, without a periodic event to land on,
    # may take a last sliver of a step: 2000 additions of 0.5 ms fall short of 1 s)
    steps = dict(result["integrator_steps"])
    assert steps.pop("plant_only") in (2000, 2001) and set(steps.values()) == {2000}
    # Outer updates at 0, T, ..., duration - T (T = 20 ms in joint_direct.yaml).
    assert result["outer_ticks"] == 50
    assert result["yd_eval_us_ur10"] < 5000.0          # sanity bound only
    table = capsys.readouterr().out
    for key in ("outer_overhead_ratio", "vendor_overhead_ratio", "yd_eval_us_arm3"):
        assert key in table


def test_idle_update_patches_only_its_own_run():
    """The idle-update run really skips the update (the controller state stays
    at its initial value) and leaves DynamicLoop as it was."""
    from dynmod_drake.studies import bench
    from dynmod_drake.control.dynamic import DynamicLoop
    from dynmod_drake.harness.runner import build, make_simulator, simulate

    original = DynamicLoop._tick
    scn = bench.bench_scenario(0.2)
    wall, steps = bench.time_idle_update(scn)
    assert wall > 0 and steps > 0 and DynamicLoop._tick is original
    built = build(scn)
    sim = make_simulator(scn, built)
    simulate(sim, built, 0.2)
    assert len({tuple(row) for row in built.signals.log(sim.get_context())["q_c"]}) > 1     # the real update moves q_c


def test_regressor_update_evaluates_y_d_at_the_sampled_inputs_and_holds_the_state():
    """The regressor-only run calls Y_d once per tick at the sampled q, q',
    q_r', q_r'' (checked against the regressor itself), never moves the
    controller state, and leaves DynamicLoop as it was."""
    from unittest import mock

    from dynmod_drake.studies import bench
    from dynmod_drake.control.dynamic import DynamicLoop
    from dynmod_drake.control.regressors import DynamicRegressor

    original = DynamicLoop._tick
    calls = []
    real_call = DynamicRegressor.__call__

    def spy(self, q, v, zeta, zeta_dot):
        calls.append((np.array(q), np.array(v), np.array(zeta), np.array(zeta_dot)))
        return real_call(self, q, v, zeta, zeta_dot)

    scn = bench.bench_scenario(0.2)
    with mock.patch.object(DynamicRegressor, "__call__", spy):
        wall, steps = bench.time_regressor_update(scn)
    assert wall > 0 and steps > 0 and DynamicLoop._tick is original
    # The first call is DynamicLoop's warm-up at construction (zero inputs), then one per
    # tick at 0, 0.02, ..., 0.18.
    assert all(not np.any(u) for u in calls[0])
    calls = calls[1:]
    assert len(calls) == 10
    # The inputs are the ones sampled at the ticks t_k = k T: q_r' and q_r'' of eq. (60)
    # from the q, q' passed along (hand-written law, the scenario's trajectory).
    q_d_of = scn.desired
    alpha_bar = scn.gains.alpha_bar
    for k, (q, v, zeta, zeta_dot) in enumerate(calls):
        q_d, q_d_dot, q_d_ddot = q_d_of(k * scn.schedule.period)
        np.testing.assert_allclose(zeta, q_d_dot - alpha_bar * (q - q_d), atol=1e-12)
        np.testing.assert_allclose(zeta_dot, q_d_ddot - alpha_bar * (v - q_d_dot), atol=1e-12)
    # The command is held at q(0): by the last tick the robot has only sagged under
    # gravity (no start_holding here), far less than q_d has moved (0.34 rad).
    moved = np.max(np.abs(q_d_of(k * scn.schedule.period)[0] - q_d_of(0.0)[0]))
    assert np.max(np.abs(calls[-1][0] - scn.q0)) < 0.1 * moved


def test_run_bench_rejects_bad_arguments(tmp_path):
    with pytest.raises(ValueError):
        run_bench(tmp_path / "b.json", duration=0.0)
    with pytest.raises(ValueError):
        run_bench(tmp_path / "b.json", duration=1.0, repeats=0)
