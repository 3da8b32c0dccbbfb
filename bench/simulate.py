"""Benchmark: generating the paper's two datasets with sfmnn's simulator, against PySocialForce.

    .venv/bin/python bench/simulate.py [--repeats 5] [--json PATH]

Prints a Markdown table. Every time is the median of --repeats runs after one warm-up run (which
pays jax's trace + compile and numba's JIT; reported separately). sfmnn and PySocialForce are
measured in the same process, so their ratio is not skewed by a noisy machine's slow minutes.

Workloads (the paper's section IV datasets): `open` = 800 runs, `cross` = 1200 runs; one pedestrian
per run, 20 s recorded at 0.1 s, integrated at 0.01 s (10 inner steps per recorded step).

Pedestrian-steps are counted the same way for both simulators: the recorded 0.1 s samples of each
run from t = 0 up to and including the first sample within goal_radius (0.5 m) of the goal (all 201
if never), i.e. `Dataset.samples` for sfmnn, and the same rule applied to PySocialForce's trajectory.
The "computed" column counts what the integrator actually evaluated instead: sfmnn integrates
every run of every 256-run chunk (padding included) for all 201 records whether frozen or not;
PySocialForce steps every pedestrian for all 2000 inner steps (200 records).

PySocialForce (PyPI `pysocialforce`, install it into the venv only for this benchmark) is set up as
the same workload: same runs (start, initial velocity, goal, desired speed from sfmnn's draw),
same 0.01 s step (`peds.step_width`), same duration, the scene's wall segments as line obstacles,
and only the forces that act on a lone pedestrian (DesiredForce, ObstacleForce). Two variants:
  batched  - all runs as pedestrians of one scene with the social force off. With one pedestrian
             per run the social force is exactly zero, and every remaining force is per pedestrian,
             so this integrates the same trajectories as one scene per run; it is PySocialForce's
             fastest way to do this workload (numpy vectorises over pedestrians).
  per run  - one Simulator per run, run one after the other, as a user would write it literally.
Runs measured can be a subset (evenly spaced run indices); whole-dataset wall times are then
extrapolated linearly in runs and marked "~". Rates (pedestrian-steps/s) are measured, not
extrapolated. What is not equivalent: PySocialForce has no path planning (it walks straight at the
goal, sfmnn follows a visibility-graph path round corners), no mass and one global relaxation time
(0.7 s, the middle of sfmnn's 0.5-0.9 s), caps speed at the desired speed, and its obstacle force
is a different law (sum over points sampled every 0.1 m along each wall, factor 10, sigma 0.2 m).
"""

import argparse
import json
import logging
import os
import platform
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

import jax  # noqa: E402

from sfmnn.data import simulate as sim_mod  # noqa: E402
from sfmnn.world.scenes import make_scene  # noqa: E402

PAPER = {"open": 800, "cross": 1200}
TARGET_TOTAL_S = 2.0
TARGET_RATIO = 20.0
PSF_TAU = 0.7  # s, PySocialForce's single relaxation time (middle of sfmnn's tau range)


def machine() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "nproc": os.cpu_count(),
        "affinity": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "cpu": cpu,
        "python": platform.python_version(),
        "jax": jax.__version__,
        "jax_devices": [str(d) for d in jax.devices()],
        "numpy": np.__version__,
    }


def median(xs):
    return float(statistics.median(xs))


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def valid_samples(positions, goal, goal_radius):
    """Recorded samples per run up to and including the first one within goal_radius of the goal.

    positions (T, N, 2) at the recording step; goal (N, 2). Returns (N,) int.
    """
    near = np.linalg.norm(positions - goal[None], axis=-1) < goal_radius
    first = np.where(near.any(axis=0), near.argmax(axis=0), positions.shape[0] - 1)
    return first + 1


# ---------------------------------------------------------------- sfmnn


