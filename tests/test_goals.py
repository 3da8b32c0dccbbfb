"""The GPB1 goal estimator (sfmnn.predict.goals) and its experiments (sfmnn.experiments.goal_experiments)."""

import json
import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sfmnn.data.simulate import SimConfig, simulate_runs
from sfmnn.errors import InputError
from sfmnn.experiments.goal_experiments import accuracy, correct, goals_report
from sfmnn.learn.features import WINDOW
from sfmnn.learn.model import Model
from sfmnn.learn.nets import NetSpec, init
from sfmnn.learn.train_config import History, TrainConfig
from sfmnn.predict.goals import (
    STOP,
    GoalConfig,
    GoalState,
    ModeModel,
    make_estimator,
    net2_mode,
    sfm_mode,
)
from sfmnn.world.scenes import make_scene

DT = 0.1
FAR = np.array([[20.0, 0.0], [0.0, 20.0]])  # two goals 28 m apart, seen from the origin 90 degrees apart


@pytest.fixture(scope="module")
def open_nav():
    return make_scene("open").navigator()


@pytest.fixture(scope="module")
def cross():
    scene = make_scene("cross")
    return scene, scene.navigator()


def _untrained_net2() -> Model:
    spec = NetSpec("net2")
    params = {k: np.asarray(v) for k, v in init(spec, jax.random.key(0)).items()}
    return Model(spec, params, TrainConfig(net="net2", epochs=1), History(np.zeros(1), np.zeros(1)), {},
                 {"data": {"scene": "cross", "sims": 40, "seed": 3}})


def _open_walks(goal_index, v0, v_d=1.4, tau=0.6, m=70.0):
    """SFM runs in open space from the origin toward FAR[goal_index], recorded by the project's simulator."""
    n = len(goal_index)
    runs = dict(m=np.full(n, m), tau=np.full(n, tau), v_d=np.full(n, v_d), start=np.zeros((n, 2)),
                goal=FAR[goal_index], goal_area=np.full(n, -1), v0=np.asarray(v0, float), split=np.zeros(n, np.int8))
    data = simulate_runs(make_scene("open"), runs, SimConfig(sims=n, duration=6.0))
    return data, runs


def test_straight_walks_raise_the_true_goal_monotonically_toward_one(open_nav):
    goal_index = np.array([0, 1, 0, 1])
    v0 = [[1.4, 0.0], [0.0, 1.4], [0.0, 0.0], [0.0, 0.0]]  # at speed along the goal, and from rest
    data, runs = _open_walks(goal_index, v0)
    est = make_estimator(open_nav, FAR, sfm_mode(runs["m"], runs["tau"], runs["v_d"]), GoalConfig(obs_noise=0.01))
    mu = np.asarray(est.run(data.positions).probabilities)
    true = mu[np.arange(4), :, goal_index]  # (4, T)
    assert np.all(true[:, :WINDOW] == pytest.approx(0.5))  # uniform until the window is full
    assert np.all(np.diff(true[:, WINDOW - 1 :], axis=1) >= -1e-6)
    assert np.all(true[:, WINDOW + 5] > 0.9) and np.all(true[:, -1] > 0.99)


