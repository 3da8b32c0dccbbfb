"""Each pedestrian's position and velocity from its whole observed history: a constant-velocity
Kalman filter, the same model as the goal filter's warm-up (sfmnn.predict.goals).

Per axis the state is (p, v) in (m, m/s). Between samples dt s apart the walker's acceleration is
white noise of sd `accel` m/s^2 held over the step, and a sample is the position plus white noise of
sd `position` m:

    F = [[1, dt], [0, 1]],   Q = accel^2 g g',  g = (dt^2/2, dt),   z = p + noise,  R = position^2

At the first sample p = z (variance R) and v = 0 (sd `initial_speed`). The Kalman gains depend on the
time stamps only, never on the positions, so the estimate is a fixed linear map of the samples:
p = wp @ z, v = wv @ z, with the covariance (pp, pv, vv) the same for x and y. `kalman_weights`
computes that map for many histories at once (one row per time base); the Predictor caches it per time
base, so filtering a crowd is one matrix product. Why a filter and these defaults: docs/predictor.md
(state estimation), measured by bench/noise.py.
"""

import math
from dataclasses import dataclass

import numpy as np

from sfmnn.errors import InputError


@dataclass(frozen=True)
class TrackingNoise:
    """The filter's noise levels (per axis)."""

    position: float = 0.02  # m: sd of a sample around the true position (a tracker's 2-5 cm)
    accel: float = 0.25  # m/s^2: sd of the walker's unmodelled acceleration, >= 0 (chosen on ETH/UCY and at 10 Hz)
    initial_speed: float = 1.5  # m/s: prior sd of each velocity component at the first sample

    def __post_init__(self):
        for name in ("position", "accel", "initial_speed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise InputError(f"tracking noise: {name} must be a finite number, got {value!r}")
            if value < 0 or (value == 0 and name != "accel"):
                raise InputError(f"tracking noise: {name} must be {'>= 0' if name == 'accel' else '> 0'}, got {value!r}")


def predict_covariance(pp, pv, vv, dt, q):
    """The covariance per axis carried dt s ahead: F P F' + Q, for q = (q_pp, q_pv, q_vv) (numpy or jax)."""
    return pp + 2 * dt * pv + dt * dt * vv + q[0], pv + dt * vv + q[1], vv + q[2]


def update_covariance(pp, pv, vv, r):
    """A sample of variance r per axis seen: the gains (k_p, k_v) and the covariance after it (numpy or jax)."""
    kp, kv = pp / (pp + r), pv / (pp + r)
    return (kp, kv), (pp - kp * pp, pv - kp * pv, vv - kv * pv)


def process_noise(accel: float, dt):
    """(q_pp, q_pv, q_vv) of Q = accel^2 g g', g = (dt^2/2, dt): white acceleration held over dt."""
    a2 = accel * accel
    return a2 * dt**4 / 4, a2 * dt**3 / 2, a2 * dt * dt


def kalman_filter(times: np.ndarray, valid: np.ndarray, z: np.ndarray, noise: TrackingNoise, history: bool = False):
    """The filter over N histories of T samples.

    times: (N, T) s, increasing along each row where valid; valid: (N, T) bool (an invalid sample is
    skipped); z: (N, T, C) samples (C = 2 for positions in m; any C, the filter is linear in z;
    broadcast against N). Returns p, v (N, C) (the estimate at each row's last valid sample) and
    cov (N, 3) = (pp, pv, vv) in m^2, m^2/s, m^2/s^2, all float64; with history=True also the
    filtered positions after every sample, (N, T, C) (zeros before the first valid sample). A row
    without valid samples gets p = v = 0 and cov NaN.
    """
    times = np.asarray(times, dtype=np.float64)
    valid = np.asarray(valid, dtype=bool)
    n, t = times.shape
    z = np.broadcast_to(np.asarray(z, dtype=np.float64), (n, t, np.shape(z)[-1]))
    r = noise.position**2
    p, v = np.zeros((n, z.shape[-1])), np.zeros((n, z.shape[-1]))
    pp, pv, vv = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    last = np.full(n, np.nan)  # time of the last valid sample so far
    rows = np.zeros((n, t, z.shape[-1])) if history else None
    for k in range(t):
        ok = valid[:, k]
        first = ok & np.isnan(last)
        step = ok & ~first
        if step.any():
            dt = np.where(step, times[:, k] - last, 0.0)
            (kp, kv), cov = update_covariance(*predict_covariance(pp, pv, vv, dt, process_noise(noise.accel, dt)), r)
            ahead = p + dt[:, None] * v
            nu = z[:, k] - ahead  # the innovation
            p = np.where(step[:, None], ahead + kp[:, None] * nu, p)
            v = np.where(step[:, None], v + kv[:, None] * nu, v)
            pp, pv, vv = (np.where(step, new, old) for new, old in zip(cov, (pp, pv, vv)))
        if first.any():
            p[first], v[first] = z[first, k], 0.0
            pp[first], pv[first], vv[first] = r, 0.0, noise.initial_speed**2
        last = np.where(ok, times[:, k], last)
        if history:
            rows[:, k] = p
    cov = np.stack([pp, pv, vv], axis=-1)
    return (p, v, cov, rows) if history else (p, v, cov)


def kalman_weights(times: np.ndarray, valid: np.ndarray, noise: TrackingNoise, history: bool = False):
    """`kalman_filter` as linear maps of the samples: wp, wv (N, T) with p = sum_k wp[:, k] z[:, k]
    (likewise v), cov (N, 3), and with history=True the maps after every sample (N, T, T)."""
    return kalman_filter(times, valid, np.eye(np.shape(times)[1])[None], noise, history)


__all__ = ["TrackingNoise", "kalman_filter", "kalman_weights", "predict_covariance", "process_noise", "update_covariance"]
