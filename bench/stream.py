"""Benchmark: a robot's 10 Hz loop through Predictor.stream, replaying real recordings (issue 26).

Each ETH/UCY test recording (its `test/` files, resampled to 10 Hz frames, stamps from 1.7e9 s) and a
synthetic tracker log (3 cm noise, people appearing, leaving, turning, stopping and dropping out) is
fed frame by frame to `stream.update`, and after each frame `stream.predict()` is called and its
covariance read (a planner reads it every cycle; for mode models the modes' covariances too). One
call = update + predict + covariance. Reported per model and log: the median, p99 and max latency of
a call (all calls, and the calls with at most 50 people), the most people in a frame, and the XLA
compilations after `stream.warmup(most people)` (counted from jax's compilation events; the target
is 0). Baseline in the same run: constant velocity from each track's last two detections (numpy),
on the same frames. Targets on the 2-core machine (issue 26): 0 compilations after warm-up; max call
<= 10 ms and p99 <= 3 ms with net1 and modes-3 for up to 50 people, the covariance read included.

    .venv/bin/python bench/stream.py [--data-dir ../shared/data/eth_ucy] [--models net1 modes-3]
        [--seconds S] [--low-latency [CORE]] [--json PATH]

--seconds cuts each recording to its first S s (default: whole). --low-latency runs the loop under
sfmnn.predict.low_latency.setup (XLA's small-loop flag; with CORE, pinned to that core), the set-up
docs/predictor.md recommends for a robot's loop.
"""

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import jax
import jax.monitoring
import numpy as np

from sfmnn.data.eth_ucy import SCENES, read_benchmark, scene_files
from sfmnn.data.tracker_log import Frame, recording_log, synthetic_log
from sfmnn.predict import low_latency
from sfmnn.predict.predictor import Predictor

FRAME_SECONDS = 0.04  # s per ETH/UCY frame id (10 ids = 0.4 s)
MAX_PEOPLE_TARGET = 50
MAX_GAP = 2.0  # s: the baseline forgets tracks as the Predictor's default does
COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"


def logs(data_dir: Path | None, seconds: float | None) -> dict[str, list[Frame]]:
    """The logs replayed: each scene's test recordings as 10 Hz frames, and a synthetic one."""
    out = {}
    if data_dir is not None:
        for scene in SCENES:
            for path in scene_files(data_dir, scene, "test"):
                rows = read_benchmark(path)
                frames = recording_log(rows.ped, rows.frame * FRAME_SECONDS, rows.position)
                out[f"{scene}/{path.stem}"] = frames if seconds is None else frames[: int(seconds * 10)]
    synth = synthetic_log(120.0 if seconds is None else seconds, 40, seed=0, dropout_rate_hz=0.1)
    out["synthetic (dropouts)"] = synth
    return out


def cv_call(last: dict, frame: Frame, times: np.ndarray) -> np.ndarray:
    """The baseline: constant velocity from each track's last two detections, (N, H, 2) m."""
    for i, xy in zip(frame.ids.tolist(), frame.positions):
        prev = last.get(i)
        last[i] = (frame.stamp, xy, prev)
    for i in [i for i, (t, _, _) in last.items() if t < frame.stamp - MAX_GAP]:  # forgotten, as the stream forgets
        del last[i]
    out = []
    for t, xy, prev in last.values():
        v = (xy - prev[1]) / (t - prev[0]) if prev is not None and t > prev[0] else np.zeros(2)
        out.append(xy + v * (times[:, None] + frame.stamp - t))
    return np.asarray(out)


