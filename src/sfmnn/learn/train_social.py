"""Training the social branch (sfmnn.learn.social).

From a simulated crowd (`fit_crowd`): every recorded step of every walker present before and after
it is replayed through the simulator's own step (sfmnn.data.crowd.record_step: attraction, walls,
body contact as simulated) with the branch's repulsion, and the squared error of the velocity one
record later is minimised (Adam, full batch). With the simulator's law inside the search space, the
minimum is that law: the test of this file recovers socialforce's numbers from a crowd.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax

from sfmnn.data.crowd import Crowd, CrowdConfig, crowd_config, record_step, room_for
from sfmnn.errors import InputError
from sfmnn.learn.social import init_params, terms
from sfmnn.world.navigation import plan_goal
from sfmnn.world.neighbours import cell_runs
from sfmnn.world.social import AnisotropicRepulsion

START = AnisotropicRepulsion(V0=1.0, sigma=0.5, dt_s=0.2, c=0.8)  # where a fit on a crowd starts: away from socialforce's law


def fit_crowd(crowd: Crowd, cfg: CrowdConfig | None = None, *, init: AnisotropicRepulsion = START,
              steps: int = 300, learning_rate: float = 0.05) -> tuple[dict, list[float]]:
    """The branch's parameters fitted to crowd (simulated with cfg; None: its own record, as a crowd
    file keeps it), and the loss (m^2/s^2) per Adam step."""
    cfg = crowd_config(crowd) if cfg is None else cfg
    p, v = crowd.positions, crowd.velocities  # (T, N, 2) at the start of each record, NaN once gone
    if p.shape[0] < 2:
        raise InputError("fitting a social branch needs a crowd of at least 2 recorded steps")
    here = np.isfinite(p[:-1, :, 0]) & np.isfinite(p[1:, :, 0])  # (T - 1, N) seen before and after the step
    nav = crowd.layout.navigator()
    goal = jnp.asarray(crowd.goal)
    plan = plan_goal(nav, goal)
    walkers = [jnp.asarray(getattr(crowd, k)) for k in ("v_d", "tau", "mass", "radius")]
    room = int(crowd.config.get("run_length_used", cfg.run_length))  # the room the simulation ended with (older files: less)
    start = jnp.asarray(np.nan_to_num(p[:-1])), jnp.asarray(np.nan_to_num(v[:-1]))
    target, weight = jnp.asarray(np.nan_to_num(v[1:])), jnp.asarray(here, jnp.float32)
    # the neighbours as the simulator had them: everyone present at the start of the record
    neighbours, longest = jax.vmap(lambda q: cell_runs(q, cfg.cutoff, room))(jnp.asarray(p[:-1]))
    grown = room_for(int(jnp.max(longest)), room, p.shape[1], cfg.cutoff)
    if grown != room:
        room = grown
        neighbours = jax.vmap(lambda q: cell_runs(q, cfg.cutoff, room)[0])(jnp.asarray(p[:-1]))

    def loss(params):
        law = terms(params)

        def one(p0, v0, nb):
            return record_step(nav, plan, p0, v0, nb, *walkers, cfg, law)[1]

        v1 = jax.vmap(one)(*start, neighbours)
        err = jnp.sum((v1 - target) ** 2, axis=-1)
        return jnp.sum(jnp.where(weight > 0, err, 0.0)) / jnp.sum(weight)

    opt = optax.adam(learning_rate)
    params = {k: jnp.asarray(x) for k, x in init_params(init).items()}
    state = opt.init(params)

    @jax.jit
    def update(params, state):
        value, grad = jax.value_and_grad(loss)(params)
        change, state = opt.update(grad, state, params)
        return optax.apply_updates(params, change), state, value

    history = []
    for _ in range(steps):
        params, state, value = update(params, state)
        history.append(float(value))
    return {k: np.float32(x) for k, x in params.items()}, history


__all__ = ["START", "fit_crowd"]
