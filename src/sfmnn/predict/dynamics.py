"""Open-loop prediction (DESIGN 2.6), the reference form: a force model drives the SFM dynamics over a
horizon. This module is the readable oracle; `dynamics_kernel` is the Predictor's compiled form of the
same dynamics. Both integrate with sfmnn.world.physics' `semi_implicit_step`, the simulator's own step,
and tests/test_dynamics_kernel.py shows the two equal.

From a window of n = 10 positions and a velocity, repeat for each step: a = force(window, v) (m/s^2),
v += a dt, p += v dt (semi-implicit Euler, as the simulator's inner steps), slide the window onto the
new position. No ground truth is used after the first window. Every rollout in sfmnn, the networks'
(`rollout`) and the goal estimator's per-mode paths (`sfmnn.predict.goals`), uses `rollout_force`.
"""

import math
import numbers
from functools import partial

import jax
import jax.numpy as jnp

from sfmnn.errors import InputError
from sfmnn.learn.features import WINDOW, window_features
from sfmnn.learn.nets import DT, NetSpec, Params, apply
from sfmnn.world.navigation import GoalPlan, Navigator, desired_direction, plan_goal
from sfmnn.world.physics import semi_implicit_step

HORIZON = 48  # steps predicted by default: 4.8 s at DT = 0.1 s


def slide(window, p):
    """The window (..., 10, 2) m with p (..., 2) m appended and its oldest sample dropped."""
    return jnp.concatenate([window[..., 1:, :], p[..., None, :]], axis=-2)


def rollout_force(force, windows, v0, steps: int, dt):
    """Positions (..., steps, 2) m at t + dt .. t + steps dt.

    force(window (..., 10, 2) m, v (..., 2) m/s) -> a (..., 2) m/s^2; windows (..., 10, 2) m; v0 (..., 2)
    m/s, the velocity at the window's last sample. Pure jax (call it inside jit)."""

    def step(carry, _):
        window, v = carry
        p, v = semi_implicit_step(window[..., -1, :], v, force(window, v), dt)
        return (slide(window, p), v), p

    _, path = jax.lax.scan(step, (windows, v0), None, length=steps)
    return jnp.moveaxis(path, 0, -2)


def net_force(spec: NetSpec, params: Params, nav: Navigator | None, plan: GoalPlan | None, accel_scale):
    """Net1/Net2 as a force model for rollout_force on windows (K, 10, 2): e_d toward the plan's goals
    along the navigator's paths (Net2), or Net1's estimate from the last step (plan None); walls from nav."""
    walls = None if nav is None else nav.walls

    def force(window, v):
        e_d = None if plan is None else desired_direction(nav, window[:, -1], plan)
        return apply(spec, params, window_features(window, e_d, walls)) * accel_scale

    return force


@partial(jax.jit, static_argnames=("spec", "steps"))
def open_loop(spec: NetSpec, params: Params, windows, nav, plan, steps: int, dt, accel_scale):
    """`rollout` without its input checks, for callers that trace it (ONNX export): (K, steps, 2) m.
    The initial velocity is the window's last step / dt."""
    v0 = (windows[:, -1] - windows[:, -2]) / dt
    return rollout_force(net_force(spec, params, nav, plan, accel_scale), windows, v0, steps, dt)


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
    accel_scale converts the network's output to m/s^2 (Model.accel_scale).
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
    return open_loop(spec, params, windows, nav, plan, steps, jnp.float32(dt), jnp.float32(accel_scale))
