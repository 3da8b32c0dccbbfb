"""Loads the hypothesis profile (tests/budget.py) before any test module; fixtures shared by modules."""

import budget  # noqa: F401  (registers and loads the profile)
import jax
import pytest
from common import PRETRAINED

from sfmnn.learn.model import load_model


@pytest.fixture(scope="session")
def models():
    """The shipped net1 and net2 as sfmnn.learn.model.Model."""
    return {k: load_model(PRETRAINED / f"{k}.safetensors") for k in ("net1", "net2")}


@pytest.fixture(autouse=True, scope="module")
def _compiled_programs_freed_after_each_module():
    """Each test module ends by dropping the programs XLA compiled for it: every compiled program
    keeps a few memory maps, and one pytest process keeping all of them passes Linux's limit
    (vm.max_map_count, 65,530 here) late in the suite, where XLA then segfaults while compiling."""
    yield
    jax.clear_caches()
