"""The reference planner: a sampling MPC in JAX that any predictor's forecast plugs into (issue 28).

Every 0.1 s it rolls out a fixed library of candidate control sequences plus the previous plan
shifted by one step, scores each against the forecast, and keeps the cheapest. It is a reference to
compare predictors with, not a navigation stack: small, deterministic, and the same for all of them.

- **Controls.** A candidate is, per 0.1 s step, a heading offset (rad) from the direction to the goal
  *from where the rollout is then* and a speed fraction of the maximum speed: "head for the goal 30
  degrees to the left at half speed for 1.2 s, then straight at full speed". The library is a grid of
  two such segments (`library`); the first segment lasts `split` s. Near the goal the speed is scaled
  down over the last `SLOW_DOWN_M` so that a plan can end there.
- **Robots.** `Robot.kind` "holonomic": the velocity turns toward the desired one with |dv| <=
  max_accel dt; "unicycle": the heading turns toward the desired heading at <= max_turn rad/s, the
  forward speed changes by <= max_accel dt and the robot moves along its heading. Both: |v| <=
  max_speed, p += v dt after v is updated (the house's semi-implicit step).
- **Around walls** the controls head for the next waypoint of the shortest collision-free path
  (`sfmnn.world.navigation`, the simulator's visibility graph) instead of the goal itself, looked up
  every WAYPOINT_EVERY_S s of a rollout and held in between (the visibility test is a cycle's main cost).
- **Cost** (in seconds, per candidate): progress (the mean distance still to go over the horizon
  divided by max_speed, plus the final one; by way of the waypoint) + collision risk + personal space + smoothness + walls.
  The collision risk of being at r at time t against a predicted person with mean m, covariance S
  and probability w per hypothesis (a mode, or the one path) is
  w FLOOR_M^2 / sqrt(det(S + FLOOR_M^2 I)) exp(-q/2), q the squared Mahalanobis distance, under
  S + FLOOR_M^2 I, of r from the disc of radius robot + person radius about m: the floor's kernel
  averaged over where the person may be (1 inside the disc for a point forecast; lower and wider the
  more uncertain the forecast, so uncertain people are faint wide risks, not walls);
  summed over people and hypotheses, discounted by `discount` per prediction step. Personal space:
  (0.5 m - body gap)_+ / 0.5 m per second. Walls: a candidate that comes within the robot's radius
  of a wall segment costs `WALL_COST` (never chosen over one that does not), and nearer than
  radius + `WALL_MARGIN_M` costs linearly.
- **Shapes.** People are padded to buckets (8, 16, 32, ...; `people_bucket`) and walls to multiples of
  8, so a loop whose crowd changes size never compiles; `Planner.compilations` counts the traces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from sfmnn.errors import InputError
from sfmnn.navigate.metrics import PERSONAL_SPACE_M
from sfmnn.world.geometry import wall_components

STEP_S = 0.1  # s: the replanning period and the plan's step
SLOW_DOWN_M = 0.5  # m: the desired speed falls linearly to 0 over the last SLOW_DOWN_M to the goal
FLOOR_M = 0.1  # m: sd added to every predicted position (body sway, tracking): a point forecast is not a step
WALL_COST = 1e4  # s: a plan that touches a wall
WALL_MARGIN_M = 0.2  # m beyond the radius where the wall term starts
FAR = 1e6  # m: where padded people and walls are put
WAYPOINT_EVERY_S = 0.5  # s of a rollout between looking up the navigator's next waypoint (walls only)
CONSIDERED = 16  # people scored: the nearest to the robot (by their forecast's closest approach to where it is)


@dataclass(frozen=True)
class Robot:
    """The robot: kind "holonomic" or "unicycle", radius m, max_speed m/s, max_accel m/s^2, max_turn
    rad/s (unicycle)."""

    kind: str = "holonomic"
    radius: float = 0.3
    max_speed: float = 1.0
    max_accel: float = 1.5
    max_turn: float = 3.0

    def __post_init__(self):
        if self.kind not in ("holonomic", "unicycle"):
            raise InputError(f"robot kind must be holonomic or unicycle, got {self.kind!r}")
        for name in ("radius", "max_speed", "max_accel", "max_turn"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise InputError(f"robot {name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True)
class PlannerConfig:
    """horizon s (a multiple of the prediction step), pred_step s between the forecast's positions (a
    multiple of STEP_S), split s of the library's first segment, offsets_deg and speeds of each
    segment, the cost weights (s per unit of each term) and the risk's discount per prediction step."""

    horizon: float = 3.0
    pred_step: float = 0.2
    split: float = 1.0
    first_offsets_deg: tuple = (0, 20, -20, 40, -40, 60, -60, 90, -90, 130, -130, 180)
    first_speeds: tuple = (1.0, 0.5, 0.0)
    second_offsets_deg: tuple = (0, 30, -30, 60, -60, 90, -90)
    second_speeds: tuple = (1.0, 0.5)
    collision_weight: float = 40.0
    space_weight: float = 1.0
    smooth_weight: float = 0.05
    wall_weight: float = 20.0
    discount: float = 0.93

    @property
    def steps(self) -> int:
        return int(round(self.horizon / STEP_S))

    @property
    def stride(self) -> int:
        return int(round(self.pred_step / STEP_S))

    @property
    def pred_steps(self) -> int:
        return self.steps // self.stride


