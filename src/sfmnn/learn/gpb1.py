"""One cycle of the GPB1 multiple-model filter (Bar-Shalom 2004), whatever the modes are: the goal
estimator's candidate goals (sfmnn.predict.goals) and a mode model's physical hypotheses
(sfmnn.learn.modes) both call it, with their own per-mode accelerations.

State x = [p_x, p_y, v_x, v_y] (m, m/s), measurement z = p. Mode j moves the pedestrian with its own
acceleration a_j (m/s^2), held constant over the step dt (exact kinematics: p += v dt + a dt^2/2,
v += a dt):

    x_j^- = F x + G a_j,   F = [[I, dt I], [0, I]],   G = [[dt^2/2 I], [dt I]]
    P^-   = F P F' + Q,    Q = sigma_a^2 g g' (x) I,  g = [dt^2/2, dt]   (discrete white acceleration)

Every mode starts from the merged estimate (x, P). Innovation nu_j = z - H x_j^-, S = H P^- H' + R (the
same for all modes, which differ only in the control input), Kalman update x_j = x_j^- + K nu_j (Joseph
form for P), log-likelihood log N(nu_j; 0, S), and the mode probabilities
mu_j ∝ L_j sum_i T[i, j] mu_i (T: Markov transition, rows = from; none: modes do not switch). The
merge: x = sum_j mu_j x_j, P = P_upd + sum_j mu_j (x_j - x)(x_j - x)'. Pure jax.numpy over N
pedestrians and M modes.
"""

import jax
import jax.numpy as jnp
import numpy as np


def motion_matrices(dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """F (4, 4), G (4, 2) and the process noise per unit sigma_a^2, g g' (x) I (4, 4), for a step of dt s."""
    I2 = np.eye(2)
    F = np.block([[I2, dt * I2], [0 * I2, I2]])
    G = np.vstack([dt * dt / 2 * I2, dt * I2])
    g = np.array([[dt * dt / 2], [dt]])
    return F, G, np.kron(g @ g.T, I2)


def _matmul(a, b):
    """a @ b over a batch of small matrices, as a broadcast product and sum: XLA's CPU backend runs a
    batch of 4x4 products as a batched dot, far slower than this fused loop (bench/gpb1.py)."""
    return jnp.sum(a[..., :, :, None] * b[..., None, :, :], axis=-2)


def update(x, P, log_mu, a, z, F, G, Q, R, log_T=None):
    """One observation z (N, 2) m: the per-mode updates from the merged x (N, 4), P (N, 4, 4) and log
    probabilities log_mu (N, M), with accelerations a (N, M, 2) m/s^2; F, G, Q (4, 4 or N, 4, 4), R (2, 2)
    as in the module docstring; log_T (M, M) the log transition (None: no switching).

    Returns (x_modes (N, M, 4), P_upd (N, 4, 4), log posterior (N, M), log-likelihood (N, M))."""
    x_pred = (x @ F.T)[:, None] + a @ G.T  # (N, M, 4)
    P_pred = F @ P @ F.T + Q
    S = P_pred[:, :2, :2] + R
    det = S[:, 0, 0] * S[:, 1, 1] - S[:, 0, 1] * S[:, 1, 0]
    S_inv = jnp.stack([jnp.stack([S[:, 1, 1], -S[:, 0, 1]], -1), jnp.stack([-S[:, 1, 0], S[:, 0, 0]], -1)], -2) / det[:, None, None]
    nu = z[:, None] - x_pred[..., :2]  # (N, M, 2)
    loglik = -0.5 * jnp.einsum("nmi,nij,nmj->nm", nu, S_inv, nu) - 0.5 * jnp.log((2 * jnp.pi) ** 2 * det)[:, None]
    K = _matmul(P_pred[:, :, :2], S_inv)  # (N, 4, 2)
    x_modes = x_pred + jnp.einsum("nij,nmj->nmi", K, nu)
    IKH = jnp.eye(4) - jnp.concatenate([K, jnp.zeros_like(K)], axis=-1)
    KT = jnp.swapaxes(K, -1, -2)
    P_upd = _matmul(_matmul(IKH, P_pred), jnp.swapaxes(IKH, -1, -2)) + _matmul(K @ R, KT)  # Joseph form
    prior = log_mu if log_T is None else jax.nn.logsumexp(log_mu[:, :, None] + log_T, axis=1)  # log sum_i mu_i T[i, j]
    return x_modes, P_upd, jax.nn.log_softmax(loglik + prior, axis=-1), loglik


def merge(mu, x_modes, P_upd):
    """The merged estimate (x (N, 4), P (N, 4, 4)) of the per-mode updates under probabilities mu (N, M)."""
    x = jnp.einsum("nm,nmi->ni", mu, x_modes)
    spread = x_modes - x[:, None]
    return x, P_upd + jnp.einsum("nm,nmi,nmj->nij", mu, spread, spread)


__all__ = ["merge", "motion_matrices", "update"]
