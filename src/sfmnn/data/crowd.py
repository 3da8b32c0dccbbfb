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
from sfmnn.world.crowd_scene import scene_document, scene_layout
from sfmnn.world.crowd_step import crowd_step
from sfmnn.world.crowds import SPACING, CrowdLayout, make_layout
from sfmnn.world.navigation import Navigator, desired_direction, plan_goal
from sfmnn.world.neighbours import TOO_WIDE, cell_runs
from sfmnn.world.physics import WallParams
from sfmnn.world.robot import robot_avoidance_m_s2
from sfmnn.world.social import AnisotropicRepulsion, BodyContact

KIND = "crowd"
VERSION = 2  # 2: the layout's geometry in meta["scene"] (custom layouts load); 1: a built-in layout's name and size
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
        meta = {"layout": self.layout.name, "size": self.layout.size, "scene": scene_document(self.layout), "dt": self.dt,
                "config": self.config}
        return files.save(path, tensors, KIND, VERSION, meta)

    def summary(self) -> dict:
        """What `sfmnn info` prints: the layout, walkers per flow, time, arrivals, extent (m)."""
        counts = np.bincount(self.flow, minlength=len(self.layout.flows))
        pts = np.concatenate([self.positions[np.isfinite(self.positions).all(-1)], self.layout.walls.reshape(-1, 2)])
        return {"kind": "crowd", "layout": self.layout.name, "walkers": int(self.positions.shape[1]),
                "flows": {(f.label if [g.label for g in self.layout.flows].count(f.label) == 1 else f"{f.label} ({k})"): int(c)
                          for k, (f, c) in enumerate(zip(self.layout.flows, counts))}, "seconds": float((len(self.positions) - 1) * self.dt),
                "dt": float(self.dt), "samples": int(self.positions.shape[0]), "reached_goal": self.arrived,
                "walls": int(len(self.layout.walls)), "extent_m": np.round(np.concatenate([pts.min(0), pts.max(0)]), 3).tolist(),
                "seed": self.config.get("seed")}

    def to_dataframe(self):
        """The trajectories as a pandas DataFrame (sfmnn.data.crowd_tracks.to_dataframe)."""
        from sfmnn.data.crowd_tracks import to_dataframe

        return to_dataframe(self)

    def to_pedpy(self):
        """The trajectories as a pedpy.TrajectoryData (sfmnn.data.crowd_tracks.to_pedpy; needs pedpy)."""
        from sfmnn.data.crowd_tracks import to_pedpy

        return to_pedpy(self)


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
        # version 2 keeps the geometry itself; version 1 files name a built-in layout
        layout = scene_layout(meta["scene"], str(path)) if "scene" in meta else make_layout(meta["layout"], **meta["size"])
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
    """Every walker's flow, start, goal, v_d, tau, mass and radius from Generator(cfg.seed). The
    walkers are split over the flows by the layout's counts (or cfg.peds evenly), in random order."""
    rng = np.random.default_rng(cfg.seed)
    flow = rng.permutation(np.repeat(np.arange(len(layout.flows)), layout.flow_counts(cfg.peds))).astype(np.int32)
    n = len(flow)
    start, goal = np.zeros((n, 2)), np.zeros((n, 2))
    taken: set = set()  # lattice sites (i, j) already given: flows may share a start area
    for k, f in enumerate(layout.flows):
        mine = np.flatnonzero(flow == k)
        grid = layout.start_sites(k, SPACING)
        free = grid[[tuple(g) not in taken for g in grid]] if taken else grid
        if len(mine) > len(free):
            raise InputError(f"layout {layout.name}: {len(mine)} walkers do not fit the {len(free)} free start places of its "
                             f"'{f.start.name}' area ({SPACING} m apart); use fewer --peds or a larger layout")
        chosen = free[rng.choice(len(free), len(mine), replace=False)]
        taken.update(map(tuple, chosen))
        start[mine] = chosen * SPACING
        goal[mine] = layout.goal_points(k, rng, len(mine))
    draw = {name: rng.uniform(*getattr(cfg, name), n) for name in ("v_d", "tau", "mass", "radius")}
    return {"flow": flow, "start": start, "goal": goal} | draw


