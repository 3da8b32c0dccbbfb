"""The Predictor's compiled rollout (sfmnn.predict.dynamics_kernel) against its references: each
component-form term equals the array formula it rewrites, and the whole rollout equals dynamics.rollout."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sfmnn.learn.features import _safe_norm, window_features
from sfmnn.learn.nets import NetSpec, init, speed_term, velocity_term, wall_term, window_frame
from sfmnn.predict import dynamics_kernel as kernel
from sfmnn.predict.dynamics import rollout
from sfmnn.world.navigation import build_navigator, desired_direction
from sfmnn.world.scenes import make_scene

DT = 0.1


def random_params(kind="net2", seed=4):
    return init(NetSpec(kind), jax.random.key(seed), "glorot")


def random_windows(n=16, seed=0):
    rng = np.random.default_rng(seed)
    steps = rng.normal(0, 0.12, (n, 10, 2)) + rng.uniform(-0.15, 0.15, (n, 1, 2))
    steps[0] = 0.0  # a standing pedestrian: zero step lengths
    steps[1, -1] = 0.0  # a last step of zero
    return (np.cumsum(steps, axis=1) + rng.uniform(-2, 2, (n, 1, 2))).astype(np.float32)


def components(windows):
    X = [jnp.asarray(windows[:, i, 0]) for i in range(10)]
    Y = [jnp.asarray(windows[:, i, 1]) for i in range(10)]
    D = [kernel.safe_len(X[i + 1] - X[i], Y[i + 1] - Y[i])[0] for i in range(9)]
    return X, Y, D


def test_safe_len_is_the_features_step_length():
    w = random_windows()
    steps = w[:, 1:] - w[:, :-1]
    ref_len, ref_moving = _safe_norm(jnp.asarray(steps))
    got_len, got_moving = kernel.safe_len(jnp.asarray(steps[..., 0]), jnp.asarray(steps[..., 1]))
    np.testing.assert_allclose(got_len, ref_len, rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(got_moving, ref_moving)


@pytest.mark.parametrize("frame", ["axes", "motion"])
def test_net_terms_are_the_speed_and_velocity_terms(frame):
    w = random_windows()
    w[2] = w[2, :1]  # back where it started: the motion frame falls back to the map's axes
    params = random_params()
    x = window_features(jnp.asarray(w))
    X, Y, D = components(w)
    axes = kernel.window_frame(NetSpec("net2", frame=frame), X, Y)
    ref_axes = window_frame(NetSpec("net2", frame=frame), x.dP)
    s, ux, uy = kernel.net_terms(params, X, Y, D, axes)
    np.testing.assert_allclose(s, speed_term(params, x.D), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.stack([ux, uy], -1), velocity_term(params, x.dP, ref_axes), rtol=1e-5, atol=1e-6)
    if frame == "motion":  # the frame is the displacement's direction, the map's axes without one
        c, sn = np.asarray(axes[0]), np.asarray(axes[1])
        disp = w[:, -1] - w[:, 0]
        np.testing.assert_allclose(np.stack([c, sn], -1)[3:], disp[3:] / np.linalg.norm(disp[3:], axis=-1, keepdims=True), atol=1e-6)
        np.testing.assert_array_equal(np.stack([c, sn], -1)[[0, 2]], [[1.0, 0.0], [1.0, 0.0]])
        assert np.abs(np.stack([ux, uy], -1) - velocity_term(params, x.dP)).max() > 0.01  # the frame does matter


@pytest.mark.parametrize("frame", ["axes", "motion"])
@pytest.mark.parametrize("wall_form", ["sum", "closest"])
def test_wall_push_is_the_wall_term(wall_form, frame):
    walls = jnp.asarray(make_scene("cross").walls, jnp.float32)
    rng = np.random.default_rng(3)
    p = jnp.asarray(rng.uniform(-2, 2, (32, 2)), jnp.float32)
    params = random_params()
    params["w_fs"] = jnp.array([0.7, 1.6], jnp.float32)  # unequal axes: the frame matters
    w = p[:, None] + jnp.asarray(rng.normal(0, 0.3, (32, 10, 2)), jnp.float32) * jnp.arange(-9, 1)[None, :, None] / 9
    x = window_features(w, None, walls)
    spec = NetSpec("net2", wall_form, frame)
    X, Y, _ = components(np.asarray(w))
    wx, wy = kernel.wall_push(spec, params, p, walls, kernel.window_frame(spec, X, Y))
    np.testing.assert_allclose(np.stack([wx, wy], -1), wall_term(params, x.d_w, x.n_w, wall_form, window_frame(spec, x.dP)),
                               rtol=1e-5, atol=1e-5)


def test_goal_direction_is_the_navigators_in_open_space():
    rng = np.random.default_rng(5)
    p, goal = rng.uniform(-5, 5, (64, 2)).astype(np.float32), rng.uniform(-5, 5, (64, 2)).astype(np.float32)
    goal[0] = p[0]  # at the goal: zero
    ex, ey = kernel.goal_direction(jnp.asarray(goal[:, 0] - p[:, 0]), jnp.asarray(goal[:, 1] - p[:, 1]))
    ref = desired_direction(build_navigator(np.zeros((0, 2, 2))), jnp.asarray(p), jnp.asarray(goal))
    np.testing.assert_allclose(np.stack([ex, ey], -1), ref, atol=1e-6)


@pytest.mark.parametrize("frame", ["axes", "motion"])
@pytest.mark.parametrize("case", ["net1", "net2 open", "net2 walls"])
def test_the_compiled_rollout_equals_the_reference(case, frame):
    w = random_windows(8)
    kind = case.split()[0]
    params = random_params(kind)
    if kind == "net2":
        params["w_fs"] = jnp.array([0.7, 1.6], jnp.float32)
    scale = jnp.float32(1.0)
    rel = w - w[:, -1:]  # the kernel works relative to each last sample
    if case == "net1":
        got = kernel.compiled_rollout_paths(NetSpec(kind, frame=frame), params, rel, None, None, None, None, scale, jnp.float32(DT), 24, 1)
        ref = rollout(NetSpec(kind, frame=frame), params, w, steps=24)
    else:
        goal = np.array([[4.0, 1.0], [-3.0, 0.5]], np.float32)
        walls = make_scene("cross").walls if case == "net2 walls" else np.zeros((0, 2, 2))
        nav = build_navigator(walls)
        from sfmnn.world.navigation import plan_goal

        rel_goal = np.broadcast_to(goal, (8, 2, 2)) - w[:, -1:]
        plan = plan_goal(nav, jnp.asarray(np.broadcast_to(goal, (8, 2, 2))))
        if case == "net2 open":
            got = kernel.compiled_rollout_paths(NetSpec(kind, frame=frame), params, rel, jnp.asarray(rel_goal), None, None, None, scale, jnp.float32(DT), 24, 2)
        else:
            off = jnp.asarray(w[:, -1])
            got = kernel.compiled_rollout_paths(NetSpec(kind, frame=frame), params, rel, jnp.asarray(rel_goal), off, nav, plan, scale, jnp.float32(DT), 24, 2)
        ref = np.stack([rollout(NetSpec(kind, frame=frame), params, w, steps=24, nav=nav, goal=np.broadcast_to(g, (8, 2))) for g in goal], 1)
        ref = ref.reshape(16, 24, 2)  # pedestrian-major, then goal: the kernel's column order
    got = np.asarray(got).transpose(2, 0, 1)  # (R, steps, 2)
    ref = np.asarray(ref).reshape(got.shape) - np.repeat(w[:, -1:], got.shape[0] // 8, 0)
    np.testing.assert_allclose(got, ref, atol=2e-4)
