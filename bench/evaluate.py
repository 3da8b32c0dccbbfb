"""Benchmark: the ETH/UCY table after training, and prediction throughput of SFM-NN against CV.

    .venv/bin/python bench/evaluate.py --data-dir ../shared/data/eth_ucy [--repeats 3] [--cache DIR]

Trains (or loads from --cache) every learned baseline and the two SFM-NN recipes first, then times the
full table (all methods, five scenes, default protocol) and, on all test windows pooled, the
pedestrian-windows per second of each method. Medians of --repeats runs after a warm-up, one process.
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


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", required=True)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cache", type=Path, help="folder of trained baselines to reuse")
    args = ap.parse_args()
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
