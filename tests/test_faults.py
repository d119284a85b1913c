"""Faults (scenario ``faults:``, dynmod_drake/robot/faults.py): each block
against a hand-written model of what it should do, and each fault option in
a short run: it perturbs the run it is on (against the same run without it)
and is reproducible by its seed (same seed, same log; another seed, another
log)."""
import copy
import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from dynmod_drake.control.schedule import SampledBlock, TickSchedule
from dynmod_drake.harness.recipes import build
from dynmod_drake.harness.runner import run
from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, FaultConfig, load_scenario, loads_scenario, variants
from dynmod_drake.models import load_plant, scaled_model
from dynmod_drake.robot.faults import (CommandFaults, JointSensorFaults, SampleDelay, TaskSensorFaults,
                                       add_point_mass)


def normal(seed, stream, k, n):
    """The hand-written noise model: numpy's generator seeded by [seed, stream, k]."""
    return np.random.default_rng([seed, stream, k]).standard_normal(n)


def uniform(seed, stream, k):
    return np.random.default_rng([seed, stream, k]).random()


class Clock(LeafSystem):
    """Output f(t) (a vector), for feeding the fault blocks known signals."""

    def __init__(self, f, size):
        super().__init__()
        self.DeclareVectorOutputPort("y", size, lambda c, o: o.SetFromVector(f(c.get_time())))


def _simulate(block, f, size, times, input_port=0):
    b = DiagramBuilder()
    src = b.AddSystem(Clock(f, size))
    sys = b.AddSystem(block)
    b.Connect(src.get_output_port(), sys.get_input_port(input_port))
    sim = Simulator(b.Build())
    sim.Initialize()
    ctx = sys.GetMyContextFromRoot(sim.get_context())
    out = []
    for t in times:
        sim.AdvanceTo(t)
        out.append(np.array(sys.get_output_port().Eval(ctx)))
    return np.array(out)


# -- the blocks against hand-written models ------------------------------------------------------

def test_joint_sensor_faults_quantize_and_add_held_noise():
    n, Ts, step, sq, sv, seed = 3, 0.01, 0.002, 1e-3, 0.05, 7
    block = JointSensorFaults(n, sample_period=Ts, position_noise=sq, velocity_noise=sv, quantization=step,
                              seed=seed)
    state = lambda t: np.array([np.sin(t), 0.3 * t, -t, np.cos(t), 0.3, -1.0])
    times = [0.0, 0.004, 0.013, 0.0251, 0.5, 0.777]
    got = _simulate(block, state, 2 * n, times)
    offset = (np.random.default_rng([seed, 5, 0]).random(n) - 0.5) * step
    for t, y in zip(times, got):
        k = int(np.floor(t / Ts + 1e-9))
        x = state(t)
        q = np.round((x[:n] - offset) / step) * step + offset + sq * normal(seed, 0, k, n)
        v = x[n:] + sv * normal(seed, 1, k, n)
        np.testing.assert_allclose(y, np.concatenate([q, v]), rtol=0, atol=1e-15)
    assert np.all(np.abs(offset) <= step / 2)


def test_joint_sensor_quantization_alone_is_round_q_over_step():
    block = JointSensorFaults(2, sample_period=0.01, quantization=0.01, seed=0)
    o = block.offsets(0)
    q = np.array([0.123456, -0.987654])
    got = _simulate(block, lambda t: np.concatenate([q, [0.5, 0.25]]), 4, [0.0])[0]
    np.testing.assert_allclose(got[:2], np.round((q - o) / 0.01) * 0.01 + o, atol=1e-15)
    np.testing.assert_array_equal(got[2:], [0.5, 0.25])       # velocities untouched


def test_task_sensor_noise_is_held_over_its_sample_period():
    block = TaskSensorFaults(3, sample_period=0.02, noise=0.01, seed=3)
    x = lambda t: np.array([t, 2 * t, 0.5])
    times = [0.001, 0.019, 0.021, 0.3]
    got = _simulate(block, x, 3, times)
    for t, y in zip(times, got):
        np.testing.assert_allclose(y, x(t) + 0.01 * normal(3, 2, int(np.floor(t / 0.02 + 1e-9)), 3), atol=1e-15)
    assert np.allclose(got[0] - x(times[0]), got[1] - x(times[1]))    # same sample: same noise


