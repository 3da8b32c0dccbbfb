"""The state estimate (sfmnn.predict.state_estimate): the Kalman filter against closed forms and a
textbook matrix filter, its use by the Predictor's two input paths, and the noise it removes."""

import numpy as np
import pytest

from sfmnn.errors import InputError
from sfmnn.predict import histories
from sfmnn.predict.predictor import Predictor, pretrained_path
from sfmnn.predict.state_estimate import TrackingNoise, kalman_filter, kalman_weights


def textbook(times, z, noise: TrackingNoise):
    """A plain matrix Kalman filter over one axis's samples z (T,) (NaN: skipped): (p, v, P)."""
    x, P, last = None, None, None
    for t, zk in zip(times, z):
        if np.isnan(zk):
            continue
        if x is None:
            x, P, last = np.array([zk, 0.0]), np.diag([noise.position**2, noise.initial_speed**2]), t
            continue
        dt = t - last
        F = np.array([[1.0, dt], [0.0, 1.0]])
        g = np.array([dt * dt / 2, dt])
        x, P = F @ x, F @ P @ F.T + noise.accel**2 * np.outer(g, g)
        S = P[0, 0] + noise.position**2
        K = P[:, 0] / S
        x = x + K * (zk - x[0])
        P = P - np.outer(K, P[0])
        last = t
    return x[0], x[1], P


def test_the_weights_are_the_textbook_filter_on_irregular_times_with_gaps():
    rng = np.random.default_rng(0)
    noise = TrackingNoise(position=0.03, accel=0.4, initial_speed=1.5)
    times = np.cumsum(rng.uniform(0.05, 0.3, (4, 15)), axis=1)
    z = rng.normal(0, 1, (4, 15)).cumsum(axis=1)
    valid = rng.uniform(size=(4, 15)) > 0.25
    wp, wv, cov = kalman_weights(times, valid, noise)
    fp, fv, fcov = kalman_filter(times, valid, np.where(valid, z, np.inf)[..., None], noise)  # on the samples
    for i in range(4):
        p, v, P = textbook(times[i], np.where(valid[i], z[i], np.nan), noise)
        assert wp[i] @ np.where(valid[i], z[i], 0) == pytest.approx(p, abs=1e-12)
        assert wv[i] @ np.where(valid[i], z[i], 0) == pytest.approx(v, abs=1e-12)
        assert fp[i, 0] == pytest.approx(p, abs=1e-12) and fv[i, 0] == pytest.approx(v, abs=1e-12)
        np.testing.assert_allclose(cov[i], [P[0, 0], P[0, 1], P[1, 1]], rtol=1e-12)
        np.testing.assert_array_equal(fcov[i], cov[i])
        assert np.all(wp[i][~valid[i]] == 0) and np.all(wv[i][~valid[i]] == 0)


def test_without_process_noise_and_prior_the_filter_is_the_least_squares_line():
    # sigma_a = 0 and a flat velocity prior: the Kalman estimate is the least-squares straight line
    rng = np.random.default_rng(1)
    times = np.sort(rng.uniform(0, 2, 12))[None]
    wp, wv, cov = kalman_weights(times, np.ones((1, 12), bool), TrackingNoise(position=0.05, accel=0.0, initial_speed=1e3))
    A = np.stack([np.ones(12), times[0] - times[0, -1]], -1)
    lsq = np.linalg.pinv(A)  # rows: intercept at the last time, slope
    np.testing.assert_allclose(wp[0], lsq[0], atol=1e-6)
    np.testing.assert_allclose(wv[0], lsq[1], atol=1e-6)
    # and the covariance is the least-squares one, sigma^2 (A'A)^-1
    C = 0.05**2 * np.linalg.inv(A.T @ A)
    np.testing.assert_allclose(cov[0], [C[0, 0], C[0, 1], C[1, 1]], rtol=1e-5)


def test_history_rows_end_at_the_final_estimate_and_empty_rows_have_none():
    times = np.arange(6.0)[None].repeat(2, 0) * 0.1
    valid = np.ones((2, 6), bool)
    valid[1] = False
    wp, wv, cov, rows = kalman_weights(times, valid, TrackingNoise(), history=True)
    np.testing.assert_array_equal(rows[0, -1], wp[0])
    np.testing.assert_array_equal(rows[0, 0], np.eye(6)[0])
    assert np.all(wp[1] == 0) and np.all(wv[1] == 0) and np.isnan(cov[1]).all()


@pytest.mark.parametrize("field, value", [("position", 0.0), ("position", -1.0), ("accel", -0.1),
                                          ("initial_speed", 0.0), ("accel", float("nan")), ("position", "2cm")])
def test_bad_noise_levels_are_refused_by_name(field, value):
    with pytest.raises(InputError, match=f"tracking noise: {field}"):
        TrackingNoise(**{field: value})


def test_the_regular_and_the_general_input_paths_estimate_the_same_state():
    rng = np.random.default_rng(2)
    pos = np.cumsum(rng.normal(0.1, 0.05, (5, 14, 2)), axis=1) + 100.0
    times = np.arange(14) * 0.1
    regular = histories.prepare(pos, None, times, 0.1, 33, 2.0, 0.0)
    per_ped = histories.prepare(pos, None, np.repeat(times[None], 5, 0) + 0.0, 0.1, 33, 2.0, 0.0)
    gappy = pos.copy()
    gappy[:, 0] = np.nan  # the general path (resampling), with the first sample dropped everywhere
    general = histories.prepare(gappy, None, times, 0.1, 33, 2.0, 0.0)
    short = histories.prepare(pos[:, 1:], None, times[1:], 0.1, 33, 2.0, 0.0)
    for a, b in ((regular, per_ped), (general, short)):
        np.testing.assert_allclose(a.origin, b.origin, atol=1e-9)
        np.testing.assert_allclose(a.window, b.window, atol=1e-6)
        np.testing.assert_allclose(a.state_cov, b.state_cov, rtol=1e-12)
        np.testing.assert_allclose(a.grid[-12:], b.grid[-12:], atol=1e-5)  # inside the observed span


def test_tracker_noise_no_longer_fans_the_prediction_out():
    """Issue 13's finding 1: a straight walker at 1.5 m/s, 10 samples at 10 Hz with 2 cm noise, 200
    draws: the sideways spread of the 4.8 s end point was 1.35 m with the raw window; with the filter
    0.14 m (bench/noise.py; target <= 0.2 m)."""
    rng = np.random.default_rng(3)
    t = (np.arange(10) - 9) * 0.1
    obs = np.stack([1.5 * t, 0 * t], -1)[None] + rng.normal(0, 0.02, (200, 10, 2))
    end = Predictor.from_file(pretrained_path("net1")).predict(obs, dt=0.1).positions[:, -1]
    assert np.std(end[:, 1]) < 0.2
    assert abs(np.median(end[:, 0]) - 1.5 * 4.8) < 0.5  # and it still walks on at about its speed
