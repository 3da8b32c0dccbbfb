"""What the trainings' checkpoints share (sfmnn.learn.train's networks, sfmnn.learn.train_modes'
mode models): the optimiser state as tensors and back, the checks that a checkpoint belongs to the
run being resumed, and how many epochs one holds. A checkpoint is an sfmnn file (safetensors + JSON,
written atomically by sfmnn.files.save) whose metadata holds "epoch" and "data_digest"."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from sfmnn import files
from sfmnn.errors import DataFileError, InputError


def optimizer_tensors(opt_state) -> dict[str, np.ndarray]:
    """The optimiser state's leaves as tensors "opt/000", "opt/001", .. (in tree order)."""
    return {f"opt/{i:03d}": np.asarray(v) for i, v in enumerate(jax.tree_util.tree_leaves(opt_state))}


def restore_optimizer(path, tensors: dict, opt_state, what: str):
    """`opt_state` (the fresh state, for its structure) with the leaves saved by `optimizer_tensors`;
    DataFileError naming the file if they do not fit `what` (the network, the mode model)."""
    leaves, tree = jax.tree_util.tree_flatten(opt_state)
    saved = [tensors.get(f"opt/{i:03d}") for i in range(len(leaves))]
    if any(s is None or s.size != np.size(leaf) or s.dtype != np.asarray(leaf).dtype for s, leaf in zip(saved, leaves)):
        raise DataFileError(path, f"optimizer state does not match the {what}")
    return jax.tree_util.tree_unflatten(tree, [jnp.asarray(s.reshape(np.shape(leaf))) for s, leaf in zip(saved, leaves)])  # io stores scalars as (1,)


def check_same_run(path, was: dict, now: dict, saved_digest, digest: str, epoch: int, epochs: int, data: str = "data") -> None:
    """InputError unless the checkpoint at path continues this run: the same settings (`was` read
    from it against `now`, every key but "epochs"), the same training data (its digest
    `saved_digest` against `digest`), and its `epoch` no more than the `epochs` asked for."""
    differ = ", ".join(f"{k} {was.get(k)!r} there, {v!r} here" for k, v in now.items() if k != "epochs" and was.get(k) != v)
    if differ:
        raise InputError(f"checkpoint {path} belongs to another training config ({differ}); delete it or choose another path")
    if saved_digest != digest:
        raise InputError(f"checkpoint {path} was trained on other {data}; delete it or choose another path")
    if epoch > epochs:
        raise InputError(f"checkpoint {path} already has {epoch} epochs, more than the {epochs} asked for")


def checkpoint_epoch(path, kind: str, version: int) -> int:
    """How many epochs the checkpoint file at path (of `kind`, `version`) holds (0 if there is none);
    DataFileError if damaged."""
    if not Path(path).exists():
        return 0
    _, meta = files.load(path, kind, version)
    epoch = meta.get("epoch")
    if not isinstance(epoch, int) or epoch < 0:
        raise DataFileError(path, f"checkpoint metadata is incomplete (epoch {epoch!r})")
    return epoch


__all__ = ["check_same_run", "checkpoint_epoch", "optimizer_tensors", "restore_optimizer"]
