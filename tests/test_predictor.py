"""Predictor: oracles (constant-velocity equilibrium, the rollout itself, sfmnn.predict.goals' filter), the
rules for degenerate histories, resampling, frames far from the origin, and bad input."""

from dataclasses import replace

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import sfmnn.predict.predictor as P
from sfmnn.errors import InputError
from sfmnn.learn.model import Model
from sfmnn.learn.nets import NetSpec, init, velocity_term
from sfmnn.learn.train_config import History, TrainConfig
from sfmnn.predict import goals, goals_kernel, histories
from sfmnn.predict.dynamics import rollout
from sfmnn.predict.path_prediction import path_chain
from sfmnn.predict.predictor import Prediction, Predictor
from sfmnn.predict.state_estimate import TrackingNoise, kalman_weights
from sfmnn.world.navigation import build_navigator
from sfmnn.world.scenes import make_scene

DT = 0.1
SPEED = 1.3  # m/s, the hand-set networks' equilibrium speed


def hand_model(kind: str = "net1", speed: float = SPEED, seed: int = 0) -> Model:
    """A network whose parameters are set by hand: the velocity layers read the velocity (nets' "physical"
    start, tau = 1 s) and the speed layer is constant (W_v = 0), equal to the velocity term of a walk at
    `speed`: a pedestrian walking at `speed` toward e_d feels no force, so it keeps its velocity."""
    spec = NetSpec(kind)
    params = {k: np.asarray(v) for k, v in init(spec, jax.random.key(seed), "physical").items()}
    walk = np.zeros((1, 10, 2), np.float32)
    walk[0, :, 0] = speed * DT * np.arange(10)
    u = float(velocity_term({k: jnp.asarray(v) for k, v in params.items()}, jnp.asarray(walk))[0, 0])
    params["W_v"] = np.zeros((9, 10), np.float32)
    params["w_vs"] = np.full(10, u / 5.0, np.float32)  # sigmoid(0) = 0.5, ten units: s = u
    config = TrainConfig(net=kind, epochs=1, frame=spec.frame)
    return Model(spec, params, config, History(np.zeros(1, np.float32), np.zeros(1, np.float32)), {},
                 {"dt": DT, "mass_ref": 70.0})


def random_model(kind: str, seed: int = 1, frame: str = "axes") -> Model:
    """Untrained "glorot" weights: a network that is not in any equilibrium (for the rollout oracle);
    frame: its per-axis layers' (nets.NetSpec), with unequal wall scales for Net2 there."""
    m = hand_model(kind)
    params = {k: np.asarray(v) for k, v in init(NetSpec(kind), jax.random.key(seed), "glorot").items()}
    params["w_vs"] = params["w_vs"] * 3
    if frame == "motion" and kind == "net2":
        params["w_fs"] = np.array([0.7, 1.6], np.float32)
    return Model(NetSpec(kind, frame=frame), params, replace(m.config, frame=frame), m.history, m.metrics, m.context)


@pytest.fixture(scope="module")
def net1():
    return Predictor(hand_model("net1"))


@pytest.fixture(scope="module")
def net2():
    return Predictor(hand_model("net2"))


def walk(n=1, T=10, dt=DT, speed=SPEED, heading=0.0, start=(0.0, 0.0)):
    """Straight walks (n, T, 2) m at constant speed, the last sample at start + speed * (T-1) dt."""
    t = np.arange(T) * dt
    v = speed * np.array([np.cos(heading), np.sin(heading)])
    return np.repeat((np.asarray(start) + t[:, None] * v)[None], n, axis=0)


def filtered(pos, dt=DT):
    """The Predictor's state estimate for regular histories (n, T, 2): the position (n, 2) and the
    window (n, 10, 2) on the straight line through it, from sfmnn.predict.state_estimate directly."""
    n, t, _ = pos.shape
    wp, wv, _ = kalman_weights(np.arange(t)[None].repeat(n, 0) * dt, np.ones((n, t), bool), TrackingNoise())
    rel = pos - pos[:, -1:]
    p = pos[:, -1] + np.einsum("nt,ntc->nc", wp, rel)
    v = np.einsum("nt,ntc->nc", wv, rel)
    return p, p[:, None] + ((np.arange(10) - 9) * DT)[None, :, None] * v[:, None]


# ---------------------------------------------------------------------------------------------
# oracles


