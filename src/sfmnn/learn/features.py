"""Network inputs from trajectories sampled at dt = 0.1 s (DESIGN 2.3), for every valid time t.

A window is the last n = 10 positions p[t-9] .. p[t]. Its features:
    dP  (N, 10, 2) m   positions relative to the window start, dP[:, 0] = 0
    D   (N, 9)     m   step lengths |p[k] - p[k-1]|, k = t-8 .. t
    dp1 (N, 2)     m   last step p[t] - p[t-1]
    e_d (N, 2)         goal direction: Net1's estimate dp1/|dp1| (zero for a standing pedestrian), or
                       the navigation direction toward a given goal (Net2)
    d_w (N, W)     m   distance of p[t] to each wall segment
    n_w (N, W, 2)      unit normal from each wall's closest point toward p[t]
`window_features` is pure jax.numpy (the rollout calls it inside a jitted loop); `dataset_samples` and
`array_samples` collect every valid t of padded runs, with the run index and t of each sample.
"""

from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sfmnn.data.synthetic import Dataset
from sfmnn.errors import InputError
from sfmnn.world.geometry import check_walls, distances_normals
from sfmnn.world.navigation import Navigator, desired_direction

WINDOW = 10  # n: samples per observation window
STILL = 1e-6  # m; a last step shorter than this has no direction (standing pedestrian)
CHUNK = 16384  # windows per compiled call when collecting a dataset

Direction = Literal["motion", "goal"]
Target = Literal["accel", "force"]


class Features(NamedTuple):
    """Inputs of Net1/Net2 for N windows; shapes and units in the module docstring."""

    dP: jnp.ndarray
    D: jnp.ndarray
    dp1: jnp.ndarray
    e_d: jnp.ndarray
    d_w: jnp.ndarray
    n_w: jnp.ndarray


class Samples(NamedTuple):
    """Features of every valid t, the target there ((N, 2) or None), the run index and t (N,) int32,
    and each sample's mass m (N,) kg (NaN where unknown)."""

    x: Features
    y: np.ndarray | None
    run: np.ndarray
    t: np.ndarray
    m: np.ndarray


def _safe_norm(v):
    """|v| over the last axis and whether it exceeds STILL; finite value and gradient at v = 0."""
    n2 = jnp.sum(v * v, axis=-1)
    moving = n2 > STILL * STILL
    return jnp.sqrt(jnp.where(moving, n2, 1.0)) * moving, moving


def motion_direction(dp1):
    """Net1's goal direction estimate dp1/|dp1|, (..., 2); zero where |dp1| < STILL m."""
    norm, moving = _safe_norm(dp1)
    return jnp.where(moving[..., None], dp1 / jnp.where(moving, norm, 1.0)[..., None], 0.0)


def window_features(windows, e_d=None, walls=None) -> Features:
    """Features of windows (K, 10, 2) m.

    e_d: (K, 2) goal direction, or None for Net1's estimate from the last step.
    walls: (W, 2, 2) m, or None for open space (W = 0).
    Shapes are checked, values are not (this runs traced, inside the rollout and the goal filter):
    a window that is not finite gives features that are not finite in its own row only, a wall
    that is not finite in every row's d_w and n_w. array_samples and rollout reject such input.
    """
    windows = jnp.asarray(windows)
    if windows.ndim != 3 or windows.shape[1:] != (WINDOW, 2):
        raise InputError(f"windows must have shape (K, {WINDOW}, 2), got {windows.shape}")
    steps = windows[:, 1:] - windows[:, :-1]
    dp1 = steps[:, -1]
    e_d = motion_direction(dp1) if e_d is None else jnp.asarray(e_d, windows.dtype)
    if e_d.shape != dp1.shape:
        raise InputError(f"e_d must have shape {dp1.shape}, got {e_d.shape}")
    walls = jnp.zeros((0, 2, 2), windows.dtype) if walls is None else jnp.asarray(walls, windows.dtype)
    if walls.ndim != 3 or walls.shape[1:] != (2, 2):
        raise InputError(f"walls must have shape (W, 2, 2), got {walls.shape}")
    d_w, n_w = distances_normals(windows[:, -1], walls)
    return Features(dP=windows - windows[:, :1], D=_safe_norm(steps)[0], dp1=dp1, e_d=e_d, d_w=d_w, n_w=n_w)


