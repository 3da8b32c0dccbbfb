"""What a mode model's probabilities are computed from (sfmnn.learn.modes, its GPB1 filter): the
constant-velocity Kalman filter's state and covariance (sfmnn.predict.state_estimate) BACKTEST
observations before the last one, and the observations after it. Shared by the Predictor and the
ETH/UCY benchmark, so both score the modes the same way."""

import functools

import numpy as np

from sfmnn.learn.modes import BACKTEST
from sfmnn.predict.state_estimate import TrackingNoise, kalman_weights


def filter_inputs(samples, dt: float, noise: TrackingNoise = TrackingNoise(), xp=np):
    """(back_p, back_v (N, 2), back_cov (N, 3), tail (N, BACKTEST, 2), tail_mask (N, BACKTEST)) from
    samples (N, T, 2) m taken dt s apart (T > BACKTEST + 1), in any frame (the answer is in the same
    one): the filter's position, velocity and covariance (pp, pv, vv) per axis after the first
    T - BACKTEST samples, and the BACKTEST samples after them. A row with a missing (NaN) sample gets
    zeros and tail_mask False (no evidence: the priors). xp: numpy (float64), or jax.numpy inside a
    compiled call (in the samples' float32)."""
    samples = np.asarray(samples, np.float64) if xp is np else samples
    n, t = samples.shape[:2]
    b = t - BACKTEST
    if b < 2:
        raise ValueError(f"the mode filter needs more than {BACKTEST + 1} samples, got {t}")
    complete = xp.isfinite(samples).all(axis=(1, 2))
    z = xp.where(complete[:, None, None], samples, 0.0)
    wp, wv, cov = filter_weights(b, float(dt), noise)
    back_p = xp.einsum("t,ntc->nc", wp, z[:, :b])
    back_v = xp.einsum("t,ntc->nc", wv, z[:, :b])
    return back_p, back_v, xp.repeat(cov[None], n, axis=0), z[:, b:], xp.repeat(complete[:, None], BACKTEST, axis=1)


@functools.lru_cache(maxsize=16)
def filter_weights(count: int, dt: float, noise: TrackingNoise) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The constant-velocity filter's position and velocity maps (count,) after `count` samples dt s
    apart, and its covariance (3,) then (they depend on the time steps only: cached; read-only)."""
    wp, wv, cov = kalman_weights((np.arange(count, dtype=np.float64) * dt)[None], np.ones((1, count), bool), noise)
    out = wp[0], wv[0], cov[0]
    for a in out:
        a.setflags(write=False)
    return out


__all__ = ["filter_inputs", "filter_weights"]
