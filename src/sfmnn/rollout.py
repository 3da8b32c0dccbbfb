"""Open-loop prediction (DESIGN 2.6): the network's force drives the SFM dynamics over a horizon.

From a window of n = 10 observed positions, repeat for each step: features of the current window,
a = network force per unit mass, v += a dt, p += v dt, slide the window onto the new position.
No ground truth is used after the first window. The initial velocity is the window's last step / dt.
Compiled once per (network, number of walls, horizon); vectorised over pedestrians.
"""

import math
import numbers
from functools import partial

import jax
import jax.numpy as jnp

from sfmnn.errors import InputError
from sfmnn.features import WINDOW, window_features
from sfmnn.navigation import GoalPlan, Navigator, desired_direction, plan_goal
from sfmnn.nets import NetSpec, Params, apply

DT = 0.1  # s, the networks' time step
HORIZON = 48  # steps: 4.8 s at 0.1 s


@partial(jax.jit, static_argnames=("spec", "steps"))
def _rollout(spec: NetSpec, params: Params, windows, nav, plan, steps: int, dt, accel_scale):
    walls = None if nav is None else nav.walls

    def step(carry, _):
        window, v = carry
        e_d = None if plan is None else desired_direction(nav, window[:, -1], plan)
        a = apply(spec, params, window_features(window, e_d, walls)) * accel_scale
        v = v + a * dt
        p = window[:, -1] + v * dt
        return (jnp.concatenate([window[:, 1:], p[:, None]], axis=1), v), p

    v0 = (windows[:, -1] - windows[:, -2]) / dt
    _, path = jax.lax.scan(step, (windows, v0), None, length=steps)
    return jnp.swapaxes(path, 0, 1)


def _finite(value) -> bool:
    """Whether value is a real number (a Python, numpy or 0-d jax scalar) and finite."""
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


def rollout(
    spec: NetSpec,
    params: Params,
    windows,
    *,
    steps: int = HORIZON,
    dt: float = DT,
    nav: Navigator | None = None,
    goal=None,
    accel_scale: float = 1.0,
):
    """Predicted positions (K, steps, 2) m at t + dt .. t + steps dt from windows (K, 10, 2) m.

    nav, goal: for Net2, the scene's navigator and each pedestrian's goal ((K, 2) m or a GoalPlan);
    e_d then follows the shortest path to the goal, and the wall features come from nav.walls.
    Without them e_d is Net1's estimate from the last step and there are no walls.
    accel_scale converts the network's output to m/s^2 (1 for an acceleration target, 1/m for force).
    InputError for windows or goals that are not finite, steps < 1, or dt that is not > 0.
    """
    windows = jnp.asarray(windows, jnp.float32)
    if windows.ndim != 3 or windows.shape[1:] != (WINDOW, 2):
        raise InputError(f"windows must have shape (K, {WINDOW}, 2), got {windows.shape}")
    if not bool(jnp.all(jnp.isfinite(windows))):
        raise InputError("windows must be finite (positions in m)")
    if not (isinstance(steps, numbers.Integral) and steps >= 1):
        raise InputError(f"steps must be a whole number >= 1, got {steps!r}")
    if not (_finite(dt) and dt > 0):
        raise InputError(f"dt must be a finite number > 0 s, got {dt!r}")
    if not _finite(accel_scale):
        raise InputError(f"accel_scale must be a finite number, got {accel_scale!r}")
    plan = None
    if goal is not None:
        if nav is None:
            raise InputError("a goal needs the scene's navigator (nav)")
        if not isinstance(goal, GoalPlan):
            goal = jnp.asarray(goal, jnp.float32)
            if goal.shape not in ((2,), (1, 2), windows[:, -1].shape) or not bool(jnp.all(jnp.isfinite(goal))):
                k = windows.shape[0]
                raise InputError(f"goal must be finite (2,) or ({k}, 2) points in m, got shape {goal.shape}")
            goal = plan_goal(nav, jnp.broadcast_to(goal, windows[:, -1].shape))
        plan = goal
    return _rollout(spec, params, windows, nav, plan, steps, jnp.float32(dt), jnp.float32(accel_scale))
