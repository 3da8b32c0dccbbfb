"""sfmnn evaluate, calibrate, goals, reproduce: the benchmarks and the paper's pipeline."""

import json
import sys
from pathlib import Path

from sfmnn.cli.common import emit, model_file, positive_int, progress
from sfmnn.errors import InputError


def _evaluate_trajnet(args) -> None:
    from sfmnn.data.trajnet import read_trajnet
    from sfmnn.experiments.learned_baselines import FitConfig
    from sfmnn.experiments.table_methods import TableConfig, predictor_method, predictor_modes_method, table_methods
    from sfmnn.experiments.trajnet import check_scenes, evaluate_trajnet, markdown_table
    from sfmnn.files import check_writable
    from sfmnn.learn.model import load_model
    from sfmnn.learn.recipes import build
    from sfmnn.learn.social import load_social
    from sfmnn.predict.predictor import Predictor

    if args.data is None:
        raise InputError("sfmnn evaluate trajnet needs --data FILE_OR_DIR (TrajNet++ .ndjson)")
    foreign = [flag for flag, given in (("--data-dir", args.data_dir), ("--paper-model", args.paper_model), ("--eth-true-time", args.eth_true_time),
                                        ("--still-speed", args.still_speed is not None)) if given]
    if foreign:
        raise InputError(f"{', '.join(foreign)}: for sfmnn evaluate eth-ucy, not trajnet")
    if args.social is not None and not args.joint:
        raise InputError("--social is the law of the joint columns: pass --joint with it")
    law = None if args.social is None else load_social(args.social).law  # checked before anything is read or trained
    files = read_trajnet(args.data)  # read and check every file and scene before training anything
    check_scenes(files)
    if args.out:
        check_writable(args.out / "trajnet.json")
    if args.learned not in ("both", "synthetic", "none"):
        raise InputError("--learned for trajnet: synthetic (the default) or none; the leave-one-out baselines are trained per ETH/UCY scene")
    say = None if args.quiet or args.json else (lambda msg: print(msg, file=sys.stderr, flush=True))
    models = {f"SFM-NN {path.stem}": Predictor(load_model(path, expect="net1")) for path in args.model or ()}
    if not models:
        if say:
            say("training SFM-NN paper (recipe net1-paper) and SFM-NN default (recipe net1)")
        models = {"SFM-NN paper": build("net1-paper"), "SFM-NN default": Predictor(build("net1"))}
    cfg = TableConfig(learned=() if args.learned == "none" else ("synthetic",), fit=FitConfig(epochs=args.baseline_epochs))
    methods = table_methods(None, models, cfg, cache=args.cache or (args.out / "models" if args.out else None), log=say)
    if args.joint:  # beside each Predictor column, the same network predicting every scene's pedestrians together
        methods |= {f"{name} joint": predictor_method(Predictor(p.model, social=law), joint=True)
                    for name, p in models.items() if isinstance(p, Predictor)}
    if args.modes:
        methods |= {f"SFM-NN {name}": predictor_modes_method(Predictor.from_pretrained(name)) for name in ("modes-3", "modes-20")}
    update, close = progress(args, len(methods) * sum(len(scenes) for scenes in files.values()), "evaluate trajnet",
                              unit="scene", on_first_update=True)
    try:
        result = evaluate_trajnet(files, methods, progress=update)
    finally:
        close()
    table = markdown_table(result)
    if args.out:
        from sfmnn.files import atomic_write

        atomic_write(args.out / "trajnet.md", table.encode())
        atomic_write(args.out / "trajnet.json", json.dumps(result, indent=1).encode())
    emit(args, result, table)


