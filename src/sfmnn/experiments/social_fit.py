"""The social branch on real walkers (issue 15): the joint open-loop rollout of TrajNet++ scenes
(sfmnn.data.trajnet; the repository's ETH/UCY splits converted), fitted through the branch.

A sample is one scene as `sfmnn evaluate trajnet` gives it to a method: its primary and the neighbours
seen in all 8 observed frames (at most MAX_AGENTS, the nearest to the primary), each made into the
Predictor's input by its own rules (state estimate, window, standing). All of them are rolled out
together with the Predictor's network (`predict.dynamics.rollout_joint`, the reference of its compiled
rollout) and the branch's repulsion; the loss is, per agent with a full future, (ADE + FDE) / 2 at the
12 benchmark times, averaged, plus `overlap` times the mean squared depth by which two predicted
agents come closer than 2 x 0.1 m (TrajNet++'s collision distance) over the 48 steps. Adam on
minibatches, the best val loss kept (early stopping).
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

from sfmnn.data.trajnet import TrajnetScene, eth_ucy_to_ndjson, read_trajnet
from sfmnn.errors import InputError, SfmnnError
from sfmnn.experiments.trajnet import PERSON_RADIUS, PRED_LENGTH, check_scenes
from sfmnn.learn.social import init_params, terms
from sfmnn.predict.dynamics import Interaction, initial_heading, net_force, rollout_joint
from sfmnn.predict.histories import STILL_
from sfmnn.predict.predictor import Predictor
from sfmnn.world.social import AnisotropicRepulsion

MAX_AGENTS = 16  # agents per sample: the primary and its nearest neighbours
HORIZON_STEPS = 48  # 0.1 s steps rolled out: 4.8 s, read every 4 (0.4 s)
START = AnisotropicRepulsion(V0=1.0, sigma=0.15, c=0.01, phi_deg=45.0)  # where a fit on real walkers starts (docs/predictor.md)


FIELDS = ("windows", "offset", "moves", "present", "truth", "scored")


@partial(jax.tree_util.register_dataclass, data_fields=list(FIELDS), meta_fields=[])
@dataclass(frozen=True)
class JointSamples:
    """Scenes ready for the joint rollout, padded to M agents (S samples):
    windows (S, M, 10, 2) m and truth (S, M, 12, 2) m relative to each agent's origin (NaN: no truth),
    offset (S, M, 2) m: origins in the sample's frame, moves (S, M), present (S, M), scored (S, M) bool
    (scored: a full future)."""

    windows: np.ndarray
    offset: np.ndarray
    moves: np.ndarray
    present: np.ndarray
    truth: np.ndarray
    scored: np.ndarray

    def __len__(self) -> int:
        return len(self.windows)

    def take(self, idx) -> JointSamples:
        return JointSamples(*(getattr(self, k)[idx] for k in FIELDS))


def joint_samples(files: dict[str, list[TrajnetScene]], predictor: Predictor, max_agents: int = MAX_AGENTS) -> JointSamples:
    """Every scene of files as a sample (the benchmark's 0.4 s scenes: the rollout is read every 4 steps)."""
    rows = {k: [] for k in FIELDS}
    chosen = []  # (observed agents (n, 8, 2), their futures (n, 12, 2)) per scene
    for scenes in check_scenes(files).values():
        for scene, observed, columns, dt in scenes:
            if abs(dt - 0.4) > 1e-6:
                raise InputError(f"scene {scene.id}: the social fit reads the rollout at 0.4 s steps, this scene has {dt:g} s")
            last = observed[:, -1]
            keep = np.argsort(np.linalg.norm(last - last[0], axis=-1), kind="stable")[:max_agents]  # the primary (0) first
            future = scene.positions[len(scene.frames) - PRED_LENGTH :, columns[keep]].transpose(1, 0, 2)
            chosen.append((observed[keep], future))
    if not chosen:
        raise InputError("no scenes to fit the social branch on")
    # every agent's input by the Predictor's rules at once: each history is prepared alone, and all
    # scenes share their 8 observation times, so one call answers for all
    hist = predictor.histories(np.concatenate([o for o, _ in chosen]), dt=0.4)
    at = 0
    for observed, future in chosen:
        n, pad = len(observed), max_agents - len(observed)
        sl = slice(at, at + n)
        at += n
        origin = hist.origin[sl]
        rows["windows"].append(np.pad(hist.window[sl], ((0, pad), (0, 0), (0, 0))))
        rows["offset"].append(np.pad(origin - origin[0], ((0, pad), (0, 0))))
        rows["moves"].append(np.pad(hist.status[sl] < STILL_, (0, pad)))  # ok, padded: rolled out; the rest stand
        rows["present"].append(np.pad(np.ones(n, bool), (0, pad)))
        rows["truth"].append(np.pad(future - origin[:, None], ((0, pad), (0, 0), (0, 0)), constant_values=np.nan))
        rows["scored"].append(np.pad(np.isfinite(future).all(axis=(1, 2)), (0, pad)))
    return JointSamples(*(np.stack(rows[k]).astype(np.float32 if k in ("windows", "offset", "truth") else bool) for k in rows))


def eth_ucy_samples(data_dir, fold: str, split: str, predictor: Predictor, every: int = 1) -> JointSamples:
    """The samples of one leave-one-out split of an ETH/UCY scene (fold "all": the split's files of all
    five scenes, each once): its sgan windows as TrajNet++ scenes (sfmnn.data.trajnet.eth_ucy_to_ndjson),
    every `every`-th of them (a window per pedestrian and step: neighbouring ones overlap by 7 of 8
    observed steps)."""
    with tempfile.TemporaryDirectory(prefix="sfmnn-social-") as tmp:
        path = eth_ucy_to_ndjson(data_dir, fold, split, Path(tmp) / f"{fold}_{split}.ndjson")
        return joint_samples({name: scenes[::every] for name, scenes in read_trajnet(path).items()}, predictor)


def sample_losses(social_params, predictor: Predictor, batch: JointSamples):
    """Per sample: (the mean (ADE + FDE) / 2 over its scored agents, the mean squared overlap depth
    (m^2) over its pairs and steps, how many agents it scores)."""
    law = terms(social_params)
    dt = predictor._dt

    def one(windows, offset, moves, present, truth, scored):
        pairs = present[:, None] & present[None, :] & ~jnp.eye(present.shape[0], dtype=bool)
        inter = Interaction(law, offset, moves, pairs)
        v0 = (windows[:, -1] - windows[:, -2]) / dt
        force = net_force(predictor.spec, predictor._params, None, None, predictor._scale, initial_heading(windows))
        path = rollout_joint(force, inter, windows, v0, HORIZON_STEPS, dt)  # (M, 48, 2), relative to each origin
        pred = jnp.where(moves[:, None, None], path[:, 3::4], 0.0)  # (M, 12, 2) at 0.4 .. 4.8 s; standing: held
        err = jnp.sqrt(jnp.sum((pred - jnp.nan_to_num(truth)) ** 2, -1) + 1e-12)  # (M, 12)
        per = 0.5 * (err.mean(-1) + err[:, -1])
        count = jnp.sum(scored)
        fit = jnp.sum(jnp.where(scored, per, 0.0)) / jnp.maximum(count, 1)
        q = jnp.where(moves[:, None, None], path, 0.0) + offset[:, None]  # (M, 48, 2) in the sample's frame
        d = jnp.sqrt(jnp.sum((q[:, None] - q[None, :]) ** 2, -1) + 1e-12)  # (M, M, 48)
        depth = jnp.maximum(2 * PERSON_RADIUS - d, 0.0)
        over = jnp.sum(jnp.where(pairs[..., None], depth**2, 0.0)) / jnp.maximum(jnp.sum(pairs) * HORIZON_STEPS, 1)
        return fit, over, count

    return jax.vmap(one)(batch.windows, batch.offset, batch.moves, batch.present, batch.truth, batch.scored)


def _batch_loss(social_params, predictor, batch, overlap):
    fit, over, count = sample_losses(social_params, predictor, batch)
    w = count > 0
    return jnp.sum(jnp.where(w, fit, 0.0)) / jnp.maximum(jnp.sum(w), 1) + overlap * jnp.mean(over)


def fit_real(train: JointSamples, val: JointSamples, predictor: Predictor, *,
             init: AnisotropicRepulsion = START, overlap: float = 0.0, epochs: int = 6, batch: int = 256,
             learning_rate: float = 0.03, seed: int = 0, log=None) -> tuple[dict, dict]:
    """The branch fitted on train, the epoch with the lowest val loss kept: (params, record of the
    losses per epoch and seconds)."""
    if len(train) == 0 or len(val) == 0:
        raise InputError("fitting the social branch needs training and validation scenes")
    batch = min(batch, len(train))  # at least one step per epoch
    opt = optax.adam(learning_rate)
    params = {k: jnp.asarray(v) for k, v in init_params(init).items()}
    state = opt.init(params)
    rng = np.random.default_rng(seed)

    @jax.jit
    def update(params, state, b):
        value, grad = jax.value_and_grad(_batch_loss)(params, predictor, b, overlap)
        change, state = opt.update(grad, state, params)
        return optax.apply_updates(params, change), state, value

    @jax.jit
    def val_loss(params, b):
        return _batch_loss(params, predictor, b, overlap)

    def evaluate(params):
        parts = [float(val_loss(params, _padded(val, np.arange(i, min(i + batch, len(val))), batch))) for i in range(0, len(val), batch)]
        return float(np.mean(parts))

    start = time.perf_counter()
    best = (evaluate(params), {k: np.float32(v) for k, v in params.items()})
    losses = {"val": [best[0]], "train": []}
    for epoch in range(epochs):
        order = rng.permutation(len(train))
        seen = []
        for i in range(0, len(order) - batch + 1, batch):
            params, state, value = update(params, state, train.take(order[i : i + batch]))
            seen.append(float(value))
        v = evaluate(params)
        losses["train"].append(float(np.mean(seen)))
        losses["val"].append(v)
        if v < best[0]:
            best = (v, {k: np.float32(x) for k, x in params.items()})
        if log:
            log(f"epoch {epoch + 1}: train {losses['train'][-1]:.4f}, val {v:.4f}")
        if not np.isfinite([v, losses["train"][-1]]).all():
            raise SfmnnError(f"the social branch's fit diverged in epoch {epoch + 1} (a loss is not finite): "
                             "try a smaller --overlap or another start (--init)")
    return best[1], {"losses": losses, "seconds": time.perf_counter() - start, "overlap": overlap}


def _padded(samples: JointSamples, idx: np.ndarray, size: int) -> JointSamples:
    """samples[idx] padded to size with copies of samples[idx[0]] that score nothing (one compiled shape)."""
    full = np.concatenate([idx, np.full(size - len(idx), idx[0])])
    part = samples.take(full)
    scored = part.scored.copy()
    scored[len(idx) :] = False
    present = part.present.copy()
    present[len(idx) :] = False
    return JointSamples(part.windows, part.offset, part.moves & present, present, part.truth, scored)


__all__ = ["START", "JointSamples", "eth_ucy_samples", "fit_real", "joint_samples", "sample_losses"]
