"""The `sfmnn` command. Every subcommand takes --json (one JSON object on stdout) and --quiet (no bar)."""

import argparse
import dataclasses
import json
import math
import os
import re
import signal
import sys
import threading
import time
from pathlib import Path

from sfmnn.errors import InputError, SfmnnError
from sfmnn.version import __version__


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {value}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _progress(args, total: int, desc: str, unit: str = "run", initial: int = 0, on_first_update: bool = False):
    """A tqdm bar on stderr when stdout is a terminal and --quiet is not given; returns (update, close).
    on_first_update: the bar appears with the first update (after the messages of what came before it)."""
    if args.quiet or not sys.stdout.isatty():
        return (lambda k=1: None), (lambda: None)
    from tqdm import tqdm

    bars = []

    def bar():
        if not bars:
            bars.append(tqdm(total=total, initial=initial, desc=desc, unit=unit, file=sys.stderr, leave=False))
        return bars[0]

    if not on_first_update:
        bar()
    return (lambda k=1: bar().update(k)), (lambda: bars and bars[0].close())


def _emit(args, obj: dict, text: str) -> None:
    print(json.dumps(obj, sort_keys=True) if args.json else text)


def cmd_simulate(args) -> None:
    from sfmnn.data.simulate import PAPER_SIMS, SimConfig, simulate
    from sfmnn.files import check_writable
    from sfmnn.world.scenes import make_scene

    crowd_only = [flag for flag, value in (("--layout", args.layout), ("--peds", args.peds), ("--seconds", args.seconds)) if value is not None]
    if args.scene == "crowd":
        return _simulate_crowd(args)
    if crowd_only:
        raise InputError(f"{', '.join(crowd_only)} belong to 'sfmnn simulate crowd', not to the {args.scene} scene")
    scene = make_scene(args.scene)
    cfg = SimConfig(sims=args.sims or PAPER_SIMS[args.scene], seed=args.seed, initial=args.initial)
    check_writable(args.out)
    update, close = _progress(args, cfg.sims, f"simulate {args.scene}")
    try:
        dataset = simulate(scene, cfg, progress=update)
    finally:
        close()
    dataset.save(args.out)
    summary = dataset.summary() | {"path": str(args.out)}
    _emit(args, summary, f"wrote {args.out}: {summary['sims']} runs of {args.scene}, {summary['samples']} samples")


def _simulate_crowd(args) -> None:
    from sfmnn.data.crowd import CrowdConfig, simulate_crowd
    from sfmnn.files import check_writable
    from sfmnn.world.crowds import make_layout

    if args.layout is None:
        raise InputError("sfmnn simulate crowd needs --layout (corridor, crossing, bottleneck or plaza)")
    if args.sims is not None or args.initial != "random":
        raise InputError("--sims and --initial belong to the paper's scenes; a crowd takes --peds and --seconds")
    cfg = CrowdConfig(peds=args.peds or 100, seconds=args.seconds or 20.0, seed=args.seed)
    layout = make_layout(args.layout)
    check_writable(args.out)
    crowd = simulate_crowd(layout, cfg)
    crowd.save(args.out)
    left = crowd.arrived
    summary = {"path": str(args.out), "layout": args.layout, "peds": cfg.peds, "seconds": cfg.seconds, "seed": cfg.seed,
               "samples": int(crowd.positions.shape[0]), "reached_goal": left}
    _emit(args, summary, f"wrote {args.out}: {_plural(cfg.peds, 'walker')} in the {args.layout} for {cfg.seconds:g} s, "
                         f"{left} reached their goal")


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
    _emit(args, {"path": str(args.out), "frames": frames}, f"wrote {args.out}: {_plural(frames, 'frame')}")


def cmd_info(args) -> None:
    from sfmnn.data.synthetic import load_dataset

    summary = load_dataset(args.path).summary() | {"path": str(args.path)}
    lines = [f"{k}: {v}" for k, v in summary.items()]
    _emit(args, summary, "\n".join(lines))


def cmd_plot(args) -> None:
    from sfmnn.data.synthetic import load_dataset
    from sfmnn.experiments.plots import plot_dataset
    from sfmnn.files import check_writable

    dataset = load_dataset(args.path)
    check_writable(args.out)
    plot_dataset(dataset, args.out, runs=args.runs)
    _emit(args, {"path": str(args.out), "runs": min(args.runs, dataset.sims)}, f"wrote {args.out}")


