"""The covariance of a prediction (sfmnn.predict.uncertainty) and its fit to walkers
(sfmnn.experiments.calibration): closed forms, an honest filter, parameter recovery, the Predictor's
output."""

import json
from pathlib import Path

import numpy as np
import pytest

from sfmnn.cli import main
from sfmnn.errors import InputError
from sfmnn.experiments.calibration import WindowErrors, coverage, fit_motion_noise
from sfmnn.predict.predictions_io import json_data
from sfmnn.predict.predictor import Predictor
from sfmnn.predict.state_estimate import TrackingNoise, kalman_filter
from sfmnn.predict.uncertainty import MotionNoise, covariance_components, ellipse_scale, headings, position_covariance, sds, state_variance

NOISE = MotionNoise(0.2, 1.3, 0.4, 0.1, 1.5, 0.8, (1.0,), (1.0,))  # a Gaussian
MIXED = MotionNoise(0.2, 1.3, 0.4, 0.1, 1.5, 0.8, (0.2, 0.5, 0.3), (0.1, 0.6, 1.8))


def test_sds_follow_the_power_law():
    h, s = np.array([0.5, 1.0, 4.0]), np.array([0.0, 0.9, 2.9])
    along, across = sds(NOISE, h, s)
    np.testing.assert_allclose(along, 0.2 * h**1.3 * (s + 0.1) ** 0.4)
    np.testing.assert_allclose(across, 0.1 * h**1.5 * (s + 0.1) ** 0.8)
    np.testing.assert_allclose(sds(NOISE, 1.0, 0.9), (0.2, 0.1))  # the scales are the sds after 1 s at 1 m/s


def test_covariance_is_the_heading_frame_rotated():
    state = np.array([[0.01, 0.002, 0.03]])
    along, across = sds(NOISE, 2.0, 1.5)
    var = 0.01 + 2 * 2.0 * 0.002 + 4.0 * 0.03
    east = position_covariance(np.array([[[3.0, 0.0]]]), np.zeros((1, 2)), np.array([[1.5, 0.0]]), state, [2.0], NOISE)
    np.testing.assert_allclose(east[0, 0], np.diag([var + along**2, var + across**2]))
    a = np.deg2rad(30)
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    turned = position_covariance((3.0 * R[:, 0])[None, None], np.zeros((1, 2)), 1.5 * R[:, 0][None], state, [2.0], NOISE)
    np.testing.assert_allclose(turned[0, 0], R @ east[0, 0] @ R.T, atol=1e-12)
    f = MIXED.variance_factor  # a scale mixture's covariance is its second moment
    np.testing.assert_allclose(position_covariance(np.array([[[3.0, 0.0]]]), np.zeros((1, 2)), np.array([[1.5, 0.0]]), state, [2.0], MIXED),
                               f * east, rtol=1e-12)


def test_paths_sharing_a_pedestrian_s_state_are_each_its_own_covariance():
    """covariance_components' per-pedestrian form (the state and time ahead given once for its m
    paths, as for goals and modes) equals the per-path form with everything repeated, exactly, with
    lags and a pedestrian never seen."""
    rng = np.random.default_rng(4)
    n, m, h = 5, 3, 12
    flat = rng.normal(size=(h, 2, n * m)).cumsum(0)
    origin, velocity, state = rng.normal(size=(2, n)), rng.normal(size=(2, n)), np.abs(rng.normal(size=(3, n)))
    state[:, 2] = np.nan
    ahead = 0.4 * np.arange(1, h + 1)[:, None] + np.array([0.0, 0.3, 0.0, 0.1, 0.0])[None]
    each = np.repeat
    per_path = covariance_components(flat, each(origin, m, 1), each(velocity, m, 1), each(state, m, 1), each(ahead, m, 1), NOISE)
    np.testing.assert_array_equal(covariance_components(flat, origin, velocity, state, ahead, NOISE, m), per_path)
    assert np.isnan(per_path[..., 2 * m : 3 * m]).all() and np.isfinite(np.delete(per_path, np.s_[2 * m : 3 * m], -1)).all()


