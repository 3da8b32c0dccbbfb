"""Forces between pedestrians (DESIGN 2.10): pure functions on arrays (jax.numpy).

Two laws, each usable alone; a zero coefficient switches its term off exactly.

Anisotropic repulsion (Helbing and Molnar 1995; socialforce's and PySocialForce's pedestrian
potential), per unit mass: pedestrian a is pushed away from b down the potential

    V(b) = V0 exp(-b / sigma),   2b = sqrt((|r| + |r - s|)^2 - |s|^2),   r = p_a - p_b,  s = v_b dt_s e_b

b is the semi-minor axis of the ellipse with foci at b's position and where b will be after dt_s
(s: b's speed times dt_s along its direction of motion e_b), so a pedestrian keeps more room in front
of another than beside or behind it. f_ab = -grad_r V(b), weighted 1 when b is within a's field of
view (within phi of a's direction e_a) and c behind.

Body contact (Helbing, Farkas and Vicsek 2000), in N:

    f_ab = [A exp((r_ab - d) / B) + k1 g(r_ab - d)] n + k2 g(r_ab - d) ((v_b - v_a) . t) t

d = |p_a - p_b|, n = (p_a - p_b) / d, t = (-n_y, n_x), r_ab the sum of the two radii, g(x) = max(0, x):
the walls' law (sfmnn.world.physics.contact_law) between two moving bodies. It is symmetric: f_ba = -f_ab.

A pedestrian's neighbours are given as sfmnn.world.neighbours.CellRuns (a crowd's), as indices (N, M)
into the N pedestrians padded with N (jax-md's convention), or as an (N, N) bool matrix: the
neighbour structure decides who interacts, these functions only what the interaction is.
"""

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sfmnn.world.neighbours import CellRuns
from sfmnn.world.physics import contact_law

EPS = 1e-9  # m: below this a length counts as zero
ROW_BLOCK = 512  # pedestrians whose pushes are summed in one go: their (block, M) temporaries stay in cache
B_MIN = 1e-4  # m: the ellipse's semi-minor axis is kept above this (b is 0 on the segment between the foci)


class RepulsionTerms(NamedTuple):
    """The anisotropic repulsion's numbers as arrays (a pytree, so they may be traced: learned, as in
    sfmnn.learn.social). Build them with `AnisotropicRepulsion.terms()` or from a learned branch."""

    V0: object  # m^2/s^2
    sigma: object  # m
    dt_s: object  # s
    cos_phi: object  # cosine of the field of view's half-angle
    c: object  # weight outside the field of view


@dataclass(frozen=True)
class AnisotropicRepulsion:
    """Helbing and Molnar (1995)'s repulsion as socialforce and PySocialForce use it (their defaults:
    the other's step taken 0.4 s ahead, where the 1995 paper took about 2 s)."""

    V0: float = 2.1  # m^2/s^2, strength of the potential (per unit mass)
    sigma: float = 0.3  # m, its range
    dt_s: float = 0.4  # s, how far ahead the other's step is taken
    phi_deg: float = 100.0  # deg, half-angle of the field of view
    c: float = 0.5  # weight of a pedestrian outside the field of view

    def __post_init__(self):
        if not (self.V0 >= 0 and self.sigma > 0 and self.dt_s >= 0 and 0 <= self.phi_deg <= 180 and 0 <= self.c <= 1):
            raise ValueError(f"anisotropic repulsion needs V0 >= 0, sigma > 0, dt_s >= 0, 0 <= phi_deg <= 180 and "
                             f"0 <= c <= 1, got {self}")

    def terms(self) -> RepulsionTerms:
        """The same law as arrays-or-numbers for the force functions."""
        return RepulsionTerms(self.V0, self.sigma, self.dt_s, float(np.cos(np.radians(self.phi_deg))), self.c)


