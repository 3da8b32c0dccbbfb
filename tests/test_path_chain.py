"""Net1's compiled chain (sfmnn.predict.path_prediction.path_chain: rollout, read-out and covariance in
one call) equals the same reference functions run one by one in numpy float64, as the Predictor ran
them before (to float32's resolution): alone, late, between steps, with a robot, jointly, in halves."""

import numpy as np
import pytest

from sfmnn.predict import predictor as predictor_module
from sfmnn.predict.predictor import Predictor, _lag_bucket, _result, padded_size
from sfmnn.predict.readout import path_covariance, positions_at


@pytest.fixture(scope="module")
def net1():
    return Predictor.from_pretrained("net1")


def _reference(pred: Predictor, positions, step: float, joint=False, robot=None):
    """Predictor.predict's net1 answer through the numpy read-out: (positions (N, H, 2), covariance)."""
    hist = pred.histories(positions, dt=0.1)
    b = padded_size(hist.origin.shape[0])
    H, steps, every, times = pred._times(4.8, step)
    steps += _lag_bucket(hist.lag, hist.status, pred.dt, pred.max_gap)
    inter = None if not (joint or robot is not None) else pred._interaction(hist, b, joint, robot, 0.3, times, steps)
    flat = positions_at(_result(pred._launch(hist, None, None, b, steps, inter)), hist, 1, H, step, every, pred.dt)
    return flat.transpose(2, 0, 1), path_covariance(flat, hist, times, pred.motion_noise)


def _walkers(n: int, seed: int = 3):
    """n noisy walkers, some turning, one standing, one seen for 0.3 s, one never seen, origins 1e4 m away."""
    rng = np.random.default_rng(seed)
    t = 33
    heading, speed, turn = rng.uniform(-np.pi, np.pi, n), rng.uniform(0.6, 1.8, n), rng.uniform(-0.3, 0.3, n)
    speed[1] = 0.05
    ang = heading[:, None] + turn[:, None] * np.arange(t) * 0.1
    pos = np.cumsum(0.1 * speed[:, None, None] * np.stack([np.cos(ang), np.sin(ang)], -1), axis=1) + rng.uniform(-1e4, 1e4, (n, 1, 2))
    pos += rng.normal(0, 0.03, pos.shape)
    pos[-2, : t - 4] = np.nan
    pos[-1] = np.nan
    return pos


def _check(got, want):
    paths, cov = want
    np.testing.assert_allclose(got.positions, paths, rtol=0, atol=2e-5)  # float32 read-out of paths from 1e4 m origins
    np.testing.assert_array_equal(np.isnan(got.covariance), np.isnan(cov))
    ok = np.isfinite(cov)
    scale = np.abs(np.where(ok, cov, 0)).max(axis=(-1, -2), keepdims=True) + 1e-30  # relative to each matrix's size
    np.testing.assert_allclose(np.where(ok, got.covariance, 0) / scale, np.where(ok, cov, 0) / scale, rtol=0, atol=1e-5)


@pytest.mark.parametrize("step, lagged", [(0.1, False), (0.1, True), (0.25, True)])
def test_the_compiled_chain_is_the_reference_chain(net1, step, lagged):
    pos = _walkers(11)
    if lagged:
        pos[2, -3:] = np.nan  # dropped out: rolled out from its last detection, read between steps
    got = net1.predict(pos, dt=0.1, step=step)
    assert (got.status[[1, -1]] == ["still", "empty"]).all() and got.status[-2] == "padded"
    _check(got, _reference(net1, pos, step))
    assert (got.positions[1] == got.positions[1, :1]).all()  # the standing one held where it is


def test_with_a_robot_and_jointly(net1):
    pos = _walkers(6)
    pos[3, -2:] = np.nan
    centre = np.nanmean(pos[:, -1], axis=0)
    robot = centre + np.linspace(-3, 3, 48)[:, None] * [1.0, 0.5]
    _check(net1.predict(pos, dt=0.1, robot=robot), _reference(net1, pos, 0.1, robot=robot))
    _check(net1.predict(pos, dt=0.1, joint=True), _reference(net1, pos, 0.1, joint=True))


def test_a_big_batch_in_halves_is_the_whole(net1, monkeypatch):
    pos = _walkers(20)
    whole = net1.predict(pos, dt=0.1)
    pool, submitted = predictor_module._pool(), []

    class Counting:  # the worker threads, counting the halves handed to them
        def submit(self, fn, *args):
            submitted.append(args)
            return pool.submit(fn, *args)

    monkeypatch.setattr(predictor_module, "SPLIT", 8)  # 20 people pad to 32: two halves of 16 on the worker threads
    monkeypatch.setattr(predictor_module.os, "cpu_count", lambda: 2)
    monkeypatch.setattr(predictor_module, "_pool", lambda: Counting())
    halves = net1.predict(pos, dt=0.1)
    assert len(submitted) == 2
    np.testing.assert_array_equal(halves.positions, whole.positions)
    np.testing.assert_array_equal(halves.covariance, whole.covariance)
