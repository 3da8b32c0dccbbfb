"""Goal-estimator settings against the oracle on the cross runs (docs/goals.md, "Why Net2 trails").

For each GoalConfig variant, the accuracy of Net2 and of the oracle at 1-4 s and at 25/50/75% of each
run, and the largest oracle - Net2 gap, on the training or the validation runs of the data the model
was trained on (simulated again from the model's metadata).

    .venv/bin/python scripts/goal_settings.py [--split train|val] [--noise SIGMA] [--model FILE]
        [FIELD=VALUE ...]          e.g. accel_noise=0.05 switch=0.001 window=observed
"""

import argparse
import dataclasses

import numpy as np

from sfmnn.data.simulate import SimConfig, simulate
from sfmnn.data.synthetic import TRAIN, VAL
from sfmnn.experiments import goal_experiments as ge
from sfmnn.predict.goals import GoalConfig
from sfmnn.predict.predictor import Predictor
from sfmnn.world.scenes import make_scene


def variant(base: GoalConfig, text: str) -> GoalConfig:
    field, value = text.split("=", 1)
    return dataclasses.replace(base, **{field: value if field == "window" else float(value)})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", choices=("train", "val"), default="train")
    ap.add_argument("--noise", type=float, default=0.0, help="observation noise, m")
    ap.add_argument("--model", help="Net2 model file (default: the shipped net2)")
    ap.add_argument("variants", nargs="*", help="GoalConfig FIELD=VALUE, one variant each")
    args = ap.parse_args()
    model = (Predictor.from_file(args.model) if args.model else Predictor.from_pretrained("net2")).model
    trained = model.context["data"]
    data = simulate(make_scene("cross"), SimConfig(sims=int(trained["sims"]), seed=int(trained["seed"])))
    runs = data.runs(TRAIN if args.split == "train" else VAL)
    gr = ge.goal_runs(data, runs, args.noise, 0)
    base = GoalConfig(obs_noise=max(args.noise, ge.MIN_OBS_NOISE))
    print(f"{len(runs)} {args.split} runs of cross, noise {args.noise} m; points 1, 2, 3, 4 s, 25, 50, 75%")
    for name, cfg in [("default", base)] + [(v, variant(base, v)) for v in args.variants]:
        acc = {}
        for mode, est in ge.estimators(model, gr, cfg).items():
            a = ge.accuracy(est.run(gr.observations).probabilities, gr.truth, data.length[runs], data.dt)
            acc[mode] = list(a["accuracy_at"].values()) + list(a["accuracy_at_fraction"].values())
        gap = max(np.subtract(acc["oracle"], acc["net2"]))
        print(f"{name:24s} net2 " + " ".join(f"{x:.3f}" for x in acc["net2"]) + " | oracle "
              + " ".join(f"{x:.3f}" for x in acc["oracle"]) + f" | largest gap {gap:.3f}", flush=True)


if __name__ == "__main__":
    main()
