"""Benchmark: one GPB1 cycle (sfmnn.learn.gpb1 update + merge), its batched 4x4 products as broadcast
sums (the shipped form) against the same cycle with them as batched dots (`@`).

    .venv/bin/python bench/gpb1.py [--windows 8837] [--modes 3] [--rounds 7]

Both forms are compiled once, then timed in interleaved rounds (median of --rounds, each the mean of
20 calls), so that a change of load hits both; the answers are checked equal first.
"""

import argparse
import os
import platform
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

from sfmnn.learn import gpb1


def cycle(x, P, log_mu, a, z, Q, R):
    """One cycle as the mode models run it: F and G constants of the 0.4 s step, the noise traced."""
    F, G, _ = (jnp.asarray(m, jnp.float32) for m in gpb1.motion_matrices(0.4))
    x_modes, P_upd, log_post, _ = gpb1.update(x, P, log_mu, a, z, F, G, Q, R)
    return gpb1.merge(jnp.exp(log_post), x_modes, P_upd)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--windows", type=int, default=8837, help="pedestrians (the Zara1 fold's validation windows by default)")
    ap.add_argument("--modes", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=7)
    args = ap.parse_args()
    n, m = args.windows, args.modes
    rng = np.random.default_rng(0)
    Q1 = jnp.asarray(gpb1.motion_matrices(0.4)[2], jnp.float32)
    A = rng.normal(size=(n, 4, 4))
    inputs = (jnp.asarray(rng.normal(size=(n, 4)), jnp.float32), jnp.asarray(A @ A.transpose(0, 2, 1) + np.eye(4), jnp.float32),
              jnp.full((n, m), -np.log(m), jnp.float32), jnp.asarray(rng.normal(size=(n, m, 2)), jnp.float32),
              jnp.asarray(rng.normal(size=(n, 2)), jnp.float32), 0.25 * Q1, 0.01 * jnp.eye(2, dtype=jnp.float32))
    broadcast = jax.jit(cycle).lower(*inputs).compile()
    shipped = gpb1._matmul
    gpb1._matmul = lambda a, b: a @ b  # the same cycle with batched dots, traced while swapped in
    dots = jax.jit(lambda *args: cycle(*args)).lower(*inputs).compile()  # its own function: jax caches traces per function
    gpb1._matmul = shipped
    for got, want in zip(jax.block_until_ready(broadcast(*inputs)), jax.block_until_ready(dots(*inputs))):
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=2e-4, atol=2e-4)
    times = {"broadcast sums (shipped)": [], "batched dots": []}
    for _ in range(args.rounds):
        for name, fn in (("broadcast sums (shipped)", broadcast), ("batched dots", dots)):
            start = time.perf_counter()
            for _ in range(20):
                jax.block_until_ready(fn(*inputs))
            times[name].append((time.perf_counter() - start) / 20 * 1e3)
    cpu = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name")), platform.processor())
    print(f"machine: {os.cpu_count()} CPUs, {cpu or 'unnamed CPU'}; {n} pedestrians x {m} modes, medians of {args.rounds} rounds\n")
    print("| form | ms per cycle |\n|---|---|")
    med = {k: statistics.median(v) for k, v in times.items()}
    for name, ms in med.items():
        print(f"| {name} | {ms:.2f} |")
    print(f"\nbatched dots / broadcast sums: {med['batched dots'] / med['broadcast sums (shipped)']:.1f}x")


if __name__ == "__main__":
    main()
