"""Wall segments: closest points, distances, unit normals and segment visibility (vectorised, jax.numpy).

A wall is a segment given by its two end points; a scene's walls are an array (W, 2, 2) m:
walls[w, 0] is the start and walls[w, 1] the end. Every function broadcasts over leading axes of
the query points, so one call serves any number of pedestrians, simulations and goals.
"""

import jax.numpy as jnp
import numpy as np

from sfmnn.errors import InputError

EPS = 1e-9  # m; below this a length counts as zero


def check_walls(walls) -> np.ndarray:
    """User-given walls as a float64 (W, 2, 2) array in m (W may be 0; None: no walls), or InputError."""
    if walls is None:
        return np.zeros((0, 2, 2))
    try:
        w = np.asarray(walls, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("walls must be numbers: a (W, 2, 2) array of segment end points in m") from None
    if w.size == 0:
        return w.reshape(0, 2, 2)
    if w.ndim != 3 or w.shape[1:] != (2, 2):
        raise InputError(f"walls must have shape (W, 2, 2) (segment start and end points, m), got {w.shape}")
    if not np.isfinite(w).all():
        raise InputError(f"walls must be finite, segment {int(np.argwhere(~np.isfinite(w))[0][0])} is not")
    return w


def _parts(p, walls):
    """Coordinates split by axis (component form vectorises far better than trailing axes of 2)."""
    px, py = p[..., 0:1], p[..., 1:2]  # (..., 1)
    ax, ay, bx, by = walls[:, 0, 0], walls[:, 0, 1], walls[:, 1, 0], walls[:, 1, 1]  # (W,)
    return px, py, ax, ay, bx - ax, by - ay


def closest_points(p, walls):
    """Closest point of every wall segment to every point.

    p: (..., 2) m; walls: (W, 2, 2) m. Returns (..., W, 2) m. A zero-length segment is a point.
    """
    px, py, ax, ay, ux, uy = _parts(p, walls)
    s = jnp.clip(((px - ax) * ux + (py - ay) * uy) / jnp.maximum(ux * ux + uy * uy, EPS), 0.0, 1.0)
    return jnp.stack([ax + s * ux, ay + s * uy], axis=-1)


def wall_components(p, walls):
    """Distance d_w and the normal's components (n_x, n_y), each (..., W): see distances_normals."""
    px, py, ax, ay, ux, uy = _parts(p, walls)
    length2 = ux * ux + uy * uy
    s = jnp.clip(((px - ax) * ux + (py - ay) * uy) / jnp.maximum(length2, EPS), 0.0, 1.0)
    dx, dy = px - (ax + s * ux), py - (ay + s * uy)
    r2 = dx * dx + dy * dy
    d = jnp.maximum(jnp.sqrt(r2 + EPS * EPS) - EPS, 0.0)  # smooth at 0: finite gradient on the wall
    length = jnp.sqrt(length2)
    has_length = length > EPS
    left_x = jnp.where(has_length, -uy / jnp.maximum(length, EPS), 1.0)
    left_y = jnp.where(has_length, ux / jnp.maximum(length, EPS), 0.0)
    on_wall = d <= EPS
    inv = 1.0 / jnp.sqrt(jnp.where(on_wall, 1.0, r2))  # 1/|p - c|, not 1/d (d is up to EPS short of it)
    return d, jnp.where(on_wall, left_x, dx * inv), jnp.where(on_wall, left_y, dy * inv)


def distances_normals(p, walls):
    """Distance d_w and unit normal n_w (from the wall's closest point toward p) for every wall.

    p: (..., 2) m; walls: (W, 2, 2) m. Returns d (..., W) m and n (..., W, 2).
    For a point exactly on a segment the normal is the segment's left normal (rotated +90 degrees),
    so it is always a unit vector and never NaN.
    """
    d, nx, ny = wall_components(p, walls)
    return d, jnp.stack([nx, ny], axis=-1)


def visible(a, b, walls, clearance, d_a=None, d_b=None):
    """Whether the straight walk a-b keeps `clearance` m from every wall.

    Where an end point itself is closer than `clearance` to a wall (a pedestrian next to a wall),
    the walk only has to get no closer to that wall than that end point is. Then the walk's closest
    approach to a wall it does not cross is at one of the wall's end points, which is all we test.
    a, b: (..., 2) m; walls: (W, 2, 2); d_a, d_b: the points' wall distances (..., W) if already known.
    Returns (...,) bool. With no walls, everything is visible.
    """
    shape = jnp.broadcast_shapes(a.shape, b.shape)[:-1]
    if walls.shape[0] == 0:
        return jnp.ones(shape, dtype=bool)
    d_a = wall_components(a, walls)[0] if d_a is None else d_a
    d_b = wall_components(b, walls)[0] if d_b is None else d_b
    need = jnp.minimum(clearance, jnp.minimum(d_a, d_b)) - 1e-6
    ax, ay, bx, by = a[..., 0:1], a[..., 1:2], b[..., 0:1], b[..., 1:2]
    cx, cy, dx, dy = walls[:, 0, 0], walls[:, 0, 1], walls[:, 1, 0], walls[:, 1, 1]
    vx, vy = bx - ax, by - ay
    inv_len2 = 1.0 / jnp.maximum(vx * vx + vy * vy, EPS)

    def far_enough(qx, qy):  # wall end point q is at least `need` from the walk
        s = jnp.clip(((qx - ax) * vx + (qy - ay) * vy) * inv_len2, 0.0, 1.0)
        ex, ey = qx - ax - s * vx, qy - ay - s * vy
        return ex * ex + ey * ey >= need * jnp.abs(need)

    o1 = vx * (cy - ay) - vy * (cx - ax)
    o2 = vx * (dy - ay) - vy * (dx - ax)
    o3 = (dx - cx) * (ay - cy) - (dy - cy) * (ax - cx)
    o4 = (dx - cx) * (by - cy) - (dy - cy) * (bx - cx)
    crossing = (o1 * o2 < 0) & (o3 * o4 < 0)
    return jnp.all(~crossing & far_enough(cx, cy) & far_enough(dx, dy), axis=-1)
