"""What `Predictor.predict` returns: every pedestrian's path, its status, and (computed when first
read) the covariances; with goals or modes, every hypothesis's path and probability."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sfmnn.errors import InputError
from sfmnn.predict.uncertainty import MotionNoise, ellipse_axes, ellipse_scale

COVARIANCES = {"positions": "covariance", "goals": "goal_covariance", "modes": "mode_covariance"}  # Prediction.ellipses(of=)


@dataclass(frozen=True, eq=False)
class Prediction:
    """What `Predictor.predict` returns (numpy, float64 positions in the input's frame; the path
    arrays are views in the compute layout: np.ascontiguousarray where a C buffer is needed).

    positions:  (N, H, 2) m at times t0 + times; with goals, the path to the most probable goal
                (the motion model's path for "goal_unknown")
    times:      (H,) s after t0: step, 2 step, .. H step
    t0:         s, the reference time in the input's time base (latest valid sample of anyone)
    status:     (N,) str, the rule that answered each pedestrian (module docstring): ok, padded,
                still, short, empty, stale, goal_unknown
    goal_paths: (N, K, H, 2) m, one path per candidate goal (None without goals); with a site
                (`predict(..., site=)`), K + 1: its K destinations' paths, then "no known goal"
                (today's path), and positions is their probability-weighted blend
    goal_probs: (N, K), each row sums to 1 (None without goals); uniform (1/K) for the pedestrians
                that stand (still, short, empty, stale): they show no direction
    mode_paths: (N, K, H, 2) m, a mode model's K paths, most probable first (None for networks)
    mode_probs: (N, K), their probabilities, descending, each row summing to 1 (None for networks);
                uniform for the pedestrians that stand
    robot:      (H, 2) m, the robot's planned positions the pedestrians reacted to (None: no robot);
                robot_radius its radius in m
    ids:        (N,) the track id of each row (a `PredictionStream`'s; None from `Predictor.predict`)
    motion_noise: the sfmnn.predict.uncertainty.MotionNoise of the covariances
    uncertainty: what computes (covariance, goal_covariance, mode_covariance) when one is first read
                (the Predictor's; None: no covariances)

    And, computed when first read (so a loop that does not read them does not pay for them):
    covariance: (N, H, 2, 2) m^2, the second moment of each position's predicted distribution
                (sfmnn.predict.uncertainty; NaN for "empty"); the ellipse holding probability p is
                (x - positions)' covariance^-1 (x - positions) <= ellipse_scale(p)^2, whose
                semi-axes (m) and angle (rad) `ellipses(p)` gives
    goal_covariance: (N, K, H, 2, 2) m^2, the same per goal path (None without goals); with
                goal_probs, the goals' mixture
    mode_covariance: (N, K, H, 2, 2) m^2, the same per mode path (None for networks); with
                mode_probs, the modes' mixture
    """

    positions: np.ndarray
    times: np.ndarray
    t0: float
    status: np.ndarray
    goal_paths: np.ndarray | None = None
    goal_probs: np.ndarray | None = None
    motion_noise: MotionNoise | None = None
    uncertainty: Callable[[], tuple] | None = field(default=None, repr=False)
    mode_paths: np.ndarray | None = None
    mode_probs: np.ndarray | None = None
    robot: np.ndarray | None = None
    robot_radius: float | None = None
    ids: tuple | None = None

    @property
    def covariance(self) -> np.ndarray | None:
        return self._covariances()[0]

    @property
    def goal_covariance(self) -> np.ndarray | None:
        return self._covariances()[1]

    @property
    def mode_covariance(self) -> np.ndarray | None:
        return self._covariances()[2]

    def _covariances(self) -> tuple:
        if "_cov" not in self.__dict__:  # computed once (a race computes it twice, alike)
            object.__setattr__(self, "_cov", self.uncertainty() if self.uncertainty is not None else (None, None, None))
        return self.__dict__["_cov"]

    def ellipse_scale(self, probability: float) -> float:
        """The scale r (no unit, a Mahalanobis radius) of the ellipse (x - p)' covariance^-1 (x - p) <= r^2
        around each position p that holds `probability` of its predicted distribution, the same for
        everyone: for the shipped noise's heavy-tailed law 0.60 at 39.3 %, 2.07 at 86.5 % and 3.13 at
        95 %, where a Gaussian's would be 1, 2 and 2.45. The ellipses in m: `ellipses`."""
        return ellipse_scale(self.motion_noise or MotionNoise(), probability)

    def ellipse_radius(self, probability: float) -> float:
        """Deprecated: `ellipse_scale` (the number is a scale of the covariance, not a radius in m)."""
        warnings.warn("Prediction.ellipse_radius is a scale, not a radius: use ellipse_scale, or ellipses(p) for the "
                      "semi-axes in m", DeprecationWarning, stacklevel=2)
        return self.ellipse_scale(probability)

    def ellipses(self, probability: float, of: str = "positions") -> tuple[np.ndarray, np.ndarray]:
        """The ellipse around each predicted position that holds `probability` of its distribution:
        (semi_axes (N, H, 2) m, major first; angles (N, H) rad, the major axis's direction from +x in
        (-pi/2, pi/2]). of="goals" or "modes": the same per goal or mode path, (N, K, H, 2) and (N, K, H).
        NaN for an "empty" pedestrian."""
        if of not in COVARIANCES:
            raise InputError(f"ellipses of: positions, goals or modes, got {of!r}")
        cov = getattr(self, COVARIANCES[of])
        if cov is None:
            raise InputError(f"this prediction has no {of} covariance" + ("" if of == "positions" else f" (no {of})"))
        return ellipse_axes(cov, self.ellipse_scale(probability))


__all__ = ["Prediction"]
