"""Benchmark: CPU time per thread of a Predictor loop, to see which threads take the cores (issue 13).

On 2 cores a thread that spins while it waits (OpenBLAS's workers after a matrix product, say)
takes a core from the compiled rollout; this shows it as a thread with CPU time but no work.
Workload: bench/predict.py's (N pedestrians, 8 samples 0.4 s apart, 4.8 s ahead).

    .venv/bin/python bench/threads.py [--model net2] [--pedestrians 1000] [--calls 300]

Run it with OPENBLAS_NUM_THREADS=1 in the environment to compare against single-threaded BLAS.
Prints the wall time per call and, per thread (Linux /proc), its CPU ms per call.
"""

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from predict import DT_IN, GOALS, histories, machine  # noqa: E402

from sfmnn.predict.predictor import Predictor  # noqa: E402


def cpu_ticks() -> dict[str, tuple[str, int]]:
    """Thread id -> (name, user + system clock ticks) of this process's threads."""
    out = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            stat = Path(f"/proc/self/task/{tid}/stat").read_text()
        except FileNotFoundError:  # ended meanwhile
            continue
        name, rest = stat[stat.index("(") + 1 : stat.rindex(")")], stat[stat.rindex(")") + 2 :].split()
        out[tid] = (name, int(rest[11]) + int(rest[12]))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="net2", choices=["net1", "net2"])
    ap.add_argument("--pedestrians", type=int, default=1000)
    ap.add_argument("--calls", type=int, default=300)
    args = ap.parse_args(argv)
    predictor = Predictor.from_pretrained(args.model)
    goals = GOALS if args.model == "net2" else None
    pool = [histories(np.random.default_rng(i), args.pedestrians) for i in range(8)]
    for x in pool:  # compile and warm up
        predictor.predict(x, dt=DT_IN, goals=goals)
    before, wall = cpu_ticks(), time.perf_counter()
    for i in range(args.calls):
        predictor.predict(pool[i % len(pool)], dt=DT_IN, goals=goals)
    wall, after = time.perf_counter() - wall, cpu_ticks()
    per_call = 1e3 / os.sysconf("SC_CLK_TCK") / args.calls  # ms per call per tick
    info = machine()
    print(f"{args.model}, {args.pedestrians} pedestrians, {args.calls} calls on {info['nproc']} CPUs ({info['cpu']}), "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}: wall {wall / args.calls * 1e3:.2f} ms/call")
    total = 0.0
    for tid, (name, ticks) in after.items():
        used = (ticks - before.get(tid, (name, 0))[1]) * per_call
        total += used
        if used > 0:
            print(f"  thread {tid} ({name}): {used:.2f} ms/call")
    print(f"  all threads: {total:.2f} ms/call")
    return 0


if __name__ == "__main__":
    sys.exit(main())
