"""Fitting Net1/Net2 as the paper (Adam, lr 0.005, batch 128, 300 epochs, MSE, 70/30 split by run).

Each epoch is one compiled call: the training samples, packed into one (N, F) array, are gathered in the
epoch's order and a jax.lax.scan runs the Adam steps over the batches (for a network this small,
dispatching each step from Python would cost more than the step; bench/train.py measures the whole).
The order is a permutation drawn on the host by Generator([seed, epoch]) (epoch_order), so the result
is bit for bit the same for a seed, and a run resumed from its checkpoint (written atomically after
every epoch) ends where the uninterrupted run ends. A last partial batch is kept and weighted by its size (as Keras does).

Target. The default is "accel": the total force per unit mass, m/s^2. Mass is not observable from
positions and every simulated run draws its own m (50-90 kg): with the paper's "force" (N), windows that
look alike carry forces that differ by the unseen mass, an irreducible error, and the weights mean m/tau
for some average m. Per unit mass the attraction (v_d e_d - v)/tau involves no mass, the rollout
integrates the output as it is (v += a dt), and the read-out gives tau in s without a mass. The wall term
per unit mass is A/m, which keeps an irreducible part where m varies; the read-out converts it to N with
the harmonic mean of the training runs' masses (context["mass_ref"]). Metrics report both units: the
per-unit-mass MSE and the MSE of m a in N^2 (with each run's true m), beside the paper's quoted training
MSE. All MSEs are means over samples and both components.

Measured on data from one fixed m, v_d, tau, A, B (tests/test_train.py; Net2 from the "physical"
start): with a constant learning rate
the weights keep jittering, and the fit settles where the output is least sensitive to that, which
shrinks the learned forces a little: tau reads 5-7% high and A 4-5% low at the paper's lr 0.005
(about 15% and 6% at lr 0.02, 5% and 3% at lr 0.001); v_d and B come out within 1%.
"""

import hashlib
import time
from collections.abc import Callable
from dataclasses import asdict, replace
from functools import lru_cache
from os import PathLike
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from sfmnn import files
from sfmnn.data.synthetic import TRAIN, VAL, Dataset, load_dataset
from sfmnn.errors import DataFileError, InputError
from sfmnn.learn.checkpoint import check_same_run, optimizer_tensors, restore_optimizer
from sfmnn.learn.checkpoint import checkpoint_epoch as epochs_in_checkpoint
from sfmnn.learn.features import WINDOW, Features, Samples, dataset_samples
from sfmnn.learn.model import Model
from sfmnn.learn.nets import NetSpec, Params, apply, check_params, init
from sfmnn.learn.train_config import History, TrainConfig

CHECKPOINT_KIND = "checkpoint"
CHECKPOINT_VERSION = 1
PAPER_TRAIN_MSE = {"net1": 8.98e-5, "net2": 1.20e-3}  # quoted training MSE, paper section IV


class EpochReport(NamedTuple):
    """What the progress callback is told after each epoch (epoch counts from 1)."""

    epoch: int
    epochs: int
    train_mse: float  # mean batch loss over the epoch, target units
    val_mse: float  # validation MSE after the epoch, target units
    seconds: float  # since this call of fit/train started


Progress = Callable[[EpochReport], None]


def _optimizer(cfg: TrainConfig):
    return optax.adam(cfg.lr, b1=cfg.b1, b2=cfg.b2, eps=cfg.eps)


def batch_loss(spec: NetSpec, params: Params, x: Features, y, w):
    """The training loss: MSE over samples weighted by w (N,) (0 for padding), mean of both components."""
    err = apply(spec, params, x) - y
    return jnp.sum(w[:, None] * err * err) / (2.0 * jnp.maximum(jnp.sum(w), 1.0))


def _pack(x: Features) -> jnp.ndarray:
    """All features of N samples side by side, (N, F) float32: one gather per epoch instead of six."""
    n = x.dP.shape[0]
    return jnp.concatenate([jnp.asarray(a, jnp.float32).reshape(n, -1) for a in x], axis=1)


