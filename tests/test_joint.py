"""Pedestrians predicted together and around a robot (issue 15): the compiled rollout with an
interaction equals the reference `dynamics.rollout_joint`, and the Predictor's joint and robot-aware
predictions do what the social force says (step aside, keep apart, ignore what is far)."""

import jax.numpy as jnp
import numpy as np
import pytest

from sfmnn import Predictor
from sfmnn.errors import InputError
from sfmnn.learn.nets import NetSpec
from sfmnn.predict import dynamics_kernel as kernel
from sfmnn.predict.dynamics import Interaction, initial_heading, net_force, rollout_joint
from sfmnn.world.navigation import build_navigator, plan_goal
from sfmnn.world.robot import RobotAvoidance
from sfmnn.world.social import AnisotropicRepulsion, all_neighbours
from tests.test_dynamics_kernel import random_params, random_windows

DT = 0.1
STEPS = 24


def robot_track(steps, n, seed=1):
    """A robot crossing the pedestrians' area: (steps, 4, n), the same for everyone."""
    t = np.arange(steps) * DT
    x, y = -2.0 + 0.8 * t, 0.5 + 0.0 * t
    track = np.stack([x, y, np.full(steps, 0.8), np.zeros(steps)], -1)[:, :, None]
    return np.repeat(track, n, axis=2).astype(np.float32)


