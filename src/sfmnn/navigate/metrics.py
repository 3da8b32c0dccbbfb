"""What an episode scores (issue 28; definitions and their sources: docs/navigation.md).

Per episode, from the robot's positions and the body gap to the nearest person every 0.1 s:

- success: within GOAL_TOLERANCE_M of the goal before the time limit, without a collision
- collision: a centre distance below robot radius + person radius (a body gap < 0), before reaching the goal
- timeout: neither
- time_to_goal s, path_length m (robot's path), jerk m/s^3 (mean |d^3 p / dt^3|, finite differences)
- min_distance m: the smallest gap between the robot's body and a person's (negative: overlap)
- personal_space_s: time with a body gap below PERSONAL_SPACE_M

Over episodes (`summarize`): success, collision and timeout rates with 95 % Wilson intervals (`*_ci`);
time_to_goal, path_length and jerk averaged over the successful episodes, min_distance and
personal_space_s over all; the planner's cycle (prediction + planning) median and 99th percentile in ms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GOAL_TOLERANCE_M = 0.3
PERSONAL_SPACE_M = 0.5  # m between bodies (the planner's personal-space term uses the same number)
Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile
KEYS = ("episodes", "success", "collision", "timeout", "time_to_goal", "path_length", "min_distance",
        "personal_space_s", "jerk", "cycle_ms_median", "cycle_ms_p99")


@dataclass(frozen=True)
class EpisodeScore:
    """One episode's scores (module docstring); time_to_goal NaN unless it succeeded."""

    success: bool
    collision: bool
    timeout: bool
    time_to_goal: float
    path_length: float
    min_distance: float
    personal_space_s: float
    jerk: float


def score_episode(robot: np.ndarray, gaps: np.ndarray, goal: np.ndarray, dt: float, time_limit: float) -> EpisodeScore:
    """Scores of an episode: robot (T + 1, 2) m at 0, dt, ..., T dt s; gaps (T + 1,) m, the body gap
    to the nearest person at each of those times (inf: nobody there); goal (2,) m; time_limit s."""
    robot, gaps = np.asarray(robot, float), np.asarray(gaps, float)
    steps = np.arange(len(robot))
    inside = np.flatnonzero((np.hypot(*(robot - goal).T) < GOAL_TOLERANCE_M) & (steps * dt <= time_limit + 1e-9))
    hits = np.flatnonzero(gaps < 0)
    reach = int(inside[0]) if len(inside) else None
    hit = int(hits[0]) if len(hits) else None
    collision = hit is not None and (reach is None or hit <= reach)
    success = reach is not None and not collision
    end = reach if success else (hit if collision else len(robot) - 1)
    path = robot[:end + 1]
    length = float(np.hypot(*np.diff(path, axis=0).T).sum()) if end else 0.0
    jerk = float(np.hypot(*np.diff(path, n=3, axis=0).T).mean() / dt**3) if len(path) > 3 else 0.0
    return EpisodeScore(success, collision, not (success or collision), reach * dt if success else math.nan, length,
                        float(gaps[:end + 1].min()), float((gaps[:end + 1] < PERSONAL_SPACE_M).sum() * dt), jerk)


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a rate: (centre -+ half) / (1 + z^2/n), centre = p + z^2/(2n),
    half = z sqrt(p (1 - p)/n + z^2/(4 n^2)) (Wilson 1927); (0, 1) for n = 0."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1 + z * z / n
    centre = p + z * z / (2 * n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, (centre - half) / denom), min(1.0, (centre + half) / denom)


def _mean(values) -> float | None:
    values = [v for v in values if math.isfinite(v)]
    return float(np.mean(values)) if values else None


def summarize(scores: list[EpisodeScore], cycle_ms) -> dict:
    """The issue's keys (KEYS) and the rates' `*_ci` over episodes; cycle_ms: every cycle's time, ms."""
    n = len(scores)
    out: dict = {"episodes": n}
    for key in ("success", "collision", "timeout"):
        k = sum(getattr(s, key) for s in scores)
        out[key] = k / n if n else None
        out[f"{key}_ci"] = list(wilson(k, n))
    won = [s for s in scores if s.success]
    for key in ("time_to_goal", "path_length", "jerk"):
        out[key] = _mean(getattr(s, key) for s in won)
    for key in ("min_distance", "personal_space_s"):
        out[key] = _mean(getattr(s, key) for s in scores)
    cycle = np.asarray(cycle_ms, float)
    out["cycle_ms_median"] = float(np.median(cycle)) if cycle.size else None
    out["cycle_ms_p99"] = float(np.percentile(cycle, 99)) if cycle.size else None
    return out


__all__ = ["GOAL_TOLERANCE_M", "KEYS", "PERSONAL_SPACE_M", "EpisodeScore", "score_episode", "summarize", "wilson"]
