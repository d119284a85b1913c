"""The laws of the outer loop as pure functions, each once: the adaptation
laws of the dynamic loop (numba-compiled: they run in the per-tick kernel),
the sampled-data robust law that shares them, the kinematic loop's filter,
observer and Jacobian adaptation, the composite filters and the CF gains.
The blocks (``dynamic``, ``observers``, ``references``) sample their inputs,
call these and integrate over the tick.

The paper's laws (continuous time; Euler over the outer period T in the
dynamic loop):

    w_hat'   = -Lambda diag(tau_hat) s                     (eqs. (15)/(25)/(49))
    a_d_hat' = -Gamma_d Y_d^T s                            (eqs. (16)/(50))
    w_I_hat' =  Lambda_I diag(q_c - q_r) s                 (eq. (17); PID: Lambda_I diag(sigma) xi, eq. (52))
    w_P_hat' =  Lambda_P diag(q_c - q_r) xi                (eq. (51), PID only)

The robust law (docs/robust_law.md) replaces the measured s (xi) in these
laws by

    s_+ = (I + kappa T P)^-1 s,   P = diag(Lambda tau_hat^2 + Lambda_I h_I^2 [+ Lambda_P h_P^2])
                                      + diag(w_hat) Y_d Gamma_d Y_d^T,

the linearly implicit Euler step of the laws under the one assumption the
controller can make without the vendor's gains: a change of the injected
velocity command shows up one-to-one in the velocity one tick later (the
vendor loop tracks its velocity command). T P is the sampled-data index
matrix of the Euler laws (its largest eigenvalue must stay below 2); the
step actually applied has the index matrix T P (I + T P)^-1, whose
eigenvalues lie in [0, 1) at every tick whatever the gains (kappa = 1, the
default; [0, 1/kappa) otherwise). As T -> 0 the law is the paper's. Options on top: a dead zone of the size of the
residual the sampling itself leaves, (T/2) |q_r''| per joint, w_hat kept
non-negative, a_d_hat kept in a ball, and an e-modification.
"""
import numba
import numpy as np

from . import kernel_cache


@numba.njit(cache=True)
def _matvec(A, x):
    """A x (numba's @ needs SciPy's BLAS, which is not a dependency)."""
    out = np.zeros(A.shape[0])
    for i in range(A.shape[0]):
        for j in range(A.shape[1]):
            out[i] += A[i, j] * x[j]
    return out


@numba.njit(cache=True)
def _matvec_T(A, x):
    """A^T x."""
    out = np.zeros(A.shape[1])
    for i in range(A.shape[0]):
        for j in range(A.shape[1]):
            out[j] += A[i, j] * x[i]
    return out


@numba.njit(cache=True)
def _matmul(X, Y):
    """X Y for the small square matrices of the robust law."""
    n = X.shape[0]
    Z = np.zeros((n, n))
    for i in range(n):
        for k in range(n):
            x = X[i, k]
            for j in range(n):
                Z[i, j] += x * Y[k, j]
    return Z


