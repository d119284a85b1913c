"""The dynamic loop: adaptively scaled dynamic compensation (one block for all
controller variants).

Velocity-command form (inner PI velocity loop, eq. (6)):

    q_c' + K_I_hat q_c = q_r' + K_I_hat q_r + diag(w_hat) [Y_d(q, q', q_r', q_r'') a_d_hat + tau_extra]
                                                                              (eqs. (11)/(23))
    q_r = q_r(0) + int q_r'                                                   (eq. (12))
    w_hat'   = -Lambda diag(Y_d a_d_hat + tau_extra) s                        (eqs. (15)/(25))
    a_d_hat' = -Gamma_d Y_d^T s                                               (eq. (16))
    w_I_hat' =  Lambda_I diag(q_c - q_r) s                                    (eq. (17))

with s = q' - q_r' (eq. (9)), K_I_hat = diag(w_I_hat) (eq. (13)) kept above a
positive floor by projection (Remark 2). ``tau_extra`` is the optional extra
compensation term, e.g. -alpha J_hat^T Delta x of eq. (11); without it the
block is eqs. (23), (25), (16), (17).

The block is sampled: at each outer tick t_j it samples q, q', q_r', q_r''
(and tau_extra), outputs the velocity command q_c'(t_j), held until t_{j+1},
and integrates its own states q_r, q_c, w_hat, a_d_hat, w_I_hat by forward
Euler over the outer period (docs/sampled_data.md, section 1). With a
two-rate schedule (``adaptation_period``, docs/two_rate.md) it also samples
at every adaptation tick in between: the laws step over the adaptation
period on that measurement, while the command, the rates of q_r, q_c and
the compensation it used are held until the next outer tick (q_r, q_c,
sigma follow the held rates, so that at every event they are the values of
that instant); the one-rate loop is the case of equal periods.

The numerics of a tick are compiled (numba): :func:`_step` (and
:func:`_update`, the same with Y_d evaluated inside) take the CONSTANTS
record of the block, the offsets of its state layout STATE_PARTS (a
record too), the per-joint gains and Gamma_d, so that one compiled kernel
serves every configuration of the paper's and the robust law. The
diagnostics of :class:`DiagnosticDynamicLoop` have a kernel of their own,
:func:`_diagnostic_step`, built from the same pieces, whose settings are
one more record (DIAGNOSTIC_CONSTANTS).

The pieces of the tick (:func:`_inputs_finite`, :func:`_signals`,
:func:`_law_signal`, :func:`_rates`, :func:`_advance`, and :func:`_step`
inside :func:`_update`) are inlined into their caller by numba
(``inline="always"``), the laws of ``laws.py`` are not: numba optimizes and
generates the machine code of each compiled function with everything it
calls linked in, so a chain of compiled calls went through the laws once per
level (docs/performance.md, "First run in a fresh checkout").
"""
import math
import warnings

import numba
import numpy as np
from pydrake.systems.framework import BasicVector

from . import kernel_cache
from .composite import momentum_split
from .config import VENDORS, DiagnosticsConfig, LawConfig
from ..validation import (DivergedError, GainConditionWarning, check_diagnostics, check_law, checked_choice,  # noqa: F401
                          check_robust_diagnostics, diagonal, spd_matrix)
from .laws import (_matvec, adaptation_rates, applied_index, cf_gain_step, composite_filter_step, index_matrix,
                   largest_eigenvalue, project_ball, robust_signal, running_average_step)
from .references import JointReferencePorts
from .regressors import regressor_kernel
from .schedule import SampledBlock, TickSchedule


TICK_BAD_INPUT, TICK_BAD_STATE = 1, 2


#: the dynamic loop's discrete state, in order, with the size of each part
#: for n joints and p parameters ("n", "p" or a number): the one statement
#: of the layout, from which :func:`state_layout` makes the offsets the
#: compiled tick reads and the slices the block reads
#: (q_c_dot ... T_outer: what the last outer tick computed, held until the next one: the command
#: velocity, the compensation, the index, the rate of q_r, the command sent (q_c' or the position
#: q_c for the end of the period) and the outer interval that started there)
STATE_PARTS = (("q_r", "n"), ("q_c", "n"), ("sigma", "n"), ("w_hat", "n"), ("a_d_hat", "p"),
               ("w_I_hat", "n"), ("w_P_hat", "n"), ("q_c_dot", "n"), ("tau_hat", "n"), ("index", 2),
               ("q_r_rate", "n"), ("command", "n"), ("T_outer", 1))
#: the state of DiagnosticDynamicLoop's diagnostics (a second group)
DIAGNOSTIC_PARTS = (("theta_bar", "n+p"),)
#: the rows of the per-joint gains matrix ``G`` of the compiled tick (the gains parameter of
#: DynamicLoop: these rows, then Gamma_d)
K_C, LAMBDA, LAMBDA_I, LAMBDA_P = range(4)
GAIN_ROWS = ("K_c", "Lambda", "Lambda_I", "Lambda_P")
#: the fields of ``config.Gains`` a context takes (:meth:`DynamicLoop.set_gains`): OUTER_GAINS, and
#: over a PID position vendor PID_GAINS too; the others are the controller's structure
OUTER_GAINS, PID_GAINS = ("Lambda", "Gamma_d", "Lambda_I"), ("K_c", "Lambda_P")
#: the tick's scalar constants, one numba record: adding an option is a field here and the line
#: of :meth:`DynamicLoop._constants_record` that sets it
CONSTANTS = np.dtype([
    ("pid", np.bool_),          # a PID position vendor (eqs. (45), (48), (51), (52))
    ("w_I_floor", np.float64),  # projection floor of w_I_hat (and w_P_hat), Remark 2
    ("robust", np.bool_),       # the robust law (docs/robust_law.md); the fields below are its settings
    ("dead_zone", np.float64),  # dead zone of s_+, this x (T/2) |q_r''|
    ("kappa", np.float64),      # (I + kappa T P) s_+ = s
    ("step_order", np.int64),   # the normalized step of order m
    ("w_floor", np.float64),    # w_hat kept >= this (-inf with the paper's law)
    ("a_radius", np.float64),   # a_d_hat kept in this ball (0: none)
    ("e_mod", np.float64),      # e-modification -e_mod T |s_+| (w_hat, a_d_hat)
])