def test_straight_walker_at_equilibrium_keeps_its_velocity(net1):
    # along an axis (the velocity layers are per axis: the equilibrium is exact there)
    headings = np.array([0.0, np.pi / 2, np.pi])
    pos = np.concatenate([walk(1, heading=h, start=(2.0, -1.0)) for h in headings])
    pred = net1.predict(pos)
    v = SPEED * np.stack([np.cos(headings), np.sin(headings)], -1)
    want = pos[:, -1:] + np.arange(1, 49)[None, :, None] * DT * v[:, None]
    assert pred.positions.shape == (3, 48, 2)
    np.testing.assert_allclose(pred.positions, want, atol=2e-4)
    assert list(pred.status) == ["ok"] * 3
    np.testing.assert_allclose(pred.times, np.arange(1, 49) * DT)
    assert pred.t0 == pytest.approx(0.9)
    assert pred.goal_paths is None and pred.goal_probs is None


def test_same_as_the_rollout_itself():
    m = random_model("net1")
    rng = np.random.default_rng(0)
    pos = walk(5, heading=0.3) + rng.normal(0, 0.03, (5, 10, 2)) + rng.uniform(-5, 5, (5, 1, 2))
    pred = Predictor(m, still_speed=0.0).predict(pos)
    ref = np.asarray(rollout(m.spec, m.params, filtered(pos)[1].astype(np.float32)))
    np.testing.assert_allclose(pred.positions, ref, atol=1e-4)
    # the network never saw the raw window: from it the answer differs by decimetres
    raw = np.asarray(rollout(m.spec, m.params, pos.astype(np.float32)))
    assert np.abs(pred.positions - raw).max() > 0.1


def test_net2_with_walls_same_as_the_rollout_itself():
    m = random_model("net2")
    scene = make_scene("cross")
    nav = build_navigator(scene.walls)
    pos = walk(2, heading=np.pi / 2, start=(0.3, -7.0))
    predictor = Predictor(m)
    pred = predictor.predict(pos, walls=scene.walls, goals=scene.goal_points)
    # the predictor dropped the nodes outside the crossing (no goal is reachable from them), and
    # still gives the full navigator's answer
    used = min(n.nodes.shape[0] for _, n in predictor._navs.values())
    assert 0 < used < nav.nodes.shape[0]
    K = len(scene.goal_points)
    for i in range(2):
        window = filtered(pos[i : i + 1])[1]
        ref = np.asarray(rollout(m.spec, m.params, np.repeat(window, K, 0).astype(np.float32), nav=nav,
                                 goal=scene.goal_points))
        np.testing.assert_allclose(pred.goal_paths[i], ref, atol=1e-4)


@pytest.mark.parametrize("walls", [False, True])
@pytest.mark.parametrize("history", ["full", "gaps", "one step after the warm-up"])
@pytest.mark.parametrize("window", ["filtered", "observed"])
def test_fast_goal_filter_equals_sfmnn_goals(walls, history, window):
    # "full": the warm-up is the closed-form linear map; "gaps" (samples missing in the first
    # second): it runs step by step; both must equal sfmnn.predict.goals
    check_goal_filter(walls, history, window, "axes")


@pytest.mark.parametrize("walls", [False, True])
@pytest.mark.parametrize("history", ["full", "gaps"])
def test_fast_goal_filter_equals_sfmnn_goals_in_the_motion_frame(walls, history):
    check_goal_filter(walls, history, "filtered", "motion")


def check_goal_filter(walls, history, window, frame):
    from sfmnn.predict.goals import GoalConfig

    m = random_model("net2", seed=3, frame=frame)
    pred = Predictor(m, goal_config=GoalConfig(window=window))
    rng = np.random.default_rng(1)
    scene = make_scene("cross")
    T = 11 if history == "one step after the warm-up" else 30
    pos = walk(6, T=T, heading=np.pi / 2, start=(0.0, -6.0)) + rng.normal(0, 0.03, (6, T, 2))
    if history == "gaps":
        pos[1, 3] = pos[4, 0] = pos[4, 7] = np.nan
    g = np.broadcast_to(scene.goal_points, (6, 4, 2))
    hist = histories.prepare(pos, DT, None, DT, pred.goal_steps, pred.max_gap, pred.still_speed)
    frame, goal = pred._frame(hist, g, scene.walls if walls else None, 8)
    fast = np.asarray(pred._goal_probabilities(hist, goal, 8, frame)).T[:6]
    obs, nav, _, _ = pred._filter_observations(hist, 8, frame)
    est = goals.make_estimator(nav, goal, goals.net2_mode(pred.model), pred.goal_config)
    ref = np.asarray(est.run(obs.transpose(2, 0, 1)).state.mu)[:6]
    assert not np.allclose(ref, 0.25)  # the filter did move the probabilities
    np.testing.assert_allclose(fast, ref, atol=2e-4)