def _evaluate_trajnet_online(args) -> None:
    """sfmnn evaluate trajnet --online: each file replayed causally with site destinations (docs/site.md)."""
    from sfmnn.data.trajnet import read_trajnet, read_trajnet_rows
    from sfmnn.experiments.online import evaluate_online_trajnet, markdown_online
    from sfmnn.experiments.trajnet import check_scenes
    from sfmnn.files import atomic_write, check_writable
    from sfmnn.learn.model import load_model
    from sfmnn.predict.predictor import Predictor

    if args.data is None:
        raise InputError("sfmnn evaluate trajnet --online needs --data FILE_OR_DIR (TrajNet++ .ndjson)")
    foreign = [flag for flag, given in (("--data-dir", args.data_dir), ("--paper-model", args.paper_model), ("--eth-true-time", args.eth_true_time),
                                        ("--joint", args.joint), ("--social", args.social)) if given]
    if foreign:
        raise InputError(f"{', '.join(foreign)}: not for the online protocol")
    if args.model and len(args.model) > 1:
        raise InputError("the online protocol scores one net1 model: give --model once")
    files = read_trajnet(args.data)
    check_scenes(files)
    if args.out:
        check_writable(args.out / "table_trajnet-online.json")
    model = load_model(args.model[0], expect="net1") if args.model else None
    options = {} if args.still_speed is None else {"still_speed": args.still_speed}
    predictor = Predictor(model, **options) if model is not None else Predictor.from_pretrained("net1", **options)
    say = None if args.quiet or args.json else (lambda msg: print(msg, file=sys.stderr, flush=True))
    result = evaluate_online_trajnet(files, read_trajnet_rows(args.data), predictor, log=say)
    text = markdown_online(result)
    if args.out:
        atomic_write(args.out / "table_trajnet-online.md", text.encode())
        atomic_write(args.out / "table_trajnet-online.json", json.dumps(result, sort_keys=True, indent=1).encode())
    emit(args, result, text)


def cmd_evaluate(args) -> None:
    if args.benchmark == "trajnet" and args.protocol in ("online", "sgan-online"):
        raise InputError(f"--protocol {args.protocol} is for sfmnn evaluate eth-ucy; TrajNet++ files take --online")
    if args.benchmark == "trajnet":
        return _evaluate_trajnet_online(args) if args.online else _evaluate_trajnet(args)
    if args.online:
        raise InputError("--online is for sfmnn evaluate trajnet; ETH/UCY takes --protocol online or sgan-online")
    if args.data is not None:
        raise InputError("--data is for sfmnn evaluate trajnet; ETH/UCY takes --data-dir")
    if args.joint or args.social is not None:
        raise InputError("--joint and --social are for sfmnn evaluate trajnet (the ETH/UCY table predicts each window alone)")
    if args.protocol in ("online", "sgan-online"):
        return _evaluate_online(args)
    if args.still_speed is not None:
        raise InputError("--still-speed is for the online protocols (--protocol online or sgan-online)")
    from sfmnn.data.download import resolve_data_dir
    from sfmnn.data.eth_ucy import SCENES
    from sfmnn.experiments.benchmark import PAPER_TABLE, check_eth_ucy, evaluate_eth_ucy, markdown_table, write_tables
    from sfmnn.experiments.learned_baselines import FitConfig
    from sfmnn.experiments.mode_methods import ModeTableConfig, mode_methods
    from sfmnn.experiments.table_methods import LEARNED, TableConfig, table_methods
    from sfmnn.learn.model import load_model
    from sfmnn.learn.recipes import build
    from sfmnn.predict.predictor import Predictor

    data_dir = resolve_data_dir(args.data_dir)
    learned = () if args.learned == "none" else tuple(x for x in args.learned.split(",") if x)
    cfg = TableConfig(learned=tuple(LEARNED) if args.learned == "both" else learned, fit=FitConfig(epochs=args.baseline_epochs))
    say = None if args.quiet or args.json else (lambda msg: print(msg, file=sys.stderr, flush=True))
    models = {f"SFM-NN {path.stem}": Predictor(load_model(path, expect="net1")) for path in args.model or ()}
    models |= {f"SFM-NN {path.stem} (paper input)": load_model(path, expect="net1") for path in args.paper_model or ()}
    # every data file read and every split the table needs checked before anything trains
    check_eth_ucy(data_dir, args.protocol, splits=("test", "train", "val") if ("loo" in cfg.learned or args.modes) else ("test",))
    if not models:  # the paper's column from its input, ours through the Predictor
        if say:
            say("training SFM-NN paper (recipe net1-paper) and SFM-NN default (recipe net1)")
        models = {"SFM-NN paper": build("net1-paper"), "SFM-NN default": Predictor(build("net1"))}
    cache = args.cache or (args.out / "models" if args.out else None)
    methods = table_methods(data_dir, models, cfg, cache=cache, log=say)
    if args.modes:
        methods |= mode_methods(data_dir, args.protocol, ModeTableConfig(), cache=cache, log=say)
    answers = {} if args.out and args.modes else None  # what the mode columns answered, for their figures
    update, close = progress(args, len(methods) * len(SCENES), f"evaluate eth-ucy ({args.protocol}, {len(SCENES)} scenes)",
                              unit="column", on_first_update=True)  # a column on a scene a step, after the trainings' messages
    try:
        result = evaluate_eth_ucy(data_dir, methods, protocol=args.protocol, eth_true_time=args.eth_true_time, answers=answers,
                                  log=say, progress=update)
    finally:
        close()
    if args.out:
        write_tables(result, args.out)
        if answers is not None:
            from sfmnn.experiments.mode_figures import mode_figures

            mode_figures(answers, args.protocol, args.out)
    emit(args, result | {"reference": {"source": "paper Table I (quoted, not measured)", "table": PAPER_TABLE}},
          markdown_table(result))


