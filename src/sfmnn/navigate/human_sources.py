"""What the simulated human sources (navground_humans, crowd_humans) share: their argument checks,
the future's steps, and the people of a frame found again, by id, in later frames (their oracle)."""

import math

import numpy as np

from sfmnn.errors import InputError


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
    """The episode's attempt-th draw seed (uint32), independent across episodes and attempts."""
    return int(np.random.SeedSequence((seed, attempt)).generate_state(1)[0])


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


__all__ = ["draw_seed", "future_steps", "positive", "positions_by_id", "whole"]
