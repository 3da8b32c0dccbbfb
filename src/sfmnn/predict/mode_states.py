"""What a mode model's probabilities are computed from (sfmnn.learn.modes, the back-test): the
constant-velocity Kalman filter's state (sfmnn.predict.state_estimate) BACKTEST observations before
the last one, and the observations after it. Shared by the Predictor and the ETH/UCY benchmark, so
both score the modes the same way."""

import functools

import numpy as np

from sfmnn.learn.modes import BACKTEST
from sfmnn.predict.state_estimate import TrackingNoise, kalman_weights


def backtest_inputs(samples: np.ndarray, dt: float, noise: TrackingNoise = TrackingNoise()):
    """(back_p, back_v (N, 2), tail (N, BACKTEST, 2), tail_mask (N, BACKTEST)) from samples (N, T, 2) m
    taken dt s apart (T > BACKTEST + 1), in any frame (the answer is in the same one): the filter's
    position and velocity after the first T - BACKTEST samples, and the BACKTEST samples after them.
    A row with a missing (NaN) sample gets zeros and tail_mask False (no back-test: the priors)."""
    samples = np.asarray(samples, np.float64)
    n, t = samples.shape[:2]
    b = t - BACKTEST
    if b < 2:
        raise ValueError(f"the back-test needs more than {BACKTEST + 1} samples, got {t}")
    complete = np.isfinite(samples).all(axis=(1, 2))
    z = np.where(complete[:, None, None], samples, 0.0)
    wp, wv = _weights(b, float(dt), noise)
    back_p = np.einsum("t,ntc->nc", wp, z[:, :b])
    back_v = np.einsum("t,ntc->nc", wv, z[:, :b])
    return back_p, back_v, z[:, b:], np.repeat(complete[:, None], BACKTEST, axis=1)


@functools.lru_cache(maxsize=16)
def _weights(b: int, dt: float, noise: TrackingNoise) -> tuple[np.ndarray, np.ndarray]:
    """The filter's position and velocity maps (b,) after b samples dt s apart (fixed: cached)."""
    wp, wv, _ = kalman_weights((np.arange(b, dtype=np.float64) * dt)[None], np.ones((1, b), bool), noise)
    return wp[0], wv[0]


__all__ = ["backtest_inputs"]