def _evaluate_online(args) -> None:
    """sfmnn evaluate eth-ucy --protocol online | sgan-online: the causal replay with site destinations (docs/site.md)."""
    from sfmnn.data.download import resolve_data_dir
    from sfmnn.experiments.benchmark import check_eth_ucy
    from sfmnn.experiments.mode_methods import ModeTableConfig, mode_methods
    from sfmnn.experiments.online import PROTOCOLS, evaluate_online, markdown_online
    from sfmnn.experiments.per_scene import train_per_scene
    from sfmnn.files import atomic_write
    from sfmnn.learn.model import load_model
    from sfmnn.predict.predictor import Predictor

    data_dir = resolve_data_dir(args.data_dir)
    windows = PROTOCOLS[args.protocol]
    check_eth_ucy(data_dir, windows, splits=("test", "train", "val") if args.modes else ("test",))
    say = None if args.quiet or args.json else (lambda msg: print(msg, file=sys.stderr, flush=True))
    model = load_model(args.model[0], expect="net1") if args.model else None
    options = {} if args.still_speed is None else {"still_speed": args.still_speed}
    predictor = Predictor(model, **options) if model is not None else Predictor.from_pretrained("net1", **options)
    extra = {}
    if args.modes:  # the leave-one-out one-mode model and CV-S@3, trained (or read from the cache) first
        cache = args.cache or (args.out / "models" if args.out else None)
        extra = mode_methods(data_dir, windows, ModeTableConfig(columns=("SFM-NN real", "CV-S@3")), cache=cache, log=say)
        train_per_scene(extra, ("eth", "hotel", "univ", "zara1", "zara2"), None, say)
    result = evaluate_online(data_dir, predictor, args.protocol, extra=extra, log=say)
    text = markdown_online(result)
    if args.out:
        atomic_write(args.out / f"table_{args.protocol}.md", text.encode())
        atomic_write(args.out / f"table_{args.protocol}.json", json.dumps(result, sort_keys=True, indent=1).encode())
    emit(args, result, text)


def cmd_calibrate(args) -> None:
    from sfmnn.data.download import resolve_data_dir
    from sfmnn.experiments.calibration import calibrate_eth_ucy, markdown_coverage
    from sfmnn.files import atomic_write, check_writable
    from sfmnn.learn.model import load_model
    from sfmnn.predict.predictor import Predictor

    data_dir = resolve_data_dir(args.data_dir)
    predictor = Predictor(load_model(model_file(args.model), expect="net1"))
    if args.out:
        check_writable(args.out)
    result = calibrate_eth_ucy(data_dir, predictor, protocol=args.protocol) | {"model": args.model}
    if args.out:
        atomic_write(args.out, (json.dumps(result, indent=2) + "\n").encode())
    emit(args, result, markdown_coverage(result))


def cmd_goals(args) -> None:
    from sfmnn.experiments.goal_experiments import goals_report

    if args.noise < 0:
        raise InputError(f"--noise must be >= 0 m, got {args.noise}")
    report = goals_report(args.model, args.scene, runs=args.runs, noise=args.noise, out=args.out)
    acc, oracle = report["accuracy_at"], report["oracle"]["accuracy_at"]
    text = [f"{args.scene}: {report['runs']} runs, observation noise {report['noise_m']} m; figures in {args.out}",
            "most probable goal = true goal, at seconds since the start: " + ", ".join(f"{t} s {acc[t]:.2f} (oracle {oracle[t]:.2f})" for t in acc),
            "at fractions of each run: " + ", ".join(f"{f} {v:.2f} (oracle {report['oracle']['accuracy_at_fraction'][f]:.2f})"
                                                   for f, v in report["accuracy_at_fraction"].items())]
    emit(args, report, "\n".join(text))


def cmd_reproduce(args) -> None:
    from sfmnn.experiments.reproduce import reproduce

    log = None if args.quiet or args.json else (lambda msg: print(msg, file=sys.stderr, flush=True))
    report = reproduce(Path(args.out), quick=args.quick, seed=args.seed, data_dir=args.data_dir, log=log)
    emit(args, report, f"wrote {Path(args.out) / 'report.md'}")


