"""sfmnn simulate, animate, info, plot, plot-forces: synthetic data and crowds, and looking at them."""

import json
from pathlib import Path

from sfmnn.cli.common import emit, plural, positive_float, positive_int, progress
from sfmnn.errors import InputError


def cmd_simulate(args) -> None:
    from sfmnn.data.simulate import PAPER_SIMS, SimConfig, simulate
    from sfmnn.files import check_writable
    from sfmnn.world.scenes import make_scene

    crowd_only = [flag for flag, value in (("--layout", args.layout), ("--scene", args.scene_file), ("--peds", args.peds),
                                           ("--seconds", args.seconds), ("--size", args.size), ("--width", args.width),
                                           ("--length", args.length)) if value is not None]
    if args.scene == "crowd":
        return _simulate_crowd(args)
    if crowd_only:
        raise InputError(f"{', '.join(crowd_only)} belong to 'sfmnn simulate crowd', not to the {args.scene} scene")
    scene = make_scene(args.scene)
    cfg = SimConfig(sims=args.sims or PAPER_SIMS[args.scene], seed=args.seed, initial=args.initial)
    check_writable(args.out)
    update, close = progress(args, cfg.sims, f"simulate {args.scene}")
    try:
        dataset = simulate(scene, cfg, progress=update)
    finally:
        close()
    dataset.save(args.out)
    summary = dataset.summary() | {"path": str(args.out)}
    emit(args, summary, f"wrote {args.out}: {summary['sims']} runs of {args.scene}, {summary['samples']} samples")


def _simulate_crowd(args) -> None:
    from sfmnn.data.crowd import CrowdConfig, simulate_crowd
    from sfmnn.files import check_writable

    if args.sims is not None or args.initial != "random":
        raise InputError("--sims and --initial belong to the paper's scenes; a crowd takes --peds and --seconds")
    layout = _crowd_layout(args)
    peds = int(layout.flow_counts(args.peds or 100).sum())
    cfg = CrowdConfig(peds=peds, seconds=args.seconds or 20.0, seed=args.seed)
    check_writable(args.out)
    crowd = simulate_crowd(layout, cfg)
    crowd.save(args.out)
    left = crowd.arrived
    summary = {"path": str(args.out), "layout": layout.name, "peds": cfg.peds, "seconds": cfg.seconds, "seed": cfg.seed,
               "samples": int(crowd.positions.shape[0]), "reached_goal": left}
    emit(args, summary, f"wrote {args.out}: {plural(cfg.peds, 'walker')} in the {layout.name} for {cfg.seconds:g} s, "
                         f"{left} reached their goal")


def _crowd_layout(args):
    """The layout of `sfmnn simulate crowd`: a scene file (--scene, checked) or a built-in --layout at
    its --size / --width / --length, with the walkers checked to fit their start places."""
    from sfmnn.world.crowds import layout_size, make_layout

    sizing = [f for f, v in (("--size", args.size), ("--width", args.width), ("--length", args.length)) if v is not None]
    if args.scene_file is not None:
        from sfmnn.world.crowd_scene import read_scene

        if args.layout is not None:
            raise InputError("give --layout (a built-in) or --scene (a scene file), not both")
        if sizing:
            raise InputError(f"{', '.join(sizing)} resize a built-in --layout; a scene file's geometry is its own")
        layout = read_scene(args.scene_file)
        if layout.counts is not None and args.peds is not None:
            raise InputError(f"{args.scene_file} gives each flow's count ({int(sum(layout.counts))} walkers in all); drop --peds")
        problem = layout.fit_problem(args.peds or 100)
        if problem:
            raise InputError(f"{args.scene_file}: {problem}; at most {layout.most_walkers()} walkers fit: enlarge the spawn areas "
                             "or use fewer --peds")
        return layout
    if args.layout is None:
        raise InputError("sfmnn simulate crowd needs --layout (corridor, crossing, bottleneck or plaza) or --scene FILE")
    size = layout_size(args.layout, args.size, args.width, args.length)
    layout = make_layout(args.layout, **size)
    peds = args.peds or 100
    problem = layout.fit_problem(peds)
    if problem:
        hint = next((f"--size {s:g}" for s in [round(1 + 0.1 * i, 1) * (args.size or 1.0) for i in range(1, 91)]
                     if make_layout(args.layout, **layout_size(args.layout, s, args.width, args.length)).fit_problem(peds) is None),
                    "a larger --size")
        raise InputError(f"layout {args.layout}: {problem}; at most {layout.most_walkers()} walkers fit: use fewer --peds, "
                         f"or {hint} makes room for {peds}")
    return layout


