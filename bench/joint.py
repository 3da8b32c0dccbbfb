"""Benchmark: what predicting pedestrians together buys on ETH/UCY (issue 15), leave-one-out.

For each scene: the social branch is fitted on the other scenes (`sfmnn train social --fold SCENE`:
every 4th of the train split's TrajNet++ scenes, early stopping on the val split), then the scene's
test split, converted to TrajNet++ (every sgan window a scene: its primary and the neighbours seen
in all 8 observed steps), is predicted by the shipped net1 alone and jointly with that law
(`sfmnn evaluate trajnet --joint --social FILE`). Reported: ADE/FDE of the primary, Col-I (predicted
primary within 0.2 m of a predicted neighbour) and Col-II (of a true neighbour), % of scenes.
Target: Col-I at least halved with ADE at most 0.01 m worse.

    .venv/bin/python bench/joint.py --data-dir ../shared/data/eth_ucy [--folds eth,hotel] [--overlap 30000]
        [--phi 45] [--json PATH]
"""

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from dataclasses import asdict, replace
from pathlib import Path

from sfmnn.data.eth_ucy import SCENES
from sfmnn.data.trajnet import eth_ucy_to_ndjson, read_trajnet
from sfmnn.experiments.social_fit import START, eth_ucy_samples, fit_real
from sfmnn.experiments.table_methods import predictor_method
from sfmnn.experiments.trajnet import evaluate_trajnet
from sfmnn.learn.social import readout
from sfmnn.predict.predictor import Predictor


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", required=True)
    ap.add_argument("--folds", default=",".join(SCENES))
    ap.add_argument("--overlap", type=float, default=30000.0, help="the fit's overlap weight (sfmnn train social --overlap)")
    ap.add_argument("--phi", type=float, default=45.0, help="field of view, deg (sfmnn train social --phi)")
    ap.add_argument("--every", type=int, default=4)
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--json", help="also write the results to this file")
    args = ap.parse_args(argv)
    net1 = Predictor.from_pretrained("net1")
    rows = {}
    for fold in args.folds.split(","):
        start = time.perf_counter()
        train = eth_ucy_samples(args.data_dir, fold, "train", net1, every=args.every)
        val = eth_ucy_samples(args.data_dir, fold, "val", net1)
        init = replace(START, phi_deg=args.phi)
        params, _ = fit_real(train, val, net1, init=init, overlap=args.overlap, epochs=args.epochs)
        law = readout(params)
        fitted = time.perf_counter() - start
        with tempfile.TemporaryDirectory() as tmp:
            files = read_trajnet(eth_ucy_to_ndjson(args.data_dir, fold, "test", Path(tmp) / f"{fold}.ndjson"))
        methods = {"alone": predictor_method(net1), "joint": predictor_method(Predictor(net1.model, social=law), joint=True)}
        result = evaluate_trajnet(files, methods)["overall"]
        rows[fold] = {"law": asdict(law), "fit_s": fitted,
                      "train_scenes": len(train), "val_scenes": len(val)} | result
        a, j = result["alone"], result["joint"]
        print(f"{fold}: alone {a['ade']:.4f} / {a['col_i']:.2f} %, joint {j['ade']:.4f} / {j['col_i']:.2f} % ({a['n']} scenes; "
              f"law V0 {law.V0:.3g} sigma {law.sigma:.3g} dt_s {law.dt_s:.3g} c {law.c:.3g}; fit {fitted:.0f} s)", file=sys.stderr)
    print(f"Machine: {os.cpu_count()} CPUs, {platform.processor() or platform.machine()}; overlap {args.overlap:g}, "
          f"phi {args.phi:g} deg, every {args.every}th training scene, {args.epochs} epochs.\n")
    print("| scene | scenes | ADE / FDE alone | ADE / FDE joint | Col-I alone | Col-I joint | Col-II alone | Col-II joint | "
          "law: V0, sigma, dt_s, c |")
    print("|---|---|---|---|---|---|---|---|---|")
    for fold, r in rows.items():
        a, j, law = r["alone"], r["joint"], r["law"]
        print(f"| {fold} | {a['n']} | {a['ade']:.3f} / {a['fde']:.3f} | {j['ade']:.3f} / {j['fde']:.3f} | {a['col_i']:.2f} | "
              f"{j['col_i']:.2f} | {a['col_ii']:.2f} | {j['col_ii']:.2f} | {law['V0']:.2f}, {law['sigma']:.3f}, "
              f"{law['dt_s']:.2f}, {law['c']:.3f} |")
    if len(rows) > 1:
        mean = {m: {k: sum(r[m][k] for r in rows.values()) / len(rows) for k in ("ade", "fde", "col_i", "col_ii")}
                for m in ("alone", "joint")}
        a, j = mean["alone"], mean["joint"]
        print(f"| mean of scenes | | {a['ade']:.3f} / {a['fde']:.3f} | {j['ade']:.3f} / {j['fde']:.3f} | {a['col_i']:.2f} | "
              f"{j['col_i']:.2f} | {a['col_ii']:.2f} | {j['col_ii']:.2f} | |")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