def library(config: PlannerConfig) -> np.ndarray:
    """The candidate controls (C, T, 2): per step a heading offset (rad) from the goal's direction and a
    speed fraction; every pair of a first and a second segment (deterministic, no randomness); the
    first, straight to the goal at full speed, is the default previous plan."""
    t = config.steps
    first = int(round(config.split / STEP_S))
    rows = []
    for o1 in config.first_offsets_deg:
        for s1 in config.first_speeds:
            if s1 == 0 and o1 != config.first_offsets_deg[0]:
                continue  # standing still first: its offset changes nothing
            for o2 in config.second_offsets_deg:
                for s2 in config.second_speeds:
                    c = np.empty((t, 2))
                    c[:first] = (math.radians(o1), s1)
                    c[first:] = (math.radians(o2), s2)
                    rows.append(c)
    return np.array(rows)


def people_bucket(n: int) -> int:
    """People padded to 8, 16, 32, 64, ... (at least 8)."""
    return max(8, 1 << max(int(n) - 1, 0).bit_length())


def wall_bucket(w: int) -> int:
    return 8 * max(1, math.ceil(w / 8))


@dataclass(frozen=True)
class Forecast:
    """What a predictor tells the planner, read at t + pred_step, ..., t + horizon: means (n, K, H, 2) m,
    probs (n, K) (each row sums to 1), covariances (n, K, H, 2, 2) m^2 or None (a point forecast),
    radii (n,) m. Rows with NaN means are ignored (a person gone)."""

    means: np.ndarray
    probs: np.ndarray
    covariances: np.ndarray | None
    radii: np.ndarray


@dataclass
class Plan:
    """The chosen plan: positions (T, 2) m and velocities (T, 2) m/s at t + 0.1, ..., t + horizon,
    heading (T,) rad, controls (T, 2) (offset rad, speed fraction), cost s, and the cost's terms."""

    positions: np.ndarray
    velocities: np.ndarray
    headings: np.ndarray
    controls: np.ndarray
    cost: float
    terms: dict = field(default_factory=dict)


def _to_go(p, goal, nav):
    """The point to head for from p (..., 2) m and the distance (...) m still to go: straight to goal
    (2,) without walls; with a navigator (nav = (Navigator, GoalPlan)), its next waypoint and the way
    through it (|p - w| + |w - goal|, exact round one corner)."""
    if nav is None:
        target = jnp.broadcast_to(goal, p.shape)
        return target, jnp.sqrt(jnp.sum((target - p) ** 2, -1))
    from sfmnn.world.navigation import next_waypoint

    target = next_waypoint(nav[0], p, nav[1]).astype(p.dtype)
    return target, _via(p, target, goal)


def _via(p, target, goal):
    """The distance (...) m from p (..., 2) to goal (2,) by way of target (..., 2): |target - p| + |goal - target|."""
    return jnp.sqrt(jnp.sum((target - p) ** 2, -1)) + jnp.sqrt(jnp.sum((goal - target) ** 2, -1))


