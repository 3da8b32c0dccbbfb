"""Loads the hypothesis profile (tests/budget.py) before any test module; fixtures shared by modules."""

import budget  # noqa: F401  (registers and loads the profile)
import pytest
from common import PRETRAINED

from sfmnn.learn.model import load_model


@pytest.fixture(scope="session")
def models():
    """The shipped net1 and net2 as sfmnn.learn.model.Model."""
    return {k: load_model(PRETRAINED / f"{k}.safetensors") for k in ("net1", "net2")}
