"""A prediction with a site's destinations as goal hypotheses (sfmnn.predict.site_goals) beside
today's path: K + 1 paths, their GPB1 probabilities, the probability-weighted blend as positions and
the mixture's covariance. Called by `Predictor.predict(..., site=)` (docs/site.md)."""

import numpy as np

from sfmnn.errors import InputError
from sfmnn.predict import site_goals
from sfmnn.predict.dynamics import Interaction
from sfmnn.predict.histories import STILL_, PreparedHistories
from sfmnn.predict.prediction import Prediction
from sfmnn.predict.readout import STATUS_NAMES, path_covariance, positions_at
from sfmnn.predict.site import Destinations, Site


def site_destinations(site, hist: PreparedHistories) -> Destinations:
    """Per-pedestrian destinations (points (N, K, 2) m, counts (N, K)) of a Site (`Site.destinations_for`
    each one's estimated position and velocity) or of given Destinations."""
    n = hist.origin.shape[0]
    if isinstance(site, Site):
        return site.destinations_for(hist.origin, hist.velocity)
    try:
        points, counts = np.asarray(site.points, np.float64), np.asarray(site.counts, np.float64)
    except (TypeError, ValueError):
        raise InputError("site destinations must be numbers: points (N, K, 2) m and counts (N, K)") from None
    if points.ndim != 3 or points.shape[0] != n or points.shape[2] != 2 or counts.shape != points.shape[:2]:
        raise InputError(f"site destinations must be points ({n}, K, 2) m and counts ({n}, K), got {points.shape} and {counts.shape}")
    if not (np.isfinite(points).all() and np.isfinite(counts).all() and (counts >= 0).all()):
        raise InputError("site destinations must be finite, with counts >= 0")
    return site._replace(points=points, counts=counts)


def predict_site(predictor, hist: PreparedHistories, dest: Destinations, base: np.ndarray, b: int, steps: int, H: int, step: float,
                 every: int, times_out: np.ndarray, inter: Interaction | None, extra: dict) -> Prediction:
    """`Predictor.predict(..., site=)` (`predictor`, a net1 model's): the Prediction with a site's
    destinations (N, K, 2) as hypotheses beside today's path base (H, 2, N)
    (sfmnn.predict.site_goals): K + 1 paths, their GPB1 probabilities, the blend as positions."""
    cfg = predictor.site_goals
    n, k = hist.origin.shape[0], dest.points.shape[1]
    kp = -(-k // 4) * 4  # goals padded (count 0) to a multiple of 4: few compiled shapes
    rel = np.zeros((n, kp, 2))
    counts = np.zeros((n, kp))
    rel[:, :k] = dest.points - hist.origin[:, None]
    counts[:, :k] = dest.counts
    moving = hist.status < STILL_
    log_prior = site_goals.log_priors(rel, counts, hist.velocity, moving, cfg)  # (N, Kp + 1)
    probs = np.exp(log_prior)
    if kp and inter is not None and inter.track is not None:
        raise InputError("site destinations and a robot's plan together are not supported yet: predict with one or the other")
    if kp:
        v0 = np.zeros((b, 2), np.float32)
        v0[:n] = hist.velocity
        goal = np.zeros((b, kp, 2), np.float32)
        goal[:n] = rel
        out = site_goals.goal_rollout(v0, goal, steps, float(predictor.dt), cfg.tau, cfg.arrive)  # dispatched: runs while the filter is set up
        samples = hist.grid.transpose(1, 0, 2)  # (N, obs_samples, 2) m relative to origin, at obs_dt
        informative = np.isfinite(samples).all(axis=(1, 2)) & np.isfinite(log_prior[:, :kp]).any(axis=1)
        if informative.any():
            pad = lambda a, fill=0.0: np.concatenate([a, np.full((b - n,) + a.shape[1:], fill, a.dtype)]) if b > n else a  # noqa: E731
            f32 = lambda a: np.asarray(pad(a), np.float32)  # noqa: E731  (numpy into the compiled call: no eager conversions)
            post = site_goals.goal_probabilities(
                f32(np.where(informative[:, None, None], samples, 0.0)), f32(rel),
                f32(np.where(informative[:, None], log_prior, np.log(1.0 / (kp + 1)))), float(cfg.obs_dt),
                cfg.filter_tau, cfg.arrive, cfg.obs_noise, cfg.accel_noise, cfg.temperature)
            post = np.asarray(post, np.float64)[:n]
            probs = np.where(informative[:, None], post, probs)
            probs /= probs.sum(axis=1, keepdims=True)
        flat = positions_at(np.asarray(out), hist, kp, H, step, every, predictor.dt).reshape(H, 2, n, kp)[:, :, :, :k]
        probs = np.concatenate([probs[:, :k], probs[:, kp:]], axis=1)  # the padded goals had probability 0
        flat = np.concatenate([flat, base[:, :, :, None]], axis=3).reshape(H, 2, n * (k + 1))
    else:
        flat = base
    m = k + 1
    paths = flat.reshape(H, 2, n, m).transpose(2, 3, 0, 1)  # (N, M, H, 2), a view
    blend = np.einsum("nm,nmhc->nhc", probs, paths) if k else base.transpose(2, 0, 1)
    noise = predictor.motion_noise

    def uncertainty():  # the mixture's second moment: each path's covariance plus its spread around the blend
        per_path = path_covariance(flat, hist, times_out, noise, m).reshape(n, m, H, 2, 2)
        d = paths - blend[:, None]
        return (np.einsum("nm,nmhij->nhij", probs, per_path + d[..., :, None] * d[..., None, :]), per_path, None)

    return Prediction(blend, times_out, hist.t0, STATUS_NAMES[hist.status], paths, probs, noise, uncertainty, **extra)


__all__ = ["predict_site", "site_destinations"]
