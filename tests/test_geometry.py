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
    np.testing.assert_array_equal(n[0], [1.0, 0.0])  # on a point wall, which has no left: a unit vector all the same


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


def test_user_walls_are_checked_by_name_and_where():
    from sfmnn.errors import InputError
    from sfmnn.world.geometry import check_walls

    none = check_walls(None)
    assert none.shape == (0, 2, 2) and none.dtype == np.float64
    assert check_walls([]).shape == (0, 2, 2)
    w = check_walls([[[0, 0], [2, 0]], [[1, 1], [1, 3]]])  # ints in, float64 out, values kept
    assert w.dtype == np.float64 and w.tolist() == [[[0.0, 0.0], [2.0, 0.0]], [[1.0, 1.0], [1.0, 3.0]]]
    with pytest.raises(InputError, match=r"^walls must be numbers: a \(W, 2, 2\) array of segment end points in m$"):
        check_walls([[["a", 0], [2, 0]]])
    with pytest.raises(InputError, match=r"^walls must have shape \(W, 2, 2\) \(segment start and end points, m\), got \(2, 2\)$"):
        check_walls([[0, 0], [2, 0]])
    with pytest.raises(InputError, match=r"got \(1, 2, 3\)$"):
        check_walls([[[0, 0, 0], [2, 0, 0]]])
    with pytest.raises(InputError, match=r"got \(1, 3, 2\)$"):
        check_walls([[[0, 0], [2, 0], [3, 0]]])
    with pytest.raises(InputError, match=r"^walls must be finite, segment 1 is not$"):
        check_walls([[[0, 0], [2, 0]], [[1, 1], [1, np.inf]], [[np.nan, 0], [0, 0]]])
    with pytest.raises(InputError, match=r"^walls must be finite, segment 2 is not$"):  # the segment, not the coordinate
        check_walls([[[0, 0], [2, 0]], [[1, 1], [1, 3]], [[np.nan, 0], [0, 0]]])


def _point_segment(q, a, b):
    """Distance from q to the segment a-b (numpy float64, the textbook projection clipped to the segment)."""
    u = b - a
    s = 0.0 if u @ u == 0 else min(max((q - a) @ u / (u @ u), 0.0), 1.0)
    return float(np.linalg.norm(q - (a + s * u)))


def _visible_reference(a, b, walls, clearance):
    """The straight walk a-b against each wall: never crossing it, and no closer to it than min(clearance, how close
    its end points already are) less 1e-6 m. Two segments that do not cross are closest at an end point of one."""
    def side(p, q, r):
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    for c, d in walls:
        if side(a, b, c) * side(a, b, d) < 0 and side(c, d, a) * side(c, d, b) < 0:
            return False
        need = min(clearance, _point_segment(a, c, d), _point_segment(b, c, d)) - 1e-6
        if min(_point_segment(c, a, b), _point_segment(d, a, b)) < need:
            return False
    return True


def test_visibility_in_general_position_is_the_reference_s():
    # walls and walks in general position away from the origin (no wall along an axis, no end point at 0): every
    # coordinate of the walls and of the walk enters, and walks end near, before and past the walls' end points
    rng = np.random.default_rng(11)
    origin = np.array([37.0, -12.0])
    got, want = [], []
    for _ in range(60):
        walls = origin + rng.uniform(-3, 3, (3, 2, 2))
        a, b = origin + rng.uniform(-4, 4, 2), origin + rng.uniform(-4, 4, 2)
        want.append(_visible_reference(a, b, walls, 0.5))
        got.append(bool(visible(jnp.asarray(a, jnp.float32), jnp.asarray(b, jnp.float32), walls.astype(np.float32), 0.5)))
    assert got == want and 10 < sum(want) < 50  # both answers occur


