"""The methods of the benchmark table: CV, CA, FF and LSTM (trained on synthetic data and leave-one-out
on ETH/UCY), and SFM-NN models rolled out from 1 s of observation (DESIGN 2.8).

Learned baselines are trained when first needed and kept in a cache folder (reused when their training
config and data match), so a second table costs only the predictions.
"""

import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from sfmnn.data.eth_ucy import resample
from sfmnn.data.simulate import SimConfig, simulate
from sfmnn.data.synthetic import TRAIN, VAL
from sfmnn.errors import DataFileError, InputError
from sfmnn.experiments.baselines import constant_acceleration, constant_velocity
from sfmnn.experiments.benchmark import Method, horizon_times, sample_path
from sfmnn.experiments.learned_baselines import FFSpec, FitConfig, LSTMSpec, eth_ucy_windows, fit, load_baseline, save_baseline, synthetic_windows
from sfmnn.experiments.per_scene import PerScene
from sfmnn.learn.model import Model
from sfmnn.learn.nets import DT
from sfmnn.predict.dynamics import rollout
from sfmnn.predict.predictor import Predictor
from sfmnn.world.scenes import make_scene

LEARNED = ("synthetic", "loo")  # FF/LSTM trainings: on the synthetic open data, and leave-one-out on ETH/UCY
LOO_COST = {"FF": 1.0, "LSTM": 10.0}  # relative training times (sfmnn.experiments.per_scene: the longest start first)


@dataclass(frozen=True)
class TableConfig:
    """Which learned baselines the table trains, and how."""

    learned: tuple[str, ...] = LEARNED  # subset of LEARNED; () for CV, CA and SFM-NN only
    fit: FitConfig = field(default_factory=FitConfig)  # FF/LSTM training
    synthetic: SimConfig = field(default_factory=lambda: SimConfig(sims=800, seed=0))  # their synthetic data
    protocol: str = "schoeller"  # windows the leave-one-out baselines train on

    def __post_init__(self):
        unknown = set(self.learned) - set(LEARNED)
        if unknown:
            raise InputError(f"unknown learned baselines {sorted(unknown)}; choose from {', '.join(LEARNED)}")


def sfmnn_method(model: Model) -> Method:
    """SFM-NN as in the paper: the last 1 s (10 samples at 0.1 s, resampled from the observations),
    rolled out open loop over the horizon, read at the benchmark times."""
    scale = model.accel_scale
    if model.spec.kind != "net1":
        raise InputError(f"the ETH/UCY table needs a net1 model (open space, no goals), got {model.spec.kind}")

    def predict(observed, dt, scene):
        windows = resample(observed, dt, DT, n_out=10)
        steps = int(np.ceil(len(horizon_times(dt)) * dt / DT - 1e-9))
        path = np.asarray(rollout(model.spec, model.params, windows, steps=steps, accel_scale=scale))
        return sample_path(path, DT, horizon_times(dt))

    return predict


def predictor_method(predictor: Predictor, joint: bool = False) -> Method:
    """A Predictor as a benchmark method: the product's own path from observations to positions
    (the state estimate from the whole observation, the input rules, the compiled rollout), read at
    the benchmark's times; joint: everyone the method is given predicted together (a TrajNet++ scene's
    primary and neighbours; the ETH/UCY table gives each window alone)."""

    def predict(observed, dt, scene):
        times = horizon_times(dt)
        return predictor.predict(observed, dt=dt, horizon=float(times[-1]), step=dt, joint=joint).positions

    return predict


def predictor_modes_method(predictor: Predictor) -> Method:
    """A mode model's Predictor as a multi-mode benchmark method: (its K paths (N, K, 12, 2) m at the
    benchmark's times, their probabilities (N, K)), most probable first."""

    def predict(observed, dt, scene):
        times = horizon_times(dt)
        pred = predictor.predict(observed, dt=dt, horizon=float(times[-1]), step=dt)
        return pred.mode_paths, pred.mode_probs

    return predict


def cached_training(path: Path | None, record: dict, train, load=load_baseline, save=save_baseline):
    """A trained model (a dataclass with a `trained_on` field: an FF/LSTM baseline by default, or
    pass its file's load and save) from `path` if it was trained as `record` says (same config and
    data), else train() it, stamp it with `record` and save it there."""
    record = json.loads(json.dumps(record))  # as it reads back from a file (tuples become lists)
    if path is not None and path.exists():
        try:
            model = load(path)
            if model.trained_on == record:
                return model
        except DataFileError:
            pass  # a damaged or foreign cache entry is retrained and replaced
    model = replace(train(), trained_on=record)
    if path is not None:
        save(path, model)
    return model


def learned_methods(data_dir, cfg: TableConfig, cache: Path | None = None, log=None) -> dict[str, Method]:
    """FF and LSTM columns: "<net> (synthetic)" trained once on cfg.synthetic, "<net> (LOO)" trained per scene."""
    say = log or (lambda msg: None)
    specs = {"FF": FFSpec(), "LSTM": LSTMSpec()}
    methods: dict[str, Method] = {}
    where = (lambda name: None) if cache is None else (lambda name: cache / f"{name}.safetensors")
    if "synthetic" in cfg.learned:
        record = {"fit": asdict(cfg.fit), "data": "synthetic open", "sim": asdict(cfg.synthetic)}
        data = []  # simulated on first need, then shared by FF and LSTM

        def trainer(name, spec):
            def train():
                if not data:
                    data.append(simulate(make_scene("open"), cfg.synthetic))
                say(f"training {name} on synthetic open data")
                return fit(spec, synthetic_windows(data[0], TRAIN), synthetic_windows(data[0], VAL), cfg.fit)
            return train

        for name, spec in specs.items():
            model = cached_training(where(f"{spec.kind}_synthetic"), record | {"sizes": asdict(spec)}, trainer(name, spec))
            methods[f"{name} (synthetic)"] = lambda o, dt, scene, m=model: m.predict(o)
    if "loo" in cfg.learned:
        for name, spec in specs.items():
            def per_scene(scene, spec=spec, name=name):
                record = {"fit": asdict(cfg.fit), "data": "eth_ucy leave-one-out", "scene": scene,
                          "protocol": cfg.protocol, "sizes": asdict(spec)}

                def train():
                    say(f"training {name} leave-one-out for {scene}")
                    return fit(spec, eth_ucy_windows(data_dir, scene, "train", cfg.protocol),
                               eth_ucy_windows(data_dir, scene, "val", cfg.protocol), cfg.fit)
                return cached_training(where(f"{spec.kind}_loo_{scene}"), record, train)
            methods[f"{name} (LOO)"] = PerScene(per_scene, lambda model, observed, dt: model.predict(observed), LOO_COST[name])
    return methods


def table_methods(data_dir, models: dict[str, Model | Predictor], cfg: TableConfig = TableConfig(), cache: Path | None = None,
                  log=None) -> dict[str, Method]:
    """Every column of the table: CV, CA, the learned baselines, then each SFM-NN column by its name: a
    Model is rolled out from the paper's input (`sfmnn_method`), a Predictor answers as it does for
    users (`predictor_method`)."""
    methods: dict[str, Method] = {
        "CV": lambda o, dt, scene: constant_velocity(o, dt),
        "CA": lambda o, dt, scene: constant_acceleration(o, dt, velocity_estimate="central"),
    }
    methods |= learned_methods(data_dir, cfg, cache, log)
    methods |= {name: predictor_method(m) if isinstance(m, Predictor) else sfmnn_method(m) for name, m in models.items()}
    return methods
