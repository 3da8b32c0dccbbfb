"""The reference dynamics (sfmnn.predict.dynamics): the one integrator in closed form, the rollout it
drives, and the goal estimator's per-mode paths, which must come from the same integrator."""

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from sfmnn.learn.model import Model
from sfmnn.learn.nets import NetSpec, init
from sfmnn.learn.train_config import History, TrainConfig
from sfmnn.predict import goals
from sfmnn.predict.dynamics import HORIZON, rollout, rollout_force
from sfmnn.world.navigation import build_navigator
from sfmnn.world.physics import semi_implicit_step

DT = 0.1


def semi_implicit_closed_form(p0, v0, a, dt, steps):
    """p_n = p0 + n v0 dt + a dt^2 n (n + 1) / 2 under a constant acceleration a (semi-implicit Euler)."""
    n = np.arange(1, steps + 1)[:, None]
    return p0 + n * v0 * dt + a * dt * dt * n * (n + 1) / 2


def test_the_step_is_semi_implicit_euler():
    p, v = semi_implicit_step(jnp.array([1.0, 2.0]), jnp.array([0.5, -1.0]), jnp.array([2.0, 4.0]), 0.1)
    np.testing.assert_allclose(v, [0.7, -0.6], rtol=1e-6)  # v + a dt
    np.testing.assert_allclose(p, [1.07, 1.94], rtol=1e-6)  # p + (v + a dt) dt


def test_a_constant_force_gives_the_closed_form_path():
    a = np.array([0.8, -0.3], np.float32)
    window = (np.arange(10)[:, None] * np.array([0.12, 0.05]))[None].astype(np.float32)  # (1, 10, 2)
    v0 = np.array([[1.1, -0.4]], np.float32)
    path = rollout_force(lambda w, v: jnp.broadcast_to(a, v.shape), jnp.asarray(window), jnp.asarray(v0), 30, DT)
    want = semi_implicit_closed_form(window[0, -1], v0[0], a, DT, 30)
    np.testing.assert_allclose(np.asarray(path)[0], want, atol=2e-5)


def test_the_window_the_force_sees_slides_onto_the_predicted_positions():
    """A force that reads the window's oldest sample: a = p_last - p_oldest."""
    window = jnp.asarray(np.arange(20, dtype=np.float32).reshape(1, 10, 2))
    path = np.asarray(rollout_force(lambda w, v: w[:, -1] - w[:, 0], window, jnp.zeros((1, 2)), 2, DT))[0]
    # step 1: a = p9 - p0 = (18, 18), v = 1.8, p = (18, 19) + 0.18
    np.testing.assert_allclose(path[0], [18.18, 19.18], rtol=1e-6)
    # step 2: the window is p1 .. p9 and the new p, so a = new p - p1
    v2 = 1.8 + (path[0] - np.array([2.0, 3.0])) * DT
    np.testing.assert_allclose(path[1], path[0] + v2 * DT, rtol=1e-5)


@dataclass(frozen=True)
class ConstantForce:
    """A goal-estimator mode model whose force is the same constant for every mode and pedestrian."""

    a: tuple = (0.5, -0.25)

    def __call__(self, theta, p, v, window, e_d, walls):
        return jnp.broadcast_to(jnp.asarray(self.a, jnp.float32), e_d.shape)


def test_goal_paths_use_the_rollout_integrator():
    """GoalEstimator.predict integrates like every rollout: from the merged estimate, a constant force
    gives the semi-implicit closed form (a dt^2 n (n+1)/2, not exact kinematics' a dt^2 n^2 / 2)."""
    nav = build_navigator(np.zeros((0, 2, 2)))
    mode = goals.ModeModel(ConstantForce(), {}, "constant")
    est = goals.make_estimator(nav, np.array([[5.0, 0.0], [0.0, 5.0]]), mode, goals.GoalConfig())
    walk = np.arange(15)[:, None] * DT * np.array([1.2, 0.3])
    state = est.run(walk[None].astype(np.float32)).state
    paths = np.asarray(est.predict(state, steps=20).paths)[0]  # (2, 20, 2)
    p0, v0 = np.asarray(state.x[0, :2]), np.asarray(state.x[0, 2:])
    want = semi_implicit_closed_form(p0, v0, np.array([0.5, -0.25]), DT, 20)
    for k in range(2):
        np.testing.assert_allclose(paths[k], want, atol=1e-4)


def test_goal_paths_equal_the_network_rollout_from_the_same_state():
    """Net2 as the mode model: each goal's path is dynamics.rollout toward that goal from the estimator's
    window and velocity (the rollout starts from the window's last step / dt: give it that velocity)."""
    spec = NetSpec("net2")
    params = {k: np.asarray(v) for k, v in init(spec, jax.random.key(2), "glorot").items()}
    model = Model(spec, params, TrainConfig(net="net2", epochs=1), History(np.zeros(1, np.float32), np.zeros(1, np.float32)),
                  {}, {"dt": DT, "mass_ref": 70.0})
    walls = np.array([[[-10.0, -3.0], [10.0, -3.0]], [[-10.0, 3.0], [10.0, 3.0]]])
    nav = build_navigator(walls)
    goal_points = np.array([[8.0, 1.0], [-8.0, -1.0]])
    est = goals.make_estimator(nav, goal_points, goals.net2_mode(model), goals.GoalConfig(window="observed"))
    walk = (np.arange(14)[:, None] * DT * np.array([1.0, 0.1]))[None].astype(np.float32)
    state = est.run(walk).state
    # make the merged state consistent with a window the rollout can start from: last sample = merged
    # position, velocity = last step / dt
    window = np.asarray(state.window).copy()
    window[:, -1] = np.asarray(state.x[:, :2])
    v = (window[:, -1] - window[:, -2]) / DT
    state = state._replace(window=jnp.asarray(window), x=jnp.concatenate([jnp.asarray(window[:, -1]), jnp.asarray(v)], -1))
    paths = np.asarray(est.predict(state, steps=HORIZON).paths)[0]
    for k, g in enumerate(goal_points):
        ref = np.asarray(rollout(spec, params, window, nav=nav, goal=g, accel_scale=model.accel_scale))[0]
        np.testing.assert_allclose(paths[k], ref, atol=1e-4)
