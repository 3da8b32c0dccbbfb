"""Learned baselines of the paper's Table I: a feed-forward network (FF) and an LSTM encoder-decoder.

Both map 8 observed positions at 0.4 s to 12 future positions at 0.4 s, like Schoeller et al. 2020, from
whom the paper quotes its FF and LSTM columns. Inputs are translation invariant: the 7 displacements
between consecutive observations (m per 0.4 s step). Both networks emit 12 per-step displacements,
summed into offsets from the last observation, so a model trained in one scene's coordinates applies
in any other. There is no rotation to a canonical heading and no data augmentation. Sizes and training
settings are this project's choices (Schoeller et al.'s are not reproduced here in detail).

    FF:    the 14 input numbers -> dense ReLU layers -> 24 numbers (12 displacements).
    LSTM:  a ReLU embedding of each displacement (Social-LSTM's phi), an encoder cell over the 7
           observed displacements, then a decoder cell started from the encoder's (h, c) that feeds
           its own previous displacement back (the vanilla LSTM of Social-GAN), read out linearly.

Training minimises the masked ADE (per window: mean displacement over its scored future steps; mean
over windows) with global-norm gradient clipping and Adam; each epoch is one compiled lax.scan over
shuffled minibatches, and the parameters of the epoch with the best validation ADE are kept (early
stopping after `patience` epochs without improvement). Same windows and config give the same parameters bit for bit.

Files: sfmnn kind "baseline", format version 1: tensors "params/<name>" (float32) and meta
{"kind": "ff" | "lstm", "sizes", "training", "trained_on", "metrics"}.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path
from typing import ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from sfmnn import files
from sfmnn.data import eth_ucy
from sfmnn.data.synthetic import TRAIN, VAL, Dataset
from sfmnn.errors import DataFileError, InputError
from sfmnn.learn.minibatch import minibatch_epoch

KIND = "baseline"
VERSION = 1
OBS_STEPS, FUTURE_STEPS = eth_ucy.OBS_STEPS, eth_ucy.FUTURE_STEPS
SUBSAMPLE = 4  # synthetic samples (0.1 s) per benchmark step (0.4 s)
_EPS = 1e-12  # m^2, keeps the distance differentiable at zero error
Params = dict[str, jnp.ndarray]


@dataclass(frozen=True)
class FFSpec:
    """Feed-forward network: widths of its ReLU hidden layers."""

    kind: ClassVar[str] = "ff"
    hidden: tuple[int, ...] = (64, 64)

    def __post_init__(self):
        object.__setattr__(self, "hidden", tuple(self.hidden))
        if not (self.hidden and all(isinstance(w, int) and w >= 1 for w in self.hidden)):
            raise InputError(f"FF hidden widths must be whole numbers >= 1, got {self.hidden}")


@dataclass(frozen=True)
class LSTMSpec:
    """LSTM encoder-decoder: displacement embedding size and cell state size (one layer each)."""

    kind: ClassVar[str] = "lstm"
    embed: int = 16
    hidden: int = 32

    def __post_init__(self):
        if not all(isinstance(v, int) and v >= 1 for v in (self.embed, self.hidden)):
            raise InputError(f"LSTM embed and hidden must be whole numbers >= 1, got {self.embed}, {self.hidden}")


Spec = FFSpec | LSTMSpec
SPECS = {"ff": FFSpec, "lstm": LSTMSpec}


@dataclass(frozen=True)
class FitConfig:
    """How a baseline is trained."""

    epochs: int = 60  # most passes over the training windows
    patience: int = 8  # stop after this many epochs without a better validation ADE
    batch: int = 128  # windows per Adam step (a last partial batch is weighted by its size)
    lr: float = 1e-3  # Adam learning rate
    clip: float = 1.0  # global gradient-norm clip before Adam
    seed: int = 0  # initial weights and shuffling

    def __post_init__(self):
        for name in ("epochs", "patience", "batch", "seed"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < (0 if name == "seed" else 1):
                raise InputError(f"{name} must be a whole number >= {0 if name == 'seed' else 1}, got {value}")
        if not (self.lr > 0 and self.clip > 0):
            raise InputError(f"lr and clip must be > 0, got {self.lr}, {self.clip}")


def _checked_observed(observed) -> np.ndarray:
    """Observed positions as a float (N, 8, 2) array; raises InputError for another shape or NaN."""
    observed = np.asarray(observed, dtype=float)
    if observed.ndim != 3 or observed.shape[1:] != (OBS_STEPS, 2):
        raise InputError(f"observed must have shape (N, {OBS_STEPS}, 2), got {observed.shape}")
    if not np.isfinite(observed).all():
        raise InputError("observed positions must be finite")
    return observed


@dataclass(frozen=True)
class WindowSet:
    """Training or evaluation windows and where they came from."""

    observed: np.ndarray  # (N, 8, 2) positions, m, every 0.4 s
    future: np.ndarray  # (N, 12, 2) positions, m, the next 12 steps; NaN where mask is False
    mask: np.ndarray  # (N, 12) bool, True at scored (present) future steps
    origin: dict  # what the windows are, for the model's record

    def __post_init__(self):
        observed = _checked_observed(self.observed)
        future, mask = np.asarray(self.future, dtype=float), np.asarray(self.mask, dtype=bool)
        if future.shape != (len(observed), FUTURE_STEPS, 2) or mask.shape != future.shape[:2]:
            raise InputError(f"future must be (N, {FUTURE_STEPS}, 2) and mask (N, {FUTURE_STEPS}) for"
                             f" {len(observed)} windows, got {future.shape}, {mask.shape}")
        if not (mask.any(axis=1).all() and np.isfinite(future[mask]).all()):
            raise InputError("every window needs a scored future step, and scored positions must be finite")
        object.__setattr__(self, "observed", observed)
        object.__setattr__(self, "future", np.where(mask[..., None], future, np.nan))
        object.__setattr__(self, "mask", mask)

    def __len__(self) -> int:
        return len(self.observed)


class BaselineEpochReport(NamedTuple):
    """What the progress callback is told after each epoch (epoch counts from 1)."""

    epoch: int
    train_loss: float  # mean masked ADE of the epoch's batches, m
    val_ade: float  # validation ADE after the epoch, m
    seconds: float  # since fit started


@dataclass(frozen=True)
class Baseline:
    """A trained FF or LSTM: spec, float32 parameters, training config, data record, metrics."""

    spec: Spec
    params: dict[str, np.ndarray]
    config: FitConfig
    trained_on: dict
    metrics: dict

    def predict(self, observed: np.ndarray) -> np.ndarray:
        """Absolute future positions (N, 12, 2) m for observed positions (N, 8, 2) m at 0.4 s."""
        return predict(self.spec, self.params, observed)


def param_shapes(spec: Spec) -> dict[str, tuple[int, ...]]:
    """Name -> shape of every parameter of the network."""
    if isinstance(spec, FFSpec):
        widths = (2 * (OBS_STEPS - 1), *spec.hidden, 2 * FUTURE_STEPS)
        layers = enumerate(zip(widths[:-1], widths[1:]))
        return {name: shape for k, (a, b) in layers for name, shape in ((f"ff/{k}/W", (a, b)), (f"ff/{k}/b", (b,)))}
    e, h = spec.embed, spec.hidden
    cells = {f"{c}/{n}": s for c in ("enc", "dec") for n, s in (("W_x", (e, 4 * h)), ("W_h", (h, 4 * h)), ("b", (4 * h,)))}
    return {"embed/W": (2, e), "embed/b": (e,), **cells, "out/W": (h, 2), "out/b": (2,)}


def init_params(spec: Spec, key: jax.Array) -> Params:
    """Glorot-uniform weights, zero biases (LSTM forget-gate biases 1), float32."""
    shapes = param_shapes(spec)
    keys = dict(zip(shapes, jax.random.split(key, len(shapes))))
    params = {}
    for name, shape in shapes.items():
        if len(shape) == 2:
            limit = np.sqrt(6.0 / sum(shape))
            params[name] = jax.random.uniform(keys[name], shape, jnp.float32, -limit, limit)
        else:
            params[name] = jnp.zeros(shape, jnp.float32)
    for cell in ("enc", "dec") if isinstance(spec, LSTMSpec) else ():
        h = spec.hidden
        params[f"{cell}/b"] = params[f"{cell}/b"].at[h : 2 * h].set(1.0)
    return params


def lstm_cell(
    W_x: jnp.ndarray, W_h: jnp.ndarray, b: jnp.ndarray, x: jnp.ndarray, h: jnp.ndarray, c: jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """One LSTM step. x (..., E), h and c (..., H); W_x (E, 4H), W_h (H, 4H), b (4H,), gates in the
    order input, forget, candidate, output: c' = f c + i g, h' = o tanh(c'). Returns (h', c')."""
    i, f, g, o = jnp.split(x @ W_x + h @ W_h + b, 4, axis=-1)
    c = jax.nn.sigmoid(f) * c + jax.nn.sigmoid(i) * jnp.tanh(g)
    return jax.nn.sigmoid(o) * jnp.tanh(c), c


def _displacements(spec: Spec, params: Params, d_obs: jnp.ndarray) -> jnp.ndarray:
    """Predicted per-step displacements (N, 12, 2) m from observed ones (N, 7, 2) m."""
    if isinstance(spec, FFSpec):
        x = d_obs.reshape(d_obs.shape[0], -1)
        for k in range(len(spec.hidden) + 1):
            x = x @ params[f"ff/{k}/W"] + params[f"ff/{k}/b"]
            x = jax.nn.relu(x) if k < len(spec.hidden) else x
        return x.reshape(-1, FUTURE_STEPS, 2)

    def embed(d):
        return jax.nn.relu(d @ params["embed/W"] + params["embed/b"])

    def cell(name, x, h, c):
        return lstm_cell(params[f"{name}/W_x"], params[f"{name}/W_h"], params[f"{name}/b"], x, h, c)

    def encode(state, d):
        return cell("enc", embed(d), *state), None

    def decode(carry, _):
        d, h, c = carry
        h, c = cell("dec", embed(d), h, c)
        d = h @ params["out/W"] + params["out/b"]
        return (d, h, c), d

    zeros = jnp.zeros((d_obs.shape[0], spec.hidden), d_obs.dtype)
    (h, c), _ = jax.lax.scan(encode, (zeros, zeros), jnp.swapaxes(d_obs, 0, 1))
    _, d_future = jax.lax.scan(decode, (d_obs[:, -1], h, c), None, length=FUTURE_STEPS)
    return jnp.swapaxes(d_future, 0, 1)


def _offsets(spec: Spec, params: Params, d_obs: jnp.ndarray) -> jnp.ndarray:
    """Predicted future positions relative to the last observation, (N, 12, 2) m."""
    return jnp.cumsum(_displacements(spec, params, d_obs), axis=1)


@lru_cache(maxsize=16)
def _offsets_fn(spec: Spec):
    return jax.jit(lambda params, d_obs: _offsets(spec, params, d_obs))


def predict(spec: Spec, params: dict, observed: np.ndarray) -> np.ndarray:
    """Absolute future positions (N, 12, 2) m at 0.4 s steps for observed positions (N, 8, 2) m at 0.4 s."""
    observed = _checked_observed(observed)
    d_obs = jnp.asarray(np.diff(observed, axis=1), jnp.float32)
    params = {k: jnp.asarray(v, jnp.float32) for k, v in params.items()}
    return observed[:, -1:] + np.asarray(_offsets_fn(spec)(params, d_obs), dtype=float)


def eth_ucy_windows(data_dir: str | Path, scene: str, split: str, protocol: eth_ucy.Protocol = "schoeller") -> WindowSet:
    """Benchmark windows of one leave-one-out split of an ETH/UCY scene: ``<data_dir>/<scene>/<split>``.

    Leave-one-out use: train on split "train", select on "val" (both hold the other four scenes), test on
    "test". protocol as in eth_ucy.benchmark_windows (the default keeps windows with >= 2 future steps).
    """
    w = eth_ucy.scene_windows(data_dir, scene, split, protocol)
    origin = {"data": "eth_ucy", "scene": scene, "split": split, "protocol": protocol}
    return WindowSet(w.observed, w.future, w.mask, origin)


def synthetic_windows(data: Dataset, part: int, min_future: int = 2, stride: int = 1) -> WindowSet:
    """Windows of the runs in `part` (TRAIN or VAL) of a simulated Dataset, at 0.4 s.

    Each run is subsampled to every 4th sample (data.dt must be 0.1 s); windows of 8 observed + 12 future
    steps start at every `stride`-th sample (stride 1: every 4 sliding phases), must have all 8 observed
    steps inside the run and at least `min_future` future steps (the rest is masked, as past a run's end).
    """
    if part not in (TRAIN, VAL):
        raise InputError(f"part must be TRAIN ({TRAIN}) or VAL ({VAL}), got {part}")
    if not np.isclose(data.dt * SUBSAMPLE, eth_ucy.STEP_S):
        raise InputError(f"synthetic windows need dt = {eth_ucy.STEP_S / SUBSAMPLE} s, the dataset has {data.dt} s")
    if not (isinstance(min_future, int) and 1 <= min_future <= FUTURE_STEPS
            and isinstance(stride, int) and stride >= 1):
        raise InputError(f"need 1 <= min_future <= {FUTURE_STEPS} and stride >= 1, got {min_future}, {stride}")
    runs = data.runs(part)
    positions, length = np.asarray(data.positions, float)[runs], np.asarray(data.length)[runs]
    starts = np.arange(0, positions.shape[1], stride)
    index = starts[:, None] + SUBSAMPLE * np.arange(OBS_STEPS + FUTURE_STEPS)  # (W, 20) samples
    present = index[None] < length[:, None, None]  # (R, W, 20)
    keep = present[..., : OBS_STEPS + min_future].all(axis=-1)  # (R, W)
    r, w = np.nonzero(keep)
    steps = positions[r[:, None], np.minimum(index[w], positions.shape[1] - 1)]  # (N, 20, 2)
    mask = present[r, w, OBS_STEPS:]
    origin = {"data": "synthetic", "scene": data.scene.name, "sims": data.sims, "seed": data.seed,
              "part": "train" if part == TRAIN else "val", "min_future": min_future, "stride": stride}
    return WindowSet(steps[:, :OBS_STEPS], steps[:, OBS_STEPS:], mask, origin)


def _arrays(windows: WindowSet):
    """Network inputs and targets in float32: observed displacements, future offsets (0 where unscored), mask."""
    d_obs = np.diff(windows.observed, axis=1)
    offsets = np.where(windows.mask[..., None], windows.future - windows.observed[:, -1:], 0.0)
    return tuple(jnp.asarray(a, jnp.float32) for a in (d_obs, offsets)) + (jnp.asarray(windows.mask, jnp.float32),)


def _window_errors(spec, params, d_obs, offsets, mask):
    """Per-window (ADE, FDE), m: (N,) each, over scored steps only."""
    dist = jnp.sqrt(jnp.sum((_offsets(spec, params, d_obs) - offsets) ** 2, axis=-1) + _EPS) * mask
    last = FUTURE_STEPS - 1 - jnp.argmax(mask[:, ::-1], axis=1)
    return dist.sum(axis=1) / mask.sum(axis=1), jnp.take_along_axis(dist, last[:, None], axis=1)[:, 0]


@lru_cache(maxsize=16)
def _epoch_fn(spec: Spec, batch: int, lr: float, clip: float):
    """Compiled epoch: clipped Adam over shuffled minibatches (sfmnn.learn.minibatch)."""
    optimizer = optax.chain(optax.clip_by_global_norm(clip), optax.adam(lr))

    def loss(params, d_obs, offsets, mask, weight):
        ade, _ = _window_errors(spec, params, d_obs, offsets, mask)
        return jnp.sum(weight * ade) / jnp.sum(weight)

    grad = jax.value_and_grad(loss)

    @jax.jit
    def epoch(params, opt_state, key, d_obs, offsets, mask):
        return minibatch_epoch(grad, optimizer, params, opt_state, key, (d_obs, offsets, mask), batch)

    return epoch, optimizer


@lru_cache(maxsize=16)
def _errors_fn(spec: Spec):
    """Compiled mean (ADE, FDE), m, of a window set's arrays."""

    def errors(params, d_obs, offsets, mask):
        return tuple(e.mean() for e in _window_errors(spec, params, d_obs, offsets, mask))

    return jax.jit(errors)


def fit(
    spec: Spec,
    train: WindowSet,
    val: WindowSet,
    config: FitConfig = FitConfig(),
    progress: Callable[[BaselineEpochReport], None] | None = None,
) -> Baseline:
    """Train `spec` on `train`, keeping the epoch with the lowest ADE on `val`. Returns the Baseline.

    metrics: val_ade / val_fde (m, kept epoch), train_ade (m, kept epoch, all training windows),
    best_epoch, epochs_run, train_windows, val_windows, seconds (wall time of this call).
    """
    start = time.perf_counter()
    if len(train) == 0 or len(val) == 0:
        raise InputError(f"need training and validation windows, got {len(train)} and {len(val)}")
    data_train, data_val = _arrays(train), _arrays(val)
    init_key, shuffle_key = jax.random.split(jax.random.key(config.seed))
    params = init_params(spec, init_key)
    epoch_fn, optimizer = _epoch_fn(spec, config.batch, config.lr, config.clip)
    errors = _errors_fn(spec)
    opt_state = optimizer.init(params)
    best, best_ade, best_epoch, epoch = params, np.inf, 0, 0
    for epoch in range(1, config.epochs + 1):
        params, opt_state, loss = epoch_fn(params, opt_state, jax.random.fold_in(shuffle_key, epoch), *data_train)
        val_ade = float(errors(params, *data_val)[0])
        if not (np.isfinite(float(loss)) and np.isfinite(val_ade)):
            raise InputError(f"training diverged at epoch {epoch} (loss {float(loss)}); lower lr")
        if progress is not None:
            progress(BaselineEpochReport(epoch, float(loss), val_ade, time.perf_counter() - start))
        if val_ade < best_ade:
            best, best_ade, best_epoch = params, val_ade, epoch
        elif epoch - best_epoch >= config.patience:
            break
    val_ade, val_fde = (float(e) for e in errors(best, *data_val))
    metrics = {"val_ade": val_ade, "val_fde": val_fde, "train_ade": float(errors(best, *data_train)[0]),
               "best_epoch": best_epoch, "epochs_run": epoch, "train_windows": len(train),
               "val_windows": len(val), "seconds": time.perf_counter() - start}
    params = {k: np.asarray(v, np.float32) for k, v in best.items()}
    return Baseline(spec, params, config, {"train": train.origin, "val": val.origin}, metrics)


def save_baseline(path: str | Path, model: Baseline) -> Path:
    """Write a trained baseline to an sfmnn file of kind "baseline" (atomically)."""
    tensors = {f"params/{k}": np.asarray(v, np.float32) for k, v in model.params.items()}
    meta = {"kind": model.spec.kind, "sizes": asdict(model.spec), "training": asdict(model.config),
            "trained_on": model.trained_on, "metrics": model.metrics}
    return files.save(path, tensors, KIND, VERSION, meta)


def load_baseline(path: str | Path) -> Baseline:
    """Read a baseline file; raises DataFileError naming the file if anything does not fit the network."""
    tensors, meta = files.load(path, KIND, VERSION)
    try:
        spec = SPECS[meta["kind"]](**meta["sizes"])
        config = FitConfig(**meta["training"])
        trained_on, metrics = dict(meta["trained_on"]), dict(meta["metrics"])
    except (KeyError, TypeError, ValueError) as exc:  # InputError is a ValueError
        raise DataFileError(path, f"baseline metadata is incomplete or invalid ({exc})") from None
    shapes = param_shapes(spec)
    expected = {f"params/{k}" for k in shapes}
    if set(tensors) != expected:
        odd = sorted(set(tensors) ^ expected)
        raise DataFileError(path, f"tensors {odd} do not fit a {spec.kind} of sizes {asdict(spec)}")
    params = {k: files.require(path, tensors, f"params/{k}", shape, np.float32).astype(np.float32)
              for k, shape in shapes.items()}
    return Baseline(spec, params, config, trained_on, metrics)