def test_warmup_map_equals_the_filter_run_step_by_step():
    # the closed-form warm-up against gpb1's own step-by-step warm-up: same probabilities
    from sfmnn.predict.goals import GoalConfig

    m = random_model("net2", seed=3)
    cfg = GoalConfig()
    c = goals_kernel.filter_consts(cfg, 3)
    rng = np.random.default_rng(2)
    obs = np.cumsum(rng.normal(0.1, 0.05, (20, 2, 8)), axis=0).astype(np.float32)
    goal = rng.normal(0, 8, (8, 3, 2)).astype(np.float32)
    p = {k: jnp.asarray(v) for k, v in m.params.items()}
    args = (p, jnp.float32(1.0), obs, goal, None, None, c)
    linear = np.asarray(goals_kernel.gpb1(m.spec, True, True, *args))
    stepwise = np.asarray(goals_kernel.gpb1(m.spec, True, False, *args))
    assert not np.allclose(stepwise, 1 / 3)
    np.testing.assert_allclose(linear, stepwise, atol=1e-5)


# ---------------------------------------------------------------------------------------------
# histories


def test_resampled_history_gives_nearly_the_same_prediction(net1):
    # a gently curving walk observed at 0.4 s and at 0.1 s over the same 3.2 s
    def arc(dt):
        t = np.arange(0, 3.2 + 1e-9, dt)
        a = 0.05 * t
        return (10.0 * np.stack([np.sin(a), 1 - np.cos(a)], -1) * SPEED / 0.5)[None]

    fine, coarse = net1.predict(arc(0.1), dt=0.1), net1.predict(arc(0.4), dt=0.4)
    assert fine.t0 == pytest.approx(coarse.t0)
    # linear resampling follows the chords: the last direction lags the arc's by about
    # 0.05 rad/s x 0.4 s / 2 = 0.01 rad, i.e. 6 cm over the 6.2 m predicted
    assert np.abs(fine.positions - coarse.positions).max() < 0.06
    straight = walk(1, T=9, dt=0.4, heading=0.3)
    np.testing.assert_allclose(net1.predict(straight, dt=0.4).positions,
                               net1.predict(walk(1, T=33, dt=0.1, heading=0.3), dt=0.1).positions, atol=1e-5)


def test_nan_gaps_are_interpolated(net1):
    pos = walk(1, T=20)
    gappy = pos.copy()
    gappy[0, [3, 4, 11, 15]] = np.nan
    gappy[0, 7, 1] = np.nan  # one coordinate missing: the sample is missing
    # a straight walk: the filter finds the same state from fewer samples (but for its prior's pull)
    np.testing.assert_allclose(net1.predict(gappy).positions, net1.predict(pos).positions, atol=1e-4)


def test_too_short_and_empty_histories(net1):
    pos = walk(4, T=10)
    pos[0, :-1] = np.nan  # one sample: stands still there
    pos[1] = np.nan  # nothing known: zeros, flagged
    pos[2, :-2] = np.nan  # two samples 0.1 s apart: the window is the line through the filter's state
    pred = net1.predict(pos)
    assert list(pred.status) == ["short", "empty", "padded", "ok"]
    assert np.isfinite(pred.positions).all()
    np.testing.assert_allclose(pred.positions[0], np.repeat(pos[0, -1:], 48, 0))
    np.testing.assert_array_equal(pred.positions[1], 0.0)
    ref = np.asarray(rollout(net1.model.spec, net1.model.params, filtered(pos[2:3, -2:])[1].astype(np.float32)))
    np.testing.assert_allclose(pred.positions[2], ref[0], atol=2e-4)
    # from two samples the velocity prior (sd 1.5 m/s) pulls the start speed down by ~3 % (the hand
    # network then relaxes it back toward its equilibrium speed); from ten samples by nothing visible
    assert 0.98 < pred.positions[2, -1, 0] / pred.positions[3, -1, 0] < 0.999


def test_history_of_zero_samples_and_zero_pedestrians(net1):
    pred = net1.predict(np.zeros((2, 0, 2)))
    assert list(pred.status) == ["empty", "empty"] and np.isfinite(pred.positions).all()
    pred = net1.predict(np.zeros((0, 10, 2)), horizon=1.0)
    assert pred.positions.shape == (0, 10, 2) and pred.status.shape == (0,)


