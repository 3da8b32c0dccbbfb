"""SFM forces against closed forms; switches that are off are exactly off."""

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
