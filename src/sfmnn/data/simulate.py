"""Synthetic datasets as in the paper's section IV: one pedestrian per run, SFM physics, recorded at dt.

Every run's parameters and initial state are drawn up front from one numpy Generator(seed); runs are
then integrated in chunks (a size fixed by the number of runs) by one compiled function, so the same seed gives the same bytes.
(Another chunk size changes results by float rounding only: XLA vectorises by array size.)
"""

from dataclasses import asdict, dataclass, field
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from sfmnn.data.synthetic import TRAIN, VAL, Dataset
from sfmnn.errors import InputError
from sfmnn.world.navigation import Navigator, desired_direction, plan_goal
from sfmnn.world.physics import WallParams, attraction_force, semi_implicit_step, wall_force
from sfmnn.world.scenes import Scene

CHUNK = 1024  # most runs integrated per compiled call
PAPER_SIMS = {"open": 800, "cross": 1200, "hallway": 300}  # default run counts (paper section IV; hallway ours)


@dataclass(frozen=True)
class SimConfig:
    """How runs are drawn and integrated. Ranges are uniform [low, high]."""

    sims: int = 800  # number of runs
    seed: int = 0  # seed of every random draw
    duration: float = 20.0  # s, longest run
    dt: float = 0.1  # s, recording step
    inner_steps: int = 10  # semi-implicit Euler steps per recording step (0.01 s at dt = 0.1 s)
    goal_radius: float = 0.5  # m; a run ends at the first sample this close to its goal
    mass: tuple[float, float] = (50.0, 90.0)  # m, kg
    tau: tuple[float, float] = (0.5, 0.9)  # relaxation time, s
    v_d: tuple[float, float] = (0.5, 3.0)  # desired speed, m/s (the paper's "m/s^2" is a typo)
    initial: str = "random"  # "random": speed U[v0] in a random direction (ours, the paper gives none);
    #                          "walking": already walking toward the goal (realistic for real data)
    v0: tuple[float, float] = (0.0, 1.5)  # initial speed, m/s, in a random direction ("random")
    walk_fraction: tuple[float, float] = (0.8, 1.2)  # initial speed / v_d ("walking")
    walk_heading_sd: float = 0.3  # rad, spread of the initial heading about e_d ("walking")
    start_distance: tuple[float, float] = (8.0, 10.0)  # m from the goal, open scene only
    start_margin: float = 0.5  # m kept from the start area's edges
    train_fraction: float = 0.7  # share of runs in the training part
    wall: WallParams = field(default_factory=WallParams)

    def __post_init__(self):
        if not (isinstance(self.sims, int) and self.sims > 0):
            raise InputError(f"--sims must be a whole number > 0, got {self.sims}")
        if not (self.duration > 0 and self.dt > 0 and self.inner_steps >= 1 and self.goal_radius > 0):
            raise InputError("duration, dt, goal_radius must be > 0 and inner_steps >= 1")
        for name in ("mass", "tau", "v_d", "v0", "start_distance"):
            lo, hi = getattr(self, name)
            if not (0 <= lo <= hi) or (name in ("mass", "tau") and lo <= 0):
                raise InputError(f"range {name} must satisfy 0 < low <= high (>= 0 for speeds), got {lo}..{hi}")
        if self.initial not in ("random", "walking"):
            raise InputError(f"unknown initial state {self.initial!r}; expected 'random' or 'walking'")
        if not (0 <= self.walk_fraction[0] <= self.walk_fraction[1] and self.walk_heading_sd >= 0):
            raise InputError("walk_fraction must satisfy 0 <= low <= high and walk_heading_sd >= 0")
        if not 0 < self.train_fraction < 1:
            raise InputError(f"train_fraction must lie in (0, 1), got {self.train_fraction}")


def _uniform(rng, bounds, n):
    return rng.uniform(bounds[0], bounds[1], n)


def draw_runs(scene: Scene, cfg: SimConfig) -> dict[str, np.ndarray]:
    """Each run's m, tau, v_d, start, goal, goal_area, v0 and split part, from Generator(cfg.seed)."""
    rng = np.random.default_rng(cfg.seed)
    n = cfg.sims
    m, tau, v_d = _uniform(rng, cfg.mass, n), _uniform(rng, cfg.tau, n), _uniform(rng, cfg.v_d, n)
    if scene.areas:
        if not scene.starts or not scene.goals:
            raise InputError(f"scene {scene.name} has areas but no start or goal areas")
        start_area = rng.choice(np.asarray(scene.starts), n)
        goal_area = np.empty(n, dtype=np.int32)
        for i, s in enumerate(start_area):
            goal_area[i] = rng.choice([g for g in scene.goals if g != s])
        lo = np.array([scene.areas[k].lo for k in start_area]) + cfg.start_margin
        hi = np.array([scene.areas[k].hi for k in start_area]) - cfg.start_margin
        start = lo + rng.uniform(size=(n, 2)) * np.maximum(hi - lo, 0.0)
        goal = np.array([scene.areas[k].centroid for k in goal_area]).reshape(n, 2)
    else:
        bearing = rng.uniform(0, 2 * np.pi, n)
        start = _uniform(rng, cfg.start_distance, n)[:, None] * np.stack([np.cos(bearing), np.sin(bearing)], -1)
        goal = np.zeros((n, 2))
        goal_area = np.full(n, -1, dtype=np.int32)
    if cfg.initial == "random":
        heading = rng.uniform(0, 2 * np.pi, n)
        speed = _uniform(rng, cfg.v0, n)
    else:
        e_d = np.asarray(desired_direction(scene.navigator(), jnp.asarray(start, jnp.float32), jnp.asarray(goal, jnp.float32)))
        heading = np.arctan2(e_d[:, 1], e_d[:, 0]) + rng.normal(0.0, cfg.walk_heading_sd, n)
        speed = v_d * _uniform(rng, cfg.walk_fraction, n)
    v0 = speed[:, None] * np.stack([np.cos(heading), np.sin(heading)], -1)
    split = np.full(n, VAL, dtype=np.int8)
    split[rng.permutation(n)[: int(round(cfg.train_fraction * n))]] = TRAIN
    return dict(m=m, tau=tau, v_d=v_d, start=start, goal=goal, goal_area=goal_area, v0=v0, split=split)


