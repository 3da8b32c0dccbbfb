"""A site's destinations as the goal hypotheses of the GPB1 filter (issue 27, DESIGN 2.12).

For each walker, hypothesis j < K walks to destination g_j, and hypothesis K ("no known goal") is
today's prediction, the Predictor's own path (Net1: nearly constant velocity). A destination is a
hypothesis only where it can be one: at least `min_distance` m away and within `max_angle` of the
walker's heading (a walker does not turn round to a door behind it); a walker with none, or one that
stands, keeps today's path exactly, so a place without destinations costs nothing.

Goal dynamics: the heading relaxes toward the goal direction at the observed speed,
a_j = (|v| e_j - v) / tau, e_j the unit vector from the walker to g_j. Where it comes within `arrive`
m of g_j, or has g_j behind it, the walker has arrived and stops there (sgan-online ADE, one guess /
best of 3: 0.478 / 0.378 m, against 0.498 / 0.434 going straight on and 0.489 / 0.385 circling back
to the goal). This heading law beat Net2 with e_d toward each goal (0.498 against 0.503 m ADE, both
going straight on after arrival; docs/site.md): Net2, trained on synthetic walkers, brings their
desired speed and relaxation time, not the walker's.

Probabilities: sfmnn.learn.gpb1's cycle (the one the goal estimator and the mode models share) over
the last `obs_samples` observations `obs_dt` s apart, with a_j above for the goals and a = 0 for the
no-goal hypothesis; log-likelihoods divided by `temperature` (the observations, resampled, are not
independent), priors from the site's counts (`no_goal_prior` for the no-goal one). The answer
`positions` is the probability-weighted blend of the hypotheses' paths.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from sfmnn.errors import InputError
from sfmnn.learn import gpb1


@dataclass(frozen=True)
class SiteGoalConfig:
    """How a site's destinations become hypotheses (defaults chosen on the five ETH/UCY scenes' online protocol;
    leave-one-scene-out numbers in docs/site.md)."""

    tau: float = 3.0  # s: relaxation time of the heading toward the goal direction (the predicted paths)
    filter_tau: float = 0.4  # s: the same in the filter's hypotheses (short: a goal explains the heading itself, not a slow turn)
    no_goal_prior: float = 0.1  # prior probability of "no known goal" (today's path)
    count_power: float = 1.5  # goal j's prior is proportional to its count to this power (> 1 sharpens toward the most used)
    heading_kappa: float = 0.0  # concentration of the heading's evidence: goal j's prior is scaled by exp(kappa (cos angle_j - 1))
    max_angle: float = 120.0  # deg: destinations further than this from the heading are not hypotheses
    min_distance: float = 2.0  # m: destinations closer than this are not hypotheses (arrived)
    arrive: float = 0.5  # m: within this of its goal a path goes straight on
    obs_noise: float = 0.1  # m: the filter's measurement noise per axis
    accel_noise: float = 0.5  # m/s^2: its process noise per axis
    temperature: float = 1.0  # log-likelihoods are divided by this
    obs_dt: float = 0.4  # s between the observations the filter reads
    obs_samples: int = 8  # how many (the newest last)

    def __post_init__(self):
        for name in ("tau", "filter_tau", "arrive", "obs_noise", "temperature", "obs_dt", "max_angle"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InputError(f"site goals: {name} must be a finite number > 0, got {v!r}")
        if not (0 < self.no_goal_prior < 1):
            raise InputError(f"site goals: no_goal_prior must be in (0, 1), got {self.no_goal_prior!r}")
        if not (self.min_distance >= 0 and self.accel_noise >= 0):
            raise InputError("site goals: min_distance and accel_noise must be >= 0")
        if isinstance(self.obs_samples, bool) or not isinstance(self.obs_samples, int) or self.obs_samples < 3:
            raise InputError(f"site goals: obs_samples must be a whole number >= 3, got {self.obs_samples!r}")


def log_priors(goals: np.ndarray, counts: np.ndarray, velocity: np.ndarray, moving: np.ndarray, cfg: SiteGoalConfig) -> np.ndarray:
    """Log prior (N, K + 1) of each walker's hypotheses (-inf: not a hypothesis), the no-goal one last.
    goals (N, K, 2) m relative to each walker's position, counts (N, K) (0: no destination there),
    velocity (N, 2) m/s, moving (N,) bool."""
    goals = np.asarray(goals, np.float64)
    dist = np.hypot(goals[..., 0], goals[..., 1])
    speed = np.hypot(velocity[:, 0], velocity[:, 1])
    cos = np.einsum("nkc,nc->nk", goals, velocity) / np.maximum(dist * speed[:, None], 1e-12)
    ok = (counts > 0) & (dist >= cfg.min_distance) & (cos >= math.cos(math.radians(cfg.max_angle))) & moving[:, None]
    w = np.where(ok, counts, 0.0) ** cfg.count_power
    total = w.sum(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        goal_p = np.where(total > 0, (1 - cfg.no_goal_prior) * w / np.where(total > 0, total, 1.0), 0.0)
        goal_p = goal_p * np.exp(cfg.heading_kappa * (np.clip(cos, -1, 1) - 1))  # the heading as evidence ("keep straight": cos = 1)
        none_p = np.where(total[:, 0] > 0, cfg.no_goal_prior, 1.0)
        p = np.concatenate([goal_p, none_p[:, None]], axis=1)
        return np.log(p / p.sum(axis=1, keepdims=True))


def _goal_accel(p, v, goals, tau, arrive):
    """(a_j (N, K, 2) m/s^2, arrived (N, K, 1)) of each goal hypothesis at positions p (N, K or 1, 2),
    velocities v (N, K or 1, 2), for goals (N, K, 2): the heading relaxed toward each goal at the speed
    kept; arrived (a = 0) within `arrive` of it or once it is behind (passed)."""
    to = goals - p
    dist = jnp.sqrt(jnp.sum(to * to, axis=-1, keepdims=True))
    speed = jnp.sqrt(jnp.sum(v * v, axis=-1, keepdims=True))
    a = (speed * to / jnp.maximum(dist, 1e-9) - v) / tau
    arrived = (dist <= arrive) | (jnp.sum(to * v, axis=-1, keepdims=True) <= 0)
    return jnp.where(arrived, 0.0, a), arrived


@partial(jax.jit, static_argnames=("dt",))
def goal_probabilities(samples, goals, log_prior, dt: float, tau, arrive, obs_noise, accel_noise, temperature):
    """Posterior (N, K + 1) after the GPB1 filter (sfmnn.learn.gpb1) over samples (N, T, 2) m taken dt
    s apart (all finite), goals (N, K, 2) m in the same frame, from log_prior (N, K + 1) (-inf allowed,
    the last one finite)."""
    F, G, Q1 = (jnp.asarray(a, jnp.float32) for a in gpb1.motion_matrices(dt))
    R = obs_noise**2 * jnp.eye(2, dtype=jnp.float32)
    Q = accel_noise**2 * Q1
    z0, z1 = samples[:, 0], samples[:, 1]
    n = samples.shape[0]
    x = jnp.concatenate([z1, (z1 - z0) / dt], axis=-1)
    P0 = jnp.diag(jnp.array([1.0, 1.0, 2.0 / dt**2, 2.0 / dt**2], jnp.float32)) * obs_noise**2
    P = jnp.broadcast_to(P0, (n, 4, 4))
    log_mu = log_prior
    for k in range(2, samples.shape[1]):
        a_goal = _goal_accel(x[:, None, :2], x[:, None, 2:], goals, tau, arrive)[0]
        a = jnp.concatenate([a_goal, jnp.zeros_like(a_goal[:, :1])], axis=1)
        x_modes, P_upd, _, loglik = gpb1.update(x, P, log_mu, a, samples[:, k], F, G, Q, R)
        log_mu = jax.nn.log_softmax(loglik / temperature + log_mu, axis=-1)
        x, P = gpb1.merge(jnp.exp(log_mu), x_modes, P_upd)
    return jnp.exp(log_mu)


@partial(jax.jit, static_argnames=("steps", "dt"))
def goal_rollout(v0, goals, steps: int, dt: float, tau, arrive):
    """Paths (steps, 2, N * K) m at dt .. steps dt, pedestrian-major then goal, from position 0 and
    velocity v0 (N, 2) m/s toward goals (N, K, 2) m (the Predictor's rollout layout): the heading
    relaxed toward each goal, the speed kept, semi-implicit Euler (v += a dt, then p += v dt)."""
    n, k = goals.shape[:2]
    p = jnp.zeros((n, k, 2), jnp.float32)
    v = jnp.broadcast_to(v0[:, None], (n, k, 2)).astype(jnp.float32)

    def body(state, _):
        p, v, done = state
        a, arrived = _goal_accel(p, v, goals, tau, arrive)
        done = done | arrived  # arrived (or passed it): the walker stays there, the goal is not walked back to
        v = jnp.where(done, 0.0, v + a * dt)
        p = p + v * dt
        return (p, v, done), p

    _, path = jax.lax.scan(body, (p, v, jnp.zeros((n, k, 1), bool)), None, length=steps)  # (steps, N, K, 2)
    return jnp.transpose(path, (0, 3, 1, 2)).reshape(steps, 2, n * k)


__all__ = ["SiteGoalConfig", "goal_probabilities", "goal_rollout", "log_priors"]