def test_standing_pedestrian_stays(net1):
    rng = np.random.default_rng(2)
    pos = np.array([3.0, 4.0]) + rng.normal(0, 0.01, (1, 10, 2))  # detection noise, no motion
    pred = net1.predict(pos)
    assert list(pred.status) == ["still"]
    # it stands at the filter's estimate, nearer the true position than the last detection
    np.testing.assert_allclose(pred.positions[0], np.repeat(filtered(pos)[0], 48, 0))
    assert np.hypot(*(pred.positions[0, 0] - [3.0, 4.0])) < np.hypot(*(pos[0, -1] - [3.0, 4.0]))


def test_far_from_the_origin_the_prediction_shifts_with_the_input(net1, net2):
    rng = np.random.default_rng(3)
    pos = walk(3, heading=1.0) + rng.normal(0, 0.02, (3, 10, 2))
    shift = np.array([1e6, -2e6])
    near, far = net1.predict(pos), net1.predict(pos + shift)
    np.testing.assert_allclose(far.positions - shift, near.positions, atol=1e-6)
    scene = make_scene("cross")
    pos = walk(2, heading=np.pi / 2, start=(0.0, -6.0))
    near = net2.predict(pos, walls=scene.walls, goals=scene.goal_points)
    far = net2.predict(pos + shift, walls=scene.walls + shift, goals=scene.goal_points + shift)
    np.testing.assert_allclose(far.goal_paths - shift, near.goal_paths, atol=1e-4)
    np.testing.assert_allclose(far.goal_probs, near.goal_probs, atol=1e-4)
    near = net2.predict(pos, goals=scene.goal_points)  # no walls: each pedestrian's own frame
    far = net2.predict(pos + shift, goals=scene.goal_points + shift)
    np.testing.assert_allclose(far.goal_paths - shift, near.goal_paths, atol=1e-6)


def test_unsorted_and_duplicated_time_stamps(net1):
    pos = walk(1, T=12)
    t = np.arange(12) * DT
    ref = net1.predict(pos, times=t).positions
    perm = np.random.default_rng(4).permutation(12)
    np.testing.assert_allclose(net1.predict(pos[:, perm], times=t[perm]).positions, ref, atol=1e-9)
    # a duplicated time stamp: the sample given last counts
    wrong = pos[:, 5] + 1.0
    dup = np.concatenate([pos[:, :5], wrong[:, None], pos[:, 5:]], axis=1)
    t_dup = np.concatenate([t[:5], t[5:6], t[5:]])
    np.testing.assert_allclose(net1.predict(dup, times=t_dup).positions, ref, atol=1e-9)
    # per-pedestrian time stamps, NaN = missing
    t2 = np.stack([t, t + 0.05])
    t2[1, 3] = np.nan
    pred = net1.predict(np.concatenate([pos, pos]), times=t2)
    assert pred.t0 == pytest.approx(t[-1] + 0.05) and np.isfinite(pred.positions).all()


def test_a_pedestrian_seen_earlier_is_read_at_everyone_s_times(net1):
    pos = walk(2, T=12)
    pos[1, -1] = np.nan  # pedestrian 1 was last seen one step before t0
    pred = net1.predict(pos)
    own = net1.predict(pos[1:, :-1], horizon=4.9)  # its own prediction, one step longer
    np.testing.assert_allclose(pred.positions[1], own.positions[0, 1:], atol=1e-5)
    np.testing.assert_allclose(pred.positions[0], net1.predict(pos[:1]).positions[0], atol=1e-5)  # the one seen at t0 as alone
    modes = Predictor.from_pretrained("modes-3")
    both, late = modes.predict(pos), modes.predict(pos[1:, :-1], horizon=4.9)
    np.testing.assert_allclose(both.mode_paths[1], late.mode_paths[0, :, 1:], atol=1e-5)  # every mode of the late one
    np.testing.assert_allclose(both.mode_paths[0], modes.predict(pos[:1]).mode_paths[0], atol=1e-5)
    stale = pos.copy()
    stale[1, -4:] = np.nan
    pred = Predictor(net1.model, max_gap=0.25).predict(stale)
    assert list(pred.status) == ["ok", "stale"]
    np.testing.assert_allclose(pred.positions[1], np.repeat(filtered(stale[1:, :-4])[0], 48, 0), atol=1e-9)


def test_output_step_and_horizon(net1):
    pos = walk(2, heading=0.4) + np.random.default_rng(5).normal(0, 0.02, (2, 10, 2))
    fine = net1.predict(pos)
    coarse = net1.predict(pos, horizon=4.8, step=0.4)
    assert coarse.positions.shape == (2, 12, 2)
    np.testing.assert_allclose(coarse.positions, fine.positions[:, 3::4], atol=1e-9)
    odd = net1.predict(pos, horizon=2.0, step=0.25)
    assert odd.positions.shape == (2, 8, 2)
    for j, t in enumerate(odd.times):
        i = t / DT  # between samples i - 1 and i of the 0.1 s prediction (index 0 is t0 + 0.1 s)
        lo, w = int(np.floor(i + 1e-9)), i - np.floor(i + 1e-9)
        want = fine.positions[:, lo - 1] * (1 - w) + fine.positions[:, lo] * w
        np.testing.assert_allclose(odd.positions[:, j], want, atol=1e-5)