def replay(predictor: Predictor | None, frames: list[Frame]) -> dict:
    """One pass over frames; latency per call (ms), people per call, compilations after warm-up."""
    count = [0]

    def on(event, _duration, **_):
        count[0] += event == COMPILE_EVENT

    jax.monitoring.register_event_duration_secs_listener(on)
    most = max(len(f.ids) for f in frames)
    lat, people = [], []
    try:
        if predictor is None:  # CV baseline
            last, times = {}, np.round(0.1 * np.arange(1, 49), 9)
            for f in frames:
                t1 = time.perf_counter()
                cv_call(last, f, times)
                lat.append(time.perf_counter() - t1)
                people.append(len(f.ids))
            return {"latency_ms": np.asarray(lat) * 1e3, "people": np.asarray(people), "most": most, "compilations": 0}
        stream = predictor.stream(history=3.2)
        t1 = time.perf_counter()
        stream.warmup(max(most, 1))
        warm = time.perf_counter() - t1
        before = count[0]
        for f in frames:
            t1 = time.perf_counter()
            stream.update(f.stamp, f.ids, f.positions)
            pred = stream.predict()
            _ = pred.covariance, pred.mode_covariance  # read, as a planner does (computed when first read)
            lat.append(time.perf_counter() - t1)
            people.append(len(pred.ids))
        return {"latency_ms": np.asarray(lat) * 1e3, "people": np.asarray(people), "most": most,
                "compilations": count[0] - before, "warmup_s": warm}
    finally:
        jax.monitoring.unregister_event_duration_listener(on)


def summary(r: dict) -> dict:
    lat, small = r["latency_ms"], r["latency_ms"][r["people"] <= MAX_PEOPLE_TARGET]
    stats = {"calls": int(len(lat)), "most_people": int(r["most"]), "compilations_after_warmup": int(r["compilations"]),
             "median_ms": float(np.median(lat)), "p99_ms": float(np.percentile(lat, 99)), "max_ms": float(lat.max())}
    if len(small):
        stats |= {"median_ms_le50": float(np.median(small)), "p99_ms_le50": float(np.percentile(small, 99)),
                  "max_ms_le50": float(small.max()), "calls_le50": int(len(small))}
    if "warmup_s" in r:
        stats["warmup_s"] = float(r["warmup_s"])
    return stats


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data-dir", type=Path, default=Path("../shared/data/eth_ucy"))
    ap.add_argument("--models", nargs="+", default=["net1", "modes-3"])
    ap.add_argument("--seconds", type=float, default=None)
    ap.add_argument("--low-latency", nargs="?", const=-1, type=int, default=None, metavar="CORE",
                    help="run under sfmnn.predict.low_latency.setup (pinned to CORE if given)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    if args.low_latency is not None:
        low_latency.setup(core=None if args.low_latency < 0 else args.low_latency)
    data_dir = args.data_dir if args.data_dir.is_dir() else None
    if data_dir is None:
        print(f"(no ETH/UCY data at {args.data_dir}: the synthetic log only)", file=sys.stderr)
    replays = logs(data_dir, args.seconds)
    results = {}
    print("| model | log | calls | most people | compilations after warm-up | median ms | p99 ms | max ms | p99 / max ms, <= 50 people | CV median ms |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in args.models:
        predictor = Predictor.from_pretrained(name)
        for log, frames in replays.items():
            cv = summary(replay(None, frames))
            s = summary(replay(predictor, frames))
            results[f"{name} {log}"] = {"model": name, "log": log, **s, "cv_median_ms": cv["median_ms"]}
            small = f"{s['p99_ms_le50']:.2f} / {s['max_ms_le50']:.2f}" if "p99_ms_le50" in s else "-"
            print(f"| {name} | {log} | {s['calls']} | {s['most_people']} | {s['compilations_after_warmup']} | {s['median_ms']:.2f} | "
                  f"{s['p99_ms']:.2f} | {s['max_ms']:.2f} | {small} | {cv['median_ms']:.3f} |", flush=True)
    if args.json:
        machine = {"python": platform.python_version(), "jax": jax.__version__, "machine": platform.machine(), "processor": platform.processor(),
                   "low_latency": args.low_latency}
        args.json.write_text(json.dumps({"machine": machine, "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
