"""The ETH/UCY benchmark table (paper Table I): every method on the five leave-one-out test scenes.

A method (the `Method` signature, shared with the TrajNet++ evaluation; docs/evaluation.md) is
method(observed, dt, scene) -> future: observed (N, 8, 2) m, the last 8 positions of N walkers, dt s
apart, oldest first; dt in s; scene, the ETH/UCY scene's name (so that leave-one-out models pick the one
trained without it; "trajnet" on TrajNet++ files). It returns the positions (N, 12, 2) m at dt, 2 dt,
..., 12 dt s after the last observation, or, with K modes, (paths (N, K, 12, 2) m, probabilities (N, K)),
finite everywhere (`check_answer`). A scene's value is the mean over its windows; the average is the
plain mean of the five scenes. The paper's own numbers are kept apart, as quoted reference columns.
"""

import csv
import io
from collections.abc import Callable
from pathlib import Path

import numpy as np

from sfmnn.data.eth_ucy import FUTURE_STEPS, OBS_STEPS, SCENES, scene_windows, step_seconds
from sfmnn.errors import InputError
from sfmnn.experiments.metrics import ade, fde, mode_scores, scene_mean
from sfmnn.experiments.per_scene import train_per_scene

Method = Callable[[np.ndarray, float, str], np.ndarray]  # (observed (N, 8, 2) m, dt s, scene) -> (N, 12, 2) m
UNITS = {"length": "m", "time": "s"}  # of every position, distance, dt and horizon in a result

LABELS = {"eth": "ETH", "hotel": "Hotel", "univ": "UCY", "zara1": "Zara1", "zara2": "Zara2"}
PAPER_ORDER = ("hotel", "eth", "univ", "zara1", "zara2")  # the row order of the paper's Table I

# Paper Table I, quoted: method -> scene -> (ADE, FDE) m; "average" as printed.
PAPER_TABLE = {
    "CV": {"hotel": (0.27, 0.51), "eth": (0.58, 1.15), "univ": (0.46, 1.02), "zara1": (0.34, 0.76), "zara2": (0.31, 0.69), "average": (0.39, 0.83)},
    "CA": {"hotel": (0.95, 2.41), "eth": (1.35, 3.29), "univ": (0.79, 2.03), "zara1": (0.59, 1.50), "zara2": (0.50, 1.30), "average": (0.84, 2.11)},
    "FF": {"hotel": (1.59, 3.12), "eth": (0.67, 1.32), "univ": (0.69, 1.38), "zara1": (0.39, 0.81), "zara2": (0.38, 0.77), "average": (0.74, 1.48)},
    "LSTM": {"hotel": (0.15, 0.33), "eth": (0.60, 1.31), "univ": (0.52, 1.25), "zara1": (0.43, 0.93), "zara2": (0.51, 1.09), "average": (0.44, 0.98)},
    "SFM-NN": {"hotel": (0.36, 0.82), "eth": (0.68, 1.63), "univ": (0.46, 1.12), "zara1": (0.35, 0.85), "zara2": (0.38, 0.95), "average": (0.45, 1.07)},
}


