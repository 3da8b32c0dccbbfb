"""A mode model's prediction (sfmnn.learn.modes): every mode rolled out from each pedestrian's
estimated state, their probabilities from the model's GPB1 filter over the history resampled at
MODE_OBS_DT, the modes sorted by probability. Called by `Predictor.predict` for a ModeModel."""

import functools

import jax
import numpy as np

from sfmnn.learn.modes import BACKTEST, compiled_mode_logits
from sfmnn.predict.dynamics import Interaction, rollout_modes
from sfmnn.predict.histories import STILL_, PreparedHistories
from sfmnn.predict.mode_states import filter_inputs
from sfmnn.predict.prediction import Prediction
from sfmnn.predict.readout import STATUS_NAMES, path_covariance, positions_at

MODE_OBS_DT = 0.4  # s between the samples a mode model's filter reads (the ETH/UCY step it was trained on)
MODE_OBS = 8  # and how many: the benchmark's observation (2.8 s back from the last sample)


def predict_modes(predictor, hist: PreparedHistories, b: int, steps: int, H: int, step: float, every: int,
                  times_out: np.ndarray, inter: Interaction | None = None, extra: dict | None = None) -> Prediction:
    """A mode model's Prediction (`Predictor.predict` with a ModeModel, `predictor`): every mode rolled out from each pedestrian's estimated state (each
    reacting to the robot of inter, an Interaction over the b pedestrians), the probabilities from
    its GPB1 filter over the history resampled at MODE_OBS_DT (sfmnn.learn.modes), the modes sorted
    by probability; extra: the Prediction's robot fields."""
    n, k = hist.origin.shape[0], predictor.spec.modes
    v0 = np.zeros((b, 2), np.float32)
    v0[:n] = hist.velocity
    samples = np.zeros((b, MODE_OBS, 2))
    samples[:n] = hist.grid.transpose(1, 0, 2)  # at MODE_OBS_DT, NaN before the first sample
    back = [np.asarray(a, np.float32) for a in filter_inputs(samples, MODE_OBS_DT, predictor.tracking_noise)]
    earlier = np.where(back[4][:, :1], back[1], v0)  # the velocity 2 s before (the trends'); v0 if not seen then
    launched = mode_rollout(predictor.spec, predictor._params, v0, earlier, steps, inter)
    logp = np.asarray(compiled_mode_logits(predictor.spec, predictor._params, v0, *back, MODE_OBS_DT), np.float64)[:n]
    probs = np.exp(logp - logp.max(axis=1, keepdims=True))
    probs[hist.status >= STILL_] = 1.0  # standing: no direction shown
    probs /= probs.sum(axis=1, keepdims=True)
    order = np.argsort(-probs, axis=1, kind="stable")
    probs = np.take_along_axis(probs, order, axis=1)
    flat = positions_at(np.asarray(launched), hist, k, H, step, every, predictor.dt)  # (H, 2, N * K)
    flat = flat[:, :, (np.arange(n)[:, None] * k + order).reshape(-1)]  # most probable first
    best = flat[:, :, ::k]
    noise = predictor.motion_noise

    def uncertainty():  # the best mode's covariance is its column of the modes' (each path's own)
        modes = path_covariance(flat, hist, times_out, noise, k)  # (N K, H, 2, 2)
        return modes[::k], None, modes.reshape(n, k, H, 2, 2)

    return Prediction(best.transpose(2, 0, 1), times_out, hist.t0, STATUS_NAMES[hist.status], motion_noise=noise,
                      uncertainty=uncertainty,
                      mode_paths=flat.reshape(H, 2, n, k).transpose(2, 3, 0, 1), mode_probs=probs, **(extra or {}))


@functools.partial(jax.jit, static_argnames=("spec", "steps"))
def mode_rollout(spec, params, v0, back_v, steps: int, inter: Interaction | None = None):
    """A mode model's paths (steps, 2, B * K) m relative to each start, pedestrian-major then mode
    (the layout `readout.positions_at` reads), from the start velocities v0 (B, 2) m/s and the
    velocities back_v (B, 2) seen MODE_OBS_DT * BACKTEST s earlier; inter: the robot's
    (dynamics.rollout_modes)."""
    return rollout_modes(spec, params, v0, back_v, BACKTEST * MODE_OBS_DT, steps, inter)


__all__ = ["MODE_OBS", "MODE_OBS_DT", "mode_rollout", "predict_modes"]
