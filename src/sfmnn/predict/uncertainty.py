"""How far a real walker strays from the predicted path: the covariance of `Prediction.positions`.

The predicted distribution of a position is elliptical around the path: a shape (a 2x2 matrix per
pedestrian and time) and a radial law. The shape adds up two independent parts, per pedestrian and
prediction time h s after its last sample:

- **The state's uncertainty**, from the Kalman filter (sfmnn.predict.state_estimate): its position and
  velocity covariance (pp, pv, vv) per axis carried h s ahead at constant velocity,
  pp + 2 h pv + h^2 vv, the same on both axes (isotropic).
- **The walker's own deviation** (`MotionNoise`): a Gaussian with independent sds along and across the
  predicted path's heading at that time (its direction of travel, the estimated velocity's direction
  for a walker held still), each a power law in the time ahead and in the estimated speed s m/s:

      sd(h, s) = scale * (h / 1 s)^time_power * ((s + SPEED_FLOOR) / 1 m/s)^speed_power   (m)

The radial law is a **scale mixture**: with probability w_j the position is Gaussian with s_j^2 times
the shape (`mixture_weights`, `mixture_scales`). Real errors are peaked and heavy-tailed (most walkers
keep to the path, a few turn or stop), which one Gaussian cannot be: fitted to them it holds 86 % in
its 2-sigma ellipse but ~60 % instead of 39 % in its 1-sigma one. `covariance` is the distribution's
true second moment, sum_j w_j s_j^2 times the shape; the ellipse around the path that holds
probability p is (x - mean)' covariance^-1 (x - mean) <= `ellipse_scale(noise, p)`^2 (for a
Gaussian, sqrt(-2 ln(1 - p)): 1 and 2 for 39.3 % and 86.5 %); `ellipse_axes` gives its semi-axes in m
and the major axis's angle.

The default values were fitted by maximum likelihood to the shipped net1's errors on the ETH/UCY
recordings (sfmnn.experiments.calibration, `sfmnn calibrate eth-ucy`); how well its ellipses cover
real positions, per scene and leave-one-out: docs/predictor.md (uncertainty).

`sds` and `mahalanobis_squared` are written with arithmetic only, so they run on numpy and on jax arrays
(the fit differentiates through them); `position_covariance` builds the (N, H, 2, 2) matrices in numpy.
"""

import math
import warnings
from dataclasses import dataclass

import numpy as np

from sfmnn.errors import InputError
from sfmnn.predict.state_estimate import predict_covariance

SPEED_FLOOR = 0.1  # m/s: keeps the speed law finite for a walker who stands
LAW = tuple(f"{d}_{p}" for d in ("along", "across") for p in ("scale", "time_power", "speed_power"))  # the power law's fields


@dataclass(frozen=True)
class MotionNoise:
    """A walker's deviation from the predicted path: sd = scale (h/1 s)^time_power ((s+0.1)/1 m/s)^speed_power,
    along and across its heading (scale in m; h the time ahead in s; s the estimated speed in m/s), and
    the scale mixture of the radial law (weights summing to 1, scales > 0; mixture_weights=(1.0,),
    mixture_scales=(1.0,): a Gaussian)."""

    # fitted to the shipped net1 on the five ETH/UCY recordings (`sfmnn calibrate eth-ucy`, "all_scenes")
    along_scale: float = 0.1239
    along_time_power: float = 1.4687
    along_speed_power: float = 0.2859
    across_scale: float = 0.1212
    across_time_power: float = 1.4471
    across_speed_power: float = 0.6087
    mixture_weights: tuple[float, ...] = (0.1359, 0.5757, 0.2884)
    mixture_scales: tuple[float, ...] = (0.058, 0.5657, 1.6378)

    def __post_init__(self):
        for name in LAW:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise InputError(f"motion noise: {name} must be a finite number, got {value!r}")
            if name.endswith("_scale") and value < 0:
                raise InputError(f"motion noise: {name} must be >= 0 m, got {value!r}")
        w, sc = self.mixture_weights, self.mixture_scales
        if not (isinstance(w, tuple) and isinstance(sc, tuple) and len(w) == len(sc) >= 1):
            raise InputError("motion noise: mixture_weights and mixture_scales must be tuples of the same length >= 1")
        if not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in w + sc):
            raise InputError("motion noise: the mixture's weights and scales must be finite numbers")
        if min(w) < 0 or abs(sum(w) - 1) > 1e-6 or min(sc) <= 0:
            raise InputError(f"motion noise: mixture weights must be >= 0 and sum to 1, scales > 0; got {w}, {sc}")

    def as_list(self) -> list[float]:
        """The power law's six values in field order (along: scale, time, speed power; then across)."""
        return [float(getattr(self, name)) for name in LAW]

    @property
    def variance_factor(self) -> float:
        """sum_j w_j s_j^2: the covariance over the shape (1 for a Gaussian)."""
        return float(sum(w * s * s for w, s in zip(self.mixture_weights, self.mixture_scales)))


