"""The cell runs find exactly the pairs within the cut-off (brute force as the oracle)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sfmnn.world.neighbours import RUNS, TOO_WIDE, cell_runs, neighbour_sets
from sfmnn.world.social import AnisotropicRepulsion, BodyContact, social_acceleration_m_s2


def _brute(p, cutoff):
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    ok = np.isfinite(p).all(axis=1)
    near = (d < cutoff) & ok[:, None] & ok[None] & ~np.eye(len(p), dtype=bool)
    return [set(np.flatnonzero(row)) for row in near]


@pytest.mark.parametrize("seed, n, spread, cutoff", [(0, 200, 10.0, 2.0), (1, 500, 30.0, 2.5), (2, 64, 3.0, 1.0),
                                                    (3, 300, 1e3, 2.0), (4, 1024, 40.0, 2.0)])
def test_the_neighbours_are_exactly_those_within_the_cut_off(seed, n, spread, cutoff):
    rng = np.random.default_rng(seed)
    p = rng.uniform(-spread, spread, (n, 2)) + rng.uniform(-1e4, 1e4, 2)  # anywhere in the plane, negative too
    p[: n // 10] = p[n // 10 : 2 * (n // 10)] + rng.normal(0, 0.05, (n // 10, 2))  # close pairs
    p = p.astype(np.float32)
    runs, longest = jax.jit(cell_runs, static_argnums=(1, 2))(jnp.asarray(p), cutoff, 96)
    assert int(longest) <= 96
    assert runs.mask.shape == (n, RUNS * 96) and runs.order.dtype == jnp.int32
    assert neighbour_sets(runs, jnp.asarray(p)) == _brute(p.astype(np.float64), cutoff)
    who = np.asarray(runs.gather(jnp.arange(n, dtype=jnp.int32))[0])
    for i, (row, keep) in enumerate(zip(who, np.asarray(runs.mask))):
        assert len(set(row[keep])) == keep.sum() and i not in row[keep]  # nobody twice, nobody itself


def test_a_crowd_spread_too_wide_to_pack_its_cells_is_sorted_the_slow_way():
    # 5,000 x 20,000 cells of 1 m x 0.25 m (1e8 keys) do not fit beside 8 bits of index in an int32 (2^23): argsort
    p = np.array([[0.0, 0.0], [0.5, 0.0], [5000.0, 5000.0], [5000.3, 5000.2], [0.2, 0.3]] * 40, np.float32)
    p += np.random.default_rng(5).normal(0, 1e-3, p.shape).astype(np.float32)
    runs, longest = cell_runs(jnp.asarray(p), 1.0, 128)
    assert int(longest) <= 128 and neighbour_sets(runs, jnp.asarray(p)) == _brute(p.astype(np.float64), 1.0)


def test_absent_walkers_have_no_neighbours_and_are_nobody_s():
    p = np.array([[0.0, 0.0], [0.5, 0.0], [np.nan, np.nan], [0.2, 0.3], [9.0, 9.0]], np.float32)
    runs, longest = cell_runs(jnp.asarray(p), 1.0, 4)
    assert neighbour_sets(runs, jnp.asarray(p)) == [{1, 3}, {0, 3}, set(), {0, 1}, set()]
    later = np.nan_to_num(p, nan=0.1)  # where the simulator keeps a walker that left: still nobody's neighbour
    assert neighbour_sets(runs, jnp.asarray(later)) == [{1, 3}, {0, 3}, set(), {0, 1}, set()]
    assert int(longest) == 3  # the column of cells around walker 0 holds 0, 1 and 3


@pytest.mark.parametrize("seed, absent", [(7, 0.2), (8, 0.5), (9, 0.9)])
def test_absent_walkers_among_present_ones_are_skipped_exactly_as_the_brute_force_skips_them(seed, absent):
    # absent (NaN, in one coordinate or both) walkers scattered through a crowd with close pairs, away from the origin: the present ones' sets are
    # the brute force's over the present ones only, and every absent one has none and is nobody's
    rng = np.random.default_rng(seed)
    p = rng.uniform(-6, 6, (150, 2)) + np.array([-300.0, 120.0])
    p[1::7] = p[0::7][: len(p[1::7])] + rng.normal(0, 0.1, (len(p[1::7]), 2))
    gone = rng.random(150) < absent
    p[gone, 0] = np.nan
    p[gone & (rng.random(150) < 0.5), 1] = np.nan  # some are missing one coordinate only: absent as well
    p = p.astype(np.float32)
    runs, longest = cell_runs(jnp.asarray(p), 1.5, 64)
    assert int(longest) <= 64
    sets = neighbour_sets(runs, jnp.asarray(p))
    assert sets == _brute(p.astype(np.float64), 1.5)
    assert all(sets[i] == set() for i in np.flatnonzero(gone)) and not set().union(*sets) & set(np.flatnonzero(gone).tolist())
    present = np.flatnonzero(~gone)
    alone = _brute(p[present].astype(np.float64), 1.5)  # the present walkers on their own, renumbered
    assert [sets[i] for i in present] == [{int(present[j]) for j in row} for row in alone]
    # the runs themselves hold no absent walker: none has a candidate and none is one, so a force summed over the runs
    # (which need not test distances) never meets one, even where the positions are later filled in
    who, mask = np.asarray(runs.gather(jnp.arange(150, dtype=jnp.int32))[0]), np.asarray(runs.mask)
    assert not mask[gone].any() and not np.isin(who[mask], np.flatnonzero(gone)).any()
    filled = np.where(np.isnan(p), np.float32(0.0), p)  # a coordinate filled in: the other may sit among the present
    assert neighbour_sets(runs, jnp.asarray(filled)) == sets


def test_one_walker_or_nobody_present_has_no_neighbours():
    runs, longest = cell_runs(jnp.zeros((1, 2)), 2.0, 4)
    assert neighbour_sets(runs, jnp.zeros((1, 2))) == [set()] and int(longest) == 1
    gone = jnp.full((3, 2), jnp.nan)
    runs, longest = cell_runs(gone, 2.0, 4)
    assert neighbour_sets(runs, jnp.zeros((3, 2))) == [set(), set(), set()] and int(longest) == 0


def test_a_crowd_too_wide_to_number_its_cells_is_reported_not_answered():
    p = np.array([[0.0, 0.0], [0.5, 0.0], [4e4, 4e4], [4e4 + 0.5, 4e4]], np.float32)  # 4e4 x 1.6e5 cells of 1 m x 0.25 m
    assert int(cell_runs(jnp.asarray(p), 1.0, 8)[1]) == TOO_WIDE
    assert int(cell_runs(jnp.asarray(p / 4), 1.0, 8)[1]) == 2  # 1e4 m across still fits


def test_a_run_longer_than_its_room_is_reported():
    p = np.random.default_rng(4).uniform(0, 0.5, (12, 2)).astype(np.float32)  # 12 in one cell of 1 m, all within 1 m
    assert int(cell_runs(jnp.asarray(p), 1.0, 5)[1]) == 12
    runs, longest = cell_runs(jnp.asarray(p), 1.0, 12)
    assert int(longest) == 12 and neighbour_sets(runs, jnp.asarray(p)) == _brute(p.astype(np.float64), 1.0)


def test_the_forces_over_the_runs_are_those_over_an_index_list():
    rng = np.random.default_rng(6)
    n = 400
    p = jnp.asarray(rng.uniform(0, 28, (n, 2)), jnp.float32)
    v = jnp.asarray(rng.normal(0, 1, (n, 2)), jnp.float32)
    e = v / jnp.linalg.norm(v, axis=1, keepdims=True)
    mass, radius = jnp.asarray(rng.uniform(60, 90, n), jnp.float32), jnp.asarray(rng.uniform(0.25, 0.35, n), jnp.float32)
    runs, _ = cell_runs(p, 2.0, 32)
    sets = _brute(np.asarray(p, np.float64), 2.0)  # the pairs within the cut-off, found without the runs
    listed = np.full((n, max(map(len, sets))), n, np.int32)
    for i, s in enumerate(sets):
        listed[i, : len(s)] = sorted(s)
    laws = AnisotropicRepulsion(), BodyContact()
    got = social_acceleration_m_s2(p, v, e, runs, mass, radius, *laws)
    want = social_acceleration_m_s2(p, v, e, jnp.asarray(listed), mass, radius, *laws)
    assert float(jnp.max(jnp.abs(want))) > 1.0  # some are pushed hard
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("limit", [2**10, 2**30])
def test_the_packed_sort_and_argsort_agree(limit):
    from sfmnn.world.neighbours import _sort_by_key

    key = jnp.asarray(np.random.default_rng(7).integers(0, min(limit, 2**20), 1000), jnp.int32)
    order, sorted_key = _sort_by_key(key, limit)  # 2^10 packs beside 10 bits of index; 2^30 does not
    np.testing.assert_array_equal(order, np.argsort(np.asarray(key), kind="stable"))
    np.testing.assert_array_equal(sorted_key, np.sort(np.asarray(key)))


# Mutation testing (docs/reliability.md section 6): the runs themselves, their sizes and their limits, exactly.

def _cell_block(p, cutoff):
    """Brute force over the cells: each present walker's candidates (the other present walkers in the 3
    columns x (2 ROWS + 1) rows of cells around its own) and the most walkers one column of that block holds."""
    from sfmnn.world.neighbours import ROWS

    ok = np.isfinite(p).all(axis=1)
    cell = np.floor(np.where(ok[:, None], p, 0) / np.array([cutoff, cutoff / ROWS], np.float32)).astype(np.int64)
    dc, dr = cell[None, :, 0] - cell[:, None, 0], np.abs(cell[None, :, 1] - cell[:, None, 1])
    block = (np.abs(dc) <= 1) & (dr <= ROWS) & ok[:, None] & ok[None]
    cands = [set(np.flatnonzero(row & (np.arange(len(p)) != i)).tolist()) for i, row in enumerate(block)]
    longest = max(int((block & (dc == k)).sum(axis=1).max()) for k in (-1, 0, 1))
    return cands, longest


@pytest.mark.parametrize("stretch", [(1.0, 1.0), (5.0, 0.15)])
def test_the_candidates_are_exactly_the_walkers_in_the_cells_around_and_the_longest_run_is_counted(stretch):
    # walkers on cell edges (a 0.25 m lattice, cut-off 1 m) and between them, away from the origin, some absent; one
    # present walker at the top right corner of the crowd (its right run reaches past the last column) and one at the
    # bottom left; the crowd square, or 15 m wide and 0.45 m tall (more columns than rows)
    rng = np.random.default_rng(11)
    lattice = np.stack(np.meshgrid(np.arange(12), np.arange(12)), -1).reshape(-1, 2) * 0.25
    p = np.concatenate([lattice[rng.choice(144, 60, replace=False)], rng.uniform(0, 3, (60, 2))]) * np.array(stretch)
    p = np.concatenate([p, [np.array([3.5, 3.5]) * stretch, [-0.3, -0.4]]]) + np.array([-40.0, 17.0])
    p = p.astype(np.float32)
    p[rng.choice(120, 25, replace=False), rng.integers(0, 2, 25)] = np.nan
    cands, most = _cell_block(p, 1.0)
    runs, longest = cell_runs(jnp.asarray(p), 1.0, 40)
    assert int(longest) == most and most > 5
    who, mask = np.asarray(runs.gather(jnp.arange(len(p), dtype=jnp.int32))[0]), np.asarray(runs.mask)
    assert [set(row[keep].tolist()) for row, keep in zip(who, mask)] == cands
    assert (mask.sum(axis=1) == [len(c) for c in cands]).all()  # each candidate in exactly one slot
    near = _brute(p.astype(np.float64), 1.0)
    assert neighbour_sets(runs, jnp.asarray(p)) == near and all(a <= c for a, c in zip(near, cands))
    assert all(type(j) is int for s in neighbour_sets(runs, jnp.asarray(p)) for j in s)  # indices, not floats equal to them


def test_gathered_integers_stay_integers():
    p = jnp.asarray(np.random.default_rng(12).uniform(0, 2, (9, 2)), jnp.float32)
    runs, _ = cell_runs(p, 1.0, 9)
    big = jnp.arange(9, dtype=jnp.int32) + 2**24 + 1  # not a float32
    who, label = runs.gather(jnp.arange(9, dtype=jnp.int32), big)
    assert who.dtype == jnp.int32 and label.dtype == jnp.int32
    np.testing.assert_array_equal(np.asarray(label)[np.asarray(runs.mask)], np.asarray(who)[np.asarray(runs.mask)] + 2**24 + 1)


def test_the_largest_crowd_that_fits_is_answered_and_one_cell_more_is_not():
    # cut-off 1 m: cells 1 m x 0.25 m; the bound on the keys is (x extent + 3) (y extent in cells + 2 ROWS + 2) < 2^30,
    # here 16384 x 65535 (answered) and 16384 x 65536 (refused); both exact in float32
    # (1 km east of the origin: the extent is a difference, not a coordinate)
    for top, want in ((16381.25, 2), (16381.5, TOO_WIDE)):
        p = jnp.asarray([[1000.0, 0.0], [1000.5, 0.0], [17381.0, top], [17380.5, top]], jnp.float32)
        runs, longest = cell_runs(p, 1.0, 4)
        assert int(longest) == want
    assert neighbour_sets(runs, p) == [{1}, {0}, {3}, {2}]


def test_the_packed_sort_is_used_only_where_key_and_index_fit_in_an_int32():
    from sfmnn.world.neighbours import _sort_by_key

    rng = np.random.default_rng(13)
    for limit in (2**21, 2**22, 2**31 - 1):  # 1000 keys: 10 bits of index; 2^21 keys fit beside them, 2^22 do not
        key = np.concatenate([rng.integers(0, limit, 998), [limit - 1, limit - 1]]).astype(np.int32)
        order, sorted_key = _sort_by_key(jnp.asarray(key), limit)
        np.testing.assert_array_equal(order, np.argsort(key, kind="stable"))
        np.testing.assert_array_equal(sorted_key, np.sort(key))


def test_a_tall_narrow_crowd_far_from_the_origin_is_numbered_from_its_own_corner():
    # 1 m x 10 km, 90 km below the origin: its cells fit an int32 only counted from its own lowest row and column
    rng = np.random.default_rng(14)
    p = np.stack([rng.uniform(0, 1, 200), rng.uniform(-1e5, -9e4, 200)], -1)
    p[1::2] = p[0::2] + rng.normal(0, 0.3, (100, 2))
    p = p.astype(np.float32)
    runs, longest = cell_runs(jnp.asarray(p), 1.0, 8)
    assert int(longest) <= 8
    assert neighbour_sets(runs, jnp.asarray(p)) == _brute(p.astype(np.float64), 1.0)


def test_the_cut_off_keeps_the_positions_dtype():
    p = jnp.asarray([[0.0, 0.0], [0.5, 0.25], [3.0, 1.0]], jnp.float16)
    runs, longest = cell_runs(p, 1.0, 4)
    assert runs.cutoff_m.dtype == jnp.float16 and float(runs.cutoff_m) == 1.0 and int(longest) == 2
    assert neighbour_sets(runs, p) == [{1}, {0}, set()]
