"""Training-free baselines: constant velocity (CV) and constant acceleration (CA).

Both extrapolate the end of an observed track. Following Schoeller et al. 2020 ("What the constant
velocity model can teach us about pedestrian motion prediction"), CV repeats the last observed
displacement: v = (p[-1] - p[-2]) / dt. On the ETH/UCY benchmark with the ``schoeller`` protocol this
reproduces the SFM-NN paper's CV column (average ADE/FDE 0.398/0.831 m against 0.39/0.83 quoted).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from sfmnn.errors import InputError

VelocityEstimate = Literal["backward", "central"]


def _checked(observed: np.ndarray, min_steps: int, dt: float, horizon: int, dt_out: float | None):
    """Validate the common arguments. Returns (observed as float array, dt_out)."""
    observed = np.asarray(observed, dtype=float)
    if observed.ndim != 3 or observed.shape[1] < min_steps or observed.shape[2] != 2:
        raise InputError(f"observed must have shape (N, T>={min_steps}, 2), got {observed.shape}")
    if not np.isfinite(observed).all():
        raise InputError("observed positions must be finite")
    dt_out = dt if dt_out is None else dt_out
    if not (dt > 0 and dt_out > 0):
        raise InputError(f"dt and dt_out must be positive, got {dt}, {dt_out}")
    if horizon < 1:
        raise InputError(f"horizon must be at least 1 step, got {horizon}")
    return observed, dt_out


def _times(horizon: int, dt_out: float) -> np.ndarray:
    """Prediction times after the last observation, (1, H, 1) s."""
    return (np.arange(1, horizon + 1) * dt_out)[None, :, None]


def constant_velocity(
    observed: np.ndarray, dt: float, horizon: int = 12, dt_out: float | None = None
) -> np.ndarray:
    """Constant-velocity prediction from the last observed displacement.

    observed: (N, T>=2, 2) positions, m, every dt s. Predicts positions at t_last + k dt_out for
    k = 1..horizon (dt_out defaults to dt). Returns (N, horizon, 2) m.
    """
    observed, dt_out = _checked(observed, 2, dt, horizon, dt_out)
    last = observed[:, -1:]
    velocity = (observed[:, -1:] - observed[:, -2:-1]) / dt  # (N, 1, 2) m/s
    return last + velocity * _times(horizon, dt_out)


def constant_acceleration(
    observed: np.ndarray,
    dt: float,
    horizon: int = 12,
    dt_out: float | None = None,
    velocity_estimate: VelocityEstimate = "backward",
) -> np.ndarray:
    """Constant-acceleration prediction from the last three observed positions.

    a = (p[-1] - 2 p[-2] + p[-3]) / dt^2 and p(t_last + s) = p[-1] + v s + a s^2 / 2, with v from
    ``velocity_estimate``:
      - ``backward``: (3 p[-1] - 4 p[-2] + p[-3]) / (2 dt), the velocity at the last observation
        (exact for constant-acceleration motion);
      - ``central``: (p[-1] - p[-3]) / (2 dt), the velocity one step earlier. This lagged variant
        reproduces the SFM-NN paper's (Schoeller et al.'s) CA column within 0.01 m.
    observed: (N, T>=3, 2) positions, m, every dt s. Returns (N, horizon, 2) m at t_last + k dt_out.
    """
    observed, dt_out = _checked(observed, 3, dt, horizon, dt_out)
    p1, p2, p3 = observed[:, -1:], observed[:, -2:-1], observed[:, -3:-2]  # last, previous, before
    acceleration = (p1 - 2 * p2 + p3) / dt**2  # (N, 1, 2) m/s^2
    if velocity_estimate == "backward":
        velocity = (3 * p1 - 4 * p2 + p3) / (2 * dt)
    elif velocity_estimate == "central":
        velocity = (p1 - p3) / (2 * dt)
    else:
        raise InputError(f"unknown velocity_estimate {velocity_estimate!r}"
                         "; expected 'backward' or 'central'")
    s = _times(horizon, dt_out)
    return p1 + velocity * s + 0.5 * acceleration * s**2
