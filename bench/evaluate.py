"""Benchmark: the ETH/UCY table after training, and prediction throughput of SFM-NN against CV.

    .venv/bin/python bench/evaluate.py --data-dir ../shared/data/eth_ucy [--repeats 3] [--cache DIR] [--from-nothing]

Trains (or loads from --cache) every learned baseline and the two SFM-NN recipes first, then times the
full table (all methods, five scenes, default protocol) and, on all test windows pooled, the
pedestrian-windows per second of each method. Medians of --repeats runs after a warm-up, one process.
--from-nothing first times, once, the whole table with every training in it (an empty cache: the
SFM-NN recipes, the FF/LSTM baselines, the leave-one-out mode models and CV-S), part by part.
"""

import argparse
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from sfmnn.data.eth_ucy import SCENES, scene_windows
from sfmnn.experiments.benchmark import evaluate_eth_ucy
from sfmnn.experiments.table_methods import TableConfig, table_methods
from sfmnn.learn.recipes import build


def _median_time(fn, repeats):
    fn()  # warm-up: compile and fill caches
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _from_nothing(data_dir) -> None:
    """The full table (schoeller), every model trained into an empty cache: seconds per part and in all."""
    from sfmnn.experiments.mode_methods import ModeTableConfig, mode_methods
    from sfmnn.experiments.per_scene import train_per_scene

    cache = Path(tempfile.mkdtemp(prefix="sfmnn-bench-empty-"))
    parts, start = {}, time.perf_counter()
    models = {"SFM-NN paper": build("net1-paper"), "SFM-NN default": build("net1")}
    parts["SFM-NN recipes (net1-paper, net1)"] = time.perf_counter() - start
    mark = time.perf_counter()
    methods = table_methods(data_dir, models, TableConfig(), cache=cache)
    parts["FF, LSTM on synthetic data (simulation included)"] = time.perf_counter() - mark
    mark = time.perf_counter()
    methods |= mode_methods(data_dir, "schoeller", ModeTableConfig(), cache=cache)
    train_per_scene(methods, SCENES)
    parts[f"leave-one-out trainings: FF, LSTM, SFM-NN real, modes@3, modes@20, CV-S ({os.cpu_count()} at a time)"] = time.perf_counter() - mark
    mark = time.perf_counter()
    evaluate_eth_ucy(data_dir, methods)
    parts["scoring every column on the five test scenes"] = time.perf_counter() - mark
    total = time.perf_counter() - start
    print("full table from nothing (schoeller), one run:\n")
    print("| part | seconds |\n|---|---|")
    for name, seconds in parts.items():
        print(f"| {name} | {seconds:.0f} |")
    print(f"| **all** | **{total:.0f}** (target 180) |\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", required=True)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cache", type=Path, help="folder of trained baselines to reuse")
    ap.add_argument("--from-nothing", action="store_true", help="also time the table with every training in it, once")
    args = ap.parse_args()
    if args.from_nothing:
        _from_nothing(args.data_dir)
    cache = args.cache or Path(tempfile.mkdtemp(prefix="sfmnn-bench-"))
    models = {"SFM-NN paper": build("net1-paper"), "SFM-NN default": build("net1")}
    methods = table_methods(args.data_dir, models, TableConfig(), cache=cache)
    evaluate_eth_ucy(args.data_dir, methods)  # trains whatever the cache lacks
    table_s = _median_time(lambda: evaluate_eth_ucy(args.data_dir, methods), args.repeats)

    windows = [scene_windows(args.data_dir, s) for s in SCENES]
    observed = np.concatenate([w.observed for w in windows])
    rows = []
    for name in ("CV", "CA", "FF (synthetic)", "LSTM (synthetic)", "SFM-NN default"):
        seconds = _median_time(lambda: methods[name](observed, 0.4, "eth"), args.repeats)
        rows.append((name, seconds, len(observed) / seconds))
    cv_rate = rows[0][2]

    cpu = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name")), platform.processor())
    print(f"machine: {os.cpu_count()} CPUs, {cpu}; medians of {args.repeats} after a warm-up\n")
    print(f"full table (CV, CA, FF x2, LSTM x2, SFM-NN x2; 5 scenes; schoeller), after training: {table_s:.2f} s\n")
    print(f"| method | {len(observed)} windows (s) | windows/s | vs CV |")
    print("|---|---|---|---|")
    for name, seconds, rate in rows:
        print(f"| {name} | {seconds:.4f} | {rate:,.0f} | {rate / cv_rate:.3f}x |")


if __name__ == "__main__":
    main()