@pytest.mark.parametrize("case", ["net1 joint", "net1 joint robot", "net2 open robot"])
def test_the_compiled_joint_rollout_equals_the_reference(case):
    n = 8
    w = random_windows(n)
    kind = case.split()[0]
    spec, params = NetSpec(kind), random_params(kind)
    rel = w - w[:, -1:]  # the kernel works relative to each last sample, the reference in the common frame
    moves = np.ones(n, bool)
    moves[3] = False  # one stands: an obstacle
    law = AnisotropicRepulsion(V0=1.5, sigma=0.4).terms()
    joint = "joint" in case
    robot = robot_track(STEPS, n) if "robot" in case else None
    # indices in one case, the Predictor's (N, N) matrix in the other
    neighbours = None if not joint else jnp.asarray(all_neighbours(n) if robot is None else ~np.eye(n, dtype=bool))
    robot_law = RobotAvoidance(strength_m_s2=2.0, clearance_m=0.8).terms(jnp.float32(0.6)) if robot is not None else None
    inter_k = Interaction(law, jnp.asarray(w[:, -1]), jnp.asarray(moves), neighbours, robot, robot_law)
    scale, dt = jnp.float32(1.0), jnp.float32(DT)
    if kind == "net1":
        got = kernel.compiled_rollout_paths(spec, params, rel, None, None, None, None, scale, dt, STEPS, 1, inter_k)
        inter_r = inter_k._replace(offset=jnp.zeros((n, 2)))
        v0 = (w[:, -1] - w[:, -2]) / DT
        heading = initial_heading(jnp.asarray(w))
        ref = rollout_joint(net_force(spec, params, None, None, scale, heading), inter_r, jnp.asarray(w), jnp.asarray(v0), STEPS, dt)
    else:  # two goals each: every (pedestrian, goal) column meets the robot alone
        goal = np.array([[4.0, 1.0], [-3.0, 0.5]], np.float32)
        rel_goal = np.broadcast_to(goal, (n, 2, 2)) - w[:, -1:]
        got = kernel.compiled_rollout_paths(spec, params, rel, jnp.asarray(rel_goal), None, None, None, scale, dt, STEPS, 2, inter_k)
        nav = build_navigator(np.zeros((0, 2, 2)))
        ww = np.repeat(w, 2, axis=0)  # pedestrian-major, then goal
        plan = plan_goal(nav, jnp.asarray(np.tile(goal, (n, 1))))
        inter_r = Interaction(law, jnp.zeros((2 * n, 2)), jnp.asarray(np.repeat(moves, 2)), None, np.repeat(robot, 2, axis=2),
                              robot_law)
        v0 = (ww[:, -1] - ww[:, -2]) / DT
        ref = rollout_joint(net_force(spec, params, nav, plan, scale), inter_r, jnp.asarray(ww), jnp.asarray(v0), STEPS, dt)
    got = np.asarray(got).transpose(2, 0, 1)  # (R, steps, 2)
    ref = np.asarray(ref) - np.repeat(w[:, -1:], got.shape[0] // n, 0)
    np.testing.assert_allclose(got, ref, atol=2e-4)
    assert np.abs(got[3 * got.shape[0] // n]).max() == 0.0  # the standing one stays where it is


def walking(x0, y0, vx, vy, samples=10):
    """A walker's history (samples, 2) m at 0.1 s, at constant velocity, ending at (x0, y0)."""
    t = (np.arange(samples) - samples + 1) * DT
    return np.stack([x0 + vx * t, y0 + vy * t], -1)


@pytest.fixture(scope="module")
def net1():
    return Predictor.from_pretrained("net1", social=AnisotropicRepulsion())  # socialforce's law: the tests are of the physics


def test_a_walker_heading_at_the_robot_s_path_bends_away_and_ignores_a_far_robot(net1):
    walker = walking(-2.0, 0.0, 1.2, 0.0)[None]
    robot = np.tile([[1.0, 0.15]], (48, 1))  # standing on the walker's line, a little to its left
    alone = net1.predict(walker, dt=DT).positions[0]
    near = net1.predict(walker, dt=DT, robot=robot).positions[0]
    far = net1.predict(walker, dt=DT, robot=robot + [0.0, 40.0]).positions[0]  # its push underflows to exactly 0
    assert np.abs(alone[:, 1]).max() < 1e-6  # straight on without the robot
    assert near[-1, 1] < -0.3  # steps to its right, away from the robot
    assert np.linalg.norm(near - [1.0, 0.15], axis=-1).min() > np.linalg.norm(alone - [1.0, 0.15], axis=-1).min() + 0.2
    np.testing.assert_allclose(far, alone, atol=1e-3)  # up to the heading (e_d kept from the start, see below)


def test_a_larger_robot_pushes_harder(net1):
    walker = walking(-2.0, 0.0, 1.2, 0.0)[None]
    robot = np.tile([[1.0, 0.15]], (48, 1))
    small = net1.predict(walker, dt=DT, robot=robot, robot_radius=0.3).positions[0]
    large = net1.predict(walker, dt=DT, robot=robot, robot_radius=0.6).positions[0]
    d = [np.linalg.norm(p - [1.0, 0.15], axis=-1).min() for p in (small, large)]
    assert d[1] > d[0] + 0.05


def test_a_robot_crossing_later_changes_nothing_before_it_comes(net1):
    walker = walking(0.0, 0.0, 1.0, 0.0)[None]
    t = np.arange(1, 49) * DT
    robot = np.stack([3.0 + 0 * t, -30.0 + 10.0 * t], -1)  # far below, arrives near the walker's line at 3 s
    alone = net1.predict(walker, dt=DT).positions[0]
    met = net1.predict(walker, dt=DT, robot=robot).positions[0]
    np.testing.assert_allclose(met[:10], alone[:10], atol=1e-6)  # the first second: the robot is 20 m away or more
    assert np.abs(met[-1] - alone[-1]).max() > 0.05  # and it has reacted by the end


def test_two_walkers_head_on_keep_apart_when_predicted_jointly(net1):
    two = np.stack([walking(-3.0, 0.05, 1.2, 0.0), walking(3.0, -0.05, -1.2, 0.0)])
    apart = net1.predict(two, dt=DT).positions
    joint = net1.predict(two, dt=DT, joint=True).positions
    gap = [np.linalg.norm(p[0] - p[1], axis=-1).min() for p in (apart, joint)]
    assert gap[0] < 0.2 < 0.3 < gap[1]
    assert joint[0, -1, 1] > 0.05 > -0.05 > joint[1, -1, 1]  # each moved further to the side it was already on


def test_joint_prediction_of_walkers_far_apart_is_the_independent_one(net1):
    crowd = np.stack([walking(0.0, 0.0, 1.0, 0.2), walking(60.0, 0.0, -1.0, 0.1), walking(0.0, 70.0, 0.3, 1.1)])
    # up to the heading: jointly, e_d stays the one seen at the start, alone it is each step's (the
    # same for these straight walks, up to rounding)
    np.testing.assert_allclose(net1.predict(crowd, dt=DT, joint=True).positions, net1.predict(crowd, dt=DT).positions, atol=1e-3)


def test_a_standing_pedestrian_is_an_obstacle_and_stays_put(net1):
    walker = walking(-2.0, 0.0, 1.2, 0.0)
    standing = np.tile([1.0, 0.15], (10, 1))
    both = net1.predict(np.stack([walker, standing]), dt=DT, joint=True)
    assert list(both.status) == ["ok", "still"]
    np.testing.assert_array_equal(both.positions[1], np.tile([1.0, 0.15], (48, 1)))
    assert both.positions[0, -1, 1] < -0.3


def test_joint_prediction_does_not_depend_on_where_the_origin_is(net1):
    two = np.stack([walking(-3.0, 0.05, 1.2, 0.0), walking(3.0, -0.05, -1.2, 0.0)])
    here = net1.predict(two, dt=DT, joint=True).positions
    there = net1.predict(two + 1e6, dt=DT, joint=True).positions - 1e6
    np.testing.assert_allclose(there, here, atol=1e-4)


def test_joint_with_no_repulsion_is_the_independent_prediction():
    p = Predictor.from_pretrained("net1", social=AnisotropicRepulsion(V0=0.0))
    two = np.stack([walking(-3.0, 0.05, 1.2, 0.0), walking(3.0, -0.05, -1.2, 0.0)])
    np.testing.assert_array_equal(p.predict(two, dt=DT, joint=True).positions, p.predict(two, dt=DT).positions)


@pytest.mark.parametrize("kwargs, message", [
    ({"robot": np.zeros((10, 2))}, "robot must be the robot's planned positions at the 48 prediction times"),
    ({"robot": np.full((48, 2), np.nan)}, "robot positions must be finite"),
    ({"robot": "a"}, "robot must be numbers"),
    ({"robot": np.zeros((48, 2)), "robot_radius": -1.0}, "robot_radius must be a number from 0 to 3 m"),
    ({"robot": np.zeros((48, 2)), "robot_radius": 100.0}, "robot_radius must be a number from 0 to 3 m"),
    ({"joint": "yes"}, "joint must be True or False"),
])
def test_bad_robot_or_joint_arguments_are_refused(net1, kwargs, message):
    with pytest.raises(InputError, match=message):
        net1.predict(walking(0.0, 0.0, 1.0, 0.0)[None], dt=DT, **kwargs)


def test_every_mode_reacts_to_the_robot_and_none_to_a_far_one():
    """modes-3 around a robot: each of its paths is pushed (its probabilities are the filter's, not
    changed); a robot 40 m off changes nothing; no robot = the reference `modes.mode_paths`."""
    from sfmnn.learn.modes import BACKTEST, mode_paths
    from sfmnn.predict.dynamics import rollout_modes

    modes = Predictor.from_pretrained("modes-3", social=AnisotropicRepulsion())
    walker = walking(-2.0, 0.0, 1.2, 0.0, samples=40)[None]
    robot = np.tile([[1.0, 0.15]], (48, 1))
    alone = modes.predict(walker, dt=DT)
    near = modes.predict(walker, dt=DT, robot=robot)
    far = modes.predict(walker, dt=DT, robot=robot + [0.0, 40.0])
    np.testing.assert_allclose(near.mode_probs, alone.mode_probs, atol=1e-6)
    np.testing.assert_allclose(far.mode_paths, alone.mode_paths, atol=1e-6)
    clearance = [[np.linalg.norm(p.mode_paths[0, k] - [1.0, 0.15], axis=-1).min() for k in range(3)] for p in (alone, near)]
    passing = [k for k in range(3) if clearance[0][k] < 0.5]  # the modes that would pass close by
    assert passing and all(clearance[1][k] > clearance[0][k] + 0.1 for k in passing)
    assert near.robot.shape == (48, 2) and near.robot_radius == 0.3
    # without a robot, the Predictor's mode rollout is the reference's
    spec, params = modes.spec, modes._params
    v0 = jnp.array([[1.2, 0.1], [0.0, -0.8]], jnp.float32)
    back_v = jnp.array([[1.0, 0.3], [0.1, -0.7]], jnp.float32)
    ours = np.asarray(rollout_modes(spec, params, v0, back_v, BACKTEST * 0.4, 30))  # (steps, 2, B * K)
    ref = np.asarray(mode_paths(spec, params, jnp.zeros_like(v0), v0, 30, back_v, BACKTEST * 0.4))  # (B, K, steps, 2)
    np.testing.assert_allclose(ours, ref.transpose(2, 3, 0, 1).reshape(30, 2, -1), atol=1e-5)


def test_modes_around_a_robot_in_a_batch_are_each_pedestrian_s_own_on_its_own_clock():
    """Four pedestrians (one standing, one last seen 0.5 s before the others) around a moving robot:
    each one's modes are what it gets alone with the same plan, read on its own clock."""
    modes = Predictor.from_pretrained("modes-3", social=AnisotropicRepulsion())
    T = 40
    a, b = walking(-2.0, 0.0, 1.2, 0.0, samples=T), walking(0.5, -2.5, 0.0, 1.0, samples=T)
    c = np.tile([[1.5, 1.0]], (T, 1))  # standing
    d = walking(-1.5, 0.8, 1.0, 0.0, samples=T)
    d[-5:] = np.nan  # its last 0.5 s not seen
    times = modes.prediction_times()

    def plan(t):  # the robot walking west along y = 0.3, at 0.3 m/s
        return np.stack([0.5 - 0.3 * t, np.full_like(t, 0.3)], -1)

    together = modes.predict(np.stack([a, b, c, d]), dt=DT, robot=plan(times))
    for i, w in enumerate((a, b, c)):
        np.testing.assert_allclose(together.mode_paths[i], modes.predict(w[None], dt=DT, robot=plan(times)).mode_paths[0], atol=1e-5)
    d_alone = modes.predict(d[:-5][None], dt=DT, robot=plan(times - 0.5)).mode_paths[0]  # its t0 is 0.5 s earlier
    np.testing.assert_allclose(together.mode_paths[3][:, :-5], d_alone[:, 5:], atol=1e-5)
    assert np.abs(together.mode_paths[0] - modes.predict(a[None], dt=DT).mode_paths[0]).max() > 0.1  # the robot matters here


def test_mode_models_and_net2_refuse_joint_prediction():
    with pytest.raises(InputError, match="mode models predict each pedestrian alone"):
        Predictor.from_pretrained("modes-3").predict(walking(0.0, 0.0, 1.0, 0.0)[None], dt=DT, joint=True)
    with pytest.raises(InputError, match="joint prediction takes a net1 model"):
        Predictor.from_pretrained("net2").predict(walking(0.0, 0.0, 1.0, 0.0)[None], dt=DT, joint=True, goals=[[5.0, 0.0]])


# -- the command line ---------------------------------------------------------------------------


def run(capsys, *argv):
    from sfmnn.cli import main

    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_sfmnn_predict_with_a_robot_plan_and_jointly_is_the_library_s_answer(tmp_path, capsys):
    import json

    from sfmnn.predict.predictions_io import read_histories, read_robot, robot_at

    tracks = tmp_path / "tracks.csv"
    rows = [f"a,{t:.1f},{-3.0 + 1.2 * t:.3f},0.0" for t in np.arange(10) * 0.1]
    rows += [f"b,{t:.1f},{3.0 - 1.2 * t:.3f},0.1" for t in np.arange(10) * 0.1]
    tracks.write_text("id,t,x,y\n" + "\n".join(rows) + "\n")
    plan = tmp_path / "plan.csv"
    plan.write_text("t,x,y\n0.9,0.0,0.5\n5.7,0.0,-0.5\n")  # standing in the way, drifting across
    code, _, err = run(capsys, "predict", "--input", tracks, "--out", tmp_path / "p.json", "--robot", plan, "--joint",
                       "--robot-radius", "0.4")
    assert code == 0, err
    got = json.loads((tmp_path / "p.json").read_text())
    h = read_histories(tracks)
    predictor = Predictor.from_pretrained("net1")
    t0 = predictor.histories(h.positions, times=h.times).t0
    robot = robot_at(*read_robot(plan), t0 + predictor.prediction_times(), t0)
    want = predictor.predict(h.positions, times=h.times, joint=True, robot=robot, robot_radius=0.4)
    np.testing.assert_allclose([p["positions"] for p in got["pedestrians"]], want.positions, atol=1e-5)
    assert got["robot"]["radius"] == 0.4 and np.allclose(got["robot"]["positions"], robot, atol=1e-6)
    np.testing.assert_allclose(robot[0], [0.0, 0.5 - 0.1 / 4.8])  # the plan read at t0 + 0.1 s


def test_sfmnn_predict_with_a_mode_model_and_a_robot_writes_every_mode_s_reaction(tmp_path, capsys):
    import json

    tracks = tmp_path / "tracks.csv"
    tracks.write_text("id,t,x,y\n" + "\n".join(f"a,{t:.1f},{-3.0 + 1.2 * t:.3f},0.0" for t in np.arange(30) * 0.1) + "\n")
    plan = tmp_path / "plan.csv"
    plan.write_text("t,x,y\n0.0,0.5,0.1\n9.0,0.5,0.1\n")  # standing in the way
    out = {}
    for name, extra in (("alone", []), ("robot", ["--robot", plan])):
        code, _, err = run(capsys, "predict", "--input", tracks, "--out", tmp_path / f"{name}.json", "--model", "modes-3", *extra)
        assert code == 0, err
        out[name] = json.loads((tmp_path / f"{name}.json").read_text())
    assert "robot" in out["robot"] and "robot" not in out["alone"]
    alone, near = (np.array([m["positions"] for m in out[k]["pedestrians"][0]["modes"]]) for k in ("alone", "robot"))
    gap = [np.linalg.norm(paths - [0.5, 0.1], axis=-1).min(axis=1) for paths in (alone, near)]  # per mode
    assert (gap[1] > gap[0]).all()


@pytest.mark.parametrize("plan, message", [
    ("t,x,y\n1.0,0,0\n0.5,1,1\n", "plan.csv:3: times must increase"),
    ("x,y\n0,0\n", "plan.csv:1: header must have x, y and one time column"),
    ("t,x,y\n1.0,0,nan\n", "plan.csv:2: y must be finite"),
    ("t,x,y\n", "plan.csv: no data rows"),
])
def test_a_bad_robot_plan_is_refused_in_one_line(tmp_path, capsys, plan, message):
    tracks = tmp_path / "tracks.csv"
    tracks.write_text("id,t,x,y\n" + "\n".join(f"a,{0.1 * k:.1f},{0.1 * k:.2f},0" for k in range(10)) + "\n")
    (tmp_path / "plan.csv").write_text(plan)
    code, _, err = run(capsys, "predict", "--input", tracks, "--out", tmp_path / "p.json", "--robot", tmp_path / "plan.csv")
    assert code == 1 and message in err and err.count("\n") == 1
    assert not (tmp_path / "p.json").exists()


def test_sfmnn_train_social_recovers_a_crowd_s_law_and_refuses_unclear_input(tmp_path, capsys):
    import json

    from sfmnn.data.crowd import CrowdConfig, simulate_crowd
    from sfmnn.learn.social import load_social
    from sfmnn.world.crowds import make_layout

    crowd = simulate_crowd(make_layout("corridor"), CrowdConfig(peds=30, seconds=2.0, seed=1)).save(tmp_path / "crowd.safetensors")
    code, out, err = run(capsys, "train", "social", "--data", crowd, "--epochs", "150", "--out", tmp_path / "s.safetensors", "--json")
    assert code == 0, err
    law = load_social(tmp_path / "s.safetensors").law
    assert law.V0 == pytest.approx(2.1, rel=0.05) and law.sigma == pytest.approx(0.3, rel=0.05)
    assert json.loads(out)["law"]["V0"] == pytest.approx(law.V0)
    code, _, err = run(capsys, "train", "social", "--data", crowd, "--data-dir", tmp_path, "--out", tmp_path / "t.safetensors")
    assert code == 1 and "--data FILE" in err and err.count("\n") == 1


def test_the_joint_flags_belong_to_trajnet(tmp_path, capsys):
    code, _, err = run(capsys, "evaluate", "eth-ucy", "--data-dir", tmp_path, "--joint")
    assert code == 1 and "for sfmnn evaluate trajnet" in err
    code, _, err = run(capsys, "evaluate", "trajnet", "--data", tmp_path, "--social", tmp_path / "s.safetensors")
    assert code == 1 and "pass --joint" in err


def test_the_robot_is_avoided_by_its_own_law_whatever_the_pedestrians_repulsion(net1):
    """The robot's push is sfmnn.world.robot's law: the same with socialforce's repulsion, the shipped
    (ETH/UCY-fitted, nearly zero) one or none; a stronger robot law keeps more room."""
    walker = walking(-2.0, 0.0, 1.2, 0.0)[None]
    robot = np.tile([1.0, 0.15], (48, 1))
    paths = [p.predict(walker, dt=DT, robot=robot, robot_radius=0.4).positions[0]
             for p in (net1, Predictor.from_pretrained("net1"), Predictor.from_pretrained("net1", social=AnisotropicRepulsion(V0=0.0)))]
    np.testing.assert_array_equal(paths[1], paths[0])
    np.testing.assert_array_equal(paths[2], paths[0])
    wide = Predictor.from_pretrained("net1", robot_law=RobotAvoidance(clearance_m=1.0)).predict(walker, dt=DT, robot=robot, robot_radius=0.4)
    gap = [np.linalg.norm(p - robot, axis=-1).min() for p in (paths[0], wide.positions[0])]
    assert gap[1] > gap[0] + 0.1


def test_the_robot_s_plan_is_read_on_each_pedestrian_s_clock():
    from sfmnn.predict.predictor import _robot_track

    times = np.arange(1, 5) * 0.5  # the plan at 0.5 .. 2 s: x = 1 m/s * t + 2, y = 3
    plan = np.stack([2.0 + times, np.full(4, 3.0)], -1)
    at = np.array([[0.0, -0.3], [0.2, -0.1], [1.0, 0.7], [2.5, 2.2]])  # (S, B): two clocks, one 0.3 s late
    track = _robot_track(plan, times, at)  # (S, 4, B)
    want_x = 2.0 + np.minimum(at, 2.0)  # on the line before the first time (back to t0 and before), standing after the last
    np.testing.assert_allclose(track[:, 0], want_x, atol=1e-6)
    np.testing.assert_allclose(track[:, 1], 3.0)
    np.testing.assert_allclose(track[:, 2], np.where(at < 2.0, 1.0, 0.0), atol=1e-6)  # its velocity, 0 once arrived


def test_a_pedestrian_seen_long_before_t0_is_left_out_of_the_others_rollout(net1):
    a = walking(-2.0, 0.0, 1.2, 0.0, samples=20)
    b = np.full((20, 2), np.nan)
    b[:10] = walking(1.0, 0.1, -1.2, 0.0)  # head-on, right in front of a, but last seen 1 s before t0
    both = net1.predict(np.stack([a, b]), dt=DT, joint=True)
    alone = net1.predict(a[None], dt=DT, joint=True)
    assert both.status[1] == "ok"
    np.testing.assert_allclose(both.positions[0], alone.positions[0], atol=1e-9)  # (read off another way with a late one)


def test_two_tracks_at_one_point_stay_finite_and_near(net1):
    twice = np.stack([walking(0.0, 0.0, 1.2, 0.0), walking(0.0, 0.0, 1.2, 0.0)])  # a tracker's duplicate
    joint = net1.predict(twice, dt=DT, joint=True).positions
    alone = net1.predict(twice, dt=DT).positions
    assert np.isfinite(joint).all() and np.abs(joint - alone).max() < 5.0  # the push is cut at 20 m/s^2