def evaluate_eth_ucy(
    data_dir, methods: dict[str, Method], protocol: str = "schoeller", eth_true_time: bool = False, scenes=SCENES,
    answers: dict | None = None, workers: int | None = None, log=None, progress=None,
) -> dict:
    """Score every method on every scene's test windows.

    A method returns predictions (N, 12, 2) m, or, with K modes, (paths (N, K, 12, 2) m, probabilities
    (N, K)): scored by sfmnn.experiments.metrics.mode_scores (ade and fde best of K, and top1_ade,
    top1_fde, top1_accuracy, nll, ece). Returns {"protocol", "eth_true_time", "units", "observed_steps",
    "horizon_steps", "dt_s": {scene: s}, "horizon_s": {scene: s}, "scenes": {scene: {method: {"ade",
    "fde", "n", ...}}}, "average": {method: {"ade", "fde", ...}}} with distances in m; an average is the
    plain mean of the scenes' values. answers: if given, filled with what the multi-mode methods
    answered, for figures: {scene: {"windows": the test Windows, "dt": s, method: (paths,
    probabilities)}}. Leave-one-out models (sfmnn.experiments.per_scene) are all trained first,
    `workers` at a time (default: one per core); log(message) hears of an interruption; progress(k)
    is told of k more (scene, method) pairs scored.
    """
    check_methods(methods)
    dts = {scene: step_seconds(scene, eth_true_time) for scene in scenes}
    result = {"protocol": protocol, "eth_true_time": eth_true_time, **about(dts), "scenes": {}, "average": {}}
    windows = {scene: scene_windows(data_dir, scene, "test", protocol) for scene in scenes}  # read all before predicting
    train_per_scene(methods, scenes, workers, log)
    for scene in scenes:
        w = windows[scene]
        dt = dts[scene]
        row = {}
        for name, predict in methods.items():
            answer = check_answer(name, f"scene {scene}", predict(w.observed, dt, scene), len(w.observed))
            if isinstance(answer, tuple):
                paths, probs = answer
                row[name] = mode_scores(paths, probs, w.future, w.mask) | {"n": int(len(w.observed))}
                if answers is not None:
                    answers.setdefault(scene, {"windows": w, "dt": dt})[name] = (paths, probs)
            else:
                row[name] = {
                    "ade": scene_mean(ade(answer, w.future, w.mask)),
                    "fde": scene_mean(fde(answer, w.future, w.mask)),
                    "n": int(len(w.observed)),
                }
            if progress is not None:
                progress(1)
        result["scenes"][scene] = row
    for name in methods:
        keys = [k for k in result["scenes"][scenes[0]][name] if k != "n"]
        result["average"][name] = {m: float(np.mean([result["scenes"][s][name][m] for s in scenes])) for m in keys}
    return result


def about(dts: dict[str, float]) -> dict:
    """What a result's numbers mean: units, window lengths and, per scene (or file), dt and horizon in s."""
    return {"units": dict(UNITS), "observed_steps": OBS_STEPS, "horizon_steps": FUTURE_STEPS,
            "dt_s": {k: float(dt) for k, dt in dts.items()}, "horizon_s": {k: horizon_seconds(dt) for k, dt in dts.items()}}


def horizon_seconds(dt: float, steps: int = FUTURE_STEPS) -> float:
    """steps x dt s, rounded to 1 ns (12 x 0.4 is 4.800000000000001 in floating point)."""
    return round(steps * float(dt), 9)


def check_methods(methods) -> None:
    """InputError unless methods is a non-empty {name: function(observed, dt, scene)}; run before any data is read."""
    if not isinstance(methods, dict) or not methods:
        raise InputError("methods must be a non-empty dict of name -> function(observed, dt, scene) (docs/evaluation.md)")
    for name, method in methods.items():
        if not isinstance(name, str) or not name:
            raise InputError(f"method names must be non-empty strings, got {name!r}")
        if not callable(method):
            raise InputError(f"method {name!r} is not a function: expected function(observed, dt, scene) returning the future positions")


def check_answer(name: str, where: str, answer, n: int, steps: int = FUTURE_STEPS):
    """A method's answer for n walkers as float arrays: positions (n, steps, 2) m, or (paths (n, K,
    steps, 2) m, probabilities (n, K)); else a one-line InputError naming the method and where."""
    expected = f"expected ({n}, {steps}, 2) positions in m (walkers x steps x (x, y)), or (paths ({n}, K, {steps}, 2), probabilities ({n}, K))"
    try:
        parts = tuple(np.asarray(a, np.float64) for a in answer) if isinstance(answer, tuple) else (np.asarray(answer, np.float64),)
    except (TypeError, ValueError):
        raise InputError(f"method {name!r} returned something that is not numbers on {where}: {expected}") from None
    if len(parts) == 2:
        paths, probs = parts
        if paths.ndim != 4 or paths.shape[0] != n or paths.shape[2:] != (steps, 2) or probs.shape != paths.shape[:2]:
            raise InputError(f"method {name!r} returned paths of shape {paths.shape} and probabilities of shape {probs.shape} "
                             f"on {where}: {expected}")
        if not (np.isfinite(probs).all() and (probs >= 0).all() and np.allclose(probs.sum(axis=1), 1.0, rtol=0.0, atol=1e-6)):
            raise InputError(f"method {name!r} returned probabilities that are not finite, non-negative and summing to 1 "
                             f"over the K modes on {where}")
    elif len(parts) == 1:
        paths = parts[0]
        if paths.shape != (n, steps, 2):
            raise InputError(f"method {name!r} returned shape {paths.shape} on {where}: {expected}")
    else:
        raise InputError(f"method {name!r} returned a tuple of {len(parts)} on {where}: {expected}")
    if not np.isfinite(paths).all():
        bad = int(np.argwhere(~np.isfinite(paths))[0, 0])
        raise InputError(f"method {name!r} returned NaN or infinite positions on {where} (in row {bad} of {n})")
    return parts if len(parts) == 2 else parts[0]


