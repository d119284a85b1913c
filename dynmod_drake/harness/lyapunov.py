"""Lyapunov functions of the paper's proofs, evaluated along a simulated run
with the true parameters (which only the simulation knows). For theory tests
and reports; no controller uses them.

The logs are sampled at the outer ticks before the blocks' updates, so every
quantity of a row belongs to the same instant.
"""
import numpy as np


def _truth(built):
    truth = built.robot.hidden_truth()
    if truth["type"] != "pi_velocity":
        raise ValueError("these Lyapunov functions are defined for an inner PI velocity loop")
    K, K_P, K_I = truth["motor_gain"], truth["K_P"], truth["K_I"]
    return K * K_P, K * K_I, K_I / K_P           # K*, K K_I, w_I = K_P^-1 K_I


def dynamic_terms(log, built, s, gains=None):
    """The dynamic-loop part shared by the proofs (V* of Thm 2, eq. before (35)):

    1/2 s^T M(q) s + 1/2 (q - q_r)^T K K_I (q - q_r) + 1/2 Dw^T Lambda^-1 K* Dw
    + 1/2 Da^T Gamma_d^-1 Da + 1/2 Dw_I^T Lambda_I^-1 K* Dw_I

    with int s + delta_0 = q - q_r, Dw = w_hat - 1/k*, Da = a_d_hat - a_d,
    Dw_I = w_I_hat - K_P^-1 K_I; ``s`` has one row per logged tick. ``gains``:
    the run's Lambda, Gamma_d, Lambda_I (``DynamicLoop.gains`` of its
    context); default the block's own, those of a context it made."""
    k_star, KK_I, w_I_true = _truth(built)
    dyn, reg = built.dynamic_loop, built.controller.regressor
    plant = built.robot.plant()
    ctx = plant.CreateDefaultContext()
    n = dyn.n
    gains = dyn.gains(dyn.CreateDefaultContext()) if gains is None else gains
    Lambda, Lambda_I = gains["Lambda"], gains["Lambda_I"]
    Gamma_inv = np.linalg.inv(gains["Gamma_d"])
    out = np.empty(len(log["t"]))
    for k in range(len(out)):
        q = log["state"][k, :n]
        if not np.all(np.isfinite(log["state"][k])):
            out[k:] = np.inf                     # the run blew up here
            break
        plant.SetPositions(ctx, q)
        M = plant.CalcMassMatrix(ctx)
        e_int = q - log["q_r"][k]
        dw = log["w_hat"][k] - 1.0 / k_star
        da = log["a_d_hat"][k] - reg.a_true
        dwI = log["w_I_hat"][k] - w_I_true
        with np.errstate(over="ignore", invalid="ignore"):     # a diverged run gives inf
            out[k] = 0.5 * (s[k] @ M @ s[k] + e_int @ (KK_I * e_int)
                            + dw @ (k_star / Lambda * dw) + da @ Gamma_inv @ da
                            + dwI @ (k_star / Lambda_I * dwI))
    return out


def _cumulative(t, f):
    """int_0^t f by the trapezoid rule over the logged ticks."""
    return np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(t))])


def dissipated(log, built, s, extra=None):
    """int_0^t s^T (K* + B) s (+ extra) dt: what the proofs' V loses, exactly, in
    continuous time (dV*/dt = -s^T (K* + B) s; Thm 1 adds alpha y^T K2 y).
    V + dissipated is then constant along a run; a sign error in any law
    breaks that balance."""
    k_star, _, _ = _truth(built)
    reg = built.controller.regressor
    B = np.array([reg.a_true_full[reg.full_names.index(name)] for name in reg.full_names
                  if name.endswith(".damping")])
    rate = np.sum(s * (k_star + B) * s, axis=1)
    if extra is not None:
        rate = rate + extra
    return _cumulative(log["t"], rate)


def joint_s(log, n, *, alpha_bar, trajectory):
    """s = q' - q_r' with q_r' of eq. (60), per logged tick."""
    s = np.empty((len(log["t"]), n))
    for k, t in enumerate(log["t"]):
        q, v = log["state"][k, :n], log["state"][k, n:]
        q_d, q_d_dot, _ = trajectory(t)
        s[k] = v - (q_d_dot - alpha_bar * (q - q_d))
    return s


def V_star(log, built, *, alpha_bar, trajectory, gains=None):
    """V* of the proof of Thm 2 in the joint-space form of Sec. IV-A
    (``gains``: :func:`dynamic_terms`)."""
    return dynamic_terms(log, built, joint_s(log, built.controller.n, alpha_bar=alpha_bar,
                                             trajectory=trajectory), gains)


def V_theorem1(log, built, *, K1, K2, alpha, Gamma_k, gains=None):
    """V of the proof of Thm 1 (filter-based regulation):

    alpha (1/2 |Dx|^2 + 1/2 y^T K2 K1^-1 y + 1/2 Da_k^T Gamma_k^-1 Da_k) + dynamic terms

    with s = q' + K2 y (eqs. (8), (9)); ``gains``: :func:`dynamic_terms`."""
    n = built.controller.n
    K1, K2, Gk = (np.broadcast_to(np.asarray(g, float), (m,)) for g, m in
                  ((K1, n), (K2, n), (Gamma_k, built.controller.kinematics.num_params)))
    y = log["y"]
    s = log["state"][:, n:] + K2 * y
    dx = log["error"]
    da_k = log["a_k_hat"] - built.controller.kinematics.a_true
    kin = 0.5 * (np.sum(dx ** 2, 1) + np.sum(y * (K2 / K1) * y, 1) + np.sum(da_k ** 2 / Gk, 1))
    return alpha * kin + dynamic_terms(log, built, s, gains)


def observer_s(log, built, *, gamma, trajectory):
    """s = q' - q_r' with q_r' of eq. (39) (eq. (22) when x_d' = 0), from the
    logged x_o and a_k_hat and the undamped right inverse."""
    n, kin = built.controller.n, built.controller.kinematics
    s = np.empty((len(log["t"]), n))
    for k, t in enumerate(log["t"]):
        q, v = log["state"][k, :n], log["state"][k, n:]
        a_k = log["a_k_hat"][k] if kin.num_params else None
        J = kin.jacobian(q, a_k)
        x_d, x_d_dot, _ = trajectory(t)
        q_r_dot = J.T @ np.linalg.solve(J @ J.T, x_d_dot) - gamma * J.T @ (log["x_o"][k] - x_d)
        s[k] = v - q_r_dot
    return s


def V_star_star(log, built, *, beta, gamma, Gamma_k, s):
    """V** of the proof of Thm 2 without its constant l_M:

    1/2 |Dx_o|^2 + 1/2 |Dx|^2 + 1/2 Da_k^T Gamma_k^-1 Da_k - (1/beta + 1/gamma) int_0^t s^T s

    (V** is non-increasing exactly when this is). The integral is the
    trapezoid rule over the logged ticks."""
    Gk = np.broadcast_to(np.asarray(Gamma_k, float), (built.controller.kinematics.num_params,))
    dx_o = log["x_o"] - log["x"]
    dx = log["error"]
    da_k = log["a_k_hat"] - built.controller.kinematics.a_true
    integral = _cumulative(log["t"], np.sum(s ** 2, 1))
    return 0.5 * (np.sum(dx_o ** 2, 1) + np.sum(dx ** 2, 1) + np.sum(da_k ** 2 / Gk, 1)) \
        - (1.0 / beta + 1.0 / gamma) * integral