def ellipse_scale(noise: MotionNoise, probability: float) -> float:
    """The scale r (no unit: a Mahalanobis radius) of the ellipse (x - mean)' covariance^-1 (x - mean)
    <= r^2 that holds `probability` (0 < p < 1) of the predicted distribution (sqrt(-2 ln(1 - p)) for a
    Gaussian); the ellipse's semi-axes are r times the square roots of the covariance's eigenvalues."""
    if not (isinstance(probability, int | float) and 0 < probability < 1):
        raise InputError(f"probability must be a number strictly between 0 and 1, got {probability!r}")
    w, s2 = np.asarray(noise.mixture_weights), np.asarray(noise.mixture_scales) ** 2

    def mass(q):  # P(r^2 < q), r the radius in the shape's units
        return float((w * -np.expm1(-q / (2 * s2))).sum())

    lo, hi = 0.0, float(-2 * np.log1p(-probability) * s2.max())  # the widest component alone reaches p there
    for _ in range(200):  # bisection to float precision (the mass is increasing in q)
        mid = (lo + hi) / 2
        if mid in (lo, hi):
            break
        lo, hi = (mid, hi) if mass(mid) < probability else (lo, mid)
    return math.sqrt(hi / noise.variance_factor)


def ellipse_radius(noise: MotionNoise, probability: float) -> float:
    """Deprecated: `ellipse_scale` (the number is a scale of the covariance, not a radius in m)."""
    warnings.warn("ellipse_radius is a scale, not a radius: use ellipse_scale (or Prediction.ellipses for the semi-axes in m)",
                  DeprecationWarning, stacklevel=2)
    return ellipse_scale(noise, probability)