def test_update_matches_a_hand_computed_two_mode_example(open_nav):
    @dataclass(frozen=True)
    class ConstantForce:  # mode j pushes with theta[j], whatever the goal direction
        def __call__(self, theta, p, v, window, e_d, walls):
            return jnp.broadcast_to(theta, e_d.shape)

    T = [[0.9, 0.1], [0.2, 0.8]]
    floor = 1e-3
    cfg = GoalConfig(obs_noise=math.sqrt(2e-4), accel_noise=0.0, floor=floor)
    mode = ModeModel(ConstantForce(), jnp.array([[0.0, 0.0], [2.0, 0.0]]), "constant")
    est = make_estimator(open_nav, FAR, mode, cfg, transition=T)
    P = jnp.diag(jnp.array([1e-4, 1e-4, 1e-2, 1e-2]))[None]
    state = GoalState(x=jnp.array([[0.0, 0.0, 1.0, 0.0]]), P=P, mu=jnp.array([[0.3, 0.7]]), loglik=jnp.zeros((1, 2)),
                      window=jnp.zeros((1, WINDOW, 2)), count=jnp.array([WINDOW], jnp.int32))
    new = est.update(state, jnp.array([[0.11, 0.0]]))
    # by hand, per axis x: P- = [[1e-4 + dt^2 1e-2, dt 1e-2], [dt 1e-2, 1e-2]] = [[2e-4, 1e-3], [1e-3, 1e-2]],
    # S = 2e-4 + R = 4e-4, K = [0.5, 2.5]; mode 1 predicts p = 0.1, mode 2 p = 0.1 + 2 dt^2/2 = 0.11:
    # innovations 0.01 and 0; prior sum_i mu_i T[i, j] = (0.41, 0.59).
    S = 4e-4
    loglik = [-0.5 * 1e-4 / S - math.log(2 * math.pi * S), -math.log(2 * math.pi * S)]
    post1 = 0.41 * math.exp(loglik[0]) / (0.41 * math.exp(loglik[0]) + 0.59 * math.exp(loglik[1]))
    mu1 = floor + (1 - 2 * floor) * post1
    mu2 = 1 - mu1
    x1, x2 = np.array([0.105, 0.0, 1.025, 0.0]), np.array([0.11, 0.0, 1.2, 0.0])  # x_j = x_j^- + K nu_j
    x = mu1 * x1 + mu2 * x2
    spread = mu1 * np.outer(x1 - x, x1 - x) + mu2 * np.outer(x2 - x, x2 - x)
    P_upd = np.zeros((4, 4))
    P_upd[np.ix_([0, 2], [0, 2])] = P_upd[np.ix_([1, 3], [1, 3])] = [[1e-4, 5e-4], [5e-4, 7.5e-3]]  # (I - KH) P-
    np.testing.assert_allclose(np.asarray(new.loglik)[0], loglik, rtol=1e-5)
    np.testing.assert_allclose(np.asarray(new.mu)[0], [mu1, mu2], rtol=1e-5)
    np.testing.assert_allclose(np.asarray(new.x)[0], x, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(np.asarray(new.P)[0], P_upd + spread, rtol=1e-4, atol=1e-9)
    np.testing.assert_allclose(np.asarray(new.window)[0, -1], x[:2], rtol=1e-5)
    assert int(new.count[0]) == WINDOW + 1


def test_probabilities_sum_to_one_and_stay_finite_on_noisy_repeated_and_jumping_observations(cross):
    scene, nav = cross
    rng = np.random.default_rng(0)
    T = 80
    walk = np.cumsum(rng.normal(0, 0.1, (6, T, 2)), axis=1) + np.array([0.0, 8.0])
    walk[0] = walk[0, :1]  # standing still: the same observation every step
    walk[1, 40:] += 25.0  # a jump far outside the building
    walk[2, 30:] = walk[2, 29] + rng.normal(0, 0.5, (T - 30, 2))  # very noisy
    walk[3, 20:30] = np.nan  # not observed for a second
    walk[4, 50] = [1e4, -1e4]  # one wild outlier
    walk = walk.astype(np.float32)
    floor = GoalConfig().floor
    for mode in (net2_mode(_untrained_net2()), sfm_mode(np.full(6, 70.0), np.full(6, 0.7), np.full(6, 1.5))):
        est = make_estimator(nav, scene.goal_points, mode, GoalConfig(stop_mode=True))
        track = est.run(walk)
        mu = np.asarray(track.probabilities)
        assert mu.shape == (6, T, 5) and est.names[-1] == STOP
        assert np.isfinite(mu).all() and np.allclose(mu.sum(-1), 1.0, atol=1e-5)
        assert mu.min() >= floor * (1 - 1e-3)
        assert all(np.isfinite(np.asarray(a)).all() for a in track.state)
        paths = np.asarray(est.predict(track.state, steps=12).paths)
        assert paths.shape == (6, 5, 12, 2) and np.isfinite(paths).all()


def test_batch_run_equals_online_updates_and_missing_samples_change_nothing(cross):
    scene, nav = cross
    rng = np.random.default_rng(1)
    obs = (np.cumsum(rng.normal(0, 0.12, (3, 30, 2)), axis=1) + [0.0, 8.0]).astype(np.float32)
    obs[1, 12] = np.nan
    est = make_estimator(nav, scene.goal_points, net2_mode(_untrained_net2()))
    track = est.run(obs)
    state = est.init(3)
    for k in range(obs.shape[1]):
        state = est.update(state, obs[:, k])
    for a, b in zip(track.state, state):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)
    mu = np.asarray(track.probabilities)
    np.testing.assert_array_equal(mu[1, 12], mu[1, 11])  # not observed: unchanged
    assert int(state.count[1]) == 29


def test_predictions_are_nan_until_ten_samples_then_continue_the_true_walk(open_nav):
    v_d = np.array([1.2])
    est = make_estimator(open_nav, FAR, sfm_mode([70.0], [0.6], v_d), GoalConfig(obs_noise=0.01))
    walk = (np.arange(20)[:, None] * DT * v_d * [1.0, 0.0])[None].astype(np.float32)  # at v_d toward FAR[0]
    early = est.predict(est.run(walk[:, : WINDOW - 1]).state, steps=5)
    assert np.isnan(np.asarray(early.paths)).all()
    late = est.predict(est.run(walk).state, steps=30)
    expected = walk[0, -1] + np.arange(1, 31)[:, None] * DT * v_d * [1.0, 0.0]
    np.testing.assert_allclose(np.asarray(late.paths)[0, 0], expected, atol=5e-3)
    assert float(late.probabilities[0, 0]) > 0.95


