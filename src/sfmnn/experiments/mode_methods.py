"""Mode models and sampled constant velocity on ETH/UCY (DESIGN 2.9): the table's columns
`SFM-NN real`, `SFM-NN modes@3`, `SFM-NN modes@20`, `CV-S@3` and `CV-S@20`.

Every model is trained leave-one-out: for a test scene, on <scene>/train with early stopping and
calibration on <scene>/val (both hold the four other scenes), and kept in the cache folder like FF
and LSTM. The state a mode starts from is the Predictor's: the Kalman filter of
sfmnn.predict.state_estimate over the whole observation (TrackingNoise defaults).

A multi-mode method returns (paths (N, K, 12, 2) m, probabilities (N, K)); sfmnn.experiments.benchmark
scores it best-of-K, most probable mode alone, and by the probabilities' calibration.

CV-S@K: constant velocity (the last displacement) turned by K headings drawn from N(0, spread^2)
(seed 0: the same windows get the same draws), the first always straight; spread chosen on the train split for the lowest
best-of-K ADE (a grid of 1-60 degrees).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from sfmnn.data import eth_ucy
from sfmnn.experiments.benchmark import Method
from sfmnn.experiments.per_scene import PerScene
from sfmnn.experiments.table_methods import cached_training
from sfmnn.learn.modes import ModeModel, ModeSpec, at_times, compiled_mode_logits, load_modes, save_modes
from sfmnn.learn.train_modes import ModeFitConfig, ModeWindows, fit_modes
from sfmnn.predict.mode_states import filter_inputs, filter_weights
from sfmnn.predict.state_estimate import TrackingNoise
from sfmnn.version import __version__

MODE_COLUMNS = {"SFM-NN real": ModeSpec(1), "SFM-NN modes@3": ModeSpec(3), "SFM-NN modes@20": ModeSpec(20, standing=True)}
CV_S_COLUMNS = {"CV-S@3": 3, "CV-S@20": 20}
SPREADS_DEG = (1, 2, 3, 5, 7, 10, 15, 20, 25, 30, 40, 50, 60)  # CV-S's grid of heading spreads


@dataclass(frozen=True)
class ModeTableConfig:
    """Which mode columns the table has and how they are trained."""

    columns: tuple[str, ...] = tuple(MODE_COLUMNS) + tuple(CV_S_COLUMNS)
    fit: ModeFitConfig = field(default_factory=ModeFitConfig)
    noise: TrackingNoise = field(default_factory=TrackingNoise)


def mode_windows(observed: np.ndarray, dt: float, future: np.ndarray | None = None, mask: np.ndarray | None = None,
                 noise: TrackingNoise = TrackingNoise(), origin: dict | None = None) -> tuple[np.ndarray, ModeWindows]:
    """(last observation (N, 2) m, ModeWindows relative to it) for observed positions (N, T, 2) m at
    dt s (T > BACKTEST + 1; sfmnn.learn.modes), with the true future (N, H, 2) and mask (N, H) if given (else one
    unscored step)."""
    observed = np.asarray(observed, np.float64)
    n, t = observed.shape[:2]
    last = observed[:, -1]
    rel = observed - last[:, None]
    wp, wv, _ = filter_weights(t, float(dt), noise)
    back_p, back_v, back_cov, tail, tail_mask = filter_inputs(rel, dt, noise)
    if future is None:
        future, mask = np.zeros((n, 1, 2)), np.zeros((n, 1), bool)
    windows = ModeWindows(
        p0=np.einsum("t,ntc->nc", wp, rel), v0=np.einsum("t,ntc->nc", wv, rel),
        future=np.asarray(future, np.float64) - last[:, None], mask=np.asarray(mask, bool),
        back_p=back_p, back_v=back_v, back_cov=back_cov, tail=tail, tail_mask=tail_mask, dt_obs=float(dt), origin=origin or {})
    return last, windows


_at_times = jax.jit(at_times, static_argnums=(0, 4, 5))  # (spec, params, p0, v0, dt_obs, count, back_v)


def predict_modes(model: ModeModel, observed: np.ndarray, dt: float, horizon_steps: int,
                  noise: TrackingNoise = TrackingNoise()) -> tuple[np.ndarray, np.ndarray]:
    """(paths (N, K, horizon_steps, 2) m at dt, 2 dt, .., probabilities (N, K)) of a mode model for
    observed positions (N, T, 2) m at dt s."""
    last, w = mode_windows(observed, dt, noise=noise)
    params = {k: jnp.asarray(v) for k, v in model.params.items()}
    a = {k: jnp.asarray(getattr(w, k), jnp.float32) for k in ("p0", "v0", "back_p", "back_v", "back_cov", "tail", "tail_mask")}
    paths = np.asarray(_at_times(model.spec, params, a["p0"], a["v0"], float(dt), horizon_steps, a["back_v"]), np.float64)
    logp = np.asarray(compiled_mode_logits(model.spec, params, a["v0"], a["back_p"], a["back_v"], a["back_cov"], a["tail"], a["tail_mask"], float(dt)),
                      np.float64)
    probs = np.exp(logp - logp.max(axis=1, keepdims=True))
    return last[:, None, None] + paths, probs / probs.sum(axis=1, keepdims=True)


def eth_ucy_mode_windows(data_dir, scene: str, split: str, protocol: str, noise: TrackingNoise) -> ModeWindows:
    """ModeWindows of one leave-one-out split of a scene at the benchmark's 0.4 s; scene "all": the
    split's files of all five scenes, each once (eth_ucy.pooled_windows). group: each window's file."""
    w = eth_ucy.pooled_windows(data_dir, split, protocol) if scene == "all" else eth_ucy.scene_windows(data_dir, scene, split, protocol)
    origin = {"data": "eth_ucy", "scene": scene, "split": split, "protocol": protocol}
    windows = mode_windows(w.observed, eth_ucy.STEP_S, w.future, w.mask, noise, origin)[1]
    return replace(windows, group=np.unique(w.source, return_inverse=True)[1].reshape(-1))


def cv_sampled(observed: np.ndarray, dt: float, k: int, spread: float, horizon_steps: int) -> np.ndarray:
    """CV-S paths (N, k, horizon_steps, 2) m: the last displacement's velocity turned by k headings
    (rad), the first 0, the others N(0, spread^2) from one generator of seed 0 (N x (k - 1) draws)."""
    observed = np.asarray(observed, np.float64)
    n = len(observed)
    v = (observed[:, -1] - observed[:, -2]) / dt
    turn = np.zeros((n, k))
    if k > 1:
        turn[:, 1:] = np.random.default_rng(0).normal(0.0, spread, (n, k - 1))
    c, s = np.cos(turn), np.sin(turn)
    vk = np.stack([c * v[:, None, 0] - s * v[:, None, 1], s * v[:, None, 0] + c * v[:, None, 1]], axis=-1)
    t = dt * np.arange(1, horizon_steps + 1)
    return observed[:, -1, None, None] + vk[:, :, None] * t[None, None, :, None]


def tune_spread(observed, future, mask, dt: float, k: int) -> float:
    """The heading spread (rad) of SPREADS_DEG with the lowest best-of-k ADE on these windows."""
    from sfmnn.experiments.metrics import best_of_k

    scores = [best_of_k(cv_sampled(observed, dt, k, np.radians(d), future.shape[1]), future, mask)[0].mean() for d in SPREADS_DEG]
    return float(np.radians(SPREADS_DEG[int(np.argmin(scores))]))


def mode_methods(data_dir, protocol: str, cfg: ModeTableConfig = ModeTableConfig(), cache: Path | None = None,
                 log=None) -> dict[str, Method]:
    """The table's mode columns (module docstring), each trained per left-out scene when first needed."""
    say = log or (lambda msg: None)
    where = (lambda name: None) if cache is None else (lambda name: cache / f"{name}.safetensors")
    methods: dict[str, Method] = {}
    horizon = eth_ucy.FUTURE_STEPS
    for name in cfg.columns:
        if name in MODE_COLUMNS:
            spec = MODE_COLUMNS[name]

            def train_scene(scene, spec=spec, name=name):
                record = {"sfmnn": __version__, "fit": asdict(cfg.fit), "noise": asdict(cfg.noise), "data": "eth_ucy leave-one-out",
                          "scene": scene, "protocol": protocol, "modes": spec.modes, "standing": spec.standing}

                def train():
                    say(f"training {name} leave-one-out for {scene}")
                    return fit_modes(spec, eth_ucy_mode_windows(data_dir, scene, "train", protocol, cfg.noise),
                                     eth_ucy_mode_windows(data_dir, scene, "val", protocol, cfg.noise), cfg.fit)

                name_in_cache = f"modes{spec.modes}{'s' if spec.standing else ''}_loo_{scene}_{protocol}"
                return cached_training(where(name_in_cache), record, train, load_modes, save_modes)

            def answer(model, observed, dt, spec=spec):
                paths, probs = predict_modes(model, observed, dt, horizon, cfg.noise)
                return paths[:, 0] if spec.modes == 1 else (paths, probs)

            methods[name] = PerScene(train_scene, answer, cost=1 + spec.modes / 2)  # training time grows with the modes
        elif name in CV_S_COLUMNS:
            k = CV_S_COLUMNS[name]

            def spread(scene, k=k):
                w = eth_ucy.scene_windows(data_dir, scene, "train", protocol)
                return tune_spread(w.observed, w.future, w.mask, eth_ucy.STEP_S, k)

            def answer(spread, observed, dt, k=k):
                return cv_sampled(observed, dt, k, spread, horizon), np.full((len(observed), k), 1.0 / k)

            methods[name] = PerScene(spread, answer, cost=0.1)
    return methods


__all__ = ["CV_S_COLUMNS", "MODE_COLUMNS", "ModeTableConfig", "cv_sampled", "mode_methods", "mode_windows", "predict_modes", "tune_spread"]