def test_visibility_shapes_given_distances_and_the_tie_at_an_end_point():
    # with no walls: every pair visible, in the broadcast shape of the walks, as bools
    seen = visible(jnp.zeros((3, 1, 2)), jnp.ones((4, 2)), jnp.zeros((0, 2, 2)), 0.5)
    assert seen.shape == (3, 4) and seen.dtype == jnp.bool_ and bool(seen.all())
    # the wall distances a caller already has are the ones used: at 0 m the walk needs no clearance
    a, b = jnp.array([2.3, -1.0]), jnp.array([2.3, 1.0])
    assert not visible(a, b, WALL, 0.5)
    assert visible(a, b, WALL, 0.5, d_a=jnp.zeros(1), d_b=jnp.zeros(1))
    assert not visible(a, b, WALL, 0.5, d_a=jnp.full(1, 0.5), d_b=jnp.full(1, 0.5))
    assert visible(a, b, WALL, 0.5, d_a=jnp.zeros(1)) and visible(a, b, WALL, 0.5, d_b=jnp.zeros(1))  # each is used
    # a walk that ends on the wall does not cross it (its end is as close as the walk gets), from either side
    assert visible(jnp.array([1.0, -1.0]), jnp.array([1.0, 0.0]), WALL, 0.5)
    assert visible(jnp.array([1.0, 0.0]), jnp.array([1.0, 1.0]), WALL, 0.5)
    # short walks: past the wall's end across its line, 0.6 m from the end; beside a short wall, not reaching its line
    assert visible(jnp.array([2.6, -0.1]), jnp.array([2.6, 0.1]), WALL, 0.5)
    assert visible(jnp.array([0.2, 0.6]), jnp.array([0.2, 0.9]), jnp.array([[[0.0, 0.0], [0.4, 0.0]]]), 0.5)
    # many walks at once: one answer each
    many = visible(jnp.array([[1.0, -1.0], [3.0, -1.0]]), jnp.array([[1.0, 1.0], [3.0, 1.0]]), WALL, 0.5)
    assert many.tolist() == [False, True]
    # a pedestrian 0.2 m beside the wall's end walking on, away from it: the end is exactly as close as it starts
    assert visible(jnp.array([2.0, 0.2]), jnp.array([3.0, 0.2]), WALL, 0.5)


def test_closest_points_distances_and_normals_in_general_position_are_the_reference_s():
    # walls off the axes and away from the origin, one of them a point; each coordinate of p and of the walls enters
    rng = np.random.default_rng(12)
    origin = np.array([-21.0, 8.0])
    walls = origin + rng.uniform(-3, 3, (5, 2, 2))
    walls[3, 1] = walls[3, 0]  # zero length
    p = origin + rng.uniform(-5, 5, (40, 2))
    closest = np.empty((40, 5, 2))
    for i, q in enumerate(p):
        for w, (a, b) in enumerate(walls):
            u = b - a
            s = 0.0 if u @ u == 0 else min(max((q - a) @ u / (u @ u), 0.0), 1.0)
            closest[i, w] = a + s * u
    gap = p[:, None] - closest
    dist = np.linalg.norm(gap, axis=-1)
    assert dist.min() > 0.01  # nobody on a wall: the normal is the direction away from it
    np.testing.assert_allclose(closest_points(jnp.asarray(p), jnp.asarray(walls)), closest, atol=1e-4)
    d, n = distances_normals(jnp.asarray(p), jnp.asarray(walls))
    np.testing.assert_allclose(d, dist, atol=1e-4)
    np.testing.assert_allclose(n, gap / dist[..., None], atol=1e-4)
    # on a slanted wall (through neither axis) the normal is its left normal, rotated +90 degrees from start to end
    a, b = origin, origin + np.array([3.0, 4.0])
    d, n = distances_normals(jnp.asarray(origin + np.array([1.5, 2.0])), jnp.asarray(np.stack([a, b])[None]))
    np.testing.assert_allclose(d, [0.0], atol=1e-3)
    np.testing.assert_allclose(n[0], [-0.8, 0.6], atol=1e-6)
