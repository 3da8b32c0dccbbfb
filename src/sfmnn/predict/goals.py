"""Multi-goal (intent) estimation: a GPB1 multiple-model filter, one mode per candidate goal (DESIGN 2.7).

The filter's cycle (predict with each mode's acceleration a_j, innovation likelihood, Markov mixing,
merge) is sfmnn.learn.gpb1's, shared with the mode models; here a_j is the force model's, e.g. Net2
with e_d toward goal j, held constant over the step (x_j^- = F x + G a_j: p += v dt + a dt^2/2).
(The simulator's ten semi-implicit inner steps move p by v dt + 0.55 a dt^2; the rollout's single
semi-implicit step, v dt + a dt^2, measured on cross without noise, lowers the accuracy at 1.0 s from
0.91 to 0.64 with Net2 and from 0.96 to 0.81 with the oracle: docs/goals.md. That is the filter's
one-step process model; the per-mode paths of `predict` are open-loop rollouts, integrated like every
other rollout by sfmnn.predict.dynamics.) Measurement noise R = sigma_z^2 I, process noise
Q = sigma_a^2 g g' (x) I; mode probabilities are floored as mu = floor + (1 - M floor) mu so that no
goal dies forever.

The force model sees a window of the last n = 10 positions (Net2's input; "filtered" merged estimates
by default, or the raw observations), the merged position and velocity, and e_d toward each goal.
Before a pedestrian has 10 observations there is no window: the filter then runs as a constant-velocity
Kalman filter with a larger process noise (warm-up), the probabilities keep their prior (uniform), and
predictions are NaN. Modes start with the 11th observation (t = 1.0 s at dt = 0.1 s). An observation
that is not finite means "not observed": that pedestrian's state is left unchanged.

An optional "stop" mode is the same force model with e_d = 0 (no desire: the pedestrian relaxes to a
standstill, walls still repel). Everything is pure jax.numpy, compiled once per (force model, number of
modes, pedestrians), vectorised over pedestrians; `update` is the online call, `run` a lax.scan over a
whole (N, T, 2) batch, `predict` the per-mode open-loop trajectories with their probabilities.
"""

from dataclasses import dataclass, field
from functools import partial
from typing import Any, Literal, NamedTuple, Protocol

import jax
import jax.numpy as jnp
import numpy as np

from sfmnn.errors import InputError
from sfmnn.learn import gpb1
from sfmnn.learn.features import WINDOW, window_features
from sfmnn.learn.nets import NetSpec, apply, check_params
from sfmnn.predict.dynamics import HORIZON, rollout_force
from sfmnn.world.navigation import GoalPlan, Navigator, desired_direction, plan_goal
from sfmnn.world.physics import WallParams, wall_force
from sfmnn.world.scenes import Area

STOP = "stop"  # name of the "stops here" mode

WindowSource = Literal["filtered", "observed"]


@dataclass(frozen=True)
class GoalConfig:
    """Noise levels and mode dynamics of the estimator (defaults chosen on cross, see docs/goals.md)."""

    obs_noise: float = 0.03  # sigma_z, m: measurement noise per axis (R = sigma_z^2 I)
    accel_noise: float = 0.1  # sigma_a, m/s^2: force-model error per axis (process noise Q; Net2's RMS error)
    warmup_accel_noise: float = 3.0  # m/s^2: process noise before the window is full (no force model)
    initial_speed: float = 1.5  # m/s: prior std of each velocity component at the first observation
    switch: float = 0.01  # per step: probability of changing to another mode (default transition matrix)
    floor: float = 1e-4  # lowest probability any mode keeps
    stop_mode: bool = False  # add the "stops here" hypothesis (force model with e_d = 0)
    window: WindowSource = "filtered"  # what the force model's 10-sample window holds
    dt: float = 0.1  # s between observations

    def __post_init__(self):
        for name in ("obs_noise", "initial_speed", "dt"):
            if not getattr(self, name) > 0:
                raise InputError(f"goal estimator: {name} must be > 0, got {getattr(self, name)}")
        for name in ("accel_noise", "warmup_accel_noise"):
            if not getattr(self, name) >= 0:
                raise InputError(f"goal estimator: {name} must be >= 0, got {getattr(self, name)}")
        if not (0 <= self.switch < 1 and 0 <= self.floor < 0.5):
            raise InputError(f"goal estimator: need 0 <= switch < 1 and 0 <= floor < 0.5, got {self.switch}, {self.floor}")
        if self.window not in ("filtered", "observed"):
            raise InputError(f"goal estimator: unknown window source {self.window!r}; expected 'filtered' or 'observed'")


