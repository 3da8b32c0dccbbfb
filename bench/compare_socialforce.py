"""Benchmark: sfmnn's crowd physics beside socialforce 0.2.3 on the same initial state (issue 15).

1. The force: for random states (walkers within 3 m of each other), socialforce's pedestrian force
   (`PedPedPotential` gradient times its `FieldOfView`) against sfmnn.world.social's anisotropic
   repulsion with the same directions (socialforce's desired directions): the largest difference.
2. The trajectories: walkers drawn as `sfmnn simulate crowd` draws them (an open plaza at 0.5
   walkers/m^2, random goals, already walking at v_d), simulated by both at 0.01 s steps for 10 s
   with their pedestrian force on, and with it off (the attraction alone, which isolates the
   integrators). Known differences: socialforce integrates with leapfrog and caps speeds at 1.3 v_d;
   sfmnn uses semi-implicit Euler, no cap, and the direction of motion for the ellipses and the field
   of view (socialforce the desired direction). Reported: mean and largest distance between the two
   libraries' walkers at 1, 2, 5 and 10 s.

    .venv/bin/pip install torch==2.13.0 && .venv/bin/pip install socialforce==0.2.3   # benchmark only
    .venv/bin/python bench/compare_socialforce.py [--peds 40] [--seed 0]
"""

import argparse
import sys

import jax.numpy as jnp
import numpy as np

from sfmnn.data.crowd import CrowdConfig, draw_crowd, simulate_walkers
from sfmnn.world.crowds import plaza
from sfmnn.world.social import AnisotropicRepulsion, all_neighbours, social_acceleration_m_s2

DT, INNER, SECONDS, DENSITY = 0.1, 10, 10.0, 0.5


def socialforce_state(w: dict):
    """socialforce's 10-column state: x, y, v, a (0), goal, tau, preferred speed."""
    e = w["goal"] - w["start"]
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    n = len(e)
    return np.concatenate([w["start"], e * w["v_d"][:, None], np.zeros((n, 2)), w["goal"], w["tau"][:, None], w["v_d"][:, None]],
                          axis=1).astype(np.float32)


def force_difference(rng, n: int = 30) -> float:
    import socialforce
    import torch

    sim = socialforce.Simulator(delta_t=DT)
    worst = 0.0
    for _ in range(5):
        p = rng.uniform(0, 3.0, (n, 2))
        v = rng.normal(0, 1.0, (n, 2))
        goal = rng.uniform(-10, 10, (n, 2))
        state = np.concatenate([p, v, np.zeros((n, 2)), goal, np.full((n, 1), 0.5), np.ones((n, 1))], 1).astype(np.float32)
        st = torch.tensor(state)
        with torch.no_grad():
            e = socialforce.stateutils.desired_directions(st)
            theirs = (sim.w(e, -socialforce.potentials.PedPedPotential.r_ab(st)).unsqueeze(-1) * sim.f_ab(st)).sum(1).numpy()
        e = e.numpy()
        # sfmnn's law with socialforce's directions: the other's ellipse along its desired direction,
        # the field of view around one's own
        ours = np.asarray(social_acceleration_m_s2(jnp.asarray(p, jnp.float32), jnp.asarray(v, jnp.float32), jnp.asarray(e),
                                                   jnp.asarray(all_neighbours(n)), jnp.ones(n), jnp.ones(n),
                                                   AnisotropicRepulsion(), None))
        worst = max(worst, float(np.abs(ours - theirs).max()))
    return worst


def trajectories(n: int, seed: int, repulsion: bool) -> np.ndarray:
    """Distances (T, N) m between the two libraries' walkers every 0.1 s."""
    import socialforce
    import torch

    side = float(np.sqrt(n / DENSITY))
    layout = plaza(side)
    w = draw_crowd(layout, CrowdConfig(peds=n, seed=seed))
    cfg = CrowdConfig(peds=n, seconds=SECONDS, dt=DT, inner_steps=INNER, body=None, goal_radius=1e-6,
                      anisotropic=AnisotropicRepulsion() if repulsion else None)
    ours = simulate_walkers(layout, w, cfg).positions  # (T, N, 2)
    sim = socialforce.Simulator(delta_t=DT, oversampling=INNER, ped_ped=None if repulsion else socialforce.potentials.PedPedPotential(v0=0.0))
    with torch.no_grad():
        theirs = sim.run(torch.tensor(socialforce_state(w)), ours.shape[0] - 1)[:, :, 0:2].numpy()
    return np.linalg.norm(ours - theirs, axis=-1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--peds", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    print(f"Largest difference of the pedestrian force (m/s^2), 5 random states of 30 walkers: "
          f"{force_difference(np.random.default_rng(args.seed)):.2e}\n")
    print("| forces between pedestrians | " + " | ".join(f"at {t:g} s: mean / max (m)" for t in (1, 2, 5, 10)) + " |")
    print("|---|---|---|---|---|")
    for repulsion in (False, True):
        d = trajectories(args.peds, args.seed, repulsion)
        cells = [f"{d[int(round(t / DT))].mean():.4f} / {d[int(round(t / DT))].max():.4f}" for t in (1, 2, 5, 10)]
        print(f"| {'on' if repulsion else 'off (attraction only)'} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
