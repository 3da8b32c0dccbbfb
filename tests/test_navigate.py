"""Closed-loop navigation (issue 28): the planner reaches a goal and never plans through a wall, every
predictor avoids a walker crossing the robot's line, the metrics of hand-made episodes, the Wilson
interval in closed form, the refusals, no compilation inside the loop, bit-for-bit reproducibility."""

import json
import math
import sys

import jax
import numpy as np
import pytest

from sfmnn.cli import main
from sfmnn.errors import InputError
from sfmnn.navigate.episodes import check_episode, run_episode, warm_up
from sfmnn.navigate.humans import Episode
from sfmnn.navigate.metrics import KEYS, score_episode, summarize, wilson
from sfmnn.navigate.planner import Forecast, Planner
from sfmnn.navigate.predictors import NAMES, make_predictor
from sfmnn.navigate.replay import Recording, ReplayHumans

COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"  # jax's event for every XLA compilation (as tests/test_stream.py)


def no_one(planner):
    h = planner.config.pred_steps
    return Forecast(np.zeros((0, 1, h, 2)), np.zeros((0, 1)), None, np.zeros(0))


def drive(planner, start, goal, steps, forecast=None):
    """The robot following its plans for up to `steps` cycles; its positions and every plan."""
    position, velocity, heading = np.asarray(start, float), np.zeros(2), 0.0
    path, plans = [position], []
    for _ in range(steps):
        plan = planner.plan(position, velocity, heading, goal, forecast or no_one(planner))
        plans.append(plan.positions)
        position, velocity, heading = plan.positions[0], plan.velocities[0], plan.headings[0]
        path.append(position)
        if np.hypot(*(position - goal)) < 0.3:
            break
    return np.array(path), plans


@pytest.mark.parametrize("kind", ["holonomic", "unicycle"])
def test_the_planner_reaches_a_goal_in_free_space(kind):
    from sfmnn.navigate.planner import Robot

    planner = Planner(Robot(kind=kind))
    planner.reset(None)
    goal = np.array([6.0, 2.0])
    path, _ = drive(planner, [0.0, 0.0], goal, 120)
    straight = np.hypot(*goal)  # 6.32 m at 1 m/s, from rest at 1.5 m/s^2
    assert np.hypot(*(path[-1] - goal)) < 0.3
    assert len(path) - 1 <= 10 * (straight + 1.0)  # within 1 s of the straight line's time
    assert np.hypot(*np.diff(path, axis=0).T).max() <= 0.1 * 1.0 + 1e-6  # never above 1 m/s


def _crosses(a, b, wall):
    """Whether segment a-b crosses segment wall (2, 2)."""
    def side(p, q, r):
        return np.sign((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))
    c, d = wall
    return side(a, b, c) * side(a, b, d) < 0 and side(c, d, a) * side(c, d, b) < 0


def test_no_plan_ever_goes_through_a_static_wall():
    """A 3 m wall across the straight line to the goal: every plan of every cycle stays a radius away
    from it and never crosses it, and the robot gets round to the goal."""
    wall = np.array([[3.0, -1.5], [3.0, 1.5]])
    planner = Planner()
    planner.reset(wall.reshape(1, 4))
    goal = np.array([6.0, 0.0])
    path, plans = drive(planner, [0.0, 0.1], goal, 200)
    for plan in plans + [path]:
        for a, b in zip(plan[:-1], plan[1:]):
            assert not _crosses(a, b, wall)
        gap = np.abs(plan[:, 0] - 3.0) * (np.abs(plan[:, 1]) <= 1.5) + np.hypot(
            plan[:, 0] - 3.0, np.abs(plan[:, 1]) - 1.5) * (np.abs(plan[:, 1]) > 1.5)
        assert gap.min() >= planner.robot.radius
    assert np.hypot(*(path[-1] - goal)) < 0.3


def crossing(speed=1.0, seconds=30.0, x=4.0, meet=4.5):
    """A hand-made recording at 10 Hz: one walker along +y at x, at (x, 0) `meet` s in."""
    t = np.arange(0.0, seconds, 0.1)
    positions = np.stack([np.full_like(t, x), speed * (t - meet)], -1)[:, None]
    return Recording("crossing", t, positions, (7,))


def crossing_humans(**kw):
    episode = {"file": "crossing", "t0": 0.0, "start": [0.0, 0.0], "goal": [8.0, 0.0], "time_limit": 20.0}
    return ReplayHumans([episode], {"crossing": crossing(**kw)})


@pytest.mark.parametrize("name", [n for n in NAMES if n != "static"])
def test_every_predictor_avoids_a_walker_crossing_the_robots_line(name):
    """A walker at 1 m/s crosses the robot's straight line where and when the robot would be there
    (without avoiding, the centres pass 0 m apart): no collision, and the goal is reached. `static`
    is the exception that shows prediction matters: it takes the walker for a post and steps in
    front of it, where the walker walks into the robot (next test)."""
    humans = crossing_humans()
    planner = Planner()
    predictor = make_predictor(name, planner.config.horizon, planner.config.pred_step)
    warm_up(predictor, planner, 1)
    run = run_episode(humans, predictor, planner, 0)
    assert not run.score.collision and run.score.success, (name, run.score)
    assert run.score.min_distance > 0


