"""The prediction call for planners: numpy histories in, numpy trajectories out (issue 6).

    pred = Predictor.from_pretrained("net1").predict(positions, dt=0.1)     # positions (N, T, 2) m
    pred.positions                                                          # (N, H, 2) m, 0.1 .. 4.8 s

Every pedestrian's history is made into the network's input the same way: its valid samples
(finite x and y, finite time) sorted by time (of samples with equal time stamps the one given last
counts), shifted to its own last position (so 1e6 m coordinates keep float32 precision: the network
only ever sees metres around the pedestrian), and linearly resampled onto the model's 0.1 s grid
ending at its last sample; the last 10 grid samples are the window. Then one rule answers
(`Prediction.status`, checked in this order):

    "empty"   no valid sample: nothing is known, positions are 0 (meaningless: mask them out)
    "short"   one valid sample: stands still there
    "stale"   last sample more than `max_gap` s before the reference time: stands still there
    "still"   average speed over the window below `still_speed` m/s: stands still at its last
              position (a standing pedestrian's detection noise would otherwise be read as a
              walking direction)
    "padded"  less than the window's 0.9 s observed: the window is completed backwards at the
              average velocity of what was observed, then the network
    "ok"      the network's open-loop rollout from the window (rollout.py's dynamics)

The reference time t0 is the latest valid sample over all pedestrians; a pedestrian last seen
earlier (a dropped detection) is rolled out from its own last sample and read at the same absolute
times t0 + step .. t0 + H step as everyone else. Results are finite for every input the checks let
through; bad input raises InputError with one line naming what was wrong.

Networks: Net1 predicts from motion alone (no goals, no walls). Net2 needs candidate goals: it rolls
out once per goal with e_d along the shortest collision-free path through the walls (the navigator
is built once per distinct walls array and cached), and the GPB1 filter of sfmnn.goals, run over
the resampled history (at most `goal_history` s), gives each goal's probability; `positions` is then
the path to the most probable goal.

Speed: the rollout and the goal filter are compiled calls in component form (every quantity a
vector over pedestrians, which XLA's CPU backend fuses and vectorises ~20x better than arrays
with trailing axes of 2 or 4). They compile once per shape: the number of pedestrians is padded
up to a power of two (at least 8), so a control loop whose crowd changes size compiles at most
log2(N) times; the horizon (in 0.1 s steps), the number of goals and walls, and the length of the
history (with goals) are the other keys. `Predictor.warmup` compiles a shape ahead of time.
Measured: bench/predict.py, docs/benchmarks.md.
"""

from __future__ import annotations

import math
import numbers
from collections import OrderedDict
from dataclasses import dataclass
from functools import partial
from importlib import resources
from os import PathLike

import jax
import jax.numpy as jnp
import numpy as np

from sfmnn.errors import InputError
from sfmnn.features import STILL, WINDOW
from sfmnn.geometry import EPS, wall_components
from sfmnn.model import Model, load_model
from sfmnn.navigation import Navigator, build_navigator, desired_direction, plan_goal
from sfmnn.nets import NetSpec

STATUS = ("ok", "padded", "still", "short", "empty", "stale")
OK, PADDED, STILL_, SHORT, EMPTY, STALE = range(len(STATUS))
MIN_BUCKET = 8  # smallest padded number of pedestrians
MAX_HORIZON = 60.0  # s: longer horizons are refused (each distinct one compiles a new loop)
UNROLL = 8  # rollout steps per loop iteration (measured best of 1, 4, 8, 16, 48 on 2 cores)
NAV_CACHE = 8  # navigators kept: one per distinct walls array, one per set of nodes goals can use
PRETRAINED = "pretrained"  # package folder of the shipped models: <name>.safetensors


@dataclass(frozen=True, eq=False)
class Prediction:
    """What `Predictor.predict` returns (numpy, float64 positions in the input's frame).

    positions:  (N, H, 2) m at times t0 + times; with goals, the path to the most probable goal
    times:      (H,) s after t0: step, 2 step, .. H step
    t0:         s, the reference time in the input's time base (latest valid sample of anyone)
    status:     (N,) str, the rule that answered each pedestrian (module docstring): ok, padded,
                still, short, empty, stale
    goal_paths: (N, K, H, 2) m, one path per candidate goal (None without goals)
    goal_probs: (N, K), each row sums to 1 (None without goals); uniform (1/K) for the pedestrians
                that stand (still, short, empty, stale): they show no direction
    """

    positions: np.ndarray
    times: np.ndarray
    t0: float
    status: np.ndarray
    goal_paths: np.ndarray | None = None
    goal_probs: np.ndarray | None = None


@dataclass(frozen=True)
class _History:
    """Histories prepared for the network, per pedestrian (N rows)."""

    origin: np.ndarray  # (N, 2) float64 m, last valid position (0 for empty)
    window: np.ndarray  # (N, 10, 2) float32 m, relative to origin
    grid: np.ndarray | None  # (G, N, 2) float32 m relative to origin, NaN before the first sample
    lag: np.ndarray  # (N,) float64 s, t0 - own last sample time
    status: np.ndarray  # (N,) int8 codes into STATUS
    t0: float


def _bucket(n: int) -> int:
    return max(MIN_BUCKET, 1 << max(0, n - 1).bit_length())


def _fail(message: str):
    raise InputError(message)


# ---------------------------------------------------------------------------------------------
# Histories: validation, sorting, relative frame, resampling (numpy, float64)


def _sample_times(n: int, t: int, dt, times, model_dt: float) -> tuple[np.ndarray, bool]:
    """Time stamps (T,) shared or (N, T) per pedestrian, float64 s, and whether they are shared."""
    if dt is not None and times is not None:
        _fail("give either dt or times, not both")
    if times is None:
        dt = model_dt if dt is None else dt
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            _fail(f"dt must be a number of seconds, got {dt!r}")
        if not (math.isfinite(dt) and dt > 0):
            _fail(f"dt must be a finite number > 0 s, got {dt}")
        return np.arange(t, dtype=np.float64) * dt, True
    try:
        ts = np.asarray(times, dtype=np.float64)
    except (TypeError, ValueError):
        _fail("times must be numbers (seconds)")
    if ts.shape not in ((t,), (n, t)):
        _fail(f"times must have shape ({t},) or ({n}, {t}) to match positions, got {ts.shape}")
    if np.isinf(ts).any():
        where = np.argwhere(np.isinf(ts))[0].tolist()
        _fail(f"times must be finite (NaN marks a missing sample), found inf at index {where}")
    return ts, ts.ndim == 1


