"""Benchmark: how tracker noise reaches the prediction (issue 13), and what the state estimate costs on
real walkers, all in one run.

1. A straight walker at 1.5 m/s, observed for 0.9 s at 10 Hz (10 samples) or for 2.8 s at the
   ETH/UCY 2.5 Hz (8 samples), with Gaussian position noise of 0, 1, 2 and 5 cm per axis, `--draws`
   draws each, predicted 4.8 s ahead. Per method: the standard deviation of the 4.8 s end point
   sideways (across the walk) and along it, and the ADE over the 4.8 s against the true straight walk.
2. ETH/UCY (both protocols, each scene's test windows; skipped without the data): ADE/FDE averaged
   over the five scenes.

Methods, on the same inputs:
- "SFM-NN window": the network rolled out from the last 0.9 s linearly resampled from the samples (the
  paper's input, and the Predictor's before the state estimate);
- "SFM-NN": the Predictor (position and velocity from the Kalman filter over the whole history);
- "CV": constant velocity from the last two samples; "CV filtered": constant velocity from the
  Kalman filter's estimate.

    .venv/bin/python bench/noise.py [--draws 200] [--data ../shared/data/eth_ucy] [--model FILE] [--json PATH]
        [--sweep-accel 0.2 0.25 0.3 0.4]

--sweep-accel: instead, for each acceleration noise (m/s^2) of the filter, the 10 Hz / 2 cm sideways
spread of the Predictor and its ETH/UCY averages (how TrackingNoise.accel was chosen).
"""

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from predict import machine  # noqa: E402

from sfmnn.data.eth_ucy import resample  # noqa: E402
from sfmnn.experiments.baselines import constant_velocity  # noqa: E402
from sfmnn.experiments.benchmark import evaluate_eth_ucy  # noqa: E402
from sfmnn.experiments.table_methods import predictor_method, sfmnn_method  # noqa: E402
from sfmnn.learn.model import load_model  # noqa: E402
from sfmnn.learn.nets import DT  # noqa: E402
from sfmnn.predict.dynamics import rollout  # noqa: E402
from sfmnn.predict.predictor import Predictor, pretrained_path  # noqa: E402
from sfmnn.predict.state_estimate import TrackingNoise, kalman_weights  # noqa: E402

SPEED, HORIZON = 1.5, 4.8
NOISE = (0.0, 0.01, 0.02, 0.05)  # m
RATES = {"10 Hz": (0.1, 10), "2.5 Hz": (0.4, 8)}  # dt (s), samples


