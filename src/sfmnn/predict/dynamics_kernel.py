"""The Predictor's compiled rollout: the dynamics of sfmnn.predict.dynamics in component form, every
quantity a (R,) vector over pedestrians (and goals), which XLA's CPU backend fuses and vectorises far
better than arrays with trailing axes of 2 (docs/benchmarks.md). It integrates with physics'
`semi_implicit_step`, as dynamics does; its network terms (`window_frame`, `net_terms`, `wall_push`, `safe_len`, `goal_direction`) are
nets', features' and navigation's formulas rewritten per component, and tests/test_dynamics_kernel.py
shows each equal to its reference and the whole rollout equal to `dynamics.rollout`. Used by
sfmnn.predict.predictor and its goal filter (sfmnn.predict.goals_kernel)."""

from functools import partial

import jax
import jax.numpy as jnp

from sfmnn.learn.features import STILL, WINDOW
from sfmnn.learn.nets import NetSpec, from_frame, motion_frame, to_frame
from sfmnn.predict.dynamics import Interaction, interaction_m_s2
from sfmnn.world.geometry import EPS, wall_components
from sfmnn.world.navigation import desired_direction
from sfmnn.world.physics import semi_implicit_step

UNROLL = 8  # rollout steps per loop iteration: the best measured (docs/benchmarks.md)
# XLA CPU compile options of the Predictor's kernels: 512-bit vectors where the CPU has them (AVX-512;
# elsewhere the widest it has). XLA prefers 256 bits; 512 gives the same bits and is faster there.
COMPILER_OPTIONS = {"xla_cpu_prefer_vector_width": 512}


def safe_len(dx, dy):
    """Length of steps (dx, dy) (R,) m, 0 below features.STILL (finite gradient), and whether above it."""
    n2 = dx * dx + dy * dy
    moving = n2 > STILL * STILL
    return jnp.sqrt(jnp.where(moving, n2, 1.0)) * moving, moving


def goal_direction(dx, dy):
    """Unit vector along (dx, dy) (R,) m, toward a goal in open space; zero at the goal."""
    norm = jnp.sqrt(dx * dx + dy * dy)
    inv = jnp.where(norm > EPS, 1.0 / jnp.maximum(norm, EPS), 0.0)
    return dx * inv, dy * inv


def last_step_direction(X, Y):
    """Net1's e_d = dp1 / |dp1| (0 below features.STILL) from a window's lists X, Y of (R,) arrays."""
    dx, dy = X[-1] - X[-2], Y[-1] - Y[-2]
    norm, moving = safe_len(dx, dy)
    inv = jnp.where(moving, 1.0 / jnp.where(moving, norm, 1.0), 0.0)
    return dx * inv, dy * inv


def window_frame(spec: NetSpec, X, Y):
    """nets.window_frame of a window given as lists X, Y of 10 (R,) arrays: (c, s) (R,), or None."""
    return motion_frame(X[-1] - X[0], Y[-1] - Y[0]) if spec.frame == "motion" else None


def net_terms(params, X, Y, D, frame=None):
    """Speed term s and velocity term (ux, uy) of Net1/Net2 from a window given as lists of 10
    (R,) arrays per axis and its 9 step lengths D: nets.speed_term and nets.velocity_term (frame: the
    window's, `window_frame`, or None: the map's axes). The hidden
    layer is one (hidden, R) array summed row by row afterwards, the rest explicit sums, because XLA
    then fuses a rollout step into fewer kernels than with one (R,) expression per hidden unit."""
    W_v, w_vs, W_V = params["W_v"], params["w_vs"], params["W_V"]
    h = W_v[0][:, None] * D[0]
    for i in range(1, WINDOW - 1):
        h = h + W_v[i][:, None] * D[i]
    g = w_vs[:, None] * jax.nn.sigmoid(h)
    s = g[0]
    for j in range(1, g.shape[0]):
        s = s + g[j]
    scale = jnp.exp(params["w_Vs"])
    if frame is None:
        vx, vy = W_V[0, 0] * (X[0] - X[0]), W_V[0, 1] * (Y[0] - Y[0])
        for i in range(1, WINDOW):
            vx, vy = vx + W_V[i, 0] * (X[i] - X[0]), vy + W_V[i, 1] * (Y[i] - Y[0])
        return s, jnp.tanh(vx) * scale[0], jnp.tanh(vy) * scale[1]
    va = vc = 0.0  # along and across the motion (dP[0] = 0 adds nothing)
    for i in range(1, WINDOW):
        a, c = to_frame(frame, X[i] - X[0], Y[i] - Y[0])
        va, vc = va + W_V[i, 0] * a, vc + W_V[i, 1] * c
    return (s, *from_frame(frame, jnp.tanh(va) * scale[0], jnp.tanh(vc) * scale[1]))


def wall_push(spec: NetSpec, params, p, walls, frame=None):
    """nets.wall_term at points p (R, 2) m against walls (W, 2, 2): (R,) x 2; frame as in net_terms."""
    d, nx, ny = wall_components(p, walls)
    if spec.wall_form == "closest":
        k = jnp.argmin(d, axis=-1)[:, None]
        d, nx, ny = (jnp.take_along_axis(a, k, axis=-1) for a in (d, nx, ny))
    strength = jnp.exp(params["w_A"] - d / jnp.exp(params["w_B"]))
    if frame is None:
        return jnp.sum(strength * nx, -1) * params["w_fs"][0], jnp.sum(strength * ny, -1) * params["w_fs"][1]
    along, across = to_frame(frame, jnp.sum(strength * nx, -1), jnp.sum(strength * ny, -1))
    return from_frame(frame, along * params["w_fs"][0], across * params["w_fs"][1])


