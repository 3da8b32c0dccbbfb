"""What the simulated human sources (navground_humans, crowd_humans) share: the Humans protocol over
frames they compute (SimulatedHumans: computed ahead for a robot nobody sees, the oracle read off them),
their argument checks, and the people of a frame found again, by id, in later frames."""

import math

import numpy as np

from sfmnn.errors import InputError
from sfmnn.navigate.humans import Crowd, Episode


def positive(name: str, value) -> float:
    """value as a float, or a one-line InputError naming it unless it is a finite number > 0."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) or not math.isfinite(value) or value <= 0:
        raise InputError(f"{name} must be a number > 0, got {value!r}")
    return float(value)


def whole(name: str, value, low: int) -> int:
    """value as an int, or a one-line InputError naming it unless it is a whole number >= low."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise InputError(f"{name} must be a whole number >= {low}, got {value!r}")
    return int(value)


def draw_seed(seed: int, attempt: int) -> int:
    """The episode's attempt-th draw seed (below 2^31: navground takes a C int), independent across
    episodes and attempts."""
    return int(np.random.SeedSequence((seed, attempt)).generate_state(1)[0] >> 1)


def future_steps(horizon: float, step: float, dt: float) -> tuple[int, int]:
    """(dt's per step, steps) of a future `horizon` s long every `step` s: InputError unless step is a
    whole number of dt and horizon a whole number of steps."""
    ok = all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0 for x in (horizon, step))
    every, count = (step / dt, horizon / step) if ok else (0.0, 0.0)
    if not ok or abs(every - round(every)) > 1e-6 or round(every) < 1 or abs(count - round(count)) > 1e-6:
        raise InputError(f"future needs a step that is a whole number of dt = {dt:g} s and a horizon a whole number of steps, "
                         f"got step {step!r} s, horizon {horizon!r} s")
    return int(round(every)), int(round(count))


def positions_by_id(ids: tuple, frames: list, every: int, count: int) -> np.ndarray:
    """(n, count, 2) m: where the people `ids` are in frames[every - 1], frames[2 every - 1], ... (each
    frame (ids, positions (m, 2), velocities)); NaN where one is absent."""
    out = np.full((len(ids), count, 2), np.nan)
    where = {i: n for n, i in enumerate(ids)}
    for h in range(count):
        later, positions, _ = frames[(h + 1) * every - 1]
        for m, i in enumerate(later):
            if i in where:
                out[where[i], h] = positions[m]
    return out


class SimulatedHumans:
    """The Humans protocol for a simulator of people. A frame is (ids, positions (n, 2) m, velocities
    (n, 2) m/s). A subclass sets dt and robot_visible and gives

        _start(seed) -> (Episode, first frame)          a new episode
        _advance(robot_position, robot_velocity) -> frame   its world dt s on (the robot's state at the
                                                         last frame's stamp; ignored when unseen)
        _visible_future(robot_position, robot_velocity, steps) -> [frame]
            a copy of its world run `steps` dt on from now, the robot at position + velocity dt j in
            the j-th (j = 0, 1, ...), its states so far in self._history
        _radii(ids) -> (n,) m

    With a robot nobody sees the episode does not depend on it: frames are computed ahead as far as
    anyone asked, and future reads them (exact). With a visible one, future is _visible_future from the
    robot's last state moved on one dt at its velocity (exact for a robot that keeps it).
    """

    dt: float
    robot_visible: bool
    episode: Episode | None = None

    def reset(self, seed: int) -> tuple[Episode, Crowd]:
        """A new episode from seed (the same seed, the same episode, bit for bit) and its first frame."""
        self.episode, first = self._start(whole("seed", seed, 0))
        self._frames = [first]  # unseen robot: every frame so far and ahead; visible: the present one
        self._history: list[tuple[np.ndarray, np.ndarray]] = []  # visible robot: its state at each step
        self._k = 0
        return self.episode, self._crowd(0, first)

    def _crowd(self, k: int, frame) -> Crowd:
        ids, positions, velocities = frame
        return Crowd(k * self.dt, ids, positions, velocities, self._radii(ids))

    def _ahead(self, last: int) -> None:
        while len(self._frames) <= last:
            self._frames.append(self._advance(self.episode.robot_start, np.zeros(2)))

    def step(self, robot_position: np.ndarray, robot_velocity: np.ndarray) -> Crowd:
        """The people dt s later. robot_position (2,) m and robot_velocity (2,) m/s: the robot's state at
        the last frame's stamp, which people who see it sense while they decide their next dt."""
        if self.episode is None:
            raise InputError("call reset(seed) before step()")
        p, v = np.asarray(robot_position, np.float64).reshape(2), np.asarray(robot_velocity, np.float64).reshape(2)
        self._k += 1
        if self.robot_visible:
            self._history.append((p, v))
            self._frames = [self._advance(p, v)]
            return self._crowd(self._k, self._frames[0])
        self._ahead(self._k)
        return self._crowd(self._k, self._frames[self._k])

    def future(self, horizon: float, step: float) -> np.ndarray:
        """(n, H, 2) m: where the people of the last frame are at its stamp + step, ..., + horizon (NaN once
        gone); a visible robot keeps its last velocity meanwhile (at reset: stands at its start)."""
        if self.episode is None:
            raise InputError("call reset(seed) before future()")
        every, count = future_steps(horizon, step, self.dt)
        if self.robot_visible:
            p, v = self._history[-1] if self._history else (self.episode.robot_start, np.zeros(2))
            frames = self._visible_future(p + v * self.dt, v, every * count)  # its state a step ago, moved on to now
            now = self._frames[0]
        else:
            self._ahead(self._k + every * count)
            frames, now = self._frames[self._k + 1:], self._frames[self._k]
        return positions_by_id(now[0], frames, every, count)


__all__ = ["SimulatedHumans", "draw_seed", "future_steps", "positive", "positions_by_id", "whole"]
