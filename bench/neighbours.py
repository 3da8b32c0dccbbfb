"""Benchmark: one interaction step of a crowd (who is near whom, then the forces between pedestrians),
sfmnn's cell runs against all pairs and against jax-md's neighbour list, in one process (issue 15).

Workload: N walkers uniform in an open square at 0.5 walkers/m^2 (side sqrt(N / 0.5)), random
velocities (0.5-1.5 m/s), cut-off 2 m; per call the cell runs (or the lists) are rebuilt and
sfmnn.world.social.social_acceleration_m_s2 (anisotropic repulsion + body contact) summed over it,
compiled as one function. Median wall time per call after a warm-up, the implementations interleaved.

    .venv/bin/python bench/neighbours.py [--sizes 100,400,1000,10000] [--rounds 5] [--json PATH]

jax-md is measured if it imports (it is not a dependency of sfmnn: `pip install jax-md` pulls flax
and pymatgen; for this benchmark, `pip install --target DIR jax-md jraph e3nn-jax ml-collections attrs
--no-deps` and PYTHONPATH=DIR is enough for `jax_md.partition`).
"""

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from sfmnn.world.neighbours import cell_runs
from sfmnn.world.social import AnisotropicRepulsion, BodyContact, all_neighbours, social_acceleration_m_s2

CUTOFF, DENSITY, RUN_LENGTH = 2.0, 0.5, 32  # m, walkers/m^2, per run of cells 2 m x 4.5 m (mean 4.5 here)
LAWS = (AnisotropicRepulsion(), BodyContact())


def crowd(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    side = float(np.sqrt(n / DENSITY))
    p = rng.uniform(0, side, (n, 2))
    heading, speed = rng.uniform(0, 2 * np.pi, n), rng.uniform(0.5, 1.5, n)
    e = np.stack([np.cos(heading), np.sin(heading)], -1)
    f32 = lambda a: jnp.asarray(a, jnp.float32)  # noqa: E731
    return f32(p), f32(e * speed[:, None]), f32(e), f32(rng.uniform(50, 90, n)), jnp.full(n, 0.3, jnp.float32), side


def implementations(n: int, side: float) -> dict:
    def accel(p, v, e, m, r, nbrs):
        return social_acceleration_m_s2(p, v, e, nbrs, m, r, *LAWS)

    impls = {"sfmnn cell runs": jax.jit(lambda p, v, e, m, r: accel(p, v, e, m, r, cell_runs(p, CUTOFF, RUN_LENGTH)[0]))}
    if n <= 1000:  # all pairs: (N, N - 1) arrays, the same cut-off applied
        everyone = jnp.asarray(all_neighbours(n))

        def within(p):
            d2 = jnp.sum((p[:, None] - p[everyone]) ** 2, axis=-1)
            return jnp.where(d2 < CUTOFF * CUTOFF, everyone, n)

        impls["all pairs"] = jax.jit(lambda p, v, e, m, r: accel(p, v, e, m, r, within(p)))
    try:
        from jax_md import partition, space
    except ImportError:
        return impls
    displacement, _ = space.free()
    build = partition.neighbor_list(displacement, side + 1.0, CUTOFF, dr_threshold=0.0, capacity_multiplier=1.25,
                                    format=partition.Dense)
    state = {}

    def jax_md_step(p, v, e, m, r):
        if "nbrs" not in state:
            state["nbrs"] = build.allocate(p)
            state["fn"] = jax.jit(lambda p, v, e, m, r, nbrs: accel(p, v, e, m, r, nbrs.update(p).idx))
        return state["fn"](p, v, e, m, r, state["nbrs"])

    impls["jax-md neighbor_list"] = jax_md_step
    return impls


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="100,400,1000,10000")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=0.5, help="time per implementation per round")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor())
    rows = []
    for n in (int(s) for s in args.sizes.split(",")):
        p, v, e, m, r, side = crowd(n)
        impls = implementations(n, side)
        assert int(cell_runs(p, CUTOFF, RUN_LENGTH)[1]) <= RUN_LENGTH, "a run longer than RUN_LENGTH"
        reference = np.asarray(impls["sfmnn cell runs"](p, v, e, m, r))
        for name, f in impls.items():  # warm-up, and the same answer as the cell runs
            np.testing.assert_allclose(np.asarray(f(p, v, e, m, r)), reference, rtol=1e-3, atol=1e-4, err_msg=name)
        times = {name: [] for name in impls}
        for _ in range(args.rounds):
            for name, f in impls.items():
                start, calls = time.perf_counter(), []
                while time.perf_counter() - start < args.seconds:
                    t = time.perf_counter()
                    jax.block_until_ready(f(p, v, e, m, r))
                    calls.append(time.perf_counter() - t)
                times[name].append(statistics.median(calls))
        for name, ts in times.items():
            ms = statistics.median(ts) * 1e3
            rows.append({"walkers": n, "implementation": name, "ms_per_step": ms, "us_per_walker": ms * 1e3 / n})
            print(f"N={n:6d} {name:22s} {ms:9.3f} ms/step  {ms * 1e3 / n:7.3f} us/walker", flush=True)
    print(f"\nmachine: {os.cpu_count()} CPUs, {cpu}; jax {jax.__version__}; cut-off {CUTOFF} m, {DENSITY} walkers/m^2\n")
    print("| walkers | implementation | ms per step | us per walker |\n|---|---|---|---|")
    for row in rows:
        print(f"| {row['walkers']} | {row['implementation']} | {row['ms_per_step']:.3f} | {row['us_per_walker']:.3f} |")
    if args.json:
        args.json.write_text(json.dumps({"cpu": cpu, "nproc": os.cpu_count(), "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