def add_commands(command) -> None:
    """evaluate, calibrate, goals, reproduce."""
    p = command("evaluate", cmd_evaluate, "the ETH/UCY benchmark table (paper Table I) or TrajNet++ files: CV, CA, FF, LSTM, SFM-NN")
    p.add_argument("benchmark", choices=["eth-ucy", "trajnet"], help="which benchmark: eth-ucy (the paper's Table I) or trajnet (TrajNet++ files)")
    p.add_argument("--data-dir", help="ETH/UCY folder (layout <scene>/<split>/*.txt; default: $SFMNN_DATA_DIR)")
    p.add_argument("--data", type=Path, help="trajnet: a TrajNet++ .ndjson file or a folder of them")
    p.add_argument("--protocol", choices=["schoeller", "sgan", "online", "sgan-online"], default="schoeller",
                   help="schoeller: windows with >= 2 future steps, scored where present (default, the paper's); sgan: full 12-step futures; "
                   "online, sgan-online: those windows replayed causally with site-learned destinations (eth-ucy; docs/site.md)")
    p.add_argument("--model", type=Path, action="append", help="a net1 model file, one column each (repeatable), "
                   "answered by the Predictor as for users; default: the recipes net1-paper and net1, trained now (about 20 s)")
    p.add_argument("--paper-model", type=Path, action="append", help="a net1 model file rolled out from the paper's input "
                   "(the last 0.9 s resampled, no state estimate), one column each (repeatable)")
    p.add_argument("--learned", default="both", help="FF/LSTM trainings: synthetic, loo, both (default) or none")
    p.add_argument("--online", action="store_true", help="trajnet: the online protocol, each file replayed causally with "
                   "site-learned destinations (docs/site.md); ETH/UCY: --protocol online or sgan-online")
    p.add_argument("--still-speed", type=float, help="online protocols: the Predictor's still_speed, m/s (default its 0.2; docs/site.md)")
    p.add_argument("--eth-true-time", action="store_true", help="ETH at its true 0.667 s per step instead of the benchmark's 0.4 s")
    p.add_argument("--out", type=Path, help="write table_<protocol>.md and .csv here (trained baselines go to OUT/models)")
    p.add_argument("--cache", type=Path, help="folder for trained FF/LSTM baselines (default OUT/models)")
    p.add_argument("--baseline-epochs", type=positive_int, default=60, help="most epochs of FF/LSTM training (default 60)")
    p.add_argument("--no-modes", dest="modes", action="store_false",
                   help="leave out the mode columns (SFM-NN real, SFM-NN modes@3/@20, CV-S@3/@20)")
    p.add_argument("--joint", action="store_true",
                   help="trajnet: beside each SFM-NN column, its joint prediction (every scene's pedestrians together)")
    p.add_argument("--social", type=Path, help="trajnet --joint: a social branch file (sfmnn train social) for the joint columns' "
                   "repulsion (default: the shipped one)")

    p = command("calibrate", cmd_calibrate, "fit the covariance's walker deviation on ETH/UCY and measure its coverage, leave-one-out")
    p.add_argument("benchmark", choices=["eth-ucy"], help="which benchmark")
    p.add_argument("--data-dir", help="ETH/UCY folder (layout <scene>/<split>/*.txt; default: $SFMNN_DATA_DIR)")
    p.add_argument("--model", default="net1", help="a shipped model's name or a net1 model file (default net1)")
    p.add_argument("--protocol", choices=["schoeller", "sgan"], default="schoeller",
                   help="which benchmark windows (default schoeller: >= 2 future steps, scored where present)")
    p.add_argument("--out", type=Path, help="also write the result as JSON to this file")

    p = command("goals", cmd_goals, "multi-goal intent estimation (GPB1) in cross or hallway, against the oracle (paper Fig. 4, 8, 9)")
    p.add_argument("--model", type=Path, required=True, help="a net2 model file")
    p.add_argument("--scene", choices=["cross", "hallway"], default="cross", help="cross (validation runs) or hallway (novel scene)")
    p.add_argument("--runs", type=positive_int, help="how many runs to score (default: all validation runs of cross, 300 of hallway)")
    p.add_argument("--noise", type=float, default=0.0, help="m, sd of Gaussian observation noise (default 0)")
    p.add_argument("--out", type=Path, required=True, help="folder for the figures")

    p = command("reproduce", cmd_reproduce, "run the paper's pipeline on built-in defaults and write DIR/report.md")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--quick", action="store_true", help="a reduced version that runs in a few minutes")
    p.add_argument("--data-dir", help="ETH/UCY folder for Table I (default: $SFMNN_DATA_DIR; without it the table is skipped)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