class ForceModel(Protocol):
    """A mode model: hashable (it is a compile-time constant), called inside compiled code as
    force(theta, p (N, 2) m, v (N, 2) m/s, window (N, 10, 2) m, e_d (N, K, 2), walls (W, 2, 2) m)
    -> force per unit mass (N, K, 2) m/s^2, one per goal direction. theta: the model's arrays."""

    def __call__(self, theta, p, v, window, e_d, walls) -> jnp.ndarray: ...


@dataclass(frozen=True)
class Net2Force:
    """Net2 on the window, e_d toward each goal; theta = its parameters (shared by all pedestrians)."""

    spec: NetSpec  # the network (kind net2)
    accel_scale: float = 1.0  # output -> m/s^2: 1 for an "accel" target, 1/mass for "force" (N)

    def __call__(self, theta, p, v, window, e_d, walls):
        x = window_features(window, jnp.zeros_like(p), walls)
        per_goal = jax.vmap(lambda e: apply(self.spec, theta, x._replace(e_d=e)), in_axes=1, out_axes=1)
        return per_goal(e_d) * self.accel_scale


@dataclass(frozen=True)
class SfmForce:
    """The Social Force Model itself: (v_d e_d - v) / tau + sum_w f_w / m at (p, v); theta = per
    pedestrian {"m": (N,) kg, "tau": (N,) s, "v_d": (N,) m/s} (the oracle of the experiments)."""

    wall: WallParams = WallParams()  # wall-force coefficients

    def __call__(self, theta, p, v, window, e_d, walls):
        a_o = (theta["v_d"][:, None, None] * e_d - v[:, None]) / theta["tau"][:, None, None]
        return a_o + (wall_force(p, v, walls, self.wall) / theta["m"][:, None])[:, None]


class ModeModel(NamedTuple):
    """A force model with its arrays, a label, and the number of pedestrians theta is for (None: any)."""

    force: ForceModel
    theta: Any
    name: str
    size: int | None = None


def net2_mode(model) -> ModeModel:
    """Mode model from a trained Net2 (a sfmnn.learn.model.Model)."""
    if model.spec.kind != "net2":
        raise InputError(f"the goal estimator needs a net2 model (e_d is its input), got {model.spec.kind}")
    return ModeModel(Net2Force(model.spec, model.accel_scale), check_params(model.spec, model.params), model.spec.kind)


def sfm_mode(m, tau, v_d, wall: WallParams = WallParams()) -> ModeModel:
    """Mode model from SFM parameters per pedestrian: m (N,) kg, tau (N,) s, v_d (N,) m/s."""
    theta = {k: jnp.atleast_1d(jnp.asarray(a, jnp.float32)) for k, a in (("m", m), ("tau", tau), ("v_d", v_d))}
    shapes = {a.shape for a in theta.values()}
    if len(shapes) != 1 or len(next(iter(shapes))) != 1:
        raise InputError(f"sfm_mode: m, tau and v_d must be (N,) arrays of one length, got {sorted(shapes)}")
    if not all(bool(jnp.all(jnp.isfinite(a) & (a > 0))) for a in theta.values()):
        raise InputError("sfm_mode: m, tau and v_d must be finite and > 0")
    return ModeModel(SfmForce(wall), theta, "sfm", int(theta["m"].shape[0]))


class GoalState(NamedTuple):
    """Estimator state of N pedestrians over M modes (goals, then "stop" if enabled)."""

    x: jnp.ndarray  # (N, 4) merged estimate [p_x, p_y, v_x, v_y], m and m/s
    P: jnp.ndarray  # (N, 4, 4) its covariance
    mu: jnp.ndarray  # (N, M) mode probabilities, each row sums to 1
    loglik: jnp.ndarray  # (N, M) log-likelihood of the last observation per mode (0 before modes start)
    window: jnp.ndarray  # (N, 10, 2) m, the last 10 positions (oldest first)
    count: jnp.ndarray  # (N,) int32 observations taken so far