def check_eth_ucy(data_dir, protocol: str = "schoeller", scenes=SCENES, splits=("test", "train", "val")) -> dict:
    """Read every split of every scene (checking each file) and count its benchmark windows, before
    anything is trained. Returns {scene: {split: windows}}; InputError naming the scene and split
    that yields none (its tracks are all shorter than a window of the protocol)."""
    from sfmnn.data.eth_ucy import MIN_FUTURE_STEPS, OBS_STEPS

    counts = {scene: {} for scene in scenes}
    for split in splits:  # split by split: the test files, which every table reads, first
        for scene in scenes:
            n = len(scene_windows(data_dir, scene, split, protocol).observed)
            if n == 0:
                need = OBS_STEPS + MIN_FUTURE_STEPS[protocol]
                raise InputError(f"scene {scene}, split {split}: no benchmark windows under the {protocol} protocol "
                                 f"(every track has fewer than {need} consecutive steps)")
            counts[scene][split] = n
    return counts


def sample_path(path: np.ndarray, dt_path: float, times: np.ndarray) -> np.ndarray:
    """Positions of paths (N, S, 2) sampled every dt_path s (first sample at dt_path) at `times` (s),
    by linear interpolation; times beyond the path's end take its last sample. Returns (N, len(times), 2)."""
    u = np.clip(np.asarray(times) / dt_path - 1.0, 0.0, path.shape[1] - 1)
    left = np.minimum(np.floor(u).astype(int), max(path.shape[1] - 2, 0))
    w = (u - left)[None, :, None]
    right = np.minimum(left + 1, path.shape[1] - 1)
    return (1 - w) * path[:, left] + w * path[:, right]


def horizon_times(dt: float) -> np.ndarray:
    """The 12 scored future times k dt, s."""
    return dt * np.arange(1, FUTURE_STEPS + 1)


def markdown_table(result: dict, reference: bool = True) -> str:
    """The paper's Table I layout: ADE then FDE, scenes as rows, one column per method; the paper's
    quoted numbers follow as columns marked "(paper, quoted)"."""
    methods = list(result["average"])
    quoted = [m for m in PAPER_TABLE] if reference else []
    head = ["Metric", "Dataset"] + methods + [f"{m} (paper, quoted)" for m in quoted]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    scenes = [s for s in PAPER_ORDER if s in result["scenes"]]
    for k, metric in enumerate(("ade", "fde")):
        for scene in scenes + ["average"]:
            row = result["average"] if scene == "average" else result["scenes"][scene]
            label = "Average" if scene == "average" else LABELS[scene]
            cells = [f"{row[m][metric]:.2f}" for m in methods] + [f"{PAPER_TABLE[m][scene][k]:.2f}" for m in quoted]
            lines.append(f"| {metric.upper()} | {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def csv_table(result: dict) -> str:
    """One row per (scene, method): scene, method, ade, fde, n; then the averages (n empty)."""
    buf = io.StringIO()
    out = csv.writer(buf, lineterminator="\n")
    out.writerow(["protocol", "scene", "method", "ade_m", "fde_m", "windows"])
    for scene, row in result["scenes"].items():
        for method, v in row.items():
            out.writerow([result["protocol"], scene, method, f"{v['ade']:.4f}", f"{v['fde']:.4f}", v["n"]])
    for method, v in result["average"].items():
        out.writerow([result["protocol"], "average", method, f"{v['ade']:.4f}", f"{v['fde']:.4f}", ""])
    return buf.getvalue()


def write_tables(result: dict, out: Path) -> list[Path]:
    """Write table_<protocol>.md and .csv into out (atomically); returns their paths."""
    from sfmnn.files import atomic_write

    stem = out / f"table_{result['protocol']}"
    return [
        atomic_write(stem.with_suffix(".md"), markdown_table(result).encode()),
        atomic_write(stem.with_suffix(".csv"), csv_table(result).encode()),
    ]
