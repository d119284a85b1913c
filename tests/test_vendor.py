"""Tests of dynmod_drake.robot.vendor: the vendor PI / PID servo loops.

Every law is checked against an independent numpy loop over the vendor ticks.
Timing convention (Drake): the periodic update at t_k = k h uses the inputs at
t_k; its result is visible at t_k after the update and on (t_k, t_{k+1}].
Times are never compared for equality; the Simulator-based tests sample the
output at mid-interval times (k + 1/2) h.
"""
import numpy as np
import pytest

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from dynmod_drake.robot.vendor import (
    VELOCITY_REFERENCES,
    PIDPositionVendor,
    PIVelocityVendor,
    PythonPIVelocityVendor,
)

H = 5e-4
N_JOINTS = 3
KP_PI = np.array([30.0, 20.0, 10.0])
KI_PI = np.array([15.0, 12.0, 5.0])
KD_PID = np.array([30.0, 25.0, 20.0])
KP_PID = np.array([15.0, 14.0, 13.0])
KI_PID = np.array([10.0, 9.0, 8.0])
Q0 = np.array([np.pi / 6, np.pi / 3, -5 * np.pi / 6])


def assert_close(actual, expected, scale=None):
    """Agreement to 1e-12, relative to the magnitude of the expected signal
    (``scale``: max |expected| over the whole sequence, at least 1)."""
    expected = np.asarray(expected)
    if scale is None:
        scale = max(1.0, float(np.max(np.abs(expected))))
    np.testing.assert_allclose(actual, expected, rtol=0, atol=1e-12 * scale)


def step(system, context):
    """One vendor tick: apply the periodic discrete update to ``context``."""
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))


def voltage(system, context):
    return system.GetOutputPort("voltage").Eval(context).copy()


def run_ticks(system, commands, states, q0=None):
    """Fix the inputs for tick k, do the update, read the held voltage."""
    ctx = system.CreateDefaultContext()
    if q0 is not None:
        system.set_initial_command_position(ctx, q0)
    out = []
    for c, x in zip(commands, states):
        system.GetInputPort("command").FixValue(ctx, c)
        system.GetInputPort("measured_state").FixValue(ctx, x)
        step(system, ctx)
        out.append(voltage(system, ctx))
    return np.array(out)


def run_simulator(system, commands, states, q0=None):
    """Same with a Simulator: inputs of tick k are fixed during (t_{k-1}, t_k),
    the output of tick k is read at (k + 1/2) h."""
    sim = Simulator(system)
    ctx = sim.get_mutable_context()
    if q0 is not None:
        system.set_initial_command_position(ctx, q0)
    out = []
    for k, (c, x) in enumerate(zip(commands, states)):
        system.GetInputPort("command").FixValue(ctx, c)
        system.GetInputPort("measured_state").FixValue(ctx, x)
        if k == 0:
            sim.Initialize()
        sim.AdvanceTo((k + 0.5) * system.period)
        out.append(voltage(system, ctx))
    return np.array(out)


