"""Animations of walkers (`sfmnn animate`): a crowd file, a dataset's runs, or a prediction file, as a
GIF (matplotlib + pillow, always there) or an MP4 (where ffmpeg is installed).

Each frame shows the walls, every walker present as a dot (its body to scale for a crowd), a tail of
its last `tail_s` seconds fading out, and its goal as a cross; a crowd's walkers are coloured by
their flow, named in a legend (others: a colour per walker); for a prediction, the predicted path
ahead of each walker fades with time and the probable modes with their probability.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sfmnn.errors import InputError
from sfmnn.experiments.plots import pyplot


@dataclass(frozen=True)
class Film:
    """What to animate: positions (T, N, 2) m every dt s from t0 (NaN: absent), walls (W, 2, 2) m, goals
    (N, 2) m or None, body radii (N,) m or None (dots), and for a prediction paths ahead (N, K, H, 2) m
    with probabilities (N, K) drawn from frame 0 on, and the robot's positions (T, 2) m and radius m
    (None: no robot)."""

    positions: np.ndarray
    dt: float
    walls: np.ndarray
    goals: np.ndarray | None = None
    radius: np.ndarray | None = None
    ahead: np.ndarray | None = None
    ahead_probs: np.ndarray | None = None
    title: str = ""
    t0: float = 0.0  # s, the time of the first frame
    robot: np.ndarray | None = None
    robot_radius: float = 0.3
    groups: np.ndarray | None = None  # (N,) int: each walker's group (a crowd's flow), one colour each, in a legend
    group_names: tuple[str, ...] = ()


def animate(film: Film, out, fps: float = 10.0, every: int = 1, tail_s: float = 2.0) -> Path:
    """Write film to out (.gif or .mp4), one frame per `every` recorded steps, at `fps` frames per
    second; returns the path. The file appears complete or not at all."""
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise InputError(f"{out}: an animation is a .gif or an .mp4")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise InputError(f"{out}: an .mp4 needs ffmpeg, which is not installed here; write a .gif")
    from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter
    from matplotlib.collections import LineCollection

    plt = pyplot()
    p = film.positions
    extent = np.concatenate([p[np.isfinite(p).all(-1)].reshape(-1, 2), film.walls.reshape(-1, 2)] +
                            ([film.ahead[np.isfinite(film.ahead).all(-1)].reshape(-1, 2)] if film.ahead is not None else []) +
                            ([film.robot] if film.robot is not None else []))
    lo, hi = extent.min(axis=0) - 1.0, extent.max(axis=0) + 1.0
    fig, ax = plt.subplots(figsize=(6, 6 * min(2.0, max(0.4, (hi[1] - lo[1]) / max(hi[0] - lo[0], 1e-9)))))
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    for (x0, y0), (x1, y1) in film.walls:
        ax.plot([x0, x1], [y0, y1], color="black", lw=2, solid_capstyle="round")
    if film.goals is not None:
        ax.scatter(film.goals[:, 0], film.goals[:, 1], marker="x", s=12, color="tab:green", alpha=0.4)
    n = p.shape[1]
    colours = plt.get_cmap("tab10")((np.arange(n) if film.groups is None else np.asarray(film.groups)) % 10)
    handles = []
    if film.groups is not None:  # one legend entry per group that has walkers
        from matplotlib.lines import Line2D

        for g in np.unique(film.groups):
            name = film.group_names[g] if g < len(film.group_names) else f"group {g}"
            handles.append(Line2D([], [], ls="", marker="o", color=plt.get_cmap("tab10")(g % 10), label=name))
    fig.canvas.draw()  # lay the axes out, so that a metre's length on screen is known
    points_per_m = ax.get_window_extent().width / (hi[0] - lo[0]) * 72 / fig.dpi
    size = 8.0 if film.radius is None else (2 * film.radius * points_per_m) ** 2  # bodies to scale (marker area, points^2)
    dots = ax.scatter(np.full(n, np.nan), np.full(n, np.nan), s=size, c=colours, zorder=3)
    robot = None
    if film.robot is not None:  # its plan dashed, its body to scale
        ax.plot(film.robot[:, 0], film.robot[:, 1], ls="--", color="dimgray", lw=1)
        robot = ax.scatter([np.nan], [np.nan], s=(2 * film.robot_radius * points_per_m) ** 2, marker="s", color="dimgray",
                           zorder=3, label="robot")
        handles.append(robot)
    if handles:
        ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.8)
    tails = LineCollection([], linewidths=1.5, zorder=2)
    ax.add_collection(tails)
    if film.ahead is not None:  # the predicted paths, fading with time ahead
        for i in range(n):
            for k in range(film.ahead.shape[1]):
                path, prob = film.ahead[i, k], 1.0 if film.ahead_probs is None else film.ahead_probs[i, k]
                segs = np.stack([path[:-1], path[1:]], axis=1)
                fade = np.linspace(1.0, 0.1, len(segs))[:, None] * prob
                ax.add_collection(LineCollection(segs, colors=np.concatenate([np.tile(colours[i, :3], (len(segs), 1)), fade], 1),
                                                 linewidths=2))
    title = ax.set_title(film.title)
    tail = max(1, int(round(tail_s / film.dt)))
    shown = range(0, len(p), max(1, every))

    def frame(t):
        here = np.isfinite(p[t]).all(axis=1)
        dots.set_offsets(np.where(here[:, None], p[t], np.nan))
        segs, cols = [], []
        for i in np.flatnonzero(here):
            track = p[max(0, t - tail) : t + 1, i]
            track = track[np.isfinite(track).all(axis=1)]
            for j in range(len(track) - 1):
                segs.append(track[j : j + 2])
                cols.append((*colours[i, :3], 0.6 * (j + 1) / len(track)))
        tails.set_segments(segs)
        tails.set_colors(cols)
        title.set_text(f"{film.title}  t = {film.t0 + t * film.dt:.1f} s".strip())
        if robot is not None:
            robot.set_offsets(film.robot[min(t, len(film.robot) - 1)][None])
        return dots, tails, title

    anim = FuncAnimation(fig, frame, frames=list(shown), blit=False)
    writer = PillowWriter(fps=fps) if suffix == ".gif" else FFMpegWriter(fps=fps)
    partial = out.with_name(f".{out.stem}.tmp-{os.getpid()}{out.suffix}")  # hidden until complete
    try:
        anim.save(str(partial), writer=writer, dpi=80)
        os.replace(partial, out)
    finally:
        plt.close(fig)
        partial.unlink(missing_ok=True)
    return out


def crowd_film(crowd) -> Film:
    """A crowd (sfmnn.data.crowd.Crowd): every walker, its body and goal, the layout's walls; coloured by flow."""
    return Film(crowd.positions, crowd.dt, crowd.layout.walls, crowd.goal, crowd.radius, title=f"{crowd.layout.name}",
                groups=np.asarray(crowd.flow), group_names=tuple(f.label for f in crowd.layout.flows))