def walker(draws: int, dt: float, samples: int, noise: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Noisy observations (draws, samples, 2) m of a walk along +x, and the true future (H, 2) m at 0.1 s."""
    rng = np.random.default_rng(seed)
    t = (np.arange(samples) - (samples - 1)) * dt
    truth = np.stack([SPEED * t, np.zeros_like(t)], -1)
    future = np.stack([SPEED * DT * np.arange(1, int(round(HORIZON / DT)) + 1), np.zeros(int(round(HORIZON / DT)))], -1)
    return truth[None] + rng.normal(0.0, noise, (draws, samples, 2)), future


def methods(model, predictor: Predictor):
    """Each method: (observations (N, T, 2), dt) -> positions (N, 48, 2) at 0.1 .. 4.8 s."""
    steps = int(round(HORIZON / DT))
    times = DT * np.arange(1, steps + 1)

    def window(obs, dt):
        return np.asarray(rollout(model.spec, model.params, resample(obs, dt, DT, n_out=10), steps=steps,
                                  accel_scale=model.accel_scale))

    def cv_filtered(obs, dt):
        t = obs.shape[1]
        wp, wv, _ = kalman_weights(np.arange(t)[None] * dt, np.ones((1, t), bool), predictor.tracking_noise)
        p, v = np.einsum("t,ntc->nc", wp[0], obs), np.einsum("t,ntc->nc", wv[0], obs)
        return p[:, None] + times[None, :, None] * v[:, None]

    return {
        "SFM-NN window": window,
        "SFM-NN": lambda obs, dt: predictor.predict(obs, dt=dt, horizon=HORIZON, step=DT).positions,
        "CV": lambda obs, dt: constant_velocity(obs, dt, horizon=steps, dt_out=DT),
        "CV filtered": cv_filtered,
    }


def spread(draws: int, model, predictor: Predictor) -> list[dict]:
    rows = []
    for rate, (dt, samples) in RATES.items():
        for noise in NOISE:
            obs, future = walker(draws, dt, samples, noise, seed=int(noise * 1000))
            for name, method in methods(model, predictor).items():
                pred = method(obs, dt)
                end = pred[:, -1]
                rows.append({"rate": rate, "noise_m": noise, "method": name,
                             "sideways_sd_m": float(np.std(end[:, 1])), "along_sd_m": float(np.std(end[:, 0])),
                             "along_range_m": [float(end[:, 0].min()), float(end[:, 0].max())],
                             "ade_m": float(np.linalg.norm(pred - future[None], axis=-1).mean())})
    return rows


def eth_ucy(data: Path, model, predictor: Predictor) -> dict:
    cols = {"CV": lambda o, dt, scene: constant_velocity(o, dt), "SFM-NN window": sfmnn_method(model),
            "SFM-NN": predictor_method(predictor)}
    return {protocol: evaluate_eth_ucy(data, cols, protocol)["average"] for protocol in ("schoeller", "sgan")}


def sweep(accels: list[float], draws: int, data: Path, model) -> list[dict]:
    """The filter's acceleration noise against the two things it trades: tracker noise at 10 Hz, real walkers."""
    rows = []
    obs, _ = walker(draws, *RATES["10 Hz"], 0.02, seed=20)
    for accel in accels:
        predictor = Predictor(model, tracking_noise=TrackingNoise(accel=accel))
        end = predictor.predict(obs, dt=0.1, horizon=HORIZON, step=DT).positions[:, -1]
        row = {"accel": accel, "sideways_sd_10hz_2cm_m": float(np.std(end[:, 1]))}
        if data.is_dir():
            cols = {"SFM-NN": predictor_method(predictor)}
            row |= {protocol: evaluate_eth_ucy(data, cols, protocol)["average"]["SFM-NN"] for protocol in ("schoeller", "sgan")}
        rows.append(row)
        eth = "".join(f", {p} {row[p]['ade']:.4f}/{row[p]['fde']:.4f}" for p in ("schoeller", "sgan") if p in row)
        print(f"accel {accel} m/s^2: sideways sd {row['sideways_sd_10hz_2cm_m']:.3f} m{eth}")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--draws", type=int, default=200)
    ap.add_argument("--data", type=Path, default=Path("../shared/data/eth_ucy"))
    ap.add_argument("--model", type=Path, default=None, help="a net1 model file (default: the shipped net1)")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--sweep-accel", type=float, nargs="+", default=None)
    args = ap.parse_args()
    model = load_model(args.model or pretrained_path("net1"), expect="net1")
    if args.sweep_accel:
        out = {"machine": machine(), "sweep": sweep(args.sweep_accel, args.draws, args.data, model)}
        if args.json:
            args.json.write_text(json.dumps(out, indent=2))
        return
    predictor = Predictor(model)
    out = {"machine": machine(), "tracking_noise": asdict(predictor.tracking_noise),
           "straight_walker": spread(args.draws, model, predictor)}
    print(f"straight walker at {SPEED} m/s, {args.draws} draws; end point at {HORIZON} s (m)")
    print(f"{'rate':7s} {'noise':>6s} {'method':14s} {'sideways sd':>11s} {'along sd':>9s} {'ADE':>6s}")
    for r in out["straight_walker"]:
        print(f"{r['rate']:7s} {r['noise_m'] * 100:4.0f}cm {r['method']:14s} {r['sideways_sd_m']:11.3f} {r['along_sd_m']:9.3f} {r['ade_m']:6.3f}")
    if args.data.is_dir():
        out["eth_ucy"] = eth_ucy(args.data, model, predictor)
        for protocol, avg in out["eth_ucy"].items():
            print(f"ETH/UCY {protocol}: " + ", ".join(f"{k} {v['ade']:.4f}/{v['fde']:.4f}" for k, v in avg.items()))
    else:
        print(f"ETH/UCY skipped: no folder {args.data}")
    print("machine:", out["machine"]["cpu"], f"({out['machine']['nproc']} cores)")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
