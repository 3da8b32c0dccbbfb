"""The predictors compared in the same planner (issue 28), each seen through the public API only.

Each gets the tracker's frames (`Crowd`: stamp, ids, positions; never the true velocities) and
returns a `Forecast` at t + step, ..., t + horizon: means (n, K, H, 2) m in the order of the frame's
ids, probabilities (n, K), covariances (n, K, H, 2, 2) m^2 or None.

| name | what |
|---|---|
| `static` | everyone stays where last seen |
| `cv` | constant velocity: the displacement over the last CV_WINDOW_S s of frames, carried ahead |
| `cv-cov` | the same paths with the calibrated covariance (`uncertainty.position_covariance`, the shipped `MotionNoise`) |

`cv-cov`'s MotionNoise was fitted to net1's errors on ETH/UCY; net1 is nearly constant velocity (its tau
is 424 s), so it is CV's calibrated spread too. The tracker is exact here: the state's own covariance is 0.
| `net1` | `Predictor.from_pretrained("net1").stream()`: its path and `Prediction.covariance` |
| `modes-3` | the shipped mode model: every mode's path, probability and `mode_covariance` |
| `modes-3-robot` | the same, told the robot's current plan (`stream.predict(robot=)`): every mode makes room |
| `oracle` | the truth, `Humans.future` (the upper bound) |

A person not in the current frame is not forecast (the stream keeps a track for `max_gap` s; here
the tracker is exact, so a missing person has left the scene).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from sfmnn.errors import InputError
from sfmnn.navigate.humans import Crowd, Humans
from sfmnn.navigate.planner import Forecast

NAMES = ("static", "cv", "cv-cov", "net1", "modes-3", "modes-3-robot", "oracle")
CV_WINDOW_S = 0.4  # s of frames whose displacement gives a constant-velocity walker's velocity
HISTORY_S = 3.2  # s of frames the sfmnn streams keep


class Static:
    """People stay where they were last seen."""

    hypotheses = 1

    def __init__(self, horizon: float, step: float):
        self.h = int(round(horizon / step))

    def reset(self, humans: Humans) -> None:
        pass

    def warmup(self, max_people: int) -> None:
        pass

    def forecast(self, crowd: Crowd, plan: np.ndarray | None) -> Forecast:
        n = len(crowd.ids)
        means = np.broadcast_to(crowd.positions[:, None, None], (n, 1, self.h, 2))
        return Forecast(means, np.ones((n, 1)), None, crowd.radii)


class ConstantVelocity:
    """Constant velocity from the displacement over the last CV_WINDOW_S s; with covariance, the
    calibrated MotionNoise's covariance of each position (module docstring)."""

    hypotheses = 1

    def __init__(self, horizon: float, step: float, covariance: bool):
        self.step, self.h = step, int(round(horizon / step))
        self.covariance = covariance
        self._seen: dict = {}

    def reset(self, humans: Humans) -> None:
        self._seen = {}

    def warmup(self, max_people: int) -> None:
        pass

    def forecast(self, crowd: Crowd, plan: np.ndarray | None) -> Forecast:
        from sfmnn.predict.uncertainty import MotionNoise, position_covariance

        n = len(crowd.ids)
        velocity = np.zeros((n, 2))
        for i, (track, p) in enumerate(zip(crowd.ids, crowd.positions)):
            past = self._seen.setdefault(track, deque())
            past.append((crowd.stamp, p.copy()))
            while crowd.stamp - past[0][0] > CV_WINDOW_S + 1e-6:
                past.popleft()
            if len(past) > 1 and past[-1][0] > past[0][0]:
                velocity[i] = (past[-1][1] - past[0][1]) / (past[-1][0] - past[0][0])
        for track in set(self._seen) - set(crowd.ids):
            del self._seen[track]
        ahead = self.step * np.arange(1, self.h + 1)
        paths = crowd.positions[:, None] + velocity[:, None] * ahead[:, None]  # (n, H, 2)
        cov = None
        if self.covariance and n:
            cov = position_covariance(paths, crowd.positions, velocity, np.zeros((n, 3)), ahead, MotionNoise())[:, None]
        return Forecast(paths[:, None], np.ones((n, 1)), cov, crowd.radii)


