"""The TrajNet++ evaluation: every method on the scenes of TrajNet++ files, with its metrics.

Per scene (sfmnn.data.trajnet), the last PRED_LENGTH frames are the future and the frames before them
the observation (TrajNet++'s own scenes: 9 observed, 12 predicted, at 2.5 fps). A method (the ETH/UCY
table's interface, sfmnn.experiments.benchmark) gets the last OBS_STEPS observed positions of the
primary pedestrian and of every neighbour seen in all of them, at dt = 1 / fps (0.4 s if the file gives
no fps), and answers their 12 future positions (or K paths with probabilities).

Metrics, as trajnetplusplustools computes them (tested against it):
- ade, fde: the primary's average and final distance to its true future (m); for a multi-mode method
  the most probable mode's.
- col_i: % of scenes whose predicted primary comes within 2 x 0.1 m of a predicted neighbour
  (`collision`: on the frames both have, each step cut into 2 parts); col_ii: the same against the
  neighbours' true futures.
- topk_ade, topk_fde (multi-mode methods): the mode with the lowest ADE, and that mode's FDE.
"""

from __future__ import annotations

import numpy as np

from sfmnn.data.eth_ucy import OBS_STEPS
from sfmnn.data.trajnet import TrajnetScene
from sfmnn.errors import InputError
from sfmnn.experiments.benchmark import UNITS, Method, check_answer, check_methods, horizon_seconds

PRED_LENGTH = 12  # future frames of a TrajNet++ scene
PERSON_RADIUS = 0.1  # m, trajnetplusplustools' collision radius
INTER_PARTS = 2  # each step between frames cut into this many parts for the collision test
DEFAULT_DT = 0.4  # s per frame when a scene gives no fps (TrajNet++'s 2.5 fps)
PROTOCOL = "trajnet++"  # each scene's last PRED_LENGTH frames predicted from the OBS_STEPS before them, the primary scored


def collision(a: np.ndarray, b: np.ndarray, person_radius: float = PERSON_RADIUS, inter_parts: int = INTER_PARTS) -> bool:
    """Whether paths a and b (T, 2) m on the same frames (NaN: no position) come within 2 person_radius:
    on the frames both have, between each pair of consecutive ones, at inter_parts + 1 evenly spaced points."""
    both = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    a, b = a[both], b[both]
    if len(a) < 2:
        return False
    w = np.linspace(0.0, 1.0, inter_parts + 1)[None, :, None]
    pa = a[:-1, None] + w * (a[1:] - a[:-1])[:, None]  # (T - 1, parts + 1, 2)
    pb = b[:-1, None] + w * (b[1:] - b[:-1])[:, None]
    return bool(np.any(np.min(np.linalg.norm(pa - pb, axis=-1), axis=1) <= 2 * person_radius))


def _observed(scene: TrajnetScene, where: str) -> tuple[np.ndarray, np.ndarray, float]:
    """(observed (N, OBS_STEPS, 2) m of the primary and its fully observed neighbours, their columns, dt s)."""
    obs = len(scene.frames) - PRED_LENGTH
    if obs < OBS_STEPS:
        raise InputError(f"{where}: scene {scene.id} has {len(scene.frames)} frames; the evaluation needs at least "
                         f"{OBS_STEPS} observed and {PRED_LENGTH} future ones")
    window = scene.positions[obs - OBS_STEPS : obs]  # the scene's frames are the primary's: it is in every one
    columns = np.flatnonzero(np.isfinite(window).all(axis=(0, 2)))  # 0 (the primary) first
    dt = 1.0 / scene.fps if scene.fps else DEFAULT_DT
    return np.transpose(window[:, columns], (1, 0, 2)), columns, dt


def check_scenes(files: dict[str, list[TrajnetScene]]) -> dict:
    """Every scene's method input ({file: [(scene, observed, columns, dt)]}), or InputError naming the
    file and scene that cannot be evaluated: run before anything is trained."""
    return {name: [(s, *_observed(s, name)) for s in scenes] for name, scenes in files.items()}