def cmd_animate(args) -> None:
    from sfmnn.experiments.animation import animate, crowd_film, dataset_film, prediction_film
    from sfmnn.files import check_writable, file_kind

    if not args.path.is_file():
        raise InputError(f"{args.path}: no such file")
    kind = None if args.path.suffix.lower() == ".json" else file_kind(args.path)
    if kind == "crowd":
        from sfmnn.data.crowd import load_crowd

        film = crowd_film(load_crowd(args.path))
    elif kind == "dataset":
        from sfmnn.data.synthetic import load_dataset

        film = dataset_film(load_dataset(args.path), args.runs)
    elif args.path.suffix.lower() == ".json":
        try:
            data = json.loads(args.path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            raise InputError(f"{args.path}: not JSON") from None
        film = prediction_film(data, str(args.path))
    else:
        raise InputError(f"{args.path}: not a crowd, a dataset or a prediction (.json) file")
    check_writable(args.out)
    animate(film, args.out, fps=args.fps, every=args.every)
    frames = -(-film.positions.shape[0] // args.every)
    emit(args, {"path": str(args.out), "frames": frames}, f"wrote {args.out}: {plural(frames, 'frame')}")


def cmd_info(args) -> None:
    from sfmnn.files import file_kind

    if file_kind(args.path) == "crowd":
        from sfmnn.data.crowd import load_crowd

        summary = load_crowd(args.path).summary() | {"path": str(args.path)}
    else:
        from sfmnn.data.synthetic import load_dataset

        summary = load_dataset(args.path).summary() | {"path": str(args.path)}
    lines = [f"{k}: {v}" for k, v in summary.items()]
    emit(args, summary, "\n".join(lines))


def cmd_plot(args) -> None:
    from sfmnn.data.synthetic import load_dataset
    from sfmnn.experiments.plots import plot_dataset
    from sfmnn.files import check_writable

    dataset = load_dataset(args.path)
    check_writable(args.out)
    plot_dataset(dataset, args.out, runs=args.runs)
    emit(args, {"path": str(args.out), "runs": min(args.runs, dataset.sims)}, f"wrote {args.out}")


def cmd_plot_forces(args) -> None:
    from sfmnn.data.synthetic import load_dataset
    from sfmnn.experiments.plots import plot_forces
    from sfmnn.files import check_writable
    from sfmnn.learn.model import load_model

    model, dataset = load_model(args.model), load_dataset(args.data)
    if not 0 <= args.run < dataset.sims:
        raise InputError(f"--run {args.run} is out of range: {args.data} has runs 0..{dataset.sims - 1}")
    check_writable(args.out)
    plot_forces(model, dataset, args.run, args.out)
    emit(args, {"path": str(args.out), "run": args.run}, f"wrote {args.out}")


def add_commands(command) -> None:
    """simulate, animate, info, plot, plot-forces."""
    p = command("simulate", cmd_simulate, "simulate a synthetic dataset with the Social Force Model")
    p.add_argument("scene", choices=["open", "cross", "hallway", "crowd"],
                   help="open (Net1 data), cross (Net2 data), hallway (novel scene), or crowd (many walkers at once, --layout)")
    p.add_argument("--sims", type=positive_int, help="number of runs (default: 800 open, 1200 cross, 300 hallway)")
    p.add_argument("--layout", choices=["corridor", "crossing", "bottleneck", "plaza"],
                   help="crowd: corridor (two opposite flows), crossing (flows at 90 deg), bottleneck (a door), plaza (random goals)")
    p.add_argument("--scene", dest="scene_file", metavar="FILE", type=Path,
                   help="crowd: a scene file (.json or .toml: walkable area, obstacles, spawn and goal areas; docs/simulator.md)")
    p.add_argument("--size", type=positive_float, help="crowd: scale a built-in --layout's lengths by this factor (not the door)")
    p.add_argument("--width", type=positive_float, help="crowd: a built-in layout's width, m (corridor, crossing: the corridors')")
    p.add_argument("--length", type=positive_float,
                   help="crowd: a built-in layout's length, m (corridor; crossing: each arm; bottleneck, plaza: the square's side)")
    p.add_argument("--peds", type=positive_int, help="crowd: number of walkers (default 100; a scene file may give each flow's count)")
    p.add_argument("--seconds", type=positive_float, help="crowd: simulated time, s (default 20)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--initial", choices=["random", "walking"], default="random",
                   help="random: speed U[0, 1.5] m/s in a random direction (default); walking: already walking toward the goal at about v_d")
    p.add_argument("--out", type=Path, required=True, help="output dataset file (.safetensors)")

    p = command("animate", cmd_animate, "animate a crowd, a dataset's runs or a prediction (.json) as a GIF or MP4")
    p.add_argument("path", type=Path, help="a crowd file (sfmnn simulate crowd), a dataset (sfmnn simulate) or a prediction (sfmnn predict --out X.json)")
    p.add_argument("--out", type=Path, required=True, help="output .gif (or .mp4 where ffmpeg is installed)")
    p.add_argument("--fps", type=positive_float, default=10.0,
                   help="frames per second (default 10: real time for 0.1 s steps shown one by one; with --every N, N times faster)")
    p.add_argument("--every", type=positive_int, default=1, help="one frame per this many recorded steps (default 1)")
    p.add_argument("--runs", type=positive_int, default=20, help="a dataset: how many runs (default 20)")

    p = command("info", cmd_info, "describe a dataset or a crowd file")
    p.add_argument("path", type=Path, help="dataset file (sfmnn simulate) or crowd file (sfmnn simulate crowd)")

    p = command("plot", cmd_plot, "draw a dataset's scene and a sample of its trajectories")
    p.add_argument("path", type=Path, help="dataset file")
    p.add_argument("--out", type=Path, required=True, help="output PNG file")
    p.add_argument("--runs", type=positive_int, default=60, help="trajectories to draw (default 60)")

    p = command("plot-forces", cmd_plot_forces, "SFM forces against the network's for one run (paper Fig. 5/6)")
    p.add_argument("--model", type=Path, required=True, help="model file")
    p.add_argument("--data", type=Path, required=True, help="dataset file")
    p.add_argument("--run", type=int, default=0, help="run index (default 0)")
    p.add_argument("--out", type=Path, required=True, help="output PNG file")