class Streamed:
    """A shipped sfmnn model through `Predictor.stream` (warmed up before the loop); robot_aware: the
    robot's current plan (H, 2) m at the forecast's times goes to `stream.predict(robot=)`."""

    def __init__(self, model: str, horizon: float, step: float, robot_aware: bool, robot_radius: float):
        from sfmnn.predict.predictor import Predictor

        self.predictor = Predictor.from_pretrained(model)
        self.modes = self.predictor.kind not in ("net1", "net2")
        self.hypotheses = 3 if self.modes else 1
        self.horizon, self.step = horizon, step
        self.robot_aware, self.robot_radius = robot_aware, robot_radius
        self.stream = self.predictor.stream(history=HISTORY_S)

    def reset(self, humans: Humans) -> None:
        self.stream = self.predictor.stream(history=HISTORY_S)

    def warmup(self, max_people: int) -> None:
        self.stream.warmup(max_people, horizon=self.horizon, step=self.step, robot=self.robot_aware)

    def forecast(self, crowd: Crowd, plan: np.ndarray | None) -> Forecast:
        n = len(crowd.ids)
        self.stream.update(crowd.stamp, list(crowd.ids), crowd.positions)
        extra = {}
        if self.robot_aware and plan is not None:
            extra = {"robot": plan, "robot_radius": self.robot_radius}
        pred = self.stream.predict(horizon=self.horizon, step=self.step, **extra)
        row = {track: i for i, track in enumerate(pred.ids)}
        rows = np.array([row[track] for track in crowd.ids], int)  # everyone in the frame has a row
        if n == 0:
            return Forecast(np.zeros((0, self.hypotheses, pred.times.shape[0], 2)), np.zeros((0, self.hypotheses)), None, crowd.radii)
        if self.modes:
            means, probs, cov = pred.mode_paths[rows], pred.mode_probs[rows], pred.mode_covariance[rows]
        else:
            means, probs, cov = pred.positions[rows][:, None], np.ones((n, 1)), pred.covariance[rows][:, None]
        empty = pred.status[rows] == "empty"
        means = np.where(empty[:, None, None, None], np.nan, means)
        return Forecast(means, probs, cov, crowd.radii)


class Oracle:
    """The true future of the people present (Humans.future)."""

    hypotheses = 1

    def __init__(self, horizon: float, step: float):
        self.horizon, self.step = horizon, step
        self.humans: Humans | None = None

    def reset(self, humans: Humans) -> None:
        self.humans = humans

    def warmup(self, max_people: int) -> None:
        pass

    def forecast(self, crowd: Crowd, plan: np.ndarray | None) -> Forecast:
        n, h = len(crowd.ids), int(round(self.horizon / self.step))
        future = np.asarray(self.humans.future(self.horizon, self.step), float).reshape(n, 1, h, 2)
        return Forecast(future, np.ones((n, 1)), None, crowd.radii)


def make_predictor(name: str, horizon: float, step: float, robot_radius: float = 0.3):
    """The predictor called `name` (NAMES), forecasting at step, ..., horizon s."""
    if name == "static":
        return Static(horizon, step)
    if name in ("cv", "cv-cov"):
        return ConstantVelocity(horizon, step, covariance=name == "cv-cov")
    if name == "net1":
        return Streamed("net1", horizon, step, robot_aware=False, robot_radius=robot_radius)
    if name in ("modes-3", "modes-3-robot"):
        return Streamed("modes-3", horizon, step, robot_aware=name.endswith("robot"), robot_radius=robot_radius)
    if name == "oracle":
        return Oracle(horizon, step)
    raise InputError(f"unknown predictor {name!r}; expected one of {', '.join(NAMES)}")


__all__ = ["NAMES", "ConstantVelocity", "Oracle", "Static", "Streamed", "make_predictor"]
