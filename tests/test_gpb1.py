"""The GPB1 cycle shared by the goal estimator and the mode models (sfmnn.learn.gpb1), and the mode
models' filter built on it (sfmnn.learn.modes.filter_evidence)."""

import math

import jax.numpy as jnp
import numpy as np

from sfmnn.learn import gpb1
from sfmnn.learn.modes import BACKTEST, ModeSpec, desired_velocity, filter_evidence, init_params, state_covariance
from sfmnn.predict.state_estimate import TrackingNoise, kalman_filter


def test_one_mode_without_force_is_the_constant_velocity_kalman_filter():
    """M = 1, a = 0: no mixing, no spread, so each cycle is the plain Kalman filter of
    sfmnn.predict.state_estimate (same F, Q, R), entry for entry."""
    noise, dt = TrackingNoise(position=0.05, accel=0.4, initial_speed=1.5), 0.4
    rng = np.random.default_rng(3)
    z = np.cumsum(rng.normal(0.5, 0.3, (6, 9, 2)), axis=1)
    p, v, cov = kalman_filter(np.arange(9)[None] * dt * np.ones((6, 1)), np.ones((6, 9), bool), z, noise)
    F, G, Q1 = (jnp.asarray(m, jnp.float32) for m in gpb1.motion_matrices(dt))
    x = jnp.asarray(np.concatenate([z[:, 0], np.zeros((6, 2))], 1), jnp.float32)
    P = jnp.asarray(np.tile(np.diag([0.05**2] * 2 + [1.5**2] * 2), (6, 1, 1)), jnp.float32)
    log_mu = jnp.zeros((6, 1))
    for k in range(1, 9):
        x_modes, P_upd, log_mu, _ = gpb1.update(x, P, log_mu, jnp.zeros((6, 1, 2)), jnp.asarray(z[:, k], jnp.float32), F, G,
                                                0.4**2 * Q1, 0.05**2 * jnp.eye(2))
        x, P = gpb1.merge(jnp.exp(log_mu), x_modes, P_upd)
    np.testing.assert_allclose(np.asarray(x[:, :2]), p, atol=2e-4)
    np.testing.assert_allclose(np.asarray(x[:, 2:]), v, atol=2e-4)
    for (i, j), c in zip([(0, 0), (0, 2), (2, 2)], cov.T):
        np.testing.assert_allclose(np.asarray(P[:, i, j]), c, rtol=1e-3)
        np.testing.assert_allclose(np.asarray(P[:, i + 1, j + 1]), c, rtol=1e-3)
    np.testing.assert_allclose(np.asarray(P[:, 0, 1]), 0.0, atol=1e-7)


def test_the_state_covariance_is_the_per_axis_one_on_both_axes():
    """[p_x, p_y, v_x, v_y]: P = [[pp, pv], [pv, vv]] (x) I, the layout gpb1 reads."""
    cov = np.array([[0.01, 0.03, 0.5], [2.0, -0.2, 0.1]], np.float32)
    expected = np.stack([np.kron([[pp, pv], [pv, vv]], np.eye(2)) for pp, pv, vv in cov])
    np.testing.assert_array_equal(np.asarray(state_covariance(jnp.asarray(cov))), expected.astype(np.float32))


def _three_modes():
    spec = ModeSpec(3)
    params = {k: jnp.asarray(v) for k, v in init_params(spec).items()}
    params |= {"theta": jnp.array([0.0, 0.6, -0.6]), "log_speed_factor": jnp.zeros(3), "log_tau": jnp.full(3, math.log(1.0)),
               "log_obs_noise": jnp.full(1, math.log(0.05)), "log_accel_noise": jnp.full(1, math.log(0.3))}
    return spec, params


def _walk(spec, params, v, mode: int, seconds: float, dt: float = 0.01):
    """Positions every 0.4 s of a walker that follows mode `mode`'s law dv/dt = (v_d(v) - v) / tau at
    its own velocity (the law the filter evaluates), from the origin at velocity v (2,), Euler at dt."""
    p, out = np.zeros(2), []
    tau = float(np.exp(params["log_tau"][mode]))
    for i in range(1, round(seconds / dt) + 1):
        v_d = np.asarray(desired_velocity(spec, params, jnp.asarray(v[None], jnp.float32)))[0, mode]
        v = v + dt * (v_d - v) / tau
        p = p + dt * v
        if i % round(0.4 / dt) == 0:
            out.append(p.copy())
    return np.array(out)


def test_the_mode_filter_follows_the_mode_the_walker_takes():
    """Tails walked by each of three modes' laws (straight, 34 deg left, 34 deg right; tau 1 s) with 3 cm
    noise: the filter puts the most probability on the mode that made them, every time; without a
    tail it stays uniform."""
    spec, params = _three_modes()
    n = 30
    rng = np.random.default_rng(0)
    truth = np.arange(n) % 3
    walks = {k: _walk(spec, params, np.array([1.2, 0.0]), k, 0.4 * BACKTEST) for k in range(3)}
    tail = jnp.asarray(np.stack([walks[k] for k in truth]) + rng.normal(0, 0.03, (n, BACKTEST, 2)), jnp.float32)
    back_p, back_v = jnp.zeros((n, 2)), jnp.asarray(np.tile([1.2, 0.0], (n, 1)), jnp.float32)
    cov = jnp.asarray(np.tile([0.03**2, 0.0, 0.1**2], (n, 1)), jnp.float32)
    seen = jnp.ones((n, BACKTEST), bool)
    log_mu = np.asarray(filter_evidence(spec, params, back_p, back_v, cov, tail, seen, 0.4))
    np.testing.assert_allclose(np.exp(log_mu).sum(1), 1.0, rtol=1e-5)
    assert (log_mu.argmax(1) == truth).all()
    assert np.exp(log_mu.max(1)).mean() > 0.6  # against 1/3 uniform
    unseen = np.asarray(filter_evidence(spec, params, back_p, back_v, cov, tail, ~seen, 0.4))
    np.testing.assert_allclose(unseen, math.log(1 / 3), rtol=1e-6)