def ellipse_axes(cov: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """The ellipses (x - mean)' cov^-1 (x - mean) <= scale^2 of covariances cov (..., 2, 2) m^2: semi-axes
    (..., 2) m, major first, and the major axis's angle (...) rad from +x, in (-pi/2, pi/2] (0 for a
    circle). The 2x2 symmetric eigen-decomposition in closed form; NaN where cov is."""
    a, b, c = cov[..., 0, 0], 0.5 * (cov[..., 0, 1] + cov[..., 1, 0]), cov[..., 1, 1]
    mean, half = 0.5 * (a + c), np.hypot(0.5 * (a - c), b)  # eigenvalues mean +- half
    semi = scale * np.sqrt(np.stack([mean + half, np.maximum(mean - half, 0.0)], -1))  # a rounding below 0: 0
    angle = 0.5 * np.arctan2(2 * b, a - c)
    return semi, np.where(angle <= -np.pi / 2, angle + np.pi, angle)  # -pi/2 (b = -0.0) is the axis at +pi/2


def sds(noise, h, speed):
    """(along, across) sds in m at h s ahead for estimated speed `speed` m/s (broadcast; numpy or jax).
    noise: a MotionNoise, or its six values (MotionNoise.as_list order; jax arrays for the fit)."""
    a, ap, asp, c, cp, csp = noise.as_list() if isinstance(noise, MotionNoise) else noise
    s = speed + SPEED_FLOOR
    return a * h**ap * s**asp, c * h**cp * s**csp


def state_variance(state_cov, h):
    """The filter's position variance per axis carried h s ahead without process noise (the filter's
    own prediction step): pp + 2 h pv + h^2 vv (m^2; broadcast)."""
    return predict_covariance(state_cov[..., 0], state_cov[..., 1], state_cov[..., 2], h, (0.0, 0.0, 0.0))[0]


def mahalanobis_squared(along, across, state_var, sd_along, sd_across):
    """Squared Mahalanobis distance of an error (along, across the heading, m) under the covariance
    diag(state_var + sd_along^2, state_var + sd_across^2) in the heading's frame (numpy or jax)."""
    return along * along / (state_var + sd_along * sd_along) + across * across / (state_var + sd_across * sd_across)


def headings(positions: np.ndarray, origin: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """Unit heading (N, H, 2) of each path at each time: the direction of its last step (positions
    (N, H, 2) m, starting from origin (N, 2)); where a path does not move, the estimated velocity's
    (N, 2) direction (x if it is 0). A view of `covariance_components`' layout."""
    flat, v = np.ascontiguousarray(np.transpose(positions, (1, 2, 0))), np.ascontiguousarray(velocity.T)
    return _headings(flat, np.ascontiguousarray(origin.T), v, np.hypot(v[0], v[1])).transpose(2, 0, 1)


def _headings(flat, origin, velocity, speed, xp=np):
    """`headings` in component form: flat (H, 2, C), origin and velocity (2, C), speed (C,) -> (H, 2, C)
    (xp: numpy, or jax.numpy inside a compiled call)."""
    u0 = xp.where(speed > 1e-9, velocity / xp.maximum(speed, 1e-12), xp.array([[1.0], [0.0]], flat.dtype))
    steps = xp.concatenate([(flat[0] - origin)[None], flat[1:] - flat[:-1]])
    steps = steps + 1e-6 * u0  # a step of 1 um along the first heading: a path that does not move keeps it
    sx, sy = steps[:, 0], steps[:, 1]
    return steps / xp.sqrt(sx * sx + sy * sy)[:, None]  # not np.hypot: much slower here (docs/benchmarks.md); no overflow at metres


def covariance_components(flat, origin, velocity, state_cov, ahead, noise: MotionNoise, paths_per: int = 1, xp=np):
    """The covariance of C paths in component form (every quantity a vector: long inner loops): flat
    (H, 2, C) m positions, C = N paths_per (path c: pedestrian c // paths_per, e.g. its goals or
    modes), and per pedestrian origin (2, N) m and velocity (2, N) m/s the estimated state, state_cov
    (3, N) the filter's (pp, pv, vv), ahead (H, 1) or (H, N) s after each one's last sample.
    Returns (H, 2, 2, C) m^2; `position_covariance` is the same in the (C, H, 2, 2) shapes. xp: numpy,
    or jax.numpy inside a compiled call (the headings only need the path's steps: flat and origin may
    be relative to any common point)."""
    speed = xp.hypot(velocity[0], velocity[1])
    sa, sc = sds(noise, ahead, speed)  # per pedestrian: the powers on (H, 1) when ahead is shared
    va, vc = sa * sa, sc * sc
    var = state_variance(state_cov.T, ahead)  # (H, N)
    if paths_per > 1:  # every path of a pedestrian shares its state and its time ahead
        va, vc, var, origin, velocity, speed = (xp.repeat(a, paths_per, axis=-1) for a in (va, vc, var, origin, velocity, speed))
    u = _headings(flat, origin, velocity, speed, xp)
    ux, uy = u[:, 0], u[:, 1]  # (H, C)
    f = noise.variance_factor
    uxx, uyy = ux * ux, uy * uy
    xx, yy, xy = f * (var + va * uxx + vc * uyy), f * (var + va * uyy + vc * uxx), f * (va - vc) * ux * uy
    cov = xp.stack([xp.stack([xx, xy], 1), xp.stack([xy, yy], 1)], 1)  # (H, 2, 2, C)
    unknown = xp.isnan(state_cov[0])  # no state (never seen): the whole matrix is unknown
    if xp is not np or unknown.any():
        cov = xp.where(xp.repeat(unknown, paths_per), xp.nan, cov)
    return cov


def position_covariance(positions: np.ndarray, origin: np.ndarray, velocity: np.ndarray, state_cov: np.ndarray,
                        ahead: np.ndarray, noise: MotionNoise) -> np.ndarray:
    """The covariance (N, H, 2, 2) m^2 of each position of paths (N, H, 2) m (the module docstring).

    origin, velocity: (N, 2) the filter's estimate at each one's last sample (m, m/s); state_cov:
    (N, 3) its (pp, pv, vv) per axis (NaN rows give NaN); ahead: (H,) or (N, H) s after each one's
    last sample. A view of `covariance_components`' layout."""
    ahead = np.asarray(ahead, dtype=np.float64)
    ahead = ahead[:, None] if ahead.ndim == 1 else ahead.T
    flat = np.ascontiguousarray(np.transpose(positions, (1, 2, 0)))
    return covariance_components(flat, np.ascontiguousarray(origin.T), np.ascontiguousarray(velocity.T),
                                 np.ascontiguousarray(state_cov.T), ahead, noise).transpose(3, 0, 1, 2)


__all__ = ["LAW", "SPEED_FLOOR", "MotionNoise", "covariance_components", "ellipse_axes", "ellipse_radius", "ellipse_scale", "headings",
           "mahalanobis_squared", "position_covariance", "sds", "state_variance"]