def cmd_train_modes(args) -> None:
    from sfmnn.data.download import resolve_data_dir
    from sfmnn.experiments.benchmark import check_eth_ucy
    from sfmnn.experiments.mode_methods import eth_ucy_mode_windows
    from sfmnn.files import check_writable
    from sfmnn.learn.modes import ModeSpec, readout, save_modes
    from sfmnn.learn.train_modes import ModeFitConfig, checkpoint_epoch, fit_modes
    from sfmnn.predict.state_estimate import TrackingNoise

    if args.data is not None:
        raise InputError("train modes reads ETH/UCY-style folders: pass --data-dir DIR, not --data")
    spec = ModeSpec(args.modes, standing=args.standing)
    cfg = ModeFitConfig(seed=args.seed, **({} if args.epochs is None else {"epochs": args.epochs}))
    check_writable(args.out)
    checkpoint = args.checkpoint or args.out.with_name(args.out.name + ".checkpoint")
    if checkpoint.resolve() == args.out.resolve():
        raise InputError(f"--out {args.out} and --checkpoint {checkpoint} must be two different files")
    if checkpoint.exists() and not args.resume:
        raise InputError(f"checkpoint {checkpoint} exists from an interrupted run: pass --resume to continue it, or delete it")
    data_dir = resolve_data_dir(args.data_dir)
    scenes = None if args.fold == "all" else (args.fold,)  # None: all five, each file once
    check_eth_ucy(data_dir, args.protocol, **({} if scenes is None else {"scenes": scenes}), splits=("train", "val"))
    train, val = (eth_ucy_mode_windows(data_dir, args.fold, split, args.protocol, TrackingNoise()) for split in ("train", "val"))
    done = checkpoint_epoch(checkpoint) if args.resume else 0
    update, close = _progress(args, cfg.epochs, f"train {args.modes} modes", unit="epoch", initial=done)
    start = time.perf_counter()
    try:
        model = fit_modes(spec, train, val, cfg, progress=lambda *report: update(1), checkpoint=checkpoint, resume=args.resume)
    finally:
        close()
    save_modes(args.out, model)
    checkpoint.unlink(missing_ok=True)
    rows = readout(spec, model.params)
    summary = {"path": str(args.out), "modes": args.modes, "fold": args.fold, "protocol": args.protocol,
               "seconds": time.perf_counter() - start, "metrics": model.metrics, "readout": rows}
    _emit(args, summary, f"wrote {args.out}: {_plural(args.modes, 'mode')} trained on "
                         f"{'all five scenes' if args.fold == 'all' else 'the scenes other than ' + args.fold} "
                         f"({model.metrics['train_windows']} windows), validation best-of-{args.modes} ADE "
                         f"{model.metrics['val_ade']:.3f} m, FDE {model.metrics['val_fde']:.3f} m, {summary['seconds']:.1f} s")


