"""Benchmark: the GPB1 goal estimator (sfmnn.predict.goals) per update and per full prediction.

For 1, 100 and 1000 pedestrians at once in the cross scene with 3 candidate goals (east, south, west
centroids): one online `update` call (compiled; dispatch and transfer of the result included), one step
of the batch `run` (a lax.scan over `--steps` observations, divided by the number of steps), and one
`predict` of all 3 goals over 48 steps (4.8 s). Both mode models: Net2 (the parameters' values do not
change the cost; `--model` to use a trained one, else Net2's initial weights) and the SFM oracle.
Medians of `--repeats` timed calls after one warm-up call (whose time, compilation included, is
reported apart). Prints a Markdown table; `--json PATH` also writes every measurement.

    .venv/bin/python bench/goals.py [--repeats 20] [--steps 100] [--model MODEL] [--json PATH]
"""

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import jax
import numpy as np

from sfmnn.learn.model import Model, load_model
from sfmnn.learn.nets import NetSpec, init
from sfmnn.learn.train_config import History, TrainConfig
from sfmnn.predict.goals import GoalConfig, make_estimator, net2_mode, sfm_mode
from sfmnn.world.scenes import make_scene

SIZES = (1, 100, 1000)
HORIZON = 48


def machine() -> dict:
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor())
    return {"nproc": os.cpu_count(), "cpu": cpu, "python": platform.python_version(), "jax": jax.__version__,
            "numpy": np.__version__, "loadavg_at_start": os.getloadavg()}


def net2_model(path) -> Model:
    if path:
        return load_model(path, expect="net2")
    spec = NetSpec("net2")
    params = {k: np.asarray(v) for k, v in init(spec, jax.random.key(0)).items()}
    return Model(spec, params, TrainConfig(net="net2", epochs=1), History(np.zeros(1), np.zeros(1)), {}, {})


def timed(fn, repeats: int) -> tuple[float, list[float]]:
    """(first call s, [timed calls s]); every call's result is waited for."""
    t = time.perf_counter()
    jax.block_until_ready(fn())
    first = time.perf_counter() - t
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t)
    return first, times


def walks(n: int, steps: int, seed: int = 0) -> np.ndarray:
    """(n, steps, 2) m: noisy walks down the north arm of cross."""
    rng = np.random.default_rng(seed)
    start = np.stack([rng.uniform(-1, 1, n), rng.uniform(8, 9, n)], -1)
    v = np.stack([rng.normal(0, 0.1, n), -rng.uniform(0.8, 1.8, n)], -1)
    return (start[:, None] + v[:, None] * 0.1 * np.arange(steps)[:, None] + rng.normal(0, 0.01, (n, steps, 2))).astype(np.float32)


def bench(model: Model, repeats: int, steps: int) -> list[dict]:
    scene = make_scene("cross")
    nav = scene.navigator()
    goals = scene.goal_points[1:]  # east, south, west
    rows = []
    for n in SIZES:
        modes = {"net2": net2_mode(model), "sfm oracle": sfm_mode(np.full(n, 70.0), np.full(n, 0.7), np.full(n, 1.3))}
        obs = walks(n, steps)
        for name, mode in modes.items():
            est = make_estimator(nav, goals, mode, GoalConfig())
            state = est.run(obs[:, :20]).state  # a warmed-up state: every pedestrian past its first 10 samples
            z = obs[:, 20]
            up_first, up = timed(lambda: est.update(state, z), repeats)
            run_first, run = timed(lambda: est.run(obs).probabilities, max(3, repeats // 5))
            pr_first, pr = timed(lambda: est.predict(state, HORIZON).paths, repeats)
            rows.append({"pedestrians": n, "mode": name, "goals": len(goals), "horizon": HORIZON, "run_steps": steps,
                         "update_s": up, "update_first_s": up_first, "run_s": run, "run_first_s": run_first,
                         "predict_s": pr, "predict_first_s": pr_first})
    return rows


def table(rows: list[dict]) -> str:
    med = statistics.median
    lines = ["| pedestrians | mode model | update, ms (median) | update per pedestrian, us | batch run, ms per step | "
             "predict 3 goals x 48 steps, ms | predict per pedestrian, us | first call (compile): update / run / predict, s |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        n, up, pr = r["pedestrians"], med(r["update_s"]), med(r["predict_s"])
        lines.append(f"| {n} | {r['mode']} | {up * 1e3:.3f} | {up / n * 1e6:.2f} | {med(r['run_s']) / r['run_steps'] * 1e3:.3f} | "
                     f"{pr * 1e3:.2f} | {pr / n * 1e6:.1f} | {r['update_first_s']:.2f} / {r['run_first_s']:.2f} / {r['predict_first_s']:.2f} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20, help="timed calls after the warm-up (default 20)")
    ap.add_argument("--steps", type=int, default=100, help="observations per batch run (default 100)")
    ap.add_argument("--model", type=Path, help="a trained Net2 model file (default: Net2's initial weights)")
    ap.add_argument("--json", type=Path, help="also write every measurement to this file")
    args = ap.parse_args()
    info = machine()
    rows = bench(net2_model(args.model), args.repeats, args.steps)
    info["loadavg_at_end"] = os.getloadavg()
    print(f"machine: {info['nproc']} cores, {info['cpu']}; python {info['python']}, jax {info['jax']}; "
          f"load average {info['loadavg_at_start'][0]:.1f} -> {info['loadavg_at_end'][0]:.1f}")
    print(table(rows))
    if args.json:
        args.json.write_text(json.dumps({"machine": info, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
