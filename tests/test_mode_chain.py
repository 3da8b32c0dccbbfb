"""The mode model's compiled chain (sfmnn.predict.mode_prediction.mode_chain: filter inputs, rollout,
probabilities, read-out and covariance in one call) equals the same reference functions run in numpy
float64 one by one, as the Predictor ran them before (to float32's resolution)."""

import jax
import numpy as np
import pytest

from sfmnn.learn.modes import BACKTEST, compiled_mode_logits
from sfmnn.predict.dynamics import rollout_modes
from sfmnn.predict.histories import STILL_
from sfmnn.predict.mode_prediction import MODE_OBS, MODE_OBS_DT
from sfmnn.predict.mode_states import filter_inputs
from sfmnn.predict.predictor import Predictor, padded_size
from sfmnn.predict.readout import path_covariance, positions_at


def _reference(pred: Predictor, positions, step: float):
    """predict_modes' answer through numpy: (mode paths (N, K, H, 2), probs (N, K), mode covariance)."""
    hist = pred.histories(positions, grid_len=MODE_OBS, grid_dt=MODE_OBS_DT)
    n, k, b = hist.origin.shape[0], pred.spec.modes, padded_size(hist.origin.shape[0])
    H, steps, every, times = pred._times(4.8, step)
    steps += int(np.ceil(pred.max_gap / pred.dt - 1e-6)) if (hist.lag[hist.status < STILL_] > 1e-9).any() else 0
    v0 = np.zeros((b, 2), np.float32)
    v0[:n] = hist.velocity
    samples = np.zeros((b, MODE_OBS, 2))
    samples[:n] = hist.grid.transpose(1, 0, 2)
    back = [np.asarray(a, np.float32) for a in filter_inputs(samples, MODE_OBS_DT, pred.tracking_noise)]
    earlier = np.where(back[4][:, :1], back[1], v0)
    out = jax.jit(rollout_modes, static_argnums=(0, 4, 5))(pred.spec, pred._params, v0, earlier, BACKTEST * MODE_OBS_DT, steps)
    logp = np.asarray(compiled_mode_logits(pred.spec, pred._params, v0, *back, MODE_OBS_DT), np.float64)[:n]
    probs = np.exp(logp - logp.max(axis=1, keepdims=True))
    probs[hist.status >= STILL_] = 1.0
    probs /= probs.sum(axis=1, keepdims=True)
    order = np.argsort(-probs, axis=1, kind="stable")
    flat = positions_at(np.asarray(out), hist, k, H, step, every, pred.dt)[:, :, (np.arange(n)[:, None] * k + order).reshape(-1)]
    cov = path_covariance(flat, hist, times, pred.motion_noise, k).reshape(n, k, H, 2, 2)
    return flat.reshape(H, 2, n, k).transpose(2, 3, 0, 1), np.take_along_axis(probs, order, axis=1), cov


@pytest.mark.parametrize("step, lagged", [(0.1, False), (0.1, True), (0.25, True)])
def test_the_compiled_mode_chain_is_the_reference_chain(step, lagged):
    rng = np.random.default_rng(3)
    n, t = 11, 33
    heading = rng.uniform(-np.pi, np.pi, n)
    speed = np.r_[rng.uniform(0.6, 1.8, n - 2), 0.05, 1.0]  # one standing
    turn = rng.uniform(-0.3, 0.3, n)
    k = np.arange(t) * 0.1
    ang = heading[:, None] + turn[:, None] * k
    pos = np.cumsum(0.1 * speed[:, None, None] * np.stack([np.cos(ang), np.sin(ang)], -1), axis=1) + rng.uniform(-1e4, 1e4, (n, 1, 2))
    pos += rng.normal(0, 0.03, pos.shape)
    pos[-1, : t - 4] = np.nan  # a walker seen for 0.3 s only
    if lagged:
        pos[2, -3:] = np.nan  # dropped out: rolled out from its last detection, read between steps
    pred = Predictor.from_pretrained("modes-3")
    got = pred.predict(pos, dt=0.1, step=step)
    paths, probs, cov = _reference(pred, pos, step)
    np.testing.assert_allclose(got.mode_probs, probs, rtol=0, atol=1e-6)
    np.testing.assert_allclose(got.mode_paths, paths, rtol=0, atol=1e-5)  # float32 filter inputs: a few ulps of a 6 m path
    np.testing.assert_allclose(got.positions, paths[:, 0], rtol=0, atol=1e-5)
    scale = np.abs(cov).max(axis=(-1, -2), keepdims=True)  # relative to each matrix's size
    np.testing.assert_allclose(got.mode_covariance / scale, cov / scale, rtol=0, atol=1e-5)
    np.testing.assert_array_equal(got.covariance, got.mode_covariance[:, 0])
