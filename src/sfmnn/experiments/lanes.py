"""Lane formation in bidirectional flow (issue 15): a periodic corridor and Rex and Loewen's lane
order parameter.

The corridor is `length` m long and periodic along x (a walker leaving at one end comes back at the
other, so the density stays what it was drawn at), between walls at y = 0 and y = `width`. Half the
walkers want to go east, half west: each one's desired direction is fixed (+x or -x). They feel the
attraction, the walls and the forces between pedestrians of sfmnn.world.social (each pair through its
nearest image across the periodic ends), integrated with the simulator's semi-implicit Euler step.
Walkers are drawn as sfmnn.data.crowd draws them (desired speed, tau, mass, radius), on a lattice
jittered within its slack, already walking at their desired velocity.

Lane order parameter (Rex and Loewen 2007; used for pedestrians by Feliciani and Nishinari 2016):
for walker j, n_s and n_o count the walkers of its own and of the opposite direction within band_m of
it across the corridor (anywhere along it); phi_j = ((n_s - n_o) / (n_s + n_o))^2 (a walker with nobody
in its band has none and is left out of the mean); Phi = the mean of phi_j.
Well-mixed flows give about 1 / (n_s + n_o), lanes 1.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from sfmnn.data.crowd import CrowdConfig
from sfmnn.errors import InputError
from sfmnn.world.crowd_step import crowd_step
from sfmnn.world.social import AnisotropicRepulsion, BodyContact, motion_direction


@dataclass(frozen=True)
class PeriodicCorridor:
    """A periodic bidirectional corridor: its size, crowd, laws and integration."""

    length: float = 20.0  # m, the period along x
    width: float = 5.0  # m, between the walls
    peds: int = 100  # walkers, half bound east (the first half after the seeded shuffle), half west
    seconds: float = 60.0
    seed: int = 0
    dt: float = 0.1  # s, recording step
    inner_steps: int = 10  # Euler steps per record (body contact is stiff)
    anisotropic: AnisotropicRepulsion | None = field(default_factory=AnisotropicRepulsion)  # None: off
    body: BodyContact | None = None  # off: Helbing and Molnar's lanes need only their repulsion (contact: smaller inner steps)
    walkers: CrowdConfig = field(default_factory=CrowdConfig)  # the ranges walkers are drawn from; its wall law

    def __post_init__(self):
        if not (self.length > 0 and self.width > 1.0 and self.seconds > 0 and self.dt > 0 and self.inner_steps >= 1):
            raise InputError("periodic corridor: need length > 0, width > 1 m, seconds > 0, dt > 0 and inner_steps >= 1")
        if isinstance(self.peds, bool) or not (isinstance(self.peds, int) and self.peds >= 2):
            raise InputError(f"periodic corridor: peds must be a whole number >= 2, got {self.peds!r}")


def draw_walkers(cfg: PeriodicCorridor) -> dict[str, np.ndarray]:
    """Start positions (N, 2) m on a lattice of rows across the corridor, each point jittered within its
    slack (no two bodies touch, none touches a wall), directions (N,)
    +1 (east) or -1 (west), and v_d, tau, mass, radius (N,) from cfg.walkers' ranges, all from
    cfg.seed. InputError if the corridor cannot hold cfg.peds bodies of the largest radius apart."""
    rng = np.random.default_rng(cfg.seed)
    gap = 2 * cfg.walkers.radius[1] + 0.1  # m between lattice points: the largest bodies do not touch
    margin = cfg.walkers.radius[1] + 0.05  # m from a wall to any centre
    across = cfg.width - 2 * margin  # m the centres may span across the corridor
    rows = int(np.floor(across / gap)) + 1 if across >= 0 else 0
    most = int(np.floor(cfg.length / gap))
    if rows * most < cfg.peds:
        raise InputError(f"periodic corridor: {cfg.length} m x {cfg.width} m holds at most {rows * most} walkers"
                         f" {gap:.2f} m apart, asked for {cfg.peds}")
    cols = min(most, -(-cfg.peds // rows))  # no more columns than needed: room to jitter along the corridor
    spacing_x = cfg.length / cols
    reach_y = (across - gap * (rows - 1)) / (2 * rows)  # each row's jitter across: rows stay gap apart, centres inside
    spacing_y = (across - 2 * reach_y) / max(rows - 1, 1)
    cells = rng.permutation(rows * cols)[: cfg.peds]
    x = (cells // rows + 0.5) * spacing_x + rng.uniform(-0.5, 0.5, cfg.peds) * (spacing_x - gap)
    y = margin + reach_y + (cells % rows) * spacing_y + rng.uniform(-1.0, 1.0, cfg.peds) * reach_y
    direction = np.where(rng.permutation(cfg.peds) < cfg.peds // 2, 1.0, -1.0)
    draw = {name: rng.uniform(*getattr(cfg.walkers, name), cfg.peds) for name in ("v_d", "tau", "mass", "radius")}
    return {"start": np.stack([x % cfg.length, y], -1), "direction": direction} | draw


def corridor_walls(cfg: PeriodicCorridor) -> np.ndarray:
    """The two walls (2, 2, 2) m, long enough past both ends for every wrapped position."""
    lo, hi = -cfg.length, 2 * cfg.length
    return np.array([[[lo, 0.0], [hi, 0.0]], [[lo, cfg.width], [hi, cfg.width]]])


@partial(jax.jit, static_argnames=("cfg", "records"))
def _integrate(cfg: PeriodicCorridor, p, v, e_d, v_d, tau, mass, radius, walls, records: int):
    """Positions (records, N, 2) m at the start of each recording step, from p, v (N, 2)."""
    h = cfg.dt / cfg.inner_steps
    others = ~jnp.eye(p.shape[0], dtype=bool)  # every pair: a periodic corridor holds a few hundred walkers
    wall = cfg.walkers.wall

    def inner(state, _):
        x, u = state
        e = jnp.stack(motion_direction(u[:, 0], u[:, 1]), -1)
        x, u = crowd_step(x, u, e_d, e, others, v_d, tau, mass, radius, walls, wall, cfg.anisotropic, cfg.body, h, period_x_m=cfg.length)
        wrapped = jnp.mod(x[:, 0], cfg.length)
        wrapped = jnp.where(wrapped >= cfg.length, wrapped - cfg.length, wrapped)  # float32: mod(-1e-7, L) is L
        return (x.at[:, 0].set(wrapped), u), None

    def record(state, _):
        after, _ = jax.lax.scan(inner, state, None, length=cfg.inner_steps)
        return after, state[0]

    _, ps = jax.lax.scan(record, (p, v), None, length=records)
    return ps


def simulate_corridor(cfg: PeriodicCorridor, walkers: dict[str, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(positions (T, N, 2) m every cfg.dt s from 0 to cfg.seconds, directions (N,) +1 east / -1 west)
    of the walkers drawn from cfg (or given as draw_walkers returns them: start, direction, v_d, tau,
    mass, radius; cfg.peds is then not used)."""
    w = draw_walkers(cfg) if walkers is None else walkers
    e_d = np.stack([w["direction"], np.zeros(len(w["direction"]))], -1)
    f32 = {k: jnp.asarray(w[k], jnp.float32) for k in ("v_d", "tau", "mass", "radius")}
    records = int(round(cfg.seconds / cfg.dt)) + 1
    ps = _integrate(cfg, jnp.asarray(w["start"], jnp.float32), jnp.asarray(e_d * w["v_d"][:, None], jnp.float32),
                    jnp.asarray(e_d, jnp.float32), f32["v_d"], f32["tau"], f32["mass"], f32["radius"],
                    jnp.asarray(corridor_walls(cfg), jnp.float32), records)
    return np.asarray(ps, np.float64), w["direction"]


def lane_order(y: np.ndarray, direction: np.ndarray, band_m: float = 0.4) -> float:
    """Rex and Loewen's lane order parameter Phi (module docstring) of walkers at lateral positions
    y (N,) m walking in directions (N,) (+1 / -1): each one's neighbours are those within band_m m
    across the corridor. Walkers with nobody in their band have no phi and are left out of the mean
    (0 if nobody has anyone)."""
    y, direction = np.asarray(y, float), np.asarray(direction, float)
    near = np.abs(y[:, None] - y[None, :]) < band_m
    np.fill_diagonal(near, False)
    same = (near & (direction[:, None] == direction[None, :])).sum(axis=1)
    total = near.sum(axis=1)
    seen = total > 0
    return float(np.mean(((2 * same[seen] - total[seen]) / total[seen]) ** 2)) if seen.any() else 0.0


__all__ = ["PeriodicCorridor", "corridor_walls", "draw_walkers", "lane_order", "simulate_corridor"]
