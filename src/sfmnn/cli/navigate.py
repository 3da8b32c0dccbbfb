"""navigate: closed-loop navigation among people, every predictor in the same planner (issue 28)."""

import argparse
from pathlib import Path

from sfmnn.cli.common import emit, positive_float, positive_int, progress
from sfmnn.errors import InputError

NAVGROUND = ("circle", "circle-stop", "circle-wander", "cross", "corridor")
REPLAYS = ("replay-eth", "replay-hotel", "replay-univ", "replay-zara1", "replay-zara2")
CROWDS = ("crowd-corridor", "crowd-crossing", "crowd-bottleneck", "crowd-plaza")
SCENARIOS = NAVGROUND + REPLAYS + ("replay",) + CROWDS
HUMANS = ("orca", "hl", "sfm", "replay")
PREDICTORS = ("static", "cv", "cv-cov", "net1", "modes-3", "modes-3-robot", "oracle")  # sfmnn.navigate.predictors.NAMES (no jax at parse time)
MAX_PEOPLE_SIMULATED = 64  # people the predictors and the planner are compiled for in simulated scenarios


def _humans(args):
    """The scenario's Humans, after every check that needs no simulation (one line each)."""
    scenario = args.scenario
    replay = scenario == "replay" or scenario in REPLAYS
    humans = args.humans or ("replay" if replay else "orca" if scenario in NAVGROUND else None)
    if args.data is not None and scenario != "replay":
        raise InputError("--data FILE is for --scenario replay (the ETH/UCY scenes read --data-dir or $SFMNN_DATA_DIR)")
    if replay and humans != "replay":
        raise InputError(f"scenario {scenario} replays recorded people: --humans replay (or leave it out), not {humans}")
    if not replay and humans == "replay":
        raise InputError(f"--humans replay needs a replay scenario ({', '.join(REPLAYS)}, replay --data FILE), not {scenario}")
    if scenario in CROWDS and args.humans is not None:
        raise InputError(f"scenario {scenario}'s people are sfmnn's own crowd walkers: leave out --humans")
    if scenario == "replay":
        if args.data is None:
            raise InputError("--scenario replay needs --data FILE (ETH text, TrajNet++ .ndjson or an id,t,x,y CSV)")
        from sfmnn.navigate.replay import ReplayHumans

        return ReplayHumans.from_file(args.data, args.robot_speed), humans
    if scenario in REPLAYS:
        from sfmnn.data.download import resolve_data_dir
        from sfmnn.navigate.replay import ReplayHumans

        return ReplayHumans.eth_ucy(resolve_data_dir(args.data_dir), scenario.removeprefix("replay-"), args.robot_speed), humans
    try:
        if scenario in CROWDS:
            from sfmnn.navigate.crowd_humans import CrowdHumans

            return CrowdHumans(scenario.removeprefix("crowd-"), args.people, args.robot_visible, robot_speed=args.robot_speed), "sfmnn"
        from sfmnn.navigate.navground_humans import NavgroundHumans
    except ImportError:
        raise InputError("navground is not installed: pip install -e .[navigate]") from None
    return NavgroundHumans(scenario, humans, args.people, args.robot_visible, args.robot_speed), humans


def _max_people(humans, args) -> int:
    """How many people the predictors and the planner are compiled for."""
    recordings = getattr(humans, "recordings", None)
    if recordings:
        import numpy as np

        return max(int(np.isfinite(r.positions).all(-1).sum(1).max()) for r in recordings.values())
    return max(args.people + 1, min(MAX_PEOPLE_SIMULATED, 4 * args.people))


def cmd_navigate(args) -> None:
    from sfmnn.navigate.episodes import check_episode

    names = list(dict.fromkeys(args.predictor or PREDICTORS))
    if args.animate and args.out is None:
        raise InputError("--animate K writes its GIFs to --out DIR: give --out")
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        raise InputError(f"--out {args.out}: exists and is not a folder")
    humans, kind = _humans(args)
    for i in range(min(args.episodes, len(getattr(humans, "episodes", [None])))):
        check_episode(humans.reset(args.seed + i)[0])  # start or goal inside a wall: refused before anything runs
    results, runs_kept = _run(args, humans, names)
    scenario = args.scenario if args.scenario != "replay" else f"replay:{Path(args.data).name}"
    report = {"scenario": scenario, "humans": kind, "people": args.people, "robot_speed": args.robot_speed,
              "robot_visible": args.robot_visible, "seed": args.seed, "results": {scenario: results}}
    if args.out is not None:
        _write(args, report, runs_kept)
    emit(args, report, _table(scenario, results))


