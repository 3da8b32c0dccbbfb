"""The closed loop (issue 28): humans.reset(seed), then every 0.1 s the predictor sees the frame, the
planner plans, the robot moves one step along the plan, and the humans step (seeing the robot when
the scenario lets them). An episode ends when the robot reaches the goal, collides, or runs out of time.

The cycle time (prediction + planning, ms) of every step is measured with `time.perf_counter`; the
predictors and the planner are warmed up before the first episode (`warm_up`), so that nothing
compiles inside the loop.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from sfmnn.errors import InputError
from sfmnn.navigate.humans import Crowd, Episode, Humans
from sfmnn.navigate.metrics import EpisodeScore, score_episode
from sfmnn.navigate.planner import STEP_S, Planner


@dataclass
class EpisodeRun:
    """One episode: its Episode, score, every cycle's time (ms), and what a film needs: the robot's
    positions (T + 1, 2) m and the people's (T + 1, P, 2) m (NaN: absent) every 0.1 s, their radii (P,)."""

    episode: Episode
    score: EpisodeScore
    cycle_ms: np.ndarray
    robot: np.ndarray
    people: np.ndarray
    radii: np.ndarray


def body_gap(position: np.ndarray, crowd: Crowd, robot_radius: float) -> float:
    """The gap (m) between the robot's body at position (2,) and the nearest person's (inf: nobody)."""
    if len(crowd.ids) == 0:
        return float("inf")
    d = np.hypot(*(crowd.positions - position).T) - robot_radius - crowd.radii
    d = d[np.isfinite(d)]
    return float(d.min()) if d.size else float("inf")


def check_episode(episode: Episode) -> None:
    """One line if the robot's start or goal lies inside a wall (within its radius of a segment)."""
    from sfmnn.world.geometry import wall_components

    walls = np.asarray(episode.walls, float).reshape(-1, 2, 2)
    if not len(walls):
        return
    for what, point in (("start", episode.robot_start), ("goal", episode.robot_goal)):
        d = float(np.min(np.asarray(wall_components(np.asarray(point, float), walls)[0])))
        if d < episode.robot_radius:
            raise InputError(f"scenario {episode.name}: the robot's {what} ({point[0]:g}, {point[1]:g}) m is inside a wall "
                             f"({d:.2f} m from one, its radius is {episode.robot_radius:g} m): move it")


def plan_at(plan_positions: np.ndarray, stride: int, h: int) -> np.ndarray:
    """The previous plan (positions every 0.1 s from 0.1 s before now) read at now + stride 0.1, ...,
    now + h stride 0.1 s (its last point held): what the robot-aware predictors are told."""
    index = np.minimum(np.arange(1, h + 1) * stride, len(plan_positions) - 1)
    return plan_positions[index]


def run_episode(humans: Humans, predictor, planner: Planner, seed: int) -> EpisodeRun:
    """One closed-loop episode (module docstring) of humans reset with seed."""
    episode, crowd = humans.reset(seed)
    predictor.reset(humans)
    planner.reset(episode.walls)
    goal = np.asarray(episode.robot_goal, float)
    position = np.asarray(episode.robot_start, float).copy()
    velocity = np.zeros(2)
    heading = float(np.arctan2(*(goal - position)[::-1]))
    cfg = planner.config
    robot, gaps, cycles = [position], [body_gap(position, crowd, episode.robot_radius)], []
    seen: dict = {}
    frames = [_people(crowd, seen)]
    told = None
    for _ in range(int(round(episode.time_limit / STEP_S))):
        start = time.perf_counter()
        forecast = predictor.forecast(crowd, told)
        plan = planner.plan(position, velocity, heading, goal, forecast)
        cycles.append((time.perf_counter() - start) * 1e3)
        position, velocity, heading = plan.positions[0], plan.velocities[0], float(plan.headings[0])
        told = plan_at(plan.positions, cfg.stride, cfg.pred_steps)
        crowd = humans.step(position, velocity)
        robot.append(position)
        gaps.append(body_gap(position, crowd, episode.robot_radius))
        frames.append(_people(crowd, seen))
        if gaps[-1] < 0 or np.hypot(*(position - goal)) < 0.3:
            break
    robot = np.array(robot)
    score = score_episode(robot, np.array(gaps), goal, STEP_S, episode.time_limit)
    people = np.full((len(frames), len(seen), 2), np.nan)
    radii = np.full(len(seen), episode.person_radius)
    for k, (cols, xy, r) in enumerate(frames):
        people[k, cols] = xy
        radii[cols] = r
    return EpisodeRun(episode, score, np.array(cycles), robot, people, radii)


def _people(crowd: Crowd, seen: dict):
    cols = np.array([seen.setdefault(track, len(seen)) for track in crowd.ids], int)
    return cols, np.asarray(crowd.positions, float).reshape(-1, 2), np.asarray(crowd.radii, float)


def warm_up(predictor, planner: Planner, max_people: int) -> None:
    """Compile every shape of up to max_people people for this predictor and the planner."""
    predictor.warmup(max_people)
    planner.warmup(max_people, predictor.hypotheses, covariances=True)


__all__ = ["EpisodeRun", "body_gap", "check_episode", "plan_at", "run_episode", "warm_up"]