def test_varying_numbers_of_pedestrians_share_one_compiled_call(net1):
    net1.predict(walk(1))  # one pedestrian has a bucket of its own (1), 2 .. 8 share one (8)
    net1.predict(walk(3))
    before = path_chain._cache_size()  # net1's one compiled call per bucket
    assert before > 0
    for n in (1, 2, 5, 7, 8):
        net1.predict(walk(n))
    assert path_chain._cache_size() == before


@pytest.mark.parametrize("kind", ["net1", "net2", "modes-3"])
def test_one_pedestrian_alone_is_predicted_as_among_others(kind):
    """Alone, a pedestrian runs in a batch of one (scalar code); among others in a batch of 8. The
    answers agree to float32 rounding."""
    pred = Predictor.from_pretrained(kind)
    rng = np.random.default_rng(3)
    pos = walk(5, T=12, heading=0.7) + rng.normal(0, 0.02, (5, 12, 2))
    goals = np.array([[10.0, 8.0], [-6.0, 9.0], [3.0, -9.0]]) if kind == "net2" else None
    alone, among = pred.predict(pos[:1], goals=goals), pred.predict(pos, goals=goals)
    np.testing.assert_allclose(alone.positions[0], among.positions[0], atol=2e-5)
    # it moved: along some goal's path (0.7.0's net2 stops on the way to the most probable goal here, which
    # lies 110 degrees off its heading: docs/networks.md, "Frames")
    paths = alone.positions[0] if kind != "net2" else alone.goal_paths[0]
    assert np.abs(paths - pos[0, -1]).max() > 1.0
    if kind == "net2":
        np.testing.assert_allclose(alone.goal_probs[0], among.goal_probs[0], atol=1e-5)
    if kind == "modes-3":
        np.testing.assert_allclose(alone.mode_probs[0], among.mode_probs[0], atol=1e-5)
        np.testing.assert_allclose(alone.mode_paths[0], among.mode_paths[0], atol=2e-5)


def test_warmup_compiles_the_shape_of_the_loop(net1):
    net1.warmup(20, history=10)
    before = path_chain._cache_size()
    net1.predict(walk(17))  # same bucket (32), horizon and step
    assert path_chain._cache_size() == before


# ---------------------------------------------------------------------------------------------
# goals and walls


def test_goals_shapes_probabilities_and_most_probable_path(net2):
    goals = np.array([[10.0, 0.0], [0.0, 10.0], [0.0, -10.0]])
    rng = np.random.default_rng(6)
    pos = walk(4, T=30, heading=0.0) + rng.normal(0, 0.02, (4, 30, 2))  # walking toward goal 0
    pred = net2.predict(pos, goals=goals)
    assert pred.goal_paths.shape == (4, 3, 48, 2) and pred.goal_probs.shape == (4, 3)
    np.testing.assert_allclose(pred.goal_probs.sum(axis=1), 1.0, atol=1e-9)
    assert (pred.goal_probs[:, 0] > 0.6).all()
    np.testing.assert_array_equal(pred.positions, pred.goal_paths[:, 0])
    assert np.isfinite(pred.goal_paths).all()
    # per-pedestrian goals (N, K, 2)
    per = net2.predict(pos, goals=np.broadcast_to(goals, (4, 3, 2)))
    np.testing.assert_allclose(per.goal_paths, pred.goal_paths)
    # too short: uniform probabilities, standing paths
    short = pos.copy()
    short[0, :-1] = np.nan
    pred = net2.predict(short, goals=goals)
    assert pred.status[0] == "short"
    np.testing.assert_allclose(pred.goal_probs[0], 1 / 3)
    np.testing.assert_allclose(pred.goal_paths[0], np.broadcast_to(short[0, -1], (3, 48, 2)))