def rollout_paths(spec: NetSpec, params, window, goal, off, nav, plan, accel_scale, dt, steps: int, modes: int,
                  inter: Interaction | None = None):
    """Positions (steps, 2, B * modes) (pedestrian-major, then mode) relative to each window's
    last sample; sfmnn.predict.dynamics (`rollout_joint` with inter).

    window (B, 10, 2) m relative; goal (B, K, 2) m relative (modes = K) or None (modes = 1);
    off (B, 2) m: origin in the navigator's frame; nav, plan: Navigator and GoalPlan (B, K) or None.
    inter: the pedestrians' interaction (dynamics.Interaction over the B pedestrians; its neighbours
    only with modes = 1, every mode of a pedestrian meets the robot alone), or None: independent.
    With it, Net1's e_d stays the heading of the window it starts from (dynamics.initial_heading).
    The window is carried as lists of 10 (R,) arrays per axis and its 9 step lengths: each step
    adds one step length instead of recomputing nine, and the loop body fuses into a few loops
    (faster than (10, R) arrays shifted by concatenation, docs/benchmarks.md).
    """
    Xw = jnp.repeat(window[..., 0].T, modes, axis=1)  # (10, R), R = B * modes, pedestrian-major
    Yw = jnp.repeat(window[..., 1].T, modes, axis=1)
    X, Y = [Xw[i] for i in range(WINDOW)], [Yw[i] for i in range(WINDOW)]
    D = [safe_len(X[i + 1] - X[i], Y[i + 1] - Y[i])[0] for i in range(WINDOW - 1)]
    vx, vy = (X[-1] - X[-2]) / dt, (Y[-1] - Y[-2]) / dt
    robot = None
    if inter is not None:
        if modes > 1:  # every column its own pedestrian to the robot
            inter = inter._replace(offset=jnp.repeat(inter.offset, modes, axis=0), moves=jnp.repeat(inter.moves, modes))
            if inter.robot is not None:
                inter = inter._replace(robot=jnp.repeat(inter.robot, modes, axis=2))
        vx, vy = jnp.where(inter.moves, vx, 0.0), jnp.where(inter.moves, vy, 0.0)
        robot = inter.robot
        hx, hy = last_step_direction(X, Y)  # dynamics.initial_heading
    if goal is not None:
        gx, gy = goal[..., 0].reshape(-1), goal[..., 1].reshape(-1)
    if nav is not None:
        ox, oy = jnp.repeat(off[:, 0], modes), jnp.repeat(off[:, 1], modes)
        flat_plan = jax.tree_util.tree_map(lambda a: a.reshape((a.shape[0] * a.shape[1],) + a.shape[2:]), plan)  # (B, K, M): M may be 0

    def step(carry, robot_k):
        X, Y, D, vx, vy = carry
        frame = window_frame(spec, X, Y)
        s, ux, uy = net_terms(params, X, Y, D, frame)
        px0, py0 = X[-1], Y[-1]
        if nav is not None:
            here = jnp.stack([px0 + ox, py0 + oy], axis=-1)
        if goal is None and inter is not None:  # Net1 among others: the heading it was seen with
            ex, ey = hx, hy
        elif goal is None:  # Net1: e_d = dp1 / |dp1|
            ex, ey = last_step_direction(X, Y)
        elif nav is None:  # open space: straight at the goal, zero at it
            ex, ey = goal_direction(gx - px0, gy - py0)
        else:
            e = desired_direction(nav, here, flat_plan)
            ex, ey = e[:, 0], e[:, 1]
        ax, ay = s * ex - ux, s * ey - uy
        if spec.kind == "net2" and nav is not None and nav.walls.shape[0]:
            wx, wy = wall_push(spec, params, here, nav.walls, frame)
            ax, ay = ax + wx, ay + wy
        ax, ay = ax * accel_scale, ay * accel_scale
        if inter is not None:
            ix, iy = interaction_m_s2(inter, px0, py0, vx, vy, robot_k)
            ax, ay = jnp.where(inter.moves, ax + ix, 0.0), jnp.where(inter.moves, ay + iy, 0.0)
        px, vx = semi_implicit_step(px0, vx, ax, dt)
        py, vy = semi_implicit_step(py0, vy, ay, dt)
        d_new = safe_len(px - px0, py - py0)[0]
        return (X[1:] + [px], Y[1:] + [py], D[1:] + [d_new], vx, vy), jnp.stack([px, py])

    _, path = jax.lax.scan(step, (X, Y, D, vx, vy), robot, length=steps, unroll=_unroll(steps))
    return path


compiled_rollout_paths = partial(jax.jit, static_argnames=("spec", "steps", "modes"), compiler_options=COMPILER_OPTIONS)(rollout_paths)
"""`rollout_paths` as a compiled call of its own (inside another compiled call, use `rollout_paths`)."""


def _unroll(steps: int) -> int:
    """The largest divisor of steps up to UNROLL: a remainder (steps = 10 with unroll 8) made XLA
    compile for 14 s instead of 1 s."""
    return next(u for u in range(min(UNROLL, steps), 0, -1) if steps % u == 0)
