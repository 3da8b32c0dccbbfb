"""The cell list finds exactly the pairs within the cut-off (brute force as the oracle)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sfmnn.world.neighbours import cell_neighbours


def _brute(p, cutoff):
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    ok = np.isfinite(p).all(axis=1)
    near = (d < cutoff) & ok[:, None] & ok[None] & ~np.eye(len(p), dtype=bool)
    return [set(np.flatnonzero(row)) for row in near]


def _sets(neighbours, n):
    return [set(int(j) for j in row if j < n) for row in np.asarray(neighbours)]


@pytest.mark.parametrize("seed, n, spread, cutoff", [(0, 200, 10.0, 2.0), (1, 500, 30.0, 2.5), (2, 64, 3.0, 1.0),
                                                    (3, 300, 1e3, 2.0)])
def test_the_neighbours_are_exactly_those_within_the_cut_off(seed, n, spread, cutoff):
    rng = np.random.default_rng(seed)
    p = rng.uniform(-spread, spread, (n, 2)) + rng.uniform(-1e4, 1e4, 2)  # anywhere in the plane, negative too
    p[: n // 10] = p[n // 10 : 2 * (n // 10)] + rng.normal(0, 0.05, (n // 10, 2))  # close pairs
    p = p.astype(np.float32)
    got, overflow = jax.jit(cell_neighbours, static_argnums=(1, 2, 3))(jnp.asarray(p), cutoff, 48, 64)
    assert not bool(overflow.any())
    assert got.shape == (n, 64) and got.dtype == jnp.int32
    assert _sets(got, n) == _brute(p.astype(np.float64), cutoff)
    rows = np.asarray(got)
    assert (np.diff(rows, axis=1) >= 0).all()  # increasing, the empty slots (N) last


def test_absent_walkers_have_no_neighbours_and_are_nobody_s():
    p = np.array([[0.0, 0.0], [0.5, 0.0], [np.nan, np.nan], [0.2, 0.3], [9.0, 9.0]], np.float32)
    got, overflow = cell_neighbours(jnp.asarray(p), 1.0, 4, 3)
    assert _sets(got, 5) == [{1, 3}, {0, 3}, set(), {0, 1}, set()]
    assert not bool(overflow.any())


def test_a_cell_fuller_than_its_capacity_or_too_many_neighbours_are_reported():
    p = np.random.default_rng(4).uniform(0, 0.5, (12, 2)).astype(np.float32)  # 12 in one cell of 1 m, all within 1 m
    assert cell_neighbours(jnp.asarray(p), 1.0, 8, 16)[1].tolist() == [True, False]  # the cell holds 12 > 8
    assert cell_neighbours(jnp.asarray(p), 1.0, 12, 10)[1].tolist() == [False, True]  # each has 11 neighbours > 10
    got, overflow = cell_neighbours(jnp.asarray(p), 1.0, 12, 11)
    assert not bool(overflow.any()) and _sets(got, 12) == _brute(p.astype(np.float64), 1.0)