#: the constants of DiagnosticDynamicLoop's compiled step (:func:`_diagnostic_step`), one numba
#: record set by :meth:`DiagnosticDynamicLoop._diagnostics_record`
DIAGNOSTIC_CONSTANTS = np.dtype([
    ("exact", np.bool_),                  # law_integration: exact (the T^2 / 2 terms, s held)
    ("command_average", np.bool_),        # the command from theta_bar (robust law)
    ("average_tau", np.float64),          # theta_bar's time constant (0: it holds)
    ("normalize_law_period", np.bool_),   # robust_period: adaptation (the robust step for T_law)
    ("freeze", np.bool_),                 # freeze_estimates: w_hat, a_d_hat, w_I_hat, w_P_hat keep their values
])


def state_layout(n, p, parts=STATE_PARTS):
    """(the layout record, {name: slice}) of ``parts`` for n joints and p
    parameters: a one-entry structured array, one int64 field per part (its
    offset: the compiled tick reads ``L.w_hat``) and ``size``."""
    slices, k = {}, 0
    for name, size in parts:
        size = {"n": n, "p": p, "n+p": n + p}.get(size, size)
        slices[name] = slice(k, k + size)
        k += size
    layout = np.zeros(1, np.dtype([(name, np.int64) for name, _ in parts] + [("size", np.int64)]))
    for name, sl in slices.items():
        layout[0][name] = sl.start
    layout[0]["size"] = k
    return layout, slices


@numba.njit(cache=True)
def _all_finite(u):
    for i in range(u.shape[0]):
        if not math.isfinite(u[i]):
            return False
    return True


@numba.njit(cache=True, inline="always")
def _inputs_finite(q, v, q_r_dot, q_r_ddot, tau_extra):
    return (_all_finite(q) and _all_finite(v) and _all_finite(q_r_dot) and _all_finite(q_r_ddot)
            and _all_finite(tau_extra))


@numba.njit(cache=True, inline="always")
def _signals(c, L, G, x, Ya, w_cmd, Ya_cmd, q, v, q_r_dot, tau_extra, outer):
    """The tick's sampled signals from the state x: s = q' - q_r' (eq. (9);
    xi = q' - q_r*' over a PID vendor), tau_hat = Y_d a_d_hat + tau_extra,
    h = q_c - q_r, sigma, the command q_c' (eqs. (11)/(23); (48)) with the
    scale w_cmd and compensation Ya_cmd (the estimates w_hat, Y_d a_d_hat on
    the paper's path) and the rate of q_r (eq. (12); (45)); between outer
    ticks (not ``outer``) the command and the rate of q_r of the last one."""
    n = q.shape[0]
    s, tau_hat, h, sigma = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    q_c_dot, q_r_rate = np.empty(n), np.empty(n)
    for i in range(n):
        s[i] = v[i] - q_r_dot[i]
        tau_hat[i] = Ya[i] + tau_extra[i]
        h[i] = x[L.q_c + i] - x[L.q_r + i]
        sigma[i] = x[L.sigma + i]
        if not outer:
            q_c_dot[i], q_r_rate[i] = x[L.q_c_dot + i], x[L.q_r_rate + i]
        elif c.pid:
            q_c_dot[i] = (q_r_dot[i] - x[L.w_P_hat + i] * h[i] - x[L.w_I_hat + i] * sigma[i]
                          + w_cmd[i] * (Ya_cmd[i] + tau_extra[i]))              # eq. (48)
            q_r_rate[i] = q_r_dot[i] + G[K_C, i] * (q[i] - x[L.q_r + i])       # eq. (45)
        else:
            q_c_dot[i] = q_r_dot[i] - x[L.w_I_hat + i] * h[i] + w_cmd[i] * (Ya_cmd[i] + tau_extra[i])  # (11)/(23)
            q_r_rate[i] = q_r_dot[i]                                             # eq. (12)
    return s, tau_hat, h, sigma, q_c_dot, q_r_rate


@numba.njit(cache=True, inline="always")
def _law_signal(c, L, G, Gamma_d, Y, x, T, s, tau_hat, h, sigma, q_r_ddot, with_index):
    """The signal the laws adapt on and the index [T lambda_max(P), the
    applied index]: the paper's law s and [T lambda_max(P)] twice (its Euler
    step applies the whole index; zeros unless ``with_index``); the robust
    law s_+ = (I + kappa T P)^-1 s (order m > 1: the normalized step of
    order m of ``laws.robust_signal``) with its dead zone dead_zone (T/2)
    |q_r''| and ``laws.applied_index`` of T lambda_max(P). T: the outer
    interval (the step is normalized for the loop through the command)."""
    n = s.shape[0]
    index = np.zeros(2)
    if not (c.robust or with_index):
        return s.copy(), index
    extra, dz = np.empty(n), np.empty(n)
    for i in range(n):
        extra[i] = (G[LAMBDA_I, i] * sigma[i] ** 2 + G[LAMBDA_P, i] * h[i] ** 2) if c.pid \
            else G[LAMBDA_I, i] * h[i] ** 2
        dz[i] = c.dead_zone * 0.5 * T * abs(q_r_ddot[i])     # a held command over an accelerating reference
    P = index_matrix(Y, tau_hat, x[L.w_hat:L.w_hat + n], Gamma_d, G[LAMBDA], extra)
    lam = T * largest_eigenvalue(P)
    if not c.robust:
        index[0], index[1] = lam, lam
        return s.copy(), index
    index[0], index[1] = lam, applied_index(lam, c.kappa, c.step_order)
    return robust_signal(s, c.kappa * T, P, dz, c.step_order), index


@numba.njit(cache=True, inline="always")
def _rates(c, G, Gamma_d, Y, tau_hat, s_law, h, sigma, composite):
    """The adaptation laws' right-hand sides (``laws.adaptation_rates``)."""
    # Two calls: numba types sigma / Lambda_P as arrays or as None per call site.
    if c.pid:
        return adaptation_rates(Y, tau_hat, s_law, h, G[LAMBDA], Gamma_d, G[LAMBDA_I], sigma, G[LAMBDA_P],
                                composite)
    return adaptation_rates(Y, tau_hat, s_law, h, G[LAMBDA], Gamma_d, G[LAMBDA_I], None, None, composite)