@partial(jax.jit, static_argnames=("wall", "records", "inner_steps", "h", "goal_radius"))
def _integrate(nav: Navigator, p, v, goal, m, tau, v_d, *, wall, records, inner_steps, h, goal_radius):
    """Record `records` samples of every run; runs freeze after the sample that reached the goal."""

    plan = plan_goal(nav, goal)

    def record(carry, _):
        p, v, done = carry
        e_d = desired_direction(nav, p, plan)
        f_o = attraction_force(v, e_d, v_d, tau, m)
        f_w = wall_force(p, v, nav.walls, wall)

        def inner(state, _):
            q, u = state
            f = attraction_force(u, e_d, v_d, tau, m) + wall_force(q, u, nav.walls, wall)
            return semi_implicit_step(q, u, f / m[..., None], h), None

        (p_next, v_next), _ = jax.lax.scan(inner, (p, v), None, length=inner_steps)
        ended = done | (jnp.linalg.norm(p - goal, axis=-1) < goal_radius)
        keep = ended[:, None]
        return (jnp.where(keep, p, p_next), jnp.where(keep, v, v_next), ended), (p, v, f_o, f_w, done)

    init = (p, v, jnp.zeros(p.shape[0], dtype=bool))
    _, out = jax.lax.scan(record, init, None, length=records)
    return jax.tree_util.tree_map(lambda a: jnp.swapaxes(a, 0, 1), out)


def simulate_runs(scene: Scene, runs: dict[str, np.ndarray], cfg: SimConfig, progress=None) -> Dataset:
    """Integrate given runs (arrays as returned by draw_runs) in `scene`. progress(k) is told of k runs done."""
    nav = scene.navigator()
    records = int(round(cfg.duration / cfg.dt)) + 1
    n = len(runs["m"])
    f32 = {k: np.asarray(runs[k], dtype=np.float32) for k in ("start", "v0", "goal", "m", "tau", "v_d")}
    parts = []
    chunk = 64 * -(-n // (64 * -(-n // CHUNK)))  # equal chunks of at most CHUNK, rounded up to 64 runs
    for lo in range(0, n, chunk):
        idx = np.arange(lo, lo + chunk).clip(max=n - 1)  # pad the last chunk with copies of the final run
        out = _integrate(
            nav, *(f32[k][idx] for k in ("start", "v0", "goal", "m", "tau", "v_d")),
            wall=cfg.wall, records=records, inner_steps=cfg.inner_steps,
            h=cfg.dt / cfg.inner_steps, goal_radius=cfg.goal_radius,
        )
        parts.append([np.asarray(a)[: min(chunk, n - lo)] for a in out])
        if progress:
            progress(min(chunk, n - lo))
    p, v, f_o, f_w, done = (np.concatenate(a) for a in zip(*parts))
    valid = ~done
    length = valid.sum(axis=1).astype(np.int32)
    reached = np.linalg.norm(p[np.arange(n), length - 1] - f32["goal"], axis=-1) < cfg.goal_radius
    blank = ~valid[..., None]
    p, v, f_o, f_w = (np.where(blank, np.nan, a).astype(np.float32) for a in (p, v, f_o, f_w))
    mass = f32["m"][:, None, None]
    return Dataset(
        scene=scene, positions=p, velocities=v, f_o=f_o, f_w=f_w, a_o=f_o / mass, a_w=f_w / mass,
        m=f32["m"], tau=f32["tau"], v_d=f32["v_d"], start=f32["start"], goal=f32["goal"],
        goal_area=np.asarray(runs["goal_area"], dtype=np.int32), length=length, reached=reached,
        split=np.asarray(runs["split"], dtype=np.int8), dt=cfg.dt, seed=cfg.seed,
        config=_config_record(cfg),
    )


def _config_record(cfg: SimConfig) -> dict:
    d = asdict(cfg)
    d["wall"] = asdict(cfg.wall)
    return d


def simulate(scene: Scene, cfg: SimConfig, progress=None) -> Dataset:
    """Draw cfg.sims runs from cfg.seed and simulate them in `scene`."""
    return simulate_runs(scene, draw_runs(scene, cfg), cfg, progress)