def test_goal_paths_at_other_steps_and_for_a_pedestrian_seen_earlier(net2):
    goals = np.array([[10.0, 0.0], [0.0, 10.0], [0.0, -10.0]])
    pos = walk(3, T=30, heading=0.3) + np.random.default_rng(8).normal(0, 0.02, (3, 30, 2))
    fine = net2.predict(pos, goals=goals)
    odd = net2.predict(pos, goals=goals, horizon=2.0, step=0.25)
    assert odd.goal_paths.shape == (3, 3, 8, 2)
    for j, t in enumerate(odd.times):
        i = t / DT
        lo, w = int(np.floor(i + 1e-9)), i - np.floor(i + 1e-9)
        want = fine.goal_paths[:, :, lo - 1] * (1 - w) + fine.goal_paths[:, :, lo] * w
        np.testing.assert_allclose(odd.goal_paths[:, :, j], want, atol=1e-5)
    np.testing.assert_allclose(odd.goal_probs, fine.goal_probs)
    late = pos.copy()
    late[1, -1] = np.nan  # pedestrian 1 was last seen one step before t0
    pred = net2.predict(late, goals=goals)
    own = net2.predict(late[1:2, :-1], goals=goals, horizon=4.9)  # its own prediction, one step longer
    np.testing.assert_allclose(pred.goal_paths[1], own.goal_paths[0, :, 1:], atol=1e-5)
    np.testing.assert_allclose(pred.goal_paths[[0, 2]], fine.goal_paths[[0, 2]], atol=1e-5)
    best = pred.goal_probs.argmax(axis=1)
    np.testing.assert_array_equal(pred.positions, pred.goal_paths[np.arange(3), best])


def test_awkward_scenes_give_finite_answers(net2):
    scene = make_scene("cross")
    walls = np.concatenate([scene.walls, [[[0.5, 0.5], [0.5, 0.5]]]])  # plus a zero-length segment
    corner = scene.walls[0, 1]  # a wall end point
    pos = np.stack([
        walk(1, heading=0.0, start=(5.0, 1.0))[0],  # walking into the wall at y = 1.5
        walk(1, heading=np.pi / 2, start=corner - [0, 1.17])[0],  # ends on the corner
        walk(1, heading=0.0, start=(4.0, 3.0))[0],  # inside the wall block
        walk(1, heading=np.pi / 2, start=(0.0, -2.0))[0],  # ends at a candidate goal
    ])
    goals = np.concatenate([scene.goal_points[:3], pos[3, -1:]])  # a goal at a pedestrian's position
    pred = net2.predict(pos, walls=walls, goals=goals)
    assert np.isfinite(pred.goal_paths).all() and np.isfinite(pred.goal_probs).all()
    np.testing.assert_allclose(pred.goal_probs.sum(1), 1.0)


def test_navigator_is_built_once_per_walls(net2):
    scene = make_scene("cross")
    pos = walk(1, heading=np.pi / 2, start=(0.0, -6.0))
    net2.predict(pos, walls=scene.walls, goals=scene.goal_points)
    navs = dict(net2._navs)
    net2.predict(pos, walls=scene.walls.copy(), goals=scene.goal_points[::-1])
    assert all(net2._navs[k] is v for k, v in navs.items()) and len(net2._navs) == len(navs)


# ---------------------------------------------------------------------------------------------
# bad input


@pytest.mark.parametrize("kwargs, match", [
    (dict(positions=np.zeros((10, 2))), r"\(N, T, 2\).*positions\[None\]"),
    (dict(positions=np.zeros((1, 10, 3))), r"\(N, T, 2\)"),
    (dict(positions=np.full((1, 10, 2), np.inf)), "inf at pedestrian 0, sample 0"),
    (dict(positions=[["a"]]), "numbers"),
    (dict(dt=0.0), "dt must be"),
    (dict(dt=0.1, times=np.arange(10.0)), "either dt or times"),
    (dict(times=np.arange(9.0)), "times must have shape"),
    (dict(times=np.r_[np.arange(9.0), np.inf]), "times must be finite"),
    (dict(horizon=0.0), "horizon must be"),
    (dict(horizon=1e3), "at most"),
    (dict(step=np.nan), "step must be"),
    (dict(horizon=0.1, step=0.2), "longer than the horizon"),
    (dict(goals=[[1.0, 2.0]]), "net1 .* takes no goals"),
    (dict(walls=np.zeros((1, 2, 2))), "net1 .* no wall input"),
])
def test_bad_input_raises_one_line_input_error(net1, kwargs, match):
    args = dict(positions=walk(1)) | kwargs
    with pytest.raises(InputError, match=match) as info:
        net1.predict(args.pop("positions"), **args)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("kwargs, match", [
    (dict(), "needs candidate goals"),
    (dict(goals=np.zeros((2, 3))), "goals must have shape"),
    (dict(goals=np.zeros((2, 3, 2))), "goals must have shape"),
    (dict(goals=[[np.nan, 0.0]]), "goals must be finite"),
    (dict(goals=[[1.0, 0.0]], walls=np.zeros((3, 2))), "walls must have shape"),
    (dict(goals=[[1.0, 0.0]], walls=np.full((1, 2, 2), np.nan)), "walls must be finite"),
])
def test_bad_goal_and_wall_input(net2, kwargs, match):
    with pytest.raises(InputError, match=match):
        net2.predict(walk(1), **kwargs)


