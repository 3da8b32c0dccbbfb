"""The goal direction follows the shortest collision-free path (checked against hand-built paths)."""

import jax.numpy as jnp
import numpy as np

from sfmnn.world.navigation import build_navigator, desired_direction, next_waypoint
from sfmnn.world.scenes import make_scene


def test_open_space_points_straight_at_the_goal():
    nav = build_navigator(np.zeros((0, 2, 2)))
    e = desired_direction(nav, jnp.array([[1.0, 1.0], [0.0, 0.0]]), jnp.array([[4.0, 5.0], [0.0, 0.0]]))
    np.testing.assert_allclose(e[0], [0.6, 0.8], atol=1e-6)
    np.testing.assert_allclose(e[1], [0.0, 0.0])  # at the goal: no direction, no NaN


def test_cross_turns_round_the_corner_node():
    scene = make_scene("cross")
    nav = scene.navigator()
    nodes = np.asarray(nav.nodes)
    assert len(nodes) == 4  # one per convex corner; nothing outside the closed building survives pruning
    np.testing.assert_allclose(np.abs(nodes), 1.5 - 0.75 / np.sqrt(2), atol=1e-5)
    north, east = np.array([0.0, 9.0]), np.array([9.0, 0.0])
    wp = next_waypoint(nav, jnp.asarray(north), jnp.asarray(east))
    np.testing.assert_allclose(wp, [1.5 - 0.75 / np.sqrt(2)] * 2, atol=1e-5)  # the north-east corner node
    np.testing.assert_allclose(next_waypoint(nav, jnp.array([0.0, 9.0]), jnp.array([0.0, -9.0])), [0, -9])  # straight on
    # once in the junction, the goal is in sight and e_d points at it
    np.testing.assert_allclose(next_waypoint(nav, jnp.array([0.0, 0.0]), jnp.asarray(east)), east)


def test_path_around_an_obstacle_is_the_shorter_side():
    # a wall across the x axis from y = -1 to y = 3: going round its lower end (1 m away) is shorter
    nav = build_navigator(np.array([[[0.0, -1.0], [0.0, 3.0]]]))
    wp = np.asarray(next_waypoint(nav, jnp.array([-3.0, 0.0]), jnp.array([3.0, 0.0])))
    assert wp[1] < -1.0 and abs(wp[0]) < 1.0  # heads for a node beyond the lower end


def test_hallway_directions_are_unit_and_batched():
    scene = make_scene("hallway")
    nav = scene.navigator()
    p = jnp.asarray(np.random.default_rng(0).uniform([-1, 0.5], [1, 1.5], size=(20, 2)))
    goals = jnp.asarray(scene.goal_points)
    e = desired_direction(nav, p[:, None, :], goals[None])  # (20 pedestrians, 3 goals, 2)
    assert e.shape == (20, 3, 2)
    np.testing.assert_allclose(jnp.linalg.norm(e, axis=-1), 1.0, atol=1e-5)
    assert np.all(e[:, :, 1] > 0)  # from the start area every exit lies up the hallway first