def _prepare(positions, dt, times, model_dt: float, grid_len: int, max_gap: float, still_speed: float) -> _History:
    """Validate and resample; see the module docstring for the rules."""
    try:
        pos = np.asarray(positions, dtype=np.float64)
    except (TypeError, ValueError):
        _fail("positions must be numbers: an (N, T, 2) array in m")
    if pos.ndim != 3 or pos.shape[2] != 2:
        hint = " (one pedestrian: positions[None])" if pos.ndim == 2 else ""
        _fail(f"positions must have shape (N, T, 2) in m, got {pos.shape}{hint}")
    n, t = pos.shape[:2]
    finite = bool(np.isfinite(pos).all())
    if not finite and np.isinf(pos).any():
        i, j, _ = np.argwhere(np.isinf(pos))[0]
        _fail(f"positions must be finite (NaN marks a missing sample), found inf at pedestrian {i}, sample {j}")
    ts, shared = _sample_times(n, t, dt, times, model_dt)
    g = max(WINDOW, grid_len)
    if finite and shared and n and t and (t < 2 or (np.diff(ts) > 0).all()) and np.isfinite(ts).all():
        return _prepare_regular(pos, ts, model_dt, g, grid_len > 0, max_gap, still_speed)
    valid = ~np.isnan(pos).any(axis=-1) & ~np.isnan(ts)
    # sort by time, invalid samples last; of equal time stamps keep the one given last
    tt = np.broadcast_to(ts, (n, t))
    order = np.argsort(np.where(valid, tt, np.inf), axis=1, kind="stable")
    tt, pos, valid = (np.take_along_axis(a, order if a.ndim == 2 else order[..., None], axis=1)
                      for a in (tt, pos, valid))
    dup = valid[:, :-1] & valid[:, 1:] & (tt[:, 1:] == tt[:, :-1])
    valid[:, :-1] &= ~dup
    order = np.argsort(np.where(valid, tt, np.inf), axis=1, kind="stable")
    tt, pos, valid = (np.take_along_axis(a, order if a.ndim == 2 else order[..., None], axis=1)
                      for a in (tt, pos, valid))
    count = valid.sum(axis=1)
    rows = np.arange(n)
    last = np.maximum(count - 1, 0)
    t_last = np.where(count > 0, tt[rows, last] if t else 0.0, -np.inf)
    origin = np.where(count[:, None] > 0, pos[rows, last] if t else 0.0, 0.0)
    t0 = float(t_last.max()) if n and (count > 0).any() else 0.0
    lag = np.where(count > 0, t0 - t_last, 0.0)
    window, grid = _resample(tt, pos, count, t_last, origin, model_dt, g)
    grid = grid.transpose(1, 0, 2)
    t_first = np.where(count > 0, tt[:, 0] if t else 0.0, 0.0)
    padded = t_last - t_first < (WINDOW - 1) * model_dt - 1e-9
    return _finish(origin, window, grid if grid_len > 0 else None, lag, padded, count, t0, model_dt,
                   max_gap, still_speed)


def _finish(origin, window, grid, lag, padded, count, t0, model_dt, max_gap, still_speed) -> _History:
    """Each pedestrian's rule (module docstring), and the arrays for the network."""
    n = origin.shape[0]
    speed = np.hypot(*(window[:, 0] - window[:, -1]).T) / ((WINDOW - 1) * model_dt)
    status = np.full(n, OK, np.int8)
    status[padded] = PADDED
    status[speed < still_speed] = STILL_
    status[lag > max_gap] = STALE
    status[count == 1] = SHORT
    status[count == 0] = EMPTY
    hold = status >= STILL_
    if hold.any():
        window = np.where(hold[:, None, None], 0.0, window)
        if grid is not None:
            grid = np.where(hold[None, :, None], np.nan, grid)
    return _History(origin, window.astype(np.float32), None if grid is None else grid.astype(np.float32),
                    lag, status, t0)


_MATRICES: OrderedDict = OrderedDict()


def _regular_matrices(ts: np.ndarray, model_dt: float, g: int):
    """Interpolation matrices for one increasing time base ts (T,): window (10, T), completed
    backwards at the average velocity, and grid (g, T), NaN rows before the first sample; plus
    whether the window needed completing. Cached per (ts, dt, g)."""
    key = (ts.tobytes(), model_dt, g)
    if key in _MATRICES:
        return _MATRICES[key]
    t = len(ts)
    q = ts[-1] + (np.arange(g) - (g - 1)) * model_dt
    right = np.clip(np.searchsorted(ts, q, side="right"), 1, max(t - 1, 1))
    left = right - 1 if t > 1 else np.zeros(g, int)
    right = np.minimum(right, t - 1)
    span = ts[right] - ts[left]
    w = np.where(span > 0, (q - ts[left]) / np.where(span > 0, span, 1.0), 0.0)
    M = np.zeros((g, t))
    M[np.arange(g), left] += 1 - w
    M[np.arange(g), right] += w
    before = q < ts[0] - 1e-9
    Mw = M[-WINDOW:].copy()
    if before[-WINDOW:].any():  # straight line through the first and last sample
        total = ts[-1] - ts[0]
        f = (q[-WINDOW:] - ts[0]) / total if total > 0 else np.zeros(WINDOW)
        rows = before[-WINDOW:]
        Mw[rows] = 0.0
        Mw[rows, 0] = 1 - f[rows]
        Mw[rows, -1] += f[rows]
    M[before] = np.nan
    entry = (Mw, M, bool(before[-WINDOW:].any()))
    _MATRICES[key] = entry
    if len(_MATRICES) > 32:
        _MATRICES.popitem(last=False)
    return entry


def _prepare_regular(pos, ts, model_dt, g, need_grid, max_gap, still_speed) -> _History:
    """_prepare's common case: one increasing time base, no sample missing (a matrix product)."""
    n, t = pos.shape[:2]
    Mw, Mg, padded = _regular_matrices(ts, model_dt, g)
    origin = pos[:, -1]
    rel = (pos - origin[:, None]).transpose(1, 0, 2).reshape(t, 2 * n)  # one GEMM for all rows
    window = (Mw @ rel).reshape(WINDOW, n, 2).transpose(1, 0, 2)
    grid = (Mg @ rel).reshape(g, n, 2) if need_grid else None
    count = np.full(n, t)
    return _finish(origin, window, grid, np.zeros(n), np.full(n, padded and t > 1), count, float(ts[-1]),
                   model_dt, max_gap, still_speed)


