"""Who is near whom: runs of a cell-sorted order, in jax.numpy, so that the forces between N
pedestrians cost O(N).

The plane is cut into cells `cutoff` wide and `cutoff / ROWS` tall, and the pedestrians are sorted
by cell, column after column. The 2 ROWS + 1 cells of one column around a pedestrian's row are then
one run of consecutive pedestrians in that order, and the three columns around it (left, own, right)
hold everyone within the cut-off. Each run is read as a slice of `run_length` sorted pedestrians (a
static size, so that the lookup compiles once; a longer run is reported, never cut silently). The
slots are candidates: the forces (sfmnn.world.social) keep those closer than the cut-off where the
pedestrians are when the forces are taken.

Why runs and not one index list per pedestrian: XLA's CPU backend copies a slice of consecutive
values far faster than it gathers as many scattered ones, and it sorts one int32 array (cell and
index packed into it) several times faster than it argsorts; squeezing the neighbours into a short
list needs a sort or a prefix sum per row, both slow there (docs/benchmarks.md). Shapes depend only on
N and run_length, not on where anyone is: the runs can be rebuilt inside a compiled loop at every
step. The grid spans the crowd's own bounding box (no fixed arena), so memory is O(N) too.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

RUNS = 3  # columns of cells around a pedestrian: left, own, right
ROWS = 4  # rows of cells per cut-off: a run spans 2 ROWS + 1 of them, (2 + 1 / ROWS) cut-offs
TOO_WIDE = np.iinfo(np.int32).max  # cell_runs' longest run when the crowd is too wide to number its cells


class CellRuns(NamedTuple):
    """Who may push whom (a pytree: it can be built inside a compiled loop and batched with vmap)."""

    order: jnp.ndarray  # (N,) int32: the pedestrians sorted by cell
    start: jnp.ndarray  # (N, RUNS) int32: where each of a pedestrian's runs begins in `order`
    mask: jnp.ndarray  # (N, RUNS * run_length) bool: the slot holds a candidate (another pedestrian, present)
    cutoff_m: jnp.ndarray  # () m: only candidates closer than this interact

    def gather(self, *xs):
        """The values xs (N,) each (one dtype) of the pedestrian in every slot: one (N, RUNS *
        run_length) array per x (padding: 0). Gathered together: one slice per run for all of them."""
        return self.read(self.table(*xs), self.start)

    def table(self, *xs):
        """xs (N,) each side by side in the runs' order, then run_length rows of 0 (a run near the end
        never slides back): (N + run_length, len(xs))."""
        rows = jnp.stack(xs, -1)[self.order]
        return jnp.concatenate([rows, jnp.zeros((self.mask.shape[-1] // RUNS, len(xs)), rows.dtype)])

    def read(self, table, start):
        """The slots of the runs that begin at start (B, RUNS) (some pedestrians' rows of self.start),
        read from a table: one (B, RUNS * run_length) array per column of the table."""
        length = self.mask.shape[-1] // RUNS

        def run(s):
            return jax.lax.dynamic_slice(table, (s, 0), (length, table.shape[1]))

        slots = jax.vmap(jax.vmap(run))(start).reshape(start.shape[0], RUNS * length, table.shape[1])
        return tuple(slots[..., k] for k in range(table.shape[1]))


def _sort_by_key(key, limit: int):
    """(order, sorted key) of int32 keys (N,) in [0, limit): key and index packed into one int32 when
    they fit (a sort of one array, several times faster than argsort on CPU), else argsort."""
    n = key.shape[0]
    bits = max(int(np.ceil(np.log2(n))), 1)

    def packed(key):
        both = jnp.sort(key * (1 << bits) + jnp.arange(n, dtype=jnp.int32))
        return both & ((1 << bits) - 1), both >> bits

    def argsort(key):
        order = jnp.argsort(key).astype(jnp.int32)
        return order, key[order]

    return jax.lax.cond(limit <= 2 ** (31 - bits), packed, argsort, key)


def cell_runs(p, cutoff_m: float, run_length: int):
    """(CellRuns, longest) for positions p (N, 2) m: every other present pedestrian within cutoff_m of
    p_i is a candidate of i in exactly one slot. longest (int32): the most pedestrians a run held;
    above run_length, candidates may be missing (rebuild with at least that much room); TOO_WIDE when
    the crowd spans more cells than int32 keys can number (about 30 km across, for a 2 m cut-off).
    NaN positions (absent walkers) are nobody's candidates and have none."""
    n = p.shape[0]
    present = jnp.all(jnp.isfinite(p), axis=1)
    q = jnp.where(present[:, None], p, 0.0)
    cell = jnp.floor(q / jnp.array([cutoff_m, cutoff_m / ROWS])).astype(jnp.int32)
    low = jnp.min(jnp.where(present[:, None], cell, jnp.iinfo(jnp.int32).max), axis=0)
    cell = cell - low + jnp.array([1, ROWS])  # the ring of empty cells around keeps a column's run from reaching the next
    stride = jnp.max(jnp.where(present, cell[:, 1], 0)) + ROWS + 1
    last = (jnp.max(jnp.where(present, cell[:, 0], 0)) + 2) * stride  # past every run's reach
    key = jnp.where(present, cell[:, 0] * stride + cell[:, 1], last)  # absent walkers sort last, in no run
    order, sorted_key = _sort_by_key(key, last + 1)
    middle = key[:, None] + jnp.arange(-1, RUNS - 1, dtype=jnp.int32) * stride  # (N, RUNS): the column's own row
    start = jnp.searchsorted(sorted_key, middle - ROWS, side="left").astype(jnp.int32)
    count = jnp.searchsorted(sorted_key, middle + ROWS, side="right").astype(jnp.int32) - start
    rank = jnp.zeros(n, jnp.int32).at[order].set(jnp.arange(n, dtype=jnp.int32))  # each one's place in the order
    slot = start[..., None] + jnp.arange(run_length)
    mask = (slot < (start + count)[..., None]).reshape(n, -1) & (slot.reshape(n, -1) != rank[:, None]) & present[:, None]
    extent = jnp.where(present[:, None], q, jnp.nan)
    extent = (jnp.nanmax(extent, axis=0) - jnp.nanmin(extent, axis=0)) / jnp.array([cutoff_m, cutoff_m / ROWS])
    fits = ~jnp.any(present) | ((extent[0] + 3) * (extent[1] + 2 * ROWS + 2) < 2.0**30)  # in floats: the keys may have wrapped
    longest = jnp.where(fits, jnp.max(jnp.where(present[:, None], count, 0)), TOO_WIDE)
    return CellRuns(order, start, mask, jnp.asarray(cutoff_m, p.dtype)), longest


def neighbour_sets(runs: CellRuns, p) -> list[set[int]]:
    """Each pedestrian's neighbours at positions p (N, 2) m (its candidates closer than the cut-off) as
    a set of indices (numpy; for tests and small checks)."""
    n = runs.order.shape[0]
    who, x, y = (np.asarray(a) for a in runs.gather(jnp.arange(n, dtype=p.dtype), p[:, 0], p[:, 1]))
    near = np.asarray(runs.mask) & ((np.asarray(p[:, :1]) - x) ** 2 + (np.asarray(p[:, 1:]) - y) ** 2 < float(runs.cutoff_m) ** 2)
    return [set(row[keep].astype(int).tolist()) for row, keep in zip(who, near)]


__all__ = ["ROWS", "RUNS", "TOO_WIDE", "CellRuns", "cell_runs", "neighbour_sets"]