def test_static_steps_in_front_of_the_crossing_walker():
    humans = crossing_humans()
    planner = Planner()
    run = run_episode(humans, make_predictor("static", planner.config.horizon, planner.config.pred_step), planner, 0)
    assert run.score.collision


def test_with_the_oracle_a_replayed_walker_crossing_is_passed_clear():
    """The hand-made replay of one walker crossing the robot's line, with the truth as the forecast:
    no collision, and the bodies never closer than 0.1 m; the straight line would have hit."""
    humans = crossing_humans()
    episode, crowd = humans.reset(0)
    t_meet = np.hypot(*(np.array([4.0, 0.0]) - episode.robot_start)) / 1.0  # the straight line at 1 m/s meets it
    assert abs(t_meet + 0.5 - 4.5) < 0.6  # (the robot starts from rest)
    planner = Planner()
    oracle = make_predictor("oracle", planner.config.horizon, planner.config.pred_step)
    run = run_episode(humans, oracle, planner, 0)
    assert run.score.success and not run.score.collision
    assert run.score.min_distance > 0.1


def test_metrics_of_hand_made_episodes():
    dt = 0.1
    goal = np.array([3.05, 0.0])
    robot = np.stack([np.minimum(np.arange(41) * 0.1, 3.0), np.zeros(41)], -1)  # 1 m/s, at 3 m after 3.0 s
    free = score_episode(robot, np.full(41, np.inf), goal, dt, 10.0)
    assert free.success and not free.collision and not free.timeout
    assert math.isclose(free.time_to_goal, 2.8)  # within 0.3 m at 2.8 s (x = 2.8 > 2.75)
    assert math.isclose(free.path_length, 2.8) and free.personal_space_s == 0 and abs(free.jerk) < 1e-9
    gaps = np.full(41, 2.0)
    gaps[10:15] = 0.3  # 5 frames within 0.5 m of a body: 0.5 s
    gaps[20] = -0.05  # the bodies overlap at 2.0 s
    hit = score_episode(robot, gaps, goal, dt, 10.0)
    assert hit.collision and not hit.success and not hit.timeout and math.isnan(hit.time_to_goal)
    assert math.isclose(hit.min_distance, -0.05) and math.isclose(hit.personal_space_s, 0.6)  # the overlap is within too
    assert math.isclose(hit.path_length, 2.0)
    late = score_episode(robot, np.full(41, np.inf), goal, dt, 2.0)  # the goal only after the limit
    assert late.timeout and not late.success and not late.collision
    summary = summarize([free, hit, late], [1.0, 2.0, 3.0, 100.0])
    assert set(KEYS) <= set(summary) and summary["episodes"] == 3
    assert math.isclose(summary["success"], 1 / 3) and math.isclose(summary["time_to_goal"], 2.8)
    assert summary["cycle_ms_median"] == 2.5 and summary["success_ci"] == list(wilson(1, 3))


def test_wilson_interval_closed_form():
    lo, hi = wilson(5, 10)
    assert math.isclose(lo, 0.2365931, abs_tol=1e-6) and math.isclose(hi, 0.7634069, abs_tol=1e-6)  # Wilson 1927; statsmodels gives the same
    z2 = 1.959963984540054**2
    assert wilson(0, 20) == (0.0, pytest.approx(z2 / (20 + z2)))  # k = 0: the upper bound is z^2 / (n + z^2)
    assert wilson(20, 20) == (pytest.approx(20 / (20 + z2)), 1.0)


def test_the_collision_risk_is_the_floors_kernel_averaged_over_the_forecasts_spread():
    from sfmnn.navigate.planner import FLOOR_M, _risk_terms

    # one person at the origin, the robot inside its disc (0.1 m off), then 0.3 m beyond the disc's edge
    r = np.array([[[0.1, 0.0]], [[0.9, 0.0]]], np.float32)  # (C=2, H=1, 2)
    means, probs, radii = np.zeros((1, 1, 1, 2), np.float32), np.ones((1, 1), np.float32), np.full(1, 0.3, np.float32)
    for sd in (0.0, 0.2, 0.5):
        cov = np.array([[[[sd**2, 0.0, sd**2]]]], np.float32)  # (xx, xy, yy) m^2
        risk = np.asarray(_risk_terms(r, means, probs, cov, radii, 0.3)[0])[:, 0]
        var = FLOOR_M**2 + sd**2
        # inside the disc: the Gaussian's peak relative to the floor's, FLOOR^2 / (FLOOR^2 + sd^2) (1 for a point)
        assert risk[0] == pytest.approx(FLOOR_M**2 / var, rel=1e-5)
        # 0.3 m from the disc: the same peak times exp(-d^2 / 2 var)
        assert risk[1] == pytest.approx(FLOOR_M**2 / var * math.exp(-0.5 * 0.3**2 / var), rel=1e-4)
    assert np.asarray(_risk_terms(r, means, probs, np.zeros((1, 1, 1, 3), np.float32), radii, 0.3)[0])[0, 0] == 1.0  # exactly


