"""A network's one guess per pedestrian (Net1, no goals, no site): its rollout, the read-out at the
prediction times and each path's covariance as one compiled call per bucket (`path_chain`), the
reference functions (`rollout_paths`, `read_out`, `covariance_components`) run with xp=jax.numpy
inside it. Called by `Predictor.predict`; tests/test_path_chain.py checks it against the numpy chain."""

import functools

import jax
import jax.numpy as jnp
import numpy as np

from sfmnn.predict.dynamics import Interaction
from sfmnn.predict.dynamics_kernel import COMPILER_OPTIONS, rollout_paths
from sfmnn.predict.histories import PreparedHistories, padded_state
from sfmnn.predict.prediction import Prediction
from sfmnn.predict.readout import STATUS_NAMES, read_out
from sfmnn.predict.uncertainty import MotionNoise, covariance_components


def predict_path(predictor, hist: PreparedHistories, b: int, steps: int, H: int, step: float, every: int,
                 times_out: np.ndarray, inter: Interaction | None, extra: dict, halves) -> Prediction:
    """A Net1 Prediction (`Predictor.predict` without goals or site, `predictor`): each pedestrian's
    path from its window (reacting to inter, an Interaction over the b padded pedestrians) and its
    covariance, one `path_chain` call (halves: the Predictor's way to run a big open-space batch as
    two halves side by side: sfmnn.predict.predictor's `_in_halves`); here only the padding and the float64 shift to each
    origin (float32 keeps metres around a pedestrian, not 1e6 m coordinates)."""
    n = hist.origin.shape[0]
    window = predictor._padded_window(hist, b)
    v0, lag, state_cov, hold = padded_state(hist, b)
    args = (predictor.spec, predictor._params, predictor._scale, predictor._dt)
    static = dict(steps=steps, H=H, step=float(step), every=every, dt=float(predictor.dt), motion_noise=predictor.motion_noise)
    if inter is None:
        rel, cov = halves(lambda sl: path_chain(*args, window[sl], v0[sl], lag[sl], hold[sl], state_cov[sl], **static), b)
    else:
        rel, cov = (np.asarray(a) for a in path_chain(*args, window, v0, lag, hold, state_cov, **static, inter=inter))
    flat = np.add(rel[:, :, :n], hist.origin.T[None])  # (H, 2, N) float64

    def uncertainty():
        return np.asarray(cov)[..., :n].astype(np.float64).transpose(3, 0, 1, 2), None, None

    return Prediction(flat.transpose(2, 0, 1), times_out, hist.t0, STATUS_NAMES[hist.status], motion_noise=predictor.motion_noise,
                      uncertainty=uncertainty, **extra)


@functools.partial(jax.jit, static_argnames=("spec", "steps", "H", "step", "every", "dt", "motion_noise"), compiler_options=COMPILER_OPTIONS)
def path_chain(spec, params, accel_scale, model_dt, window, v0, lag, hold, state_cov, steps: int, H: int, step: float, every: int,
               dt: float, motion_noise: MotionNoise, inter: Interaction | None = None):
    """Net1's whole prediction for a padded batch of B, one compiled call: the rollout from each
    window (B, 10, 2) m (`rollout_paths`, inter: the robot's and the others'; accel_scale and model_dt
    as the Predictor passes them), the path read at step .. H step s after t0 (every: rollout steps per
    step, 0: `read_out` interpolates, as for the late ones, lag (B,) s each one's last sample before
    t0), the held (B,) ones kept at their origin, and each path's covariance (`covariance_components`
    from v0 (B, 2) m/s and state_cov (B, 3), the filter's). Returns (rel (H, 2, B) m relative to each
    origin, cov (H, 2, 2, B) m^2)."""
    b = window.shape[0]
    out = rollout_paths(spec, params, window, None, None, None, None, accel_scale, model_dt, steps, 1, inter)
    rel = read_out(out, lag, dt, step, H, xp=jnp)
    if every:  # on the rollout's steps: read, not interpolated (as `positions_at`), but for the late ones
        rel = jnp.where(lag > 1e-9, rel, out[every - 1 :: every][:H])
    rel = jnp.where(hold, 0.0, rel)
    ahead = step * jnp.arange(1, H + 1, dtype=jnp.float32)[:, None] + lag[None]
    cov = covariance_components(rel, jnp.zeros((2, b), rel.dtype), v0.T, state_cov.T, ahead, motion_noise, 1, xp=jnp)
    return rel, cov


__all__ = ["path_chain", "predict_path"]
