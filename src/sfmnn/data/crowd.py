"""Crowds: many walkers at once in a layout (sfmnn.world.crowds), each with its own goal, navigating
with the scenes' visibility graph, pushed by walls and by each other (sfmnn.world.social) within a
cut-off (sfmnn.world.neighbours' cell runs). Semi-implicit Euler at dt / inner_steps, recorded every dt.

Everything random is drawn up front from numpy Generator(seed): who walks which flow, start and goal
points, v_d, tau, mass and radius. Starts are sites of one square lattice (0.75 m apart, so that no two
bodies overlap) inside the flow's start area, at least half a spacing from its edges, drawn without
replacement. A walker within goal_radius of its goal leaves the scene: NaN from then on, nobody's
neighbour. Pairs interact while closer than the cut-off. Who may be that close (the cell runs) is
found again at every recorded step and kept for its inner steps: walkers move about 0.15 m
meanwhile, and a pair from beyond the runs' cells that comes within the cut-off during them joins at
the next record (its force there about 0.01 m/s^2). The runs' room (walkers per run, a column of
cells around a walker) starts at the config's; when a chunk of CHUNK steps found it too small, it
grows to a quarter more than the longest run seen (jax-md's rule for its lists) and that chunk is
redone, the chunks before keeping theirs. Same seed, same bytes.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from sfmnn import files
from sfmnn.errors import DataFileError, InputError
from sfmnn.world.crowd_step import crowd_step
from sfmnn.world.crowds import CrowdLayout, make_layout
from sfmnn.world.navigation import Navigator, desired_direction, plan_goal
from sfmnn.world.neighbours import TOO_WIDE, cell_runs
from sfmnn.world.physics import WallParams
from sfmnn.world.social import AnisotropicRepulsion, BodyContact

KIND = "crowd"
VERSION = 1
SPACING = 0.75  # m between start sites (> the largest body diameter, 0.7 m)
CHUNK = 50  # recorded steps integrated per compiled call (an overflowing chunk is redone with more room)


@dataclass(frozen=True)
class CrowdConfig:
    """How a crowd is drawn and integrated. Ranges are uniform [low, high]."""

    peds: int = 100
    seconds: float = 20.0
    seed: int = 0
    dt: float = 0.1  # s, recording step
    inner_steps: int = 10  # Euler steps per record (0.01 s: body contact is stiff)
    v_d: tuple[float, float] = (1.0, 1.6)  # m/s desired speed (Weidmann's free speed 1.34 m/s inside)
    tau: tuple[float, float] = (0.4, 0.6)  # s
    mass: tuple[float, float] = (60.0, 90.0)  # kg
    radius: tuple[float, float] = (0.25, 0.35)  # m, body radius (DESIGN 2.10)
    goal_radius: float = 0.5  # m: closer than this to its goal, a walker leaves
    cutoff: float = 2.0  # m: pedestrians farther apart do not interact
    run_length: int = 32  # walkers per run, a column of cells around a walker (grown and rerun on overflow)
    anisotropic: AnisotropicRepulsion | None = field(default_factory=AnisotropicRepulsion)  # None: off
    body: BodyContact | None = field(default_factory=BodyContact)  # None: off
    wall: WallParams = field(default_factory=lambda: WallParams(A=2000.0, B=0.08, k1=1.2e5, k2=2.4e5))  # r: each walker's own

    def __post_init__(self):
        if isinstance(self.peds, bool) or not (isinstance(self.peds, int) and self.peds >= 1):
            raise InputError(f"--peds must be a whole number >= 1, got {self.peds!r}")
        if isinstance(self.seed, bool) or not (isinstance(self.seed, int) and self.seed >= 0):
            raise InputError(f"--seed must be a whole number >= 0, got {self.seed!r}")
        if not (self.seconds > 0 and self.dt > 0 and self.inner_steps >= 1 and self.goal_radius > 0 and self.cutoff > 0
                and self.run_length >= 1):
            raise InputError("seconds, dt, goal_radius and cutoff must be > 0, inner_steps and run_length >= 1")
        for name in ("v_d", "tau", "mass", "radius"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise InputError(f"range {name} must satisfy 0 < low <= high, got {lo}..{hi}")
        if self.radius[1] * 2 >= SPACING:
            raise InputError(f"body radii must stay below {SPACING / 2} m (the start sites' half spacing)")


@dataclass(frozen=True)
class Crowd:
    """A simulated crowd: positions and velocities (T, N, 2) m, m/s every dt s (NaN once gone), and
    each walker's flow, goal (N, 2) m, v_d m/s, tau s, mass kg, radius m."""

    layout: CrowdLayout
    positions: np.ndarray
    velocities: np.ndarray
    flow: np.ndarray
    goal: np.ndarray
    v_d: np.ndarray
    tau: np.ndarray
    mass: np.ndarray
    radius: np.ndarray
    dt: float
    config: dict

    @property
    def arrived(self) -> int:
        """How many walkers reached their goal (and left) by the last recorded step."""
        return int(np.isnan(self.positions[-1, :, 0]).sum())

    def save(self, path) -> Path:
        tensors = {k: getattr(self, k) for k in ("positions", "velocities", "flow", "goal", "v_d", "tau", "mass", "radius")}
        tensors["walls"] = self.layout.walls.astype(np.float64)
        meta = {"layout": self.layout.name, "size": self.layout.size, "dt": self.dt, "config": self.config}
        return files.save(path, tensors, KIND, VERSION, meta)