def _rollout(controls, state, goal, nav, robot: Robot, steps: int):
    """Positions, velocities, headings and the distance still to go (C, T, ...) of candidate controls
    (C, T, 2) from state (p (2,), v (2,), heading ()), the desired velocity toward the goal (2,) m (by
    way of `_to_go`'s waypoint) rotated by each step's offset, slowing down over the last SLOW_DOWN_M
    still to go. With walls the waypoint is looked up every WAYPOINT_EVERY_S s of the rollout (the
    visibility test is most of a cycle's cost) and held in between."""
    p0, v0, h0 = state
    c = controls.shape[0]
    every = max(1, int(round(WAYPOINT_EVERY_S / STEP_S)))
    start = (jnp.broadcast_to(p0, (c, 2)), jnp.broadcast_to(v0, (c, 2)), jnp.broadcast_to(h0, (c,)))
    carry = (*start, jnp.broadcast_to(goal, (c, 2)).astype(start[0].dtype))

    def still_to_go(p, target):  # m, by way of the held waypoint; straight to the goal without walls
        return _via(p, target, goal) if nav is not None else jnp.sqrt(jnp.sum((goal - p) ** 2, -1))

    def step(carry, xs):
        k, u = xs
        p, v, h, target = carry  # target: the goal itself without walls
        if nav is not None:
            target = jax.lax.cond(k % every == 0, lambda: _to_go(p, goal, nav)[0], lambda: target)
        dist = still_to_go(p, target)
        to_target = target - p
        base = jnp.arctan2(to_target[:, 1], to_target[:, 0])
        want_h = base + u[:, 0]
        want_s = u[:, 1] * robot.max_speed * jnp.clip(dist / SLOW_DOWN_M, 0.0, 1.0)
        if robot.kind == "holonomic":
            want = want_s[:, None] * jnp.stack([jnp.cos(want_h), jnp.sin(want_h)], -1)
            dv = want - v
            n = jnp.sqrt(jnp.sum(dv * dv, -1, keepdims=True))
            v = v + dv * jnp.minimum(1.0, robot.max_accel * STEP_S / jnp.maximum(n, 1e-9))
            speed = jnp.sqrt(jnp.sum(v * v, -1, keepdims=True))
            v = v * jnp.minimum(1.0, robot.max_speed / jnp.maximum(speed, 1e-9))
            h = jnp.where(speed[:, 0] > 1e-6, jnp.arctan2(v[:, 1], v[:, 0]), h)
        else:
            turn = jnp.arctan2(jnp.sin(want_h - h), jnp.cos(want_h - h))
            h = h + jnp.clip(turn, -robot.max_turn * STEP_S, robot.max_turn * STEP_S)
            s = jnp.sqrt(jnp.sum(v * v, -1))
            s = jnp.clip(s + jnp.clip(want_s * jnp.maximum(jnp.cos(turn), 0.0) - s, -robot.max_accel * STEP_S, robot.max_accel * STEP_S),
                         0.0, robot.max_speed)
            v = s[:, None] * jnp.stack([jnp.cos(h), jnp.sin(h)], -1)
        p = p + v * STEP_S
        return (p, v, h, target), (p, v, h, still_to_go(p, target))

    _, (ps, vs, hs, togo) = jax.lax.scan(step, carry, (jnp.arange(steps), jnp.swapaxes(controls, 0, 1)))
    return tuple(jnp.swapaxes(a, 0, 1) for a in (ps, vs, hs, togo))


def _risk_terms(r, means, probs, cov, radii, robot_radius: float):
    """Collision risk and personal-space terms (C, H) of robot positions r (C, H, 2) against
    hypotheses means (n, K, H, 2), probs (n, K), cov (n, K, H, 3) (xx, xy, yy) m^2, radii (n,) m.
    Laid out (n, K, C, H) and summed over the leading axes (XLA's CPU backend vectorises that best)."""
    dx = r[None, None, :, :, 0] - means[:, :, None, :, 0]
    dy = r[None, None, :, :, 1] - means[:, :, None, :, 1]
    inv = jax.lax.rsqrt(dx * dx + dy * dy + 1e-12)  # 1 / centre distance
    reach = (robot_radius + radii)[:, None, None, None]
    shrink = jnp.maximum(0.0, 1.0 - reach * inv)  # the vector from the disc's edge, 0 inside it
    ex, ey = dx * shrink, dy * shrink
    a, b, c = cov[:, :, None, :, 0] + FLOOR_M**2, cov[:, :, None, :, 1], cov[:, :, None, :, 2] + FLOOR_M**2
    q = (c * ex * ex - 2 * b * ex * ey + a * ey * ey) / (a * c - b * b)
    w = probs[:, :, None, None]
    # the floor's kernel averaged over the person's predicted position: its peak falls as the spread grows,
    # FLOOR_M^2 / sqrt(det(S + FLOOR_M^2 I)), so an uncertain person is a faint wide risk, not a wide wall;
    # written with S / FLOOR_M^2 so that a point forecast (S = 0) gets exactly 1
    sa, sb, sc = cov[:, :, None, :, 0] / FLOOR_M**2, cov[:, :, None, :, 1] / FLOOR_M**2, cov[:, :, None, :, 2] / FLOOR_M**2
    peak = jax.lax.rsqrt((1.0 + sa) * (1.0 + sc) - sb * sb)
    risk = jnp.sum(w * peak * jnp.exp(-0.5 * q), axis=(0, 1))
    gap = (dx * dx + dy * dy) * inv - reach  # m between the bodies
    space = jnp.sum(w * jnp.maximum(0.0, PERSONAL_SPACE_M - gap), axis=(0, 1)) / PERSONAL_SPACE_M
    return risk, space