def test_stop_mode_wins_for_a_pedestrian_coming_to_a_halt(open_nav):
    tau = 0.6
    t = np.arange(40) * DT
    x = 1.5 * tau * (1 - np.exp(-t / tau))  # v = 1.5 exp(-t / tau): relaxing with e_d = 0
    walk = np.stack([x, 0 * x], -1)[None].astype(np.float32)
    est = make_estimator(open_nav, FAR, sfm_mode([70.0], [tau], [1.5]), GoalConfig(obs_noise=0.005, stop_mode=True))
    mu = np.asarray(est.run(walk).probabilities)[0]
    assert est.names == ("goal_0", "goal_1", STOP)
    assert mu[-1].argmax() == 2 and mu[-1, 2] > 0.9


def test_bad_input_is_rejected_with_a_named_error(open_nav):
    mode = sfm_mode([70.0, 70.0], [0.6, 0.6], [1.2, 1.2])
    with pytest.raises(InputError, match="goals must be"):
        make_estimator(open_nav, np.zeros((3,)), mode)
    with pytest.raises(InputError, match="transition"):
        make_estimator(open_nav, FAR, mode, transition=[[0.5, 0.4], [0.5, 0.5]])
    with pytest.raises(InputError, match="pedestrians"):
        make_estimator(open_nav, np.zeros((3, 2, 2)), mode)
    with pytest.raises(InputError, match="for 2 pedestrians"):
        make_estimator(open_nav, FAR, mode).init(5)
    with pytest.raises(InputError, match="obs_noise"):
        GoalConfig(obs_noise=0.0)
    with pytest.raises(InputError, match="net2"):
        net2_mode(Model(NetSpec("net1"), {}, TrainConfig(), History(np.zeros(1), np.zeros(1)), {}, {}))


def test_accuracy_is_strict_and_reads_times_and_fractions():
    prob = np.full((2, 21, 3), 1 / 3)  # two runs of 21 samples; ties count as wrong
    prob[0, 10:] = [0.6, 0.3, 0.1]  # run 0 right from 1.0 s
    prob[1, 15:] = [0.1, 0.2, 0.7]  # run 1 (truth 1) wrong throughout
    truth, length = np.array([0, 1]), np.array([21, 11])
    ok = correct(prob, truth)
    assert not ok[:, :10].any() and ok[0, 10:].all() and not ok[1].any()
    acc = accuracy(prob, truth, length, DT)
    assert acc["accuracy_at"] == {"1.0": 0.5, "2.0": 0.5, "3.0": 0.5, "4.0": 0.5}
    assert acc["accuracy_at_fraction"] == {"0.25": 0.0, "0.5": 0.5, "0.75": 0.5}
    # the curves credit a tie 1/m: the warm-up (every goal at its prior 1/3) sits at chance, not at 0
    t, curve = acc["curve_time"]
    assert acc["warmup_samples"] == 10 and t[:10] == pytest.approx(np.arange(10) * DT)
    assert curve[:10] == [1 / 3] * 10 and curve[15:] == [0.5] * 6
    assert curve[10:15] == pytest.approx([(1 + 1 / 3) / 2] * 5)  # run 0 right, run 1 still at its prior
    f, by_fraction = acc["curve_fraction"]
    assert by_fraction[0] == 1 / 3  # f = 0: both runs at their first sample, in warm-up
    prob[1, 12, :] = [0.4, 0.4, 0.2]  # run 1's true goal tied with another for the top: half credit
    assert accuracy(prob, truth, length, DT)["curve_time"][1][12] == (1 + 0.5) / 2


def test_goals_report_has_the_cli_fields_and_writes_figures(tmp_path):
    report = goals_report(_untrained_net2(), "cross", runs=6, noise=0.01, out=tmp_path)
    json.dumps(report, allow_nan=False)  # what the CLI prints
    assert report["runs"] == 6 and report["noise_m"] == 0.01
    for part in (report, report["oracle"]):
        assert set(part["accuracy_at"]) == {"1.0", "2.0", "3.0", "4.0"}
        assert set(part["accuracy_at_fraction"]) == {"0.25", "0.5", "0.75"}
        assert all(0 <= v <= 1 for v in list(part["accuracy_at"].values()) + list(part["accuracy_at_fraction"].values()))
    assert set(report["multimodal"]["net2"]["1.0"]) == {"known_goal", "most_probable", "best_of_k", "probability_weighted", "windows"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["goals_cross_noise0.01_accuracy.png", "goals_cross_noise0.01_example.png"]
