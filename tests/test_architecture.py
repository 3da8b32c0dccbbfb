"""The floors of docs/architecture.md, as facts: what importing a module loads, and the public names."""

import json
import subprocess
import sys

import pytest

import sfmnn


def loaded_after(statement: str) -> set[str]:
    """The modules a fresh interpreter has loaded after running `statement`."""
    code = f"{statement}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    return set(json.loads(out.stdout.splitlines()[-1]))


def test_the_predictor_loads_neither_the_optimiser_nor_the_training_code():
    mods = loaded_after("import sfmnn.predict.predictor; sfmnn.predict.predictor.Predictor.from_pretrained('net2')")
    assert "sfmnn.predict.predictor" in mods and "jax" in mods
    assert not {m for m in mods if m == "optax" or m.startswith("optax.")}
    assert not mods & {"sfmnn.learn.train", "sfmnn.learn.recipes"}
    assert not {m for m in mods if m.startswith("sfmnn.experiments")}


def test_import_sfmnn_stays_light():
    mods = loaded_after("import sfmnn")
    assert not mods & {"jax", "numpy", "optax", "matplotlib"}
    assert {m for m in mods if m.startswith("sfmnn")} == {"sfmnn", "sfmnn.errors", "sfmnn.version"}


@pytest.mark.parametrize("name", sorted(sfmnn._LAZY))
def test_every_public_name_resolves_to_its_definition(name):
    obj = getattr(sfmnn, name)
    assert obj.__module__ == sfmnn._LAZY[name] and obj.__name__ == name


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'rollout'"):
        sfmnn.rollout  # noqa: B018


def test_the_version_has_one_source():
    """pyproject.toml takes the version from sfmnn.version, which the root re-exports."""
    import tomllib
    from pathlib import Path

    from sfmnn.version import __version__

    project = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "sfmnn.version.__version__"}
    assert sfmnn.__version__ is __version__