def _unpack(X, walls: int) -> Features:
    """Inverse of _pack for W = walls wall segments."""
    sizes = (2 * WINDOW, WINDOW - 1, 2, 2, walls, 2 * walls)
    cuts = np.cumsum(sizes)[:-1]
    dP, D, dp1, e_d, d_w, n_w = jnp.split(X, cuts, axis=1)
    n = X.shape[0]
    return Features(dP.reshape(n, WINDOW, 2), D, dp1, e_d, d_w, n_w.reshape(n, walls, 2))


def epoch_order(seed: int, epoch: int, n: int, batch: int) -> np.ndarray:
    """The order samples are visited in during `epoch`: a permutation of n from Generator([seed, epoch]),
    padded with index 0 to whole batches, (steps * batch,) int32. (Drawn on the host by numpy: a
    jax.random.permutation on the CPU took longer than the epoch's Adam steps.)"""
    order = np.zeros(-(-n // batch) * batch, np.int32)
    order[:n] = np.random.default_rng([seed, epoch]).permutation(n)
    return order


@lru_cache(maxsize=16)
def _epoch_fn(spec: NetSpec, walls: int, batch: int, lr: float, b1: float, b2: float, eps: float):
    """Compiled epoch: gather the samples in `order`, then a scan of Adam steps over the batches."""
    optimizer = optax.adam(lr, b1=b1, b2=b2, eps=eps)
    grad = jax.value_and_grad(lambda p, X, y, w: batch_loss(spec, p, _unpack(X, walls), y, w))

    @jax.jit
    def epoch(params, opt_state, order, X, y):
        n, steps = y.shape[0], order.shape[0] // batch
        Xs = X.at[order].get(mode="promise_in_bounds").reshape(steps, batch, -1)
        ys = y.at[order].get(mode="promise_in_bounds").reshape(steps, batch, 2)
        ws = (jnp.arange(steps * batch) < n).astype(y.dtype).reshape(steps, batch)

        def step(carry, xs):
            params, opt_state = carry
            Xb, yb, wb = xs
            loss, g = grad(params, Xb, yb, wb)
            updates, opt_state = optimizer.update(g, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), loss * jnp.sum(wb)

        (params, opt_state), losses = jax.lax.scan(step, (params, opt_state), (Xs, ys, ws))
        return params, opt_state, jnp.sum(losses) / n

    return epoch


@lru_cache(maxsize=16)
def _mse_fn(spec: NetSpec):
    return jax.jit(lambda params, x, y: batch_loss(spec, params, x, y, jnp.ones(y.shape[0], y.dtype)))


def mse(spec: NetSpec, params: Params, x: Features, y) -> float:
    """Mean squared error of the network on samples x with targets y (N, 2), target units."""
    return float(_mse_fn(spec)(params, jax.tree_util.tree_map(jnp.asarray, x), jnp.asarray(y)))


def _digest(*arrays) -> str:
    return files.tensors_digest({str(i): np.asarray(a) for i, a in enumerate(arrays)})


def _save_checkpoint(path, cfg: TrainConfig, digest: str, params, opt_state, train_hist, val_hist):
    tensors = {f"params/{k}": np.asarray(v) for k, v in params.items()} | optimizer_tensors(opt_state)
    tensors |= {"history/train_mse": np.asarray(train_hist, np.float32), "history/val_mse": np.asarray(val_hist, np.float32)}
    meta = {"config": asdict(cfg), "epoch": len(train_hist), "data_digest": digest}
    files.save(path, tensors, CHECKPOINT_KIND, CHECKPOINT_VERSION, meta)


def _load_checkpoint(path, cfg: TrainConfig, digest: str, params, opt_state):
    """Restore (params, opt_state, train history, val history) from a checkpoint of this very run."""
    t, meta = files.load(path, CHECKPOINT_KIND, CHECKPOINT_VERSION)
    try:
        saved = TrainConfig.from_dict(meta["config"])
        epoch = int(meta["epoch"])
    except (KeyError, TypeError, ValueError) as exc:
        raise DataFileError(path, f"checkpoint metadata is incomplete ({exc})") from None
    check_same_run(path, asdict(saved), asdict(cfg), meta.get("data_digest"), digest, epoch, cfg.epochs)
    try:
        params = check_params(cfg.spec, {k[len("params/"):]: v for k, v in t.items() if k.startswith("params/")})
    except InputError as exc:
        raise DataFileError(path, str(exc)) from None
    opt_state = restore_optimizer(path, t, opt_state, "network")
    hist = [t.get("history/train_mse"), t.get("history/val_mse")]
    if any(h is None or h.shape != (epoch,) for h in hist):
        raise DataFileError(path, f"history does not cover its {epoch} epochs")
    return params, opt_state, list(hist[0]), list(hist[1])


def checkpoint_epoch(path) -> int:
    """How many epochs the network checkpoint file at path holds (0 if there is none); DataFileError if damaged."""
    return epochs_in_checkpoint(path, CHECKPOINT_KIND, CHECKPOINT_VERSION)


def initial_params(config: TrainConfig, init_mass: float = 1.0) -> Params:
    """The weights training starts from: nets.init with jax.random.key(config.seed)."""
    return init(config.spec, jax.random.key(config.seed), config.init_scheme, init_mass)


def fit(
    x_train: Features,
    y_train,
    x_val: Features,
    y_val,
    config: TrainConfig = TrainConfig(),
    *,
    checkpoint: str | PathLike | None = None,
    resume: bool = False,
    progress: Progress | None = None,
    init_mass: float = 1.0,
) -> tuple[Params, History]:
    """Train config.net on samples (targets (N, 2) in config.target units). Returns (params, history).

    checkpoint: file written atomically after every epoch. resume: continue from that file if it exists
    (it must come from the same config, apart from epochs, and the same samples); the result is then bit
    for bit that of an uninterrupted run. progress(EpochReport) is called after every epoch.
    init_mass: kg the initial weights are scaled by for a force target (1 for acceleration).
    """
    start = time.perf_counter()
    x_train, x_val = (jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float32), x) for x in (x_train, x_val))
    y_train, y_val = jnp.asarray(y_train, jnp.float32), jnp.asarray(y_val, jnp.float32)
    if y_train.shape[0] == 0 or y_val.shape[0] == 0:
        raise InputError(f"need training and validation samples, got {y_train.shape[0]} and {y_val.shape[0]}")
    spec, walls = config.spec, x_train.d_w.shape[1]
    params = initial_params(config, init_mass)
    opt_state = _optimizer(config).init(params)
    train_hist, val_hist = [], []
    digest = _digest(*x_train, y_train, *x_val, y_val) if checkpoint is not None else ""
    if checkpoint is not None and resume and Path(checkpoint).exists():
        params, opt_state, train_hist, val_hist = _load_checkpoint(checkpoint, config, digest, params, opt_state)
    epoch_fn = _epoch_fn(spec, walls, config.batch, config.lr, config.b1, config.b2, config.eps)
    val_fn = _mse_fn(spec)
    X_train, n = _pack(x_train), y_train.shape[0]
    for epoch in range(len(train_hist), config.epochs):
        order = epoch_order(config.seed, epoch, n, config.batch)
        params, opt_state, loss = epoch_fn(params, opt_state, order, X_train, y_train)
        train_hist.append(float(loss))
        val_hist.append(float(val_fn(params, x_val, y_val)))
        if checkpoint is not None:
            _save_checkpoint(checkpoint, config, digest, params, opt_state, train_hist, val_hist)
        if progress is not None:
            progress(EpochReport(epoch + 1, config.epochs, train_hist[-1], val_hist[-1], time.perf_counter() - start))
    history = History(np.asarray(train_hist, np.float32), np.asarray(val_hist, np.float32))
    return {k: np.asarray(v) for k, v in params.items()}, history