def test_loading(tmp_path, monkeypatch):
    from sfmnn.learn.model import save_model

    with pytest.raises(InputError, match="unknown pretrained model 'nope'"):
        Predictor.from_pretrained("nope")
    folder = tmp_path / "sfmnn"
    (folder / "pretrained").mkdir(parents=True)
    save_model(folder / "pretrained" / "net1.safetensors", hand_model("net1"))
    monkeypatch.setattr(P.resources, "files", lambda package: folder)
    assert P.pretrained_names() == ["net1"]
    pred = Predictor.from_pretrained("net1")
    assert pred.kind == "net1" and isinstance(pred.predict(walk(1)), Prediction)
    with pytest.raises(InputError, match="available: net1"):
        Predictor.from_pretrained("net2")
    assert Predictor.from_file(folder / "pretrained" / "net1.safetensors").kind == "net1"
    with pytest.raises(InputError, match="needs a sfmnn.learn.model.Model"):
        Predictor("net1")


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(0, 6), t=st.integers(0, 14), seed=st.integers(0, 2**31 - 1),
       scale=st.sampled_from([1.0, 1e6]), missing=st.floats(0.0, 1.0), times=st.booleans())
def test_any_history_gives_a_finite_answer(net1, n, t, seed, scale, missing, times):
    rng = np.random.default_rng(seed)
    pos = rng.normal(0, 1, (n, t, 2)).cumsum(axis=1) * 0.1 + rng.uniform(-1, 1, (n, 1, 2)) * scale
    pos[rng.random((n, t)) < missing] = np.nan
    kw = {}
    if times:
        ts = np.round(rng.uniform(0, 2, (n, t)), 1)  # unsorted, with repeats
        ts[rng.random((n, t)) < 0.1] = np.nan
        kw = dict(times=ts)
    pred = net1.predict(pos, **kw)
    assert pred.positions.shape == (n, 48, 2) and np.isfinite(pred.positions).all()
    assert set(pred.status) <= set(P.STATUS)


# ---------------------------------------------------------------------------------------------
# the rules' boundaries


@pytest.mark.parametrize("still_speed", [0.2, 1.0])
def test_still_is_the_average_speed_over_the_window_s_0_9_s(still_speed):
    """A walker 5 % faster than still_speed is predicted ("ok"), one 5 % slower stands ("still"): the speed
    is the window's first-to-last displacement over 0.9 s (over 1.0 s the faster one would read 0.945
    still_speed), both for regular samples and for a history with a gap (resampled)."""
    pred = Predictor(hand_model("net1"), still_speed=still_speed)
    pos = np.concatenate([walk(T=12, speed=s * still_speed, heading=0.6) for s in (1.05, 0.95)])
    assert list(pred.predict(pos).status) == ["ok", "still"]
    pos[:, 4] = np.nan  # not one time base without gaps: the resampling path
    assert list(pred.predict(pos).status) == ["ok", "still"]


@pytest.mark.parametrize("max_gap", [2.0, 0.5])
def test_stale_is_a_last_sample_more_than_max_gap_before_the_reference_time(max_gap):
    """Pedestrians last seen max_gap - 1/64 s and exactly max_gap s before t0 are predicted; one seen
    max_gap + 1/64 s before is "stale" and stands at its estimated last position (all times exact in binary)."""
    lags = np.array([0.0, max_gap - 1 / 64, max_gap, max_gap + 1 / 64])
    times = 4.0 - lags[:, None] - 0.125 * np.arange(9, -1, -1)  # 10 samples 0.125 s apart, 1.125 s
    pos = walk(4, T=10, dt=0.125)
    pred = Predictor(hand_model("net1"), max_gap=max_gap).predict(pos, times=times)
    assert pred.t0 == 4.0 and list(pred.status) == ["ok", "ok", "ok", "stale"]
    np.testing.assert_allclose(pred.positions[3], np.repeat(filtered(pos[3:], dt=0.125)[0], 48, 0), atol=1e-12)


# ---------------------------------------------------------------------------------------------
# unknown goal


