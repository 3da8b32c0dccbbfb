"""Figures (matplotlib, imported only when a figure is drawn, with the file-only Agg backend)."""

from pathlib import Path

import numpy as np

from sfmnn.files import atomic_write


def pyplot():
    """matplotlib.pyplot on the file-only Agg backend, imported on first use."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw_scene(ax, scene) -> None:
    """Walls as black segments and waypoint areas as shaded, labelled rectangles."""
    from matplotlib.patches import Rectangle

    for (x0, y0), (x1, y1) in scene.walls:
        ax.plot([x0, x1], [y0, y1], color="black", lw=2, solid_capstyle="round")
    for k, area in enumerate(scene.areas):
        (x0, y0), (x1, y1) = area.lo, area.hi
        role = "goal" if k in scene.goals else "start"
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, alpha=0.15, color="tab:green" if role == "goal" else "tab:blue"))
        ax.annotate(area.name, area.centroid, ha="center", va="center", fontsize=8)


def save_figure(fig, path) -> Path:
    """Render a figure to PNG bytes and write them atomically."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    pyplot().close(fig)
    return atomic_write(path, buf.getvalue())


def plot_dataset(dataset, path, runs: int = 60, seed: int = 0) -> Path:
    """The scene and a random sample of `runs` trajectories (start: dot, goal: cross)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 6))
    draw_scene(ax, dataset.scene)
    pick = np.random.default_rng(seed).permutation(dataset.sims)[: min(runs, dataset.sims)]
    colors = plt.cm.viridis(np.linspace(0, 1, len(pick)))
    for c, s in zip(colors, pick):
        p = dataset.positions[s, : dataset.length[s]]
        ax.plot(p[:, 0], p[:, 1], color=c, lw=0.8)
        ax.plot(*p[0], "o", color=c, ms=3)
        ax.plot(*dataset.goal[s], "x", color="tab:red", ms=6)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{dataset.scene.name}: {len(pick)} of {dataset.sims} runs (seed {dataset.seed})")
    return save_figure(fig, path)


def plot_forces(model, dataset, run: int, path) -> Path:
    """Paper Fig. 5/6: the run's trajectory, and SFM forces (dashed) against the network's (solid) over time.

    Forces are in the model's target units (m/s^2 per unit mass, or N).
    """
    from sfmnn.learn.features import array_samples

    plt = pyplot()
    n = int(dataset.length[run])
    nav = dataset.scene.navigator() if model.spec.kind == "net2" else None
    s = array_samples(dataset.positions[run : run + 1], dataset.length[run : run + 1], walls=dataset.scene.walls,
                      direction="goal" if nav is not None else "motion", nav=nav, goal=dataset.goal[run : run + 1])
    predicted = model.predict(s.x)
    accel = model.config.target == "accel"
    truth = (dataset.a_o + dataset.a_w if accel else dataset.f_o + dataset.f_w)[run, s.t]
    t = s.t * dataset.dt
    fig, (ax_path, ax_f) = plt.subplots(1, 2, figsize=(12, 5), gridspec_kw={"width_ratios": [1, 1.4]})
    draw_scene(ax_path, dataset.scene)
    p = dataset.positions[run, :n]
    ax_path.plot(p[:, 0], p[:, 1], color="black", lw=1.2, label="SFM trajectory")
    ax_path.plot(*p[0], "o", color="black")
    ax_path.plot(*dataset.goal[run], "x", color="tab:red", ms=8, label="goal")
    ax_path.set_aspect("equal")
    ax_path.set_xlabel("x (m)")
    ax_path.set_ylabel("y (m)")
    ax_path.legend(loc="best", fontsize=8)
    for k, (axis, color) in enumerate((("x", "tab:blue"), ("y", "tab:orange"))):
        ax_f.plot(t, truth[:, k], "--", color=color, label=f"SFM f_{axis}")
        ax_f.plot(t, predicted[:, k], "-", color=color, label=f"{model.spec.kind} f_{axis}")
    ax_f.set_xlabel("t (s)")
    ax_f.set_ylabel("force per unit mass (m/s²)" if accel else "force (N)")
    ax_f.legend(loc="best", fontsize=8)
    ax_f.grid(alpha=0.3)
    fig.suptitle(f"{dataset.scene.name} run {run}: SFM (dashed) vs {model.spec.kind} (solid)")
    return save_figure(fig, path)


def plot_open_loop(model, dataset, runs, path, steps: int | None = None) -> Path:
    """Paper Fig. 7: open-loop predictions (solid) from each run's first window, the observed part (thick,
    a dot where the prediction starts), against the simulated trajectories (dashed). Net2 walks toward
    each run's goal along the navigator's path."""
    from sfmnn.learn.features import WINDOW
    from sfmnn.predict.dynamics import HORIZON, rollout

    steps = HORIZON if steps is None else steps

    plt = pyplot()
    runs = [int(r) for r in runs if dataset.length[r] > WINDOW]
    windows = dataset.positions[runs, :WINDOW]
    net2 = model.spec.kind == "net2"
    scale = model.accel_scale
    predicted = np.asarray(rollout(model.spec, model.params, windows, steps=steps, accel_scale=scale,
                                   nav=dataset.scene.navigator() if net2 else None,
                                   goal=dataset.goal[runs] if net2 else None))
    fig, ax = plt.subplots(figsize=(6, 6))
    draw_scene(ax, dataset.scene)
    colors = plt.cm.tab10(np.arange(len(runs)) % 10)
    for c, window, r, pred in zip(colors, windows, runs, predicted):
        truth = dataset.positions[r, WINDOW - 1 : min(dataset.length[r], WINDOW + steps)]  # from the last observation on
        ax.plot(truth[:, 0], truth[:, 1], "--", color=c, lw=1)
        ax.plot(*np.vstack([window[-1:], pred]).T, "-", color=c, lw=1.5)
        ax.plot(*window.T, "-", color=c, lw=4, alpha=0.6, solid_capstyle="round", gid="observed")
        ax.plot(*window[-1], "o", color=c, ms=5)
    styles = (("observed (1 s)", {"lw": 4, "alpha": 0.6}), ("predicted", {"lw": 1.5}), ("simulated", {"lw": 1, "ls": "--"}))
    for label, style in styles:  # one legend entry per line style, in grey: the colours are the runs
        ax.plot([], [], color="dimgray", label=label, **style)
    ax.legend(loc="best", fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{model.spec.kind} open loop, {steps * dataset.dt:.1f} s predicted from the first 1 s observed (thick; dot: the last observation)",
                 fontsize=9)
    return save_figure(fig, path)


def robot_scenario() -> tuple[np.ndarray, np.ndarray]:
    """The figure's walkers and robot: histories (3, 10, 2) m at 0.1 s (one walking at the robot
    head-on, one crossing its path from the side, one far off) and the robot's plan (48, 2) m at 0.1 ..
    4.8 s, along -x at 1 m/s."""
    t = (np.arange(10) - 9) * 0.1
    walkers = np.stack([np.stack([-3.0 + 1.2 * t, 0.0 + 0 * t], -1),  # head-on: they meet after about 3 s
                        np.stack([0.5 + 0 * t, -3.5 + 1.1 * t], -1),  # from the side, on a collision course
                        np.stack([-4.0 + 0 * t, -4.0 + 1.0 * t], -1)])  # 4 m away all along
    times = np.arange(1, 49) * 0.1
    return walkers, np.stack([4.0 - 1.0 * times, 0.15 + 0 * times], -1)


def plot_robot_reaction(predictor, path, robot_radius: float = 0.4) -> Path:
    """`robot_scenario` predicted alone (dashed) and with the robot (solid), the robot's plan in grey
    with its position (and body, robot_radius m) every second; the pedestrians' positions at the same
    seconds as dots."""
    walkers, robot = robot_scenario()
    alone = predictor.predict(walkers, dt=0.1).positions
    around = predictor.predict(walkers, dt=0.1, robot=robot, robot_radius=robot_radius).positions
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 5))
    ax.plot(robot[:, 0], robot[:, 1], color="dimgray", lw=2, label="robot's plan")
    ax.plot(robot[9::10, 0], robot[9::10, 1], "s", color="dimgray", ms=7)
    for x, y in robot[9::10]:
        ax.add_patch(plt.Circle((x, y), robot_radius, color="dimgray", fill=False, lw=0.8, alpha=0.6))
    for i, colour in enumerate(("tab:blue", "tab:orange", "tab:green")):
        ax.plot(walkers[i, :, 0], walkers[i, :, 1], color=colour, lw=3, alpha=0.5)
        ax.plot(alone[i, :, 0], alone[i, :, 1], "--", color=colour, lw=1, label="alone" if i == 0 else None)
        ax.plot(around[i, :, 0], around[i, :, 1], color=colour, lw=1.5, label="with the robot" if i == 0 else None)
        ax.plot(around[i, 9::10, 0], around[i, 9::10, 1], "o", color=colour, ms=4)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="lower left", fontsize=8)
    ax.set_title(f"Predicted 4.8 s ahead around a robot of radius {robot_radius:g} m: markers every second", fontsize=10)
    return save_figure(fig, path)


def plot_lanes(positions: np.ndarray, direction: np.ndarray, length: float, width: float, times_s, dt: float, path) -> Path:
    """A periodic corridor's walkers (sfmnn.experiments.lanes) at the given times, one panel each:
    east-bound in blue, west-bound in orange, with the lane order parameter in the title."""
    from sfmnn.experiments.lanes import lane_order

    plt = pyplot()
    fig, axes = plt.subplots(len(times_s), 1, figsize=(8, 1.6 * len(times_s)), squeeze=False)
    for ax, t in zip(axes[:, 0], times_s):
        p = positions[int(round(t / dt))]
        for sign, colour, label in ((1, "tab:blue", "east"), (-1, "tab:orange", "west")):
            mine = direction == sign
            ax.plot(p[mine, 0], p[mine, 1], "o", color=colour, ms=4, label=label)
        ax.axhline(0.0, color="k", lw=2)
        ax.axhline(width, color="k", lw=2)
        ax.set_xlim(0, length)
        ax.set_ylim(-0.2, width + 0.2)
        ax.set_aspect("equal")
        ax.set_title(f"t = {t:.0f} s: lane order {lane_order(p[:, 1], direction):.2f}", fontsize=9)
    axes[0, 0].legend(loc="upper right", fontsize=7, ncol=2)
    axes[-1, 0].set_xlabel("x (m), periodic")
    fig.tight_layout()
    return save_figure(fig, path)
