"""Benchmark: the paper's full training protocol in sfmnn (JAX) next to the same loop in eager PyTorch.

Net1 on the open set (800 runs, seed 0) and Net2 on the cross set (1200 runs, seed 0), Adam lr 0.005,
batch 128, 300 epochs, MSE, validation MSE after every epoch in both loops. Both start from the same
initial weights and see the same features and targets; each is timed `--repeats` times (the first JAX
run includes compilation). A second table trains each network once more with sfmnn.learn.train.train (Net2
with both wall forms) and gives its metrics and physical read-out beside the simulated parameters.
Prints both tables and writes bench/train.json.

    .venv/bin/python bench/train.py [--epochs 300] [--repeats 3] [--torch-repeats 3] [--no-torch]

PyTorch is needed only here (pip install torch==2.13.0); it is not a dependency of sfmnn.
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

from sfmnn.data.simulate import SimConfig, simulate
from sfmnn.learn.features import Features, dataset_samples
from sfmnn.learn.nets import NetSpec, readout
from sfmnn.learn.train import TrainConfig, fit, initial_params, train
from sfmnn.world.scenes import make_scene

CASES = (("net1", "open", 800), ("net2", "cross", 1200))
FITS = (("net1", "sum"), ("net2", "sum"), ("net2", "closest"))  # (net, wall form) for the read-out table


def machine() -> dict:
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor())
    return {"nproc": os.cpu_count(), "cpu": cpu, "python": platform.python_version(), "jax": jax.__version__,
            "loadavg_at_start": os.getloadavg()}


def split_samples(net: str, data):
    """Training and validation (features, targets) of a dataset for `net`, and the seconds it took."""
    t = time.perf_counter()
    s = dataset_samples(data, "motion" if net == "net1" else "goal")
    train = data.split[s.run] == 0
    part = lambda keep: (Features(*(a[keep] for a in s.x)), s.y[keep])  # noqa: E731
    return part(train), part(~train), {"features_s": time.perf_counter() - t}


def torch_loop(spec: NetSpec, params: dict, tr, va, cfg: TrainConfig) -> tuple[float, float]:
    """The same training written plainly in eager PyTorch. Returns (seconds, final validation MSE)."""
    import torch

    def tensors(x, y):
        fields = (x.dP, x.D, x.e_d, x.d_w, x.n_w, y)
        return [torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32)) for a in fields]

    p = {k: torch.nn.Parameter(torch.tensor(np.asarray(v, np.float32))) for k, v in params.items()}

    def net(dP, D, e_d, d_w, n_w):
        f = (torch.sigmoid(D @ p["W_v"]) @ p["w_vs"])[:, None] * e_d
        f = f - torch.tanh((dP * p["W_V"]).sum(1)) * torch.exp(p["w_Vs"])
        if spec.kind == "net2":
            if spec.wall_form == "closest":
                k = d_w.argmin(1, keepdim=True)
                d_w, n_w = d_w.gather(1, k), n_w.gather(1, k[..., None].expand(-1, -1, 2))
            strength = torch.exp(p["w_A"] - d_w / torch.exp(p["w_B"]))
            f = f + (strength[..., None] * n_w).sum(1) * p["w_fs"]
        return f

    train, val = tensors(*tr), tensors(*va)
    opt = torch.optim.Adam(p.values(), lr=cfg.lr, betas=(cfg.b1, cfg.b2), eps=cfg.eps)
    gen = torch.Generator().manual_seed(cfg.seed)
    n = train[-1].shape[0]
    start = time.perf_counter()
    for _ in range(cfg.epochs):
        perm = torch.randperm(n, generator=gen)
        for lo in range(0, n, cfg.batch):
            idx = perm[lo : lo + cfg.batch]
            *x, y = (a[idx] for a in train)
            opt.zero_grad()
            loss = ((net(*x) - y) ** 2).mean()
            loss.backward()
            opt.step()
        with torch.no_grad():
            val_mse = float(((net(*val[:-1]) - val[-1]) ** 2).mean())
    return time.perf_counter() - start, val_mse


def bench_case(net: str, data, epochs: int, repeats: int, torch_repeats: int) -> dict:
    tr, va, prep = split_samples(net, data)
    cfg = TrainConfig(net=net, epochs=epochs)
    jax_s, jax_val = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        _, history = fit(*tr, *va, cfg)
        jax_s.append(time.perf_counter() - t)
        jax_val = float(history.val_mse[-1])
    row = {"net": net, "scene": data.scene.name, "sims": data.sims, "epochs": epochs, "train_samples": int(len(tr[1])),
           "steps": int(epochs * -(-len(tr[1]) // cfg.batch)), **prep,
           "jax_s": jax_s, "jax_median_s": statistics.median(jax_s), "jax_val_mse": jax_val}
    if torch_repeats:
        import torch

        init = {k: np.asarray(v) for k, v in initial_params(cfg).items()}
        runs = [torch_loop(cfg.spec, init, tr, va, cfg) for _ in range(torch_repeats)]
        row |= {"torch_s": [r[0] for r in runs], "torch_median_s": statistics.median(r[0] for r in runs),
                "torch_val_mse": runs[-1][1], "torch_threads": torch.get_num_threads(), "torch": torch.__version__}
        row["speedup"] = row["torch_median_s"] / row["jax_median_s"]
    return row


def fit_report(data, net: str, wall_form: str, epochs: int) -> dict:
    """Metrics and physical read-out of the paper's protocol (sfmnn.learn.train.train with its defaults)."""
    result = train(data, TrainConfig(net=net, wall_form=wall_form, epochs=epochs))
    ctx = result.context
    r = readout(result.spec, result.params, mass=ctx["mass_ref"], typical_speed=ctx["typical_speed"])
    return {"net": net, "wall_form": wall_form if net == "net2" else None, "metrics": result.metrics,
            "readout": {k: r[k] for k in ("v_d", "tau", "A", "B", "typical_speed")}, "simulated": ctx["simulated"],
            "mass_ref": ctx["mass_ref"], "v_d_curve": dict(zip(r["curve"]["speed"][4::5], r["curve"]["v_d"][4::5]))}