def cmd_train_social(args) -> None:
    from sfmnn.files import check_writable
    from sfmnn.learn.social import SocialModel, load_social, readout, save_social

    if (args.data is not None and args.data_dir is not None) or (args.data is None and args.data_dir is None
                                                                  and not os.environ.get("SFMNN_DATA_DIR")):
        raise InputError("train social needs --data FILE (a crowd from sfmnn simulate crowd) or --data-dir DIR (ETH/UCY), not both")
    if not (args.overlap >= 0 and math.isfinite(args.overlap)):
        raise InputError(f"--overlap must be a finite number >= 0, got {args.overlap}")
    if not 0 < args.phi <= 180:
        raise InputError(f"--phi must be a field of view's half-angle in (0, 180] degrees, got {args.phi}")
    if args.resume:
        raise InputError("train social keeps no checkpoint to resume (its fit takes minutes): run it again")
    if args.init is not None and args.data is not None:
        raise InputError("--init starts the fit on ETH/UCY (--data-dir); a crowd's fit starts from a fixed law")
    start_law = None if args.init is None else load_social(args.init).law  # checked before anything is read
    check_writable(args.out)
    start = time.perf_counter()
    if args.data is not None:  # a simulated crowd: its own law is recovered
        from sfmnn.data.crowd import load_crowd
        from sfmnn.learn.train_social import START as CROWD_START
        from sfmnn.learn.train_social import fit_crowd

        crowd = load_crowd(args.data)
        params, history = fit_crowd(crowd, steps=args.epochs or 300, init=dataclasses.replace(CROWD_START, phi_deg=args.phi))
        model = SocialModel(params, {"steps": args.epochs or 300, "loss": "velocity one record later"},
                            {"crowd": str(args.data), "layout": crowd.layout.name}, {"loss_first": history[0], "loss_last": history[-1]})
    else:
        from sfmnn.data.download import resolve_data_dir
        from sfmnn.experiments.social_fit import START, eth_ucy_samples, fit_real
        from sfmnn.predict.predictor import Predictor

        data_dir = resolve_data_dir(args.data_dir)
        predictor = Predictor.from_file(_model_file(args.model))
        if predictor.kind != "net1":
            raise InputError(f"--model for train social: a net1 model (the walkers' own motion), got a {predictor.kind} model")
        train = eth_ucy_samples(data_dir, args.fold, "train", predictor, every=args.every)  # all read before training
        val = eth_ucy_samples(data_dir, args.fold, "val", predictor)
        say = None if args.quiet or args.json else (lambda msg: print(msg, file=sys.stderr, flush=True))
        init = dataclasses.replace(start_law or START, phi_deg=args.phi)  # --init: e.g. a crowd's law; its numbers, this field of view
        epochs = args.epochs or 3
        params, record = fit_real(train, val, predictor, init=init, overlap=args.overlap, epochs=epochs, seed=args.seed, log=say)
        model = SocialModel(params, {"epochs": epochs, "overlap": args.overlap, "seed": args.seed, "model": args.model,
                                     "every": args.every, "phi_deg": args.phi},
                            {"data": "eth_ucy", "fold": args.fold, "train": len(train), "val": len(val)}, record["losses"])
    save_social(args.out, model)
    law = readout(params)
    summary = {"path": str(args.out), "law": dataclasses.asdict(law),
               "seconds": time.perf_counter() - start}
    _emit(args, summary, f"wrote {args.out}: V0 {law.V0:.3g} m^2/s^2, sigma {law.sigma:.3g} m, dt_s {law.dt_s:.3g} s, "
                         f"field of view {law.phi_deg:g} deg (weight {law.c:.3g} behind), {summary['seconds']:.1f} s")


def cmd_train(args) -> None:
    from sfmnn.files import check_writable
    from sfmnn.learn.model import save_model
    from sfmnn.learn.train import checkpoint_epoch, train
    from sfmnn.learn.train_config import TrainConfig

    if args.net == "modes":
        return cmd_train_modes(args)
    if args.net == "social":
        return cmd_train_social(args)
    if args.data is None:
        raise InputError(f"train {args.net} needs --data FILE (a dataset from sfmnn simulate)")
    cfg = TrainConfig(net=args.net, wall_form=args.wall_form, frame=args.frame, epochs=300 if args.epochs is None else args.epochs,
                      batch=args.batch, lr=args.lr, seed=args.seed, target=args.target, noise=args.noise)
    check_writable(args.out)
    checkpoint = args.checkpoint or args.out.with_name(args.out.name + ".checkpoint")
    if len({p.resolve() for p in (args.data, args.out, checkpoint)}) < 3:
        raise InputError(f"--data {args.data}, --out {args.out} and --checkpoint {checkpoint} must be three different files")
    if checkpoint.exists() and not args.resume:
        raise InputError(f"checkpoint {checkpoint} exists from an interrupted run: pass --resume to continue it, or delete it")
    done = checkpoint_epoch(checkpoint) if args.resume else 0
    update, close = _progress(args, cfg.epochs, f"train {args.net}", unit="epoch", initial=done)
    start = time.perf_counter()
    try:
        result = train(args.data, cfg, checkpoint=checkpoint, resume=args.resume, progress=lambda report: update(1))
    finally:
        close()
    save_model(args.out, result)
    checkpoint.unlink(missing_ok=True)
    summary = result.summary() | {"seconds": time.perf_counter() - start, "path": str(args.out), "net": args.net,
                                  "paper_train_mse": result.metrics["paper_train_mse"]}
    _emit(args, summary, f"wrote {args.out}: {args.net}, {summary['params']} parameters, train MSE {summary['train_mse']:.3g}, "
                         f"validation MSE {summary['val_mse']:.3g} ({result.metrics['units']}; paper's training MSE "
                         f"{summary['paper_train_mse']:.3g}), {summary['seconds']:.1f} s")