@numba.njit(cache=True)
def adaptation_rates(Y, tau_hat, s, q_c_minus_q_r, Lambda, Gamma_d, Lambda_I,
                     sigma=None, Lambda_P=None, composite=None):
    """Right-hand sides of the adaptation laws, with tau_hat = Y_d a_d_hat
    (+ tau_extra) the compensation being scaled and s the sliding vector
    (xi over a PID position vendor). Gamma_d is a p x p matrix; the other
    gains are vectors (diagonals).

    PI velocity vendor, eqs. (15)/(25), (16), (17):
        w_hat' = -Lambda diag(tau_hat) s,  a_d_hat' = -Gamma_d Y^T s,
        w_I_hat' = Lambda_I diag(q_c - q_r) s.
    PID position vendor (``sigma`` = int (q_c - q_r) given), eqs. (49)-(52):
        the same w_hat' and a_d_hat', w_P_hat' = Lambda_P diag(q_c - q_r) xi,
        w_I_hat' = Lambda_I diag(sigma) xi.

    Composite adaptation, eqs. (65)-(67) (PI vendor): ``composite`` =
    (gamma0, Y_f a_d_hat, Y_f, h_f, e_f) adds the prediction-error terms
        w_hat': -Lambda gamma0 diag(Y_f a_d_hat) e_f, a_d_hat': -Gamma_d gamma0 Y_f^T e_f,
        w_I_hat': -Lambda_I gamma0 diag(h_f) e_f.

    Returns (w_hat_dot, a_d_hat_dot, w_I_hat_dot, w_P_hat_dot); w_P_hat_dot is
    zero for a PI vendor. Compiled (numba): call it with arrays of floats.
    Element-wise work is written as loops: every array expression is a
    kernel of its own for numba to compile."""
    n = s.shape[0]
    w_hat_dot, w_I_hat_dot, w_P_hat_dot = np.empty(n), np.empty(n), np.zeros(n)
    if composite is not None:
        gamma0, Yf_a, Y_f, h_f, e_f = composite
        Ys, Yfe = _matvec_T(Y, s), _matvec_T(Y_f, e_f)
        for k in range(Ys.shape[0]):
            Ys[k] = Ys[k] + gamma0 * Yfe[k]
        a_d_hat_dot = _matvec(Gamma_d, Ys)
        for k in range(a_d_hat_dot.shape[0]):
            a_d_hat_dot[k] = -a_d_hat_dot[k]                                        # eq. (66)
        for i in range(n):
            w_hat_dot[i] = -Lambda[i] * (tau_hat[i] * s[i] + gamma0 * Yf_a[i] * e_f[i])        # eq. (65)
            w_I_hat_dot[i] = Lambda_I[i] * (q_c_minus_q_r[i] * s[i] - gamma0 * h_f[i] * e_f[i])  # eq. (67)
        return w_hat_dot, a_d_hat_dot, w_I_hat_dot, w_P_hat_dot
    a_d_hat_dot = _matvec(Gamma_d, _matvec_T(Y, s))
    for k in range(a_d_hat_dot.shape[0]):
        a_d_hat_dot[k] = -a_d_hat_dot[k]                  # eq. (16) / (50)
    for i in range(n):
        w_hat_dot[i] = -Lambda[i] * tau_hat[i] * s[i]     # eq. (15) / (25) / (49)
        if sigma is None:
            w_I_hat_dot[i] = Lambda_I[i] * q_c_minus_q_r[i] * s[i]     # eq. (17)
        else:
            w_I_hat_dot[i] = Lambda_I[i] * sigma[i] * s[i]             # eq. (52)
            w_P_hat_dot[i] = Lambda_P[i] * q_c_minus_q_r[i] * s[i]     # eq. (51)
    return w_hat_dot, a_d_hat_dot, w_I_hat_dot, w_P_hat_dot


@numba.njit(cache=True)
def solve_small(A, b):
    """x with A x = b, by Gaussian elimination with partial pivoting (the
    n x n systems of the robust law, n <= 7; numba's linalg needs SciPy)."""
    n = b.shape[0]
    M = A.copy()
    x = b.copy()
    for k in range(n):
        piv = k
        for i in range(k + 1, n):
            if abs(M[i, k]) > abs(M[piv, k]):
                piv = i
        if piv != k:
            for j in range(n):
                M[k, j], M[piv, j] = M[piv, j], M[k, j]
            x[k], x[piv] = x[piv], x[k]
        for i in range(k + 1, n):
            f = M[i, k] / M[k, k]
            for j in range(k, n):
                M[i, j] -= f * M[k, j]
            x[i] -= f * x[k]
    for k in range(n - 1, -1, -1):
        acc = x[k]
        for j in range(k + 1, n):
            acc -= M[k, j] * x[j]
        x[k] = acc / M[k, k]
    return x


