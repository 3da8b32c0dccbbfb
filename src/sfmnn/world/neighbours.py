"""Who is near whom: a cell list in jax.numpy, so that the forces between N pedestrians cost O(N).

The plane is cut into square cells of side `cutoff`; every pedestrian is sorted by its cell, and
its neighbours are looked up in its own cell and the eight around it: everyone within the cut-off
is in one of them. Each cell holds at most `cell_capacity` pedestrians and each pedestrian has at
most `max_neighbours` (static sizes, so that the lookup compiles once); more is reported as an
overflow, never silently cut.

The answer is neighbour indices (N, max_neighbours) padded with N (jax-md's convention), the format
sfmnn.world.social sums over. Shapes depend only on N and the capacities, not on where anyone is: the
list can be rebuilt inside a compiled loop at every step. The grid spans the crowd's own bounding
box (no fixed arena), so memory is O(N) too.
"""

import jax.numpy as jnp
import numpy as np

_OFFSETS = np.array([(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)], np.int32)  # the 3 x 3 block of cells


def cell_neighbours(p, cutoff_m: float, cell_capacity: int, max_neighbours: int):
    """(neighbours (N, max_neighbours) int32, overflow) for positions p (N, 2) m: every j != i with
    |p_i - p_j| < cutoff_m, in increasing order, then N in the empty slots. overflow (2,) bool: some
    cell held more than cell_capacity pedestrians, someone had more than max_neighbours (neighbours
    may then be missing: rebuild with more of that room). NaN positions (absent walkers) are nobody's
    neighbours and have none."""
    n = p.shape[0]
    present = jnp.all(jnp.isfinite(p), axis=1)
    q = jnp.where(present[:, None], p, 0.0)
    cell = jnp.floor(q / cutoff_m).astype(jnp.int32)
    low = jnp.min(jnp.where(present[:, None], cell, jnp.iinfo(jnp.int32).max), axis=0)
    cell = cell - low + 1  # from 1: the ring of empty cells around keeps the 3 x 3 lookups from wrapping
    stride = jnp.max(jnp.where(present, cell[:, 1], 0)) + 2
    key = jnp.where(present, cell[:, 0] * stride + cell[:, 1], -1)  # absent walkers sort first, in no cell
    order = jnp.argsort(key)
    sorted_key = key[order]
    around = (cell[:, None, 0] + _OFFSETS[None, :, 0]) * stride + cell[:, None, 1] + _OFFSETS[None, :, 1]  # (N, 9)
    start = jnp.searchsorted(sorted_key, around, side="left")
    count = jnp.searchsorted(sorted_key, around, side="right") - start
    slot = start[..., None] + jnp.arange(cell_capacity)  # (N, 9, cell_capacity)
    j = jnp.where(slot < (start + count)[..., None], order[jnp.minimum(slot, n - 1)], n).reshape(n, -1)
    d2 = jnp.sum((q[:, None] - q[jnp.minimum(j, n - 1)]) ** 2, axis=-1)
    keep = (j < n) & (j != jnp.arange(n)[:, None]) & (d2 < cutoff_m * cutoff_m) & present[:, None]
    # the few within the cut-off first: the forces then run over max_neighbours slots, not 9 cells' worth
    compact = jnp.sort(jnp.where(keep, j, n), axis=1)[:, :max_neighbours]
    overflow = jnp.stack([jnp.any(present[:, None] & (count > cell_capacity)), jnp.any(keep.sum(axis=1) > max_neighbours)])
    return compact.astype(jnp.int32), overflow


__all__ = ["cell_neighbours"]
