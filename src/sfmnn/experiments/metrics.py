"""Displacement errors of predicted trajectories: ADE (the paper's "MDE") and FDE.

Per window: ADE is the mean Euclidean distance over the scored future steps, FDE the distance at
the last scored step. A scene's value is the mean over its windows (``scene_mean``); a benchmark
average is the plain mean of the scene values. Unscored steps (mask False) may hold anything,
NaN included: they never enter a result.
"""

from __future__ import annotations

import numpy as np

from sfmnn.errors import InputError


def _checked(predicted: np.ndarray, truth: np.ndarray, mask: np.ndarray | None, multimodal: bool):
    """Validate shapes and scored values. Returns (predicted, truth, mask) as arrays."""
    predicted, truth = np.asarray(predicted, dtype=float), np.asarray(truth, dtype=float)
    expected = "(N, K, H, 2)" if multimodal else "(N, H, 2)"
    if predicted.ndim != (4 if multimodal else 3) or predicted.shape[-1] != 2:
        raise InputError(f"predicted must have shape {expected}, got {predicted.shape}")
    modes_removed = predicted.shape[:1] + predicted.shape[2:] if multimodal else predicted.shape
    if truth.shape != modes_removed:
        raise InputError(f"truth must have shape {modes_removed} to match predicted, got {truth.shape}")
    mask = np.ones(truth.shape[:2], bool) if mask is None else np.asarray(mask)
    if mask.shape != truth.shape[:2] or mask.dtype != bool:
        raise InputError(f"mask must be a bool array of shape {truth.shape[:2]},"
                         f" got {mask.dtype} {mask.shape}")
    scored = mask.any(axis=1)
    if not scored.all():
        raise InputError(f"every window needs a scored step; window {int(np.argmin(scored))} has none")
    mode_mask = mask[:, None] if multimodal else mask
    scored_predicted = np.where(mode_mask[..., None], predicted, 0.0)
    if not (np.isfinite(truth[mask]).all() and np.isfinite(scored_predicted).all()):
        raise InputError("predicted and truth must be finite at every scored step")
    return predicted, truth, mask