class GoalTrack(NamedTuple):
    """What `run` returns: probabilities (N, T, M) after each observation, filtered positions (N, T, 2) m,
    and the final state."""

    probabilities: jnp.ndarray
    positions: jnp.ndarray
    state: GoalState


class GoalPaths(NamedTuple):
    """Per-mode open-loop trajectories (N, M, steps, 2) m at t + dt .. t + steps dt (NaN for pedestrians
    with fewer than 10 observations) and the mode probabilities (N, M)."""

    paths: jnp.ndarray
    probabilities: jnp.ndarray


class _Consts(NamedTuple):
    F: jnp.ndarray  # (4, 4)
    G: jnp.ndarray  # (4, 2)
    Q: jnp.ndarray  # (4, 4) with modes
    Q_warm: jnp.ndarray  # (4, 4) warm-up
    R: jnp.ndarray  # (2, 2)
    P0: jnp.ndarray  # (4, 4)
    log_T: jnp.ndarray  # (M, M)
    floor: jnp.ndarray  # ()
    dt: jnp.ndarray  # ()


def default_transition(modes: int, switch: float) -> np.ndarray:
    """Markov transition (M, M), rows = from: stay 1 - switch, switch spread evenly over the others."""
    if modes == 1:
        return np.ones((1, 1))
    return np.full((modes, modes), switch / (modes - 1)) + np.eye(modes) * (1 - switch - switch / (modes - 1))


def _consts(cfg: GoalConfig, transition: np.ndarray) -> _Consts:
    F, G, Q1 = gpb1.motion_matrices(cfg.dt)
    P0 = np.diag([cfg.obs_noise**2] * 2 + [cfg.initial_speed**2] * 2)
    with np.errstate(divide="ignore"):
        log_T = np.log(transition)
    f32 = lambda a: jnp.asarray(a, jnp.float32)  # noqa: E731
    return _Consts(f32(F), f32(G), f32(cfg.accel_noise**2 * Q1), f32(cfg.warmup_accel_noise**2 * Q1),
                   f32(cfg.obs_noise**2 * np.eye(2)), f32(P0), f32(log_T), f32(cfg.floor), f32(cfg.dt))


def _directions(nav: Navigator, plan: GoalPlan, p, stop: bool):
    """e_d (N, M, 2) at positions p (N, M or 1, 2): toward each goal, then zero for "stop"."""
    e_d = desired_direction(nav, p, plan)
    e_d = jnp.broadcast_to(e_d, p.shape[:1] + plan.goal.shape[-2:])
    return jnp.concatenate([e_d, jnp.zeros_like(e_d[:, :1])], axis=1) if stop else e_d


def _step(force, stop: bool, filtered: bool, nav, plan, theta, c: _Consts, state: GoalState, z):
    """One observation z (N, 2) m for every pedestrian; see the module docstring."""
    seen = jnp.all(jnp.isfinite(z), axis=-1)
    z = jnp.where(seen[:, None], z, state.x[:, :2])
    active = state.count >= WINDOW
    p, v = state.x[:, :2], state.x[:, 2:]
    a = force(theta, p, v, state.window, _directions(nav, plan, p[:, None], stop), nav.walls)
    a = jnp.where(active[:, None, None], a, 0.0)
    Q = jnp.where(active[:, None, None], c.Q, c.Q_warm)
    x_modes, P_upd, log_post, loglik = gpb1.update(state.x, state.P, jnp.log(state.mu), a, z, c.F, c.G, Q, c.R, c.log_T)
    modes = log_post.shape[-1]
    mu = jnp.where(active[:, None], c.floor + (1 - modes * c.floor) * jnp.exp(log_post), state.mu)
    x, P = gpb1.merge(mu, x_modes, P_upd)
    first = state.count == 0
    x = jnp.where(first[:, None], jnp.concatenate([z, jnp.zeros_like(z)], -1), x)
    P = jnp.where(first[:, None, None], c.P0, P)
    newest = x[:, :2] if filtered else z
    window = jnp.where(first[:, None, None], newest[:, None], jnp.concatenate([state.window[:, 1:], newest[:, None]], 1))
    loglik = jnp.where(active[:, None], loglik, 0.0)
    new = GoalState(x, P, mu, loglik, window, state.count + 1)
    return jax.tree_util.tree_map(lambda n, o: jnp.where(seen.reshape((-1,) + (1,) * (n.ndim - 1)), n, o), new, state)


