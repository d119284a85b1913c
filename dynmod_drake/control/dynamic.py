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
Euler over the outer period (docs/sampled_data.md, section 1).
"""
import math
import warnings

import numba
import numpy as np
from pydrake.systems.framework import BasicVector

from .composite import momentum_split
from ..validation import DivergedError, diagonal, spd_matrix
from .laws import (_matvec, adaptation_rates, applied_index, cf_gain_step, composite_filter_step, index_matrix,
                   largest_eigenvalue, project_ball, robust_signal, running_average_step)
from .references import JointReferencePorts
from .regressors import regressor_kernel
from .schedule import SampledBlock, TickSchedule


TICK_BAD_INPUT, TICK_BAD_STATE = 1, 2

#: the dynamic loop's discrete state, in order (sizes from :func:`state_sizes`)
STATE_PARTS = ("q_r", "q_c", "sigma", "w_hat", "a_d_hat", "w_I_hat", "w_P_hat", "q_c_dot", "tau_hat", "index",
               "theta_bar", "T_prev")


@numba.njit(cache=True)
def state_sizes(n, p):
    """Sizes of STATE_PARTS for n joints and p parameters (the one statement
    of the layout, read by DynamicLoop and by the compiled tick)."""
    return (n, n, n, n, p, n, n, n, n, 2, n + p, 1)


@numba.njit(cache=True)
def state_offsets(n, p):
    """Offsets of w_hat, a_d_hat, w_I_hat, w_P_hat and q_c_dot in the state."""
    sizes = state_sizes(n, p)
    offsets = [0] * len(sizes)
    for i in range(1, len(sizes)):
        offsets[i] = offsets[i - 1] + sizes[i - 1]
    return offsets[3], offsets[4], offsets[5], offsets[6], offsets[7]


@numba.njit(cache=True)
def _all_finite(u):
    for i in range(u.shape[0]):
        if not math.isfinite(u[i]):
            return False
    return True


@numba.njit(cache=True)
def _robust_signal_and_index(x, n, T, Y, tau_extra, v, q_r_dot, q_r_ddot, Lambda, Gamma_d, Lambda_I, Lambda_P,
                             pid, dz_scale, kappa, order):
    """The robust law's signal s_+ = (I + kappa T P)^-1 s (``order`` m > 1: the
    normalized step of order m of ``laws.robust_signal``; with its dead zone
    dz_scale (T/2) |q_r''|) and the index [T lambda_max(P), the applied index
    ``laws.applied_index`` of T lambda_max(P)] from the state x of :func:`_tick` (compiled
    on its own, so that a run with the paper's law never compiles it; it
    repeats the few element-wise lines of s, tau_hat and q_c - q_r that
    :func:`_tick` computes too, which is cheaper than a shared kernel)."""
    p = Y.shape[1]
    iw, ia, iI = 3 * n, 4 * n, 4 * n + p
    Ya = _matvec(Y, x[ia:ia + p])
    s, tau_hat, extra, dz = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for i in range(n):
        s[i] = v[i] - q_r_dot[i]
        tau_hat[i] = Ya[i] + tau_extra[i]
        h = x[n + i] - x[i]                                       # q_c - q_r
        extra[i] = (Lambda_I[i] * x[2 * n + i] ** 2 + Lambda_P[i] * h ** 2) if pid else Lambda_I[i] * h ** 2
        dz[i] = dz_scale * 0.5 * T * abs(q_r_ddot[i])         # a held command over an accelerating reference
    P = index_matrix(Y, tau_hat, x[iw:iw + n], Gamma_d, Lambda, extra)
    lam = T * largest_eigenvalue(P)
    index = np.empty(2)
    index[0], index[1] = lam, applied_index(lam, kappa, order)
    return robust_signal(s, kappa * T, P, dz, order), index


@numba.njit(cache=True)
def _tick(x, n, T, T_law, Y, tau_extra, q, v, q_r_dot, q_r_ddot, K_c, Lambda, Gamma_d, Lambda_I, Lambda_P,
          floor, pid, composite, robust, s_law, index, w_floor, a_radius, e_mod, exact,
          average_tau=0.0, command_average=False, law_weight=1.0):
    """One outer tick from the state x = [q_r, q_c, sigma, w_hat, a_d_hat,
    w_I_hat, w_P_hat, q_c', tau_hat, index, theta_bar, T_prev]: (the next state, status) with
    status 0, or TICK_BAD_INPUT if a measurement or reference (q, q', q_r',
    q_r'', tau_extra) is not finite (the state is then returned as it is), or
    TICK_BAD_STATE if the next state is not finite. The adaptation laws are
    :func:`adaptation_rates` (bound when this function is compiled).

    s = q' - q_r' (eq. (9); xi = q' - q_r*' over a PID vendor),
    tau_hat = Y_d a_d_hat + tau_extra,
    q_c' = q_r' + K_I_hat (q_r - q_c) + diag(w_hat) tau_hat (eqs. (11)/(23)),
    q_r' integrated (eq. (12)); PID: q_c' = q_r*' + K_P_hat (q_r - q_c)
    - K_I_hat sigma + diag(w_hat) tau_hat (eq. (48)), q_r' = q_r*' + K_c (q - q_r)
    (eq. (45)). Then forward Euler over the period T of [q_r, q_c, sigma]
    and over T_law (= T, or T / N with the laws integrated N times per
    period) of [w_hat, a_d_hat, w_I_hat, w_P_hat] with the adaptation laws,
    the projection of w_I_hat (and w_P_hat) onto [floor, inf) (Remark 2), and
    the held command q_c' and compensation tau_hat.

    ``robust``: the laws adapt on ``s_law``, the robust signal of
    :func:`_robust_signal_and_index` (s_+ = (I + kappa T P)^-1 s with a dead
    zone dz_scale (T/2) |q_r''|; the paper's law: s_law = s), then w_hat is
    kept >= w_floor, a_d_hat in the ball |a_d_hat| <= a_radius (0: none) and
    the e-modification -e_mod T |s_+| (w_hat, a_d_hat) is added; ``index``
    (stored) = [T lambda_max(P), T lambda_max(P) / (1 + kappa T lambda_max(P))]
    (order m > 1: ``laws.applied_index``), the index of the Euler laws and that of the step applied (zeros for the
    paper's law).
    ``theta_bar``: the running average of (w_hat, a_d_hat) with time constant
    ``average_tau`` (0: it stays at the initial estimates), which the command
    uses in place of the estimates if ``command_average`` (a diagnostic of
    docs/robust_law.md, section 5); ``T_prev``: the interval that ended at this
    tick; ``law_weight`` multiplies the laws' step (0: the estimates hold).
    ``exact``: the paper's laws integrated exactly over the period with the
    sampled s held (a diagnostic: the T^2 / 2 terms of w_hat and w_I_hat).
    Element-wise work is written as loops: every array expression is a
    kernel of its own for numba to compile (seconds at a fresh checkout)."""
    if not (_all_finite(q) and _all_finite(v) and _all_finite(q_r_dot) and _all_finite(q_r_ddot)
            and _all_finite(tau_extra)):
        return x.copy(), TICK_BAD_INPUT
    p = Y.shape[1]
    iw, ia, iI, iP, k = state_offsets(n, p)       # w_hat, a_d_hat, w_I_hat, w_P_hat, q_c_dot
    a_d_hat = x[ia:ia + p]
    Ya = _matvec(Y, a_d_hat)
    ib = k + 2 * n + 2                              # theta_bar = [w_bar, a_bar], laid out as [w_hat, a_d_hat]
    w_cmd, Ya_cmd = x[iw:iw + n], Ya
    if command_average:          # the command uses the running average of the estimates
        w_cmd, Ya_cmd = x[ib:ib + n], _matvec(Y, x[ib + n:ib + n + p])
    s, tau_hat, h, sigma = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    q_c_dot, q_r_rate = np.empty(n), np.empty(n)
    for i in range(n):
        s[i] = v[i] - q_r_dot[i]
        tau_hat[i] = Ya[i] + tau_extra[i]
        h[i] = x[n + i] - x[i]                                    # q_c - q_r
        sigma[i] = x[2 * n + i]
        if pid:
            q_c_dot[i] = (q_r_dot[i] - x[iP + i] * h[i] - x[iI + i] * sigma[i]
                          + w_cmd[i] * (Ya_cmd[i] + tau_extra[i]))           # eq. (48)
            q_r_rate[i] = q_r_dot[i] + K_c[i] * (q[i] - x[i])                # eq. (45)
        else:
            q_c_dot[i] = q_r_dot[i] - x[iI + i] * h[i] + w_cmd[i] * (Ya_cmd[i] + tau_extra[i])  # (11)/(23)
            q_r_rate[i] = q_r_dot[i]                                          # eq. (12)
    # Two calls of the laws: numba types sigma / Lambda_P as arrays or as None per call site.
    if pid:
        w_dot, a_dot, wI_dot, wP_dot = adaptation_rates(Y, tau_hat, s_law, h, Lambda, Gamma_d,
                                                        Lambda_I, sigma, Lambda_P, composite)
    else:
        w_dot, a_dot, wI_dot, wP_dot = adaptation_rates(Y, tau_hat, s_law, h, Lambda, Gamma_d,
                                                        Lambda_I, None, None, composite)
    if exact:    # the T^2 / 2 terms of the exact solution with s, Y held over the period
        Ya_dot = _matvec(Y, a_dot)
        for i in range(n):
            w_dot[i] -= 0.5 * T_law * Lambda[i] * s[i] * Ya_dot[i]
            if pid:
                wI_dot[i] += 0.5 * T_law * Lambda_I[i] * s[i] * h[i]
                wP_dot[i] += 0.5 * T_law * Lambda_P[i] * s[i] * (q_c_dot[i] - q_r_rate[i])
            else:
                wI_dot[i] += 0.5 * T_law * Lambda_I[i] * s[i] * (q_c_dot[i] - q_r_rate[i])
    leak = 0.0
    if robust and e_mod > 0.0:
        for i in range(n):
            leak += s_law[i] ** 2
        leak = e_mod * T * math.sqrt(leak)     # sized with the period: -> 0 as T -> 0
    T_law = T_law * law_weight
    new = np.empty_like(x)
    for i in range(n):
        new[i] = x[i] + T * q_r_rate[i]
        new[n + i] = x[n + i] + T * q_c_dot[i]
        new[2 * n + i] = x[2 * n + i] + T * h[i]
        new[iw + i] = max(x[iw + i] + T_law * (w_dot[i] - leak * x[iw + i]), w_floor)
        new[iI + i] = max(x[iI + i] + T_law * wI_dot[i], floor)
        w_P = x[iP + i] + T_law * wP_dot[i]
        new[iP + i] = max(w_P, floor) if pid else w_P
    a_new = np.empty(p)
    for i in range(p):
        a_new[i] = x[ia + i] + T_law * (a_dot[i] - leak * x[ia + i])
    if robust:
        a_new = project_ball(a_new, a_radius)
    for i in range(p):
        new[ia + i] = a_new[i]
    for i in range(n):
        new[k + i] = q_c_dot[i]
        new[k + n + i] = tau_hat[i]
    new[k + 2 * n], new[k + 2 * n + 1] = index[0], index[1]
    # (w_hat, a_d_hat) are contiguous in the state (ia = iw + n)
    bar_new = running_average_step(x[ib:ib + n + p], x[iw:iw + n + p], T, average_tau)
    for i in range(n + p):
        new[ib + i] = bar_new[i]
    new[ib + n + p] = T
    return new, (0 if _all_finite(new) else TICK_BAD_STATE)


@numba.njit(cache=True)
def _update(kernel, Y, x, qv, q_r_dot, q_r_ddot, tau_extra, T, T_law, K_c, Lambda, Gamma_d, Lambda_I, Lambda_P,
            floor, pid, composite, robust_step, w_floor, a_radius, e_mod, exact, average_tau, command_average,
            law_weight):
    """The numerics of a tick in one compiled call (each call from Python
    costs a few microseconds of argument dispatch, two to three times that
    with the cold caches of a tick inside a simulation): Y_d(q, q', q_r',
    q_r'') at the measured state qv = [q; q'] (``kernel``: the arguments
    ``DynamicRegressor.kernel_arguments()`` of ``regressors.regressor_kernel``;
    None: ``Y`` evaluated by the caller), the signal the laws adapt on
    (s = q' - q_r', the paper's law, ``robust_step`` None; or the robust
    signal and index of :func:`_robust_signal_and_index` with ``robust_step``
    = (dead-zone scale, kappa, step order)) and :func:`_tick`. (None is a
    type of its own for numba: a run with the paper's law compiles none of
    the robust signal's kernels.)"""
    n = q_r_dot.shape[0]
    q, v = qv[:n], qv[n:]
    if kernel is not None:
        Y = regressor_kernel(kernel[0], kernel[1], kernel[2], kernel[3], kernel[4], kernel[5], kernel[6],
                             q, v, q_r_dot, q_r_ddot)
    if robust_step is None:
        s_law, index, robust = np.empty(n), np.zeros(2), False
        for i in range(n):
            s_law[i] = v[i] - q_r_dot[i]
    else:
        s_law, index = _robust_signal_and_index(x, n, T, Y, tau_extra, v, q_r_dot, q_r_ddot, Lambda, Gamma_d,
                                                Lambda_I, Lambda_P, pid, robust_step[0], robust_step[1],
                                                robust_step[2])
        robust = True
    return _tick(x, n, T, T_law, Y, tau_extra, q, v, q_r_dot, q_r_ddot, K_c, Lambda, Gamma_d, Lambda_I, Lambda_P,
                 floor, pid, composite, robust, s_law, index, w_floor, a_radius, e_mod, exact, average_tau,
                 command_average, law_weight)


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
    ``controller_state`` is the whole state vector (evaluated in C++, the
    cheapest port to record); :meth:`unpack` / :meth:`log_parts` split it.

    Parameters (keyword-only)
    -------------------------
    regressor : DynamicRegressor (Y_d; its ``a_true`` is never read here).
    period : outer period T (s).
    Lambda, Lambda_I (and Lambda_P) : diagonal gains (scalar or n-vector).
    Gamma_d : scalar, vector (diagonal) or SPD matrix over the regressor's parameters.
    q_r(0) = q_c(0) = the measured q at initialization (the controller starts
        wherever the robot is; the outer q_c and the vendor's integral of q_c'
        start equal).
    w0, w_I0, w_P0, a_d0 : initial estimates (default 0, 1, 1, 0).
    w_I_floor : projection floor of w_I_hat and w_P_hat (Remark 2).
    vendor : "pi_velocity" or "pid_position"; K_c : eq. (45) gain (PID only).
    schedule : a TickSchedule (default: exactly periodic at ``period``); with
        jitter each Euler step spans the actual interval to the next tick.
    alpha_bar : the gain of eq. (60): q_r', q_r'' from the joint-space reference
        inside the block (default None: from the input ports).
    """

    def __init__(self, *, regressor, period, Lambda, Gamma_d, Lambda_I,
                 w0=0.0, w_I0=1.0, a_d0=None, w_I_floor=1e-3, vendor="pi_velocity",
                 K_c=None, Lambda_P=None, w_P0=1.0, composite=None, schedule=None,
                 law="paper", dead_zone=0.0, w_floor=0.0, a_d_radius=0.0, e_mod=1.5,
                 integration="euler", law_substeps=1, kappa=1.0, step_order=1, average_tau=0.0,
                 command_average=False, skip_late=False, alpha_bar=None):
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"period must be positive, got {period!r}")
        if int(law_substeps) != law_substeps or law_substeps < 1:
            raise ValueError(f"law_substeps must be a positive integer, got {law_substeps!r}")
        if law_substeps > 1 and schedule is not None and not schedule.periodic:
            raise ValueError("law_substeps > 1 needs an exactly periodic outer loop (no jitter)")
        super().__init__(schedule or TickSchedule(period=period), substeps=int(law_substeps))
        if abs(self.period - period) > 1e-12 * period:
            raise ValueError(f"period {period!r} differs from the schedule's {self.period!r}")
        if law not in ("paper", "robust"):
            raise ValueError(f"law must be 'paper' or 'robust', got {law!r}")
        if integration not in ("euler", "exact"):
            raise ValueError(f"integration must be 'euler' or 'exact', got {integration!r}")
        if not (np.isfinite(kappa) and kappa >= 1.0):
            raise ValueError(f"kappa must be a finite number >= 1, got {kappa!r}")
        for name, value in (("dead_zone", dead_zone), ("a_d_radius", a_d_radius), ("e_mod", e_mod),
                            ("average_tau", average_tau)):
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if not (np.isfinite(w_floor) or w_floor == -np.inf):
            raise ValueError(f"w_floor must be a number or -inf, got {w_floor!r}")
        self.law = law
        self._robust = law == "robust"
        if int(step_order) != step_order or step_order < 1:
            raise ValueError(f"step_order must be an integer >= 1, got {step_order!r}")
        self._law_args = (float(w_floor) if self._robust else -np.inf, float(a_d_radius), float(e_mod),
                          integration == "exact", float(average_tau), bool(command_average) and self._robust)
        self._skip_late = bool(skip_late) and self._robust
        self._robust_step = (float(dead_zone), float(kappa), int(step_order)) if self._robust else None
        self._substeps = int(law_substeps)
        n, p = regressor.n, regressor.num_params
        if vendor not in ("pi_velocity", "pid_position"):
            raise ValueError(f"vendor must be 'pi_velocity' or 'pid_position', got {vendor!r}")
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
            bound = k_c_bound(w_P0, w_I0)
            if np.any(self._K_c < bound):
                warnings.warn(f"K_c = {self._K_c.tolist()} violates condition (58) with the "
                              f"estimated ratios w_P_hat(0), w_I_hat(0): needs K_c >= "
                              f"{np.round(bound, 4).tolist()}", RuntimeWarning, stacklevel=2)
        # Discrete state (STATE_PARTS): [q_r, q_c, sigma = int (q_c - q_r), w_hat, a_d_hat, w_I_hat,
        #                  w_P_hat, q_c_dot (last command velocity), tau_hat, index].
        self._slices = {}
        k = 0
        for name, size in zip(STATE_PARTS, state_sizes(n, p)):
            self._slices[name] = slice(k, k + size)
            k += size
        x0 = np.zeros(k)
        for name, value in (("w_hat", w0), ("a_d_hat", a_d0), ("w_I_hat", w_I0), ("w_P_hat", w_P0),
                            ("theta_bar", np.concatenate([w0, a_d0])), ("T_prev", [period])):
            x0[self._slices[name]] = value
        if self._substeps > 1:
            # the sub-tick counter of law_substeps (the command and q_r, q_c change every N-th)
            self._counter = self.DeclareDiscreteState(1)
        self._xd = self.DeclareDiscreteState(BasicVector(x0))
        self._composite = composite
        if composite is not None:
            if self._pid:
                raise ValueError("composite adaptation is defined for a PI velocity vendor (Sec. IV-B)")
            if self._substeps > 1:
                raise ValueError("law_substeps > 1 is not available with composite adaptation")
            if not (composite.gamma0 > 0 and composite.lambda_f > 0):
                raise ValueError("composite adaptation needs gamma0 > 0 and lambda_f > 0")
            # Second state group: filters Z_p = F[Y_p], Z_r = F[Y_r], u_f*, h_f, and the
            # (CF: time-varying) gains Lambda, Lambda_I, Gamma_d.
            self._cslices, k = {}, 0
            for name, size in (("Z_p", n * p), ("Z_r", n * p), ("u_f", n), ("h_f", n),
                               ("Lambda", n), ("Lambda_I", n), ("Gamma_d", p * p)):
                self._cslices[name] = slice(k, k + size)
                k += size
            if composite.cf:
                self._bars = (diagonal("Lambda_bar", composite.Lambda_bar, n),
                              diagonal("Lambda_I_bar", composite.Lambda_I_bar, n),
                              spd_matrix("Gamma_bar", composite.Gamma_bar, p))
                if (np.any(self._Lambda > self._bars[0]) or np.any(self._Lambda_I > self._bars[1])
                        or np.any(np.linalg.eigvalsh(self._bars[2] - self._Gamma_d) < -1e-12)):
                    raise ValueError("CF composite: the initial gains must not exceed their upper bounds")
            c0 = np.concatenate([np.zeros(2 * n * p + 2 * n), self._Lambda, self._Lambda_I,
                                 self._Gamma_d.ravel()])
            self._xc = self.DeclareDiscreteState(BasicVector(c0))
            for name in ("Lambda", "Lambda_I"):
                sl = self._cslices[name]
                self.DeclareVectorOutputPort(
                    f"{name}_gain", n,
                    lambda context, out, sl=sl: out.SetFromVector(context.get_discrete_state(self._xc).value()[sl]),
                    prerequisites_of_calc={self.xd_ticket()})
            sl = self._cslices["Gamma_d"]
            self.DeclareVectorOutputPort(
                "Gamma_d_gain", p * p,
                lambda context, out, sl=sl: out.SetFromVector(context.get_discrete_state(self._xc).value()[sl]),
                prerequisites_of_calc={self.xd_ticket()})
        # the numerics of a tick in one compiled call where it can (compiled regressor, no
        # composite adaptation, one law step per tick); otherwise Y_d from Python
        kernel = getattr(regressor, "kernel_arguments", lambda: None)()
        self._kernel = kernel if composite is None and self._substeps == 1 else None
        self._constants = (self._K_c, self._Lambda, self._Gamma_d, self._Lambda_I, self._Lambda_P, self._w_I_floor,
                           self._pid, None, self._robust_step, *self._law_args)   # _update's, in order
        self._state = self.DeclareVectorInputPort("state", 2 * n)
        self._reference = self._q_r_dot = self._q_r_ddot = None
        if alpha_bar is None:
            self._q_r_dot = self.DeclareVectorInputPort("q_r_dot", n)
            self._q_r_ddot = self.DeclareVectorInputPort("q_r_ddot", n)
        else:     # the joint-space kinematic loop, eq. (60), inside this block
            self._reference = JointReferencePorts(self, n=n, alpha_bar=alpha_bar, state=self._state)
        self._tau_extra = self.DeclareVectorInputPort("tau_extra", n)
        outputs = {"command": "q_c" if self._pid else "q_c_dot"}
        outputs.update({name: name for name in ("q_c", "q_r", "w_hat", "w_I_hat", "w_P_hat",
                                                "a_d_hat", "tau_hat", "index")})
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

    def _warm_up(self):
        """One update on a scratch context with zero inputs, so that the
        compiled numerics are compiled (or loaded from numba's cache) here
        and not at the first tick of a timed simulation."""
        context = self.CreateDefaultContext()
        ports = ((self._q_r_dot, self.n), (self._q_r_ddot, self.n)) if self._reference is None else \
            ((self._reference.desired, 3 * self.n),)
        for port, size in ((self._state, 2 * self.n),) + ports:
            port.FixValue(context, np.zeros(size))
        self._tick(context, self.AllocateDiscreteVariables(), self.period)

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
        discrete_state.get_mutable_vector(self._xd).SetFromVector(x)

    def _tick(self, context, discrete_state, T):
        n = self.n
        x = np.array(context.get_discrete_state(self._xd).value())   # writable: one compiled layout
        qv = self._state.Eval(context)
        q_r_dot, q_r_ddot = self.references(context)
        tau_extra = self._tau_extra.Eval(context) if self._tau_extra.HasValue(context) else self._zero_n
        law_weight = 1.0
        if self._skip_late and x[self._slices["T_prev"]][0] > self.period * (1.0 + 1e-9):
            law_weight = 0.0      # the measurement ends an interval longer than the vendor's interpolation
        if self._kernel is not None:      # the numerics in one compiled call
            new, status = _update(self._kernel, None, x, qv, q_r_dot, q_r_ddot, tau_extra, T, T,
                                  *self._constants, law_weight)
            command_tick, composite_terms = True, None
        else:
            q, v = qv[:n], qv[n:]
            Lambda, Lambda_I, Gamma_d = self._Lambda, self._Lambda_I, self._Gamma_d
            Y = self._Y(q, v, q_r_dot, q_r_ddot)
            composite_terms = None
            if self._composite is not None:
                with np.errstate(over="ignore", invalid="ignore"):
                    xc = context.get_discrete_state(self._xc).value()
                    cs = {name: xc[sl] for name, sl in self._cslices.items()}
                    Lambda, Lambda_I = cs["Lambda"], cs["Lambda_I"]
                    Gamma_d = cs["Gamma_d"].reshape(self.p, self.p)
                    lam_f, gamma0 = self._composite.lambda_f, self._composite.gamma0
                    Y_p, Y_r = momentum_split(self._Y, q, v)
                    Z_p, Z_r = cs["Z_p"].reshape(n, self.p), cs["Z_r"].reshape(n, self.p)
                    Y_f = lam_f * (Y_p - Z_p) + Z_r                                   # Y_f = F[Y_d(q, q', q', q'')]
                    Yf_a = Y_f @ x[self._slices["a_d_hat"]]
                    e_f = (x[self._slices["w_hat"]] * Yf_a + cs["h_f"] * x[self._slices["w_I_hat"]]
                           - cs["u_f"])                                               # eq. (64)
                    composite_terms = (float(gamma0), Yf_a, Y_f, cs["h_f"], e_f)
            T_outer, T_law, command_tick = T, T, True
            if self._substeps > 1:
                # the laws every T / N with fresh measurements; the command, q_r, q_c every N-th event
                count = int(context.get_discrete_state(self._counter).value()[0])
                discrete_state.get_mutable_vector(self._counter).SetAtIndex(0, (count + 1) % self._substeps)
                command_tick = count == 0
                T_law = T / self._substeps
                T_outer = T if command_tick else 0.0
            new, status = _update(None, Y, x, qv, q_r_dot, q_r_ddot, tau_extra, T_outer, T_law, self._K_c, Lambda,
                                  Gamma_d, Lambda_I, self._Lambda_P, self._w_I_floor, self._pid, composite_terms,
                                  self._robust_step, *self._law_args, law_weight)
        if not command_tick:      # the held command and the compensation it used stay as they were
            for name in ("q_c_dot", "tau_hat", "index", "theta_bar", "T_prev"):
                new[self._slices[name]] = x[self._slices[name]]
        if status == TICK_BAD_INPUT:
            raise DivergedError(context.get_time(), "non-finite measurement or reference")
        if status == TICK_BAD_STATE:
            raise DivergedError(context.get_time(), "non-finite controller state")
        discrete_state.get_mutable_vector(self._xd).SetFromVector(new)
        if composite_terms is not None:
            discrete_state.get_mutable_vector(self._xc).SetFromVector(self._composite_update(
                cs, Y_p=Y_p, Y_r=Y_r, Y_f=Y_f, Yf_a=Yf_a, u=-(v - x[self._slices["q_c_dot"]]),
                h=q - x[self._slices["q_c"]], Lambda=Lambda, Lambda_I=Lambda_I, Gamma_d=Gamma_d, T=T,
                context=context))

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
