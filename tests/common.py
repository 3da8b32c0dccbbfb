"""Small helpers shared by several test modules."""

from pathlib import Path

import jax
import numpy as np

import sfmnn

PRETRAINED = Path(sfmnn.__file__).parent / "pretrained"  # the shipped models


def finite(*trees) -> bool:
    """Every number in every array (or pytree of arrays) is finite."""
    return all(np.isfinite(np.asarray(a)).all() for t in trees for a in jax.tree_util.tree_leaves(t))