def _plan(controls, state, goal, nav, means, probs, cov, radii, walls, *, robot: Robot, config: PlannerConfig):
    """Every candidate rolled out and scored; the index of the cheapest, its cost terms, the rollouts.
    nav: None, or the walls' (Navigator, GoalPlan)."""
    ps, vs, hs, dist = _rollout(controls, state, goal, nav, robot, config.steps)  # dist (C, T) m still to go
    progress = (jnp.mean(dist, -1) + dist[:, -1]) / robot.max_speed
    at = ps[:, config.stride - 1::config.stride]  # (C, H, 2) at the forecast's times
    risk, space = _risk_terms(at, means, probs, cov, radii, robot.radius)
    discount = config.discount ** jnp.arange(at.shape[1])
    collision = config.collision_weight * jnp.sum(risk * discount, -1)
    personal = config.space_weight * config.pred_step * jnp.sum(space, -1)
    dv = jnp.diff(jnp.concatenate([jnp.broadcast_to(state[1], (vs.shape[0], 1, 2)), vs], 1), axis=1)
    smooth = config.smooth_weight * jnp.sum(dv * dv, (-1, -2)) / STEP_S
    near = jnp.min(wall_components(ps, walls)[0], axis=(-1, -2)) if walls.shape[0] else jnp.full(ps.shape[0], FAR)
    wall = jnp.where(near < robot.radius, WALL_COST, config.wall_weight * jnp.maximum(0.0, robot.radius + WALL_MARGIN_M - near))
    total = progress + collision + personal + smooth + wall
    best = jnp.argmin(total)
    terms = {"progress": progress[best], "collision": collision[best], "personal": personal[best], "smooth": smooth[best],
             "wall": wall[best]}
    return best, total[best], terms, ps[best], vs[best], hs[best]


