"""`sfmnn reproduce`: the paper's pipeline on built-in defaults, written as DIR/report.md with figures.

Stages: simulate the datasets; train Net1 and Net2 (the paper's recipes and ours); read the weights out
in physical units; the force-validation and open-loop figures; the multi-goal experiments; Table I when
the ETH/UCY data is at hand; a crowd, animated (beyond the paper). Every table row names the command that reproduces its numbers alone.
"""

import json
import time
from dataclasses import replace
from pathlib import Path

from sfmnn.data.simulate import PAPER_SIMS, SimConfig, simulate
from sfmnn.data.synthetic import VAL
from sfmnn.errors import SfmnnError
from sfmnn.experiments.plots import plot_dataset, plot_forces, plot_open_loop
from sfmnn.experiments.readout_notes import readout_notes, waypoint_switch_mse
from sfmnn.files import atomic_write
from sfmnn.learn.model import Model, load_model, save_model
from sfmnn.learn.recipes import RECIPES, cli_commands, data_stem
from sfmnn.learn.train import PAPER_TRAIN_MSE, train
from sfmnn.learn.train_modes import ModeFitConfig
from sfmnn.version import __version__
from sfmnn.world.scenes import make_scene

QUICK_SIMS = {"open": 200, "cross": 300, "hallway": 60}
QUICK_EPOCHS = 20
QUICK_MODE_FIT = ModeFitConfig(epochs=3, calibration_steps=50)  # the mode models of a quick run's table
DATASETS = {  # file stem -> (scene, how its SimConfig differs from the default)
    "open": ("open", {}),
    "open-walking": ("open", {"initial": "walking"}),
    "cross": ("cross", {}),
    "hallway": ("hallway", {}),
}
MODELS = ("net1-paper", "net1", "net2-paper", "net2")  # recipes trained, each on its dataset above


def _sim_command(stem: str, cfg: SimConfig) -> str:
    scene, extra = DATASETS[stem]
    flags = "".join(f" --{k} {v}" for k, v in extra.items())
    return f"sfmnn simulate {scene} --sims {cfg.sims} --seed {cfg.seed}{flags} --out data/{stem}.safetensors"


def _fmt(v, spec=".3g"):
    return "n/a" if v is None else format(v, spec)


