"""The ellipses a planner reads (issue 26): Prediction.ellipses(p) gives each position's ellipse in m
and rad from the covariance's closed-form eigen-decomposition; it holds p of the predicted law (the
scale mixture, sampled); it turns with the scene; ellipse_radius is a deprecated name of the scale."""

import json
import warnings

import numpy as np
import pytest
from test_predictor import hand_model

from sfmnn.errors import InputError
from sfmnn.predict.prediction import Prediction
from sfmnn.predict.predictions_io import csv_text, json_data
from sfmnn.predict.predictor import Predictor
from sfmnn.predict.uncertainty import MotionNoise, ellipse_axes, ellipse_radius, ellipse_scale, position_covariance, sds


def rotation(a: float) -> np.ndarray:
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def walkers(angle: float = 0.0) -> np.ndarray:
    """Three walkers, 1 s at 10 Hz: along +x at 1.3 m/s, along -y at 0.8 m/s (from (2, 1) m), and one never
    seen; the scene turned by `angle` rad about the origin."""
    k = np.arange(10)[:, None] * 0.1
    pos = np.stack([np.concatenate([1.3 * k, 0 * k], -1), np.concatenate([2 + 0 * k, 1 - 0.8 * k], -1), np.full((10, 2), np.nan)])
    return pos @ rotation(angle).T


@pytest.fixture(scope="module")
def net1():
    return Predictor(hand_model("net1"))


def test_closed_form_of_diagonal_and_rotated_covariances():
    semi, angle = ellipse_axes(np.diag([4.0, 1.0]), 2.0)
    np.testing.assert_allclose(semi, [4.0, 2.0])
    np.testing.assert_allclose(angle, 0.0)
    semi, angle = ellipse_axes(np.diag([1.0, 4.0]), 2.0)  # major along y
    np.testing.assert_allclose(semi, [4.0, 2.0])
    np.testing.assert_allclose(angle, np.pi / 2)
    semi, angle = ellipse_axes(np.diag([0.25, 0.25]), 3.0)  # a circle: radius 1.5 m, angle 0
    np.testing.assert_allclose(semi, [1.5, 1.5])
    np.testing.assert_allclose(angle, 0.0)
    angles = np.deg2rad([-89.0, -45.0, 10.0, 30.0, 60.0, 90.0])
    cov = np.stack([rotation(a) @ np.diag([9.0, 1.0]) @ rotation(a).T for a in angles])  # sds 3 and 1 m, major at a
    semi, got = ellipse_axes(cov, 2.0)
    np.testing.assert_allclose(semi, np.tile([6.0, 2.0], (6, 1)), rtol=1e-12)
    np.testing.assert_allclose(got, angles, atol=1e-12)  # in (-pi/2, pi/2]: 90 deg stays +pi/2
    rng = np.random.default_rng(0)  # against numpy's eigen-decomposition, vectorised over (5, 7)
    a = rng.normal(size=(5, 7, 2, 2))
    cov = a @ np.swapaxes(a, -1, -2)
    semi, got = ellipse_axes(cov, 1.5)
    values, vectors = np.linalg.eigh(cov)
    np.testing.assert_allclose(semi, 1.5 * np.sqrt(values[..., ::-1]), rtol=1e-9, atol=1e-12)
    major = vectors[..., :, 1]
    np.testing.assert_allclose(np.abs(np.cos(got) * major[..., 0] + np.sin(got) * major[..., 1]), 1.0, atol=1e-9)
    semi, got = ellipse_axes(np.full((2, 2), np.nan), 2.0)
    assert np.isnan(semi).all() and np.isnan(got)