def _split(data: Dataset, cfg: TrainConfig) -> np.ndarray:
    """Part (TRAIN/VAL) of every run: the dataset's own, or a fresh split by run from cfg.seed."""
    if cfg.train_fraction is None:
        return np.asarray(data.split)
    split = np.full(data.sims, VAL, np.int8)
    split[np.random.default_rng(cfg.seed).permutation(data.sims)[: int(round(cfg.train_fraction * data.sims))]] = TRAIN
    return split


def _subset(s: Samples, keep: np.ndarray) -> Samples:
    return Samples(Features(*(a[keep] for a in s.x)), s.y[keep], s.run[keep], s.t[keep], s.m[keep])


def train(
    data: Dataset | str | PathLike,
    config: TrainConfig = TrainConfig(),
    *,
    checkpoint: str | PathLike | None = None,
    resume: bool = False,
    progress: Progress | None = None,
) -> Model:
    """Train on a simulated Dataset (or a dataset file, whose sha256 is then recorded).

    Net1 sees e_d = dp1/|dp1|; Net2 the navigation direction to each run's goal. Metrics: train_mse
    and val_mse (final weights, target units), train_mse_N2 / val_mse_N2 (force in N^2: the
    prediction times each run's m for the accel target), last_epoch_train_loss (the running batch mean,
    what Keras reports), and paper_train_mse (quoted). See fit for checkpoint, resume and progress.
    """
    sha256 = None
    if not isinstance(data, Dataset):
        sha256 = file_sha256(data)
        data = load_dataset(data)
    if config.noise > 0:  # noisy observations of the same runs, drawn from the seed
        jitter = np.random.default_rng(config.seed).normal(0.0, config.noise, data.positions.shape)
        data = replace(data, positions=(data.positions + jitter).astype(np.float32))
    samples = dataset_samples(data, "motion" if config.net == "net1" else "goal", config.target)
    part = _split(data, config)[samples.run]
    tr, va = _subset(samples, part == TRAIN), _subset(samples, part == VAL)
    train_m = data.m[np.unique(tr.run)].astype(np.float64)
    mass_ref = float(1.0 / np.mean(1.0 / train_m) if config.target == "accel" else np.mean(train_m))
    params, history = fit(tr.x, tr.y, va.x, va.y, config, checkpoint=checkpoint, resume=resume, progress=progress,
                          init_mass=1.0 if config.target == "accel" else mass_ref)
    spec = config.spec
    metrics = {
        "train_mse": mse(spec, params, tr.x, tr.y),
        "val_mse": float(history.val_mse[-1]),
        "last_epoch_train_loss": float(history.train_mse[-1]),
        "target": config.target,
        "units": "(m/s^2)^2" if config.target == "accel" else "N^2",
        "paper_train_mse": PAPER_TRAIN_MSE[config.net],
    }
    for name, s in (("train", tr), ("val", va)):
        scale = s.m[:, None] if config.target == "accel" else 1.0
        metrics[f"{name}_mse_N2"] = float(np.mean(((apply(spec, params, s.x) - s.y) * scale) ** 2))
    context = {
        "dt": float(data.dt),
        "mass_ref": mass_ref,
        "typical_speed": float(np.median(np.linalg.norm(tr.x.dp1, axis=-1)) / data.dt),
        "data": {"scene": data.scene.name, "sims": data.sims, "seed": data.seed, "sha256": sha256,
                 "train_samples": int(len(tr.y)), "val_samples": int(len(va.y))},
        "simulated": _simulated(data),
    }
    return Model(spec, params, config, history, metrics, context)


def _simulated(data: Dataset) -> dict:
    """The parameter ranges the data was simulated with: v_d, tau, m as [low, high], A (N) and B (m)."""
    ranges = {k: [float(getattr(data, k).min()), float(getattr(data, k).max())] for k in ("v_d", "tau", "m")}
    wall = data.config.get("wall", {}) if isinstance(data.config, dict) else {}
    return ranges | {k: wall.get(k) for k in ("A", "B", "r")}


def file_sha256(path) -> str:
    """SHA-256 hex digest of a file's bytes."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError as exc:
        raise DataFileError(path, f"cannot read: {exc.strerror}") from None