_update = jax.jit(_step, static_argnums=(0, 1, 2))


@partial(jax.jit, static_argnums=(0, 1, 2))
def _run(force, stop, filtered, nav, plan, theta, c, state, observations):
    def body(s, z):
        s = _step(force, stop, filtered, nav, plan, theta, c, s, z)
        return s, (s.mu, s.x[:, :2])

    state, (mu, p) = jax.lax.scan(body, state, jnp.swapaxes(observations, 0, 1))
    return GoalTrack(jnp.swapaxes(mu, 0, 1), jnp.swapaxes(p, 0, 1), state)


@partial(jax.jit, static_argnums=(0, 1, 2))
def _predict(force, stop, steps, nav, plan, theta, dt, state: GoalState):
    n, modes = state.mu.shape
    tile = lambda a: jnp.broadcast_to(a[:, None], (n, modes) + a.shape[1:])  # noqa: E731

    def mode_force(p, v, window, e_d):  # one mode: (N, 2), (N, 2), (N, 10, 2), (N, 2)
        return force(theta, p, v, window, e_d[:, None], nav.walls)[:, 0]

    def forces(window, v):  # every mode: windows (N, M, 10, 2), v (N, M, 2) -> (N, M, 2) m/s^2
        e_d = _directions(nav, plan, window[:, :modes - stop, -1], stop)
        return jax.vmap(mode_force, in_axes=1, out_axes=1)(window[:, :, -1], v, window, e_d)

    start = jnp.concatenate([state.window[:, :-1], state.x[:, None, :2]], axis=1)  # newest = merged estimate
    path = rollout_force(forces, tile(start), tile(state.x[:, 2:]), steps, dt)  # (N, M, steps, 2)
    ready = state.count >= WINDOW
    return GoalPaths(jnp.where(ready[:, None, None, None], path, jnp.nan), state.mu)


def goal_points(goals) -> np.ndarray:
    """Candidate goals as points: (K, 2) or per pedestrian (N, K, 2) m, or a sequence of scene Areas
    (their centroids)."""
    if len(goals) and all(isinstance(g, Area) for g in goals):
        goals = [g.centroid for g in goals]
    g = np.asarray(goals, dtype=np.float64)
    if g.ndim not in (2, 3) or g.shape[-1] != 2 or g.shape[-2] < 1 or not np.isfinite(g).all():
        raise InputError(f"goals must be finite (K, 2) or (N, K, 2) points in m or a list of Areas, got shape {g.shape}")
    return g