def _resample(tt, pos, count, t_last, origin, model_dt: float, g: int):
    """Linear interpolation of each row's valid samples (sorted, first count[i] columns) at
    t_last - (g - 1 - j) model_dt, j = 0 .. g-1, relative to origin. Returns the window
    (N, 10, 2), completed backwards at the average velocity where the history is shorter, and the
    grid (N, g, 2) with NaN before the first sample."""
    n, t = pos.shape[:2]
    offsets = (np.arange(g) - (g - 1)) * model_dt  # (g,) s, <= 0
    if n == 0 or t == 0:
        return np.zeros((n, WINDOW, 2)), np.full((n, g, 2), np.nan)
    rel_t = np.where(np.arange(t) < count[:, None], tt - t_last[:, None], np.inf)  # (N, T), <= 0 valid
    rel_p = pos - origin[:, None]
    span = float(np.nanmax(np.where(np.isfinite(rel_t), -rel_t, 0.0), initial=0.0))
    big = 2.0 * (span + g * model_dt + 1.0)
    band = np.arange(n)[:, None] * big
    key = (np.where(np.isfinite(rel_t), rel_t, big / 2) + band).ravel()  # globally increasing
    q = offsets[None] + band  # (N, g)
    c = np.searchsorted(key, q.ravel(), side="right").reshape(n, g) - np.arange(n)[:, None] * t
    c = np.minimum(c, count[:, None])  # samples with time <= query
    left = np.clip(c - 1, 0, t - 1)
    right = np.clip(np.minimum(c, count[:, None] - 1), 0, t - 1)
    tl, tr = np.take_along_axis(rel_t, left, 1), np.take_along_axis(rel_t, right, 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        span_lr = tr - tl
        w = np.where((right > left) & np.isfinite(span_lr) & (span_lr > 0), (offsets[None] - tl) / span_lr, 0.0)
    pl = np.take_along_axis(rel_p, left[..., None], 1)
    pr = np.take_along_axis(rel_p, right[..., None], 1)
    grid = pl + w[..., None] * (pr - pl)
    before = c < 1  # query earlier than the first sample
    grid = np.where(before[..., None] | (count[:, None, None] == 0), np.nan, grid)
    window = grid[:, -WINDOW:]
    # complete a short window backwards at the average velocity over the observed span
    first_t = np.where(count > 0, rel_t[:, 0], 0.0)
    first_p = np.where(count[:, None] > 0, rel_p[:, 0], 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        v = np.where((count > 1)[:, None], -first_p / np.where(first_t < 0, -first_t, 1.0)[:, None], 0.0)
    extra = first_p[:, None] + (offsets[-WINDOW:][None, :, None] - first_t[:, None, None]) * v[:, None]
    window = np.where(np.isnan(window), extra, window)
    window = np.nan_to_num(window, nan=0.0, posinf=0.0, neginf=0.0)
    return window, grid


# ---------------------------------------------------------------------------------------------
# The compiled rollout (component form: pedestrians on the last axis)


def _safe_len(dx, dy):
    n2 = dx * dx + dy * dy
    moving = n2 > STILL * STILL
    return jnp.sqrt(jnp.where(moving, n2, 1.0)) * moving, moving


def _net_terms(params, X, Y, D):
    """Speed term s and velocity term (ux, uy) of Net1/Net2 from a window given as lists of 10
    (R,) arrays per axis and its 9 step lengths D, written as explicit sums so that XLA fuses the
    step into a few loops."""
    W_v, w_vs, W_V = params["W_v"], params["w_vs"], params["W_V"]
    s = 0.0
    for j in range(W_v.shape[1]):
        h = W_v[0, j] * D[0]
        for i in range(1, WINDOW - 1):
            h = h + W_v[i, j] * D[i]
        s = s + w_vs[j] * jax.nn.sigmoid(h)
    vx, vy = W_V[0, 0] * (X[0] - X[0]), W_V[0, 1] * (Y[0] - Y[0])
    for i in range(1, WINDOW):
        vx, vy = vx + W_V[i, 0] * (X[i] - X[0]), vy + W_V[i, 1] * (Y[i] - Y[0])
    scale = jnp.exp(params["w_Vs"])
    return s, jnp.tanh(vx) * scale[0], jnp.tanh(vy) * scale[1]


def _wall_push(spec: NetSpec, params, p, walls):
    """nets.wall_term at points p (R, 2) m against walls (W, 2, 2): (R,) x 2."""
    d, nx, ny = wall_components(p, walls)
    if spec.wall_form == "closest":
        k = jnp.argmin(d, axis=-1)[:, None]
        d, nx, ny = (jnp.take_along_axis(a, k, axis=-1) for a in (d, nx, ny))
    strength = jnp.exp(params["w_A"] - d / jnp.exp(params["w_B"]))
    return jnp.sum(strength * nx, -1) * params["w_fs"][0], jnp.sum(strength * ny, -1) * params["w_fs"][1]


@partial(jax.jit, static_argnames=("spec", "steps", "modes"))
def _rollout(spec: NetSpec, params, window, goal, off, nav, plan, accel_scale, dt, steps: int, modes: int):
    """Positions (steps, 2, B * modes) (pedestrian-major, then mode) relative to each window's
    last sample; rollout.py's dynamics.

    window (B, 10, 2) m relative; goal (B, K, 2) m relative (modes = K) or None (modes = 1);
    off (B, 2) m: origin in the navigator's frame; nav, plan: Navigator and GoalPlan (B, K) or None.
    The window is carried as lists of 10 (R,) arrays per axis and its 9 step lengths: each step
    adds one step length instead of recomputing nine, and the loop body fuses into a few loops
    (measured 25% faster than (10, R) arrays shifted by concatenation).
    """
    Xw = jnp.repeat(window[..., 0].T, modes, axis=1)  # (10, R), R = B * modes, pedestrian-major
    Yw = jnp.repeat(window[..., 1].T, modes, axis=1)
    X, Y = [Xw[i] for i in range(WINDOW)], [Yw[i] for i in range(WINDOW)]
    D = [_safe_len(X[i + 1] - X[i], Y[i + 1] - Y[i])[0] for i in range(WINDOW - 1)]
    vx, vy = (X[-1] - X[-2]) / dt, (Y[-1] - Y[-2]) / dt
    if goal is not None:
        gx, gy = goal[..., 0].reshape(-1), goal[..., 1].reshape(-1)
    if nav is not None:
        ox, oy = jnp.repeat(off[:, 0], modes), jnp.repeat(off[:, 1], modes)
        flat_plan = jax.tree_util.tree_map(lambda a: a.reshape((a.shape[0] * a.shape[1],) + a.shape[2:]), plan)  # (B, K, M): M may be 0

    def step(carry, _):
        X, Y, D, vx, vy = carry
        s, ux, uy = _net_terms(params, X, Y, D)
        px0, py0 = X[-1], Y[-1]
        if nav is not None:
            here = jnp.stack([px0 + ox, py0 + oy], axis=-1)
        if goal is None:  # Net1: e_d = dp1 / |dp1|
            dx, dy = X[-1] - X[-2], Y[-1] - Y[-2]
            norm, moving = _safe_len(dx, dy)
            inv = jnp.where(moving, 1.0 / jnp.where(moving, norm, 1.0), 0.0)
            ex, ey = dx * inv, dy * inv
        elif nav is None:  # open space: straight at the goal, zero at it
            dx, dy = gx - px0, gy - py0
            norm = jnp.sqrt(dx * dx + dy * dy)
            inv = jnp.where(norm > EPS, 1.0 / jnp.maximum(norm, EPS), 0.0)
            ex, ey = dx * inv, dy * inv
        else:
            e = desired_direction(nav, here, flat_plan)
            ex, ey = e[:, 0], e[:, 1]
        ax, ay = s * ex - ux, s * ey - uy
        if spec.kind == "net2" and nav is not None and nav.walls.shape[0]:
            wx, wy = _wall_push(spec, params, here, nav.walls)
            ax, ay = ax + wx, ay + wy
        vx, vy = vx + ax * accel_scale * dt, vy + ay * accel_scale * dt
        px, py = px0 + vx * dt, py0 + vy * dt
        d_new = _safe_len(px - px0, py - py0)[0]
        return (X[1:] + [px], Y[1:] + [py], D[1:] + [d_new], vx, vy), jnp.stack([px, py])

    _, path = jax.lax.scan(step, (X, Y, D, vx, vy), None, length=steps, unroll=_unroll(steps))
    return path


def _unroll(steps: int) -> int:
    """The largest divisor of steps up to UNROLL: a remainder (steps = 10 with unroll 8) made XLA
    compile for 14 s instead of 1 s."""
    return next(u for u in range(min(UNROLL, steps), 0, -1) if steps % u == 0)


# ---------------------------------------------------------------------------------------------


def _check_walls(walls) -> np.ndarray | None:
    if walls is None:
        return None
    try:
        w = np.asarray(walls, dtype=np.float64)
    except (TypeError, ValueError):
        _fail("walls must be numbers: a (W, 2, 2) array of segment end points in m")
    if w.size == 0:
        return None
    if w.ndim != 3 or w.shape[1:] != (2, 2):
        _fail(f"walls must have shape (W, 2, 2) (segment start and end points, m), got {w.shape}")
    if not np.isfinite(w).all():
        _fail(f"walls must be finite, segment {int(np.argwhere(~np.isfinite(w))[0][0])} is not")
    return w


def _check_goals(goals, n: int) -> np.ndarray | None:
    if goals is None:
        return None
    try:
        g = np.asarray(goals, dtype=np.float64)
    except (TypeError, ValueError):
        _fail("goals must be numbers: (K, 2) or (N, K, 2) points in m")
    if g.ndim == 2 and g.shape[1] == 2 and g.shape[0] >= 1:
        g = np.broadcast_to(g, (n, g.shape[0], 2))
    elif not (g.ndim == 3 and g.shape[0] == n and g.shape[2] == 2 and g.shape[1] >= 1):
        _fail(f"goals must have shape (K, 2) or ({n}, K, 2) with K >= 1, in m; got {g.shape}")
    if not np.isfinite(g).all():
        _fail("goals must be finite")
    return g


class Predictor:
    """Predicts pedestrians' next seconds with a trained Net1 or Net2 (see the module docstring).

    model: a sfmnn.model.Model. still_speed: m/s below which a pedestrian counts as standing.
    max_gap: s; a pedestrian last seen longer ago than this before the reference time stands still.
    goal_history: s of resampled history the goal filter runs over (Net2 with goals; longer
    histories are cut, which bounds the cost). goal_config: sfmnn.goals.GoalConfig for the filter
    (None: its defaults at the model's dt).
    """

    def __init__(self, model: Model, *, still_speed: float = 0.2, max_gap: float = 2.0,
                 goal_history: float = 3.2, goal_config=None):
        if not isinstance(model, Model):
            _fail(f"Predictor needs a sfmnn.model.Model, got {type(model).__name__}")
        for name, value in (("still_speed", still_speed), ("max_gap", max_gap), ("goal_history", goal_history)):
            if not (isinstance(value, numbers.Real) and math.isfinite(value) and value >= 0):
                _fail(f"{name} must be a finite number >= 0, got {value!r}")
        self.model = model
        self.spec = model.spec
        self.dt = float(model.context.get("dt", 0.1))
        self.still_speed = float(still_speed)
        self.max_gap = float(max_gap)
        self.goal_steps = int(round(goal_history / self.dt)) + 1
        self._params = {k: jnp.asarray(v, jnp.float32) for k, v in model.params.items()}
        self._scale = jnp.float32(1.0 if model.config.target == "accel" else 1.0 / float(model.context["mass_ref"]))
        self._dt = jnp.float32(self.dt)
        self._goal_config = goal_config
        self._navs: OrderedDict = OrderedDict()
        self._consts: dict = {}

    # -- loading --------------------------------------------------------------------------------

    @classmethod
    def from_file(cls, path: str | PathLike, **options) -> "Predictor":
        """A predictor for the model file at path (DataFileError if it cannot be read)."""
        return cls(load_model(path), **options)

    @classmethod
    def from_pretrained(cls, name: str, **options) -> "Predictor":
        """A predictor for a model shipped with sfmnn ("net1", "net2"; see `pretrained_names`)."""
        names = pretrained_names()
        if name not in names:
            shipped = ", ".join(names) if names else "none (this installation ships no models)"
            _fail(f"unknown pretrained model {name!r}; available: {shipped}")
        with resources.as_file(resources.files("sfmnn") / PRETRAINED / f"{name}.safetensors") as path:
            return cls.from_file(path, **options)

    @property
    def kind(self) -> str:
        """"net1" or "net2"."""
        return self.spec.kind

    # -- prediction -----------------------------------------------------------------------------

    def predict(self, positions, *, dt: float | None = None, times=None, walls=None, goals=None,
                horizon: float = 4.8, step: float = 0.1) -> Prediction:
        """Predict every pedestrian's positions over the horizon.

        positions: (N, T, 2) m, oldest sample first, NaN for a missing sample.
        dt: s between samples (default: the model's 0.1 s), or times: (T,) or (N, T) s time stamps
        (NaN: missing; any order, duplicates allowed: the one given last counts).
        walls: (W, 2, 2) m wall segments (Net2 only). goals: (K, 2) m candidate goals shared by all,
        or (N, K, 2) per pedestrian (Net2 only; required for Net2).
        horizon, step: s; predictions at t0 + step, .., t0 + H step, H = floor(horizon / step).
        Returns a Prediction; see the module docstring for the rules that answer each pedestrian.
        """
        H, steps, every = self._times(horizon, step)
        walls = _check_walls(walls)
        if self.kind == "net1" and walls is not None:
            _fail("net1 predicts from motion alone and has no wall input: pass walls=None or use a net2 model")
        if self.kind == "net1" and goals is not None:
            _fail("net1 predicts from motion alone and takes no goals: use a net2 model for per-goal predictions")
        if self.kind == "net2" and goals is None:
            _fail("a net2 model needs candidate goals (goals=(K, 2) points in m); for motion alone use net1")
        grid_len = self.goal_steps if goals is not None else 0
        hist = _prepare(positions, dt, times, self.dt, grid_len, self.max_gap, self.still_speed)
        n = hist.origin.shape[0]
        g = _check_goals(goals, n)
        times_out = np.round(step * np.arange(1, H + 1), 9)
        if n == 0:
            k = 0 if g is None else g.shape[1]
            empty = np.zeros((0, H, 2))
            return Prediction(empty, times_out, hist.t0, np.zeros(0, "<U6"),
                              None if g is None else np.zeros((0, k, H, 2)), None if g is None else np.zeros((0, k)))
        b = _bucket(n)
        lag_steps = _lag_bucket(hist.lag, hist.status, self.dt)
        scene = None if g is None or walls is None else self._plan(walls, g, b)
        launched = self._launch(hist, g, scene, b, steps + lag_steps)
        mu = None if g is None else _filter_probabilities(self, hist, g, walls, b, scene=scene)
        out = np.asarray(launched)  # (S, 2, B * M)
        m = 1 if g is None else g.shape[1]
        out = out.reshape(out.shape[0], 2, b, m)[:, :, :n]
        if every and not (hist.lag[hist.status < STILL_] > 1e-9).any():  # the common case
            paths = out[every - 1 :: every][:H].astype(np.float64)  # (H, 2, N, M)
            paths += hist.origin.T[None, :, :, None]  # adding in this layout is 2x faster
            paths = paths.transpose(2, 3, 0, 1)  # (N, M, H, 2), a view
        else:
            rel = _read_out(out.transpose(2, 3, 0, 1), hist.lag, self.dt, step, H)
            paths = np.add(hist.origin[:, None, None], rel, dtype=np.float64)  # (N, M, H, 2)
        hold = hist.status >= STILL_
        if hold.any():
            paths[hold] = hist.origin[hold][:, None, None]
            paths[hist.status == EMPTY] = 0.0
        status = np.asarray(STATUS)[hist.status]
        if g is None:
            return Prediction(paths[:, 0], times_out, hist.t0, status)
        probs = np.array(mu, dtype=np.float64).T[:n]
        k = g.shape[1]
        uniform = hold | ~np.isfinite(probs).all(axis=1)
        probs[uniform] = 1.0 / k
        probs /= probs.sum(axis=1, keepdims=True)
        best = np.argmax(probs, axis=1)
        return Prediction(paths[np.arange(n), best], times_out, hist.t0, status, paths, probs)

    def warmup(self, n: int, *, goals: int = 0, walls=None, horizon: float = 4.8, step: float = 0.1,
               history: int = 10, dt: float | None = None) -> None:
        """Compile the bucket of n pedestrians (with `goals` candidate goals, the given walls, the
        horizon and step, and `history` samples at dt) so that the first real call is fast."""
        dt = self.dt if dt is None else dt
        k = np.arange(history)[None, :, None] * dt
        pos = np.concatenate([k * 1.0, k * 0.5], axis=-1).repeat(max(n, 1), 0)
        gs = None if goals == 0 else np.stack([np.linspace(5, 6, goals), np.full(goals, 5.0)], -1)
        self.predict(pos, dt=dt, walls=walls, goals=gs, horizon=horizon, step=step)

    # -- internals ------------------------------------------------------------------------------

    def _times(self, horizon, step) -> tuple[int, int, int]:
        for name, value in (("horizon", horizon), ("step", step)):
            if not (isinstance(value, numbers.Real) and math.isfinite(value) and value > 0):
                _fail(f"{name} must be a finite number > 0 s, got {value!r}")
        if horizon > MAX_HORIZON:
            _fail(f"horizon must be at most {MAX_HORIZON} s, got {horizon}")
        H = int(math.floor(horizon / step + 1e-6))
        if H < 1:
            _fail(f"step {step} s is longer than the horizon {horizon} s")
        steps = int(math.ceil(H * step / self.dt - 1e-6))
        ratio = step / self.dt
        every = int(round(ratio)) if abs(ratio - round(ratio)) < 1e-6 else 0  # 0: interpolate
        return H, steps, every

    def _scene(self, walls: np.ndarray | None):
        """(origin o of the navigator's frame (2,) float64, Navigator) for walls, cached."""
        if walls is None:
            key = b""
        else:
            key = walls.tobytes() + str(walls.shape).encode()
        if key in self._navs:
            self._navs.move_to_end(key)
            return self._navs[key]
        if walls is None:
            entry = (np.zeros(2), build_navigator(np.zeros((0, 2, 2))))
        else:
            o = (walls.reshape(-1, 2).min(0) + walls.reshape(-1, 2).max(0)) / 2
            entry = (o, build_navigator(walls - o))
        self._navs[key] = entry
        if len(self._navs) > NAV_CACHE:
            self._navs.popitem(last=False)
        return entry

    def _launch(self, hist: _History, g, scene, b: int, steps: int):
        """Dispatch the rollout of the padded batch; returns the (not yet finished) jax array
        (B, M, steps, 2) m relative to each pedestrian's last position. scene: `_plan`'s answer
        for walls (None: open space)."""
        n = hist.origin.shape[0]
        window = np.zeros((b, WINDOW, 2), np.float32)
        window[:n] = hist.window
        if g is None:
            return _rollout(self.spec, self._params, window, None, None, None, None, self._scale, self._dt, steps, 1)
        k = g.shape[1]
        goal = np.zeros((b, k, 2), np.float32)
        if scene is None:  # each pedestrian's own frame
            goal[:n] = g - hist.origin[:, None]
            return _rollout(self.spec, self._params, window, goal, None, None, None, self._scale, self._dt, steps, k)
        o, nav, plan = scene
        off = np.zeros((b, 2), np.float32)
        off[:n] = hist.origin - o
        return _rollout(self.spec, self._params, window, goal, off, nav, plan, self._scale, self._dt, steps, k)

    def _plan(self, walls: np.ndarray, g: np.ndarray, b: int):
        """(origin o (2,) float64, Navigator, GoalPlan (B, K)) for walls and goals g (N, K, 2) m in the
        input's frame. The navigator keeps only the nodes from which some goal can be reached: the
        others have no finite path cost to any of them, so dropping them changes no direction, and
        queries over walls are as cheap as the scene's reachable part (cached per set of nodes)."""
        o, nav = self._scene(walls)
        n, k = g.shape[:2]
        goal = np.zeros((b, k, 2), np.float32)
        goal[:n] = g - o
        plan = plan_goal(nav, jnp.asarray(goal))
        if nav.nodes.shape[0] == 0:
            return o, nav, plan
        keep = np.isfinite(np.asarray(plan.via)[:n]).any(axis=(0, 1))
        if keep.all():
            return o, nav, plan
        key = (walls.tobytes() + str(walls.shape).encode(), keep.tobytes())
        if key not in self._navs:
            i = np.flatnonzero(keep)
            self._navs[key] = (o, Navigator(nav.walls, nav.nodes[i], nav.node_dist[i][:, i], nav.node_wall[i], nav.clearance))
            if len(self._navs) > NAV_CACHE:
                self._navs.popitem(last=False)
        self._navs.move_to_end(key)
        return *self._navs[key], plan._replace(via=plan.via[..., keep])


def _lag_bucket(lag: np.ndarray, status: np.ndarray, dt: float) -> int:
    """Extra rollout steps that cover the largest lag of a predicted pedestrian (power of two)."""
    live = status < STILL_
    if not live.any():
        return 0
    need = int(math.ceil(float(lag[live].max()) / dt - 1e-6))
    return 0 if need <= 0 else 1 << (need - 1).bit_length()


def _read_out(rel: np.ndarray, lag: np.ndarray, dt: float, step: float, H: int) -> np.ndarray:
    """Positions at lag + step .. lag + H step, linearly from a rollout at dt (rel (N, M, S, 2),
    the positions at dt .. S dt after each pedestrian's last sample)."""
    n, m, s = rel.shape[:3]
    full = np.concatenate([np.zeros((n, m, 1, 2), rel.dtype), rel], axis=2).astype(np.float64)
    u = np.clip((lag[:, None] + step * np.arange(1, H + 1)[None]) / dt, 0.0, s)  # (N, H)
    left = np.minimum(np.floor(u + 1e-9).astype(int), s - 1)
    w = np.clip(u - left, 0.0, 1.0)[:, None, :, None]
    idx = np.broadcast_to(left[:, None, :, None], (n, m, H, 2))
    a = np.take_along_axis(full, idx, axis=2)
    c = np.take_along_axis(full, idx + 1, axis=2)
    return a + w * (c - a)


def _filter_probabilities(pred: Predictor, hist: _History, g: np.ndarray, walls, b: int, engine: str = "fast",
                          scene=None):
    """Goal probabilities (K, B) (a jax array, maybe still computing) after the GPB1 filter of
    sfmnn.goals has run over each pedestrian's resampled history (the grid; NaN = not observed)
    with Net2 as the mode model.

    engine "fast": `_gpb1`, the same equations in component form (about 30x faster for 1000
    pedestrians; tests/test_predictor.py checks it against sfmnn.goals); "goals": sfmnn.goals itself.
    scene: `Predictor._plan`'s answer for these walls and goals, if already known.
    """
    from sfmnn import goals as goals_mod

    n, k = g.shape[:2]
    cfg = pred._goal_config or goals_mod.GoalConfig(dt=pred.dt)
    if cfg.stop_mode:
        _fail("Predictor does not use the goal filter's stop mode: pass a GoalConfig with stop_mode=False")
    grid = hist.grid  # (G, N, 2) relative to origin
    missing = np.isnan(grid[..., 0])  # (G, N)
    lead = int(np.argmin(missing.all(axis=1))) if not missing.all() else grid.shape[0] - 1
    grid, missing = grid[lead:], missing[lead:]  # steps where nobody is observed change nothing
    G = grid.shape[0]
    obs = np.zeros((G, 2, b), np.float32)  # padding rows: observed standing at 0 (dropped later)
    goal = np.zeros((b, k, 2), np.float32)
    if walls is None:  # each pedestrian's own frame: goals per pedestrian
        o, nav = pred._scene(None)
        obs[:, :, :n] = grid.transpose(0, 2, 1)
        goal[:n] = g - hist.origin[:, None]
    else:  # the navigator's frame
        o, nav, plan = scene or pred._plan(walls, g, b)
        obs[:, :, :n] = (grid + (hist.origin - o)[None]).transpose(0, 2, 1)
        goal[:n] = g - o
    if engine == "goals":
        mode = goals_mod.net2_mode(pred.model)
        est = goals_mod.make_estimator(nav, goal, mode, cfg)
        return est.run(obs.transpose(2, 0, 1)).state.mu.T
    if walls is None:  # open space: straight at the goals
        plan = None
    consts = pred._consts.get((cfg, k)) or pred._consts.setdefault((cfg, k), _filter_consts(cfg, k))
    warm_linear = G > WINDOW and not missing[:WINDOW].any()
    if G == WINDOW + 1:  # one step after the warm-up: as a one-step scan XLA ran it 4x slower than two
        obs = np.concatenate([obs, np.full((1, 2, b), np.nan, np.float32)])  # NaN: not observed
    return _gpb1(pred.spec, cfg.window == "filtered", warm_linear, pred._params, pred._scale, obs,
                 goal if walls is None else None, nav if walls is not None else None, plan, consts)


def _filter_consts(cfg, k: int) -> dict:
    """The filter's constants (goals.py's, in this module's layout), and the warm-up as a linear map."""
    from sfmnn.goals import default_transition

    dt = cfg.dt
    g = np.array([[dt * dt / 2], [dt]])
    q = g @ g.T  # per axis
    window, position, velocity, cov = _warmup_map(cfg.obs_noise**2, cfg.warmup_accel_noise**2 * q, cfg.obs_noise**2,
                                                  cfg.initial_speed**2, dt, cfg.window == "filtered")
    f32 = partial(jnp.asarray, dtype=jnp.float32)
    return {"q": f32(cfg.accel_noise**2 * q), "q_warm": f32(cfg.warmup_accel_noise**2 * q),
            "r": f32(cfg.obs_noise**2), "p0": f32([cfg.obs_noise**2, cfg.initial_speed**2]),
            "T": f32(default_transition(k, cfg.switch)), "floor": f32(cfg.floor), "dt": f32(dt),
            "warm_window": f32(window), "warm_position": f32(position), "warm_velocity": f32(velocity),
            "warm_cov": f32(cov)}


def _warmup_map(p0: float, q: np.ndarray, r: float, v0: float, dt: float, filtered: bool):
    """The first 10 steps of the filter for a pedestrian observed at every one of them, as a linear
    map of its 10 observations z (per axis): the Kalman gains of a linear filter do not depend on the
    data. Returns window (10, 10) (the force model's window = window @ z: the filtered positions, or
    the observations), position and velocity (10,) (the estimate after the 10th: p = position @ z)
    and the covariance (pp, pv, vv) then, all float64; the same recursion as `_gpb1`'s warm_step."""
    p, v = np.eye(WINDOW)[0], np.zeros(WINDOW)
    pp, pv, vv = p0, 0.0, v0
    rows = [p]
    for t in range(1, WINDOW):
        a, b, c = pp + 2 * dt * pv + dt * dt * vv + q[0, 0], pv + dt * vv + q[0, 1], vv + q[1, 1]
        kp, kv = a / (a + r), b / (a + r)
        nu = np.eye(WINDOW)[t] - (p + v * dt)
        p, v = p + v * dt + kp * nu, v + kv * nu
        pp, pv, vv = a - kp * a, b - kp * b, c - kv * b
        rows.append(p)
    window = np.stack(rows) if filtered else np.eye(WINDOW)
    return window, p, v, np.array([pp, pv, vv])


@partial(jax.jit, static_argnames=("spec", "filtered", "warm_linear"))
def _gpb1(spec: NetSpec, filtered: bool, warm_linear: bool, params, accel_scale, obs, goal, nav, plan, c):
    """sfmnn.goals' GPB1 filter (goals._step: the same model) written per pedestrian component:
    every quantity is a (B,) array (the covariance as its 10 distinct entries).

    The modes share F, Q, H and R, so they share S, the gain K and the updated covariance P_upd and
    differ only by their control input a_j: x_j = F x + G a_j + K (nu_0 - h a_j), with nu_0 = z - H F x
    and h = dt^2/2. Hence the merge in closed form (mu sums to 1): x = F x + G a + K (nu_0 - h a),
    a = sum_j mu_j a_j, and P = P_upd + C A C', C = G - h K (4, 2), A = sum_j mu_j (a_j - a)(a_j - a)'.
    Equal to goals.py's per-mode sums in exact arithmetic (goals.py: Joseph form; here P - K H P), and
    about 3x fewer operations: XLA's CPU backend recomputes shared cheap subexpressions in every
    output's fused loop, so the step's cost is set by how much each output depends on.
    obs (G, 2, B) m; goal (B, K, 2) m in the same frame, or nav and plan (B, K) for walls.
    warm_linear: every pedestrian is observed at each of the first 10 steps, so the warm-up is the
    fixed linear map of `_warmup_map` (one small product instead of 10 filter steps).
    Returns the mode probabilities (K, B) after the last observation."""
    _, _, b = obs.shape
    k = c["T"].shape[0]
    dt, r, h = c["dt"], c["r"], c["dt"] * c["dt"] / 2
    pairs = [(i, j) for i in range(4) for j in range(i, 4)]

    def accelerations(x, X, Y, D, active):
        """Each mode's force per unit mass [(ax, ay)] * K at the merged position."""
        s, ux, uy = _net_terms(params, X, Y, D)
        if nav is None:
            e = []
            for m in range(k):
                dx, dy = goal[:, m, 0] - x[0], goal[:, m, 1] - x[1]
                norm = jnp.sqrt(dx * dx + dy * dy)
                inv = jnp.where(norm > EPS, 1.0 / jnp.maximum(norm, EPS), 0.0)
                e.append((dx * inv, dy * inv))
        else:
            ed = desired_direction(nav, jnp.stack([x[0], x[1]], -1)[:, None], plan)  # (B, K, 2)
            e = [(ed[:, m, 0], ed[:, m, 1]) for m in range(k)]
            if nav.walls.shape[0]:
                wx, wy = _wall_push(spec, params, jnp.stack([X[-1], Y[-1]], -1), nav.walls)
                ux, uy = ux - wx, uy - wy
        return [(jnp.where(active, (s * ex - ux) * accel_scale, 0.0),
                 jnp.where(active, (s * ey - uy) * accel_scale, 0.0)) for ex, ey in e]

    def window_push(X, Y, D, n0, n1, first):
        """The window after appending (n0, n1); a pedestrian's first sample fills it."""
        d_new = jnp.where(first, 0.0, _safe_len(n0 - X[-1], n1 - Y[-1])[0])
        X_new = [jnp.where(first, n0, a0) for a0 in X[1:] + [n0]]
        Y_new = [jnp.where(first, n1, a0) for a0 in Y[1:] + [n1]]
        return X_new, Y_new, [jnp.where(first, 0.0, a0) for a0 in D[1:]] + [d_new]

    def warm_step(state, z):
        """One of the first 10 observations: nobody has a window yet, so every mode has a = 0 and
        the filter is goals.py's constant-velocity Kalman filter with the warm-up noise. P0, Q and R
        are isotropic, so both axes share one covariance [[pp, pv], [pv, vv]] (3 entries, not 10)."""
        x, (pp, pv, vv), X, Y, D, count = state
        seen = jnp.isfinite(z[0]) & jnp.isfinite(z[1])
        Pp_pp = pp + 2 * dt * pv + dt * dt * vv + c["q_warm"][0, 0]
        Pp_pv = pv + dt * vv + c["q_warm"][0, 1]
        Pp_vv = vv + c["q_warm"][1, 1]
        Kp, Kv = Pp_pp / (Pp_pp + r), Pp_pv / (Pp_pp + r)
        x_new = []
        for ax in range(2):
            nu = z[ax] - (x[ax] + x[ax + 2] * dt)
            x_new += [x[ax] + x[ax + 2] * dt + Kp * nu, x[ax + 2] + Kv * nu]
        x_new = [x_new[0], x_new[2], x_new[1], x_new[3]]
        P_new = (Pp_pp - Kp * Pp_pp, Pp_pv - Kp * Pp_pv, Pp_vv - Kv * Pp_pv)
        first = count == 0
        zero = jnp.zeros_like(z[0])
        x_new = [jnp.where(first, a0, xn) for a0, xn in zip((z[0], z[1], zero, zero), x_new)]
        P_new = tuple(jnp.where(first, p0, pn) for p0, pn in zip((c["p0"][0], 0.0, c["p0"][1]), P_new))
        n0, n1 = (x_new[0], x_new[1]) if filtered else (z[0], z[1])
        new = (x_new, P_new, *window_push(X, Y, D, n0, n1, first), count + 1)
        return jax.tree_util.tree_map(lambda n_, o: jnp.where(seen, n_, o), new, state), None

    def step(state, z):
        """One observation from the 11th on (pedestrians first seen later still warm up here)."""
        x, P, mu, X, Y, D, count = state  # lists: 4, dict of 10, K, 10, 10, 9 arrays (B,); count (B,)
        seen = jnp.isfinite(z[0]) & jnp.isfinite(z[1])
        z0, z1 = jnp.where(seen, z[0], x[0]), jnp.where(seen, z[1], x[1])
        active = count >= WINDOW
        # predict: P = F P F' + Q, F = [[I, dt I], [0, I]]
        S = lambda i, j: P[(min(i, j), max(i, j))]  # noqa: E731
        FP = lambda i, j: S(i, j) + dt * S(i + 2, j) if i < 2 else S(i, j)  # noqa: E731
        q = [jnp.where(active, c["q"][i, j], c["q_warm"][i, j]) for i, j in ((0, 0), (0, 1), (1, 1))]
        Qd = {(0, 0): q[0], (1, 1): q[0], (0, 2): q[1], (1, 3): q[1], (2, 2): q[2], (3, 3): q[2]}
        Pp = {}
        for i, j in pairs:
            v = FP(i, j) + dt * FP(i, j + 2) if j < 2 else FP(i, j)
            Pp[(i, j)] = v + Qd[(i, j)] if (i, j) in Qd else v
        Pq = lambda i, j: Pp[(min(i, j), max(i, j))]  # noqa: E731
        s00, s01, s11 = Pp[(0, 0)] + r, Pp[(0, 1)], Pp[(1, 1)] + r
        det = s00 * s11 - s01 * s01
        i00, i01, i11 = s11 / det, -s01 / det, s00 / det
        K = [[Pq(i, 0) * i00 + Pq(i, 1) * i01 for i in range(4)], [Pq(i, 0) * i01 + Pq(i, 1) * i11 for i in range(4)]]
        P_new = {(i, j): Pp[(i, j)] - (K[0][i] * Pq(0, j) + K[1][i] * Pq(1, j)) for i, j in pairs}
        xp = [x[0] + x[2] * dt, x[1] + x[3] * dt, x[2], x[3]]
        nu = (z0 - xp[0], z1 - xp[1])
        acc = accelerations(x, X, Y, D, active)
        half_log_det = 0.5 * jnp.log((2 * jnp.pi) ** 2 * det)
        score = []
        for j, (ax, ay) in enumerate(acc):
            n0, n1 = nu[0] - h * ax, nu[1] - h * ay
            prior = sum(mu[i] * c["T"][i, j] for i in range(k))  # sum_i mu_i T[i, j]
            score.append(-0.5 * (n0 * (i00 * n0 + i01 * n1) + n1 * (i01 * n0 + i11 * n1)) - half_log_det
                         + jnp.log(jnp.maximum(prior, 1e-30)))
        top = score[0]
        for sj in score[1:]:
            top = jnp.maximum(top, sj)
        w = [jnp.exp(sj - top) for sj in score]
        total = sum(w)
        mu_new = [jnp.where(active, c["floor"] + (1 - k * c["floor"]) * wj / total, mj) for wj, mj in zip(w, mu)]
        a = tuple(sum(mu_new[j] * acc[j][ax] for j in range(k)) for ax in range(2))
        d = [(acc[j][0] - a[0], acc[j][1] - a[1]) for j in range(k)]
        A = {(p_, q_): sum(mu_new[j] * d[j][p_] * d[j][q_] for j in range(k)) for p_, q_ in ((0, 0), (0, 1), (1, 1))}
        C = [[(h if i == ax else dt if i == ax + 2 else 0.0) - h * K[ax][i] for ax in range(2)] for i in range(4)]
        CA = [[C[i][0] * A[(0, q_)] + C[i][1] * A[(min(1, q_), max(1, q_))] for q_ in range(2)] for i in range(4)]
        P_new = {(i, j): P_new[(i, j)] + CA[i][0] * C[j][0] + CA[i][1] * C[j][1] for i, j in pairs}
        m0, m1 = nu[0] - h * a[0], nu[1] - h * a[1]
        g = (h, h, dt, dt)
        x_new = [xp[i] + g[i] * a[i % 2] + K[0][i] * m0 + K[1][i] * m1 for i in range(4)]
        first = count == 0
        zero = jnp.zeros_like(z0)
        x_new = [jnp.where(first, a0, xn) for a0, xn in zip((z0, z1, zero, zero), x_new)]
        P_new = {key: jnp.where(first, c["p0"][key[0] // 2] if key[0] == key[1] else 0.0, v)
                 for key, v in P_new.items()}
        n0, n1 = (x_new[0], x_new[1]) if filtered else (z0, z1)
        new = (x_new, P_new, mu_new, *window_push(X, Y, D, n0, n1, first), count + 1)
        # (without this masking when nothing is missing XLA compiles the step 3x slower)
        return jax.tree_util.tree_map(lambda n_, o: jnp.where(seen, n_, o), new, state), None

    zero = jnp.zeros((b,), jnp.float32)
    uniform = [jnp.full((b,), 1.0 / k, jnp.float32)] * k
    if obs.shape[0] <= WINDOW:
        return jnp.stack(uniform)
    if warm_linear:
        X, Y = (list(c["warm_window"] @ obs[:WINDOW, ax]) for ax in range(2))
        D = [_safe_len(X[i + 1] - X[i], Y[i + 1] - Y[i])[0] for i in range(WINDOW - 1)]
        vx, vy = (c["warm_velocity"] @ obs[:WINDOW, ax] for ax in range(2))
        px, py = (c["warm_position"] @ obs[:WINDOW, ax] for ax in range(2))
        x = [px, py, vx, vy]
        pp, pv, vv = (jnp.full((b,), c["warm_cov"][i]) for i in range(3))
        count = jnp.full((b,), WINDOW, jnp.int32)
    else:
        state = ([zero] * 4, (zero,) * 3, [zero] * WINDOW, [zero] * WINDOW, [zero] * (WINDOW - 1), jnp.zeros((b,), jnp.int32))
        state, _ = jax.lax.scan(warm_step, state, obs[:WINDOW])
        x, (pp, pv, vv), X, Y, D, count = state
    P = {key: zero for key in pairs} | {(0, 0): pp, (1, 1): pp, (0, 2): pv, (1, 3): pv, (2, 2): vv, (3, 3): vv}
    state, _ = jax.lax.scan(step, (x, P, uniform, X, Y, D, count), obs[WINDOW:])
    return jnp.stack(state[2])


def pretrained_names() -> list[str]:
    """Names of the models shipped in sfmnn/pretrained (each <name>.safetensors)."""
    try:
        folder = resources.files("sfmnn") / PRETRAINED
        return sorted(p.name[: -len(".safetensors")] for p in folder.iterdir() if p.name.endswith(".safetensors"))
    except (FileNotFoundError, NotADirectoryError, OSError):
        return []


__all__ = ["Prediction", "Predictor", "STATUS", "pretrained_names"]