def crowd_config(crowd: Crowd) -> CrowdConfig:
    """The CrowdConfig a crowd was simulated with, from its record (DataFileError if it is not one),
    with the room its neighbour runs ended up with."""
    c = dict(crowd.config)
    try:
        laws = {"anisotropic": None if c.get("anisotropic") is None else AnisotropicRepulsion(**c["anisotropic"]),
                "body": None if c.get("body") is None else BodyContact(**c["body"]), "wall": WallParams(**c["wall"])}
        ranges = {k: tuple(c[k]) for k in ("v_d", "tau", "mass", "radius")}
        plain = {k: c[k] for k in ("peds", "seconds", "seed", "dt", "inner_steps", "goal_radius", "cutoff")}
        room = {"run_length": int(c.get("run_length_used", c.get("run_length", CrowdConfig.run_length)))}  # older files: the default
        return CrowdConfig(**plain, **ranges, **room, **laws)
    except (KeyError, TypeError, ValueError) as exc:  # InputError is a ValueError
        raise DataFileError("crowd", f"its simulation record is incomplete ({exc})") from None


def load_crowd(path) -> Crowd:
    """A crowd file written by Crowd.save (checked: kind, version, shapes)."""
    t, meta = files.load(path, KIND, VERSION)
    try:
        layout = make_layout(meta["layout"], **meta["size"])
        dt, config = float(meta["dt"]), dict(meta["config"])
    except (KeyError, TypeError, ValueError, InputError) as exc:
        raise DataFileError(path, f"crowd metadata is incomplete or wrong ({exc})") from None
    n = np.shape(t.get("goal", np.zeros((0, 2))))[0]
    steps = np.shape(t.get("positions", np.zeros((0, n, 2))))[0]
    shapes = {"positions": (steps, n, 2), "velocities": (steps, n, 2), "flow": (n,), "goal": (n, 2), "v_d": (n,), "tau": (n,),
              "mass": (n,), "radius": (n,)}
    arrays = {k: files.require(path, t, k, shape, np.int32 if k == "flow" else np.float32) for k, shape in shapes.items()}
    return Crowd(layout, dt=dt, config=config, **arrays)


def draw_crowd(layout: CrowdLayout, cfg: CrowdConfig) -> dict[str, np.ndarray]:
    """Every walker's flow, start, goal, v_d, tau, mass and radius from Generator(cfg.seed)."""
    rng = np.random.default_rng(cfg.seed)
    n = cfg.peds
    flow = rng.integers(0, len(layout.flows), n).astype(np.int32)
    start, goal = np.zeros((n, 2)), np.zeros((n, 2))
    taken: set = set()  # lattice sites (i, j) already given: flows may share a start area
    for k, f in enumerate(layout.flows):
        mine = np.flatnonzero(flow == k)
        lo, hi = np.asarray(f.start.lo) / SPACING + 0.5, np.asarray(f.start.hi) / SPACING - 0.5
        grid = np.stack(np.meshgrid(*(np.arange(np.ceil(lo[i] - 1e-9), np.floor(hi[i] + 1e-9) + 1) for i in (0, 1)),
                                    indexing="ij"), -1).reshape(-1, 2).astype(np.int64)
        free = grid[[tuple(g) not in taken for g in grid]] if taken else grid
        if len(mine) > len(free):
            raise InputError(f"layout {layout.name}: {len(mine)} walkers do not fit the {len(free)} free start places of its "
                             f"'{f.start.name}' area ({SPACING} m apart); use fewer --peds or a larger layout")
        chosen = free[rng.choice(len(free), len(mine), replace=False)]
        taken.update(map(tuple, chosen))
        start[mine] = chosen * SPACING
        goal[mine] = np.asarray(f.goal.lo) + rng.uniform(size=(len(mine), 2)) * (np.asarray(f.goal.hi) - np.asarray(f.goal.lo))
    draw = {name: rng.uniform(*getattr(cfg, name), n) for name in ("v_d", "tau", "mass", "radius")}
    return {"flow": flow, "start": start, "goal": goal} | draw


