"""Build the models shipped in src/sfmnn/pretrained/ from their recipes (fixed seeds), recording the
command and the equivalent CLI steps in each model's metadata.

    .venv/bin/python scripts/build_pretrained.py        # about a minute on 2 cores
"""

from dataclasses import replace
from pathlib import Path

from sfmnn.learn.model import save_model
from sfmnn.learn.recipes import build, cli_commands

OUT = Path(__file__).resolve().parents[1] / "src" / "sfmnn" / "pretrained"

for name in ("net1", "net2"):
    model = build(name)
    context = model.context | {"command": "python scripts/build_pretrained.py", "cli": cli_commands(name)}
    path = save_model(OUT / f"{name}.safetensors", replace(model, context=context))
    print(f"{path}: train MSE {model.metrics['train_mse']:.3g}, val MSE {model.metrics['val_mse']:.3g}")