@numba.njit(cache=True)
def index_matrix(Y, tau_hat, w_hat, Gamma_d, Lambda, diag_extra):
    """P of the module docstring: diag(Lambda tau_hat^2 + diag_extra)
    + diag(max(w_hat, 0)) Y Gamma_d Y^T, where diag_extra holds the
    integral/proportional terms (Lambda_I h_I^2 + Lambda_P h_P^2). T P is the
    sampled-data index matrix of the Euler-sampled laws."""
    n, p = Y.shape
    P = np.zeros((n, n))
    YG = np.zeros((n, p))
    for i in range(n):
        for k in range(p):
            acc = 0.0
            for m in range(p):
                acc += Y[i, m] * Gamma_d[m, k]
            YG[i, k] = acc
    for i in range(n):
        wi = max(w_hat[i], 0.0)
        for j in range(n):
            acc = 0.0
            for k in range(p):
                acc += YG[i, k] * Y[j, k]
            P[i, j] = wi * acc
        P[i, i] += Lambda[i] * tau_hat[i] ** 2 + diag_extra[i]
    return P


@numba.njit(cache=True)
def largest_eigenvalue(P):
    """Largest eigenvalue of P = D + W G (D, W >= 0 diagonal, G symmetric
    PSD), real and >= 0 since P is similar to D + W^1/2 G W^1/2; by power
    iteration (60 steps: a logged diagnostic, not a control input)."""
    n = P.shape[0]
    x = np.empty(n)
    start = 1.0 / np.sqrt(n)
    for i in range(n):
        x[i] = start
    lam = 0.0
    for _ in range(60):
        y = _matvec(P, x)
        acc = 0.0
        for i in range(n):
            acc += y[i] * y[i]
        norm = np.sqrt(acc)
        if norm == 0.0:
            return 0.0
        lam = norm
        for i in range(n):
            x[i] = y[i] / norm
    return lam


