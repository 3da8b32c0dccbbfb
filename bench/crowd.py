"""Benchmark: crowd simulation with interaction, sfmnn against socialforce (and PySocialForce if
installed) on the same initial states and steps (issue 15).

Workload: an open plaza at 0.5 walkers/m^2 (side sqrt(N / 0.5) m), N walkers on sfmnn's start lattice
with random goals across it (sfmnn.data.crowd.draw_crowd, seed 0), already walking at their desired
speed toward them; 200 steps of 0.1 s; each library's default pedestrian potential: sfmnn the
anisotropic repulsion (Helbing-Molnar, socialforce's parameters) within its 2 m cut-off (body contact
off, one Euler step per 0.1 s, nobody leaves at the goal); "sfmnn + contact" the same with body
contact on at its 0.01 s inner steps (issue 30); JuPedSim 1.4.2 its SocialForceModel (the same
contact law) at its default 0.01 s (run_jupedsim); socialforce 0.2.3 its `PedPedPotential`
over all pairs (`Simulator(delta_t=0.1, oversampling=1)`); PySocialForce 1.1.2 its default `SocialForce`
(Moussaid et al. 2009) over all pairs, groups off, `step_width` 0.1 s (its default is 1 s). Each case runs in its own process, which
reports the wall time of the 20 s simulated (median of --repeats after a warm-up run: compilation, torch's
first call) and its peak resident memory; with --processes K, K such processes, and the median of
their medians is reported.

    .venv/bin/pip install torch==2.13.0 && .venv/bin/pip install socialforce==0.2.3   # benchmark only
    .venv/bin/pip install pysocialforce==1.1.2   # optional, benchmark only (pulls numba), as for bench/simulate.py
    .venv/bin/pip install jupedsim==1.4.2   # optional, benchmark only (pulls PySide6 and VTK)
    .venv/bin/python bench/crowd.py [--sizes 100,400,1000,10000] [--repeats 3] [--processes 1] [--json PATH]
        [--libraries sfmnn,"sfmnn + contact","JuPedSim 1.4.2"]
"""

import argparse
import functools
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

STEPS, DT, DENSITY = 200, 0.1, 0.5


def walkers(n: int) -> dict:
    from sfmnn.data.crowd import CrowdConfig, draw_crowd
    from sfmnn.world.crowds import plaza

    return draw_crowd(plaza(float(np.sqrt(n / DENSITY))), CrowdConfig(peds=n, seed=0))


def run_sfmnn(n: int, repeats: int, contact: bool = False) -> list[float]:
    """sfmnn's crowd over STEPS * DT s. contact: body contact on (Helbing, Farkas and Vicsek 2000, the
    law JuPedSim's SocialForceModel has), which needs its 0.01 s inner steps: ten force evaluations per
    0.1 s record; off: one force evaluation per 0.1 s step."""
    from sfmnn.data.crowd import CrowdConfig, simulate_walkers
    from sfmnn.world.crowds import plaza

    w = walkers(n)
    layout = plaza(float(np.sqrt(n / DENSITY)))
    contact_cfg = {"inner_steps": 10} if contact else {"inner_steps": 1, "body": None}
    cfg = CrowdConfig(peds=n, seconds=STEPS * DT, dt=DT, goal_radius=1e-6, **contact_cfg)
    simulate_walkers(layout, w, cfg)  # warm-up: compilation
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        simulate_walkers(layout, w, cfg)
        times.append(time.perf_counter() - start)
    return times


def run_jupedsim(n: int, repeats: int) -> list[float]:
    """JuPedSim's SocialForceModel (Helbing, Farkas and Vicsek 2000: body force 1.2e5, friction 2.4e5,
    A 2000 N, B 0.08 m, its defaults) at its default 0.01 s step, STEPS * DT s simulated (2000 steps), on
    sfmnn's walkers (their radii, desired speeds, tau, mass), each steered straight at its goal (a direct
    steering stage: nobody leaves); the plaza's square with 1 m of margin as its walkable area."""
    import jupedsim as jps
    import shapely

    w = walkers(n)
    side = float(np.sqrt(n / DENSITY))
    times = []
    for k in range(repeats + 1):  # the first: warm-up
        sim = jps.Simulation(model=jps.SocialForceModel(), geometry=shapely.box(-1.0, -1.0, side + 1.0, side + 1.0), dt=0.01)
        stage = sim.add_direct_steering_stage()
        journey = sim.add_journey(jps.JourneyDescription([stage]))
        for i in range(n):
            e = w["goal"][i] - w["start"][i]
            e = e / max(np.linalg.norm(e), 1e-9)
            agent = sim.add_agent(jps.SocialForceModelAgentParameters(
                position=tuple(w["start"][i]), orientation=tuple(e), velocity=tuple(e * w["v_d"][i]), journey_id=journey,
                stage_id=stage, desired_speed=float(w["v_d"][i]), reaction_time=float(w["tau"][i]), mass=float(w["mass"][i]),
                radius=float(w["radius"][i])))
            sim.agent(agent).target = tuple(w["goal"][i])
        start = time.perf_counter()
        for _ in range(int(round(STEPS * DT / 0.01)) if k else 10):
            sim.iterate()
        if k:
            times.append(time.perf_counter() - start)
    return times


def run_socialforce(n: int, repeats: int) -> list[float]:
    import socialforce
    import torch

    state = _start_state(n).astype(np.float32)
    sim = socialforce.Simulator(delta_t=DT, oversampling=1)
    times = []
    with torch.no_grad():
        sim.run(torch.tensor(state), 2)  # warm-up
        for _ in range(repeats):
            start = time.perf_counter()
            sim.run(torch.tensor(state), STEPS)
            times.append(time.perf_counter() - start)
    return times


