"""Social Force Model forces and the semi-implicit Euler step: pure functions on arrays (jax.numpy).
The forces between pedestrians are in sfmnn.world.social.

    m dv/dt = f_o + sum_w f_w,   dp/dt = v
    f_o = m (v_d e_d - v) / tau
    f_w = A exp((r - d_w)/B) n_w + k1 g(r - d_w) n_w - k2 g(r - d_w) (v . t_w) t_w,   g(x) = max(0, x)
"""

from dataclasses import dataclass

import jax.numpy as jnp

from sfmnn.world.geometry import wall_components

MAX_EXPONENT = 60.0  # cap on (r - d_w)/B so that a pedestrian inside a wall cannot overflow exp


@dataclass(frozen=True)
class WallParams:
    """Wall-force coefficients; a zero coefficient switches its term off exactly."""

    A: float = 1000.0  # repulsion strength, N
    B: float = 0.08  # repulsion range, m (> 0)
    r: float = 0.3  # body radius, m
    k1: float = 0.0  # body compression, kg/s^2 (Helbing 2000: 1.2e5); off for the paper's datasets
    k2: float = 0.0  # sliding friction, kg/(m s) (Helbing 2000: 2.4e5); off for the paper's datasets

    def __post_init__(self):
        for name in ("A", "r", "k1", "k2"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"wall parameter {name} must be >= 0, got {getattr(self, name)}")
        if not self.B > 0:
            raise ValueError(f"wall parameter B must be > 0 m, got {self.B}")


def attraction_force(v, e_d, v_d, tau, m):
    """f_o = m (v_d e_d - v) / tau, N.

    v, e_d: (..., 2) m/s and unit; v_d: (...) m/s; tau: (...) s; m: (...) kg. Returns (..., 2) N.
    """
    return (m / tau)[..., None] * (v_d[..., None] * e_d - v)


def wall_force(p, v, walls, wall: WallParams, radius_m=None, with_friction: bool = False):
    """Sum over wall segments of f_w, N.

    p, v: (..., 2) m and m/s; walls: (W, 2, 2) m; radius_m (...) m each body's radius (None: wall.r).
    Returns (..., 2) N (zeros when W = 0); with_friction: (that, the friction's matrix (kxx, kxy, kyy)
    (...) kg/s each, sum_w k2 g(r - d_w) t_w t_w^T, the part of f_w that is -K v: `friction_step`'s).
    """
    d, nx, ny = wall_components(p, walls)
    r = wall.r if radius_m is None else radius_m[..., None]
    normal, friction = contact_law(r - d, wall.A, wall.B, wall.k1, wall.k2)
    fx, fy = normal * nx, normal * ny
    if wall.k2:  # t = (-n_y, n_x); the wall stands, so the relative tangential velocity is -(v . t)
        slide = friction * (-v[..., 0:1] * ny + v[..., 1:2] * nx)
        fx, fy = fx + slide * ny, fy - slide * nx
    force = jnp.stack([jnp.sum(fx, -1), jnp.sum(fy, -1)], axis=-1)
    if not with_friction:
        return force
    return force, tuple(jnp.sum(friction * c, -1) for c in (ny * ny, -nx * ny, nx * nx))  # t t^T, t = (-n_y, n_x)


def contact_law(overlap, A: float, B: float, k1: float, k2: float):
    """Helbing, Farkas and Vicsek (2000)'s contact law, shared by walls and bodies: (the normal force's
    magnitude A exp(overlap / B) + k1 g(overlap), N, and the friction coefficient k2 g(overlap), kg/s, by
    which the relative tangential velocity is multiplied), g(x) = max(0, x); overlap m (any shape:
    radius minus distance). A zero coefficient switches its term off exactly."""
    normal = jnp.zeros_like(overlap)
    if A:
        normal = normal + A * jnp.exp(jnp.minimum(overlap / B, MAX_EXPONENT))
    contact = jnp.maximum(overlap, 0.0)
    if k1:
        normal = normal + k1 * contact
    return normal, k2 * contact


def semi_implicit_step(p, v, a, dt):
    """One semi-implicit Euler step, the integrator of the simulator and of every rollout: v' = v + a dt,
    then p' = p + v' dt. p m, v m/s, a m/s^2 (any matching shapes), dt s. Returns (p', v')."""
    v = v + a * dt
    return p + v * dt, v


def friction_step(p, v, a, friction, dt):
    """`semi_implicit_step` with the sliding friction taken implicitly: friction = (kxx, kxy, kyy) (N,)
    1/s each, the symmetric matrix K (per unit mass) for which the friction's acceleration holds -K v
    (a walker's own velocity; a: every acceleration at v, friction included, (N, 2) m/s^2). Then
    v' = v + dt (a - K v + K v') = v + dt (I + dt K)^-1 a, then p' = p + v' dt.

    Why: Helbing, Farkas and Vicsek's friction k2 g(overlap) damps at k2 overlap / m, about 170/s for
    5 cm of overlap (k2 = 2.4e5 kg/(m s), 70 kg), so explicit Euler at 0.01 s overshoots (h rate > 2
    for a pair) and dense counterflow blows up; the implicit step damps at any dt, and a neighbour's
    velocity stays explicit (a Jacobi split: (I + dt K)^-1 (I + dt C) has row sums <= 1, so no pair
    gains speed). K = 0 gives semi_implicit_step exactly."""
    kxx, kxy, kyy = (dt * k for k in friction)
    det = (1 + kxx) * (1 + kyy) - kxy * kxy  # > 0: K is positive semi-definite
    ax, ay = a[..., 0], a[..., 1]
    solved = jnp.stack([((1 + kyy) * ax - kxy * ay) / det, ((1 + kxx) * ay - kxy * ax) / det], -1)
    return semi_implicit_step(p, v, solved, dt)