def _readout_text(info: dict) -> str:
    from sfmnn.experiments.readout_notes import readout_notes
    from sfmnn.files import is_number

    r, sim = info["readout"], info["readout"].get("simulated") or {}

    def rng(key, unit):
        v = sim.get(key)
        return "" if v is None else (f"   (simulated U[{v[0]:.3g}, {v[1]:.3g}] {unit})" if isinstance(v, list) else f"   (simulated {v:.4g} {unit})")

    lines = [f"{info['net']} ({info['params']} parameters, wall form {info['wall_form']}, {info['frame']} frame), sfmnn {info['package_version']}",
             f"desired speed v_d of a pedestrian observed at {r['typical_speed']:.2f} m/s: {r['v_d']:.3f} m/s" + rng("v_d", "m/s")]
    if r.get("tau") is not None:
        lines.append(f"relaxation time tau: {r['tau']:.3f} s  (1/tau = {r['inv_tau']:.3f} 1/s)" + rng("tau", "s"))
    if r.get("B") is not None:
        lines.append(f"wall range B: {r['B']:.4f} m" + rng("B", "m"))
        if r.get("A") is not None:
            lines.append(f"wall strength A: {r['A']:.1f} N (body radius r = {r['r']} m)" + rng("A", "N"))
    curve = r["curve"]
    lines.append("v_d by observed speed: " + ", ".join(f"{s:.1f}->{v:.2f}" for s, v in zip(curve["speed"][::3], curve["v_d"][::3])) + " m/s")
    lines += readout_notes(r)
    m = info["metrics"]
    if all(is_number(m.get(k)) for k in ("train_mse", "val_mse", "paper_train_mse")):  # none if saved by hand
        lines.append(f"train MSE {m['train_mse']:.3g}, validation MSE {m['val_mse']:.3g} {m.get('units', '')} (paper: {m['paper_train_mse']:.3g})")
    return "\n".join(lines)


def _model_file(name: str) -> Path:
    """A model argument as a file: an existing path or *.safetensors as given, else a shipped model's name."""
    from sfmnn.predict.predictor import pretrained_path

    path = Path(name)
    return path if path.suffix == ".safetensors" or path.exists() else pretrained_path(name)


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def _modes_text(path: Path, model) -> str:
    from sfmnn.learn.modes import BACKTEST, filter_readout, readout

    rows = readout(model.spec, model.params)
    speed, f = model.params["speed"], filter_readout(model.params)
    lines = [f"{path.name}: a mode model of {_plural(model.spec.modes, 'mode')} (sfmnn.learn.modes), most probable first, "
             "for a walker observed at 1 m/s",
             f"desired speed g(s) = max({speed[0]:.3f} m/s + {speed[1]:.3f} s, 0) at observed speed s, times each mode's factor"]
    for r in rows:
        what = "stands (v_d = 0)" if r["standing"] else f"v_d turned {r['turn_deg']:+.1f} deg, {r['desired_speed_at_1_m_s']:.2f} m/s"
        lines.append(f"  mode {r['mode']:2d}: {what}, tau {r['tau_s']:.2f} s; after 4.8 s heading {r['heading_after_4_8_s_deg']:+.1f} deg "
                     f"at {r['speed_after_4_8_s']:.2f} m/s; prior {r['prior_at_1_m_s']:.3f}")
    if model.spec.modes > 1:  # one mode has nothing to weigh: its filter was never calibrated
        lines.append(f"probabilities: GPB1 filter over the last {BACKTEST} observations, noise {f['obs_noise_m']:.2f} m and "
                     f"{f['accel_noise_m_s2']:.2f} m/s^2, temperature {f['temperature']:.2f}; priors change with speed up to "
                     f"{f['prior_speed_cap_m_s']:.2f} m/s")
    return "\n".join(lines)