def test_sample_delay_gives_the_input_of_steps_periods_ago():
    h, steps = 0.01, 4
    u = lambda t: np.array([1.0 + t, -t])
    times = [k * h for k in range(1, 30)]
    got = _simulate(SampleDelay(2, period=h, steps=steps), u, 2, times)
    for t, y in zip(times, got):
        k = int(round(t / h))
        np.testing.assert_allclose(y, u(max(0, k - steps) * h), atol=1e-12)   # filled with u(0) at first


def _command_model(values, seed, p, burst, delay_max, T, h, t_end):
    """Hand-written: value v (v >= 1 is command v - 1) is sent at v T; a
    sample every h (offset h / 2 when delayed, else every T at h / 2) delivers
    it if not dropped, at the first sample at or after its send sample plus
    its delay; returns the delivered value at t_end."""
    def dropped(i):
        return any(uniform(seed, 3, j) < p for j in range(max(0, i - burst + 1), i + 1))
    delivered = 0.0
    best = -1.0
    for v in values[1:]:
        i = int(v) - 1
        if v * T > t_end or dropped(i):
            continue
        sample_period = h if delay_max else T
        sent = v * T + h / 2
        arrival = sent + (delay_max * uniform(seed, 4, i) if delay_max else 0.0)
        k = np.ceil((arrival - h / 2) / sample_period - 1e-9)
        at = k * sample_period + h / 2
        if at <= t_end and at > best:
            delivered, best = v, at
    return delivered


@pytest.mark.parametrize("p, burst, delay_max", [(0.3, 1, 0.0), (0.1, 3, 0.0), (0.0, 1, 0.007), (0.2, 2, 0.004)])
def test_command_faults_against_a_hand_model(p, burst, delay_max):
    T, h, seed = 0.01, 0.001, 11
    values = np.arange(0.0, 60.0)
    block = CommandFaults(1, sample_period=h if delay_max else T, offset=h / 2, drop_probability=p,
                          burst=burst, delay_max=delay_max, seed=seed)
    times = [k * T + 0.0077 for k in range(50)]
    got = _simulate(block, lambda t: np.array([np.floor(t / T + 1e-9)]), 1, times)[:, 0]
    want = [_command_model(values, seed, p, burst, delay_max, T, h, t) for t in times]
    np.testing.assert_array_equal(got, want)
    if p:
        assert np.any(got != np.floor(np.array(times) / T))     # something was dropped


class _Counter(SampledBlock):
    def __init__(self, schedule):
        super().__init__(schedule)
        self.count = self.DeclareDiscreteState(1)

    def _tick(self, context, discrete_state, T):
        c = context.get_discrete_state(self.count).GetAtIndex(0)
        discrete_state.get_mutable_vector(self.count).SetAtIndex(0, c + 1)


@pytest.mark.parametrize("jitter", [0.0, 0.1])
def test_missed_ticks_skip_exactly_the_drawn_ticks(jitter):
    schedule = TickSchedule(period=0.01, jitter=jitter, seed=2, missed_probability=0.3, missed_seed=5)
    block = _Counter(schedule)
    sim = Simulator(block)
    sim.Initialize()
    until = 0.995
    sim.AdvanceTo(until)
    ticks = len(schedule.times(until - 1e-6))
    hand = sum(1 for j in range(ticks) if not (j > 0 and uniform(5, 7, j) < 0.3))
    assert sim.get_context().get_discrete_state(block.count).GetAtIndex(0) == hand
    assert hand < ticks