def test_state_variance_is_the_spread_of_the_filters_extrapolation():
    """With the filter's model true (a straight walk, white position noise, no acceleration), the
    position it extrapolates h s ahead scatters around the truth with the variance it claims."""
    rng = np.random.default_rng(0)
    noise = TrackingNoise(position=0.05, accel=0.0, initial_speed=1.5)
    n, t, dt, h = 20000, 8, 0.4, 4.8
    times = np.broadcast_to(np.arange(t) * dt, (n, t))
    v = rng.normal(0.0, 1.5, size=(n, 1))  # the filter's prior on the velocity, per axis
    truth = v * times
    z = (truth + rng.normal(0.0, 0.05, size=(n, t)))[..., None]
    p, vel, cov = kalman_filter(times, np.ones((n, t), bool), z, noise)
    err = (p + h * vel)[:, 0] - (truth[:, -1] + h * v[:, 0])
    claimed = state_variance(cov[0], h)
    assert abs(err.var() / claimed - 1) < 0.03  # 20000 draws: the variance's own sd is 1 %


def test_headings_follow_the_path():
    origin = np.zeros((2, 2))
    path = np.array([[[1, 0], [2, 0], [2, 1], [2, 1], [2, 1]],  # east, then north, then stops
                     [[0, 0], [0, 0], [0, 0], [0, 0], [0, 0]]], float)  # never moves
    u = headings(path, origin, np.array([[0.6, 0.8], [0.0, -0.5]]))
    np.testing.assert_allclose(u[0], [[1, 0], [1, 0], [0, 1], [0.6, 0.8], [0.6, 0.8]], atol=1e-5)  # stopped: the first heading
    np.testing.assert_allclose(u[1], np.tile([0.0, -1.0], (5, 1)))  # the estimated velocity's direction
    assert np.allclose(headings(path[1:], origin[1:], np.zeros((1, 2))), [1.0, 0.0])  # no direction at all: x


def test_motion_noise_checks_its_values():
    with pytest.raises(InputError, match="along_scale must be >= 0"):
        MotionNoise(along_scale=-0.1)
    with pytest.raises(InputError, match="across_time_power must be a finite number"):
        MotionNoise(across_time_power=float("nan"))
    with pytest.raises(InputError, match="sum to 1"):
        MotionNoise(mixture_weights=(0.5, 0.4), mixture_scales=(1.0, 2.0))
    with pytest.raises(InputError, match="same length"):
        MotionNoise(mixture_weights=(1.0,), mixture_scales=(1.0, 2.0))


