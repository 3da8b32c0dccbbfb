"""A mode model's prediction (sfmnn.learn.modes): every mode rolled out from each pedestrian's
estimated state, their probabilities from the model's GPB1 filter over the history resampled at
MODE_OBS_DT, the modes sorted by probability. Called by `Predictor.predict` for a ModeModel."""

import functools

import jax
import jax.numpy as jnp
import numpy as np

from sfmnn.learn.modes import BACKTEST, mode_logits
from sfmnn.predict.dynamics import Interaction, rollout_modes
from sfmnn.predict.histories import PreparedHistories, padded_state
from sfmnn.predict.mode_states import filter_inputs
from sfmnn.predict.prediction import Prediction
from sfmnn.predict.readout import STATUS_NAMES, read_out
from sfmnn.predict.state_estimate import TrackingNoise
from sfmnn.predict.uncertainty import MotionNoise, covariance_components

MODE_OBS_DT = 0.4  # s between the samples a mode model's filter reads (the ETH/UCY step it was trained on)
MODE_OBS = 8  # and how many: the benchmark's observation (2.8 s back from the last sample)


def predict_modes(predictor, hist: PreparedHistories, b: int, steps: int, H: int, step: float, every: int,
                  times_out: np.ndarray, inter: Interaction | None = None, extra: dict | None = None) -> Prediction:
    """A mode model's Prediction (`Predictor.predict` with a ModeModel, `predictor`): every mode rolled out from each pedestrian's estimated state (each
    reacting to the robot of inter, an Interaction over the b pedestrians), the probabilities from
    its GPB1 filter over the history resampled at MODE_OBS_DT (sfmnn.learn.modes), the modes sorted
    by probability; extra: the Prediction's robot fields. The whole chain after the state estimate is
    one compiled call per bucket (`mode_chain`); here only the padding and the float64 shift to each
    origin (float32 keeps metres around a pedestrian, not 1e6 m coordinates)."""
    n, k = hist.origin.shape[0], predictor.spec.modes
    v0, lag, state_cov, held = padded_state(hist, b)
    hold = held[:n]  # standing: held at its estimated position, no direction shown
    samples = np.zeros((b, MODE_OBS, 2), np.float32)
    samples[:n] = hist.grid.transpose(1, 0, 2)  # at MODE_OBS_DT, NaN before the first sample
    rel, cov, logp, order = mode_chain(predictor.spec, predictor._params, v0, samples, lag, held, state_cov, steps, H, float(step), every,
                                       float(predictor.dt), predictor.tracking_noise, predictor.motion_noise, inter)
    logp, order = np.asarray(logp, np.float64)[:n], np.asarray(order)[:n]
    probs = np.exp(logp - logp.max(axis=1, keepdims=True))
    probs[hold] = 1.0
    probs /= probs.sum(axis=1, keepdims=True)
    probs = np.take_along_axis(probs, order, axis=1)  # most probable first, as the paths
    flat = np.add(np.asarray(rel)[:, :, : n * k], np.repeat(hist.origin.T, k, axis=1)[None])  # (H, 2, N * K) float64
    best = flat[:, :, ::k]
    noise = predictor.motion_noise

    def uncertainty():  # the best mode's covariance is its column of the modes' (each path's own)
        modes = np.asarray(cov)[..., : n * k].astype(np.float64).transpose(3, 0, 1, 2)  # (N K, H, 2, 2)
        return modes[::k], None, modes.reshape(n, k, H, 2, 2)

    return Prediction(best.transpose(2, 0, 1), times_out, hist.t0, STATUS_NAMES[hist.status], motion_noise=noise,
                      uncertainty=uncertainty,
                      mode_paths=flat.reshape(H, 2, n, k).transpose(2, 3, 0, 1), mode_probs=probs, **(extra or {}))


@functools.partial(jax.jit, static_argnames=("spec", "steps", "H", "step", "every", "dt", "tracking_noise", "motion_noise"))
def mode_chain(spec, params, v0, samples, lag, hold, state_cov, steps: int, H: int, step: float, every: int, dt: float,
               tracking_noise: TrackingNoise, motion_noise: MotionNoise, inter: Interaction | None = None):
    """A mode model's whole prediction for a padded batch of B, one compiled call (the reference
    functions, each with xp=jax.numpy): the filter's inputs (`filter_inputs` of samples (B, MODE_OBS, 2)
    m at MODE_OBS_DT relative to each origin), every mode's rollout from the start velocities v0 (B,
    2) m/s (`rollout_modes`, inter: the robot's), the modes' log-probabilities (`mode_logits`), the
    paths read at step .. H step s after t0 (every: rollout steps per step, 0: `read_out` interpolates,
    as for the late ones, lag (B,) s each one's last sample before t0)
    and each path's covariance (`covariance_components`, state_cov (B, 3) the filter's). Returns
    (rel (H, 2, B K) m relative to each origin, most probable mode first, 0 for the held (B,) ones;
    cov (H, 2, 2, B K) m^2; logp (B, K) unsorted; order (B, K) the modes most probable first)."""
    k, b = spec.modes, v0.shape[0]
    back = filter_inputs(samples, MODE_OBS_DT, tracking_noise, xp=jnp)
    earlier = jnp.where(back[4][:, :1], back[1], v0)  # the velocity 2 s before (the trends'); v0 if not seen then
    out = rollout_modes(spec, params, v0, earlier, BACKTEST * MODE_OBS_DT, steps, inter)
    logp = mode_logits(spec, params, v0, *back, MODE_OBS_DT)
    key = jnp.where(hold[:, None], 0.0, logp - logp.max(axis=1, keepdims=True))  # standing: uniform, modes kept in order
    order = jnp.argsort(-key, axis=1, stable=True)
    cols = (jnp.arange(b)[:, None] * k + order).reshape(-1)
    lag_k = jnp.repeat(lag, k)
    rel = read_out(out, lag_k, dt, step, H, xp=jnp)
    if every:  # on the rollout's steps: read, not interpolated (as `positions_at`), but for the late ones
        rel = jnp.where(lag_k > 1e-9, rel, out[every - 1 :: every][:H])
    rel = rel[:, :, cols]
    rel = jnp.where(jnp.repeat(hold, k), 0.0, rel)
    ahead = step * jnp.arange(1, H + 1, dtype=jnp.float32)[:, None] + lag[None]
    cov = covariance_components(rel, jnp.zeros((2, b), rel.dtype), v0.T, state_cov.T, ahead, motion_noise, k, xp=jnp)
    return rel, cov, logp, order


__all__ = ["MODE_OBS", "MODE_OBS_DT", "mode_chain", "predict_modes"]