@pytest.mark.parametrize("jitter", [0.0, 0.1])
def test_the_missed_tick_seed_is_in_the_context_so_one_block_serves_several_seeds(jitter):
    schedule = TickSchedule(period=0.01, jitter=jitter, seed=2, missed_probability=0.3, missed_seed=5)
    block = _Counter(schedule)
    until = 0.995
    ticks = len(schedule.times(until - 1e-6))
    counts = []
    for seed in (5, 11):
        sim = Simulator(block)
        if seed != 5:
            block.set_missed_seed(sim.get_mutable_context(), seed)
        sim.Initialize()
        sim.AdvanceTo(until)
        hand = sum(1 for j in range(ticks) if not (j > 0 and uniform(seed, 7, j) < 0.3))
        assert sim.get_context().get_discrete_state(block.count).GetAtIndex(0) == hand
        counts.append(hand)
    assert counts[0] != counts[1]            # the two seeds miss different ticks
    with pytest.raises(ValueError, match=r"an integer in \[0, 2\^53\)"):
        block.set_missed_seed(block.CreateDefaultContext(), -1)
    with pytest.raises(ValueError, match="misses no ticks"):
        _Counter(TickSchedule(period=0.01)).set_missed_seed(block.CreateDefaultContext(), 3)


def test_point_mass_payload_by_the_parallel_axis_theorem():
    plant = load_plant("models/arm3.sdf")
    ctx = plant.CreateDefaultContext()
    frame = plant.GetFrameByName("tool_tip")
    body = frame.body()
    M0 = body.CalcSpatialInertiaInBodyFrame(ctx)
    p = frame.CalcPoseInBodyFrame(ctx).translation()
    add_point_mass(plant, ctx, body, 2.0, p)
    M = body.CalcSpatialInertiaInBodyFrame(ctx)
    m0 = M0.get_mass()
    assert M.get_mass() == pytest.approx(m0 + 2.0)
    np.testing.assert_allclose(M.get_com(), (m0 * M0.get_com() + 2.0 * p) / (m0 + 2.0), atol=1e-12)
    I = M0.CalcRotationalInertia().CopyToFullMatrix3() + 2.0 * (p @ p * np.eye(3) - np.outer(p, p))
    np.testing.assert_allclose(M.CalcRotationalInertia().CopyToFullMatrix3(), I, atol=1e-12)
    assert body.default_mass() == pytest.approx(m0)           # a parameter of the context only


@pytest.mark.parametrize("model, frame", [("models/arm3.sdf", "tool_tip"), ("models/ur10.urdf", "tool0")])
def test_scaled_model_scales_masses_and_lengths(tmp_path, model, frame):
    plants = [load_plant(model), load_plant(scaled_model(model, 1.5, 1.2, folder=tmp_path))]
    mass = [sum(p.get_body(b).default_mass() for b in _bodies(p)) for p in plants]
    assert mass[1] == pytest.approx(1.5 * mass[0])
    x = []
    for p in plants:
        ctx = p.CreateDefaultContext()
        x.append(p.GetFrameByName(frame).CalcPoseInWorld(ctx).translation())
    np.testing.assert_allclose(x[1], 1.2 * x[0], atol=1e-9)


def _bodies(plant):
    from pydrake.multibody.tree import BodyIndex
    return [BodyIndex(i) for i in range(1, plant.num_bodies())]


# -- every fault option in a short run -----------------------------------------------------------

ARM = {  # fault: its fields (joint_direct, 1 s)
    "joint_position_noise": dict(joint_position_noise=1e-3),
    "joint_velocity_noise": dict(joint_velocity_noise=0.02),
    "encoder_quantization": dict(encoder_quantization=2e-3),
    "drop_probability": dict(drop_probability=0.2),
    "drop_burst": dict(drop_probability=0.05, drop_burst=4),
    "command_delay": dict(command_delay_max=0.015),
    "missed_ticks": dict(missed_tick_probability=0.2),
    "payload": dict(payload_mass=2.0, payload_time=0.3),
    "controller_length_scale": dict(controller_length_scale=1.1),
}
TASK = {  # observer_tracking, 1 s
    "task_noise": dict(task_noise=2e-3),
    "task_delay": dict(task_delay=0.01),
}
UNSEEDED = {"payload", "controller_length_scale", "task_delay"}     # deterministic: nothing to draw


def _scenario(exp, faults, seed=0, duration=1.0):
    scn = copy.deepcopy(variants(load_scenario(EXPERIMENTS_DIR / f"{exp}.yaml"))[exp])
    scn.duration = duration
    scn.faults = dataclasses.replace(FaultConfig(), seed=seed, **faults)
    return scn


