"""What every command shares: one-line argparse errors, number checks, the progress bar, the output."""

import argparse
import json
import sys
from pathlib import Path

from sfmnn.errors import InputError


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {value}")
    return value


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def progress(args, total: int, desc: str, unit: str = "run", initial: int = 0, on_first_update: bool = False):
    """A tqdm bar on stderr when stdout is a terminal and --quiet is not given; returns (update, close).
    on_first_update: the bar appears with the first update (after the messages of what came before it)."""
    if args.quiet or not sys.stdout.isatty():
        return (lambda k=1: None), (lambda: None)
    from tqdm import tqdm

    bars = []

    def bar():
        if not bars:
            bars.append(tqdm(total=total, initial=initial, desc=desc, unit=unit, file=sys.stderr, leave=False))
        return bars[0]

    if not on_first_update:
        bar()
    return (lambda k=1: bar().update(k)), (lambda: bars and bars[0].close())


def emit(args, obj: dict, text: str) -> None:
    print(json.dumps(obj, sort_keys=True) if args.json else text)


def plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def model_file(name: str) -> Path:
    """A model argument as a file: an existing path or *.safetensors as given, else a shipped model's name."""
    from sfmnn.predict.predictor import pretrained_path

    path = Path(name)
    return path if path.suffix == ".safetensors" or path.exists() else pretrained_path(name)


def points(text: str | None, what: str):
    """'x,y;x,y' -> (K, 2) array of points, m."""
    import numpy as np

    if not text:
        return None
    try:
        pts = np.array([[float(v) for v in item.split(",")] for item in text.split(";") if item.strip()])
    except ValueError:
        raise InputError(f"{what} must look like 'x,y;x,y' (m), got {text!r}") from None
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError(f"{what} must look like 'x,y;x,y' (m), got {text!r}")
    return pts
