"""JointReference (eq. 60) against the hand-written law."""
import numpy as np
import pytest

from dynmod_drake.kinematic import JointReference
from dynmod_drake.trajectories import Sinusoid


def test_outputs_follow_eq_60_and_track_time_and_state(rng):
    trajectory = Sinusoid(bias=[0.1, 0.2, -0.3], amplitude=[1.0, 2.0, 0.5], omega=2.0,
                          phase=[0.3, 0.4, -1.0])
    alpha_bar = 1.7
    ref = JointReference(n=3, alpha_bar=alpha_bar, trajectory=trajectory)
    ctx = ref.CreateDefaultContext()
    for _ in range(4):                      # new time and state each round: nothing stale
        t = rng.uniform(0, 10)
        q, v = rng.normal(size=(2, 3))
        ctx.SetTime(t)
        ref.GetInputPort("state").FixValue(ctx, np.r_[q, v])
        # hand-written q_d = b + A sin(w t + phi) and its derivatives
        arg = 2.0 * t + np.array([0.3, 0.4, -1.0])
        A = np.array([1.0, 2.0, 0.5])
        q_d = np.array([0.1, 0.2, -0.3]) + A * np.sin(arg)
        q_d_dot = 2.0 * A * np.cos(arg)
        q_d_ddot = -4.0 * A * np.sin(arg)
        expected = {"q_r_dot": q_d_dot - alpha_bar * (q - q_d),
                    "q_r_ddot": q_d_ddot - alpha_bar * (v - q_d_dot),
                    "q_d": q_d, "error": q - q_d}
        for name in ("error", "q_r_dot", "q_d", "q_r_ddot"):
            np.testing.assert_allclose(ref.GetOutputPort(name).Eval(ctx), expected[name],
                                       rtol=1e-13, atol=1e-13)
        # a new measurement at the same time
        q2 = q + 1.0
        ref.GetInputPort("state").FixValue(ctx, np.r_[q2, v])
        np.testing.assert_allclose(ref.GetOutputPort("error").Eval(ctx), q2 - q_d, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("kw, match", [(dict(alpha_bar=0.0), "alpha_bar"), (dict(n=2), "joints")])
def test_bad_arguments(kw, match):
    args = dict(n=3, alpha_bar=1.0, trajectory=Sinusoid(bias=[0, 0, 0], amplitude=[1, 1, 1]))
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        JointReference(**args)
