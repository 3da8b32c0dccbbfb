"""The humans a robot meets in an episode: what every source of people (navground, replayed recordings,
sfmnn's crowds) offers the episode loop. Positions in m, times in s, one step every `dt` s."""

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class Episode:
    """What a scenario fixes for one episode.

    robot_start, robot_goal: (2,) m. walls: (W, 4) m, segments x0, y0, x1, y1 (may be empty).
    time_limit: s. t0: the stamp of the episode's first frame, s (absolute for replays).
    """

    name: str
    robot_start: np.ndarray
    robot_goal: np.ndarray
    walls: np.ndarray
    time_limit: float
    robot_radius: float = 0.3
    person_radius: float = 0.3
    t0: float = 0.0


@dataclass(frozen=True)
class Crowd:
    """The people present at one frame, as a tracker would report them.

    stamp: s. ids: one hashable per person (stable across frames). positions: (n, 2) m.
    velocities: (n, 2) m/s (the truth; predictors see only positions). radii: (n,) m.
    """

    stamp: float
    ids: tuple
    positions: np.ndarray
    velocities: np.ndarray
    radii: np.ndarray


class Humans(Protocol):
    """A source of people for closed-loop episodes.

    reset(seed) starts an episode and returns it with its first frame; step(robot_position, robot_velocity)
    advances `dt` s (reactive humans see the robot only when `robot_visible`) and returns the new frame;
    future(horizon, step) is the oracle: the true positions of the people present now at stamp + step,
    ..., stamp + horizon, (n, H, 2) m in the order of the last frame's ids, NaN where a person is gone
    (for humans that react to the robot: assuming the robot keeps its current velocity).
    """

    dt: float
    robot_visible: bool

    def reset(self, seed: int) -> tuple[Episode, Crowd]: ...

    def step(self, robot_position: np.ndarray, robot_velocity: np.ndarray) -> Crowd: ...

    def future(self, horizon: float, step: float) -> np.ndarray: ...
