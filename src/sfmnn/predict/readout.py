"""Reading a rollout's answer: each path at the prediction times, in the input's frame, and its
covariance (shared by every hypothesis family of the Predictor: one guess, goals, modes, site goals)."""

import numpy as np

from sfmnn.predict.histories import STATUS, STILL_, PreparedHistories
from sfmnn.predict.uncertainty import MotionNoise, covariance_components

STATUS_NAMES = np.asarray(STATUS)  # status code -> name


def positions_at(out: np.ndarray, hist: PreparedHistories, m: int, H: int, step: float, every: int, dt: float) -> np.ndarray:
    """Positions (H, 2, N * m) float64 in the input's frame from a rollout's answer out (S, 2, B * m)
    (relative to each origin, at dt .. S dt s after each pedestrian's last sample; column c is
    pedestrian c // m, path c % m): read at step .. H step s after t0 (every: rollout steps per
    predicted step, 0 to interpolate), shifted to the origins, the standing ones held there."""
    n = hist.origin.shape[0]
    out = out[:, :, : n * m]
    late = hist.lag > 1e-9
    rel = out[every - 1 :: every][:H] if every else None  # on the rollout's steps: read, not interpolated
    if not every:
        rel = read_out(out, np.repeat(hist.lag, m), dt, step, H)
    elif late.any() and late[hist.status < STILL_].any():  # someone predicted is late: between steps
        cols = np.flatnonzero(np.repeat(late, m))
        rel = rel.astype(np.float64)
        rel[:, :, cols] = read_out(out[:, :, cols], np.repeat(hist.lag, m)[cols], dt, step, H)
    origin = hist.origin.T if m == 1 else np.repeat(hist.origin.T, m, axis=1)  # (2, C) float64
    flat = np.add(rel, origin[None])  # (H, 2, C) float64: one pass, long inner loops
    hold = hist.status >= STILL_ if m == 1 else np.repeat(hist.status >= STILL_, m)
    if hold.any():
        flat[:, :, hold] = origin[None, :, hold]  # the empty ones' origin is 0
    return flat


def read_out(rel, lag, dt: float, step: float, H: int, xp=np):
    """Positions (H, 2, C) at lag + step .. lag + H step, linearly from a rollout at dt (rel (S, 2, C),
    the positions at dt .. S dt after each column's last sample; lag (C,) s). xp: numpy (float64), or
    jax.numpy inside a compiled call (in rel's float32)."""
    s, _, c = rel.shape
    dtype = np.float64 if xp is np else rel.dtype
    clock = xp.broadcast_to((dt * xp.arange(s + 1)).astype(dtype)[:, None, None], (s + 1, 1, c))
    full = xp.concatenate([xp.concatenate([xp.zeros((1, 2, c), rel.dtype), rel]).astype(dtype), clock], axis=1)  # (S + 1, 3, C): x, y, t
    # rows k and k + 1 side by side, gathered with one index, and the weight from the gathered row's own
    # time: in a compiled call XLA may evaluate an index once per use (an FMA in one, not in another), and
    # a weight and rows from different indices moved a path a whole step when the time fell within an ulp
    # of a step (a 0.06 m jump, tests/test_path_chain.py); from one index they interpolate the same line
    pairs = xp.stack([full[:-1], full[1:]], axis=1)  # (S, 2, 3, C)
    t = xp.clip(lag[None] + step * xp.arange(1, H + 1)[:, None], 0.0, s * dt)  # (H, C) s after each one's last sample
    left = xp.minimum(xp.floor(t / dt + 1e-9).astype(int), s - 1)
    ends = pairs[left[:, None, None], xp.arange(2)[None, :, None, None], xp.arange(3)[None, None, :, None], xp.arange(c)[None, None, None]]
    a, b = ends[:, 0, :2], ends[:, 1, :2]  # (H, 2, C)
    w = ((t - ends[:, 0, 2]) / dt)[:, None]  # in [0, 1] but for an ulp
    return a + w * (b - a)


def path_covariance(flat: np.ndarray, hist: PreparedHistories, times: np.ndarray, noise: MotionNoise, m: int = 1) -> np.ndarray:
    """The covariance (C, H, 2, 2) m^2 (a view) of paths flat (H, 2, C) m, C = N m (pedestrian c // m),
    at times (H,) s after t0 (sfmnn.predict.uncertainty)."""
    lag = hist.lag[None] if (hist.lag != 0).any() else 0.0  # s from each one's last sample to t0
    return covariance_components(flat, np.ascontiguousarray(hist.origin.T), np.ascontiguousarray(hist.velocity.T),
                                 np.ascontiguousarray(hist.state_cov.T), times[:, None] + lag, noise, m).transpose(3, 0, 1, 2)


__all__ = ["STATUS_NAMES", "path_covariance", "positions_at", "read_out"]