def synthetic_errors(noise: MotionNoise, n: int, seed: int, state: bool = True) -> WindowErrors:
    """Errors drawn from the predicted distribution itself (the shape, each step's scale drawn from the
    mixture), so the fit must find noise and its ellipses must hold 39.3 / 86.5 %."""
    rng = np.random.default_rng(seed)
    ahead = np.arange(1, 13) * 0.4
    speed = rng.uniform(0.0, 2.5, n)
    state_var = rng.uniform(0.0, 0.02, (n, 1)) * (1 + ahead[None]) ** 2 * state
    sa, sc = sds(noise, ahead[None], speed[:, None])
    scale = np.asarray(noise.mixture_scales)[rng.choice(len(noise.mixture_weights), size=(n, 12), p=noise.mixture_weights)]
    along = rng.normal(size=(n, 12)) * np.sqrt(state_var + sa**2) * scale
    across = rng.normal(size=(n, 12)) * np.sqrt(state_var + sc**2) * scale
    mask = np.ones((n, 12), bool)
    mask[: n // 3, 6:] = False  # shorter futures, as in the schoeller windows
    return WindowErrors(along, across, mask, np.broadcast_to(state_var, (n, 12)), speed, ahead)


def test_fit_recovers_the_noise_it_was_drawn_from():
    fitted = fit_motion_noise(synthetic_errors(NOISE, 6000, seed=1), components=1)
    np.testing.assert_allclose(fitted.as_list(), NOISE.as_list(), rtol=0.05, atol=0.02)
    assert fitted.mixture_weights == (1.0,) and fitted.mixture_scales == pytest.approx((1.0,), abs=0.02)


def test_fit_recovers_a_scale_mixture():
    """Without state variance the overall scale can sit in the law or in the mixture: the powers, the
    weights and the products law scale x mixture scale are what the data fix."""
    fitted = fit_motion_noise(synthetic_errors(MIXED, 20000, seed=3, state=False), components=3)
    np.testing.assert_allclose([fitted.along_time_power, fitted.along_speed_power, fitted.across_time_power, fitted.across_speed_power],
                               [1.3, 0.4, 1.5, 0.8], atol=0.03)
    np.testing.assert_allclose(fitted.mixture_weights, MIXED.mixture_weights, atol=0.02)
    for d in ("along", "across"):
        got = getattr(fitted, f"{d}_scale") * np.asarray(fitted.mixture_scales)
        np.testing.assert_allclose(got, getattr(MIXED, f"{d}_scale") * np.asarray(MIXED.mixture_scales), rtol=0.06)


def test_ellipse_scale_holds_its_probability():
    for p in (0.3935, 0.8647, 0.95, 0.999):
        assert ellipse_scale(NOISE, p) == pytest.approx(np.sqrt(-2 * np.log(1 - p)), rel=1e-9)
        q = ellipse_scale(MIXED, p) ** 2 * MIXED.variance_factor  # in the shape's units
        w, s = np.asarray(MIXED.mixture_weights), np.asarray(MIXED.mixture_scales)
        assert (w * (1 - np.exp(-q / (2 * s * s)))).sum() == pytest.approx(p, abs=1e-9)
    assert MIXED.variance_factor == pytest.approx(0.2 * 0.01 + 0.5 * 0.36 + 0.3 * 3.24)
    with pytest.raises(InputError, match="strictly between 0 and 1"):
        ellipse_scale(MIXED, 1.0)


def test_coverage_of_the_true_model_is_its_own():
    for noise in (NOISE, MIXED):
        cov = coverage(synthetic_errors(noise, 20000, seed=2), noise)
        for row in cov.values():
            assert abs(row["1 sigma"] - 39.35) < 1.5 and abs(row["2 sigma"] - 86.47) < 1.0, (noise, row)
    heavy = coverage(synthetic_errors(MIXED, 20000, seed=2, state=False), MIXED)
    for row in heavy.values():  # read as one Gaussian, MIXED's covariance holds 64.8 % in its 1-sigma ellipse
        assert abs(row["gaussian 1 sigma"] - 64.8) < 1.5
    wide = coverage(synthetic_errors(NOISE, 20000, seed=2), MotionNoise(0.4, 1.3, 0.4, 0.2, 1.5, 0.8, (1.0,), (1.0,)))
    assert all(row["1 sigma"] > 55 for row in wide.values())  # twice the sds: over-covers


def test_each_reported_time_is_read_at_its_own_step_of_the_horizon():
    # 12 steps of 0.4 s; step k (0-based) has k + 1 windows scored, and only the window k walks 10 m off (outside
    # every ellipse): the count says which step each reported time was read at (1.2 s: 3rd, 2.4 s: 6th, 4.8 s: 12th),
    # and the share inside the ellipses is (k + 1 - 1) / (k + 1) of it
    n, h = 12, 12
    mask = np.arange(n)[:, None] <= np.arange(h)[None]
    along = np.where(np.eye(n, h, dtype=bool), 10.0, 0.0)
    errors = WindowErrors(along, np.zeros((n, h)), mask, np.full((n, h), 1e-4), np.full(n, 1.0), 0.4 * np.arange(1, h + 1))
    cov = coverage(errors, NOISE)
    assert list(cov) == ["1.2 s", "2.4 s", "4.8 s"]
    assert [cov[t]["n"] for t in cov] == [3, 6, 12]
    for t, k in (("1.2 s", 2), ("2.4 s", 5), ("4.8 s", 11)):
        for name in ("1 sigma", "2 sigma", "gaussian 1 sigma", "gaussian 2 sigma"):
            assert cov[t][name] == pytest.approx(100 * k / (k + 1)), (t, name)


def test_a_pedestrian_last_seen_before_t0_has_its_own_covariance_one_step_further():
    # walker 1's last detection is missing: at t0 it has been unseen for 0.1 s, so at t0 + t its covariance is the one
    # its own history (ending 0.1 s earlier) gives at t + 0.1 s, to rounding; the walker seen at t0 shifts nothing
    from test_predictor import SPEED, hand_model

    k = np.arange(10)[:, None] * 0.1
    walkers = np.stack([np.concatenate([3.0 + k * SPEED, 1.0 + k * 0.0], -1), np.concatenate([-5.0 + k * 0.0, 60.0 - k * SPEED], -1)])
    walkers[1, -1] = np.nan
    predictor = Predictor(hand_model("net1"))
    both = predictor.predict(walkers, dt=0.1)
    alone = predictor.predict(walkers[1:, :-1], dt=0.1)
    assert both.t0 == pytest.approx(alone.t0 + 0.1)
    np.testing.assert_allclose(both.covariance[1, :-1], alone.covariance[0, 1:], rtol=1e-5, atol=1e-12)  # float32, as computed
    assert np.abs(both.covariance[1] - alone.covariance[0]).max() > 0.05  # not the same step: the lag counts
    np.testing.assert_allclose(both.covariance[0], predictor.predict(walkers[:1], dt=0.1).covariance[0], rtol=1e-5, atol=1e-12)


def test_predictor_gives_a_covariance_per_position_and_per_goal():
    from test_predictor import hand_model

    k = np.arange(10)[:, None] * 0.1
    walkers = np.stack([np.concatenate([k * 1.3, k * 0.0], -1), np.concatenate([k * 0.0, -k * 1.0], -1),
                        np.full((10, 2), np.nan)])  # east, south, never seen
    pred = Predictor(hand_model("net1")).predict(walkers, dt=0.1)
    assert "_cov" not in vars(pred)  # not computed until read: a loop that never reads it does not pay
    c = pred.covariance
    assert pred.covariance is c
    assert c.shape == (3, 48, 2, 2)
    assert np.isnan(c[2]).all() and np.isfinite(c[:2]).all() and pred.status[2] == "empty"
    np.testing.assert_allclose(c[:2], np.swapaxes(c[:2], -1, -2))
    assert (np.linalg.eigvalsh(c[:2]) > 0).all()
    assert (np.diff(c[:2, :, 0, 0] + c[:2, :, 1, 1], axis=1) > 0).all()  # it grows with time
    ellipses = json_data(pred)["ellipses"]  # what `sfmnn predict` writes beside the covariances
    r = round(pred.ellipse_scale(0.8647), 6)
    assert {"probability": 0.8647, "scale": r, "radius": r} in ellipses  # "radius": the scale's earlier name
    assert pred.ellipse_scale(0.8647) == ellipse_scale(MotionNoise(), 0.8647) and 2.0 < pred.ellipse_scale(0.8647) < 2.2
    m = MotionNoise().variance_factor  # the covariance is the mixture's second moment
    along, across = sds(MotionNoise(), 4.8, 1.3)
    assert c[0, -1, 0, 0] - c[0, -1, 1, 1] == pytest.approx(m * (along**2 - across**2), rel=1e-3)  # heading east: x along (the filter estimates ~1.3 m/s)
    along, across = sds(MotionNoise(), 4.8, 1.0)
    assert c[1, -1, 1, 1] - c[1, -1, 0, 0] == pytest.approx(m * (along**2 - across**2), rel=1e-3)  # heading south: y along

    goals = np.array([[10.0, 3.0], [-4.0, -10.0]])
    net2 = Predictor(hand_model("net2"))
    a = net2.predict(walkers[:2], dt=0.1, goals=goals)
    b = net2.predict(walkers[:2], dt=0.1, goals=goals[::-1])
    assert a.goal_covariance.shape == (2, 2, 48, 2, 2)
    np.testing.assert_allclose(b.goal_covariance, a.goal_covariance[:, ::-1], rtol=1e-9)


DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "eth_ucy"


@pytest.mark.skipif(not DATA.is_dir(), reason=f"ETH/UCY data not found at {DATA}")
def test_calibrate_eth_ucy_reproduces_the_shipped_noise_and_its_documented_coverage(tmp_path, capsys):
    """`sfmnn calibrate eth-ucy`: the values fitted on all five recordings are the shipped defaults, and
    leave-one-out the prediction's own 39.3 % and 86.5 % ellipses hold 39.3 +- 8 % and 86.5 +- 3 % of the
    test positions pooled (the issue's target; docs/predictor.md), while the covariance read as one
    Gaussian holds far more than 39.3 % in its 1-sigma ellipse: the errors are heavy-tailed."""
    out = tmp_path / "cal.json"
    code = main(["calibrate", "eth-ucy", "--data-dir", str(DATA), "--out", str(out), "--json"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert json.loads(out.read_text())["pooled"] == result["pooled"]
    fitted, shipped = result["all_scenes"]["fitted"], MotionNoise()
    for name, value in fitted.items():
        np.testing.assert_allclose(value, getattr(shipped, name), atol=2e-3, err_msg=name)
    for horizon, row in result["pooled"].items():
        assert abs(row["1 sigma"] - 39.35) < 8 and abs(row["2 sigma"] - 86.47) < 3, (horizon, row)
        assert row["gaussian 1 sigma"] > 50, (horizon, row)
    assert set(result["folds"]) == {"eth", "hotel", "univ", "zara1", "zara2"}


def test_calibrate_checks_the_data_folder_first(tmp_path, capsys):
    (tmp_path / "eth" / "train").mkdir(parents=True)
    code = main(["calibrate", "eth-ucy", "--data-dir", str(tmp_path)])
    err = capsys.readouterr().err
    assert code != 0 and "eth" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
