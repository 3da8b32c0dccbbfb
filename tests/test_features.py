"""Features: closed-form values on straight walks, standing pedestrians, every valid t, and e_d and the
wall geometry exactly as the simulator used them."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sfmnn.data.simulate import SimConfig, simulate
from sfmnn.errors import InputError
from sfmnn.learn.features import WINDOW, array_samples, dataset_samples, valid_times, window_features
from sfmnn.learn.nets import apply, init
from sfmnn.world.physics import WallParams
from sfmnn.world.scenes import make_scene

DT = 0.1


def _walk(p0, v, n=WINDOW):
    """Positions (1, n, 2) m of a walk at constant velocity v m/s from p0."""
    return (np.asarray(p0) + np.arange(n)[:, None] * DT * np.asarray(v))[None].astype(np.float32)


@pytest.fixture(scope="module")
def cross():
    return simulate(make_scene("cross"), SimConfig(sims=40, seed=5))


def test_straight_walk_has_closed_form_features():
    v = np.array([1.2, -0.5])
    x = window_features(_walk([3.0, 4.0], v))
    np.testing.assert_allclose(x.dP[0], np.arange(WINDOW)[:, None] * DT * v, atol=1e-5)
    np.testing.assert_allclose(x.D[0], np.full(WINDOW - 1, 1.3 * DT), rtol=1e-5)
    np.testing.assert_allclose(x.dp1[0], v * DT, rtol=1e-5)
    np.testing.assert_allclose(x.e_d[0], v / 1.3, rtol=1e-5)
    assert x.d_w.shape == (1, 0) and x.n_w.shape == (1, 0, 2)


def test_window_with_unequal_steps_has_closed_form_features():
    """dP, D, dp1 and Net1's e_d of a window whose nine steps all differ: dp1 is the last step p[9] - p[8]
    (0.3, 0.4), e_d its direction (0.6, 0.8), D the step lengths in order, dP the offsets from p[0]."""
    steps = 0.1 * np.array([[1, 0], [0, 2], [3, 0], [0, -1], [2, 2], [-1, 0], [0, 3], [1, 1], [3, 4]])
    window = np.array([3.0, -2.0]) + np.vstack([np.zeros(2), np.cumsum(steps, axis=0)])
    x = window_features(window[None].astype(np.float32))
    np.testing.assert_allclose(x.dP[0], window - window[0], atol=2e-6)
    r2 = np.sqrt(2)
    np.testing.assert_allclose(x.D[0], [0.1, 0.2, 0.3, 0.1, 0.2 * r2, 0.1, 0.3, 0.1 * r2, 0.5], rtol=1e-5)
    np.testing.assert_allclose(x.dp1[0], [0.3, 0.4], rtol=1e-5)
    np.testing.assert_allclose(x.e_d[0], [0.6, 0.8], rtol=1e-5)


def test_wall_distance_and_normal_at_the_last_sample():
    walls = np.array([[[-10.0, 0.0], [10.0, 0.0]], [[5.0, -10.0], [5.0, 10.0]]])
    x = window_features(_walk([0.0, 2.0], [0.5, 0.0]), walls=walls)  # ends at (0.45, 2)
    np.testing.assert_allclose(x.d_w[0], [2.0, 4.55], rtol=1e-5)
    np.testing.assert_allclose(x.n_w[0], [[0.0, 1.0], [-1.0, 0.0]], atol=1e-6)


def test_standing_pedestrian_is_valid_input_without_nan():
    still = np.full((1, WINDOW, 2), 2.5, np.float32)
    x = window_features(still)
    assert all(np.isfinite(np.asarray(a)).all() for a in x)
    np.testing.assert_array_equal(x.e_d, 0.0)
    np.testing.assert_array_equal(x.D, 0.0)
    params = init("net1", jax.random.key(0))
    force = lambda w: jnp.sum(apply("net1", params, window_features(w)))  # noqa: E731
    assert np.isfinite(force(jnp.asarray(still)))
    assert np.isfinite(np.asarray(jax.grad(force)(jnp.asarray(still)))).all()


def test_window_features_is_pure_jax_and_jits():
    windows = np.random.default_rng(0).normal(size=(7, WINDOW, 2)).astype(np.float32)
    walls = np.array([[[0.0, -3.0], [0.0, 3.0]]], np.float32)
    eager = window_features(windows, walls=walls)
    jitted = jax.jit(window_features)(windows, None, walls)
    for a, b in zip(eager, jitted):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6)


@settings(max_examples=25, deadline=None)
@given(st.floats(-50, 50), st.floats(-50, 50), st.floats(0, 2 * np.pi))
def test_features_do_not_depend_on_where_the_walk_is(cx, cy, heading):
    v = 1.1 * np.array([np.cos(heading), np.sin(heading)])
    a, b = window_features(_walk([0.0, 0.0], v)), window_features(_walk([cx, cy], v))
    for name in ("dP", "D", "dp1", "e_d"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=2e-4)


def test_valid_times_enumerates_every_window_end():
    run, t = valid_times([12, 9, 10, 3])
    np.testing.assert_array_equal(run, [0, 0, 0, 2])
    np.testing.assert_array_equal(t, [9, 10, 11, 9])


def test_array_samples_windows_are_the_runs_own_positions():
    rng = np.random.default_rng(1)
    positions = rng.normal(size=(3, 15, 2)).astype(np.float32)
    length = np.array([15, 11, 4])
    positions[1, 11:] = np.nan
    positions[2, 4:] = np.nan
    s = array_samples(positions, length)
    assert len(s.run) == 6 + 2
    for k in range(len(s.run)):
        window = positions[s.run[k], s.t[k] - WINDOW + 1 : s.t[k] + 1]
        np.testing.assert_allclose(s.x.dP[k] + window[0], window, atol=1e-6)
    assert s.y is None


def test_goal_direction_is_the_one_the_simulator_used(cross):
    s = dataset_samples(cross, "goal")
    v = cross.velocities[s.run, s.t]
    a_o = (cross.v_d[s.run, None] * s.x.e_d - v) / cross.tau[s.run, None]
    np.testing.assert_allclose(a_o, cross.a_o[s.run, s.t], atol=2e-5)


def test_wall_features_reproduce_the_simulated_wall_force(cross):
    s = dataset_samples(cross, "goal")
    w = WallParams()
    a_w = np.sum(w.A * np.exp((w.r - s.x.d_w) / w.B)[..., None] * s.x.n_w, axis=1) / cross.m[s.run, None]
    np.testing.assert_allclose(a_w, cross.a_w[s.run, s.t], rtol=1e-4, atol=1e-6)


def test_targets_are_accel_or_force_at_each_sample(cross):
    a, f = dataset_samples(cross, "motion", "accel"), dataset_samples(cross, "motion", "force")
    np.testing.assert_allclose(a.y, (cross.a_o + cross.a_w)[a.run, a.t])
    np.testing.assert_allclose(f.y, (cross.f_o + cross.f_w)[f.run, f.t])
    np.testing.assert_allclose(f.y, a.y * a.m[:, None], rtol=1e-4, atol=1e-4)
    step = cross.positions[a.run, a.t] - cross.positions[a.run, a.t - 1]  # the last step, from the runs
    np.testing.assert_allclose(a.x.dp1, step, atol=1e-6)
    np.testing.assert_allclose(a.x.e_d, step / np.linalg.norm(step, axis=-1, keepdims=True), atol=1e-5)


def test_bad_input_is_rejected_with_a_clear_message():
    with pytest.raises(InputError, match=r"windows must have shape \(K, 10, 2\)"):
        window_features(np.zeros((3, 9, 2)))
    with pytest.raises(InputError, match="positions must be"):
        array_samples(np.zeros((2, 12)), np.array([12, 12]))
    bad = np.zeros((2, 12, 2))
    bad[1, 5] = np.nan
    with pytest.raises(InputError, match="run 1 are not finite"):
        array_samples(bad, np.array([12, 12]))
    with pytest.raises(InputError, match="lengths must lie"):
        array_samples(np.zeros((1, 12, 2)), np.array([13]))
    with pytest.raises(InputError, match="needs a navigator"):
        array_samples(np.zeros((1, 12, 2)), np.array([12]), direction="goal")
    with pytest.raises(InputError, match="unknown direction"):
        array_samples(np.zeros((1, 12, 2)), np.array([12]), direction="north")


@pytest.mark.parametrize("positions, length, words", [
    ([[["a", "b"]] * 12], [12], "positions must be numbers"),
    (np.zeros((1, 12, 2)), [11.5], "length must be whole numbers"),
    (np.zeros((1, 12, 2)), [object()], "length must be whole numbers"),
])
def test_array_samples_refuses_what_is_not_numbers(positions, length, words):
    with pytest.raises(InputError, match=words):
        array_samples(positions, length)