def record_step(nav: Navigator, plan, p, v, neighbours, v_d, tau, mass, radius, cfg: CrowdConfig, anisotropic):
    """The walkers' state (p, v) (N, 2) m, m/s one recording step (cfg.dt) later: cfg.inner_steps
    semi-implicit Euler steps (friction implicit: sfmnn.world.crowd_step) of attraction toward e_d (along plan's paths), walls, the anisotropic
    repulsion (an AnisotropicRepulsion or RepulsionTerms: sfmnn.learn.social fits it through this very
    step) and body contact, with the neighbours (CellRuns or sfmnn.world.social's other forms) and
    each one's e_d and direction of motion held for the step."""
    h = cfg.dt / cfg.inner_steps
    e_d = desired_direction(nav, p, plan)
    speed = jnp.sqrt(jnp.sum(v * v, -1, keepdims=True))
    e = jnp.where(speed > 1e-6, v / jnp.maximum(speed, 1e-6), e_d)  # direction of motion (the others' ellipses, the field of view)

    def inner(state, _):
        x, u = state
        return crowd_step(x, u, e_d, e, neighbours, v_d, tau, mass, radius, nav.walls, cfg.wall, anisotropic, cfg.body, h), None

    (p_next, v_next), _ = jax.lax.scan(inner, (p, v), None, length=cfg.inner_steps)
    return p_next, v_next


@partial(jax.jit, static_argnames=("cfg", "records", "run_length"))
def _integrate(nav: Navigator, state, goal, v_d, tau, mass, radius, *, cfg: CrowdConfig, records: int, run_length: int):
    """From state (p, v (N, 2), here (N,) bool): (the state `records` steps later, positions and
    velocities (records, N, 2) at the start of each step, NaN once gone, the longest neighbour run)."""
    plan = plan_goal(nav, goal)

    def record(carry, _):
        p, v, here, longest = carry
        q = jnp.where(here[:, None], p, jnp.nan)
        neighbours, run = cell_runs(q, cfg.cutoff, run_length)
        p_next, v_next = record_step(nav, plan, p, v, neighbours, v_d, tau, mass, radius, cfg, cfg.anisotropic)
        gone = ~here | (jnp.linalg.norm(p - goal, axis=-1) < cfg.goal_radius)
        out = (jnp.where(gone[:, None], jnp.nan, p), jnp.where(gone[:, None], jnp.nan, v))
        keep = gone[:, None]
        return (jnp.where(keep, p, p_next), jnp.where(keep, 0.0, v_next), ~gone, jnp.maximum(longest, run)), out

    (p, v, here, longest), (ps, vs) = jax.lax.scan(record, (*state, jnp.zeros((), jnp.int32)), None, length=records)
    return (p, v, here), ps, vs, longest


def room_for(longest: int, room: int, n: int, cutoff_m: float) -> int:
    """The runs' room that a longest run (cell_runs') of n walkers calls for: room when it fits, else a
    quarter more than the longest run, in steps of 8 (fewer compilations), at most n. InputError for a
    crowd too wide to number its cells."""
    if longest == TOO_WIDE:
        raise InputError(f"the crowd spreads over more than about {16.4 * cutoff_m:.0f} km: too wide to number the cells of "
                         "its neighbour search")
    return room if longest <= room else min(-(-longest * 5 // 4 // 8) * 8, n)


def simulate_crowd(layout: CrowdLayout, cfg: CrowdConfig) -> Crowd:
    """Draw cfg.peds walkers from cfg.seed and simulate cfg.seconds of them in `layout`."""
    return simulate_walkers(layout, draw_crowd(layout, cfg), cfg)


def simulate_walkers(layout: CrowdLayout, walkers: dict[str, np.ndarray], cfg: CrowdConfig) -> Crowd:
    """Simulate given walkers (arrays as draw_crowd returns them: flow, start, goal, v_d, tau, mass,
    radius; cfg.peds is not used) for cfg.seconds in `layout`."""
    f32 = {k: jnp.asarray(walkers[k], jnp.float32) for k in ("start", "goal", "v_d", "tau", "mass", "radius")}
    n, records = len(walkers["flow"]), int(round(cfg.seconds / cfg.dt)) + 1
    nav = layout.navigator()
    chunk = -(-records // -(-records // CHUNK))  # equal chunks of at most CHUNK: little past the end
    v0 = desired_direction(nav, f32["start"], plan_goal(nav, f32["goal"])) * f32["v_d"][:, None]  # already walking at v_d
    state, parts = (f32["start"], v0, jnp.ones(n, bool)), []
    room = cfg.run_length
    while len(parts) * chunk < records:
        # a chunk at a time: one whose neighbour runs overflowed runs again from its start with more room
        after, p, v, longest = _integrate(nav, state, f32["goal"], f32["v_d"], f32["tau"], f32["mass"], f32["radius"], cfg=cfg,
                                          records=chunk, run_length=room)
        grown = room_for(int(longest), room, n, cfg.cutoff)
        if grown != room:
            room = grown
            continue
        state = after
        parts.append((np.asarray(p), np.asarray(v)))
    p, v = (np.concatenate(a)[:records] for a in zip(*parts))
    record = asdict(cfg) | {"peds": n, "run_length_used": room}
    return Crowd(layout, np.asarray(p, np.float32), np.asarray(v, np.float32), walkers["flow"],
                 *(np.asarray(walkers[k], np.float32) for k in ("goal", "v_d", "tau", "mass", "radius")), dt=cfg.dt,
                 config=record)


__all__ = ["Crowd", "CrowdConfig", "crowd_config", "draw_crowd", "load_crowd", "record_step", "room_for", "simulate_crowd",
           "simulate_walkers"]