def reproduce(out: Path, quick: bool = False, seed: int = 0, data_dir=None, log=None) -> dict:
    """Run every stage into `out`; returns the summary also written to out/summary.json. log(msg) narrates.

    data_dir: the ETH/UCY folder for Table I (None: $SFMNN_DATA_DIR, else the table is skipped with a note).
    """
    say = log or (lambda msg: None)
    if data_dir is not None:  # a folder given but wrong is an error now, not a note after an hour's work
        from sfmnn.data.download import resolve_data_dir

        resolve_data_dir(data_dir)
    out.mkdir(parents=True, exist_ok=True)
    sims = QUICK_SIMS if quick else PAPER_SIMS
    summary = {"quick": quick, "seed": seed, "version": __version__, "datasets": {}, "models": {}}
    lines = ["TITLE", "",
             f"sfmnn {__version__}, seed {seed}. Every number below comes from the command beside it "
             "(run from this folder); the paper's reported values are quoted in their own columns.", ""]

    lines += ["## 1. Synthetic datasets (paper section IV)", "",
              "| dataset | runs | samples | reached goal | train/val runs | command |", "|---|---|---|---|---|---|"]
    datasets = {}
    for stem, (scene, extra) in DATASETS.items():
        cfg = SimConfig(sims=sims[scene], seed=seed, **extra)
        say(f"simulating {stem} ({cfg.sims} runs)")
        ds = simulate(make_scene(scene), cfg)
        ds.save(out / "data" / f"{stem}.safetensors")
        plot_dataset(ds, out / f"data_{stem}.png")
        datasets[stem] = ds
        s = summary["datasets"][stem] = ds.summary()
        lines.append(f"| {stem} | {s['sims']} | {s['samples']} | {s['reached_goal']} | {s['train_runs']}/{s['val_runs']} | `{_sim_command(stem, cfg)}` |")
    lines += [""] + [f"![{stem}](data_{stem}.png)" for stem in DATASETS] + [""]

    lines += ["## 2. Training Net1 and Net2", "",
              "MSE of the force per unit mass ((m/s^2)^2, our target) and of the force in N^2; the paper quotes "
              "training MSE 8.98e-5 (Net1) and 1.20e-3 (Net2) without saying how forces were scaled (docs/networks.md).", "",
              "| model | data | params | epochs | train MSE | val MSE | val MSE (N^2) | paper train MSE | seconds | command |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    models: dict[str, Model] = {}
    for name in MODELS:
        r, stem = RECIPES[name], data_stem(name)
        cfg = replace(r.train, epochs=QUICK_EPOCHS) if quick else r.train
        say(f"training {name} ({cfg.net}, {cfg.epochs} epochs)")
        start = time.perf_counter()
        result = train(out / "data" / f"{stem}.safetensors", cfg)
        seconds = time.perf_counter() - start
        command = cli_commands(name, epochs=cfg.epochs)[1]
        save_model(out / "models" / f"{name}.safetensors", result)
        models[name] = load_model(out / "models" / f"{name}.safetensors")
        m = result.metrics
        summary["models"][name] = result.summary() | {"seconds": seconds, "val_mse_N2": m["val_mse_N2"], "command": command, "readout": models[name].readout()}
        lines.append(f"| {name} | {stem} | {result.summary()['params']} | {cfg.epochs} | {m['train_mse']:.3g} | {m['val_mse']:.3g} | "
                     f"{m['val_mse_N2']:.3g} | {m['paper_train_mse']:.3g} | {seconds:.1f} | `{command}` |")
    say("where net2's validation error comes from")
    switches = summary["models"]["net2"]["val_mse_at_switches"] = waypoint_switch_mse(models["net2"], datasets["cross"])
    lines += ["", switch_note(switches, PAPER_TRAIN_MSE["net2"])]

    lines += ["", "## 3. What the weights mean (physical read-out)", "",
              "| model | v_d at typical speed (m/s) | tau (s) | A (N) | B (m) | simulated with | command |", "|---|---|---|---|---|---|---|"]
    for name, model in models.items():
        ro = model.readout()
        sim = ro.get("simulated") or {}

        def span(key, sim=sim):
            return "U[{:.2f}, {:.2f}]".format(*sim[key]) if sim.get(key) else "?"

        truth = f"v_d {span('v_d')}, tau {span('tau')}" + (f", A {sim.get('A')}, B {sim.get('B')}" if model.spec.kind == "net2" else "")
        lines.append(f"| {name} | {_fmt(ro['v_d'])} at {ro['typical_speed']:.2f} | {_fmt(ro['tau'])} | {_fmt(ro.get('A'))} | "
                     f"{_fmt(ro.get('B'))} | {truth} | `sfmnn inspect models/{name}.safetensors` |")
    lines += ["", tau_note(models), ""]
    lines += [f"- {name}: " + "; ".join(readout_notes(model.readout())) + "." for name, model in models.items()]  # how to read v_d and tau

    say("force validation and open-loop figures")
    cross_val = int(datasets["cross"].runs(VAL)[0])
    figures = {
        "forces_cross.png": (plot_forces, models["net2"], "cross", cross_val),
        "forces_hallway.png": (plot_forces, models["net2"], "hallway", 0),
        "forces_open.png": (plot_forces, models["net1-paper"], "open", int(datasets["open"].runs(VAL)[0])),
    }
    lines += ["", "## 4. Force validation (paper Fig. 5 and 6) and open loop (Fig. 7)", ""]
    for fig, (draw, model, stem, run) in figures.items():
        draw(model, datasets[stem], run, out / fig)
        kind = "net2" if model.spec.kind == "net2" else "net1-paper"
        lines += [f"`sfmnn plot-forces --model models/{kind}.safetensors --data data/{stem}.safetensors --run {run} --out {fig}`", "",
                  f"![{fig}]({fig})", ""]
    plot_open_loop(models["net2"], datasets["cross"], datasets["cross"].runs(VAL)[:6], out / "open_loop_cross.png")
    lines += ["Open-loop Net2 predictions in `cross` (6 validation runs): each run's first 1 s is observed (thick, ending in a "
              "dot), the network predicts from there toward the run's goal (solid) against the simulation (dashed).", "",
              "![open loop](open_loop_cross.png)", ""]

    lines += _goals_section(out, models["net2"], quick, summary, say)
    lines += ["## 6. ETH/UCY benchmark (paper Table I)", ""]
    lines += _table_section(out, models, quick, data_dir, summary, say)
    lines += _crowd_section(out, seed, summary, say)
    lines[0] = title(quick, summary["table"] is not None)
    summary_text = json.dumps(summary, indent=2, sort_keys=True, default=str)
    atomic_write(out / "summary.json", summary_text.encode())
    atomic_write(out / "report.md", ("\n".join(lines) + "\n").encode())
    return summary


def title(quick: bool, table: bool) -> str:
    """The report's first line: which settings ran and whether Table I is in it."""
    what = "quick run (reduced datasets and epochs)" if quick else "full run (the paper's datasets and epochs)"
    return f"# sfmnn reproduction of the paper: {what}, " + (
        "every section" if table else "synthetic sections only (Table I needs the ETH/UCY data: section 6)")


def tau_note(models: dict) -> str:
    """Why a net1's tau reads long: its e_d is its own direction of motion (docs/networks.md, physical read-out)."""
    taus = ", ".join(f"{name} {_fmt(m.readout()['tau'])} s" for name, m in models.items() if m.spec.kind == "net1")
    net2 = ", ".join(f"{name} {_fmt(m.readout()['tau'])} s" for name, m in models.items() if m.spec.kind == "net2")
    return (f"tau is the network's reading, not a walker's relaxation time. Net1's e_d is its own direction of motion, so "
            f"the speed and velocity terms along the motion trade off and tau is not identified ({taus} here); trained on "
            "noisy positions (recipe net1) it stretches to tens or hundreds of seconds (the shipped net1 reads 424 s) while "
            "the acceleration a prediction feels, (v_d(s) - s) / tau, stays a few cm/s^2 (the notes below). Net2, whose e_d "
            f"points at the goal, reads tau near the simulated 0.5-0.9 s ({net2}).")


def switch_note(r: dict, paper_mse: float) -> str:
    """Why net2's validation MSE is several times the paper's training MSE, from waypoint_switch_mse's
    measurement r: the share of the squared error within 1 s after a waypoint switch."""
    return (f"Why net2's validation MSE ({r['mse']:.3g}) is {r['mse'] / paper_mse:.1f} times the paper's {paper_mse:.3g}: "
            "the waypoint switches. Where "
            f"the navigator hands a walker to its next waypoint, e_d jumps and the force with it by v_d / tau, and a window of 1 s "
            f"cannot tell each run's v_d and tau. The {100 * r['share_samples']:.1f}% of validation samples within "
            f"{r['within_s']:g} s after such a jump carry {100 * r['share_error']:.0f}% of the squared error; on the other samples "
            f"the MSE is {r['mse_elsewhere']:.3g}, the paper's order (which quotes no scale or split: docs/networks.md). It is not "
            "the force's scaling: ours is per unit mass, and in N^2 (column val MSE (N^2)) it is thousands of times larger still.")


CROWD = {"layout": "corridor", "peds": 60, "seconds": 12.0}  # the report's crowd: two opposite flows


def _crowd_section(out: Path, seed: int, summary: dict, say) -> list[str]:
    """Beyond the paper: a crowd with forces between pedestrians, simulated and animated."""
    from sfmnn.data.crowd import CrowdConfig, simulate_crowd
    from sfmnn.experiments.animation import animate, crowd_film
    from sfmnn.world.crowds import make_layout

    say(f"simulating a crowd ({CROWD['peds']} walkers in the {CROWD['layout']})")
    cfg = CrowdConfig(peds=CROWD["peds"], seconds=CROWD["seconds"], seed=seed)
    crowd = simulate_crowd(make_layout(CROWD["layout"]), cfg)
    crowd.save(out / "data" / "crowd.safetensors")
    animate(crowd_film(crowd), out / "crowd.gif", every=2)
    left = crowd.arrived
    summary["crowd"] = CROWD | {"seed": seed, "reached_goal": left}
    command = (f"sfmnn simulate crowd --layout {CROWD['layout']} --peds {CROWD['peds']} --seconds {CROWD['seconds']:g} "
               f"--seed {seed} --out data/crowd.safetensors && sfmnn animate data/crowd.safetensors --every 2 --out crowd.gif")
    return ["## 7. Beyond the paper: a crowd (docs/simulator.md)", "",
            f"{CROWD['peds']} walkers in a 20 m corridor, each bound east or west (at random), with the forces between "
            f"pedestrians (anisotropic repulsion and body contact); {left} reached their goal in {CROWD['seconds']:g} s. "
            f"`{command}`", "", "![crowd](crowd.gif)", ""]


def _goals_section(out: Path, model: Model, quick: bool, summary: dict, say) -> list[str]:
    """Multi-goal estimation in cross (paper Fig. 4) and hallway (Fig. 8-9): Net2 against the oracle."""
    from sfmnn.experiments.goal_experiments import goals_report

    runs = 60 if quick else None
    lines = ["## 5. Multi-goal intent estimation (paper Fig. 4, 8, 9)", "",
             "Fraction of runs whose most probable goal is the true one, at seconds since the start and at "
             "fractions of each run's duration; the oracle is the same estimator with the true SFM and each run's "
             "parameters. The paper reports, for one example, the correct goal found after about 2 s (corridor). "
             "In the figures, the first second (shaded) is the filter's warm-up: every goal keeps its prior, so the curves "
             "sit at chance, 1/K (a tie of m goals counts 1/m); the table's numbers count ties as wrong.", "",
             "| scene | noise (m) | model | 1 s | 2 s | 3 s | 4 s | 25% | 50% | 75% | command |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    summary["goals"] = {}
    for scene in ("cross", "hallway"):
        for noise in (0.0, 0.03):
            say(f"goal estimation in {scene}, noise {noise} m")
            r = goals_report(model, scene, runs=runs, noise=noise, out=out)
            summary["goals"][f"{scene}@{noise}"] = r
            command = f"sfmnn goals --model models/net2.safetensors --scene {scene} --noise {noise}" + (f" --runs {runs}" if runs else "") + " --out ."
            for label, acc in (("Net2", r), ("oracle", r["oracle"])):
                cells = [f"{v:.2f}" for v in acc["accuracy_at"].values()] + [f"{v:.2f}" for v in acc["accuracy_at_fraction"].values()]
                lines.append(f"| {scene} | {noise} | {label} | " + " | ".join(cells) + f" | `{command}` |")
    figures = sorted(p.name for p in out.glob("goals_*.png"))
    return lines + [""] + [f"![{name}]({name})" for name in figures] + [""]


def _table_section(out: Path, models: dict, quick: bool, data_dir, summary: dict, say) -> list[str]:
    """Table I for both protocols, or a note on how to get the data."""
    from sfmnn.data.download import resolve_data_dir
    from sfmnn.experiments.benchmark import check_eth_ucy, evaluate_eth_ucy, markdown_table, write_tables
    from sfmnn.experiments.learned_baselines import FitConfig
    from sfmnn.experiments.mode_figures import mode_figures
    from sfmnn.experiments.mode_methods import ModeTableConfig, mode_methods
    from sfmnn.experiments.table_methods import TableConfig, table_methods
    from sfmnn.predict.predictor import Predictor

    try:
        folder = resolve_data_dir(data_dir)
    except SfmnnError:
        summary["table"] = None
        return no_table_section(out, quick)
    cfg = TableConfig(fit=FitConfig(epochs=3) if quick else FitConfig())
    mode_cfg = ModeTableConfig(fit=QUICK_MODE_FIT) if quick else ModeTableConfig()
    columns = {"SFM-NN paper": models["net1-paper"], "SFM-NN default": Predictor(models["net1"])}
    lines, summary["table"] = [], {}
    for protocol in ("schoeller", "sgan"):  # every file read and every split checked before anything trains
        check_eth_ucy(folder, protocol)
    for protocol in ("schoeller", "sgan"):
        say(f"ETH/UCY table, protocol {protocol}")
        start = time.perf_counter()
        methods = table_methods(folder, columns, cfg, cache=out / "models", log=say)
        modes = mode_methods(folder, protocol, mode_cfg, cache=out / "models", log=say)
        answers = {}
        result = evaluate_eth_ucy(folder, methods | modes, protocol=protocol, answers=answers, log=say)
        write_tables(result, out)
        summary["table"][protocol] = result
        figures = mode_figures(answers, protocol, out)
        lines += [f"Protocol `{protocol}` ({time.perf_counter() - start:.0f} s). SFM-NN columns: "
                  "`models/net1-paper.safetensors` rolled out from the paper's input (the last 0.9 s resampled), "
                  "`models/net1.safetensors` through the Predictor (its state estimate and input rules), and the mode "
                  "models (`SFM-NN real`, `modes@K`, trained leave-one-out on the real walkers: docs/eth-ucy.md). Command: "
                  f"`sfmnn evaluate eth-ucy --data-dir DATA --protocol {protocol} --paper-model models/net1-paper.safetensors "
                  f"--model models/net1.safetensors --baseline-epochs {cfg.fit.epochs} --cache models --out .`", "", markdown_table(result), "",
                  _mode_lines(result), ""]
        lines += [f"![{name}]({name})" for name in figures] + [""]
    return lines


def no_table_section(out: Path, quick: bool) -> list[str]:
    """Section 6 of a run without the ETH/UCY data: how to get the table."""
    rerun = f"sfmnn reproduce --out {out}{' --quick' if quick else ''} --data-dir DATA"
    return ["This run had no ETH/UCY data (neither `--data-dir` nor `$SFMNN_DATA_DIR`), so Table I was left out. To add it, "
            "fetch the benchmark files (checksums verified) and run again with the folder:", "",
            "```sh", "sfmnn data download eth-ucy DATA", rerun, "```", "",
            "or only the table, from this folder: `sfmnn evaluate eth-ucy --data-dir DATA --paper-model models/net1-paper.safetensors "
            "--model models/net1.safetensors --out .` (docs/eth-ucy.md; without a network, copy the benchmark folder, "
            "layout `<scene>/<split>/*.txt`, and pass it as DATA).", ""]


def _mode_lines(result: dict) -> str:
    """The mode columns' probability scores (averages over the scenes) as a small table."""
    rows = [(name, v) for name, v in result["average"].items() if "nll" in v]
    lines = ["| mode column | best-of-K ADE / FDE | top-1 ADE / FDE | top-1 accuracy | NLL | ECE |", "|---|---|---|---|---|---|"]
    lines += [f"| {name} | {v['ade']:.3f} / {v['fde']:.3f} | {v['top1_ade']:.3f} / {v['top1_fde']:.3f} | {v['top1_accuracy']:.3f} | "
              f"{v['nll']:.3f} | {v['ece']:.3f} |" for name, v in rows]
    return "\n".join(lines)