def valid_times(length) -> tuple[np.ndarray, np.ndarray]:
    """Run index and t (each (N,) int32) of every window end t = 9 .. length-1 of every run."""
    length = np.asarray(length, dtype=np.int64)
    counts = np.maximum(length - (WINDOW - 1), 0)
    run = np.repeat(np.arange(len(length)), counts)
    start = np.cumsum(counts) - counts
    t = np.arange(counts.sum()) - np.repeat(start, counts) + WINDOW - 1
    return run.astype(np.int32), t.astype(np.int32)


@jax.jit
def _goal_chunk(nav: Navigator, windows, goal):
    features = window_features(windows, None, nav.walls)
    return features._replace(e_d=desired_direction(nav, windows[:, -1], goal))


@jax.jit
def _motion_chunk(walls, windows):
    return window_features(windows, None, walls)


def array_samples(
    positions, length, *, walls=None, direction: Direction = "motion", nav: Navigator | None = None, goal=None
) -> Samples:
    """Features of every valid t of padded runs (no targets).

    positions: (S, T, 2) m, finite for the first length[s] samples of run s; length: (S,) int.
    direction "motion": e_d = dp1/|dp1|; "goal": e_d from `nav` toward goal (S, 2) m (walls = nav.walls).
    """
    try:
        positions = np.asarray(positions, dtype=np.float32)
        length = np.asarray(length)
        whole = np.issubdtype(length.dtype, np.integer)
    except (TypeError, ValueError):
        raise InputError("positions must be numbers, an (S, T, 2) array in m, and length whole numbers (S,)") from None
    if not whole and length.size:
        raise InputError(f"length must be whole numbers (samples per run), got dtype {length.dtype}")
    if positions.ndim != 3 or positions.shape[2] != 2 or length.shape != positions.shape[:1]:
        raise InputError(f"positions must be (S, T, 2) with length (S,), got {positions.shape} and {length.shape}")
    if length.size and (length.min() < 0 or length.max() > positions.shape[1]):
        raise InputError(f"run lengths must lie in 0..{positions.shape[1]}")
    if direction == "goal":
        if nav is None or goal is None:
            raise InputError("direction='goal' needs a navigator and each run's goal")
        goal = np.asarray(goal, dtype=np.float32)
        if goal.shape != (positions.shape[0], 2):
            raise InputError(f"goal must have shape ({positions.shape[0]}, 2), got {goal.shape}")
        if not np.isfinite(goal).all():
            raise InputError(f"the goal of run {int(np.argwhere(~np.isfinite(goal))[0, 0])} is not finite")
        walls = nav.walls
    elif direction != "motion":
        raise InputError(f"unknown direction {direction!r}; expected 'motion' or 'goal'")
    walls = jnp.asarray(check_walls(walls), jnp.float32)
    run, t = valid_times(length)
    windows = positions[run[:, None], t[:, None] + np.arange(1 - WINDOW, 1)]
    finite = np.isfinite(windows).all(axis=(1, 2))
    if not finite.all():
        raise InputError(f"positions of run {int(run[~finite][0])} are not finite within its length")
    parts = []
    for lo in range(0, len(run), CHUNK):
        idx = np.arange(lo, lo + CHUNK).clip(max=len(run) - 1)  # pad with copies: one compiled shape
        chunk = _goal_chunk(nav, windows[idx], goal[run[idx]]) if direction == "goal" else _motion_chunk(walls, windows[idx])
        parts.append([np.asarray(a)[: len(run) - lo] for a in chunk])
    if parts:
        x = Features(*(np.concatenate(field) for field in zip(*parts)))
    else:
        W = walls.shape[0]
        x = Features(*(np.zeros((0,) + s, np.float32) for s in ((WINDOW, 2), (WINDOW - 1,), (2,), (2,), (W,), (W, 2))))
    return Samples(x=x, y=None, run=run, t=t, m=np.full(len(run), np.nan, np.float32))


def dataset_samples(data: Dataset, direction: Direction = "motion", target: Target = "accel") -> Samples:
    """Features and targets of every valid t of a simulated Dataset.

    direction: "motion" (Net1) or "goal" (Net2: e_d exactly as the simulator used it).
    target: "accel", the total force per unit mass a_o + a_w (m/s^2), or "force", f_o + f_w (N).
    """
    if target not in ("accel", "force"):
        raise InputError(f"unknown target {target!r}; expected 'accel' or 'force'")
    nav = data.scene.navigator() if direction == "goal" else None
    s = array_samples(data.positions, data.length, walls=data.scene.walls, direction=direction, nav=nav, goal=data.goal)
    total = data.a_o + data.a_w if target == "accel" else data.f_o + data.f_w
    return s._replace(y=total[s.run, s.t].astype(np.float32), m=data.m[s.run].astype(np.float32))