@numba.njit(cache=True, inline="always")
def _advance(c, L, x, T, T_law, outer, rates, s_law, q_c_dot, q_r_rate, h, tau_hat, index, law_weight=1.0):
    """The next state: forward Euler over T_law (the interval to the next
    event: the outer interval T at one rate) of [q_r, q_c, sigma] with the
    rates q_r_rate, q_c_dot (held between outer ticks) and h, and of the
    estimates with the laws' ``rates``, the projections (w_I_hat, w_P_hat
    >= w_I_floor, Remark 2; robust: w_hat >= w_floor, a_d_hat in the ball,
    the e-modification -e_mod T |s_+|, sized with the outer interval T);
    at an outer tick (``outer``) the held parts of this tick (STATE_PARTS),
    between outer ticks those of the last one; and the status.
    ``law_weight`` multiplies the estimates' step (a diagnostic)."""
    w_dot, a_dot, wI_dot, wP_dot = rates
    n, p = q_c_dot.shape[0], a_dot.shape[0]
    leak = 0.0
    if c.robust and c.e_mod > 0.0:
        for i in range(n):
            leak += s_law[i] ** 2
        leak = c.e_mod * T * math.sqrt(leak)     # sized with the period: -> 0 as T -> 0
    new = np.empty_like(x)
    T_est = T_law * law_weight
    for i in range(n):
        new[L.q_r + i] = x[L.q_r + i] + T_law * q_r_rate[i]
        new[L.q_c + i] = x[L.q_c + i] + T_law * q_c_dot[i]
        new[L.sigma + i] = x[L.sigma + i] + T_law * h[i]
        new[L.w_hat + i] = max(x[L.w_hat + i] + T_est * (w_dot[i] - leak * x[L.w_hat + i]), c.w_floor)
        new[L.w_I_hat + i] = max(x[L.w_I_hat + i] + T_est * wI_dot[i], c.w_I_floor)
        w_P = x[L.w_P_hat + i] + T_est * wP_dot[i]
        new[L.w_P_hat + i] = max(w_P, c.w_I_floor) if c.pid else w_P
    a_new = np.empty(p)
    for i in range(p):
        a_new[i] = x[L.a_d_hat + i] + T_est * (a_dot[i] - leak * x[L.a_d_hat + i])
    if c.robust:
        a_new = project_ball(a_new, c.a_radius)
    for i in range(p):
        new[L.a_d_hat + i] = a_new[i]
    if not outer:      # the command, its compensation, index, rate of q_r and interval stay
        for i in range(n):
            new[L.q_c_dot + i], new[L.tau_hat + i] = x[L.q_c_dot + i], x[L.tau_hat + i]
            new[L.q_r_rate + i], new[L.command + i] = x[L.q_r_rate + i], x[L.command + i]
        new[L.index], new[L.index + 1], new[L.T_outer] = x[L.index], x[L.index + 1], x[L.T_outer]
        return new, (0 if _all_finite(new) else TICK_BAD_STATE)
    for i in range(n):
        new[L.q_c_dot + i] = q_c_dot[i]
        new[L.tau_hat + i] = tau_hat[i]
        new[L.q_r_rate + i] = q_r_rate[i]
        # the command sent: q_c' (PI), or the position q_c for the end of the period (PID, servoj)
        new[L.command + i] = x[L.q_c + i] + T * q_c_dot[i] if c.pid else q_c_dot[i]
    new[L.index], new[L.index + 1], new[L.T_outer] = index[0], index[1], T
    return new, (0 if _all_finite(new) else TICK_BAD_STATE)


@numba.njit(cache=True, inline="always")
def _step(constants, layout, G, Gamma_d, Y, x, q, v, q_r_dot, q_r_ddot, tau_extra, T, T_law, outer, composite):
    """One outer tick from the state x (layout STATE_PARTS, offsets
    ``layout``): (the next state, status) with status 0, or TICK_BAD_INPUT
    if a measurement or reference (q, q', q_r', q_r'', tau_extra) is not
    finite (the state is then returned as it is), or TICK_BAD_STATE if the
    next state is not finite.

    ``constants``: the CONSTANTS record; ``G``: the per-joint gains, rows
    K_C, LAMBDA, LAMBDA_I, LAMBDA_P; ``Gamma_d``: p x p; ``composite``: None
    or the prediction-error terms of ``laws.adaptation_rates``. T: the
    outer interval that starts at this tick (``outer``); between outer
    ticks (two rates) the one of the last outer tick, from the state;
    T_law: the interval to the next event (= T at one rate, the adaptation
    period with two).

    s = q' - q_r' (eq. (9); xi = q' - q_r*' over a PID vendor),
    tau_hat = Y_d a_d_hat + tau_extra,
    q_c' = q_r' + K_I_hat (q_r - q_c) + diag(w_hat) tau_hat (eqs. (11)/(23)),
    q_r' integrated (eq. (12)); PID: q_c' = q_r*' + K_P_hat (q_r - q_c)
    - K_I_hat sigma + diag(w_hat) tau_hat (eq. (48)), q_r' = q_r*' + K_c (q - q_r)
    (eq. (45)); between outer ticks the command and the rate of q_r are
    those of the last one. Then :func:`_advance` with the laws evaluated on
    the signal of :func:`_law_signal` (robust law: s_+; the index stored at
    the outer ticks).
    Element-wise work is written as loops: every array expression is a
    kernel of its own for numba to compile (seconds at a fresh checkout)."""
    if not _inputs_finite(q, v, q_r_dot, q_r_ddot, tau_extra):
        return x.copy(), TICK_BAD_INPUT
    c, L = constants[0], layout[0]
    p = Y.shape[1]
    if not outer:
        T = x[L.T_outer]
    Ya = _matvec(Y, x[L.a_d_hat:L.a_d_hat + p])
    s, tau_hat, h, sigma, q_c_dot, q_r_rate = _signals(c, L, G, x, Ya, x[L.w_hat:L.w_hat + q.shape[0]], Ya,
                                                      q, v, q_r_dot, tau_extra, outer)
    s_law, index = _law_signal(c, L, G, Gamma_d, Y, x, T, s, tau_hat, h, sigma, q_r_ddot, outer)
    rates = _rates(c, G, Gamma_d, Y, tau_hat, s_law, h, sigma, composite)
    return _advance(c, L, x, T, T_law, outer, rates, s_law, q_c_dot, q_r_rate, h, tau_hat, index)


@numba.njit(cache=True)
def _update(constants, layout, G, Gamma_d, kernel, x, qv, q_r_dot, q_r_ddot, tau_extra, T, T_law, outer):
    """The numerics of a tick in one compiled call (each call from Python
    costs a few microseconds of argument dispatch, two to three times that
    with the cold caches of a tick inside a simulation): Y_d(q, q', q_r',
    q_r'') at the measured state qv = [q; q'] (``kernel``: the arguments
    ``DynamicRegressor.kernel_arguments()`` of ``regressors.regressor_kernel``)
    and :func:`_step`."""
    n = q_r_dot.shape[0]
    q, v = qv[:n], qv[n:]
    Y = regressor_kernel(kernel[0], kernel[1], kernel[2], kernel[3], kernel[4], kernel[5], kernel[6],
                         q, v, q_r_dot, q_r_ddot)
    return _step(constants, layout, G, Gamma_d, Y, x, q, v, q_r_dot, q_r_ddot, tau_extra, T, T_law, outer, None)