def test_prediction_ellipses_are_the_covariance_s_times_the_scale(net1):
    pred = net1.predict(walkers(), dt=0.1)
    semi, angle = pred.ellipses(0.95)
    assert semi.shape == (3, 48, 2) and angle.shape == (3, 48)
    assert np.isnan(semi[2]).all() and np.isnan(angle[2]).all() and pred.status[2] == "empty"
    r = pred.ellipse_scale(0.95)
    assert r == ellipse_scale(MotionNoise(), 0.95) and 3.0 < r < 3.3
    np.testing.assert_allclose(semi[:2], r * np.sqrt(np.linalg.eigvalsh(pred.covariance[:2])[..., ::-1]), rtol=1e-9)
    assert (semi[:2, :, 0] >= semi[:2, :, 1]).all() and (np.diff(semi[:2, :, 0], axis=1) > 0).all()  # grows with time
    # walking +x: the axes along and across the path; at 1.3 m/s the fitted noise strays more across it than along
    along, across = sds(MotionNoise(), 4.8, 1.3)
    assert across > along and np.allclose(angle[0, 10:], np.pi / 2, atol=1e-6)
    np.testing.assert_allclose(semi[0, -1, 0] ** 2 - semi[0, -1, 1] ** 2, r * r * MotionNoise().variance_factor * (across**2 - along**2),
                               rtol=0.05)  # the filter's speed is about 1.3 m/s
    with pytest.raises(InputError, match="no goals covariance"):
        pred.ellipses(0.95, of="goals")
    with pytest.raises(InputError, match="positions, goals or modes"):
        pred.ellipses(0.95, of="paths")
    with pytest.raises(InputError, match="strictly between 0 and 1"):
        pred.ellipses(1.0)
    modes = Predictor.from_pretrained("modes-3").predict(walkers()[:2], dt=0.1)
    semi, angle = modes.ellipses(0.95, of="modes")
    assert semi.shape == (2, 3, 48, 2) and angle.shape == (2, 3, 48)
    np.testing.assert_allclose(semi, modes.ellipse_scale(0.95) * np.sqrt(np.linalg.eigvalsh(modes.mode_covariance)[..., ::-1]), rtol=1e-9)
    entry = json_data(modes)["pedestrians"][0]["modes"][1]["ellipse"]  # each mode's own, in the JSON
    np.testing.assert_allclose(entry["semi_axes"], semi[0, 1], rtol=1e-5)
    goals = Predictor(hand_model("net2")).predict(walkers()[:2], dt=0.1, goals=np.array([[10.0, 3.0], [-4.0, -10.0]]))
    semi, angle = goals.ellipses(0.5, of="goals")
    assert semi.shape == (2, 2, 48, 2) and angle.shape == (2, 2, 48)
    np.testing.assert_allclose(semi, goals.ellipse_scale(0.5) * np.sqrt(np.linalg.eigvalsh(goals.goal_covariance)[..., ::-1]),
                               rtol=1e-9)


@pytest.mark.parametrize("p", [0.3935, 0.5, 0.8647, 0.95])
def test_the_ellipse_holds_its_probability_of_the_predicted_law(net1, p):
    """Points drawn from a position's predicted law (the scale mixture: with probability w_j Gaussian with
    s_j^2 times the shape, the covariance over sum w_j s_j^2): the fraction inside its ellipse is p."""
    pred = net1.predict(walkers(), dt=0.1)
    noise = MotionNoise()
    (semi, angle), cov = pred.ellipses(p), pred.covariance[0, 30]
    rng = np.random.default_rng(1)
    n = 200_000
    j = rng.choice(len(noise.mixture_weights), size=n, p=noise.mixture_weights)
    shape = np.linalg.cholesky(cov / noise.variance_factor)
    x = (rng.normal(size=(n, 2)) @ shape.T) * np.asarray(noise.mixture_scales)[j, None]  # offsets from the position, m
    u = x @ rotation(angle[0, 30])  # in the ellipse's own axes (major, minor)
    inside = ((u / semi[0, 30]) ** 2).sum(axis=1) <= 1
    assert inside.mean() == pytest.approx(p, abs=4 * np.sqrt(p * (1 - p) / n))  # 4 sd of the draw


