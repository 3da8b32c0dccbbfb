"""sfmnn train: net1, net2, modes and the social branch."""

import dataclasses
import math
import os
import sys
import time
from pathlib import Path

from sfmnn.cli.common import emit, model_file, plural, positive_int, progress
from sfmnn.errors import InputError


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
    update, close = progress(args, cfg.epochs, f"train {args.modes} modes", unit="epoch", initial=done)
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
    emit(args, summary, f"wrote {args.out}: {plural(args.modes, 'mode')} trained on "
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
        predictor = Predictor.from_file(model_file(args.model))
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
    emit(args, summary, f"wrote {args.out}: V0 {law.V0:.3g} m^2/s^2, sigma {law.sigma:.3g} m, dt_s {law.dt_s:.3g} s, "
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
    update, close = progress(args, cfg.epochs, f"train {args.net}", unit="epoch", initial=done)
    start = time.perf_counter()
    try:
        result = train(args.data, cfg, checkpoint=checkpoint, resume=args.resume, progress=lambda report: update(1))
    finally:
        close()
    save_model(args.out, result)
    checkpoint.unlink(missing_ok=True)
    summary = result.summary() | {"seconds": time.perf_counter() - start, "path": str(args.out), "net": args.net,
                                  "paper_train_mse": result.metrics["paper_train_mse"]}
    emit(args, summary, f"wrote {args.out}: {args.net}, {summary['params']} parameters, train MSE {summary['train_mse']:.3g}, "
                         f"validation MSE {summary['val_mse']:.3g} ({result.metrics['units']}; paper's training MSE "
                         f"{summary['paper_train_mse']:.3g}), {summary['seconds']:.1f} s")


def add_commands(command) -> None:
    """train."""
    p = command("train", cmd_train, "train Net1 or Net2 on a simulated dataset (the paper's protocol by default)")
    p.add_argument("net", choices=["net1", "net2", "modes", "social"],
                   help="net1 (open space), net2 (with walls and a given goal), modes (K modes, on ETH/UCY-style folders), "
                        "or social (the pedestrians' repulsion: from a crowd file, or ETH/UCY)")
    p.add_argument("--data", type=Path, help="dataset file from sfmnn simulate (net1, net2)")
    p.add_argument("--data-dir", help="modes: ETH/UCY folder (layout <scene>/<split>/*.txt; default: $SFMNN_DATA_DIR)")
    p.add_argument("--modes", type=positive_int, default=3, help="modes: how many (default 3)")
    p.add_argument("--standing", action="store_true", help="modes: the last mode stands (v_d = 0)")
    p.add_argument("--fold", choices=["all", "eth", "hotel", "univ", "zara1", "zara2"], default="all",
                   help="modes: all five scenes (default), or leave this scene out (its test split is not read)")
    p.add_argument("--protocol", choices=["schoeller", "sgan"], default="schoeller", help="modes: benchmark windows (default schoeller)")
    p.add_argument("--out", type=Path, required=True, help="output model file (.safetensors)")
    p.add_argument("--epochs", type=positive_int, help="passes over the training samples (default 300; modes: at most 40; "
                   "social: 3 on ETH/UCY, Adam steps on a crowd 300)")
    p.add_argument("--batch", type=positive_int, default=128, help="samples per Adam step (default 128)")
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
    p.add_argument("--every", type=positive_int, default=4, help="social on ETH/UCY: every k-th training scene (default 4)")
    p.add_argument("--init", type=Path, help="social on ETH/UCY: start from this social file's law (e.g. one fitted on a crowd) "
                   "instead of V0 1, sigma 0.15 m, c 0.01")
    p.add_argument("--model", default="net1", help="social on ETH/UCY: the network the pedestrians walk with (default net1)")