@numba.njit(cache=True)
def _diagnostic_step(constants, diagnostics, layout, G, Gamma_d, Y, x, bar, q, v, q_r_dot, q_r_ddot, tau_extra,
                     T, T_law, outer, composite, law_weight):
    """:func:`_step` with the diagnostics of :class:`DiagnosticDynamicLoop`
    (``diagnostics``: a DIAGNOSTIC_CONSTANTS record): (the next state, the
    next running average ``bar`` of (w_hat, a_d_hat), status).
    ``command_average``: the command uses ``bar`` in place of the
    estimates; ``exact``: the paper's laws integrated exactly over the
    law's step with the sampled s held (the T^2 / 2 terms of w_hat and
    w_I_hat); ``law_weight`` (this tick's) multiplies the laws' step (0: the
    estimates hold); ``average_tau``: the running average's time constant
    (0: it holds; it steps at the outer ticks); ``normalize_law_period``:
    the robust step normalized for T_law in place of the outer interval."""
    if not _inputs_finite(q, v, q_r_dot, q_r_ddot, tau_extra):
        return x.copy(), bar.copy(), TICK_BAD_INPUT
    c, L, d = constants[0], layout[0], diagnostics[0]
    n, p = q.shape[0], Y.shape[1]
    if not outer:
        T = x[L.T_outer]
    Ya = _matvec(Y, x[L.a_d_hat:L.a_d_hat + p])
    w_cmd, Ya_cmd = x[L.w_hat:L.w_hat + n], Ya
    if d.command_average:
        w_cmd, Ya_cmd = bar[:n], _matvec(Y, bar[n:n + p])
    s, tau_hat, h, sigma, q_c_dot, q_r_rate = _signals(c, L, G, x, Ya, w_cmd, Ya_cmd, q, v, q_r_dot, tau_extra,
                                                      outer)
    s_law, index = _law_signal(c, L, G, Gamma_d, Y, x, T_law if d.normalize_law_period else T, s, tau_hat, h,
                               sigma, q_r_ddot, outer)
    w_dot, a_dot, wI_dot, wP_dot = _rates(c, G, Gamma_d, Y, tau_hat, s_law, h, sigma, composite)
    if d.exact:    # the T^2 / 2 terms of the exact solution with s, Y held over the period
        Ya_dot = _matvec(Y, a_dot)
        for i in range(n):
            w_dot[i] -= 0.5 * T_law * G[LAMBDA, i] * s[i] * Ya_dot[i]
            if c.pid:
                wI_dot[i] += 0.5 * T_law * G[LAMBDA_I, i] * s[i] * h[i]
                wP_dot[i] += 0.5 * T_law * G[LAMBDA_P, i] * s[i] * (q_c_dot[i] - q_r_rate[i])
            else:
                wI_dot[i] += 0.5 * T_law * G[LAMBDA_I, i] * s[i] * (q_c_dot[i] - q_r_rate[i])
    new, status = _advance(c, L, x, T, T_law, outer, (w_dot, a_dot, wI_dot, wP_dot), s_law, q_c_dot,
                           q_r_rate, h, tau_hat, index, law_weight)
    if d.freeze:       # the estimates keep their values (no law, no projection moves them)
        for start, size in ((L.w_hat, n), (L.a_d_hat, p), (L.w_I_hat, n), (L.w_P_hat, n)):
            for i in range(start, start + size):
                new[i] = x[i]
    # (w_hat, a_d_hat) are contiguous in the state
    bar_new = running_average_step(bar, x[L.w_hat:L.w_hat + n + p], T, d.average_tau) if outer else bar.copy()
    if status == 0 and not _all_finite(bar_new):
        status = TICK_BAD_STATE
    return new, bar_new, status


def k_c_bound(w_P, w_I):
    """Right side of condition (58) in terms of the vendor ratios
    K_P = K_D^-1 K_P = diag(w_P) and K_I = K_D^-1 K_I = diag(w_I):
    k_c >= 2 k_I / (k_P + sqrt(k_P^2 + 4 k_I k_D)) = 2 w_I / (w_P + sqrt(w_P^2 + 4 w_I))."""
    w_P, w_I = np.asarray(w_P, float), np.asarray(w_I, float)
    return 2.0 * w_I / (w_P + np.sqrt(w_P ** 2 + 4.0 * w_I))



