"""sfmnn predict and sfmnn site: predictions from a tracker's file, a place's destinations."""

import sys
from pathlib import Path

from sfmnn.cli.common import emit, model_file, plural, points
from sfmnn.errors import InputError


def cmd_site(args) -> None:
    """sfmnn site learn: a place's destinations from a tracker's log (sfmnn.Site, docs/site.md)."""
    import numpy as np

    from sfmnn.files import check_writable
    from sfmnn.predict.predictions_io import read_histories
    from sfmnn.predict.site import Site

    check_writable(args.out)
    site = Site.load(args.site) if args.site else Site(time_scale=args.time_scale)
    units = {"time_unit": args.time_unit, "length_unit": args.length_unit}
    tracks = read_histories(args.input, history=None, frame_seconds=args.frame_seconds, **units)
    ends = np.nanmax(np.where(np.isfinite(tracks.times), tracks.times, -np.inf), axis=1)
    learned = sum(site.add_track(tracks.times[i], tracks.positions[i]) for i in np.argsort(ends, kind="stable"))
    site.save(args.out)
    d = site.destinations()
    text = (f"{len(tracks.ids)} tracks read, {learned} taught the site (the others travelled less than {site.config.min_travel:g} m); "
            f"{len(d.points)} destinations -> {args.out}")
    emit(args, {"tracks": int(len(tracks.ids)), "learned": int(learned), "out": str(args.out),
                 "destinations": [{"x": float(p[0]), "y": float(p[1]), "count": float(c), "spread_m": float(sp)}
                                  for p, c, sp in zip(d.points, d.counts, d.spread)]}, text)


def cmd_predict(args) -> None:
    from sfmnn.files import check_writable
    from sfmnn.learn.social import load_social
    from sfmnn.predict.predictions_io import json_text, read_histories, read_robot, robot_at, write_prediction
    from sfmnn.predict.predictor import Predictor

    to_stdout = str(args.out) == "-"
    if to_stdout and args.json:
        raise InputError("--out - writes the predictions as JSON to stdout: leave out --json (the summary then goes to stderr)")
    columns = _columns(args.columns)
    if columns and args.input.suffix.lower() != ".csv":
        raise InputError(f"--columns names CSV columns, but {args.input} is read as an ETH/UCY text file (name it *.csv)")
    social = None if args.social is None else load_social(args.social).law
    predictor = Predictor.from_file(model_file(args.model), social=social, robot_law=_robot_law(args.robot_law))
    if not to_stdout:
        check_writable(args.out)
    units = {"time_unit": args.time_unit, "length_unit": args.length_unit}  # the files' units, converted to s and m as read
    options = {"frame_seconds": args.frame_seconds, "history": args.history, "until": args.until} | units
    if columns:  # read_csv's option only (checked above)
        options["columns"] = columns
    histories = read_histories(args.input, **options)
    robot = None if args.robot is None else read_robot(args.robot, frame_seconds=args.frame_seconds, **units)
    goals = points(args.goals, "--goals")
    walls = None
    if args.walls:
        flat = points(args.walls, "--walls")
        if len(flat) % 2:
            raise InputError("--walls needs pairs of end points: 'x0,y0;x1,y1;...'")
        walls = flat.reshape(-1, 2, 2)
    if robot is not None:  # the robot's plan read at the prediction times t0 + step .. t0 + H step
        t0 = predictor.histories(histories.positions, times=histories.times).t0
        at = t0 + predictor.prediction_times(args.horizon, args.step)
        try:
            robot = robot_at(*robot, at, t0)
        except InputError as e:  # which file
            raise InputError(f"--robot {args.robot}: {e}") from None
    site = None
    if args.site is not None:
        from sfmnn.predict.site import Site

        site = Site.load(args.site)
    pred = predictor.predict(histories.positions, times=histories.times, walls=walls, goals=goals,
                             horizon=args.horizon, step=args.step, joint=args.joint, robot=robot,
                             robot_radius=args.robot_radius, site=site)
    counts = {s: int((pred.status == s).sum()) for s in sorted(set(pred.status.tolist()))}
    text = (f"{plural(len(histories), 'pedestrian')}, {plural(int(pred.positions.shape[1]), 'step')}"
            f" ({', '.join(f'{k} {v}' for k, v in counts.items())})")
    if to_stdout:
        sys.stdout.write(json_text(pred, histories.ids))
        if not args.quiet:
            print(f"predicted {text}", file=sys.stderr)
        return
    write_prediction(args.out, pred, histories.ids)
    emit(args, {"path": str(args.out), "pedestrians": len(histories), "steps": int(pred.positions.shape[1]),
                 "status": counts, "model": args.model}, f"wrote {args.out}: {text}")