def test_an_unknown_goal_is_said_and_the_order_of_the_goals_does_not_matter():
    """Issue 13's finding 2: with a history shorter than the goal filter's warm-up the probabilities are
    uniform, and `positions` used to follow goal 0 (here a U-turn back toward it). Now the status says
    "goal_unknown", positions are the motion model's (Net1's), and permuting the goals permutes the
    probabilities and paths and leaves positions alone."""
    net2 = Predictor.from_pretrained("net2")
    pos = walk(2, speed=1.5, heading=np.pi)  # walking -x, away from goal 0
    pos[1] = walk(1, T=14, speed=1.5, heading=np.pi)[0, -10:]  # the same walker
    goals = np.array([[8.0, 0.0], [-8.0, 3.0], [0.0, 8.0]])
    pred = net2.predict(pos, goals=goals)
    assert list(pred.status) == ["goal_unknown", "goal_unknown"]
    np.testing.assert_allclose(pred.goal_probs, 1 / 3)
    np.testing.assert_allclose(pred.positions, Predictor.from_pretrained("net1").predict(pos).positions, atol=1e-9)
    assert pred.positions[0, -1, 0] < -5.0 < pred.goal_paths[0, 0, -1, 0]  # walks on; goal 0's path turns back
    for perm in ([2, 0, 1], [1, 2, 0]):
        other = net2.predict(pos, goals=goals[perm])
        np.testing.assert_array_equal(other.positions, pred.positions)
        np.testing.assert_allclose(other.goal_probs, pred.goal_probs[:, perm], atol=1e-7)
        np.testing.assert_allclose(other.goal_paths, pred.goal_paths[:, perm], atol=1e-5)


def test_a_known_goal_is_followed_whatever_its_place_in_the_list():
    # 2 s of walking toward goal 1 (past the warm-up): the filter prefers it, positions follow it
    net2 = Predictor.from_pretrained("net2")
    goals = np.array([[8.0, 0.0], [-8.0, 0.0], [0.0, 8.0]])
    pos = walk(1, T=21, speed=1.3, heading=np.pi)
    for perm in ([0, 1, 2], [1, 2, 0], [2, 0, 1]):
        pred = net2.predict(pos, goals=goals[perm])
        assert list(pred.status) == ["ok"]
        k = perm.index(1)
        assert np.argmax(pred.goal_probs[0]) == k
        np.testing.assert_array_equal(pred.positions[0], pred.goal_paths[0, k])


def test_the_motion_model_must_be_a_net1_at_the_same_step():
    with pytest.raises(InputError, match="motion_model must be a net1"):
        Predictor(hand_model("net2"), motion_model=hand_model("net2"))
    m = hand_model("net1")
    slow = Model(m.spec, m.params, m.config, m.history, m.metrics, m.context | {"dt": 0.2})
    with pytest.raises(InputError, match="motion_model must work at the model's 0.1 s step, not 0.2 s"):
        Predictor(hand_model("net2"), motion_model=slow)


def test_big_batches_run_in_halves_with_the_same_answer(monkeypatch):
    """From SPLIT padded pedestrians on (open space) the rollout and the goal filter run as two halves
    side by side; every pedestrian's columns are its own, so the answer is bit for bit the whole's."""
    import os

    import sfmnn.predict.predictor as predictor_module

    if (os.cpu_count() or 1) < 2:
        pytest.skip("one core: the Predictor does not split")
    rng = np.random.default_rng(5)
    k = np.arange(8)[None, :, None] * 0.4
    walkers = rng.uniform(-5, 5, (600, 1, 2)) + k * rng.uniform(-1.5, 1.5, (600, 1, 2)) + rng.normal(0, 0.02, (600, 8, 2))
    goals = np.array([[12.0, 0.0], [0.0, 12.0], [-12.0, 0.0]])
    joined = []
    real_result = predictor_module._result
    monkeypatch.setattr(predictor_module, "_result", lambda x: joined.append(isinstance(x, predictor_module._Joined)) or real_result(x))
    for kind, g in (("net1", None), ("net2", goals)):
        p = Predictor(hand_model(kind))
        joined.clear()
        split = p.predict(walkers, dt=0.4, goals=g)
        assert joined and all(joined)  # the rollout (and the goal filter) really ran in halves
        monkeypatch.setattr(predictor_module, "SPLIT", 10**9)
        whole = p.predict(walkers, dt=0.4, goals=g)
        monkeypatch.setattr(predictor_module, "SPLIT", 512)
        np.testing.assert_array_equal(split.positions, whole.positions)
        if g is not None:
            np.testing.assert_array_equal(split.goal_probs, whole.goal_probs)
            np.testing.assert_array_equal(split.goal_paths, whole.goal_paths)