def dataset_film(dataset, runs: int = 20) -> Film:
    """The first `runs` runs of a simulated dataset side by side (each run alone in the scene)."""
    k = min(runs, dataset.positions.shape[0])
    return Film(np.swapaxes(dataset.positions[:k], 0, 1), dataset.dt, dataset.scene.walls, dataset.goal[:k],
                title=f"{dataset.scene.name}, {k} runs")


def prediction_film(data: dict, where: str = "prediction") -> Film:
    """A prediction file's JSON (sfmnn predict --out X.json): each pedestrian at its predicted positions,
    its path (or modes, by probability) ahead."""
    try:
        times = np.asarray(data["times"], float)
        peds = data["pedestrians"]
        pos = np.stack([np.asarray(pd["positions"], float).reshape(len(times), 2) for pd in peds], axis=1)
        alts = [pd.get("modes") or pd.get("goals") or [{"prob": 1.0, "positions": pd["positions"]}] for pd in peds]
        k = max(len(a) for a in alts)
        ahead = np.full((len(peds), k, len(times), 2), np.nan)
        probs = np.zeros((len(peds), k))
        for i, a in enumerate(alts):
            for j, alt in enumerate(a):
                ahead[i, j] = np.asarray(alt["positions"], float).reshape(len(times), 2)
                probs[i, j] = float(alt["prob"])
        robot = data.get("robot")
        robot_path = None if robot is None else np.asarray(robot["positions"], float).reshape(len(times), 2)
        radius = 0.3 if robot is None else float(robot["radius"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{where}: not a prediction file of sfmnn predict ({exc.__class__.__name__}: {exc})") from None
    if len(times) < 2:
        raise InputError(f"{where}: a prediction of fewer than 2 times cannot be animated")
    return Film(pos, float(times[1] - times[0]), np.zeros((0, 2, 2)), ahead=ahead, ahead_probs=probs, title="prediction",
                t0=float(times[0]), robot=robot_path, robot_radius=radius)


__all__ = ["Film", "animate", "crowd_film", "dataset_film", "prediction_film"]