def _robot_law(text: str | None):
    """'clearance_m=0.8,tau0_s=2' -> that RobotAvoidance (the defaults for the rest); None for none."""
    if not text:
        return None
    from dataclasses import fields

    from sfmnn.world.robot import RobotAvoidance

    names = [f.name for f in fields(RobotAvoidance)]
    values = {}
    for item in (i for i in text.split(",") if i.strip()):
        name, _, value = (x.strip() for x in item.partition("="))
        if name not in names:
            raise InputError(f"--robot-law: unknown number {name!r}; the law's are {', '.join(names)}")
        try:
            values[name] = float(value)
        except ValueError:
            raise InputError(f"--robot-law: {name} must be a number, got {value!r}") from None
    try:
        return RobotAvoidance(**values)
    except ValueError as e:
        raise InputError(f"--robot-law: {e}") from None


def _columns(text: str | None) -> dict[str, str] | None:
    """'id=track_id,t=timestamp' -> {"id": "track_id", "t": "timestamp"}."""
    if not text:
        return None
    pairs = [item.split("=") for item in text.split(",") if item.strip()]
    if not pairs or any(len(p) != 2 or not p[0].strip() or not p[1].strip() for p in pairs):
        raise InputError(f"--columns must look like 'id=track_id,t=timestamp,x=px,y=py', got {text!r}")
    return {ours.strip().lower(): theirs.strip() for ours, theirs in pairs}


def add_commands(command) -> None:
    """site, predict."""
    p = command("site", cmd_site, "learn a place's destinations from a tracker's log (for sfmnn predict --site)")
    p.add_argument("action", choices=["learn"], help="learn: read tracks, write a site file")
    p.add_argument("--input", type=Path, required=True, help="tracks: *.csv with a header t or frame, id, x, y; else ETH/UCY text (frame id x y)")
    p.add_argument("--out", type=Path, required=True, help="the site file to write (*.sfmnn)")
    p.add_argument("--site", type=Path, help="a site file to continue learning from (default: a new site)")
    p.add_argument("--time-scale", type=float, default=3600.0, help="s: destinations nobody uses fade on this time scale (default 3600)")
    p.add_argument("--time-unit", choices=["s", "ms", "us", "ns"], default="s", help="unit of the t column (default s)")
    p.add_argument("--length-unit", choices=["m", "cm", "mm"], default="m", help="unit of x and y (default m)")
    p.add_argument("--frame-seconds", type=float, default=0.04, help="s per frame number when the time column is frame (default 0.04)")

    p = command("predict", cmd_predict, "predict where pedestrians walk next, from a CSV (t|frame,id,x,y) or an ETH/UCY text file; "
                "the predictions are in m and s (the input's units: --time-unit, --length-unit)")
    p.add_argument("--model", default="net1", help="a shipped model (net1, net2, modes-3, modes-20) or a model file (default net1)")
    p.add_argument("--input", type=Path, required=True, help="histories: *.csv with a header t or frame, id, x, y; else ETH/UCY text (frame id x y)")
    p.add_argument("--out", type=Path, required=True, help="predictions: *.csv or *.json, or - for JSON on stdout")
    p.add_argument("--time-unit", choices=["s", "ms", "us", "ns"], default="s",
                   help="unit of the t columns of --input and --robot (default s); converted to s as read: the output is in s, "
                        "and --until, --history, --horizon, --step and --frame-seconds are in s")
    p.add_argument("--length-unit", choices=["m", "cm", "mm"], default="m",
                   help="unit of x, y in --input and --robot (default m); converted to m as read: the output is in m, "
                        "and --goals, --walls and --robot-radius are in m")
    p.add_argument("--frame-seconds", type=float, default=0.04,
                   help="s per frame number when the time column is `frame` (default 0.04, ETH/UCY's; 0.1 for 10 Hz)")
    p.add_argument("--history", type=float, default=3.2, help="s of each track kept before its last sample (default 3.2)")
    p.add_argument("--until", type=float, help="predict from this time (s) of the recording: later samples are ignored")
    p.add_argument("--columns", help="the CSV's own column names, e.g. 'id=track_id,t=timestamp,x=px,y=py'")
    p.add_argument("--horizon", type=float, default=4.8, help="s ahead (default 4.8)")
    p.add_argument("--step", type=float, default=0.1, help="s between predicted positions (default 0.1)")
    p.add_argument("--goals", help="candidate goals 'x,y;x,y' m (net2: per-goal paths and probabilities)")
    p.add_argument("--site", type=Path, help="a site file (sfmnn site learn): its destinations as goal hypotheses (net1)")
    p.add_argument("--walls", help="wall segments as end-point pairs 'x0,y0;x1,y1;...' m (net2)")
    p.add_argument("--joint", action="store_true", help="predict everyone together: each reacts to the others' predicted paths")
    p.add_argument("--robot", type=Path, help="the robot's planned path, CSV t,x,y (or frame,x,y) in the input's time base: "
                   "the pedestrians react to it")
    p.add_argument("--robot-radius", type=float, default=0.3, help="m, the robot's radius (default 0.3, a pedestrian's)")
    p.add_argument("--robot-law", help="the robot law's numbers, e.g. 'clearance_m=0.8,tau0_s=2' (sfmnn.world.robot.RobotAvoidance; "
                   "default: its defaults, docs/predictor.md)")
    p.add_argument("--social", type=Path, help="a social branch file (sfmnn train social) for --joint "
                   "(default: the shipped one, fitted on ETH/UCY)")