def cmd_inspect(args) -> None:
    from sfmnn.files import file_kind
    from sfmnn.learn.model import describe

    if args.model == "social" and not Path(args.model).exists():  # the shipped social branch
        from sfmnn.predict.predictor import social_path

        path = social_path()
    else:
        path = _model_file(args.model)
    if file_kind(path) == "social":
        from sfmnn.learn.social import load_social

        model = load_social(path)
        law = model.law
        _emit(args, {"kind": "social", "law": dataclasses.asdict(law), "training": model.training, "trained_on": model.trained_on},
              f"{path.name}: the pedestrians' anisotropic repulsion (sfmnn.learn.social): strength V0 {law.V0:.3g} m^2/s^2, "
              f"range sigma {law.sigma:.3g} m, the other's step taken {law.dt_s:.3g} s ahead, field of view "
              f"{law.phi_deg:g} deg (weight {law.c:.3g} outside it)")
        return
    if file_kind(path) == "modes":
        from sfmnn.learn.modes import filter_readout, load_modes, readout

        model = load_modes(path)
        _emit(args, {"kind": "modes", "modes": readout(model.spec, model.params), "filter": filter_readout(model.params),
                     "metrics": model.metrics,
                     "trained_on": model.trained_on}, _modes_text(path, model))
        return
    from sfmnn.experiments.readout_notes import readout_notes

    info = describe(path)
    flat = {k: info["readout"].get(k) for k in ("v_d", "tau", "inv_tau", "A", "B")} | info | {"notes": readout_notes(info["readout"])}
    _emit(args, flat, _readout_text(info))


