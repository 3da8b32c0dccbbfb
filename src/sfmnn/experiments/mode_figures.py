"""Figures of the mode columns on ETH/UCY: a few test windows per scene with the K modes drawn by
probability, and the reliability diagram of the top-1 probability (sfmnn.experiments.metrics)."""

from pathlib import Path

import numpy as np

from sfmnn.experiments.benchmark import LABELS, PAPER_ORDER
from sfmnn.experiments.metrics import top1_reliability
from sfmnn.experiments.mode_methods import MODE_COLUMNS
from sfmnn.experiments.plots import pyplot, save_figure

EXAMPLES = 4  # windows shown per scene
MOVING = 0.3  # m/s: an example walker's speed over its last observed step is at least this


def example_windows(observed: np.ndarray, dt: float, count: int = EXAMPLES, seed: int = 0) -> np.ndarray:
    """Indices of `count` windows drawn without replacement, seeded, among those whose walker moves
    (last observed step >= MOVING m/s): chosen blind to any prediction, not picked for looking good."""
    speed = np.linalg.norm(observed[:, -1] - observed[:, -2], axis=-1) / dt
    moving = np.flatnonzero(speed >= MOVING)
    pool = moving if len(moving) >= count else np.arange(len(observed))
    return np.sort(np.random.default_rng(seed).choice(pool, size=min(count, len(pool)), replace=False))


def plot_mode_examples(windows: dict, path: Path, title: str) -> Path:
    """One row per scene, one panel per window: the observed track (black), the truth (green) and every
    mode (blue, opacity proportional to its probability; the top one's probability printed).
    windows: {scene: (observed (n, T, 2), future (n, H, 2), mask (n, H), paths (n, K, H, 2), probs (n, K))}."""
    plt = pyplot()
    rows, cols = len(windows), max(len(w[0]) for w in windows.values())
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, 2.6 * rows), squeeze=False)
    for r, (scene, (observed, future, mask, paths, probs)) in enumerate(windows.items()):
        for c in range(cols):
            ax = axes[r, c]
            ax.set_xticks([])
            ax.set_yticks([])
            if c >= len(observed):
                ax.axis("off")
                continue
            top, last = probs[c].max(), observed[c, -1:]
            for k in np.argsort(probs[c]):  # the most probable drawn last, on top; every line starts at the last observation
                ax.plot(*np.concatenate([last, paths[c, k]]).T, color="tab:blue", lw=1.5,
                        alpha=min(1.0, float(0.08 + 0.92 * probs[c, k] / top)))
            ax.plot(*observed[c].T, "k.-", ms=3, lw=1)
            ax.plot(*np.concatenate([last, future[c][mask[c]]]).T, ".-", color="tab:green", ms=3, lw=1)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(f"top mode p = {top:.2f}", fontsize=8)
            if c == 0:
                ax.set_ylabel(LABELS.get(scene, scene))
    fig.suptitle(title + "\nblack: observed, green: truth, blue: modes (opacity = probability)", fontsize=9)
    return save_figure(fig, path)


def plot_reliability(tables: dict, path: Path, title: str) -> Path:
    """The top-1 probability against how often the top mode is the best one, per scene and pooled
    (a calibrated model lies on the diagonal). tables: {label: top1_reliability(...)}."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(4.2, 4.2))
    ax.plot([0, 1], [0, 1], color="grey", lw=1, ls="--", label="calibrated")
    for label, t in sorted(tables.items(), key=lambda item: item[0] != "pooled"):  # pooled first, under the scenes
        ok = t["count"] > 0
        pooled = label == "pooled"
        ax.plot(t["confidence"][ok], t["accuracy"][ok], "o-" if pooled else ".-", lw=2 if pooled else 1,
                color="black" if pooled else None, label=label, ms=5 if pooled else 3)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("top-1 probability (bin mean)")
    ax.set_ylabel("fraction where the top mode is the best")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    return save_figure(fig, path)


def mode_figures(answers: dict, protocol: str, out: Path) -> list[str]:
    """For each SFM-NN mode column with more than one mode (MODE_COLUMNS) in `answers` (what
    sfmnn.experiments.benchmark.evaluate_eth_ucy filled in), modes_<column>_<protocol>.png (EXAMPLES
    test windows per scene) and reliability_<column>_<protocol>.png (the test windows of all scenes);
    returns the file names written."""
    names, scenes = [], [s for s in PAPER_ORDER if s in answers]
    columns = [c for c in MODE_COLUMNS if MODE_COLUMNS[c].modes > 1 and scenes and all(c in answers[s] for s in scenes)]
    for column in columns:
        examples, tables, pooled = {}, {}, []
        for scene in scenes:
            w, dt = answers[scene]["windows"], answers[scene]["dt"]
            paths, probs = answers[scene][column]
            pick = example_windows(w.observed, dt)
            examples[scene] = (w.observed[pick], w.future[pick], w.mask[pick], paths[pick], probs[pick])
            tables[LABELS[scene]] = top1_reliability(paths, probs, w.future, w.mask)
            pooled.append((paths, probs, w.future, w.mask))
        stem = column.replace("SFM-NN ", "").replace("@", "").replace(" ", "_")
        tables["pooled"] = top1_reliability(*(np.concatenate(a) for a in zip(*pooled)))
        names.append(plot_mode_examples(examples, out / f"modes_{stem}_{protocol}.png",
                                        f"{column}, protocol {protocol}: {EXAMPLES} test windows per scene (seeded draw)").name)
        names.append(plot_reliability(tables, out / f"reliability_{stem}_{protocol}.png",
                                      f"{column}, protocol {protocol}: top-1 reliability").name)
    return names


__all__ = ["example_windows", "mode_figures", "plot_mode_examples", "plot_reliability"]