@dataclass(frozen=True)
class BodyContact:
    """Helbing, Farkas and Vicsek (2000)'s law between bodies; defaults theirs (DESIGN 2.10)."""

    A: float = 2000.0  # N, repulsion strength
    B: float = 0.08  # m, repulsion range (> 0)
    k1: float = 1.2e5  # kg/s^2, body compression
    k2: float = 2.4e5  # kg/(m s), sliding friction

    def __post_init__(self):
        if not (self.A >= 0 and self.B > 0 and self.k1 >= 0 and self.k2 >= 0):
            raise ValueError(f"body contact needs A, k1, k2 >= 0 and B > 0, got {self}")


def _norm(x, y):
    return jnp.sqrt(x * x + y * y + EPS * EPS)


def _ellipse(rx, ry, sx, sy):
    """(b, |r|, |r - s|, r - s) by components: 2b = sqrt((|r| + |r - s|)^2 - |s|^2). Component form,
    because XLA's CPU backend runs arrays with a trailing axis of 2 several times slower."""
    qx, qy = rx - sx, ry - sy
    nr, nq = _norm(rx, ry), _norm(qx, qy)
    b = 0.5 * jnp.sqrt(jnp.maximum((nr + nq) ** 2 - (sx * sx + sy * sy), 4 * B_MIN * B_MIN))
    return b, nr, nq, qx, qy


def ellipse_semi_minor_m(r, s):
    """b (...) m of the anisotropic potential for r = p_a - p_b and s = v_b dt_s e_b (..., 2) m."""
    return _ellipse(r[..., 0], r[..., 1], s[..., 0], s[..., 1])[0]


def anisotropic_potential_m2_s2(r, s, law: AnisotropicRepulsion):
    """V(b(r, s)) (...) m^2/s^2, without the field of view (the force is minus its gradient in r)."""
    return law.V0 * jnp.exp(-ellipse_semi_minor_m(r, s) / law.sigma)


def _terms(law: AnisotropicRepulsion | RepulsionTerms | None) -> RepulsionTerms | None:
    """law as RepulsionTerms; None for no law or a dataclass law of zero strength (exactly no term)."""
    if isinstance(law, AnisotropicRepulsion):
        return law.terms() if law.V0 else None
    return law


def motion_direction(vx, vy):
    """Unit direction of motion (ex, ey) of velocities (vx, vy) (...) m/s; 0 when standing (below
    1e-6 m/s), which the field of view reads as seeing all round."""
    speed = jnp.sqrt(vx * vx + vy * vy)
    inv = jnp.where(speed > 1e-6, 1.0 / jnp.maximum(speed, 1e-6), 0.0)
    return vx * inv, vy * inv


def _anisotropic(rx, ry, sx, sy, ex, ey, law: RepulsionTerms):
    """`anisotropic_repulsion_m_s2` by components: (f_x, f_y)."""
    b, nr, nq, qx, qy = _ellipse(rx, ry, sx, sy)
    scale = law.V0 * jnp.exp(-b / law.sigma) / law.sigma * (nr + nq) / (4 * b)  # V / sigma * S / (4 b)
    ahead = -(ex * rx + ey * ry)  # e_a . (p_b - p_a)
    seen = (ahead >= nr * law.cos_phi) | (ex * ex + ey * ey < 0.5)
    scale = jnp.where(seen, scale, law.c * scale)
    return scale * (rx / nr + qx / nq), scale * (ry / nr + qy / nq)


def anisotropic_repulsion_m_s2(r, s, e_a, law: AnisotropicRepulsion | RepulsionTerms):
    """Acceleration (..., 2) m/s^2 of pedestrian a away from b: -grad_r V, in closed form, times the
    field-of-view weight. r = p_a - p_b and s = v_b dt_s e_b (..., 2) m; e_a (..., 2) a's direction (unit,
    or 0: sees all around).

    grad_r b = S (r / |r| + (r - s) / |r - s|) / (4 b), S = |r| + |r - s|, from (2b)^2 = S^2 - |s|^2."""
    terms = _terms(law)
    if terms is None:
        return jnp.zeros_like(r)
    return jnp.stack(_anisotropic(r[..., 0], r[..., 1], s[..., 0], s[..., 1], e_a[..., 0], e_a[..., 1], terms), -1)