_clean = {}


def _log(exp, faults, seed=0):
    key = (exp, tuple(sorted(faults.items())), seed)
    if key not in _clean:
        r = run(_scenario(exp, faults, seed))
        assert not r.metrics["diverged"], r.metrics["diverged_reason"]
        _clean[key] = r.log
    return _clean[key]


def _same(a, b):
    return all(np.array_equal(a[k], b[k]) for k in ("t", "state", "error"))


@pytest.mark.parametrize("exp, name", [("joint_direct", k) for k in ARM] + [("observer_tracking", k) for k in TASK])
def test_each_fault_perturbs_its_run_and_is_reproducible_by_seed(exp, name):
    faults = {**ARM, **TASK}[name]
    clean, faulty = _log(exp, {}), _log(exp, faults, seed=1)
    assert not _same(clean, faulty), f"{name} did not change the run"
    again = run(_scenario(exp, faults, seed=1)).log
    assert _same(faulty, again), f"{name}: the same seed gave another log"
    if name not in UNSEEDED:
        assert not _same(faulty, _log(exp, faults, seed=2)), f"{name}: another seed gave the same log"


def test_no_fault_no_fault_system_and_the_same_diagram():
    scn = _scenario("joint_direct", {})
    names = {s.get_name() for s in build(scn).diagram.GetSystems()}
    controller = {"desired_trajectory", "dynamic_loop"}      # the OuterLoopController's systems
    assert names == {"robot", "signal_log"} | controller
    with_faults = _scenario("joint_direct", dict(joint_position_noise=1e-3, drop_probability=0.1))
    names = {s.get_name() for s in build(with_faults).diagram.GetSystems()}
    assert names == {"robot", "signal_log", "joint_sensor_faults", "command_faults"} | controller


def test_the_metrics_judge_the_true_error():
    """With a sensor fault the logged error is the true one, the
    controller's measured one is kept as error_measured."""
    log = _log("joint_direct", ARM["joint_position_noise"], seed=1)
    n = log["q_d"].shape[1]
    np.testing.assert_allclose(log["error"], log["state"][:, :n] - log["q_d"], atol=0)
    assert not np.array_equal(log["error"], log["error_measured"])


def test_faults_load_from_yaml_and_bad_values_are_refused():
    desired = "desired: {bias: [0.0, 0.0, 0.0]}\n"
    scn = loads_scenario(desired + "faults: {joint_position_noise: 0.001, drop_burst: 3, seed: 4}")
    assert scn.faults.joint_position_noise == 0.001 and scn.faults.drop_burst == 3 and scn.faults.any()
    assert not loads_scenario(desired + "faults: {seed: 4}").faults.any()
    with pytest.raises(ValueError, match="faults.nope"):
        loads_scenario(desired + "faults: {nope: 1}")
    with pytest.raises(ValueError, match="command_delay_max"):
        build(_scenario("joint_direct", dict(command_delay_max=0.05)))      # above the 20 ms period
    with pytest.raises(ValueError, match="task-space controller"):
        build(_scenario("joint_direct", dict(task_noise=0.01)))
    with pytest.raises(ValueError, match="drop_probability"):
        build(_scenario("joint_direct", dict(drop_probability=1.5)))


def test_a_payload_due_after_the_run_is_a_warning_of_the_run():
    """faults.payload_time past the run's end (a file's 10 s, run with --duration 0.3): the run
    reported ok and nothing said the payload never came; its warnings say so (the run is the
    clean one), and a payload within the run says nothing."""
    late = run(_scenario("joint_direct", dict(payload_mass=2.0, payload_time=10.0), duration=0.3))
    assert any("faults.payload_time (10 s) is not before the run's end (0.3 s): the payload of 2 kg never comes"
               in w for w in late.metrics["warnings"]), late.metrics["warnings"]
    clean = run(_scenario("joint_direct", {}, duration=0.3))
    assert _same(late.log, clean.log)
    within = run(_scenario("joint_direct", dict(payload_mass=2.0, payload_time=0.1), duration=0.3))
    assert not any("payload" in w for w in within.metrics["warnings"])
