"""The shipped models: present in the installed package, valid, and what their recipe rebuilds."""

from importlib.resources import files

import numpy as np
import pytest

from sfmnn.learn.model import load_model
from sfmnn.learn.recipes import build, cli_commands


@pytest.mark.parametrize("name", ["net1", "net2"])
def test_shipped_models_load_and_record_how_they_were_made(name):
    model = load_model(files("sfmnn") / "pretrained" / f"{name}.safetensors", expect=name)
    assert model.context["recipe"] == name and model.context["cli"] == cli_commands(name)
    assert model.context["command"] == "python scripts/build_pretrained.py"
    assert model.metrics["val_mse"] > 0 and np.isfinite(model.metrics["train_mse"])


def test_net1_is_what_its_recipe_builds():
    shipped = load_model(files("sfmnn") / "pretrained" / "net1.safetensors")
    rebuilt = build("net1")
    for k, v in shipped.params.items():
        np.testing.assert_allclose(rebuilt.params[k], v, rtol=1e-4, atol=1e-6)


def test_net2_is_what_its_recipe_builds():
    """The shipped net2 is what recipe "net2" trains: same config and validation MSE, parameters within
    2e-4 (a rebuild here drifts by up to 4.4e-5 in float32 over 300 epochs; one epoch fewer moves
    every parameter array by 4e-3 or more)."""
    shipped = load_model(files("sfmnn") / "pretrained" / "net2.safetensors")
    rebuilt = build("net2")
    assert rebuilt.config == shipped.config and set(rebuilt.params) == set(shipped.params)
    assert rebuilt.metrics["val_mse"] == pytest.approx(shipped.metrics["val_mse"], rel=1e-5)
    for k, v in shipped.params.items():
        np.testing.assert_allclose(rebuilt.params[k], v, rtol=1e-4, atol=2e-4)


def test_modes_3_is_what_train_modes_builds_on_all_five_scenes(tmp_path):
    """The shipped modes-3 is `sfmnn train modes --data-dir ETH/UCY --modes 3` (scripts/build_pretrained.py),
    rebuilt here: the same windows, settings and (to float32 rounding across machines) parameters."""
    from pathlib import Path

    from sfmnn.cli import main
    from sfmnn.learn.modes import load_modes

    data = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "eth_ucy"
    if not data.is_dir():
        pytest.skip("ETH/UCY data not found")
    shipped = load_modes(files("sfmnn") / "pretrained" / "modes-3.safetensors")
    out = tmp_path / "modes-3.safetensors"
    assert main(["train", "modes", "--data-dir", str(data), "--modes", "3", "--seed", "0", "--out", str(out), "--quiet"]) == 0
    rebuilt = load_modes(out)
    assert rebuilt.training == shipped.training and rebuilt.metrics["train_windows"] == shipped.metrics["train_windows"] == 44882
    assert rebuilt.trained_on["train"] == {"data": "eth_ucy", "scene": "all", "split": "train", "protocol": "schoeller"}
    for k, v in shipped.params.items():
        np.testing.assert_allclose(rebuilt.params[k], v, rtol=1e-4, atol=1e-5)