def cmd_models(args) -> None:
    from sfmnn.learn.modes import ModeModel
    from sfmnn.learn.recipes import RECIPES
    from sfmnn.predict.predictor import load_any, pretrained_names, pretrained_path

    models = []
    for name in pretrained_names():
        path = pretrained_path(name)
        model = load_any(path)
        if isinstance(model, ModeModel):
            about = (f"{model.spec.modes} physical modes with probabilities, trained on real walkers (all five ETH/UCY "
                     f"scenes); motion alone, positions at 0.1 s or more apart")
            models.append({"name": name, "net": "modes", "about": about, "path": str(path)})
            continue
        recipe = RECIPES.get(model.context.get("recipe", name))
        models.append({"name": name, "net": model.spec.kind, "about": recipe.about if recipe else "", "path": str(path)})
    lines = [f"{m['name']}: {m['net']}, {m['about']}\n    {m['path']}" for m in models]
    _emit(args, {"models": models}, "\n".join(lines) or "no shipped models in this installation")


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
    _emit(args, {"path": str(args.out), "run": args.run}, f"wrote {args.out}")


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
    foreign = [flag for flag, given in (("--data-dir", args.data_dir), ("--paper-model", args.paper_model), ("--eth-true-time", args.eth_true_time))
               if given]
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
    update, close = _progress(args, len(methods) * sum(len(scenes) for scenes in files.values()), "evaluate trajnet",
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
    _emit(args, result, table)


def cmd_evaluate(args) -> None:
    if args.benchmark == "trajnet" and args.protocol in ("online", "sgan-online"):
        raise InputError(f"--protocol {args.protocol} is for sfmnn evaluate eth-ucy (trajnet's online protocol is not built yet)")
    if args.benchmark == "trajnet":
        return _evaluate_trajnet(args)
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
    update, close = _progress(args, len(methods) * len(SCENES), f"evaluate eth-ucy ({args.protocol}, {len(SCENES)} scenes)",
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
    _emit(args, result | {"reference": {"source": "paper Table I (quoted, not measured)", "table": PAPER_TABLE}},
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
    _emit(args, result, text)


def cmd_calibrate(args) -> None:
    from sfmnn.data.download import resolve_data_dir
    from sfmnn.experiments.calibration import calibrate_eth_ucy, markdown_coverage
    from sfmnn.files import atomic_write, check_writable
    from sfmnn.learn.model import load_model
    from sfmnn.predict.predictor import Predictor

    data_dir = resolve_data_dir(args.data_dir)
    predictor = Predictor(load_model(_model_file(args.model), expect="net1"))
    if args.out:
        check_writable(args.out)
    result = calibrate_eth_ucy(data_dir, predictor, protocol=args.protocol) | {"model": args.model}
    if args.out:
        atomic_write(args.out, (json.dumps(result, indent=2) + "\n").encode())
    _emit(args, result, markdown_coverage(result))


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
    _emit(args, report, "\n".join(text))


def _points(text: str | None, what: str):
    """'x,y;x,y' -> (K, 2) array of points, m."""
    import numpy as np

    if not text:
        return None
    try:
        pts = np.array([[float(v) for v in item.split(",")] for item in text.split(";") if item.strip()])
    except ValueError:
        raise InputError(f"{what} must look like 'x,y;x,y' (m), got {text!r}") from None
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError(f"{what} must look like 'x,y;x,y' (m), got {text!r}")
    return pts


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
    _emit(args, {"tracks": int(len(tracks.ids)), "learned": int(learned), "out": str(args.out),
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
    predictor = Predictor.from_file(_model_file(args.model), social=social, robot_law=_robot_law(args.robot_law))
    if not to_stdout:
        check_writable(args.out)
    units = {"time_unit": args.time_unit, "length_unit": args.length_unit}  # the files' units, converted to s and m as read
    options = {"frame_seconds": args.frame_seconds, "history": args.history, "until": args.until} | units
    if columns:  # read_csv's option only (checked above)
        options["columns"] = columns
    histories = read_histories(args.input, **options)
    robot = None if args.robot is None else read_robot(args.robot, frame_seconds=args.frame_seconds, **units)
    goals = _points(args.goals, "--goals")
    walls = None
    if args.walls:
        flat = _points(args.walls, "--walls")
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
    text = (f"{_plural(len(histories), 'pedestrian')}, {_plural(int(pred.positions.shape[1]), 'step')}"
            f" ({', '.join(f'{k} {v}' for k, v in counts.items())})")
    if to_stdout:
        sys.stdout.write(json_text(pred, histories.ids))
        if not args.quiet:
            print(f"predicted {text}", file=sys.stderr)
        return
    write_prediction(args.out, pred, histories.ids)
    _emit(args, {"path": str(args.out), "pedestrians": len(histories), "steps": int(pred.positions.shape[1]),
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


def cmd_reproduce(args) -> None:
    from sfmnn.experiments.reproduce import reproduce

    log = None if args.quiet or args.json else (lambda msg: print(msg, file=sys.stderr, flush=True))
    report = reproduce(Path(args.out), quick=args.quick, seed=args.seed, data_dir=args.data_dir, log=log)
    _emit(args, report, f"wrote {Path(args.out) / 'report.md'}")


def cmd_data_download(args) -> None:
    from sfmnn.data.download import DEFAULT_BASE_URL, download, resolve_data_dir

    folder = resolve_data_dir(args.dir, must_exist=False)
    say = None if args.quiet or args.json else (lambda path, status: print(f"{status}: {path}", file=sys.stderr))
    result = download(folder, base_url=args.base_url or DEFAULT_BASE_URL, on_file=say)
    report = {"dir": str(folder), "downloaded": len(result.downloaded), "skipped": len(result.skipped),
              "bytes": result.bytes_downloaded}
    _emit(args, report, f"{folder}: {report['downloaded']} files downloaded, {report['skipped']} already there and verified")


def cmd_data_verify(args) -> int:
    from sfmnn.data.download import resolve_data_dir, verify

    folder = resolve_data_dir(args.dir)
    problems = verify(folder)
    _emit(args, {"dir": str(folder), "ok": not problems, "problems": problems},
          "\n".join(problems) if problems else f"{folder}: every ETH/UCY benchmark file present and verified")
    return 1 if problems else 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="sfmnn", description="Pedestrian motion prediction with a Social-Force-Model neural network.")
    parser.add_argument("--version", action="version", version=f"sfmnn {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def command(name, func, help_text):
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        p.add_argument("--quiet", action="store_true", help="no progress bar")
        p.set_defaults(func=func)
        return p

    p = command("simulate", cmd_simulate, "simulate a synthetic dataset with the Social Force Model")
    p.add_argument("scene", choices=["open", "cross", "hallway", "crowd"],
                   help="open (Net1 data), cross (Net2 data), hallway (novel scene), or crowd (many walkers at once, --layout)")
    p.add_argument("--sims", type=_positive_int, help="number of runs (default: 800 open, 1200 cross, 300 hallway)")
    p.add_argument("--layout", choices=["corridor", "crossing", "bottleneck", "plaza"],
                   help="crowd: corridor (two opposite flows), crossing (flows at 90 deg), bottleneck (a door), plaza (random goals)")
    p.add_argument("--peds", type=_positive_int, help="crowd: number of walkers (default 100)")
    p.add_argument("--seconds", type=_positive_float, help="crowd: simulated time, s (default 20)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--initial", choices=["random", "walking"], default="random",
                   help="random: speed U[0, 1.5] m/s in a random direction (default); walking: already walking toward the goal at about v_d")
    p.add_argument("--out", type=Path, required=True, help="output dataset file (.safetensors)")

    p = command("animate", cmd_animate, "animate a crowd, a dataset's runs or a prediction (.json) as a GIF or MP4")
    p.add_argument("path", type=Path, help="a crowd file (sfmnn simulate crowd), a dataset (sfmnn simulate) or a prediction (sfmnn predict --out X.json)")
    p.add_argument("--out", type=Path, required=True, help="output .gif (or .mp4 where ffmpeg is installed)")
    p.add_argument("--fps", type=_positive_float, default=10.0,
                   help="frames per second (default 10: real time for 0.1 s steps shown one by one; with --every N, N times faster)")
    p.add_argument("--every", type=_positive_int, default=1, help="one frame per this many recorded steps (default 1)")
    p.add_argument("--runs", type=_positive_int, default=20, help="a dataset: how many runs (default 20)")

    p = command("info", cmd_info, "describe a dataset file")
    p.add_argument("path", type=Path, help="dataset file")

    p = command("plot", cmd_plot, "draw a dataset's scene and a sample of its trajectories")
    p.add_argument("path", type=Path, help="dataset file")
    p.add_argument("--out", type=Path, required=True, help="output PNG file")
    p.add_argument("--runs", type=_positive_int, default=60, help="trajectories to draw (default 60)")

    p = command("train", cmd_train, "train Net1 or Net2 on a simulated dataset (the paper's protocol by default)")
    p.add_argument("net", choices=["net1", "net2", "modes", "social"],
                   help="net1 (open space), net2 (with walls and a given goal), modes (K modes, on ETH/UCY-style folders), "
                        "or social (the pedestrians' repulsion: from a crowd file, or ETH/UCY)")
    p.add_argument("--data", type=Path, help="dataset file from sfmnn simulate (net1, net2)")
    p.add_argument("--data-dir", help="modes: ETH/UCY folder (layout <scene>/<split>/*.txt; default: $SFMNN_DATA_DIR)")
    p.add_argument("--modes", type=_positive_int, default=3, help="modes: how many (default 3)")
    p.add_argument("--standing", action="store_true", help="modes: the last mode stands (v_d = 0)")
    p.add_argument("--fold", choices=["all", "eth", "hotel", "univ", "zara1", "zara2"], default="all",
                   help="modes: all five scenes (default), or leave this scene out (its test split is not read)")
    p.add_argument("--protocol", choices=["schoeller", "sgan"], default="schoeller", help="modes: benchmark windows (default schoeller)")
    p.add_argument("--out", type=Path, required=True, help="output model file (.safetensors)")
    p.add_argument("--epochs", type=_positive_int, help="passes over the training samples (default 300; modes: at most 40; "
                   "social: 3 on ETH/UCY, Adam steps on a crowd 300)")
    p.add_argument("--batch", type=_positive_int, default=128, help="samples per Adam step (default 128)")
    p.add_argument("--lr", type=float, default=0.005, help="Adam learning rate (default 0.005)")
    p.add_argument("--seed", type=int, default=0, help="initial weights and shuffling (default 0)")
    p.add_argument("--wall-form", choices=["sum", "closest"], default="sum",
                   help="Net2's wall branch: summed over segments (default) or the closest wall (paper)")
    p.add_argument("--frame", choices=["motion", "axes"], default="motion",
                   help="axes of the per-axis layers: each window's own motion frame, heading-free (default), or the map's (paper)")
    p.add_argument("--target", choices=["accel", "force"], default="accel", help="force per unit mass (default) or in N (paper)")
    p.add_argument("--noise", type=float, default=0.0, help="m, sd of Gaussian noise on the observed positions (default 0)")
    p.add_argument("--checkpoint", type=Path, help="checkpoint file written every epoch (default: OUT.checkpoint)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run from its checkpoint")
    p.add_argument("--overlap", type=float, default=0.0,
                   help="social on ETH/UCY: weight of the predicted bodies' overlap beside the ADE/FDE loss (default 0)")
    p.add_argument("--phi", type=float, default=100.0, help="social: the field of view's half-angle, deg (default 100, socialforce's)")
    p.add_argument("--every", type=_positive_int, default=4, help="social on ETH/UCY: every k-th training scene (default 4)")
    p.add_argument("--init", type=Path, help="social on ETH/UCY: start from this social file's law (e.g. one fitted on a crowd) "
                   "instead of V0 1, sigma 0.15 m, c 0.01")
    p.add_argument("--model", default="net1", help="social on ETH/UCY: the network the pedestrians walk with (default net1)")

    p = command("inspect", cmd_inspect, "what a model's weights mean in physical units (v_d, tau, A, B)")
    p.add_argument("model", help="a model file, or a shipped model's name (sfmnn models; `social`: the shipped social branch)")

    command("models", cmd_models, "the models shipped with sfmnn: name, network, what each is for, file")

    p = command("plot-forces", cmd_plot_forces, "SFM forces against the network's for one run (paper Fig. 5/6)")
    p.add_argument("--model", type=Path, required=True, help="model file")
    p.add_argument("--data", type=Path, required=True, help="dataset file")
    p.add_argument("--run", type=int, default=0, help="run index (default 0)")
    p.add_argument("--out", type=Path, required=True, help="output PNG file")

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
    p.add_argument("--still-speed", type=float, help="online protocols: the Predictor's still_speed, m/s (default its 0.2; docs/site.md)")
    p.add_argument("--eth-true-time", action="store_true", help="ETH at its true 0.667 s per step instead of the benchmark's 0.4 s")
    p.add_argument("--out", type=Path, help="write table_<protocol>.md and .csv here (trained baselines go to OUT/models)")
    p.add_argument("--cache", type=Path, help="folder for trained FF/LSTM baselines (default OUT/models)")
    p.add_argument("--baseline-epochs", type=_positive_int, default=60, help="most epochs of FF/LSTM training (default 60)")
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
    p.add_argument("--runs", type=_positive_int, help="how many runs to score (default: all validation runs of cross, 300 of hallway)")
    p.add_argument("--noise", type=float, default=0.0, help="m, sd of Gaussian observation noise (default 0)")
    p.add_argument("--out", type=Path, required=True, help="folder for the figures")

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

    data = sub.add_parser("data", help="get and check the ETH/UCY benchmark files", description="get and check the ETH/UCY benchmark files")
    data_sub = data.add_subparsers(dest="data_command", required=True, parser_class=_Parser)

    def data_command(name, func, help_text):
        p = data_sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        p.add_argument("--quiet", action="store_true", help="no progress output")
        p.add_argument("dataset", choices=["eth-ucy"], help="which dataset")
        p.add_argument("dir", nargs="?", help="data folder (default: $SFMNN_DATA_DIR)")
        p.set_defaults(func=func, command=f"data {name}")
        return p

    p = data_command("download", cmd_data_download, "download the ETH/UCY benchmark files, checksums verified")
    p.add_argument("--base-url", help="another source with the same layout (a mirror)")
    data_command("verify", cmd_data_verify, "check a data folder against the ETH/UCY checksums")

    p = command("reproduce", cmd_reproduce, "run the paper's pipeline on built-in defaults and write DIR/report.md")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--quick", action="store_true", help="a reduced version that runs in a few minutes")
    p.add_argument("--data-dir", help="ETH/UCY folder for Table I (default: $SFMNN_DATA_DIR; without it the table is skipped)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    return parser


def _terminate(signum, frame):
    """SIGTERM unwinds like Ctrl-C, so atomic writes remove their temporary file."""
    raise KeyboardInterrupt


def _drop_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's final flush cannot raise again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # stdout without a file descriptor (replaced in-process)
        pass


POINT_FLAGS = ("--goals", "--walls")  # take 'x,y;x,y' lists, which may start with a minus sign


def _join_point_lists(argv: list[str]) -> list[str]:
    """'--goals -8,3;8,0' -> '--goals=-8,3;8,0': argparse would read a value starting with '-' as a flag."""
    out, i = [], 0
    while i < len(argv):
        if argv[i] in POINT_FLAGS and i + 1 < len(argv) and re.match(r"-[0-9.]", argv[i + 1]):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(_join_point_lists(argv))
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if in_main_thread else None
    try:
        code = args.func(args)  # None (success) or the exit code a command chose
    except SfmnnError as exc:
        print(f"sfmnn {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"sfmnn {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # whoever read our output stopped reading (`sfmnn ... | head`): no traceback
        _drop_stdout()
        return 141  # 128 + SIGPIPE, as a shell reports a command killed by it
    finally:
        if in_main_thread:
            signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)
    return code or 0


if __name__ == "__main__":
    sys.exit(main())
