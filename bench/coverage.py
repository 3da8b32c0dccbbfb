"""Measurement: can a single Gaussian per pedestrian be a calibrated uncertainty for the Predictor on real
walkers? (issue 13, `Prediction.covariance`; not built yet, this is what decides its error model.)

The Predictor (shipped net1) predicts every ETH/UCY window (schoeller protocol) of each leave-one-out
fold's train and test split. Its errors are split along and across the walker's estimated heading, and
per horizon (1.2, 2.4, 4.8 s) a zero-mean Gaussian with independent along/across sds is fitted by
maximum likelihood on the fold's train split:
- "constant": one sd per direction;
- "speed": log sd linear in log(estimated speed + 0.1 m/s);
- "speed+accel": also linear in log(observed acceleration + 0.05 m/s^2) (first and second half of the
  observation).
"mle" uses the fit as it is; "balanced" scales it by the factor that best meets both targets on train
(the largest of |1-sigma coverage - 39.3| / 8 and |2-sigma coverage - 86.5| / 3, minimised). Reported:
the fraction of test positions inside the 1- and 2-sigma ellipses, pooled over the five test splits
(targets 39.3 +- 8 % and 86.5 +- 3 %), and per scene at 4.8 s.

    .venv/bin/python bench/coverage.py [--data ../shared/data/eth_ucy] [--json PATH]
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import minimize  # installed with jax

sys.path.insert(0, str(Path(__file__).resolve().parent))
from predict import machine  # noqa: E402

from sfmnn.data.eth_ucy import SCENES, scene_windows, step_seconds  # noqa: E402
from sfmnn.predict.histories import prepare  # noqa: E402
from sfmnn.predict.predictor import Predictor  # noqa: E402

HORIZONS = {1.2: 2, 2.4: 5, 4.8: 11}  # s -> index of the 0.4 s benchmark step
FORMS = ("constant", "speed", "speed+accel")


def errors(predictor: Predictor, data: Path, scene: str, split: str) -> dict:
    """Along/across-heading errors (N, 12) m, the mask, and the features of every window of a split."""
    w = scene_windows(data, scene, split, "schoeller")
    dt = step_seconds(scene)
    pred = predictor.predict(w.observed, dt=dt, horizon=12 * dt, step=dt).positions
    hist = prepare(w.observed, dt, None, predictor.dt, 0, predictor.max_gap, predictor.still_speed, predictor.tracking_noise)
    v = (hist.window[:, -1] - hist.window[:, -2]) / predictor.dt
    speed = np.linalg.norm(v, axis=-1)
    u = np.where(speed[:, None] > 1e-6, v / np.maximum(speed, 1e-9)[:, None], [1.0, 0.0])
    e = np.nan_to_num(w.future - pred)
    o = w.observed
    accel = np.linalg.norm((o[:, 7] - o[:, 4]) - (o[:, 3] - o[:, 0]), axis=-1) / (3 * dt) / (4 * dt)
    return {"along": np.einsum("nkc,nc->nk", e, u), "across": np.einsum("nkc,nc->nk", e, np.stack([-u[:, 1], u[:, 0]], -1)),
            "mask": w.mask, "speed": speed, "accel": accel}


def design(e: dict, form: str) -> np.ndarray:
    cols = [np.ones_like(e["speed"])]
    if form != "constant":
        cols.append(np.log(e["speed"] + 0.1))
    if form == "speed+accel":
        cols.append(np.log(e["accel"] + 0.05))
    return np.stack(cols, -1)


def fit(along, across, X) -> np.ndarray:
    """Maximum-likelihood log-linear sds (along, across) of a zero-mean Gaussian: coefficients (2 p,)."""
    p = X.shape[1]

    def nll(th):
        la, lc = X @ th[:p], X @ th[p:]
        return np.mean(la + lc + 0.5 * (along**2 * np.exp(-2 * la) + across**2 * np.exp(-2 * lc)))

    th0 = np.zeros(2 * p)
    th0[0], th0[p] = np.log(np.sqrt(np.mean(along**2))), np.log(np.sqrt(np.mean(across**2)))
    return minimize(nll, th0, method="BFGS").x


def radius(along, across, X, th) -> np.ndarray:
    """Mahalanobis radius of each error under the fitted Gaussian."""
    p = X.shape[1]
    return np.sqrt(along**2 * np.exp(-2 * X @ th[:p]) + across**2 * np.exp(-2 * X @ th[p:]))


def balanced(r: np.ndarray) -> float:
    """The scale factor that best meets both coverage targets on r (train)."""
    factors = np.linspace(0.5, 2.0, 301)
    loss = [max(abs((r < f).mean() * 100 - 39.3) / 8, abs((r < 2 * f).mean() * 100 - 86.5) / 3) for f in factors]
    return float(factors[int(np.argmin(loss))])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=Path("../shared/data/eth_ucy"))
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    predictor = Predictor.from_pretrained("net1")
    folds = {s: {split: errors(predictor, args.data, s, split) for split in ("train", "test")} for s in SCENES}
    out = {"machine": machine(), "results": {}}
    for form in FORMS:
        for calibration in ("mle", "balanced"):
            pooled = {t: [] for t in HORIZONS}
            per_scene = {}
            for scene, d in folds.items():
                tr, te = d["train"], d["test"]
                for t, k in HORIZONS.items():
                    mk, mt = tr["mask"][:, k], te["mask"][:, k]
                    X, Xt = design(tr, form)[mk], design(te, form)[mt]
                    th = fit(tr["along"][mk, k], tr["across"][mk, k], X)
                    f = 1.0 if calibration == "mle" else balanced(radius(tr["along"][mk, k], tr["across"][mk, k], X, th))
                    r = radius(te["along"][mt, k], te["across"][mt, k], Xt, th) / f
                    pooled[t].append(r)
                    if t == 4.8:
                        per_scene[scene] = [float((r < 1).mean() * 100), float((r < 2).mean() * 100)]
            row = {f"{t} s": [float((np.concatenate(v) < 1).mean() * 100), float((np.concatenate(v) < 2).mean() * 100)]
                   for t, v in pooled.items()}
            out["results"][f"{form} {calibration}"] = {"pooled": row, "per_scene_4.8s": per_scene}
            print(f"{form:12s} {calibration:9s}" + "".join(f"  {t}: {a:.1f} / {b:.1f}" for t, (a, b) in row.items())
                  + "   4.8 s per scene: " + ", ".join(f"{s} {a:.0f}/{b:.0f}" for s, (a, b) in per_scene.items()))
    print("coverage in %, 1 sigma / 2 sigma (targets 39.3 +- 8 / 86.5 +- 3); machine:", out["machine"]["cpu"])
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