@numba.njit(cache=True)
def robust_signal(s, T, P, dead_zone, order=1):
    """The sliding vector the robust law adapts on: s_+ = (I + T P)^-1 s
    (the linearly implicit step; ``order`` m > 1: the normalized step of
    order m, (I + A + ... + A^m) s_+ = (I + A + ... + A^(m-1)) s with
    A = T P, closer to the Euler step where T lambda < 1 and still below 1
    where it is larger, see :func:`applied_index`), then each entry shrunk
    towards zero by its dead zone (soft threshold; zero entries: no dead zone)."""
    n = s.shape[0]
    A = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            A[i, j] = T * P[i, j]
    # rhs = (I + A + ... + A^(m-1)) s; then the solve with I + A + ... + A^m factored over the
    # roots of unity w_j = exp(2 pi i j / (m + 1)), j = 1..m: the conjugate pairs give
    # A^2 - 2 cos(theta_j) A + I, and w = -1 (m odd) gives A + I (m = 1: the implicit step
    # alone); each factor is conditioned like (T lambda)^2 at most, where the assembled sum
    # is like (T lambda)^m
    s_plus = s.copy()
    term = s.copy()
    for _ in range(order - 1):
        term = _matvec(A, term)
        for i in range(n):
            s_plus[i] += term[i]
    if order >= 2:
        A2 = _matmul(A, A)
        F = np.empty((n, n))
        for j in range(1, order // 2 + 1):
            c = 2.0 * np.cos(2.0 * np.pi * j / (order + 1))
            for i in range(n):
                for k in range(n):
                    F[i, k] = A2[i, k] - c * A[i, k]
                F[i, i] += 1.0
            s_plus = solve_small(F, s_plus)
    if order % 2 == 1:
        for i in range(n):
            A[i, i] += 1.0
        s_plus = solve_small(A, s_plus)
    for i in range(n):
        d = dead_zone[i]
        if d > 0.0:
            mag = abs(s_plus[i]) - d
            s_plus[i] = np.sign(s_plus[i]) * mag if mag > 0.0 else 0.0
    return s_plus


@numba.njit(cache=True)
def applied_index(lam, kappa, order):
    """The index of the step the robust law applies along an eigenvalue
    lam = T lambda of T P, with A = kappa T P: lam (1 + x + ... + x^(m-1)) /
    (1 + x + ... + x^m), x = kappa lam; in [0, 1/kappa) for every lam >= 0
    (m = 1: lam / (1 + kappa lam), the implicit step; m -> inf: min(lam, 1/kappa))."""
    if order == 1:
        return lam / (1.0 + kappa * lam)
    x = kappa * lam
    if x <= 1.0:
        num, den, xk = 0.0, 1.0, 1.0
        for _ in range(order):
            num += xk
            xk *= x
            den += xk
        return lam * num / den
    # the same ratio in powers of y = 1 / x (no overflow; y = 0: the limit 1 / kappa)
    y = 1.0 / x
    num, den, yk = 1.0, 1.0, 1.0
    for k in range(order):
        yk *= y
        den += yk
        if k < order - 1:
            num += yk
    return num / den / kappa


@numba.njit(cache=True)
def running_average_step(bar, theta, T, tau):
    """One step of the running average bar' = (theta - bar) / tau over T
    (linearly implicit: bar moves by the fraction (T/tau) / (1 + T/tau) of
    theta - bar, inside [bar, theta] for every T; tau <= 0: bar unchanged).
    The averaged estimates of the ``command_average`` diagnostic
    (docs/robust_law.md, section 5)."""
    out = bar.copy()
    if tau <= 0.0:
        return out
    f = (T / tau) / (1.0 + T / tau)
    for i in range(out.shape[0]):
        out[i] = bar[i] + f * (theta[i] - bar[i])
    return out


@numba.njit(cache=True)
def project_ball(a, radius):
    """a projected onto the ball |a| <= radius (radius <= 0: unchanged)."""
    if radius <= 0.0:
        return a
    acc = 0.0
    for i in range(a.shape[0]):
        acc += a[i] * a[i]
    norm = np.sqrt(acc)
    if norm <= radius:
        return a
    out = np.empty_like(a)
    scale = radius / norm
    for i in range(a.shape[0]):
        out[i] = a[i] * scale
    return out


# ---------------------------------------------------------------------------
# The kinematic loop (Sec. III): the joint-space reference; right-hand sides,
# integrated by the blocks
# ---------------------------------------------------------------------------
@numba.njit(cache=True)
def joint_reference(qv, desired, alpha_bar):
    """Joint-space reference, eq. (60), from [q; q'] and [q_d; q_d'; q_d'']:
    [q_r'; q_r''; q_d; q - q_d] with q_r' = q_d' - alpha_bar (q - q_d) and
    q_r'' = q_d'' - alpha_bar (q' - q_d') (compiled: it runs at every tick)."""
    n = qv.shape[0] // 2
    out = np.empty(4 * n)
    for i in range(n):
        q, v, q_d, q_d_dot = qv[i], qv[n + i], desired[i], desired[n + i]
        out[i] = q_d_dot - alpha_bar * (q - q_d)
        out[n + i] = desired[2 * n + i] - alpha_bar * (v - q_d_dot)
        out[2 * n + i] = q_d
        out[3 * n + i] = q - q_d
    return out


def filter_rate(y, u, K1):
    """Adaptive filter, eq. (7): y' = -K1 y + K1 u (u = J_hat^T Delta x)."""
    return -K1 * y + K1 * u


def observer_rate(J, q_r_dot, x_o, x, beta):
    """Task-space observer, eq. (21): x_o' = J_hat q_r' - beta J_hat J_hat^T (x_o - x)."""
    return J @ q_r_dot - beta * J @ (J.T @ (x_o - x))


def kinematic_rate(Gamma_k, Y_k, e):
    """Jacobian adaptation, eqs. (14)/(24): a_k_hat' = Gamma_k Y_k^T e with
    e = Delta x (filter) or Delta x - Delta x_o (observer)."""
    return Gamma_k * (Y_k.T @ e)


def normalized_gain(gain, period, J_hat):
    """The robust law's kinematic gain g / (1 + T g lambda_max(J_hat J_hat^T))
    (docs/robust_law.md): T g_eff lambda_max < 1 at every tick, whatever g,
    so that the observer (g = beta), its feedback through eq. (22)/(39)
    (g = gamma) and the filter loop (g = K2) stay inside their sampled-data
    conditions; g_eff -> g as T -> 0."""
    lam = float(np.linalg.eigvalsh(J_hat @ J_hat.T).max())
    return gain / (1.0 + period * np.max(gain) * lam)


# ---------------------------------------------------------------------------
# Composite adaptation (Sec. IV-B): the filters and the CF gains
# ---------------------------------------------------------------------------
def composite_filter_step(T, lam_f, Z_p, Z_r, u_f, h_f, Y_p, Y_r, u, h):
    """One Euler step of the filters F = lambda_f / (p + lambda_f) of Y_p, Y_r,
    u = -(q' - q_c') and h = q - q_c (eqs. (61)-(64))."""
    return [Z_p + T * lam_f * (Y_p.ravel() - Z_p), Z_r + T * lam_f * (Y_r.ravel() - Z_r),
            u_f + T * lam_f * (u - u_f), h_f + T * lam_f * (h - h_f)]


def cf_gain_step(T, c, bars, Lambda, Lambda_I, Gamma_d, Yf_a, h_f, Y_f):
    """One Euler step of the CF composite gains (after eq. (70)), projected
    back onto 0 < gain <= its bound (Euler can leave the set the continuous
    laws keep: diagonal gains clipped, Gamma_d's eigenvalues clipped).
    ``c``: the Composite options (lambda1-3, gamma0); ``bars``: the bounds
    (Lambda_bar, Lambda_I_bar, Gamma_bar)."""
    L_bar, LI_bar, G_bar = bars
    gamma0 = c.gamma0
    Lambda = Lambda + T * (c.lambda1 * (Lambda - Lambda ** 2 / L_bar) - gamma0 * Lambda ** 2 * Yf_a ** 2)
    Lambda_I = Lambda_I + T * (c.lambda3 * (Lambda_I - Lambda_I ** 2 / LI_bar) - gamma0 * Lambda_I ** 2 * h_f ** 2)
    Gamma_d = Gamma_d + T * (c.lambda2 * (Gamma_d - Gamma_d @ np.linalg.solve(G_bar, Gamma_d))
                             - gamma0 * Gamma_d @ Y_f.T @ Y_f @ Gamma_d)
    floor = 1e-9
    Lambda, Lambda_I = np.clip(Lambda, floor, L_bar), np.clip(Lambda_I, floor, LI_bar)
    Gamma_d = 0.5 * (Gamma_d + Gamma_d.T)
    lam, V = np.linalg.eigh(Gamma_d)
    Gamma_d = (V * np.clip(lam, floor, np.linalg.eigvalsh(G_bar).max())) @ V.T
    return Lambda, Lambda_I, Gamma_d


_V, _M, _F, _I, _NONE = numba.float64[::1], numba.float64[:, ::1], numba.float64, numba.int64, numba.types.none
#: the argument types the dynamic loop's tick (``dynamic._update``) calls the compiled laws with
#: (tests/test_kernel_cache.py checks them against what a compile of the tick asks for)
TICK_SIGNATURES = {
    "_matvec": [(_M, _V)], "_matvec_T": [(_M, _V)], "_matmul": [(_M, _M)],
    "adaptation_rates": [(_M, _V, _V, _V, _V, _M, _V, _V, _V, _NONE),          # over a PID position vendor
                         (_M, _V, _V, _V, _V, _M, _V, _NONE, _NONE, _NONE)],   # over a PI velocity vendor
    "solve_small": [(_M, _V)], "index_matrix": [(_M, _V, _V, _M, _V, _V)], "largest_eigenvalue": [(_M,)],
    "robust_signal": [(_V, _F, _M, _V, _I)], "applied_index": [(_F, _F, _I)], "project_ball": [(_V, _F)],
}


def compile_tick_laws():
    """Compile (or load from numba's cache) the laws for the tick's
    argument types (:data:`TICK_SIGNATURES`), before the tick: on a cold
    cache, while a helper process compiles the regressor kernel
    (``regressors._compile_kernel``). Only a head start: a signature the
    laws no longer take is skipped (the tick compiles what it asks for)."""
    for name, signatures in TICK_SIGNATURES.items():
        for signature in signatures:
            try:
                globals()[name].compile(signature)
            except numba.core.errors.NumbaError:
                pass


kernel_cache.check(_matvec)      # numba's cache holds the kernels of these sources (kernel_cache)
