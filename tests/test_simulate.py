"""The simulator against closed forms, and the paper datasets' invariants."""

import jax.numpy as jnp
import numpy as np
import pytest

from sfmnn.data.simulate import PAPER_SIMS, SimConfig, draw_runs, simulate, simulate_runs
from sfmnn.data.synthetic import TRAIN, VAL, load_dataset
from sfmnn.world.geometry import distances_normals
from sfmnn.world.scenes import make_scene


def _straight_runs(tau=0.5, v_d=1.5, m=70.0):
    """One run toward a goal so far along +x that e_d stays (1, 0), starting across it at 1 m/s."""
    return dict(m=np.array([m]), tau=np.array([tau]), v_d=np.array([v_d]), start=np.zeros((1, 2)),
                goal=np.array([[1e4, 0.0]]), goal_area=np.array([-1]), v0=np.array([[0.0, 1.0]]), split=np.array([0]))


def _velocity_error(inner_steps):
    cfg = SimConfig(sims=1, duration=5.0, inner_steps=inner_steps)
    ds = simulate_runs(make_scene("open"), _straight_runs(), cfg)
    t = np.arange(ds.length[0]) * cfg.dt
    e_d, v0 = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    closed = 1.5 * e_d + (v0 - 1.5 * e_d) * np.exp(-t / 0.5)[:, None]
    return np.abs(ds.velocities[0, : ds.length[0]] - closed).max(), ds


def test_velocity_follows_the_closed_form_and_converges_at_first_order():
    err10, ds = _velocity_error(10)
    err100, _ = _velocity_error(100)
    assert err10 < 0.01 * np.hypot(1.5, 1.0)  # integration error of 0.01 s steps
    assert 5 < err10 / err100 < 20  # ten times smaller steps, about ten times smaller error
    assert ds.length[0] == 51  # 5 s at 0.1 s, goal never reached


def test_recorded_forces_are_the_sfm_forces_at_each_sample():
    cfg = SimConfig(sims=40, seed=3)
    ds = simulate(make_scene("open"), cfg)
    for s in range(ds.sims):
        n = ds.length[s]
        p, v = ds.positions[s, :n], ds.velocities[s, :n]
        to_goal = ds.goal[s] - p
        e_d = to_goal / np.linalg.norm(to_goal, axis=-1, keepdims=True)
        expected = ds.m[s] * (ds.v_d[s] * e_d - v) / ds.tau[s]
        np.testing.assert_allclose(ds.f_o[s, :n], expected, rtol=1e-4, atol=1e-3)
        np.testing.assert_allclose(ds.a_o[s, :n], expected / ds.m[s], rtol=1e-4, atol=1e-4)
        assert np.all(ds.f_w[s, :n] == 0)
        assert np.all(np.isnan(ds.positions[s, n:]))


def test_open_dataset_follows_the_paper():
    cfg = SimConfig(sims=PAPER_SIMS["open"], seed=0)
    ds = simulate(make_scene("open"), cfg)
    dist0 = np.linalg.norm(ds.start - ds.goal, axis=-1)
    assert 8 <= dist0.min() and dist0.max() <= 10
    assert 50 <= ds.m.min() and ds.m.max() <= 90 and 0.5 <= ds.tau.min() and ds.tau.max() <= 0.9
    assert 0.5 <= ds.v_d.min() and ds.v_d.max() <= 3.0
    speed0 = np.linalg.norm(ds.velocities[:, 0], axis=-1)
    assert speed0.max() <= 1.5 + 1e-6
    # a run ends at its first sample within 0.5 m of the goal, or at 20 s (201 samples)
    last = ds.positions[np.arange(ds.sims), ds.length - 1]
    reached = np.linalg.norm(last - ds.goal, axis=-1) < 0.5
    assert np.array_equal(reached, ds.reached)
    assert np.all(ds.length[~reached] == 201)
    before = ds.positions[np.arange(ds.sims), np.maximum(ds.length - 2, 0)]
    assert np.all(np.linalg.norm(before - ds.goal, axis=-1)[ds.length > 1] >= 0.5)


@pytest.mark.parametrize("name", ["cross", "hallway"])
def test_walled_scenes_keep_off_walls_reach_the_right_goal_and_do_not_stall(name):
    scene = make_scene(name)
    ds = simulate(scene, SimConfig(sims=PAPER_SIMS[name], seed=1))
    d, _ = distances_normals(jnp.asarray(ds.positions.reshape(-1, 2)), jnp.asarray(scene.walls, dtype=jnp.float32))
    d = np.asarray(d).min(axis=-1)
    assert np.nanmin(d) > 0.15  # never closer to a wall than half the body radius
    last = ds.positions[np.arange(ds.sims), ds.length - 1]
    for s in np.flatnonzero(ds.reached):
        area = scene.areas[ds.goal_area[s]]
        assert np.all(last[s] >= np.array(area.lo) - 0.5) and np.all(last[s] <= np.array(area.hi) + 0.5)
        assert np.linalg.norm(last[s] - area.centroid) < 0.5
    fast = ds.v_d >= 1.0
    assert ds.reached[fast].mean() >= 0.95


def test_start_and_goal_areas_in_cross():
    scene = make_scene("cross")
    runs = draw_runs(scene, SimConfig(sims=500, seed=2))
    for start, g in zip(runs["start"], runs["goal_area"]):
        inside = [k for k, a in enumerate(scene.areas) if np.all(start >= a.lo) and np.all(start <= a.hi)]
        assert len(inside) == 1 and inside[0] != g
    assert set(runs["goal_area"]) == {0, 1, 2, 3}


def test_same_seed_same_bytes_different_seed_different_data(tmp_path):
    scene = make_scene("cross")
    paths = []
    for k, seed in enumerate((5, 5, 6)):
        paths.append(simulate(scene, SimConfig(sims=30, seed=seed)).save(tmp_path / f"{k}.safetensors"))
    assert paths[0].read_bytes() == paths[1].read_bytes()
    a, c = load_dataset(paths[0]), load_dataset(paths[2])
    assert not np.array_equal(a.m, c.m) and not np.allclose(a.positions[:, 0], c.positions[:, 0])


def test_chunking_changes_results_only_by_rounding(monkeypatch):
    import sfmnn.data.simulate as sim

    cfg = SimConfig(sims=200, seed=4)
    whole = simulate(make_scene("hallway"), cfg)  # one chunk of 256 runs
    monkeypatch.setattr(sim, "CHUNK", 100)  # two chunks of 128
    chunked = simulate(make_scene("hallway"), cfg)
    np.testing.assert_allclose(whole.positions, chunked.positions, atol=1e-5)  # XLA vectorises by size


def test_split_is_by_run_70_30_and_disjoint():
    ds = simulate(make_scene("open"), SimConfig(sims=101, seed=7))
    train, val = set(ds.runs(TRAIN)), set(ds.runs(VAL))
    assert not train & val and train | val == set(range(101))
    assert len(train) == 71


@pytest.mark.parametrize("bad", [dict(sims=0), dict(sims=-3), dict(tau=(0.0, 1.0)), dict(train_fraction=1.0)])
def test_bad_config_is_rejected(bad):
    from sfmnn.errors import InputError

    with pytest.raises(InputError):
        SimConfig(**bad)
