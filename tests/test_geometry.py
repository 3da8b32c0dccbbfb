"""Wall geometry against hand-computed cases."""

import jax.numpy as jnp
import numpy as np
import pytest

from sfmnn.world.geometry import closest_points, distances_normals, visible

WALL = jnp.array([[[0.0, 0.0], [2.0, 0.0]]])  # along x from 0 to 2 m


@pytest.mark.parametrize(
    "p, closest, d, n",
    [
        ((1.0, 1.0), (1.0, 0.0), 1.0, (0.0, 1.0)),  # above the middle
        ((1.0, -0.5), (1.0, 0.0), 0.5, (0.0, -1.0)),  # below
        ((3.0, 1.0), (2.0, 0.0), np.sqrt(2), (1 / np.sqrt(2), 1 / np.sqrt(2))),  # past the end point
        ((-1.0, 0.0), (0.0, 0.0), 1.0, (-1.0, 0.0)),  # in line, before the start point
        ((2.0, 0.0), (2.0, 0.0), 0.0, (0.0, 1.0)),  # on the end point: left normal
        ((1.0, 0.0), (1.0, 0.0), 0.0, (0.0, 1.0)),  # on the segment: left normal
    ],
)
def test_closest_point_distance_normal(p, closest, d, n):
    p = jnp.array(p)
    np.testing.assert_allclose(closest_points(p, WALL)[0], closest, atol=1e-6)
    dist, normal = distances_normals(p, WALL)
    np.testing.assert_allclose(dist[0], d, atol=1e-6)
    np.testing.assert_allclose(normal[0], n, atol=1e-6)


def test_tangent_is_perpendicular_unit_and_normals_are_unit():
    rng = np.random.default_rng(0)
    walls = jnp.asarray(rng.normal(size=(7, 2, 2)))
    p = jnp.asarray(rng.normal(size=(50, 2)) * 3)
    _, n = distances_normals(p, walls)
    t = jnp.stack([-n[..., 1], n[..., 0]], axis=-1)
    np.testing.assert_allclose(jnp.linalg.norm(n, axis=-1), 1.0, atol=1e-5)
    np.testing.assert_allclose(jnp.sum(n * t, axis=-1), 0.0, atol=1e-6)


def test_zero_length_wall_is_a_point():
    wall = jnp.array([[[1.0, 1.0], [1.0, 1.0]]])
    d, n = distances_normals(jnp.array([1.0, 3.0]), wall)
    np.testing.assert_allclose(d[0], 2.0, atol=1e-6)
    np.testing.assert_allclose(n[0], [0.0, 1.0], atol=1e-6)
    d, n = distances_normals(jnp.array([1.0, 1.0]), wall)
    assert d[0] == 0 and np.all(np.isfinite(n))


def test_distances_broadcast_over_leading_axes():
    p = jnp.zeros((3, 4, 2)) + jnp.array([1.0, 2.0])
    d, n = distances_normals(p, WALL)
    assert d.shape == (3, 4, 1) and n.shape == (3, 4, 1, 2)
    np.testing.assert_allclose(d, 2.0, atol=1e-6)


def test_visibility_crossing_clearance_and_near_wall_start():
    a, b = jnp.array([1.0, -1.0]), jnp.array([1.0, 1.0])
    assert not visible(a, b, WALL, 0.5)  # crosses the wall
    assert visible(jnp.array([3.0, -1.0]), jnp.array([3.0, 1.0]), WALL, 0.5)  # passes 1 m from the end
    assert not visible(jnp.array([2.3, -1.0]), jnp.array([2.3, 1.0]), WALL, 0.5)  # passes 0.3 m from the end
    # a pedestrian 0.2 m from the wall walking parallel to it keeps its 0.2 m: visible
    assert visible(jnp.array([0.5, 0.2]), jnp.array([1.5, 0.2]), WALL, 0.5)
    # but not if the walk passes the wall's end point closer than either of its own ends is
    assert not visible(jnp.array([1.5, 0.2]), jnp.array([2.5, -0.05]), WALL, 0.5)
    assert visible(a, b, jnp.zeros((0, 2, 2)), 0.5)  # no walls