def fit_table(rows: list[dict]) -> str:
    head = ("| net | train MSE (m/s^2)^2 | val MSE (m/s^2)^2 | train / val MSE of m a, N^2 | paper's train MSE | "
            "v_d at typical speed, m/s | tau, s | A, N | B, m |")
    lines = [head, "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        m, o, sim = r["metrics"], r["readout"], r["simulated"]
        name = r["net"] + (f" ({r['wall_form']})" if r["wall_form"] else "")
        wall = (f"{o['A']:.0f} (sim {sim['A']:g}) | {o['B']:.3f} (sim {sim['B']:g})" if o["A"] is not None else "- | -")
        lines.append(f"| {name} | {m['train_mse']:.3g} | {m['val_mse']:.3g} | {m['train_mse_N2']:.3g} / {m['val_mse_N2']:.3g} | "
                     f"{m['paper_train_mse']:.3g} | {o['v_d']:.2f} at {o['typical_speed']:.2f} (sim U[{sim['v_d'][0]:.1f}, "
                     f"{sim['v_d'][1]:.1f}]) | {o['tau']:.2f} (sim U[{sim['tau'][0]:.1f}, {sim['tau'][1]:.1f}]) | {wall} |")
    return "\n".join(lines)


def table(rows: list[dict]) -> str:
    head = "| net | data | steps | JAX median s (runs) | JAX val MSE | PyTorch median s (runs) | PyTorch val MSE | ratio |"
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        runs = lambda k: ", ".join(f"{v:.1f}" for v in r.get(k, []))  # noqa: E731
        torch_cols = (f"{r['torch_median_s']:.1f} ({runs('torch_s')}) | {r['torch_val_mse']:.3g} | {r['speedup']:.1f}x"
                      if "torch_s" in r else "- | - | -")
        lines.append(f"| {r['net']} | {r['scene']} {r['sims']} | {r['steps']} | {r['jax_median_s']:.1f} "
                     f"({runs('jax_s')}) | {r['jax_val_mse']:.3g} | {torch_cols} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--epochs", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--torch-repeats", type=int, default=3)
    ap.add_argument("--no-torch", action="store_true")
    ap.add_argument("--out", type=Path, default=Path(__file__).with_suffix(".json"))
    args = ap.parse_args()
    info = machine()
    data = {net: simulate(make_scene(scene), SimConfig(sims=sims, seed=0)) for net, scene, sims in CASES}
    rows = [bench_case(net, data[net], args.epochs, args.repeats, 0 if args.no_torch else args.torch_repeats)
            for net, _, _ in CASES]
    fits = [fit_report(data[net], net, form, args.epochs) for net, form in FITS]
    info["loadavg_at_end"] = os.getloadavg()
    print(f"machine: {info['nproc']} cores, {info['cpu']}; jax {info['jax']}")
    print(table(rows))
    print()
    print(fit_table(fits))
    args.out.write_text(json.dumps({"machine": info, "rows": rows, "fits": fits}, indent=1) + "\n")


if __name__ == "__main__":
    main()