class DynamicLoop(SampledBlock):
    """Adaptively scaled dynamic compensation, for an inner PI velocity loop
    or an inner PID position loop.

    .. pydrake_system::

        name: DynamicLoop
        input_ports:
        - state
        - q_r_dot (without alpha_bar)
        - q_r_ddot (without alpha_bar)
        - desired (with alpha_bar)
        - tau_extra (optional)
        - jitter_seed (jittered schedules)
        output_ports:
        - command
        - q_c
        - q_r
        - w_hat
        - w_I_hat
        - w_P_hat
        - a_d_hat
        - tau_hat
        - index
        - controller_state
        - q_d (with alpha_bar)
        - error (with alpha_bar)
        - Lambda_gain, Lambda_I_gain, Gamma_d_gain (CF composite)

    ``q_r_dot``, ``q_r_ddot`` are the kinematic loop's reference velocity and
    its derivative (q_r', q_r'' of eqs. (8), (22), (39), (60)). Built with
    ``alpha_bar``, the block computes them itself by the joint-space
    reference eq. (60) (``references.JointReferencePorts``) from ``state``
    and ``desired`` = [q_d; q_d'; q_d''], and outputs q_d and q - q_d.

    PI velocity vendor (``vendor="pi_velocity"``): q_r = q_r(0) + int q_r'
    (eq. (12)), s = q' - q_r', and the velocity command
    q_c' = q_r' + K_I_hat (q_r - q_c) + diag(w_hat) tau_hat (eqs. (11)/(23)),
    tau_hat = Y_d(q, q', q_r', q_r'') a_d_hat + tau_extra. ``command`` is the
    q_c' computed at the last tick, held until the next one.

    PID position vendor (``vendor="pid_position"``, Sec. III-D): the inputs are
    q_r*' and q_r*'' of eqs. (43), (44) (the reference of the PI case); the
    block integrates q_r' = q_r*' + K_c (q - q_r) (eq. (45)), uses
    xi = q' - q_r*', and q_c' = q_r*' + K_P_hat (q_r - q_c)
    - K_I_hat int (q_c - q_r) + diag(w_hat) tau_hat (eq. (48)). ``command`` is
    the position command q_c for the end of the current period (what a UR's
    servoj expects); the vendor interpolates to it.

    ``tau_hat`` is the compensation of the last tick (for the sampled-data
    check T Lambda tau_hat^2 < 2 of docs/sampled_data.md).

    Numeric parameter (in the Context): the gains K_c, Lambda, Lambda_I,
    Lambda_P (per joint, ``GAIN_ROWS``) and Gamma_d (p x p), the
    constructor's by default; :meth:`set_gains` / :meth:`gains` write and
    read a context's, so one block serves several gains. The period, the
    law and its settings, the vendor form and the initial estimates (the
    default state) are the block's structure.
    ``controller_state`` is the whole state vector (evaluated in C++, the
    cheapest port to record); :meth:`unpack` / :meth:`log_parts` split it.

    Parameters (keyword-only)
    -------------------------
    regressor : DynamicRegressor (Y_d; its ``a_true``, the model file's
        parameters, is read only to scale the robust law's ``a_d_bound``).
    period : outer period T (s).
    Lambda, Lambda_I (and Lambda_P) : diagonal gains (scalar or n-vector).
    Gamma_d : scalar, vector (diagonal) or SPD matrix over the regressor's parameters.
    q_r(0) = q_c(0) = the measured q at initialization (the controller starts
        wherever the robot is; the outer q_c and the vendor's integral of q_c'
        start equal).
    w0, w_I0, w_P0, a_d0 : initial estimates (default 0, 1, 1, 0).
    w_I_floor : projection floor of w_I_hat and w_P_hat (Remark 2).
    vendor : "pi_velocity" or "pid_position"; K_c : eq. (45) gain (PID only).
    composite : a ``Composite`` (composite adaptation, Sec. IV-B), or None.
    schedule : a TickSchedule (default: exactly periodic at ``period``); with
        jitter each Euler step spans the actual interval to the next tick;
        two-rate (its ``adaptation_period``): the laws at every adaptation
        tick, the command at the outer ticks (module docstring).
    law : a ``config.LawConfig`` (default: the paper's law).
    alpha_bar : the gain of eq. (60): q_r', q_r'' from the joint-space reference
        inside the block (default None: from the input ports).
    """

    def __init__(self, *, regressor, period, Lambda, Gamma_d, Lambda_I,
                 w0=0.0, w_I0=1.0, a_d0=None, w_I_floor=1e-3, vendor="pi_velocity",
                 K_c=None, Lambda_P=None, w_P0=1.0, composite=None, schedule=None,
                 law=None, alpha_bar=None):
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"period must be positive, got {period!r}")
        super().__init__(schedule or TickSchedule(period=period), two_rate=True)
        if abs(self.period - period) > 1e-12 * period:
            raise ValueError(f"period {period!r} differs from the schedule's {self.period!r}")
        self.law = law = check_law("law", law or LawConfig())      # the scenario's rules (an InputError)
        self._robust = law.is_robust
        n, p = regressor.n, regressor.num_params
        checked_choice("vendor", vendor, VENDORS)
        self.n, self.p, self.vendor = n, p, vendor
        self._Y = regressor
        self._Lambda = diagonal("Lambda", Lambda, n)
        self._Lambda_I = diagonal("Lambda_I", Lambda_I, n)
        self._Gamma_d = spd_matrix("Gamma_d", Gamma_d, p)
        if not (np.isfinite(w_I_floor) and w_I_floor > 0):
            raise ValueError("w_I_floor must be positive (K_I_hat uniformly positive definite, Remark 2)")
        self._w_I_floor = float(w_I_floor)
        w0 = np.broadcast_to(np.asarray(w0, float), (n,))
        w_I0 = np.maximum(np.broadcast_to(np.asarray(w_I0, float), (n,)), self._w_I_floor)
        w_P0 = np.maximum(np.broadcast_to(np.asarray(w_P0, float), (n,)), self._w_I_floor)
        a_d0 = np.zeros(p) if a_d0 is None else np.asarray(a_d0, float)
        if a_d0.shape != (p,):
            raise ValueError(f"a_d0 must have {p} entries, got shape {a_d0.shape}")
        self._pid = vendor == "pid_position"
        self._zero_n = np.zeros(n)
        self._K_c = self._Lambda_P = self._zero_n   # PID only (eqs. (45), (51))
        if self._pid:
            if K_c is None or Lambda_P is None:
                raise ValueError("a pid_position dynamic loop needs K_c and Lambda_P")
            self._K_c = diagonal("K_c", K_c, n)
            self._Lambda_P = diagonal("Lambda_P", Lambda_P, n)
            self._k_c_bound = k_c_bound(w_P0, w_I0)
            self._check_k_c(self._K_c)
        # the compiled tick's arguments: the constants, the state layout, the per-joint gains
        self._constants = self._constants_record(regressor)
        self._layout, self._slices = state_layout(n, p)
        # the gains, a numeric parameter (the rows K_C ... LAMBDA_P of G, then Gamma_d row by row): one
        # block, any gains (the compiled tick reads them from the context: _gain_arrays)
        G = np.stack([self._K_c, self._Lambda, self._Lambda_I, self._Lambda_P])
        self._gains_index = self.DeclareNumericParameter(BasicVector(np.concatenate([G.ravel(),
                                                                                     self._Gamma_d.ravel()])))
        x0 = np.zeros(self._layout[0]["size"])
        for name, value in (("w_hat", w0), ("a_d_hat", a_d0), ("w_I_hat", w_I0), ("w_P_hat", w_P0),
                            ("T_outer", [period])):
            x0[self._slices[name]] = value
        self._xd = self.DeclareDiscreteState(BasicVector(x0))
        self._composite = composite
        if composite is not None:
            self._declare_composite(composite)
        self._declare_diagnostics(w0, a_d0)
        # the numerics of a tick in one compiled call where it can (compiled regressor, no
        # composite adaptation, no diagnostics); otherwise Y_d from Python
        kernel = getattr(regressor, "kernel_arguments", lambda: None)()
        self._kernel = kernel if composite is None and type(self) is DynamicLoop else None
        self._state = self.DeclareVectorInputPort("state", 2 * n)
        self._reference = self._q_r_dot = self._q_r_ddot = None
        if alpha_bar is None:
            self._q_r_dot = self.DeclareVectorInputPort("q_r_dot", n)
            self._q_r_ddot = self.DeclareVectorInputPort("q_r_ddot", n)
        else:     # the joint-space kinematic loop, eq. (60), inside this block
            self._reference = JointReferencePorts(self, n=n, alpha_bar=alpha_bar, state=self._state)
        self._tau_extra = self.DeclareVectorInputPort("tau_extra", n)
        outputs = {name: name for name in ("command", "q_c", "q_r", "w_hat", "w_I_hat", "w_P_hat",
                                           "a_d_hat", "tau_hat", "index")}
        for port, name in outputs.items():
            sl = self._slices[name]
            self.DeclareVectorOutputPort(
                port, sl.stop - sl.start,
                lambda context, out, sl=sl: out.SetFromVector(context.get_discrete_state(self._xd).value()[sl]),
                prerequisites_of_calc={self.xd_ticket()})
        self.DeclareStateOutputPort("controller_state", self._xd)
        if self._reference is not None:
            self._reference.declare_outputs(self, ("q_d", "error"))
        self._warm_up()

    def _constants_record(self, regressor):
        """The CONSTANTS record of this block (one entry)."""
        r = self.law.robust
        c = np.zeros(1, CONSTANTS)
        c["pid"], c["w_I_floor"], c["robust"] = self._pid, self._w_I_floor, self._robust
        if self._robust:
            c["dead_zone"], c["kappa"], c["step_order"] = r.dead_zone, r.kappa, r.step_order
            c["w_floor"], c["e_mod"] = r.w_floor, r.e_mod
            c["a_radius"] = r.a_d_bound * float(np.linalg.norm(regressor.a_true)) if r.a_d_bound else 0.0
        else:
            c["w_floor"] = -np.inf
        return c

    def _check_k_c(self, K_c):
        """Warn if K_c violates condition (58) with the initial estimates."""
        bound = self._k_c_bound
        if np.any(K_c < bound):
            warnings.warn(f"K_c = {K_c.tolist()} violates condition (58) with the "
                          f"estimated ratios w_P_hat(0), w_I_hat(0): needs K_c >= "
                          f"{np.round(bound, 4).tolist()}", GainConditionWarning, stacklevel=3)

    def _gain_arrays(self, context):
        """(G, Gamma_d) of the compiled tick from the gains parameter of ``context``."""
        g = np.array(context.get_numeric_parameter(self._gains_index).value())    # writable: one compiled layout
        k = len(GAIN_ROWS) * self.n
        return g[:k].reshape(len(GAIN_ROWS), self.n), g[k:].reshape(self.p, self.p)

    def gains(self, context):
        """The gains in this block's ``context``: {K_c, Lambda, Lambda_I,
        Lambda_P (per joint; K_c, Lambda_P 0 over a PI vendor), Gamma_d (p x p)}."""
        G, Gamma_d = self._gain_arrays(context)
        return dict(zip(GAIN_ROWS, G), Gamma_d=Gamma_d)

    def set_gains(self, context, **gains):
        """Set some of the gains (``GAIN_ROWS`` and ``Gamma_d``, as the
        constructor takes them: scalar or one per joint; Gamma_d scalar,
        diagonal or SPD p x p) in this block's ``context``; the others keep
        their value there. The gains are a numeric parameter of the Context
        (the constructor's by default), so that one diagram serves a study
        over them with a context per cell. K_c and Lambda_P exist over a PID
        vendor only; composite adaptation's gains are states of their own
        (its initial gains are the constructor's) and are not set here."""
        unknown = sorted(set(gains) - set(GAIN_ROWS) - {"Gamma_d"})
        if unknown:
            raise ValueError(f"unknown dynamic-loop gains {unknown}; valid: {list(GAIN_ROWS) + ['Gamma_d']}")
        if self._composite is not None and gains:
            raise ValueError("composite adaptation's gains are states (set_gains is for the other laws)")
        if not self._pid and ({"K_c", "Lambda_P"} & set(gains)):
            raise ValueError("K_c and Lambda_P are gains of the PID position form (vendor='pid_position')")
        now = self.gains(context)
        for name in GAIN_ROWS:
            if name in gains:
                now[name] = diagonal(name, gains[name], self.n)
        if "Gamma_d" in gains:
            now["Gamma_d"] = spd_matrix("Gamma_d", gains["Gamma_d"], self.p)
        if self._pid:
            self._check_k_c(now["K_c"])
        value = np.concatenate([np.stack([now[name] for name in GAIN_ROWS]).ravel(), now["Gamma_d"].ravel()])
        context.get_mutable_numeric_parameter(self._gains_index).SetFromVector(value)

    def _declare_composite(self, composite):
        """The second state group of composite adaptation: the filters Z_p = F[Y_p],
        Z_r = F[Y_r], u_f*, h_f, and the (CF: time-varying) gains Lambda, Lambda_I, Gamma_d."""
        n, p = self.n, self.p
        if self._pid:
            raise ValueError("composite adaptation is defined for a PI velocity vendor (Sec. IV-B)")
        if not (composite.gamma0 > 0 and composite.lambda_f > 0):
            raise ValueError("composite adaptation needs gamma0 > 0 and lambda_f > 0")
        _, self._cslices = state_layout(n, p, (("Z_p", n * p), ("Z_r", n * p), ("u_f", "n"), ("h_f", "n"),
                                               ("Lambda", "n"), ("Lambda_I", "n"), ("Gamma_d", p * p)))
        if composite.cf:
            self._bars = (diagonal("Lambda_bar", composite.Lambda_bar, n),
                          diagonal("Lambda_I_bar", composite.Lambda_I_bar, n),
                          spd_matrix("Gamma_bar", composite.Gamma_bar, p))
            if (np.any(self._Lambda > self._bars[0]) or np.any(self._Lambda_I > self._bars[1])
                    or np.any(np.linalg.eigvalsh(self._bars[2] - self._Gamma_d) < -1e-12)):
                raise ValueError("CF composite: the initial gains must not exceed their upper bounds")
        c0 = np.concatenate([np.zeros(2 * n * p + 2 * n), self._Lambda, self._Lambda_I, self._Gamma_d.ravel()])
        self._xc = self.DeclareDiscreteState(BasicVector(c0))
        for name, size in (("Lambda", n), ("Lambda_I", n), ("Gamma_d", p * p)):
            sl = self._cslices[name]
            self.DeclareVectorOutputPort(
                f"{name}_gain", size,
                lambda context, out, sl=sl: out.SetFromVector(context.get_discrete_state(self._xc).value()[sl]),
                prerequisites_of_calc={self.xd_ticket()})

    def _declare_diagnostics(self, w0, a_d0):
        """The diagnostics' state (none here; DiagnosticDynamicLoop)."""

    def _warm_up(self):
        """One update on a scratch context with zero inputs, so that the
        compiled numerics are compiled (or loaded from numba's cache) here
        and not at the first tick of a timed simulation."""
        context = self.CreateDefaultContext()
        ports = ((self._q_r_dot, self.n), (self._q_r_ddot, self.n)) if self._reference is None else \
            ((self._reference.desired, 3 * self.n),)
        for port, size in ((self._state, 2 * self.n),) + ports:
            port.FixValue(context, np.zeros(size))
        with kernel_cache.compiling():       # one process at a time compiles (kernel_cache)
            try:
                self._tick(context, self.AllocateDiscreteVariables(), self.period)
                if self._fine:
                    self._fine_tick(context, self.AllocateDiscreteVariables())
            except DivergedError:       # gains that overflow even at zero inputs: the run says so, at its time
                pass

    def unpack(self, x):
        """Split a discrete state vector (or a log of them, columns = time)
        into a dict of named parts."""
        return {name: x[sl] for name, sl in self._slices.items()}

    def log_parts(self, X):
        """The recorded ``controller_state`` (rows = samples) as the logged
        signals q_c, q_r, w_hat, w_I_hat, a_d_hat, tau_hat, index (and w_P_hat
        over a PID position vendor)."""
        names = ("q_c", "q_r", "w_hat", "w_I_hat", "a_d_hat", "tau_hat", "index") \
            + (("w_P_hat",) if self._pid else ())
        return {name: X[:, self._slices[name]] for name in names}

    def references(self, context):
        """(q_r', q_r'') in this block's ``context``: from the input ports, or
        from eq. (60) inside the block (built with ``alpha_bar``)."""
        if self._reference is not None:
            return self._reference.q_r(context)
        return self._q_r_dot.Eval(context), self._q_r_ddot.Eval(context)

    def _initialize(self, context, discrete_state):
        """q_r(0) = q_c(0) = the measured q."""
        x = np.array(context.get_discrete_state(self._xd).value())
        q = self._state.Eval(context)[: self.n]
        x[self._slices["q_r"]] = q
        x[self._slices["q_c"]] = q
        if self._pid:        # the position command before the first tick: where the robot is
            x[self._slices["command"]] = q
        discrete_state.get_mutable_vector(self._xd).SetFromVector(x)

    def _sample(self, context):
        """The tick's inputs: (x (writable), [q; q'], q_r', q_r'', tau_extra)."""
        x = np.array(context.get_discrete_state(self._xd).value())   # writable: one compiled layout
        q_r_dot, q_r_ddot = self.references(context)
        tau_extra = self._tau_extra.Eval(context) if self._tau_extra.HasValue(context) else self._zero_n
        return x, self._state.Eval(context), q_r_dot, q_r_ddot, tau_extra

    def _tick(self, context, discrete_state, T):
        self._event(context, discrete_state, T, True)

    def _fine_tick(self, context, discrete_state):
        """An adaptation tick between outer ticks (two rates): the laws on
        this measurement, the command held."""
        self._event(context, discrete_state, 0.0, False)

    def _law_step(self, T):
        """The laws' step: the outer interval T, or the adaptation period."""
        return self.schedule.adaptation_period if self._fine else T

    def _event(self, context, discrete_state, T, outer):
        x, qv, q_r_dot, q_r_ddot, tau_extra = self._sample(context)
        T_law = self._law_step(T)
        if self._kernel is not None:      # the numerics in one compiled call
            G, Gamma_d = self._gain_arrays(context)
            new, status = _update(self._constants, self._layout, G, Gamma_d, self._kernel, x, qv,
                                  q_r_dot, q_r_ddot, tau_extra, T, T_law, outer)
            self._store(context, discrete_state, new, status)
            return
        n = self.n
        q, v = qv[:n], qv[n:]
        Y, G, Gamma_d, composite = self._model_terms(context, x, q, v, q_r_dot, q_r_ddot)
        new, status = _step(self._constants, self._layout, G, Gamma_d, Y, x, q, v, q_r_dot, q_r_ddot, tau_extra,
                            T, T_law, outer, None if composite is None else composite[0])
        self._store(context, discrete_state, new, status, composite, x, q, v, T_law)

    def _model_terms(self, context, x, q, v, q_r_dot, q_r_ddot):
        """Y_d from Python and the gains of this tick: (Y, G, Gamma_d, None)
        or, with composite adaptation, (Y, G, Gamma_d, (the prediction-error
        terms of ``laws.adaptation_rates``, the composite state's parts,
        Y_p, Y_r, Y_f, Y_f a_d_hat)) with the (CF: time-varying) gains."""
        Y = self._Y(q, v, q_r_dot, q_r_ddot)
        if self._composite is None:
            return (Y,) + self._gain_arrays(context) + (None,)
        n, p = self.n, self.p
        with np.errstate(over="ignore", invalid="ignore"):
            xc = context.get_discrete_state(self._xc).value()
            cs = {name: xc[sl] for name, sl in self._cslices.items()}
            G, _ = self._gain_arrays(context)                    # (a copy) K_c, Lambda_P from the context
            G[LAMBDA], G[LAMBDA_I] = cs["Lambda"], cs["Lambda_I"]
            Gamma_d = cs["Gamma_d"].reshape(p, p)
            lam_f, gamma0 = self._composite.lambda_f, self._composite.gamma0
            Y_p, Y_r = momentum_split(self._Y, q, v)
            Z_p, Z_r = cs["Z_p"].reshape(n, p), cs["Z_r"].reshape(n, p)
            Y_f = lam_f * (Y_p - Z_p) + Z_r                                   # Y_f = F[Y_d(q, q', q', q'')]
            Yf_a = Y_f @ x[self._slices["a_d_hat"]]
            e_f = (x[self._slices["w_hat"]] * Yf_a + cs["h_f"] * x[self._slices["w_I_hat"]]
                   - cs["u_f"])                                               # eq. (64)
        return Y, G, Gamma_d, ((float(gamma0), Yf_a, Y_f, cs["h_f"], e_f), cs, Y_p, Y_r, Y_f, Yf_a)

    def _store(self, context, discrete_state, new, status, composite=None, x=None, q=None, v=None, T=None):
        """Check the tick's status and store the next state (and the composite filters' step)."""
        if status == TICK_BAD_INPUT:
            raise DivergedError(context.get_time(), "non-finite measurement or reference")
        if status == TICK_BAD_STATE:
            raise DivergedError(context.get_time(), "non-finite controller state")
        discrete_state.get_mutable_vector(self._xd).SetFromVector(new)
        if composite is not None:
            _, cs, Y_p, Y_r, Y_f, Yf_a = composite
            discrete_state.get_mutable_vector(self._xc).SetFromVector(self._composite_update(
                cs, Y_p=Y_p, Y_r=Y_r, Y_f=Y_f, Yf_a=Yf_a, u=-(v - x[self._slices["q_c_dot"]]),
                h=q - x[self._slices["q_c"]], Lambda=cs["Lambda"], Lambda_I=cs["Lambda_I"],
                Gamma_d=cs["Gamma_d"].reshape(self.p, self.p), T=T, context=context))

    def _composite_update(self, cs, *, Y_p, Y_r, Y_f, Yf_a, u, h, Lambda, Lambda_I, Gamma_d, T, context):
        """Euler step of the filters (F = lambda_f / (p + lambda_f)) and, for CF,
        of the gain laws after eq. (70). u = -(q' - q_c') is the input of u_f*,
        h = q - q_c that of h_f (q_c' the command applied over the last period)."""
        c = self._composite
        parts = composite_filter_step(T, c.lambda_f, cs["Z_p"], cs["Z_r"], cs["u_f"], cs["h_f"], Y_p, Y_r, u, h)
        if c.cf:
            Lambda, Lambda_I, Gamma_d = cf_gain_step(T, c, self._bars, Lambda, Lambda_I, Gamma_d, Yf_a,
                                                     cs["h_f"], Y_f)
        new = np.concatenate(parts + [Lambda, Lambda_I, Gamma_d.ravel()])
        if not np.all(np.isfinite(new)):
            raise DivergedError(context.get_time(), "non-finite composite-adaptation state")
        return new