def _body(rx, ry, dvx, dvy, radii_m, law: BodyContact, with_friction: bool = False):
    """`body_contact_n` by components, dv = v_b - v_a: (f_x, f_y); with_friction: (f_x, f_y, the
    friction's k2 g (r_ab - d) t t^T as (kxx, kxy, kyy) kg/s: the part of f that is -K v_a)."""
    d = _norm(rx, ry)
    nx, ny = rx / d, ry / d
    normal, friction = contact_law(radii_m - d, law.A, law.B, law.k1, law.k2)
    slide = friction * (-dvx * ny + dvy * nx)  # k2 g ((v_b - v_a) . t)
    force = (normal * nx - slide * ny, normal * ny + slide * nx)
    return force + (friction * ny * ny, -friction * nx * ny, friction * nx * nx) if with_friction else force


def body_contact_n(r, v_a, v_b, radii_m, law: BodyContact):
    """Force (..., 2) N on a from b: r = p_a - p_b (..., 2) m, velocities (..., 2) m/s, radii_m (...) the
    sum of the two radii."""
    dv = v_b - v_a
    return jnp.stack(_body(r[..., 0], r[..., 1], dv[..., 0], dv[..., 1], radii_m, law), -1)


def all_neighbours(n: int) -> np.ndarray:
    """Neighbour indices (n, n - 1): everyone else (for small crowds; padding-free)."""
    idx = np.arange(n)
    rows = [np.delete(idx, i) for i in idx]
    return (np.stack(rows) if rows else np.zeros((0, 0))).reshape(n, max(n - 1, 0)).astype(np.int32)


def social_acceleration_m_s2(p, v, e, neighbours, mass_kg, radius_m, anisotropic: AnisotropicRepulsion | RepulsionTerms | None,
                             body: BodyContact | None, period_x_m: float | None = None, with_friction: bool = False):
    """Every pedestrian's acceleration (N, 2) m/s^2 from its neighbours: the anisotropic repulsion plus
    body contact over its mass. p, v (N, 2) m, m/s; e (N, 2) directions of motion (unit or 0);
    neighbours: CellRuns, (N, M) int indices (N for an empty slot) or social_components' (N, N) bool matrix;
    mass_kg, radius_m (N,). None switches a law off. period_x_m, with_friction: `social_components`'
    (with_friction: (the acceleration, the friction's matrix (kxx, kxy, kyy) (N,) 1/s each))."""
    out = social_components(p[:, 0], p[:, 1], v[:, 0], v[:, 1], e[:, 0], e[:, 1], neighbours, mass_kg, radius_m,
                            anisotropic, body, period_x_m, with_friction)
    return (jnp.stack(out[:2], -1), out[2:]) if with_friction else jnp.stack(out, -1)