def _distances(predicted: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Euclidean distances (..., H) m, zero at unscored steps; truth/mask broadcast against predicted."""
    gap = np.where(mask[..., None], predicted - truth, 0.0)
    return np.linalg.norm(gap, axis=-1)


def _ade(distances: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return distances.sum(axis=-1) / mask.sum(axis=-1)


def _fde(distances: np.ndarray, mask: np.ndarray) -> np.ndarray:
    last = mask.shape[-1] - 1 - np.argmax(mask[..., ::-1], axis=-1)  # index of the last scored step
    return np.take_along_axis(distances, last[..., None], axis=-1)[..., 0]


def ade(predicted: np.ndarray, truth: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Average displacement error per window, m: (N,).

    predicted, truth: (N, H, 2) positions, m. mask: (N, H) bool, True at scored steps (default all).
    """
    predicted, truth, mask = _checked(predicted, truth, mask, multimodal=False)
    return _ade(_distances(predicted, truth, mask), mask)


def fde(predicted: np.ndarray, truth: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Final displacement error per window (distance at the last scored step), m: (N,).

    predicted, truth: (N, H, 2) positions, m. mask: (N, H) bool, True at scored steps (default all).
    """
    predicted, truth, mask = _checked(predicted, truth, mask, multimodal=False)
    return _fde(_distances(predicted, truth, mask), mask)


def scene_mean(per_window: np.ndarray) -> float:
    """A scene's value: the mean of per-window errors (N,), m."""
    per_window = np.asarray(per_window, dtype=float)
    if per_window.ndim != 1 or len(per_window) == 0:
        raise InputError(f"per_window must be a non-empty (N,) array, got shape {per_window.shape}")
    return float(per_window.mean())


def _per_mode(
    predicted: np.ndarray, truth: np.ndarray, mask: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """ADE and FDE of every mode: two (N, K) arrays, m."""
    predicted, truth, mask = _checked(predicted, truth, mask, multimodal=True)
    distances = _distances(predicted, truth[:, None], mask[:, None])
    return _ade(distances, mask[:, None]), _fde(distances, mask[:, None])


def best_of_k(
    predicted: np.ndarray, truth: np.ndarray, mask: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Best-of-K (minADE, minFDE) per window, m: two (N,) arrays.

    predicted: (N, K, H, 2) K candidate trajectories, m; truth: (N, H, 2) m; mask: (N, H) bool.
    Each metric takes its own best mode (as Social-GAN and Schoeller et al. 2020 do).
    """
    ade_k, fde_k = _per_mode(predicted, truth, mask)
    return ade_k.min(axis=1), fde_k.min(axis=1)


def probability_weighted(
    predicted: np.ndarray, probabilities: np.ndarray, truth: np.ndarray, mask: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Probability-weighted (ADE, FDE) per window, sum_k p_k * error_k, m: two (N,) arrays.

    predicted: (N, K, H, 2) m; probabilities: (N, K), non-negative, each row summing to 1;
    truth: (N, H, 2) m; mask: (N, H) bool.
    """
    probabilities = np.asarray(probabilities, dtype=float)
    expected = np.shape(predicted)[:2]
    if probabilities.shape != expected:
        raise InputError(f"probabilities must have shape {expected}, got {probabilities.shape}")
    if not (np.isfinite(probabilities).all() and (probabilities >= 0).all()):
        raise InputError("probabilities must be finite and non-negative")
    if not np.allclose(probabilities.sum(axis=1), 1.0, rtol=0.0, atol=1e-6):
        raise InputError("probabilities must sum to 1 over the K modes of each window")
    ade_k, fde_k = _per_mode(predicted, truth, mask)
    return (probabilities * ade_k).sum(axis=1), (probabilities * fde_k).sum(axis=1)


def mode_scores(
    predicted: np.ndarray, probabilities: np.ndarray, truth: np.ndarray, mask: np.ndarray | None = None, bins: int = 10
) -> dict[str, float]:
    """A multi-mode prediction scored the ways the benchmark reports (means over the N windows):

    ade, fde: best of K, each metric its own best mode (Social-GAN, Trajectron++); top1_ade, top1_fde:
    the most probable mode alone; top1_accuracy: how often the most probable mode is the one best in
    ADE; nll: the mean negative log probability of the mode best in ADE (log K for uniform
    probabilities); ece: expected calibration error of the top-1 probability as a confidence that the
    top mode is that best one, over `bins` equal-width bins (Guo et al. 2017).

    predicted: (N, K, H, 2) m; probabilities: (N, K), rows summing to 1; truth (N, H, 2) m; mask (N, H).
    """
    probabilities = np.asarray(probabilities, dtype=float)
    if probabilities.shape != np.shape(predicted)[:2]:
        raise InputError(f"probabilities must have shape {np.shape(predicted)[:2]}, got {probabilities.shape}")
    if not (np.isfinite(probabilities).all() and (probabilities >= 0).all()
            and np.allclose(probabilities.sum(axis=1), 1.0, rtol=0.0, atol=1e-6)):
        raise InputError("probabilities must be finite, non-negative and sum to 1 over the K modes of each window")
    ade_k, fde_k = _per_mode(predicted, truth, mask)
    rows, top, best, table = _top1(probabilities, ade_k, bins)
    ece = float(np.nansum(np.abs(table["accuracy"] - table["confidence"]) * table["count"]) / len(rows))
    return {"ade": float(ade_k.min(axis=1).mean()), "fde": float(fde_k.min(axis=1).mean()),
            "top1_ade": float(ade_k[rows, top].mean()), "top1_fde": float(fde_k[rows, top].mean()),
            "top1_accuracy": float((top == best).mean()),
            "nll": float(-np.log(np.maximum(probabilities[rows, best], 1e-300)).mean()), "ece": ece}


def top1_reliability(predicted: np.ndarray, probabilities: np.ndarray, truth: np.ndarray, mask: np.ndarray | None = None,
                     bins: int = 10) -> dict[str, np.ndarray]:
    """The reliability diagram behind `mode_scores`' ece: per equal-width bin of the top-1 probability,
    the mean probability ("confidence"), how often the top mode is the one best in ADE ("accuracy";
    NaN where the bin is empty) and the number of windows ("count"), each (bins,)."""
    return _top1(np.asarray(probabilities, float), _per_mode(predicted, truth, mask)[0], bins)[3]


def _top1(probabilities: np.ndarray, ade_k: np.ndarray, bins: int):
    """(rows, the most probable mode (N,), the mode best in ADE (N,), the reliability bins of the top-1
    probability as `top1_reliability` returns them)."""
    rows = np.arange(len(ade_k))
    top, best = np.argmax(probabilities, axis=1), np.argmin(ade_k, axis=1)
    confidence, correct = probabilities[rows, top], top == best
    which = np.minimum((confidence * bins).astype(int), bins - 1)
    count = np.bincount(which, minlength=bins).astype(float)
    with np.errstate(invalid="ignore"):
        table = {"confidence": np.bincount(which, confidence, bins) / count, "accuracy": np.bincount(which, correct.astype(float), bins) / count,
                 "count": count}
    return rows, top, best, table