class DiagnosticDynamicLoop(DynamicLoop):
    """A DynamicLoop with the diagnostics of a ``config.DiagnosticsConfig``
    (docs/robust_law.md, section 5), which take it away from the paper's on
    purpose; the same ports. Its second discrete state group holds
    DIAGNOSTIC_PARTS: the running average theta_bar of (w_hat, a_d_hat)
    (time constant ``average_tau``, stepped at the outer ticks; 0: it stays
    at the initial estimates).

    * ``command_average`` (robust law): the command uses theta_bar in place of
      the estimates;
    * ``skip_late`` (robust law, one rate): no adaptation on a tick that ends
      an interval longer than the period;
    * ``law_integration: exact``: the paper's laws integrated exactly over the
      law's step with the sampled s held (the T^2 / 2 terms of w_hat, w_I_hat);
    * ``freeze_estimates``: the estimates w_hat, a_d_hat, w_I_hat, w_P_hat
      keep their initial values (no law, no projection moves them): the
      controller with fixed estimates, an oracle;
    * ``robust_period: adaptation`` (robust law, two rates): the robust step
      normalized for the adaptation period instead of the outer interval
      (docs/two_rate.md, section 3).

    Parameters (keyword-only): those of DynamicLoop and ``diagnostics``.
    """

    def __init__(self, *, diagnostics=None, **kwargs):
        d = self.diagnostics = check_diagnostics("diagnostics", diagnostics or DiagnosticsConfig())
        schedule = kwargs.get("schedule")
        if d.skip_late and schedule is not None and schedule.adaptation_ratio:
            raise ValueError("skip_late is a diagnostic of the one-rate loop (no schedule.adaptation_period)")
        check_robust_diagnostics("diagnostics", d, check_law("law", kwargs.get("law") or LawConfig()).type)
        super().__init__(**kwargs)

    def _declare_diagnostics(self, w0, a_d0):
        self._skip_late = bool(self.diagnostics.skip_late) and self._robust
        self._diagnostics = self._diagnostics_record()
        _, self._dslices = state_layout(self.n, self.p, DIAGNOSTIC_PARTS)
        self._xdiag = self.DeclareDiscreteState(BasicVector(np.concatenate([w0, a_d0])))

    def _diagnostics_record(self):
        """The DIAGNOSTIC_CONSTANTS record of this block (one entry)."""
        d, r = self.diagnostics, np.zeros(1, DIAGNOSTIC_CONSTANTS)
        r["exact"] = d.law_integration == "exact"
        r["command_average"] = bool(d.command_average) and self._robust
        r["average_tau"] = float(d.average_tau)
        r["normalize_law_period"] = d.robust_period == "adaptation" and self._robust
        r["freeze"] = bool(d.freeze_estimates)
        return r

    def diagnostics_state(self, context, *, writable=False):
        """{theta_bar} in this block's ``context`` (a view; ``writable``:
        into the context's own state)."""
        x = (context.get_mutable_discrete_state(self._xdiag).get_mutable_value() if writable
             else context.get_discrete_state(self._xdiag).value())
        return {name: x[sl] for name, sl in self._dslices.items()}

    def _event(self, context, discrete_state, T, outer):
        x, qv, q_r_dot, q_r_ddot, tau_extra = self._sample(context)
        bar = self.diagnostics_state(context)["theta_bar"]
        law_weight = 1.0
        if self._skip_late and x[self._slices["T_outer"]][0] > self.period * (1.0 + 1e-9):
            law_weight = 0.0      # the measurement ends an interval longer than the vendor's interpolation
        T_law = self._law_step(T)
        n = self.n
        q, v = qv[:n], qv[n:]
        Y, G, Gamma_d, composite = self._model_terms(context, x, q, v, q_r_dot, q_r_ddot)
        new, bar_new, status = _diagnostic_step(
            self._constants, self._diagnostics, self._layout, G, Gamma_d, Y, x, np.array(bar), q, v, q_r_dot,
            q_r_ddot, tau_extra, T, T_law, outer, None if composite is None else composite[0], law_weight)
        self._store(context, discrete_state, new, status, composite, x, q, v, T_law)
        discrete_state.get_mutable_vector(self._xdiag).SetFromVector(bar_new)


kernel_cache.check(_update)      # numba's cache holds the kernels of these sources (kernel_cache)
