"""Lyapunov functions of the paper's proofs, evaluated along a simulated run
with the true parameters (which only the simulation knows). For theory tests
and reports; no controller uses them.
"""
import numpy as np


def V_star(log, built, *, alpha_bar, trajectory):
    """V* of the proof of Thm 2 (joint-space form, Sec. IV-A) at each logged tick.

    V* = 1/2 s^T M(q) s + 1/2 (q - q_r)^T K K_I (q - q_r)
         + 1/2 Dw^T Lambda^-1 K* Dw + 1/2 Da^T Gamma_d^-1 Da + 1/2 Dw_I^T Lambda_I^-1 K* Dw_I

    with s = q' - q_r', int s + delta_0 = q - q_r, K* = K K_P, Dw = w_hat - 1/k*,
    Da = a_d_hat - a_d, Dw_I = w_I_hat - K_P^-1 K_I. The logs are sampled at the
    outer ticks before the controller's update, so every quantity of a row
    belongs to the same instant.
    """
    truth = built.robot.hidden_truth()
    if truth["type"] != "pi_velocity":
        raise ValueError("V* is defined for an inner PI velocity loop")
    dyn, reg = built.controller, built.regressor
    K, K_P, K_I = truth["motor_gain"], truth["K_P"], truth["K_I"]
    k_star = K * K_P
    w_true, w_I_true = 1.0 / k_star, K_I / K_P
    plant = built.robot.plant()
    ctx = plant.CreateDefaultContext()
    n = dyn.n
    Lambda, Lambda_I, Gamma_d = dyn._Lambda, dyn._Lambda_I, dyn._Gamma_d
    Gamma_inv = np.linalg.inv(Gamma_d)
    out = np.empty(len(log["t"]))
    for k, t in enumerate(log["t"]):
        q, v = log["state"][k, :n], log["state"][k, n:]
        q_d, q_d_dot, _ = trajectory(t)
        s = v - (q_d_dot - alpha_bar * (q - q_d))                  # eqs. (9), (60)
        e_int = q - log["q_r"][k]                                  # int s + delta_0
        plant.SetPositions(ctx, q)
        M = plant.CalcMassMatrix(ctx)
        dw = log["w_hat"][k] - w_true
        da = log["a_d_hat"][k] - reg.a_true
        dwI = log["w_I_hat"][k] - w_I_true
        out[k] = 0.5 * (s @ M @ s + e_int @ (K * K_I * e_int)
                        + dw @ (k_star / Lambda * dw) + da @ Gamma_inv @ da
                        + dwI @ (k_star / Lambda_I * dwI))
    return out