@dataclass(frozen=True, eq=False)
class GoalEstimator:
    """The GPB1 estimator for one scene, one set of candidate goals and one mode model.

    Build it with `make_estimator`. N is free unless the goals or the mode model are per pedestrian.
    """

    nav: Navigator
    plan: GoalPlan  # the goals' navigation plans, (K,) or (N, K)
    mode: ModeModel
    config: GoalConfig
    names: tuple[str, ...]  # mode names: goal_0 .. goal_{K-1} (or given), then "stop"
    size: int | None  # pedestrians the goals or the mode model are for (None: any number)
    transition: np.ndarray = field(repr=False)  # (M, M), rows = from
    _c: _Consts = field(repr=False)

    @property
    def modes(self) -> int:
        return len(self.names)

    def _check(self, n: int, what: str) -> None:
        if self.size is not None and n != self.size:
            raise InputError(f"{what}: this estimator is for {self.size} pedestrians, got {n}")

    def init(self, n: int) -> GoalState:
        """The empty state of n pedestrians (no observation yet; uniform probabilities)."""
        self._check(n, "init")
        M, zeros = self.modes, partial(jnp.zeros, dtype=jnp.float32)
        return GoalState(zeros((n, 4)), zeros((n, 4, 4)), jnp.full((n, M), 1.0 / M, jnp.float32), zeros((n, M)),
                         zeros((n, WINDOW, 2)), jnp.zeros((n,), jnp.int32))

    def _args(self):
        return (self.mode.force, self.config.stop_mode)

    def update(self, state: GoalState, z) -> GoalState:
        """Take one observation z (N, 2) m per pedestrian (non-finite rows: not observed)."""
        z = jnp.asarray(z, jnp.float32)
        self._check(state.x.shape[0], "update")
        if z.shape != (state.x.shape[0], 2):
            raise InputError(f"update: observation must have shape ({state.x.shape[0]}, 2), got {z.shape}")
        return _update(*self._args(), self.config.window == "filtered", self.nav, self.plan, self.mode.theta, self._c, state, z)

    def run(self, observations, state: GoalState | None = None) -> GoalTrack:
        """Take observations (N, T, 2) m at dt, one column per step (NaN: not observed, e.g. padding),
        from `state` (default: empty). Returns the probabilities after every observation."""
        obs = jnp.asarray(observations, jnp.float32)
        if obs.ndim != 3 or obs.shape[-1] != 2:
            raise InputError(f"run: observations must have shape (N, T, 2), got {obs.shape}")
        state = self.init(obs.shape[0]) if state is None else state
        self._check(state.x.shape[0], "run")
        if state.x.shape[0] != obs.shape[0]:
            raise InputError(f"run: observations are for {obs.shape[0]} pedestrians, the state for {state.x.shape[0]}")
        return _run(*self._args(), self.config.window == "filtered", self.nav, self.plan, self.mode.theta, self._c, state, obs)

    def predict(self, state: GoalState, steps: int = HORIZON) -> GoalPaths:
        """Each mode's open-loop trajectory over `steps` from the current estimate, with its probability.

        The force model drives the integrator of every rollout (sfmnn.predict.dynamics: v += a dt, then
        p += v dt) from the merged estimate (position and velocity), e_d following the path to the mode's
        goal (zero for "stop"); the window slides onto the predicted positions.
        """
        if not (isinstance(steps, int) and steps >= 1):
            raise InputError(f"predict: steps must be a whole number >= 1, got {steps}")
        self._check(state.x.shape[0], "predict")
        return _predict(*self._args(), steps, self.nav, self.plan, self.mode.theta, self._c.dt, state)


def make_estimator(
    nav: Navigator,
    goals,
    mode: ModeModel,
    config: GoalConfig = GoalConfig(),
    *,
    transition=None,
    names: tuple[str, ...] | None = None,
) -> GoalEstimator:
    """A goal estimator in the scene of navigator `nav` (scene.navigator()).

    goals: (K, 2) m shared, (N, K, 2) per pedestrian, or Areas. mode: net2_mode(model) or sfm_mode(...).
    transition: (M, M) Markov matrix, rows = from, M = K (+1 with config.stop_mode); default
    default_transition(M, config.switch). names: K goal names (default goal_0 ..).
    """
    g = goal_points(goals)
    K = g.shape[-2]
    names = tuple(names) if names is not None else tuple(f"goal_{k}" for k in range(K))
    if len(names) != K:
        raise InputError(f"names: expected {K} goal names, got {len(names)}")
    names = names + ((STOP,) if config.stop_mode else ())
    M = len(names)
    if M * config.floor >= 1:
        raise InputError(f"goal estimator: floor {config.floor} is too large for {M} modes")
    T = default_transition(M, config.switch) if transition is None else np.asarray(transition, np.float64)
    if T.shape != (M, M) or not (np.isfinite(T).all() and (T >= 0).all() and np.allclose(T.sum(1), 1, atol=1e-6)):
        raise InputError(f"transition must be a ({M}, {M}) matrix of probabilities whose rows (from) sum to 1")
    sizes = {n for n in (g.shape[0] if g.ndim == 3 else None, mode.size) if n is not None}
    if len(sizes) > 1:
        raise InputError(f"goals are for {g.shape[0]} pedestrians but the mode model for {mode.size}")
    plan = plan_goal(nav, jnp.asarray(g, jnp.float32))
    return GoalEstimator(nav, plan, mode, config, names, sizes.pop() if sizes else None, T, _consts(config, T))
