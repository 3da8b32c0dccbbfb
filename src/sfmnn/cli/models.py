"""sfmnn inspect and sfmnn models: what a model's weights mean, which models ship."""

import dataclasses
from pathlib import Path

from sfmnn.cli.common import emit, model_file, plural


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


def _modes_text(path: Path, model) -> str:
    from sfmnn.learn.modes import BACKTEST, filter_readout, readout

    rows = readout(model.spec, model.params)
    speed, f = model.params["speed"], filter_readout(model.params)
    lines = [f"{path.name}: a mode model of {plural(model.spec.modes, 'mode')} (sfmnn.learn.modes), most probable first, "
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
        path = model_file(args.model)
    if file_kind(path) == "social":
        from sfmnn.learn.social import load_social

        model = load_social(path)
        law = model.law
        emit(args, {"kind": "social", "law": dataclasses.asdict(law), "training": model.training, "trained_on": model.trained_on},
              f"{path.name}: the pedestrians' anisotropic repulsion (sfmnn.learn.social): strength V0 {law.V0:.3g} m^2/s^2, "
              f"range sigma {law.sigma:.3g} m, the other's step taken {law.dt_s:.3g} s ahead, field of view "
              f"{law.phi_deg:g} deg (weight {law.c:.3g} outside it)")
        return
    if file_kind(path) == "modes":
        from sfmnn.learn.modes import filter_readout, load_modes, readout

        model = load_modes(path)
        emit(args, {"kind": "modes", "modes": readout(model.spec, model.params), "filter": filter_readout(model.params),
                     "metrics": model.metrics,
                     "trained_on": model.trained_on}, _modes_text(path, model))
        return
    from sfmnn.experiments.readout_notes import readout_notes

    info = describe(path)
    flat = {k: info["readout"].get(k) for k in ("v_d", "tau", "inv_tau", "A", "B")} | info | {"notes": readout_notes(info["readout"])}
    emit(args, flat, _readout_text(info))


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
    emit(args, {"models": models}, "\n".join(lines) or "no shipped models in this installation")


def add_commands(command) -> None:
    """inspect, models."""
    p = command("inspect", cmd_inspect, "what a model's weights mean in physical units (v_d, tau, A, B)")
    p.add_argument("model", help="a model file, or a shipped model's name (sfmnn models; `social`: the shipped social branch)")

    command("models", cmd_models, "the models shipped with sfmnn: name, network, what each is for, file")