def turned_prediction(pred, hist, a: float, noise=MotionNoise()) -> Prediction:
    """pred's paths and the filter's state (hist: Predictor.histories) turned by a rad about the origin,
    with the covariance computed for the turned scene."""
    R = rotation(a)
    pos, origin, velocity = pred.positions @ R.T, hist.origin @ R.T, hist.velocity @ R.T
    cov = position_covariance(pos, origin, velocity, hist.state_cov, pred.times, noise)
    return Prediction(pos, pred.times, pred.t0, pred.status, motion_noise=noise, uncertainty=lambda: (cov, None, None))


def test_turning_the_scene_turns_the_ellipses(net1):
    """The covariance follows each path's heading, so turning the scene by a turns every ellipse by a (its
    semi-axes unchanged). The paths are turned by hand: the networks' own heading dependence is another
    matter (issue 26, item 5)."""
    pred = net1.predict(walkers(), dt=0.1)
    hist = net1.histories(walkers(), dt=0.1)
    s0, a0 = turned_prediction(pred, hist, 0.0).ellipses(0.95)
    np.testing.assert_allclose(s0, pred.ellipses(0.95)[0], rtol=1e-5, equal_nan=True)  # the Predictor's covariance (float32)
    for a in np.deg2rad([35.0, 90.0, -120.0]):
        s1, a1 = turned_prediction(pred, hist, a).ellipses(0.95)
        np.testing.assert_allclose(s1[:2], s0[:2], rtol=1e-9)
        diff = np.angle(np.exp(2j * (a1[:2] - a0[:2] - a))) / 2  # an axis's angle counts modulo pi
        np.testing.assert_allclose(diff, 0.0, atol=1e-9)
        assert (a1[:2] > -np.pi / 2).all() and (a1[:2] <= np.pi / 2).all()


def test_ellipse_radius_is_a_deprecated_name_of_the_scale(net1):
    pred = net1.predict(walkers(), dt=0.1)
    with pytest.warns(DeprecationWarning, match="use ellipse_scale"):
        assert pred.ellipse_radius(0.95) == pred.ellipse_scale(0.95)
    with pytest.warns(DeprecationWarning, match="use ellipse_scale"):
        assert ellipse_radius(MotionNoise(), 0.5) == ellipse_scale(MotionNoise(), 0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # writing the files uses the new name
        json_data(pred), csv_text(pred)


def test_json_and_csv_give_the_ellipses_with_their_units(net1):
    pred = net1.predict(walkers(), dt=0.1)
    semi, angle = pred.ellipses(0.95)
    data = json.loads(json.dumps(json_data(pred, ["a", "b", "c"])))
    assert data["units"]["positions"] == "m" and "rad" in data["units"]["ellipse"] and data["units"]["t0"] == "s"
    e = data["pedestrians"][0]["ellipse"]
    assert e["probability"] == 0.95 and data["pedestrians"][2]["ellipse"] is None  # "empty": unknown
    np.testing.assert_allclose(e["semi_axes"], semi[0], rtol=1e-5)
    np.testing.assert_allclose(e["angle"], angle[0], atol=1e-6)
    assert {"probability": 0.95, "scale": round(pred.ellipse_scale(0.95), 6), "radius": round(pred.ellipse_scale(0.95), 6)} \
        in data["ellipses"]
    lines = csv_text(pred).splitlines()
    assert lines[0].endswith("cov_yy,ellipse95_major_m,ellipse95_minor_m,ellipse95_angle_rad")
    rows = np.array([[float(v) for v in line.split(",")[9:12]] for line in lines[49:97]])  # pedestrian 1
    np.testing.assert_allclose(rows[:, :2], semi[1], rtol=1e-5)
    np.testing.assert_allclose(rows[:, 2], angle[1], atol=1e-6)
    assert lines[-1].endswith(",empty,,,,,,")
