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


def _textbook_cycle(x, P, mu, a, z, dt, sigma_a, R, T):
    """One GPB1 cycle for one pedestrian, written out as Bar-Shalom states it (numpy, float64, loops)."""
    F = np.block([[np.eye(2), dt * np.eye(2)], [np.zeros((2, 2)), np.eye(2)]])
    G = np.vstack([0.5 * dt**2 * np.eye(2), dt * np.eye(2)])
    g = np.array([[0.5 * dt**2], [dt]])
    Q = sigma_a**2 * np.kron(g @ g.T, np.eye(2))
    H = np.hstack([np.eye(2), np.zeros((2, 2))])
    P_pred = F @ P @ F.T + Q
    S = H @ P_pred @ H.T + R
    K = P_pred @ H.T @ np.linalg.inv(S)
    P_upd = (np.eye(4) - K @ H) @ P_pred @ (np.eye(4) - K @ H).T + K @ R @ K.T
    xs, logliks = [], []
    for a_j in a:
        x_pred = F @ x + G @ a_j
        nu = z - H @ x_pred
        xs.append(x_pred + K @ nu)
        logliks.append(-0.5 * nu @ np.linalg.solve(S, nu) - 0.5 * np.log(np.linalg.det(2 * np.pi * S)))
    logliks = np.array(logliks)
    prior = mu @ T  # sum_i mu_i T[i, j]
    post = np.exp(logliks) * prior
    return np.array(xs), P_upd, post / post.sum(), logliks


def test_a_cycle_with_correlated_covariance_forces_and_switching_is_the_textbook_one():
    """General position (the tests above keep P's axes uncorrelated and a = 0): a full 4 x 4 P with
    x-y correlations, three modes with different accelerations, a measurement noise with a
    correlation, a Markov transition; every output of `update` and `merge` against the cycle written
    out with matrix inverses and determinants, pedestrian by pedestrian."""
    rng = np.random.default_rng(11)
    n, m, dt, sigma_a = 5, 3, 0.4, 0.7
    A = rng.normal(0.0, 0.3, (n, 4, 4))
    P = A @ np.swapaxes(A, 1, 2) + 0.05 * np.eye(4)  # symmetric positive definite, correlated everywhere
    x = rng.normal(0.0, 1.0, (n, 4)) + [3.0, -2.0, 0.0, 0.0]
    a = rng.normal(0.0, 0.8, (n, m, 2))
    z = x[:, :2] + dt * x[:, 2:] + rng.normal(0.0, 0.2, (n, 2))
    R = np.array([[0.04, 0.01], [0.01, 0.02]])
    T = np.array([[0.8, 0.15, 0.05], [0.1, 0.7, 0.2], [0.25, 0.25, 0.5]])
    mu = rng.dirichlet(np.ones(m), n)
    F, G, Q1 = gpb1.motion_matrices(dt)
    f32 = lambda v: jnp.asarray(v, jnp.float32)  # noqa: E731
    x_modes, P_upd, log_post, loglik = gpb1.update(f32(x), f32(P), f32(np.log(mu)), f32(a), f32(z), f32(F), f32(G),
                                                   f32(sigma_a**2 * Q1), f32(R), f32(np.log(T)))
    x_m, P_m = gpb1.merge(jnp.exp(log_post), x_modes, P_upd)
    for i in range(n):
        want_x, want_P, want_post, want_ll = _textbook_cycle(x[i], P[i], mu[i], a[i], z[i], dt, sigma_a, R, T)
        np.testing.assert_allclose(np.asarray(x_modes[i]), want_x, atol=2e-5, err_msg=f"pedestrian {i}: mode states")
        np.testing.assert_allclose(np.asarray(P_upd[i]), want_P, atol=2e-5, err_msg=f"pedestrian {i}: updated covariance")
        np.testing.assert_allclose(np.asarray(loglik[i]), want_ll, atol=2e-4, err_msg=f"pedestrian {i}: log-likelihoods")
        np.testing.assert_allclose(np.exp(np.asarray(log_post[i])), want_post, atol=2e-5, err_msg=f"pedestrian {i}: posterior")
        merged = want_post @ want_x
        spread = want_x - merged
        np.testing.assert_allclose(np.asarray(x_m[i]), merged, atol=2e-5, err_msg=f"pedestrian {i}: merged state")
        np.testing.assert_allclose(np.asarray(P_m[i]), want_P + (want_post[:, None] * spread).T @ spread, atol=2e-5,
                                   err_msg=f"pedestrian {i}: merged covariance")