def evaluate_trajnet(files: dict[str, list[TrajnetScene]], methods: dict[str, Method], progress=None) -> dict:
    """Score every method on every scene. Returns {"protocol", "units", "observed_steps", "horizon_steps",
    "dt_s": {file: [s, ...]}, "horizon_s": {file: [s, ...]} (the distinct values among its scenes), "files":
    {name: {method: metrics}}, "overall": {method: metrics over all scenes}}; metrics: ade, fde (m),
    col_i, col_ii (%), n (scenes), and for multi-mode methods topk_ade, topk_fde (m). progress(k) is
    told of k more scenes scored (one per scene and method)."""
    check_methods(methods)
    inputs = check_scenes(files)  # all checked before any method runs
    dts = {name: sorted({dt for *_, dt in scenes}) for name, scenes in inputs.items()}
    rows: dict[str, dict[str, list]] = {m: {} for m in methods}
    for name, scenes in inputs.items():
        for method, predict in methods.items():
            per = rows[method].setdefault(name, [])
            for scene, observed, columns, dt in scenes:
                per.append(_score(scene, columns, predict(observed, dt, "trajnet"), method, name))
                if progress is not None:
                    progress(1)
    result = {"protocol": PROTOCOL, "units": UNITS | {"col_i": "%", "col_ii": "%"}, "observed_steps": OBS_STEPS,
              "horizon_steps": PRED_LENGTH, "dt_s": dts, "horizon_s": {k: [horizon_seconds(dt, PRED_LENGTH) for dt in v] for k, v in dts.items()},
              "files": {}, "overall": {}}
    for method, by_file in rows.items():
        for name, scores in by_file.items():
            result["files"].setdefault(name, {})[method] = _summary(scores)
        result["overall"][method] = _summary([s for scores in by_file.values() for s in scores])
    return result


def _score(scene: TrajnetScene, columns: np.ndarray, answer, method: str, file: str) -> dict:
    obs = len(scene.frames) - PRED_LENGTH
    truth = scene.positions[obs:]  # (12, P, 2)
    n = len(columns)
    answer = check_answer(method, f"{file}, scene {scene.id}", answer, n, PRED_LENGTH)
    if isinstance(answer, tuple):
        paths, probs = answer
        best = paths[np.arange(n), np.argmax(probs, axis=1)]  # (N, 12, 2) the most probable
        errors = np.linalg.norm(paths[0] - truth[None, :, 0], axis=-1)  # (K, 12) the primary's modes
        k = int(np.argmin(errors.mean(axis=1)))
        extra = {"topk_ade": float(errors[k].mean()), "topk_fde": float(errors[k, -1])}
    else:
        best, extra = answer, {}
    error = np.linalg.norm(best[0] - truth[:, 0], axis=-1)
    col_i = any(collision(best[0], best[j]) for j in range(1, n))
    col_ii = any(collision(best[0], truth[:, j]) for j in range(1, truth.shape[1]))
    return {"ade": float(error.mean()), "fde": float(error[-1]), "col_i": col_i, "col_ii": col_ii} | extra


def _summary(scores: list[dict]) -> dict:
    out = {"ade": float(np.mean([s["ade"] for s in scores])), "fde": float(np.mean([s["fde"] for s in scores])),
           "col_i": 100.0 * float(np.mean([s["col_i"] for s in scores])), "col_ii": 100.0 * float(np.mean([s["col_ii"] for s in scores])),
           "n": len(scores)}
    if "topk_ade" in scores[0]:
        out |= {k: float(np.mean([s[k] for s in scores])) for k in ("topk_ade", "topk_fde")}
    return out


def markdown_table(result: dict) -> str:
    """One row per method: ADE, FDE, Col-I, Col-II over all scenes (and top-K where there are modes)."""
    lines = ["| method | ADE (m) | FDE (m) | Col-I (%) | Col-II (%) | top-K ADE / FDE (m) | scenes |", "|---|---|---|---|---|---|---|"]
    for method, m in result["overall"].items():
        topk = f"{m['topk_ade']:.2f} / {m['topk_fde']:.2f}" if "topk_ade" in m else ""
        lines.append(f"| {method} | {m['ade']:.2f} | {m['fde']:.2f} | {m['col_i']:.1f} | {m['col_ii']:.1f} | {topk} | {m['n']} |")
    return "\n".join(lines) + "\n"


__all__ = ["check_scenes", "collision", "evaluate_trajnet", "markdown_table"]