def social_components(px, py, vx, vy, ex, ey, neighbours, mass_kg, radius_m,
                      anisotropic: AnisotropicRepulsion | RepulsionTerms | None, body: BodyContact | None,
                      period_x_m: float | None = None, with_friction: bool = False):
    """`social_acceleration_m_s2` by components: (a_x, a_y) (N,) m/s^2 from positions, velocities and
    directions given as (N,) vectors per axis (the form the compiled rollouts carry). neighbours:
    CellRuns (a crowd's, O(N): its candidates closer than its cut-off at p), (N, M) int indices (N:
    an empty slot), or an (N, N) bool matrix, True where column b pushes row a (every pair at once: no
    gathers, faster up to a few hundred pedestrians); the last two are taken as given, with no
    cut-off. period_x_m: the plane repeats every period_x_m m along x (a periodic corridor): each
    pair interacts through its nearest image. with_friction: (a_x, a_y, kxx, kxy, kyy), the last three
    (N,) 1/s the body contact's friction matrix per unit mass, sum_b k2 g(r_ab - d) t t^T / m_a (the part
    of a that is -K v_a; zeros without body contact), for sfmnn.world.physics.friction_step."""
    n = px.shape[0]
    terms = _terms(anisotropic)
    step = jnp.sqrt(vx * vx + vy * vy) * terms.dt_s if terms is not None else jnp.zeros_like(px)  # each one's step ahead, m
    theirs = (px, py, step * ex, step * ey) + ((vx, vy, radius_m) if body is not None else ())
    mine = (px, py, vx, vy, ex, ey) + ((mass_kg, radius_m) if body is not None else ())
    slots = _slot_reader(neighbours, theirs, period_x_m)

    def block(lo, size):
        """(a_x, a_y) (size,) of pedestrians lo .. lo + size - 1."""
        mask, (ox, oy, osx, osy, *moving) = slots(lo, size)
        x, y, u, w, dx, dy, *own = (jax.lax.dynamic_slice_in_dim(a, lo, size) for a in mine)
        rx, ry = x[:, None] - ox, y[:, None] - oy  # (size, M) each
        if period_x_m is not None:
            rx = rx - period_x_m * jnp.round(rx / period_x_m)
        if isinstance(neighbours, CellRuns):  # candidates: those closer than the cut-off now
            mask = mask & (rx * rx + ry * ry < neighbours.cutoff_m * neighbours.cutoff_m)
        fx = fy = jnp.zeros(mask.shape, px.dtype)
        k = ()  # the friction matrix's entries per pair (body contact only)
        if terms is not None:
            ax, ay = _anisotropic(rx, ry, osx, osy, dx[:, None], dy[:, None], terms)
            fx, fy = fx + ax, fy + ay
        if body is not None:
            (ovx, ovy, oradius), (mass, radius) = moving, own
            bx, by, *k = _body(rx, ry, ovx - u[:, None], ovy - w[:, None], radius[:, None] + oradius, body, with_friction)
            fx, fy, k = fx + bx / mass[:, None], fy + by / mass[:, None], [c / mass[:, None] for c in k]
        sums = tuple(jnp.sum(jnp.where(mask, f, 0.0), axis=1) for f in (fx, fy, *k))
        return sums + (jnp.zeros(size, px.dtype),) * 3 if with_friction and not k else sums

    if n <= ROW_BLOCK:
        return block(0, n)

    def next_block(k, sums):
        # the last block ends at n: rows it shares with the one before get the same sums again (at worst
        # ROW_BLOCK - 1 rows twice, for crowds just past a block)
        lo = jnp.minimum(k * ROW_BLOCK, n - ROW_BLOCK)
        return tuple(jax.lax.dynamic_update_slice_in_dim(s, b, lo, 0) for s, b in zip(sums, block(lo, ROW_BLOCK)))

    return jax.lax.fori_loop(0, -(-n // ROW_BLOCK), next_block, (jnp.zeros_like(px),) * (5 if with_friction else 2))


def _slot_reader(neighbours, theirs, period_x_m):
    """read(lo, size) -> (mask (size, M), theirs' values in each slot (size, M) each) for the rows lo ..
    lo + size - 1 of any of social_components' neighbour forms."""
    n = theirs[0].shape[0]
    if isinstance(neighbours, CellRuns):
        if period_x_m is not None:
            raise ValueError("cell runs do not reach across a period: give the periodic corridor index lists or a matrix")
        table = neighbours.table(*theirs)  # once for all rows: one slice per run for all the values

        def read(lo, size):
            start, mask = (jax.lax.dynamic_slice_in_dim(a, lo, size) for a in (neighbours.start, neighbours.mask))
            return mask, neighbours.read(table, start)
    elif neighbours.dtype == jnp.bool_:
        def read(lo, size):
            return jax.lax.dynamic_slice_in_dim(neighbours, lo, size), tuple(x[None, :] for x in theirs)
    else:
        def read(lo, size):
            rows = jax.lax.dynamic_slice_in_dim(neighbours, lo, size)
            j = jnp.where(rows < n, rows, 0)
            return rows < n, tuple(x[j] for x in theirs)
    return read


__all__ = ["AnisotropicRepulsion", "BodyContact", "RepulsionTerms", "all_neighbours", "anisotropic_potential_m2_s2",
           "anisotropic_repulsion_m_s2", "body_contact_n", "ellipse_semi_minor_m", "motion_direction",
           "social_acceleration_m_s2", "social_components"]
