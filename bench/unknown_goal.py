"""Benchmark: what `positions` should be when Net2's goal filter prefers no goal (issue 13, finding 2).

Simulated `cross` and `hallway` runs (walking starts, `--runs` each, seed 5); from each run long enough,
one window of 10 samples at 0.1 s at a random time (shorter than the goal filter's warm-up, so every
goal probability is 1/K), predicted 4.8 s ahead with the shipped net2 and the scene's goals and walls.
ADE over the 4.8 s, m, of:
- "goal given first": the path to the goal at index 0 (what 0.2.0 answered), over three goal orders;
- "probability-weighted": the mean of the per-goal paths;
- "Net2 along its motion": Net2 with e_d along its own last step, walls on;
- "Net1": the shipped net1 (what the Predictor answers now, status goal_unknown);
- "best goal (oracle)": the per-goal path closest to the truth.

    .venv/bin/python bench/unknown_goal.py [--runs 120] [--json PATH]
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from predict import machine  # noqa: E402

from sfmnn.data.simulate import SimConfig, simulate  # noqa: E402
from sfmnn.predict.dynamics_kernel import compiled_rollout_paths  # noqa: E402
from sfmnn.predict.predictor import Predictor  # noqa: E402
from sfmnn.world.scenes import make_scene  # noqa: E402

H = 48  # 4.8 s at 0.1 s


def scene_scores(name: str, runs: int, net1: Predictor, net2: Predictor) -> dict:
    scene = make_scene(name)
    data = simulate(scene, SimConfig(sims=runs, seed=5, initial="walking"))
    rng = np.random.default_rng(0)
    scores: dict[str, list[float]] = {k: [] for k in ("goal given first", "probability-weighted", "Net2 along its motion",
                                                      "Net1", "best goal (oracle)")}
    o, nav = net2._scene(scene.walls)
    for i in range(data.sims):
        length = int(data.length[i])
        if length <= 10 + H:
            continue
        t = int(rng.integers(10, length - H))
        obs, truth = data.positions[i, t - 10 : t][None], data.positions[i, t : t + H]

        def ade(path):
            return float(np.linalg.norm(path - truth, axis=-1).mean())

        pred = net2.predict(obs, dt=0.1, walls=scene.walls, goals=scene.goal_points)
        assert pred.status[0] == "goal_unknown"
        scores["probability-weighted"].append(ade(np.einsum("k,khc->hc", pred.goal_probs[0], pred.goal_paths[0])))
        scores["best goal (oracle)"].append(min(ade(p) for p in pred.goal_paths[0]))
        scores["Net1"].append(ade(net1.predict(obs, dt=0.1).positions[0]))
        for seed in range(3):  # the goal that happens to come first
            order = np.random.default_rng(seed).permutation(len(scene.goal_points))
            scores["goal given first"].append(ade(net2.predict(obs, dt=0.1, walls=scene.walls,
                                                               goals=scene.goal_points[order]).goal_paths[0, 0]))
        hist = net2.histories(obs, dt=0.1)
        window = np.zeros((8, 10, 2), np.float32)
        window[0] = hist.window[0]
        off = np.zeros((8, 2), np.float32)
        off[0] = hist.origin[0] - o
        rel = np.asarray(compiled_rollout_paths(net2.spec, net2._params, window, None, off, nav, None, net2._scale, net2._dt, H, 1))
        scores["Net2 along its motion"].append(ade(rel[:, :, 0] + hist.origin[0]))
    return {k: {"ade_m": float(np.mean(v)), "n": len(v)} for k, v in scores.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=120)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    net1, net2 = Predictor.from_pretrained("net1"), Predictor.from_pretrained("net2")
    out = {"machine": machine(), "scenes": {s: scene_scores(s, args.runs, net1, net2) for s in ("cross", "hallway")}}
    print("ADE over 4.8 s (m) when no goal is preferred:")
    for method in out["scenes"]["cross"]:
        print(f"  {method:24s}" + "".join(f"  {s} {out['scenes'][s][method]['ade_m']:.2f} (n={out['scenes'][s][method]['n']})"
                                          for s in out["scenes"]))
    print("machine:", out["machine"]["cpu"], f"({out['machine']['nproc']} cores)")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