def _start_state(n: int) -> np.ndarray:
    """(N, 6) x, y, v_x, v_y, goal_x, goal_y: sfmnn's walkers, walking straight to their goals at v_d."""
    w = walkers(n)
    e = w["goal"] - w["start"]
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    return np.concatenate([w["start"], e * w["v_d"][:, None], w["goal"]], axis=1)


PYSOCIALFORCE_SCENE = """[scene]
enable_group = false
agent_radius = 0.35
step_width = 0.1
max_speed_multiplier = 1.3
tau = 0.5
resolution = 10
"""  # its defaults but groups off and 0.1 s steps (a [scene] table replaces the default one whole)


def run_pysocialforce(n: int, repeats: int) -> list[float]:
    from simulate import import_psf  # bench/simulate.py: imports it without its log file and DEBUG logging

    loaded = import_psf()
    if loaded is None:
        raise ImportError("pysocialforce", name="pysocialforce")
    pysocialforce = loaded[0]
    state = _start_state(n)
    with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as f:
        f.write(PYSOCIALFORCE_SCENE)
    try:
        pysocialforce.Simulator(state.copy(), config_file=f.name).step(2)  # warm-up: numba's compilation
        times = []
        for _ in range(repeats):
            sim = pysocialforce.Simulator(state.copy(), config_file=f.name)
            start = time.perf_counter()
            sim.step(STEPS)
            times.append(time.perf_counter() - start)
    finally:
        os.unlink(f.name)
    return times


RUNNERS = {"sfmnn": run_sfmnn, "sfmnn + contact": functools.partial(run_sfmnn, contact=True), "JuPedSim 1.4.2": run_jupedsim,
           "socialforce 0.2.3": run_socialforce, "PySocialForce 1.1.2": run_pysocialforce}
STEP_S = {"sfmnn + contact": 0.01, "JuPedSim 1.4.2": 0.01}  # s per force evaluation (the others: DT)
PEER_LIMITS = {"socialforce 0.2.3": 1000, "PySocialForce 1.1.2": 400}  # all pairs: N x N arrays (PySocialForce 14 s at 400)


def one(library: str, n: int, repeats: int) -> None:
    """Run one case and print a JSON line (the child process)."""
    try:
        times = RUNNERS[library](n, repeats)
    except ImportError as exc:
        print(json.dumps({"library": library, "walkers": n, "skipped": f"not installed ({exc.name})"}))
        return
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"library": library, "walkers": n, "seconds": statistics.median(times), "all": times, "peak_mb": peak_mb}))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="100,400,1000,10000")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--processes", type=int, default=1,
                    help="run each case in this many processes and report the median one (a shared host makes whole processes faster or slower)")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--libraries", help="comma-separated names of RUNNERS to run (default: all)")
    ap.add_argument("--steps", type=int, default=200, help="0.1 s steps simulated (default 200: 20 s)")
    ap.add_argument("--one", nargs=2, metavar=("LIBRARY", "N"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    globals()["STEPS"] = args.steps  # the runners read it
    if args.one:
        return one(args.one[0], int(args.one[1]), args.repeats)
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor())
    rows = []
    for n in (int(s) for s in args.sizes.split(",")):
        for library in (args.libraries.split(",") if args.libraries else RUNNERS):
            if n > PEER_LIMITS.get(library, n):
                continue
            runs = []
            for _ in range(args.processes):
                done = subprocess.run([sys.executable, __file__, "--one", library, str(n), "--repeats", str(args.repeats), "--steps", str(STEPS)],
                                      capture_output=True, text=True)
                if done.returncode != 0:  # one library failing does not lose the others' rows
                    last = (done.stderr.strip().splitlines() or ["no message"])[-1]
                    runs = [{"library": library, "walkers": n, "skipped": f"failed: {last}"}]
                    break
                runs.append(json.loads(done.stdout.strip().splitlines()[-1]))
                print(json.dumps(runs[-1]), flush=True)
                if "skipped" in runs[-1]:
                    break
            row = runs[0]
            if "seconds" in row and len(runs) > 1:  # the median process, each one's median kept
                row = dict(row, seconds=statistics.median(r["seconds"] for r in runs), per_process=[r["seconds"] for r in runs],
                           peak_mb=max(r["peak_mb"] for r in runs))
            rows.append(row)
    print(f"\nmachine: {os.cpu_count()} CPUs, {cpu}; {STEPS} steps of {DT} s, {DENSITY} walkers/m^2\n")
    print(f"| walkers | library | seconds ({STEPS * DT:g} s simulated) | ms per step (its step) | ped-steps per second | vs socialforce | peak memory (MB) |")
    print("|---|---|---|---|---|---|---|")
    peer = {r["walkers"]: r["seconds"] for r in rows if r["library"].startswith("socialforce") and "seconds" in r}
    for r in rows:
        if "seconds" not in r:
            print(f"| {r['walkers']} | {r['library']} | {r['skipped']} | | | | |")
            continue
        ratio = f"{peer[r['walkers']] / r['seconds']:.1f}x" if r["walkers"] in peer and r["library"] == "sfmnn" else ""
        spread = f" ({min(r['per_process']):.3f}-{max(r['per_process']):.3f})" if "per_process" in r else ""
        steps = STEPS * DT / STEP_S.get(r["library"], DT)
        print(f"| {r['walkers']} | {r['library']} | {r['seconds']:.3f}{spread} | {r['seconds'] / steps * 1e3:.2f} ({STEP_S.get(r['library'], DT)} s) | "
              f"{r['walkers'] * steps / r['seconds']:,.0f} | {ratio} | {r['peak_mb']:.0f} |")
    if args.json:
        args.json.write_text(json.dumps({"cpu": cpu, "nproc": os.cpu_count(), "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
