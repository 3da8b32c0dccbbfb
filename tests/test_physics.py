"""SFM forces against closed forms; switches that are off are exactly off."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from sfmnn.world.physics import WallParams, attraction_force, semi_implicit_step, wall_force

FLOOR = jnp.array([[[-100.0, 0.0], [100.0, 0.0]]])  # a long wall along y = 0


def test_attraction_force_closed_form():
    v, e_d = jnp.array([0.3, -0.2]), jnp.array([0.6, 0.8])
    f = attraction_force(v, e_d, jnp.array(1.4), jnp.array(0.5), jnp.array(70.0))
    np.testing.assert_allclose(f, 70.0 * (1.4 * np.array([0.6, 0.8]) - np.array([0.3, -0.2])) / 0.5, rtol=1e-6)


@pytest.mark.parametrize("d", [0.1, 0.3, 0.5, 1.0])
def test_repulsion_only(d):
    w = WallParams(A=1000.0, B=0.08, r=0.3)
    f = wall_force(jnp.array([0.0, d]), jnp.array([1.0, 0.0]), FLOOR, w)
    np.testing.assert_allclose(f, [0.0, 1000.0 * np.exp((0.3 - d) / 0.08)], rtol=1e-5)


def test_compression_and_friction_in_contact():
    w = WallParams(A=0.0, B=0.08, r=0.3, k1=1.2e5, k2=2.4e5)
    v = jnp.array([1.5, -0.4])  # sliding along +x, pressing into the wall
    f = wall_force(jnp.array([0.0, 0.2]), v, FLOOR, w)
    overlap = 0.1
    # n = +y, t = (-n_y, n_x) = (-1, 0); v.t = -1.5; f = k1 g n - k2 g (v.t) t
    expected = np.array([0.0, 1.2e5 * overlap]) - 2.4e5 * overlap * (-1.5) * np.array([-1.0, 0.0])
    np.testing.assert_allclose(f, expected, rtol=1e-5)
    assert f[0] < 0  # friction opposes the sliding


def test_contact_terms_vanish_out_of_contact():
    w = WallParams(A=0.0, B=0.08, r=0.3, k1=1.2e5, k2=2.4e5)
    assert np.all(wall_force(jnp.array([0.0, 0.31]), jnp.array([1.0, -1.0]), FLOOR, w) == 0)


def test_zero_coefficients_mean_zero_even_inside_a_wall():
    w = WallParams(A=0.0, B=0.08, r=0.3, k1=0.0, k2=0.0)
    f = wall_force(jnp.array([0.0, 0.0]), jnp.array([1.0, 1.0]), FLOOR, w)
    assert np.all(np.asarray(f) == 0)


def test_inside_a_wall_is_finite():
    f = wall_force(jnp.array([0.0, 0.0]), jnp.array([0.0, 0.0]), FLOOR, WallParams(B=1e-3))
    assert np.all(np.isfinite(np.asarray(f)))


def test_no_walls_no_force():
    f = wall_force(jnp.ones((5, 2)), jnp.ones((5, 2)), jnp.zeros((0, 2, 2)), WallParams())
    assert f.shape == (5, 2) and np.all(np.asarray(f) == 0)


def test_forces_sum_over_walls():
    two = jnp.concatenate([FLOOR, jnp.array([[[-100.0, 2.0], [100.0, 2.0]]])])
    w = WallParams()
    f = wall_force(jnp.array([0.0, 1.0]), jnp.zeros(2), two, w)
    np.testing.assert_allclose(f, [0.0, 0.0], atol=1e-9)  # midway: the two repulsions cancel
    f = wall_force(jnp.array([0.0, 0.5]), jnp.zeros(2), two, w)
    np.testing.assert_allclose(f[1], 1000 * (np.exp(-0.2 / 0.08) - np.exp(-1.2 / 0.08)), rtol=1e-5)


def test_bad_wall_parameters_rejected():
    with pytest.raises(ValueError, match="B must be > 0"):
        WallParams(B=0.0)
    with pytest.raises(ValueError, match="A must be >= 0"):
        WallParams(A=-1.0)


def test_semi_implicit_euler_uses_the_new_velocity():
    p, v = semi_implicit_step(jnp.zeros(2), jnp.array([1.0, 0.0]), jnp.array([0.0, 10.0]) / 2.0, 0.1)
    np.testing.assert_allclose(v, [1.0, 0.5])
    np.testing.assert_allclose(p, [0.1, 0.05])


# Mutation testing (docs/reliability.md section 6) found these cases pinned by no test above.

def test_every_wall_parameter_s_bound_is_checked():
    for name in ("A", "r", "k1", "k2"):
        with pytest.raises(ValueError, match=f"wall parameter {name} must be >= 0, got -0.5"):
            WallParams(**{name: -0.5})
        WallParams(**{name: 0.0})
    with pytest.raises(ValueError, match="B must be > 0 m, got -1.0"):
        WallParams(B=-1.0)


def test_the_contact_law_in_closed_form_with_its_exponent_capped():
    from sfmnn.world.physics import MAX_EXPONENT, contact_law

    overlap = jnp.array([-0.2, 0.0, 0.05, 100.0])
    normal, friction = contact_law(overlap, 1000.0, 0.08, 1.2e5, 2.4e5)
    g = np.array([0.0, 0.0, 0.05, 100.0])
    want = 1000.0 * np.exp(np.minimum(np.array([-0.2, 0.0, 0.05, 100.0]) / 0.08, MAX_EXPONENT)) + 1.2e5 * g
    np.testing.assert_allclose(normal, want, rtol=1e-5)
    np.testing.assert_allclose(friction, 2.4e5 * g, rtol=1e-6)
    assert float(normal[-1]) == pytest.approx(1000.0 * math.exp(60.0) + 1.2e7, rel=1e-5)  # capped at exp(60), finite
    normal, friction = contact_law(overlap, 0.0, 0.08, 0.0, 0.0)
    assert not np.asarray(normal).any() and not np.asarray(friction).any()


def test_each_body_s_own_radius_and_the_wall_friction_matrix():
    """A wall along x below walkers of radii 0.3 and 0.4 at y = 0.25: overlaps 0.05 and 0.15; n = +y,
    t = (-1, 0), so t t^T = [[1, 0], [0, 0]] and the matrix is (k2 g, 0, 0); on a wall along y = x it is
    k2 g (1, 1, 1) / 2 (t = (1, 1) / sqrt 2 up to sign)."""
    w = WallParams(A=0.0, B=0.08, r=0.3, k1=1.2e5, k2=2.4e5)
    p, v = jnp.array([[0.0, 0.25], [3.0, 0.25]]), jnp.array([[1.0, 0.0], [-2.0, 0.0]])
    f, (kxx, kxy, kyy) = wall_force(p, v, FLOOR, w, jnp.array([0.3, 0.4]), with_friction=True)
    g = np.array([0.05, 0.15])
    np.testing.assert_allclose(f[:, 1], 1.2e5 * g, rtol=1e-4)
    np.testing.assert_allclose(f[:, 0], -2.4e5 * g * np.array([1.0, -2.0]), rtol=1e-4)  # friction against the sliding
    np.testing.assert_allclose(kxx, 2.4e5 * g, rtol=1e-4)
    assert not np.asarray(kxy).any() and not np.asarray(kyy).any()
    np.testing.assert_allclose(f, wall_force(p, v, FLOOR, w, jnp.array([0.3, 0.4])), rtol=1e-6)
    diagonal = jnp.array([[[-10.0, -10.0], [10.0, 10.0]]])
    q = jnp.array([[1.0 - 0.1, 1.0 + 0.1]])  # 0.1 sqrt 2 = 0.141 m above the line y = x: overlap 0.159 m
    _, (kxx, kxy, kyy) = wall_force(q, jnp.zeros((1, 2)), diagonal, w, with_friction=True)
    k = 2.4e5 * (0.3 - 0.1 * math.sqrt(2)) / 2
    np.testing.assert_allclose([kxx[0], kxy[0], kyy[0]], [k, k, k], rtol=1e-4)


def test_the_friction_step_solves_the_implicit_velocity():
    """v' = v + dt (I + dt K)^-1 a against numpy's solve, K with an off-diagonal entry; p' = p + v' dt."""
    from sfmnn.world.physics import friction_step

    p, v, a = jnp.array([[1.0, -2.0]]), jnp.array([[0.5, 0.3]]), jnp.array([[4.0, -1.5]])
    kxx, kxy, kyy, dt = 30.0, -12.0, 50.0, 0.04
    p1, v1 = friction_step(p, v, a, (jnp.array([kxx]), jnp.array([kxy]), jnp.array([kyy])), dt)
    want = np.array([0.5, 0.3]) + dt * np.linalg.solve(np.eye(2) + dt * np.array([[kxx, kxy], [kxy, kyy]]), [4.0, -1.5])
    np.testing.assert_allclose(v1[0], want, rtol=1e-5)
    np.testing.assert_allclose(p1[0], np.array([1.0, -2.0]) + dt * want, rtol=1e-5)


def test_a_slanted_wall_pushes_along_its_normal_and_rubs_along_it_for_any_batch_shape():
    """A wall along (0.6, 0.8) through the origin, walkers 0.2 m from it on its left (n = (-0.8, 0.6)):
    f = (A exp((r - d) / B) + k1 g) n - k2 g (v . t) t, t = (-n_y, n_x); positions batched (2, 3)."""
    w = WallParams(A=1000.0, B=0.08, r=0.3, k1=1.2e5, k2=2.4e5)
    wall = jnp.array([[[-60.0, -80.0], [60.0, 80.0]]])
    n, t = np.array([-0.8, 0.6]), np.array([-0.6, -0.8])
    along = np.arange(6.0).reshape(2, 3, 1) * np.array([0.6, 0.8])  # 0 .. 5 m along the wall
    p = along + 0.2 * n
    v = np.broadcast_to(np.array([1.2, -0.5]), p.shape) * np.arange(1.0, 7.0).reshape(2, 3, 1)
    f, (kxx, kxy, kyy) = wall_force(jnp.asarray(p), jnp.asarray(v), wall, w, with_friction=True)
    g = 0.1
    want = (1000.0 * np.exp(g / 0.08) + 1.2e5 * g) * n - 2.4e5 * g * (v @ t)[..., None] * t
    assert f.shape == (2, 3, 2) and kxx.shape == (2, 3)
    np.testing.assert_allclose(f, want, rtol=1e-4)
    np.testing.assert_allclose(np.stack([kxx, kxy, kyy], -1), np.broadcast_to(2.4e5 * g * np.array([t[0] ** 2, t[0] * t[1], t[1] ** 2]),
                                                                          (2, 3, 3)), rtol=1e-4)