def random_inputs(num_ticks, seed, hold=1, n=N_JOINTS):
    """Commands held for ``hold`` ticks (an outer loop slower than the vendor)
    and a measured state that changes at every tick."""
    rng = np.random.default_rng(seed)
    commands = np.repeat(rng.normal(size=(-(-num_ticks // hold), n)), hold, axis=0)[:num_ticks]
    states = rng.normal(size=(num_ticks, 2 * n))
    return commands, states


# ---------------------------------------------------------------------------
# Independent reference loops
# ---------------------------------------------------------------------------
def pi_reference(commands, states, *, K_P, K_I, h, qc0, delay=0, limit=None):
    n = K_P.size
    qc = np.array(qc0, dtype=float)
    out = []
    for k in range(len(commands)):
        qcd = commands[k - delay] if k >= delay else np.zeros(n)
        q, v = states[k][:n], states[k][n:]
        u = -K_P * (v - qcd) - K_I * (q - qc)  # eq. (6)
        qc = qc + h * qcd
        out.append(u if limit is None else np.clip(u, -limit, limit))
    return np.array(out)


def pid_reference(commands, states, *, mode, K_D, K_P, K_I, h, q0, Tc=None, delay=0):
    n = K_P.size
    seen = [commands[k - delay] if k >= delay else np.array(q0) for k in range(len(commands))]

    def c_at(j):  # command seen by the law at tick j (q0 before tick 0)
        return seen[j] if j >= 0 else np.array(q0)

    S = np.zeros(n)
    r = np.array(q0, dtype=float)
    out, refs = [], []
    for k in range(len(commands)):
        q, v = states[k][:n], states[k][n:]
        c = c_at(k)
        if mode == "difference":
            ref, ref_dot = c, (c - c_at(k - 1)) / h
        elif mode == "zero":
            ref, ref_dot = c, np.zeros(n)
        elif mode == "interpolate":
            N = int(round(Tc / h))
            ref, ref_dot = r.copy(), (c - c_at(k - N)) / Tc
            r = r + h * ref_dot
        u = -K_D * (v - ref_dot) - K_P * (q - ref) - K_I * S  # eq. (42)
        S = S + h * (q - ref)
        out.append(u)
        refs.append(ref)
    return np.array(out), np.array(refs)


def make_pi(**kw):
    return PIVelocityVendor(K_P=KP_PI, K_I=KI_PI, **kw)


def make_pid(mode, **kw):
    return PIDPositionVendor(K_D=KD_PID, K_P=KP_PID, K_I=KI_PID, velocity_reference=mode, **kw)


ALL_VENDORS = [
    pytest.param(lambda: make_pi(), id="pi"),
    pytest.param(lambda: make_pi(command_delay_steps=2, voltage_limit=3.0), id="pi-delay-limit"),
    pytest.param(lambda: make_pid("difference"), id="pid-difference"),
    pytest.param(lambda: make_pid("zero", command_delay_steps=1), id="pid-zero-delay"),
    pytest.param(lambda: make_pid("interpolate", command_period=4 * H), id="pid-interpolate"),
    pytest.param(
        lambda: make_pid("interpolate", command_period=4 * H, command_delay_steps=3, voltage_limit=[1, 2, 3]),
        id="pid-interpolate-delay-limit",
    ),
    pytest.param(lambda: PythonPIVelocityVendor(K_P=KP_PI, K_I=KI_PI, period=H), id="python-pi"),
]


# ---------------------------------------------------------------------------
# Ports and structure
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("factory", ALL_VENDORS)
def test_ports_and_no_feedthrough(factory):
    v = factory()
    assert v.num_input_ports() == 2 and v.num_output_ports() == 1
    assert v.GetInputPort("command").size() == N_JOINTS
    assert v.GetInputPort("measured_state").size() == 2 * N_JOINTS
    assert v.GetOutputPort("voltage").size() == N_JOINTS
    # the voltage is a held discrete state, never a feedthrough of the inputs
    assert not v.HasAnyDirectFeedthrough()
    # a single periodic update at the vendor rate, offset 0
    attr = v.GetUniquePeriodicDiscreteUpdateAttribute()
    assert attr is not None
    assert attr.period_sec() == pytest.approx(H, rel=1e-15) and attr.offset_sec() == 0.0


@pytest.mark.parametrize("factory", ALL_VENDORS)
def test_voltage_is_zero_before_the_first_tick(factory):
    v = factory()
    ctx = v.CreateDefaultContext()
    v.GetInputPort("command").FixValue(ctx, np.ones(N_JOINTS))
    v.GetInputPort("measured_state").FixValue(ctx, np.ones(2 * N_JOINTS))
    np.testing.assert_array_equal(voltage(v, ctx), np.zeros(N_JOINTS))


# ---------------------------------------------------------------------------
# PI velocity vendor, eq. (6)
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("delay", [0, 1, 3])
@pytest.mark.parametrize("hold", [1, 4])
def test_pi_matches_hand_loop(delay, hold):
    commands, states = random_inputs(12, seed=10 + delay + hold, hold=hold)
    v = make_pi(command_delay_steps=delay)
    expected = pi_reference(commands, states, K_P=KP_PI, K_I=KI_PI, h=H, qc0=Q0, delay=delay)
    assert_close(run_ticks(v, commands, states, q0=Q0), expected)
    assert_close(run_simulator(make_pi(command_delay_steps=delay), commands, states, q0=Q0), expected)


def test_pi_integrates_the_velocity_command():
    commands, states = random_inputs(9, seed=3)
    v = make_pi()
    ctx = v.CreateDefaultContext()
    v.set_initial_command_position(ctx, Q0)
    qc = Q0.copy()
    for c, x in zip(commands, states):
        v.GetInputPort("command").FixValue(ctx, c)
        v.GetInputPort("measured_state").FixValue(ctx, x)
        step(v, ctx)
        qc = qc + H * c
        assert_close(v.get_command_position(ctx), qc)


def test_pi_other_period():
    h = 1e-3
    commands, states = random_inputs(7, seed=4)
    v = PIVelocityVendor(K_P=KP_PI, K_I=KI_PI, period=h)
    expected = pi_reference(commands, states, K_P=KP_PI, K_I=KI_PI, h=h, qc0=np.zeros(3))
    assert_close(run_simulator(v, commands, states), expected)


def test_python_pi_vendor_matches_hand_loop_and_cpp():
    commands, states = random_inputs(10, seed=5, hold=3)
    expected = pi_reference(commands, states, K_P=KP_PI, K_I=KI_PI, h=H, qc0=Q0)
    for python_output in (False, True):
        py = PythonPIVelocityVendor(K_P=KP_PI, K_I=KI_PI, period=H, python_output=python_output)
        assert_close(run_ticks(py, commands, states, q0=Q0), expected)
        py = PythonPIVelocityVendor(K_P=KP_PI, K_I=KI_PI, period=H, python_output=python_output)
        assert_close(run_simulator(py, commands, states, q0=Q0), expected)
    assert_close(run_simulator(make_pi(), commands, states, q0=Q0), expected)


def test_pi_command_delay_shifts_the_command_response():
    """With a constant measured state the delayed vendor's voltage is the
    undelayed one shifted by d ticks (earlier ticks: as if the command were 0)."""
    d = 3
    K = 10
    rng = np.random.default_rng(7)
    commands = rng.normal(size=(K, N_JOINTS))
    x = np.concatenate([Q0 + 0.1, [0.2, -0.3, 0.4]])
    states = np.tile(x, (K, 1))
    u0 = run_ticks(make_pi(), commands, states, q0=Q0)
    ud = run_ticks(make_pi(command_delay_steps=d), commands, states, q0=Q0)
    assert_close(ud[d:], u0[: K - d])
    # before the delayed command arrives: the law with zero command
    rest = -KP_PI * x[3:] - KI_PI * (x[:3] - Q0)
    for k in range(d):
        assert_close(ud[k], rest)
    assert not np.allclose(ud[d], rest)


def test_zero_order_hold_between_ticks():
    """The voltage stays constant when the inputs change mid-interval, and
    the next tick uses the inputs present at that tick."""
    v = make_pi()
    sim = Simulator(v)
    ctx = sim.get_mutable_context()
    v.set_initial_command_position(ctx, Q0)
    c0, x0 = np.array([0.1, 0.2, 0.3]), np.concatenate([Q0 + 0.01, [0.5, 0.6, 0.7]])
    c1, x1 = np.array([-1.0, 2.0, -3.0]), np.concatenate([Q0 - 0.2, [-0.5, 1.6, 0.0]])
    cmd, meas = v.GetInputPort("command"), v.GetInputPort("measured_state")
    cmd.FixValue(ctx, c0)
    meas.FixValue(ctx, x0)
    sim.Initialize()
    sim.AdvanceTo(0.25 * H)  # tick 0 done with (c0, x0)
    u_tick0 = -KP_PI * (x0[3:] - c0) - KI_PI * (x0[:3] - Q0)
    assert_close(voltage(v, ctx), u_tick0)
    cmd.FixValue(ctx, c1)  # change mid-interval
    meas.FixValue(ctx, x1)
    assert_close(voltage(v, ctx), u_tick0)  # no feedthrough
    sim.AdvanceTo(0.75 * H)
    assert_close(voltage(v, ctx), u_tick0)  # held
    sim.AdvanceTo(1.5 * H)  # tick 1 sees (c1, x1) and q_c = Q0 + h c0
    u_tick1 = -KP_PI * (x1[3:] - c1) - KI_PI * (x1[:3] - (Q0 + H * c0))
    assert_close(voltage(v, ctx), u_tick1)
    # PID: same behaviour
    p = make_pid("difference")
    sim = Simulator(p)
    ctx = sim.get_mutable_context()
    p.set_initial_command_position(ctx, Q0)
    p.GetInputPort("command").FixValue(ctx, Q0 + 0.1)
    p.GetInputPort("measured_state").FixValue(ctx, x0)
    sim.Initialize()
    sim.AdvanceTo(0.3 * H)
    u_held = voltage(p, ctx)
    p.GetInputPort("command").FixValue(ctx, Q0 - 5.0)
    p.GetInputPort("measured_state").FixValue(ctx, x1)
    sim.AdvanceTo(0.9 * H)
    np.testing.assert_array_equal(voltage(p, ctx), u_held)


def test_voltage_saturation():
    limit = np.array([0.5, 1.0, 2.0])
    commands, states = random_inputs(10, seed=11)
    for delay in (0, 2):
        v = make_pi(command_delay_steps=delay, voltage_limit=limit)
        expected = pi_reference(commands, states, K_P=KP_PI, K_I=KI_PI, h=H, qc0=Q0, delay=delay, limit=limit)
        got = run_simulator(v, commands, states, q0=Q0)
        assert_close(got, expected)
        assert np.all(np.abs(got) <= limit)
        assert np.any(np.abs(got) == limit)  # the limit is actually active
        # the integral is not affected by the saturation (no anti-windup)
        raw = pi_reference(commands, states, K_P=KP_PI, K_I=KI_PI, h=H, qc0=Q0, delay=delay)
        assert np.any(np.abs(raw) > limit)
    # scalar limit, PID
    commands, states = random_inputs(8, seed=12, hold=2)
    v = make_pid("zero", voltage_limit=4.0)
    raw, _ = pid_reference(commands, states, mode="zero", K_D=KD_PID, K_P=KP_PID, K_I=KI_PID, h=H, q0=Q0)
    got = run_ticks(v, commands, states, q0=Q0)
    assert_close(got, np.clip(raw, -4.0, 4.0), scale=np.max(np.abs(raw)))
    assert np.any(np.abs(raw) > 4.0) and np.all(np.abs(got) <= 4.0)
    np.testing.assert_allclose(v.voltage_limit, [4.0, 4.0, 4.0])
    # one entry is broadcast, as a scenario file's [4.0] is; two of three joints are refused
    np.testing.assert_allclose(make_pid("zero", voltage_limit=[4.0]).voltage_limit, [4.0, 4.0, 4.0])
    with pytest.raises(ValueError, match=r"voltage_limit must be a scalar or have 1 or 3 entries, got shape \(2,\)"):
        make_pi(voltage_limit=[4.0, 4.0])


@pytest.mark.parametrize("delay", [0, 2])
def test_pi_initial_command_position_gives_zero_voltage_at_rest(delay):
    v = make_pi(command_delay_steps=delay)
    K = 20
    rest = np.tile(np.concatenate([Q0, np.zeros(3)]), (K, 1))
    zero_cmd = np.zeros((K, 3))
    np.testing.assert_array_equal(run_simulator(v, zero_cmd, rest, q0=Q0), np.zeros((K, 3)))
    # without it the vendor's integral starts at 0 and pulls the arm to q = 0
    got = run_ticks(make_pi(command_delay_steps=delay), zero_cmd[:5], rest[:5])
    assert_close(got, np.tile(-KI_PI * Q0, (5, 1)))


def test_initial_command_position_through_a_root_context():
    """set_initial_command_position accepts the root context of a diagram
    that contains the vendor."""
    for vendor in (make_pi(), PythonPIVelocityVendor(K_P=KP_PI, K_I=KI_PI, period=H)):
        b = DiagramBuilder()
        b.AddSystem(vendor)
        cmd = b.AddSystem(ConstantVectorSource(np.zeros(3)))
        meas = b.AddSystem(ConstantVectorSource(np.concatenate([Q0, np.zeros(3)])))
        b.Connect(cmd.get_output_port(), vendor.GetInputPort("command"))
        b.Connect(meas.get_output_port(), vendor.GetInputPort("measured_state"))
        b.ExportOutput(vendor.GetOutputPort("voltage"), "u")
        d = b.Build()
        sim = Simulator(d)
        vendor.set_initial_command_position(sim.get_mutable_context(), Q0)
        sim.AdvanceTo(10.5 * H)
        np.testing.assert_array_equal(d.GetOutputPort("u").Eval(sim.get_context()), np.zeros(3))


# ---------------------------------------------------------------------------
# PID position vendor, eq. (42)
# ---------------------------------------------------------------------------
PID_CASES = [
    ("difference", None, 0),
    ("difference", None, 2),
    ("zero", None, 0),
    ("zero", None, 1),
    ("interpolate", 4 * H, 0),
    ("interpolate", 4 * H, 3),
    ("interpolate", 1 * H, 0),
]


@pytest.mark.parametrize("mode,Tc,delay", PID_CASES)
@pytest.mark.parametrize("hold", [1, 4])
def test_pid_matches_hand_loop(mode, Tc, delay, hold):
    K = 16
    commands, states = random_inputs(K, seed=100 + 10 * PID_CASES.index((mode, Tc, delay)) + hold, hold=hold)
    commands = commands * 0.1 + Q0  # positions near q0
    expected, refs = pid_reference(
        commands, states, mode=mode, K_D=KD_PID, K_P=KP_PID, K_I=KI_PID, h=H, q0=Q0, Tc=Tc, delay=delay
    )
    kw = dict(command_delay_steps=delay)
    if Tc is not None:
        kw["command_period"] = Tc
    assert_close(run_ticks(make_pid(mode, **kw), commands, states, q0=Q0), expected)
    assert_close(run_simulator(make_pid(mode, **kw), commands, states, q0=Q0), expected)


@pytest.mark.parametrize("mode", ["difference", "zero", "interpolate"])
def test_pid_integral_state(mode):
    commands, states = random_inputs(8, seed=21, hold=2)
    kw = {"command_period": 2 * H} if mode == "interpolate" else {}
    v = make_pid(mode, **kw)
    _, refs = pid_reference(
        commands, states, mode=mode, K_D=KD_PID, K_P=KP_PID, K_I=KI_PID, h=H, q0=Q0, Tc=kw.get("command_period")
    )
    ctx = v.CreateDefaultContext()
    v.set_initial_command_position(ctx, Q0)
    S = np.zeros(3)
    for k, (c, x) in enumerate(zip(commands, states)):
        v.GetInputPort("command").FixValue(ctx, c)
        v.GetInputPort("measured_state").FixValue(ctx, x)
        step(v, ctx)
        S = S + H * (x[:3] - refs[k])
        assert_close(v.get_integral(ctx), S)


def test_pid_interpolation_ramps_over_one_command_period():
    """A command step a -> b at tick m: r goes linearly from a (tick m) to b
    (tick m + N), then stays; r' = (b - a)/T_c during those N ticks."""
    Tc = 0.02  # 40 vendor ticks (0.02 / 0.0005 is not exactly 40 in binary)
    N = 40
    m = 5
    a, b = Q0, Q0 + np.array([0.4, -0.2, 0.1])
    v = make_pid("interpolate", command_period=Tc)
    assert v.command_period == Tc
    ctx = v.CreateDefaultContext()
    v.set_initial_command_position(ctx, a)
    x = np.concatenate([a, np.zeros(3)])
    v.GetInputPort("measured_state").FixValue(ctx, x)
    cmd = v.GetInputPort("command")
    for k in range(m + N + 10):
        cmd.FixValue(ctx, a if k < m else b)
        r_k = v.get_reference_position(ctx)  # the r used at tick k
        lam = min(max(k - m, 0), N) / N
        assert_close(r_k, a + lam * (b - a))
        S_k = v.get_integral(ctx)
        step(v, ctx)
        r_dot = (b - a) / Tc if m <= k < m + N else np.zeros(3)
        expected_u = -KD_PID * (0 - r_dot) - KP_PID * (a - r_k) - KI_PID * S_k
        assert_close(voltage(v, ctx), expected_u, scale=np.max(np.abs(KD_PID * (b - a) / Tc)))
    assert_close(v.get_reference_position(ctx), b)


def test_pid_difference_velocity_is_a_backward_difference():
    v = make_pid("difference")
    ctx = v.CreateDefaultContext()
    v.set_initial_command_position(ctx, Q0)
    x = np.concatenate([Q0, np.zeros(3)])
    v.GetInputPort("measured_state").FixValue(ctx, x)
    c1 = Q0 + np.array([1e-3, -2e-3, 3e-3])
    v.GetInputPort("command").FixValue(ctx, c1)
    step(v, ctx)  # tick 0: r' = (c1 - q0)/h, r = c1, S = 0
    assert_close(voltage(v, ctx), KD_PID * (c1 - Q0) / H + KP_PID * (c1 - Q0), scale=100)
    step(v, ctx)  # tick 1: r' = 0, S = h (q0 - c1)
    assert_close(voltage(v, ctx), KP_PID * (c1 - Q0) - KI_PID * H * (Q0 - c1), scale=100)
    np.testing.assert_array_equal(v.get_reference_position(ctx), c1)


@pytest.mark.parametrize("mode,Tc,delay", PID_CASES)
def test_pid_initial_command_position_gives_zero_voltage_at_rest(mode, Tc, delay):
    kw = dict(command_delay_steps=delay)
    if Tc is not None:
        kw["command_period"] = Tc
    v = make_pid(mode, **kw)
    K = 15
    rest = np.tile(np.concatenate([Q0, np.zeros(3)]), (K, 1))
    cmd = np.tile(Q0, (K, 1))
    sim = Simulator(v)
    ctx = sim.get_mutable_context()
    v.set_initial_command_position(ctx, Q0)
    v.GetInputPort("command").FixValue(ctx, Q0)
    v.GetInputPort("measured_state").FixValue(ctx, rest[0])
    sim.AdvanceTo((K + 0.5) * H)
    np.testing.assert_array_equal(voltage(v, ctx), np.zeros(3))
    np.testing.assert_array_equal(v.get_integral(ctx), np.zeros(3))
    # and tick by tick
    np.testing.assert_array_equal(run_ticks(make_pid(mode, **kw), cmd, rest, q0=Q0), np.zeros((K, 3)))
    # without it, the previous-command / reference states start at 0
    if mode != "zero" or delay > 0:
        u = run_ticks(make_pid(mode, **kw), cmd[:1], rest[:1])
        assert np.max(np.abs(u)) > 1.0


# ---------------------------------------------------------------------------
# Argument validation
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "bad,name",
    [
        (dict(K_P=30.0), "K_P"),  # scalar
        (dict(K_P=[30.0, -1.0, 30.0]), "K_P"),
        (dict(K_I=[15.0, 0.0, 15.0]), "K_I"),
        (dict(K_I=[15.0, np.nan, 15.0]), "K_I"),
        (dict(K_P=[30.0, np.inf, 30.0]), "K_P"),
        (dict(K_I=[15.0, 15.0]), "K_I"),  # length mismatch
        (dict(K_P=np.ones((3, 1))), "K_P"),  # 2-D
        (dict(K_P=[]), "K_P"),
        (dict(K_P=["a", "b", "c"]), "K_P"),
        (dict(period=0.0), "period"),
        (dict(period=-5e-4), "period"),
        (dict(command_delay_steps=-1), "command_delay_steps"),
        (dict(command_delay_steps=1.5), "command_delay_steps"),
        (dict(voltage_limit=-1.0), "voltage_limit"),
        (dict(voltage_limit=[1.0, 2.0]), "voltage_limit"),
    ],
)
def test_pi_bad_arguments(bad, name):
    kw = dict(K_P=KP_PI, K_I=KI_PI)
    kw.update(bad)
    with pytest.raises(ValueError, match=name):
        PIVelocityVendor(**kw)


@pytest.mark.parametrize(
    "bad,name",
    [
        (dict(K_D=30.0), "K_D"),
        (dict(K_D=[30.0, 30.0, -30.0]), "K_D"),
        (dict(K_P=[15.0, 15.0]), "K_P"),
        (dict(K_I=[10.0, 10.0, 0.0]), "K_I"),
        (dict(period=0.0), "period"),
    ],
)
def test_pid_bad_gains(bad, name):
    kw = dict(K_D=KD_PID, K_P=KP_PID, K_I=KI_PID)
    kw.update(bad)
    with pytest.raises(ValueError, match=name):
        PIDPositionVendor(**kw)


def test_constructor_args_are_keyword_only():
    with pytest.raises(TypeError):
        PIVelocityVendor(KP_PI, KI_PI)
    with pytest.raises(TypeError):
        PIDPositionVendor(KD_PID, KP_PID, KI_PID)
    with pytest.raises(TypeError):
        PythonPIVelocityVendor(KP_PI, KI_PI, H)


def test_pid_bad_mode_lists_valid_modes():
    with pytest.raises(ValueError) as err:
        make_pid("derivative")
    msg = str(err.value)
    assert "derivative" in msg
    for mode in VELOCITY_REFERENCES:
        assert repr(mode) in msg
    assert set(VELOCITY_REFERENCES) == {"difference", "interpolate", "zero"}


def test_pid_interpolate_needs_integer_multiple_command_period():
    with pytest.raises(ValueError, match="command_period is required"):
        make_pid("interpolate")
    for Tc in (7e-4, 0.0201, 2.5 * H, 0.5 * H):
        with pytest.raises(ValueError, match="integer multiple"):
            make_pid("interpolate", command_period=Tc)
    with pytest.raises(ValueError, match="command_period"):
        make_pid("interpolate", command_period=-0.02)
    # multiples that are not exact in binary are accepted
    for Tc, period in ((0.02, 5e-4), (0.008, 5e-4), (0.2, 1e-3), (0.1, 0.1)):
        v = PIDPositionVendor(
            K_D=KD_PID, K_P=KP_PID, K_I=KI_PID, period=period, velocity_reference="interpolate", command_period=Tc
        )
        assert v.command_period == Tc
    # command_period is ignored by the other modes
    make_pid("difference", command_period=7e-4)


def test_bad_initial_position_length():
    with pytest.raises(ValueError, match="q0"):
        make_pi().set_initial_command_position(make_pi().CreateDefaultContext(), [0.0, 0.0])
    v = make_pid("difference")
    with pytest.raises(ValueError, match="q0"):
        v.set_initial_command_position(v.CreateDefaultContext(), np.zeros(4))


def test_gains_are_copied():
    kp = KP_PI.copy()
    v = PIVelocityVendor(K_P=kp, K_I=KI_PI)
    kp[:] = 1.0
    np.testing.assert_array_equal(v.K_P, KP_PI)
    assert v.num_joints == 3 and v.period == H


@pytest.mark.parametrize("make", [p for p in ALL_VENDORS if p.id != "python-pi"])
def test_holding_voltage_is_an_equilibrium(make):
    """With ``holding_voltage`` u0 the vendor starts as if it had held the
    robot at rest at q0 against a load: at rest at q0 with the resting command
    (q0, or zero velocity) the hand-written laws (6)/(42) give u = u0 at every
    tick, so the held voltage stays u0."""
    v = make()
    pid = isinstance(v, PIDPositionVendor)
    u0 = np.array([1.5, -2.0, 0.25])
    ctx = v.CreateDefaultContext()
    v.set_initial_command_position(ctx, Q0, holding_voltage=u0)
    v.GetInputPort("command").FixValue(ctx, Q0 if pid else np.zeros(3))
    v.GetInputPort("measured_state").FixValue(ctx, np.concatenate([Q0, np.zeros(3)]))
    assert_close(v.get_held_voltage(ctx), u0)
    if pid:
        assert_close(-v.K_I * v.get_integral(ctx), u0)            # eq. (42) at rest: u = -K_I S
    else:
        assert_close(v.K_I * (v.get_command_position(ctx) - Q0), u0)   # eq. (6) at rest
    limit = np.inf if v.voltage_limit is None else v.voltage_limit
    for _ in range(6):
        step(v, ctx)
        assert_close(v.get_held_voltage(ctx), u0)
        # the output is the held voltage, saturated by the limit if there is one
        assert_close(v.GetOutputPort("voltage").Eval(ctx), np.clip(u0, -limit, limit))
    with pytest.raises(ValueError, match="holding_voltage"):
        v.set_initial_command_position(ctx, Q0, holding_voltage=[1.0, 2.0])


@pytest.mark.parametrize("make", [
    lambda **kw: PIVelocityVendor(K_P=KP_PI, K_I=KI_PI, period=H, **kw),
    lambda **kw: PIDPositionVendor(K_D=KD_PID, K_P=KP_PID, K_I=KI_PID, period=H, **kw),
    lambda **kw: PIDPositionVendor(K_D=KD_PID, K_P=KP_PID, K_I=KI_PID, period=H, velocity_reference="interpolate",
                                   command_period=10 * H, **kw),
])
@pytest.mark.parametrize("limit", [None, 0.4])
def test_output_gain_gives_the_motor_torque_of_the_voltage(make, limit):
    """With ``output_gain`` M the vendor's ``torque`` is M times the voltage
    the same vendor without it outputs, tick by tick (to the last bit for a
    diagonal M; M folded into the law's output when there is no voltage
    limit, a MatrixGain after the saturation otherwise, where ``voltage``
    is exported too); a wrong shape is refused."""
    rng = np.random.default_rng(3)
    M = np.diag([60.0, 30.0, 10.0])
    plain, geared = make(voltage_limit=limit), make(voltage_limit=limit, output_gain=M)
    assert geared.HasOutputPort("torque") and geared.HasOutputPort("voltage") == (limit is not None)
    contexts = [plain.CreateDefaultContext(), geared.CreateDefaultContext()]
    for _ in range(25):
        c, x = rng.normal(size=N_JOINTS), rng.normal(size=2 * N_JOINTS)
        for system, ctx in zip((plain, geared), contexts):
            system.GetInputPort("command").FixValue(ctx, c)
            system.GetInputPort("measured_state").FixValue(ctx, x)
            step(system, ctx)
        u = voltage(plain, contexts[0])
        np.testing.assert_array_equal(geared.GetOutputPort("torque").Eval(contexts[1]), np.diag(M) * u)
        if limit is not None:
            np.testing.assert_array_equal(voltage(geared, contexts[1]), u)
    with pytest.raises(ValueError, match="output_gain"):
        make(output_gain=np.eye(2))