class Planner:
    """The sampling MPC (module docstring). plan(position, velocity, heading, goal, forecast) -> Plan.

    walls: (W, 4) m segments x0, y0, x1, y1 fixed for an episode (`reset`); one compiled function per
    (people bucket, hypotheses K, walls bucket); `compilations` counts them."""

    def __init__(self, robot: Robot | None = None, config: PlannerConfig | None = None):
        self.robot = robot or Robot()
        self.config = config or PlannerConfig()
        if self.config.steps % self.config.stride or self.config.stride < 1:
            raise InputError("the planner's horizon must be a multiple of its prediction step, itself a multiple of 0.1 s")
        self.library = library(self.config)
        self.compilations = 0
        self._walls = np.zeros((0, 2, 2))
        self._previous: np.ndarray | None = None
        self._nav, self._goal_plans = None, {}

        def traced(*args):
            self.compilations += 1  # runs once per traced shape: a count of compilations
            return _plan(*args, robot=self.robot, config=self.config)

        self._jit = jax.jit(traced)

    @property
    def candidates(self) -> int:
        return self.library.shape[0] + 1

    def reset(self, walls: np.ndarray | None = None) -> None:
        """A new episode: its walls (W, 4) m, and no previous plan."""
        walls = np.zeros((0, 4)) if walls is None else np.asarray(walls, float).reshape(-1, 4)
        padded = np.full((wall_bucket(len(walls)) if len(walls) else 0, 2, 2), FAR)
        padded[:len(walls)] = walls.reshape(-1, 2, 2)
        padded[len(walls):, 1] += 1.0  # far segments of length 1 m, not points at one place
        self._walls = padded
        self._previous = None
        self._nav, self._goal_plans = None, {}
        if len(walls):
            from sfmnn.world.navigation import build_navigator

            nav = build_navigator(walls.reshape(-1, 2, 2), clearance=self.robot.radius + WALL_MARGIN_M)
            self._nav = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float32) if jnp.issubdtype(jnp.asarray(a).dtype, jnp.floating) else a, nav)

    def _navigation(self, goal):
        """(Navigator, GoalPlan) of the walls and this goal (cached), or None without walls."""
        if self._nav is None:
            return None
        from sfmnn.world.navigation import plan_goal

        key = tuple(np.asarray(goal, float))
        if key not in self._goal_plans:
            self._goal_plans[key] = (self._nav, plan_goal(self._nav, np.asarray(goal, np.float32)))
        return self._goal_plans[key]

    def plan(self, position, velocity, heading: float, goal, forecast: Forecast) -> Plan:
        """The cheapest candidate from position (2,) m, velocity (2,) m/s, heading rad toward goal (2,) m
        (by way of the navigator's waypoints where walls are in the way)."""
        cfg = self.config
        h = cfg.pred_steps
        means, probs, cov, radii = _padded(forecast, h, np.asarray(position, float))
        if self._previous is None:
            previous = self.library[0]
        else:
            previous = np.concatenate([self._previous[1:], self._previous[-1:]])  # shifted by one step
        controls = np.concatenate([self.library, previous[None]])
        state = (np.asarray(position, np.float32), np.asarray(velocity, np.float32), np.float32(heading))
        best, cost, terms, ps, vs, hs = self._jit(controls.astype(np.float32), state, np.asarray(goal, np.float32), self._navigation(goal),
                                                  means, probs, cov, radii, self._walls.astype(np.float32))
        best = int(best)
        self._previous = controls[best]
        return Plan(np.asarray(ps, float), np.asarray(vs, float), np.asarray(hs, float), controls[best], float(cost),
                    {k: float(v) for k, v in terms.items()})

    def warmup(self, max_people: int, hypotheses: int = 1, covariances: bool = True) -> None:
        """Compile every people bucket up to max_people for K hypotheses and the walls of the last
    `reset`, before an episode loop."""
        h = self.config.pred_steps
        sizes = sorted({people_bucket(min(n, CONSIDERED)) for n in range(1, max(max_people, 1) + 1)})
        for n in sizes:
            means = np.zeros((n, hypotheses, h, 2)) + 5.0
            cov = np.zeros((n, hypotheses, h, 2, 2)) if covariances else None
            fc = Forecast(means, np.full((n, hypotheses), 1.0 / hypotheses), cov, np.full(n, 0.3))
            saved = self._previous
            self.plan(np.zeros(2), np.zeros(2), 0.0, np.ones(2), fc)
            self._previous = saved


def _padded(forecast: Forecast, h: int, position: np.ndarray):
    """The forecast in the compiled shapes: the CONSIDERED people nearest to position (2,) m (their
    forecast's closest approach to it), padded to their bucket (far away, probability 0), covariances
    as (xx, xy, yy), gone people (NaN) removed the same way."""
    means = np.asarray(forecast.means, float)
    if means.ndim != 4 or means.shape[2:] != (h, 2):
        raise InputError(f"a forecast must give (n, K, {h}, 2) positions, got shape {means.shape}")
    probs, covs, radii_in = forecast.probs, forecast.covariances, forecast.radii
    if means.shape[0] > CONSIDERED:
        gap = np.hypot(*np.moveaxis(means - position, -1, 0))
        nearest = np.argsort(np.nanmin(np.where(np.isfinite(gap), gap, np.inf), axis=(1, 2)), kind="stable")[:CONSIDERED]
        means, probs, radii_in = means[nearest], probs[nearest], radii_in[nearest]
        covs = None if covs is None else covs[nearest]
    n, k = means.shape[:2]
    b = people_bucket(n)
    m = np.full((b, k, h, 2), FAR, np.float32)
    p = np.zeros((b, k), np.float32)
    cov = np.zeros((b, k, h, 3), np.float32)
    radii = np.full(b, 0.3, np.float32)
    if n:
        ok = np.isfinite(means).all(-1)  # (n, K, H)
        m[:n] = np.where(ok[..., None], means, FAR)
        p[:n] = np.where(ok.any(-1), probs, 0.0)  # gone later: far from then on
        if covs is not None:
            c = np.asarray(covs, float)
            c = np.where(np.isfinite(c), c, 0.0)
            cov[:n] = np.stack([c[..., 0, 0], 0.5 * (c[..., 0, 1] + c[..., 1, 0]), c[..., 1, 1]], -1)
        radii[:n] = radii_in
    return m, p, cov, radii


__all__ = ["STEP_S", "Forecast", "Plan", "Planner", "PlannerConfig", "Robot", "library", "people_bucket"]