def _run(args, humans, names):
    """Every predictor over the same episodes: {name: summary}, and the first --animate runs of each."""
    import numpy as np

    from sfmnn.navigate.episodes import run_episode, warm_up
    from sfmnn.navigate.metrics import summarize
    from sfmnn.navigate.planner import Planner, Robot
    from sfmnn.navigate.predictors import make_predictor

    first, _ = humans.reset(args.seed)
    results, kept = {}, {}
    update, close = progress(args, args.episodes * len(names), "episodes", unit="episode")
    try:
        for name in names:
            planner = Planner(Robot(radius=first.robot_radius, max_speed=args.robot_speed))
            predictor = make_predictor(name, planner.config.horizon, planner.config.pred_step, first.robot_radius)
            planner.reset(first.walls)
            warm_up(predictor, planner, _max_people(humans, args))
            scores, cycles = [], []
            for i in range(args.episodes):
                run = run_episode(humans, predictor, planner, args.seed + i)
                scores.append(run.score)
                cycles.append(run.cycle_ms)
                if i < args.animate:
                    kept.setdefault(name, []).append(run)
                update()
            results[name] = summarize(scores, np.concatenate(cycles))
    finally:
        close()
    return results, kept


def _table(scenario: str, results: dict) -> str:
    from sfmnn.experiments.navigation_report import markdown_table

    return markdown_table(scenario, results)


def _write(args, report: dict, runs: dict) -> None:
    import json

    from sfmnn.experiments.navigation_report import animate_run, bar_chart, markdown_table
    from sfmnn.files import atomic_write

    args.out.mkdir(parents=True, exist_ok=True)
    scenario = report["scenario"]
    atomic_write(args.out / "navigate.json", (json.dumps(report, indent=1, sort_keys=True) + "\n").encode())
    atomic_write(args.out / "navigate.md", (markdown_table(scenario, report["results"][scenario]) + "\n").encode())
    bar_chart(scenario, report["results"][scenario], args.out / "navigate.png")
    for name, kept in runs.items():
        for i, run in enumerate(kept):
            animate_run(run, f"{scenario}, {name}, episode {i}", args.out / f"{name}-{i}.gif")


def add_commands(command) -> None:
    """navigate."""
    p = command("navigate", cmd_navigate, "closed-loop navigation among people: every predictor in the same planner")
    p.add_argument("--scenario", choices=SCENARIOS, required=True,
                   help="navground: circle (CrowdNav's circle crossing; circle-stop, circle-wander), cross, corridor; "
                        "replayed ETH/UCY test recordings: replay-eth, replay-hotel, replay-univ, replay-zara1, replay-zara2; "
                        "replay --data FILE (any recording sfmnn reads); sfmnn's crowds: crowd-corridor, crowd-crossing, "
                        "crowd-bottleneck, crowd-plaza")
    p.add_argument("--humans", choices=HUMANS, help="navground's behaviour: orca (default), hl, sfm; replay for the replays (default there)")
    p.add_argument("--predictor", choices=PREDICTORS, action="append", help="a predictor to compare (repeatable; default: all)")
    p.add_argument("--people", type=positive_int, default=5, help="humans in simulated scenarios (default 5)")
    p.add_argument("--robot-speed", type=positive_float, default=1.0, help="the robot's top speed, m/s (default 1.0)")
    p.add_argument("--episodes", type=positive_int, default=100, help="episodes per predictor (default 100)")
    p.add_argument("--seed", type=int, default=0, help="first episode's seed (episode i: seed + i; default 0)")
    p.add_argument("--robot-visible", action="store_true", help="simulated humans see the robot and react to it")
    p.add_argument("--out", type=Path, help="folder for navigate.json, navigate.md (the table), navigate.png (the chart) and GIFs")
    p.add_argument("--animate", type=_count, default=0, metavar="K", help="the first K episodes of each predictor as GIFs in --out")
    p.add_argument("--data", type=Path, help="replay: the recording (ETH text, TrajNet++ .ndjson, id,t,x,y CSV)")
    p.add_argument("--data-dir", help="the ETH/UCY folder for replay-* (default: $SFMNN_DATA_DIR)")


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value