def run_cli(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as exc:  # argparse's refusals
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("argv, message", [
    (["--scenario", "moon"], "invalid choice: 'moon'"),
    (["--scenario", "circle", "--humans", "robots"], "invalid choice: 'robots'"),
    (["--scenario", "circle", "--predictor", "magic"], "invalid choice: 'magic'"),
    (["--scenario", "circle", "--episodes", "0"], "must be > 0"),
    (["--scenario", "replay-eth", "--humans", "orca"], "--humans replay"),
    (["--scenario", "replay"], "needs --data FILE"),
])
def test_refusals_are_one_line(capsys, argv, message):
    code, out, err = run_cli(capsys, "navigate", *argv)
    assert code != 0 and message in err and len(err.strip().splitlines()) == 1, err


def test_navground_missing_is_one_line(capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "sfmnn.navigate.navground_humans", None)  # import fails as if navground were absent
    code, out, err = run_cli(capsys, "navigate", "--scenario", "circle", "--episodes", "1")
    assert code != 0 and "pip install -e .[navigate]" in err and len(err.strip().splitlines()) == 1


def test_a_start_inside_a_wall_is_refused():
    walls = np.array([[1.0, -1.0, 1.0, 1.0]])
    episode = Episode("box", np.array([1.1, 0.0]), np.array([5.0, 0.0]), walls, 10.0)
    with pytest.raises(InputError, match="start .* is inside a wall"):
        check_episode(episode)
    check_episode(Episode("box", np.array([0.5, 0.0]), np.array([5.0, 0.0]), walls, 10.0))


def test_the_cli_replays_a_csv_and_writes_the_table_chart_and_json(tmp_path, capsys):
    """replay --data FILE: walkers along y at x = 0, 3, 5, 8 (an id,t,x,y CSV); the JSON has the issue's keys."""
    rows = ["id,t,x,y"]
    for i, x in enumerate((0.0, 3.0, 5.0, 8.0)):
        for k in range(0, 300, 4):  # 0.4 s samples for 30 s at 1 m/s from y = -6
            rows.append(f"{i},{k * 0.1:.1f},{x},{-6 + k * 0.1 - i:.2f}")
    data = tmp_path / "walk.csv"
    data.write_text("\n".join(rows) + "\n")
    out = tmp_path / "out"
    code, text, err = run_cli(capsys, "navigate", "--scenario", "replay", "--data", str(data), "--predictor", "cv",
                              "--predictor", "oracle", "--episodes", "1", "--out", str(out), "--json")
    assert code == 0, err
    report = json.loads(text)
    cell = report["results"][report["scenario"]]
    assert list(cell) == ["cv", "oracle"]
    for summary in cell.values():
        assert set(KEYS) | {"success_ci", "collision_ci", "timeout_ci"} == set(summary)
        assert summary["episodes"] == 1
    assert sorted(p.name for p in out.iterdir()) == ["navigate.json", "navigate.md", "navigate.png"]


class Compilations:
    def __init__(self):
        self.count = 0
        jax.monitoring.register_event_duration_secs_listener(self._on)

    def _on(self, event, duration, **_):
        self.count += event == COMPILE_EVENT

    def close(self):
        jax.monitoring.unregister_event_duration_listener(self._on)


def test_nothing_compiles_inside_the_loop_after_warm_up():
    """The crowd changes size (1 walker, then 5: two people buckets of the stream) inside the loop;
    the robot-aware mode model, told the plan from the second cycle on."""
    name = "modes-3-robot"
    t = np.arange(0.0, 30.0, 0.1)
    positions = np.full((len(t), 5, 2), np.nan)
    for j in range(5):
        present = t >= (0.0 if j == 0 else 1.0)
        positions[present, j] = np.stack([np.full(present.sum(), 2.0 + 0.3 * j), 10.0 + 0.5 * t[present]], -1)
    rec = Recording("grow", t, positions, tuple(range(5)))
    humans = ReplayHumans([{"file": "grow", "t0": 0.0, "start": [0.0, 0.0], "goal": [3.0, 0.0], "time_limit": 6.0}],
                          {"grow": rec})
    planner = Planner()
    predictor = make_predictor(name, planner.config.horizon, planner.config.pred_step)
    planner.reset(None)
    warm_up(predictor, planner, 5)
    traced = planner.compilations
    counter = Compilations()
    try:
        run = run_episode(humans, predictor, planner, 0)
    finally:
        counter.close()
    assert len(run.cycle_ms) > 15  # the loop ran past the change of size
    assert counter.count == 0 and planner.compilations == traced


def test_a_seeded_run_is_reproducible_bit_for_bit():
    runs = []
    for _ in range(2):
        planner = Planner()
        predictor = make_predictor("cv-cov", planner.config.horizon, planner.config.pred_step)
        runs.append(run_episode(crossing_humans(), predictor, planner, 0))
    assert np.array_equal(runs[0].robot, runs[1].robot) and runs[0].score == runs[1].score


def test_the_command_offers_every_predictor():
    from sfmnn.cli.navigate import PREDICTORS

    assert PREDICTORS == NAMES  # the command's list is written out so that parsing needs no jax
