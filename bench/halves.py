"""Benchmark: the Predictor's big open-space batches in two halves on two threads, against one call
(issue 13; `sfmnn.predict.predictor.SPLIT`). Net2, 1000 pedestrians, 3 goals, the workload of
bench/predict.py; the two settings alternate in `--rounds` rounds in one process, beside CV in numpy.

    .venv/bin/python bench/halves.py [--rounds 3] [--calls 60]
"""

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from predict import DT_IN, GOALS, cv_numpy, histories, machine  # noqa: E402

import sfmnn.predict.predictor as predictor_module  # noqa: E402


def median_ms(fn, pool, calls: int) -> float:
    for x in pool[:3]:
        fn(x)
    times = []
    for i in range(calls):
        x = pool[i % len(pool)]
        t = time.perf_counter()
        fn(x)
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--calls", type=int, default=60)
    args = ap.parse_args()
    p = predictor_module.Predictor.from_pretrained("net2")
    rng = np.random.default_rng(0)
    pool = [histories(rng, 1000) for _ in range(8)]
    split = predictor_module.SPLIT
    print(f"net2, 1000 pedestrians x 3 goals; machine: {machine()['cpu']}")
    for r in range(args.rounds):
        for label, value in (("halves", split), ("one call", 10**9)):
            predictor_module.SPLIT = value
            ms = median_ms(lambda x: p.predict(x, goals=GOALS, dt=DT_IN), pool, args.calls)
            cv = median_ms(cv_numpy, pool, args.calls)
            print(f"round {r + 1}  {label:8s}  {ms:6.2f} ms   CV {cv:.3f} ms   ratio {ms / cv:4.1f}x")
    predictor_module.SPLIT = split


if __name__ == "__main__":
    main()
