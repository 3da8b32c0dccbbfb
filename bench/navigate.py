"""Benchmark: the navigation planner's cycle (prediction + planning) with 20 people, per predictor (issue 28).

A synthetic scene of 20 walkers (seeded; straight walks at 0.8-1.5 m/s across a 12 m square, each
re-entering when it leaves) is replayed as a tracker's 10 Hz frames (`ReplayHumans` on a hand-made
`Recording`); the robot crosses it with the reference planner. One cycle = the predictor's forecast
from the frame (for the sfmnn models `Predictor.stream` update + predict + the covariance read) and
the planner's choice; timed with time.perf_counter over `--cycles` cycles after the warm-up (every
shape compiled first). Reported per predictor: median and p99 ms of wall time, and of the process's
CPU time (all threads: the work a cycle needs, what a machine shared with other jobs still shows), and the CPU. Target (issue 28):
p99 <= 10 ms with every predictor, on the 2-core machine.

    PYTHONPATH=src .venv/bin/python bench/navigate.py [--cycles 300] [--predictors cv net1 ...] [--json PATH]
"""

import argparse
import json
import platform
import subprocess

import numpy as np

from sfmnn.navigate.episodes import body_gap, plan_at, warm_up
from sfmnn.navigate.planner import Planner
from sfmnn.navigate.predictors import NAMES, make_predictor
from sfmnn.navigate.replay import Recording, ReplayHumans

PEOPLE = 20
SIDE_M = 12.0


def scene(seconds: float = 120.0, seed: int = 0) -> Recording:
    """20 walkers crossing a SIDE_M square in random directions, wrapping round (10 Hz)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, 0.1)
    start = rng.uniform(0, SIDE_M, (PEOPLE, 2))
    angle = rng.uniform(0, 2 * np.pi, PEOPLE)
    speed = rng.uniform(0.8, 1.5, PEOPLE)
    v = speed[:, None] * np.stack([np.cos(angle), np.sin(angle)], -1)
    positions = np.mod(start[None] + t[:, None, None] * v[None], SIDE_M) - SIDE_M / 2  # (T, P, 2)
    jump = np.concatenate([np.zeros((1, PEOPLE), bool), np.hypot(*np.diff(positions, axis=0).T).T > 1.0])
    ids = np.cumsum(jump, axis=0) * PEOPLE + np.arange(PEOPLE)  # a walker that wraps round is a new track
    people = np.unique(ids)
    dense = np.full((len(t), len(people), 2), np.nan)
    col = {p: j for j, p in enumerate(people)}
    for k in range(len(t)):
        dense[k, [col[i] for i in ids[k]]] = positions[k]
    return Recording("bench", t, dense, tuple(int(p) for p in people))


def cpu() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        return next(line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith("Model name"))
    except (OSError, subprocess.CalledProcessError, StopIteration):
        return platform.processor() or "unknown"


def measure(name: str, cycles: int) -> dict:
    import time

    rec = scene()
    episodes = [{"file": "bench", "t0": 5.0 + 10.0 * i, "start": [-5.0, -5.0], "goal": [5.0, 5.0], "time_limit": 9.9}
                for i in range(10)]
    humans = ReplayHumans(episodes, {"bench": rec})
    planner = Planner()
    predictor = make_predictor(name, planner.config.horizon, planner.config.pred_step)
    planner.reset(None)
    warm_up(predictor, planner, PEOPLE + 4)
    times, cpu_times = [], []
    seed = 0
    while len(times) < cycles:
        episode, crowd = humans.reset(seed)
        predictor.reset(humans)
        planner.reset(episode.walls)
        position, velocity, heading, told = episode.robot_start.copy(), np.zeros(2), 0.0, None
        for _ in range(int(episode.time_limit / 0.1)):
            start, start_cpu = time.perf_counter(), time.process_time()
            forecast = predictor.forecast(crowd, told)
            plan = planner.plan(position, velocity, heading, episode.robot_goal, forecast)
            times.append((time.perf_counter() - start) * 1e3)
            cpu_times.append((time.process_time() - start_cpu) * 1e3)
            position, velocity, heading = plan.positions[0], plan.velocities[0], float(plan.headings[0])
            told = plan_at(plan.positions, planner.config.stride, planner.config.pred_steps)
            crowd = humans.step(position, velocity)
            if body_gap(position, crowd, episode.robot_radius) < 0 or len(times) >= cycles:
                break
        seed += 1
    t = np.array(times)
    return {"predictor": name, "cycles": len(t), "people": PEOPLE, "median_ms": float(np.median(t)),
            "p99_ms": float(np.percentile(t, 99)), "max_ms": float(t.max()), "cpu_median_ms": float(np.median(cpu_times)),
            "cpu_p99_ms": float(np.percentile(cpu_times, 99))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=300)
    parser.add_argument("--predictors", nargs="+", default=list(NAMES), choices=NAMES)
    parser.add_argument("--json")
    args = parser.parse_args()
    rows = [measure(name, args.cycles) for name in args.predictors]
    report = {"cpu": cpu(), "rows": rows}
    print(f"CPU: {report['cpu']}; {PEOPLE} people, {args.cycles} cycles per predictor")
    print("| predictor | median ms | p99 ms | max ms | CPU time median / p99 ms |\n|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['predictor']} | {r['median_ms']:.2f} | {r['p99_ms']:.2f} | {r['max_ms']:.2f} | "
              f"{r['cpu_median_ms']:.2f} / {r['cpu_p99_ms']:.2f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