def bench_sfmnn(repeats: int, seed: int) -> dict:
    scenes = {name: make_scene(name) for name in PAPER}
    cfgs = {name: sim_mod.SimConfig(sims=n, seed=seed) for name, n in PAPER.items()}
    out = {}
    for name in PAPER:  # warm-up: the first navigator build runs jax ops eagerly (each compiled on
        # first use); the first simulate() then traces and compiles the integrator
        nav_first, _ = timed(scenes[name].navigator)
        first, ds = timed(lambda: sim_mod.simulate(scenes[name], cfgs[name]))
        out[name] = {"navigator_first_s": nav_first, "first_call_s": first, "times_s": [], "samples": ds.samples,
                     "reached": int(ds.reached.sum()), "runs": ds.sims}
    totals = []
    for _ in range(repeats):
        total = 0.0
        for name in PAPER:
            t, ds = timed(lambda: sim_mod.simulate(scenes[name], cfgs[name]))
            assert ds.samples == out[name]["samples"], "sfmnn is not deterministic"
            out[name]["times_s"].append(t)
            total += t
        totals.append(total)
        for name in PAPER:  # right after, so that a noisy machine skews parts and total alike
            for part, t in breakdown(scenes[name], cfgs[name]).items():
                out[name].setdefault("parts_s", {}).setdefault(part, []).append(t)
    for name, r in out.items():
        cfg = cfgs[name]
        records = int(round(cfg.duration / cfg.dt)) + 1
        padded = -(-r["runs"] // sim_mod.CHUNK) * sim_mod.CHUNK
        r["median_s"] = median(r["times_s"])
        r["compile_s"] = r["first_call_s"] - r["median_s"]
        r["computed_steps"] = padded * records  # scan iterations x runs in the chunks, 10 inner steps each
        r["computed_inner_steps"] = padded * records * cfg.inner_steps
        r["steps_per_s"] = r["samples"] / r["median_s"]
        r["computed_steps_per_s"] = r["computed_steps"] / r["median_s"]
        r["breakdown_s"] = {part: median(ts) for part, ts in r["parts_s"].items()}
    out["total"] = {"times_s": totals, "median_s": median(totals)}
    return out


def breakdown(scene, cfg) -> dict:
    """One timing of each part of simulate(): draw, navigator, compiled integration (all chunks,
    blocked until done), and the rest of simulate_runs (device-to-host copies, NaN masking, Dataset)."""
    records = int(round(cfg.duration / cfg.dt)) + 1
    t_draw, runs = timed(lambda: sim_mod.draw_runs(scene, cfg))
    t_nav, nav = timed(scene.navigator)
    f32 = {k: np.asarray(runs[k], dtype=np.float32) for k in ("start", "v0", "goal", "m", "tau", "v_d")}
    n = cfg.sims

    def integrate():
        for lo in range(0, n, sim_mod.CHUNK):
            idx = np.arange(lo, lo + sim_mod.CHUNK).clip(max=n - 1)
            jax.block_until_ready(sim_mod._integrate(
                nav, *(f32[k][idx] for k in ("start", "v0", "goal", "m", "tau", "v_d")),
                wall=cfg.wall, records=records, inner_steps=cfg.inner_steps,
                h=cfg.dt / cfg.inner_steps, goal_radius=cfg.goal_radius,
            ))

    t_int, _ = timed(integrate)
    t_all, _ = timed(lambda: sim_mod.simulate_runs(scene, runs, cfg))
    return {"draw_runs": t_draw, "navigator": t_nav, "integrate": t_int, "assemble": max(t_all - t_nav - t_int, 0.0)}


# ---------------------------------------------------------------- PySocialForce


def import_psf():
    """Import pysocialforce without its side effects: it opens ./file.log and sets the root logger
    to DEBUG (which makes numba print its whole compiler log). Returns (module, forces) or None."""
    root = logging.getLogger()
    level, handlers = root.level, list(root.handlers)
    cwd = os.getcwd()
    tmp = tempfile.mkdtemp(prefix="psf-")
    logging.disable(logging.CRITICAL)  # matplotlib logs at import while the root logger is at DEBUG
    try:
        os.chdir(tmp)
        import pysocialforce
        from pysocialforce import forces
    except ImportError:
        return None
    finally:
        os.chdir(cwd)
        logging.disable(logging.NOTSET)
        for h in list(root.handlers):
            if h not in handlers:
                root.removeHandler(h)
                h.close()
        root.setLevel(level)
        for f in Path(tmp).iterdir():
            f.unlink()
        os.rmdir(tmp)
    return pysocialforce, forces


def psf_simulator(psf, forces, runs, idx, scene, h):
    state = np.concatenate([runs["start"][idx], runs["v0"][idx], runs["goal"][idx]], axis=1).astype(float)
    obstacles = [(a[0], b[0], a[1], b[1]) for a, b in np.asarray(scene.walls, dtype=float)] or None
    sim = psf.Simulator(state, obstacles=obstacles)
    sim.config.config["desired_force"]["relaxation_time"] = PSF_TAU
    sim.peds.step_width = h  # PedState reads step_width from the top level of the config, default 0.4 s
    v_d = np.asarray(runs["v_d"][idx], dtype=float)
    sim.peds.initial_speeds = v_d / sim.peds.max_speed_multiplier  # desired speed = max speed = v_d
    sim.peds.max_speeds = v_d.copy()
    fl = [forces.DesiredForce(), forces.ObstacleForce()]
    for f in fl:
        f.init(sim, sim.config)
    sim.forces = fl
    return sim


def psf_run(psf, forces, runs, idx, scene, cfg):
    """Simulate runs idx as one PySocialForce scene; returns recorded positions (T, n, 2)."""
    sim = psf_simulator(psf, forces, runs, idx, scene, cfg.dt / cfg.inner_steps)
    steps = int(round(cfg.duration / cfg.dt)) * cfg.inner_steps
    with np.errstate(divide="ignore", invalid="ignore"):  # its speed cap divides by zero speeds
        sim.step(steps)
    states = sim.get_states()[0]  # (steps + 1, n, 7), every inner step
    return states[:: cfg.inner_steps, :, 0:2]


def bench_psf(psf, forces, repeats, seed, subset) -> dict:
    out = {}
    for name, n_all in PAPER.items():
        scene = make_scene(name)
        cfg = sim_mod.SimConfig(sims=n_all, seed=seed)
        runs = sim_mod.draw_runs(scene, cfg)
        records = int(round(cfg.duration / cfg.dt)) + 1
        goal = np.asarray(runs["goal"], dtype=float)
        for variant in ("batched", "per run"):
            n = min(subset[(name, variant)], n_all)
            idx = np.unique(np.linspace(0, n_all - 1, n).round().astype(int))
            n = len(idx)

            if variant == "batched":
                def work():
                    return psf_run(psf, forces, runs, idx, scene, cfg)
            else:
                def work():
                    return np.concatenate([psf_run(psf, forces, runs, idx[i:i + 1], scene, cfg) for i in range(n)], axis=1)

            warm_idx = idx[:2] if variant == "batched" else idx[:1]
            warm, _ = timed(lambda: psf_run(psf, forces, runs, warm_idx, scene, cfg))
            times, samples = [], None
            for _ in range(repeats):
                t, pos = timed(work)
                times.append(t)
                s = int(valid_samples(pos, goal[idx], cfg.goal_radius).sum())
                assert samples in (None, s), "PySocialForce is not deterministic"
                samples = s
                reached = int((np.linalg.norm(pos - goal[idx][None], axis=-1) < cfg.goal_radius).any(axis=0).sum())
            med = median(times)
            out[(name, variant)] = {
                "scene": name, "variant": variant, "runs_measured": n, "runs_dataset": n_all,
                "warmup_s": warm, "times_s": times, "median_s": med,
                "extrapolated": n < n_all, "dataset_s": med * n_all / n,
                "samples": samples, "reached": reached,
                "steps_per_s": samples / med,
                "computed_steps": n * (records - 1), "computed_inner_steps": n * (records - 1) * cfg.inner_steps,
                "computed_steps_per_s": n * (records - 1) / med,
            }
    return out


# ---------------------------------------------------------------- report


def fmt_rate(x):
    return f"{x / 1e6:.2f} M" if x >= 1e6 else f"{x / 1e3:.1f} k"


def table(sf, ps) -> str:
    lines = [
        "| workload | simulator | runs timed | wall time, whole dataset (s) | ped-steps | ped-steps/s | computed ped-steps/s | sfmnn speed-up (ped-steps/s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, n_all in PAPER.items():
        r = sf[name]
        lines.append(
            f"| {name} ({n_all} runs) | sfmnn | {n_all} | {r['median_s']:.3f} | {r['samples']} | "
            f"{fmt_rate(r['steps_per_s'])} | {fmt_rate(r['computed_steps_per_s'])} | - |"
        )
        for variant in ("batched", "per run"):
            p = ps.get((name, variant)) if ps else None
            if p is None:
                continue
            wall = f"~{p['dataset_s']:.1f}" if p["extrapolated"] else f"{p['dataset_s']:.2f}"
            lines.append(
                f"| {name} ({n_all} runs) | PySocialForce, {variant} | {p['runs_measured']} | {wall} | "
                f"{p['samples']} | {fmt_rate(p['steps_per_s'])} | {fmt_rate(p['computed_steps_per_s'])} | "
                f"{r['steps_per_s'] / p['steps_per_s']:.0f}x |"
            )
    lines.append(
        f"| both datasets | sfmnn | {sum(PAPER.values())} | {sf['total']['median_s']:.3f} | "
        f"{sum(sf[n]['samples'] for n in PAPER)} | | | |"
    )
    return "\n".join(lines)


def details(sf, ps) -> str:
    lines = ["", "| part | " + " | ".join(PAPER) + " |", "|---|" + "---|" * len(PAPER)]
    lines.append("| sfmnn warm-up: first navigator build (eager jax ops, compiled on first use), s | "
                 + " | ".join(f"{sf[n]['navigator_first_s']:.2f}" for n in PAPER) + " |")
    lines.append("| sfmnn warm-up: first simulate() - median (integrator trace + compile), s | "
                 + " | ".join(f"{sf[n]['compile_s']:.2f}" for n in PAPER) + " |")
    for part in ("draw_runs", "navigator", "integrate", "assemble"):
        lines.append(f"| sfmnn {part} (median after warm-up), s | " + " | ".join(f"{sf[n]['breakdown_s'][part]:.3f}" for n in PAPER) + " |")
    lines.append("| sfmnn runs reaching the goal | " + " | ".join(f"{sf[n]['reached']}/{sf[n]['runs']}" for n in PAPER) + " |")
    if ps:
        for variant in ("batched", "per run"):
            lines.append(f"| PySocialForce {variant}: warm-up ({'2 runs' if variant == 'batched' else '1 run'}; numba JIT on the first), s | "
                         + " | ".join(f"{ps[(n, variant)]['warmup_s']:.2f}" for n in PAPER) + " |")
            lines.append(f"| PySocialForce {variant}: runs reaching the goal | "
                         + " | ".join(f"{ps[(n, variant)]['reached']}/{ps[(n, variant)]['runs_measured']}" for n in PAPER) + " |")
    return "\n".join(lines)


def verdict(sf, ps) -> str:
    total = sf["total"]["median_s"]
    lines = ["", f"- both datasets: {total:.3f} s median (target <= {TARGET_TOTAL_S} s): "
             + ("met" if total <= TARGET_TOTAL_S else f"MISSED by {total - TARGET_TOTAL_S:.3f} s")]
    if ps:
        for variant in ("batched", "per run"):
            ratio = sf["open"]["steps_per_s"] / ps[("open", variant)]["steps_per_s"]
            lines.append(f"- open, ped-steps/s vs PySocialForce {variant}: {ratio:.0f}x (target >= {TARGET_RATIO:.0f}x): "
                         + ("met" if ratio >= TARGET_RATIO else f"MISSED by {TARGET_RATIO / ratio:.2f}x"))
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="timed runs after the warm-up; medians are reported")
    ap.add_argument("--json", type=Path, help="also write every measurement to this JSON file")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-psf", action="store_true", help="skip PySocialForce")
    ap.add_argument("--psf-open-batched", type=int, default=800, help="runs timed, PySocialForce batched, open")
    ap.add_argument("--psf-cross-batched", type=int, default=60, help="runs timed, PySocialForce batched, cross")
    ap.add_argument("--psf-per-run", type=int, default=12, help="runs timed, PySocialForce one scene per run")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")

    info = machine()
    print(f"machine: {info['nproc']} CPUs ({info['affinity']} usable), {info['cpu']}; python {info['python']}, "
          f"jax {info['jax']} on {', '.join(info['jax_devices'])}, numpy {info['numpy']}", file=sys.stderr)
    info["loadavg_start"] = os.getloadavg()
    sf = bench_sfmnn(args.repeats, args.seed)
    ps = None
    if not args.no_psf:
        mod = import_psf()
        if mod is None:
            print("pysocialforce is not installed (.venv/bin/pip install pysocialforce); skipping it", file=sys.stderr)
        else:
            info["pysocialforce"] = mod[0].__version__
            import numba
            info["numba"] = numba.__version__
            subset = {("open", "batched"): args.psf_open_batched, ("cross", "batched"): args.psf_cross_batched,
                      ("open", "per run"): args.psf_per_run, ("cross", "per run"): args.psf_per_run}
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ps = bench_psf(*mod, args.repeats, args.seed, subset)
    info["loadavg_end"] = os.getloadavg()
    text = table(sf, ps) + "\n" + details(sf, ps) + "\n" + verdict(sf, ps)
    print(f"load average (1 min) at start {info['loadavg_start'][0]:.2f}, at end {info['loadavg_end'][0]:.2f}", file=sys.stderr)
    print(f"medians of {args.repeats} runs after a warm-up; ped-steps = recorded 0.1 s samples up to the goal "
          f"(same rule for both); '~' = extrapolated from the runs timed\n")
    print(text)
    if args.json:
        record = {
            "date": time.strftime("%Y-%m-%d %H:%M:%S %z"), "command": " ".join([os.path.relpath(sys.executable), *sys.argv]),
            "machine": info, "repeats": args.repeats, "seed": args.seed, "sfmnn": sf,
            "pysocialforce": [v for v in ps.values()] if ps else None, "table": text,
        }
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(record, indent=2) + "\n")


if __name__ == "__main__":
    main()