def record_step(nav: Navigator, plan, p, v, neighbours, v_d, tau, mass, radius, cfg: CrowdConfig, anisotropic, robot=None):
    """The walkers' state (p, v) (N, 2) m, m/s one recording step (cfg.dt) later: cfg.inner_steps
    semi-implicit Euler steps (friction implicit: sfmnn.world.crowd_step) of attraction toward e_d (along plan's paths), walls, the anisotropic
    repulsion (an AnisotropicRepulsion or RepulsionTerms: sfmnn.learn.social fits it through this very
    step) and body contact, with the neighbours (CellRuns or sfmnn.world.social's other forms) and
    each one's e_d and direction of motion held for the step. robot: None, or (position (2,) m,
    velocity (2,) m/s, sfmnn.world.robot.RobotTerms): a robot moving at that velocity through the
    step, which the walkers avoid by sfmnn.world.robot's law."""
    h = cfg.dt / cfg.inner_steps
    e_d = desired_direction(nav, p, plan)
    speed = jnp.sqrt(jnp.sum(v * v, -1, keepdims=True))
    e = jnp.where(speed > 1e-6, v / jnp.maximum(speed, 1e-6), e_d)  # direction of motion (the others' ellipses, the field of view)

    def inner(state, i):
        x, u = state
        push = None
        if robot is not None:
            (ox, oy), (wx, wy), law = robot[0] + robot[1] * (i * h), robot[1], robot[2]
            push = jnp.stack(robot_avoidance_m_s2(x[:, 0], x[:, 1], u[:, 0], u[:, 1], ox, oy, wx, wy, law), -1)
        return crowd_step(x, u, e_d, e, neighbours, v_d, tau, mass, radius, nav.walls, cfg.wall, anisotropic, cfg.body, h,
                          extra_m_s2=push), None

    steps = None if robot is None else jnp.arange(cfg.inner_steps)  # the robot's clock; without one, the scan as it always was
    (p_next, v_next), _ = jax.lax.scan(inner, (p, v), steps, length=cfg.inner_steps)
    return p_next, v_next


def record(nav: Navigator, plan, state, goal, v_d, tau, mass, radius, cfg: CrowdConfig, run_length: int, robot=None):
    """One recording step of the crowd's state (p, v (N, 2), here (N,) bool): (the state a step
    later, (positions, velocities) (N, 2) at the step's start, NaN once gone, the longest neighbour
    run). A walker within cfg.goal_radius of its goal leaves: it stays where it was, still, nobody's
    neighbour. robot: as record_step's."""
    p, v, here = state
    q = jnp.where(here[:, None], p, jnp.nan)
    neighbours, run = cell_runs(q, cfg.cutoff, run_length)
    p_next, v_next = record_step(nav, plan, p, v, neighbours, v_d, tau, mass, radius, cfg, cfg.anisotropic, robot)
    gone = ~here | (jnp.linalg.norm(p - goal, axis=-1) < cfg.goal_radius)
    out = (jnp.where(gone[:, None], jnp.nan, p), jnp.where(gone[:, None], jnp.nan, v))
    keep = gone[:, None]
    return (jnp.where(keep, p, p_next), jnp.where(keep, 0.0, v_next), ~gone), out, run


@partial(jax.jit, static_argnames=("cfg", "records", "run_length"))
def _integrate(nav: Navigator, state, goal, v_d, tau, mass, radius, *, cfg: CrowdConfig, records: int, run_length: int):
    """From state (p, v (N, 2), here (N,) bool): (the state `records` steps later, positions and
    velocities (records, N, 2) at the start of each step, NaN once gone, the longest neighbour run)."""
    plan = plan_goal(nav, goal)

    def one(carry, _):
        *now, longest = carry
        after, out, run = record(nav, plan, tuple(now), goal, v_d, tau, mass, radius, cfg, run_length)
        return (*after, jnp.maximum(longest, run)), out

    (p, v, here, longest), (ps, vs) = jax.lax.scan(one, (*state, jnp.zeros((), jnp.int32)), None, length=records)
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


def start_state(nav: Navigator, walkers) -> tuple:
    """The crowd's first state (p, v (N, 2), here (N,) bool) from walkers' float32 start, goal and v_d:
    everyone at its start, already walking at v_d toward its goal."""
    v0 = desired_direction(nav, walkers["start"], plan_goal(nav, walkers["goal"])) * walkers["v_d"][:, None]
    return walkers["start"], v0, jnp.ones(len(walkers["start"]), bool)


def simulate_walkers(layout: CrowdLayout, walkers: dict[str, np.ndarray], cfg: CrowdConfig) -> Crowd:
    """Simulate given walkers (arrays as draw_crowd returns them: flow, start, goal, v_d, tau, mass,
    radius; cfg.peds is not used) for cfg.seconds in `layout`."""
    f32 = {k: jnp.asarray(walkers[k], jnp.float32) for k in ("start", "goal", "v_d", "tau", "mass", "radius")}
    n, records = len(walkers["flow"]), int(round(cfg.seconds / cfg.dt)) + 1
    nav = layout.navigator()
    chunk = -(-records // -(-records // CHUNK))  # equal chunks of at most CHUNK: little past the end
    state, parts = start_state(nav, f32), []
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


__all__ = ["Crowd", "CrowdConfig", "crowd_config", "draw_crowd", "load_crowd", "record", "record_step", "room_for", "simulate_crowd",
           "simulate_walkers", "start_state"]
