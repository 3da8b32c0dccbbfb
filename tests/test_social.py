"""Forces between pedestrians (sfmnn.world.social) against closed forms, their own potential, and
Newton's third law; switched-off terms are exactly off."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sfmnn.world.physics import WallParams, wall_force
from sfmnn.world.social import (
    AnisotropicRepulsion,
    BodyContact,
    all_neighbours,
    anisotropic_potential_m2_s2,
    anisotropic_repulsion_m_s2,
    body_contact_n,
    ellipse_semi_minor_m,
    social_acceleration_m_s2,
)

HM = AnisotropicRepulsion()


def test_a_standing_neighbour_repels_isotropically_in_closed_form():
    """s = 0: b = |r|, so f = V0 / sigma exp(-|r| / sigma) r / |r| (in view), c times that behind."""
    for d, heading in ((0.5, 0.0), (1.3, math.pi / 3)):
        r = jnp.array([d * math.cos(heading), d * math.sin(heading)])  # p_a - p_b
        want = HM.V0 / HM.sigma * math.exp(-d / HM.sigma) * np.asarray(r) / d
        toward_b = -np.asarray(r) / d
        f_seen = anisotropic_repulsion_m_s2(r, jnp.zeros(2), jnp.asarray(toward_b), HM)
        f_behind = anisotropic_repulsion_m_s2(r, jnp.zeros(2), jnp.asarray(-toward_b), HM)
        np.testing.assert_allclose(f_seen, want, rtol=1e-5)
        np.testing.assert_allclose(f_behind, HM.c * want, rtol=1e-5)
        assert float(ellipse_semi_minor_m(r, jnp.zeros(2))) == pytest.approx(d, rel=1e-6)


def test_the_ellipse_is_b_s_foci_now_and_after_its_step():
    """With r perpendicular to s at the midpoint of the foci, b is the ellipse's semi-minor axis through
    that point: b^2 = |r - s/2|^2 + ... i.e. 2b = sqrt((2 sqrt(h^2 + (|s|/2)^2))^2 - |s|^2) = 2 h."""
    s = jnp.array([1.2, 0.0])
    for h in (0.3, 0.8, 2.0):
        r = jnp.array([0.6, h])  # above the midpoint of the foci (0, 0) and s
        assert float(ellipse_semi_minor_m(r, s)) == pytest.approx(h, rel=1e-5)


@pytest.mark.parametrize("seed", range(4))
def test_the_force_is_minus_the_gradient_of_the_potential(seed):
    rng = np.random.default_rng(seed)
    r = jnp.asarray(rng.uniform(-1.5, 1.5, 2), jnp.float32)
    s = jnp.asarray(rng.uniform(-0.8, 0.8, 2), jnp.float32)
    e_a = -r / jnp.linalg.norm(r)  # b straight ahead: weight 1
    grad = jax.grad(lambda x: anisotropic_potential_m2_s2(x, s, HM))(r)
    np.testing.assert_allclose(anisotropic_repulsion_m_s2(r, s, e_a, HM), -grad, rtol=2e-4, atol=1e-6)


def test_one_walking_at_you_repels_more_than_one_walking_away():
    """The anisotropy: b at 1.5 m ahead of a, walking toward a or away from it at 0.5 m/s (its step ends
    short of a: on the segment between the foci b = 0 and the push along it would vanish)."""
    r = jnp.array([0.0, -1.5])  # a is 1.5 m below b
    e_a = jnp.array([0.0, 1.0])  # a faces b
    toward = anisotropic_repulsion_m_s2(r, 0.5 * HM.dt_s * jnp.array([0.0, -1.0]), e_a, HM)
    away = anisotropic_repulsion_m_s2(r, 0.5 * HM.dt_s * jnp.array([0.0, 1.0]), e_a, HM)
    standing = anisotropic_repulsion_m_s2(r, jnp.zeros(2), e_a, HM)
    assert float(toward[1]) < float(standing[1]) < float(away[1]) < 0  # pushed back (-y), hardest by the oncomer
    assert abs(float(toward[0])) < 1e-7


def test_body_contact_in_closed_form_and_newton_s_third_law():
    law = BodyContact()
    r = jnp.array([0.45, 0.0])  # p_a - p_b: overlap 0.6 - 0.45 = 0.15 m with radii 0.3 each
    v_a, v_b = jnp.array([0.2, 1.0]), jnp.array([-0.1, -0.5])
    f = body_contact_n(r, v_a, v_b, jnp.array(0.6), law)
    overlap = 0.15
    normal = law.A * math.exp(overlap / law.B) + law.k1 * overlap  # along n = +x
    dvt = float((v_b - v_a) @ jnp.array([0.0, 1.0]))  # t = (-n_y, n_x) = (0, 1)
    np.testing.assert_allclose(f, [normal, law.k2 * overlap * dvt], rtol=1e-5)
    back = body_contact_n(-r, v_b, v_a, jnp.array(0.6), law)
    np.testing.assert_allclose(back, -f, rtol=1e-6)
    apart = body_contact_n(jnp.array([1.6, 0.0]), v_a, v_b, jnp.array(0.6), law)  # no contact: repulsion only
    np.testing.assert_allclose(apart, [law.A * math.exp(-1.0 / law.B), 0.0], rtol=1e-5, atol=1e-12)


def test_bodies_and_walls_obey_the_same_contact_law():
    """A wall is a body that stands: the wall force at distance d equals the body force of a standing
    neighbour whose radius closes the same overlap."""
    wall = WallParams(A=2000.0, B=0.08, r=0.3, k1=1.2e5, k2=2.4e5)
    body = BodyContact(A=2000.0, B=0.08, k1=1.2e5, k2=2.4e5)
    p, v = jnp.array([0.0, 0.2]), jnp.array([1.5, -0.4])
    f_wall = wall_force(p, v, jnp.array([[[-50.0, 0.0], [50.0, 0.0]]]), wall)
    f_body = body_contact_n(jnp.array([0.0, 0.2]), v, jnp.zeros(2), jnp.array(0.3), body)  # a neighbour at the foot point, radius 0
    np.testing.assert_allclose(f_body, f_wall, rtol=1e-5)


def test_zero_coefficients_are_exactly_off():
    r, s, e = jnp.array([0.2, 0.1]), jnp.array([0.3, 0.0]), jnp.array([1.0, 0.0])
    assert not np.asarray(anisotropic_repulsion_m_s2(r, s, e, AnisotropicRepulsion(V0=0.0))).any()
    off = body_contact_n(r, jnp.ones(2), -jnp.ones(2), jnp.array(0.6), BodyContact(A=0.0, k1=0.0, k2=0.0))
    assert not np.asarray(off).any()
    only_friction = body_contact_n(jnp.array([0.5, 0.0]), jnp.zeros(2), jnp.zeros(2), jnp.array(0.6), BodyContact(A=0.0, k1=0.0))
    assert not np.asarray(only_friction).any()  # no relative motion: nothing to rub


def test_the_crowd_sum_over_neighbours_is_the_sum_over_pairs():
    rng = np.random.default_rng(5)
    n = 6
    p = jnp.asarray(rng.uniform(-1.0, 1.0, (n, 2)), jnp.float32)
    v = jnp.asarray(rng.normal(0, 1, (n, 2)), jnp.float32)
    e = v / jnp.linalg.norm(v, axis=1, keepdims=True)
    mass, radius = jnp.asarray(rng.uniform(50, 90, n), jnp.float32), jnp.full(n, 0.3, jnp.float32)
    body = BodyContact()
    got = social_acceleration_m_s2(p, v, e, jnp.asarray(all_neighbours(n)), mass, radius, HM, body)
    want = np.zeros((n, 2))
    for a in range(n):
        for b in range(n):
            if a != b:
                r = p[a] - p[b]
                want[a] += np.asarray(anisotropic_repulsion_m_s2(r, jnp.linalg.norm(v[b]) * HM.dt_s * e[b], e[a], HM))
                want[a] += np.asarray(body_contact_n(r, v[a], v[b], radius[a] + radius[b], body)) / float(mass[a])
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)
    # an empty slot (index n) adds nothing; a list that leaves out pedestrian 5 drops exactly its share
    padded = np.concatenate([all_neighbours(n), np.full((n, 2), n)], axis=1)
    np.testing.assert_allclose(social_acceleration_m_s2(p, v, e, jnp.asarray(padded), mass, radius, HM, body), got, rtol=1e-6)
    without = np.where(all_neighbours(n) == 5, n, all_neighbours(n))
    only5 = social_acceleration_m_s2(p, v, e, jnp.asarray(np.where(all_neighbours(n) == 5, 5, n)), mass, radius, HM, body)
    np.testing.assert_allclose(social_acceleration_m_s2(p, v, e, jnp.asarray(without), mass, radius, HM, body) + only5, got,
                               rtol=1e-4, atol=1e-4)
    assert not np.asarray(social_acceleration_m_s2(p, v, e, jnp.asarray(padded), mass, radius, None, None)).any()
    # the (N, N) matrix form is the same sum, and its False entries drop exactly their pairs
    dense = ~np.eye(n, dtype=bool)
    np.testing.assert_allclose(social_acceleration_m_s2(p, v, e, jnp.asarray(dense), mass, radius, HM, body), got, rtol=1e-5, atol=1e-5)
    dense[:, 5] = False
    np.testing.assert_allclose(social_acceleration_m_s2(p, v, e, jnp.asarray(dense), mass, radius, HM, body) + only5, got,
                               rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("form", ["runs", "indices", "matrix"])
def test_a_crowd_larger_than_a_block_of_rows_gets_every_row_s_own_sum(form):
    """Past ROW_BLOCK pedestrians the rows are summed a block at a time, the last block overlapping the
    one before: every row still gets the sum over its own pairs (numpy over pairs as the oracle)."""
    from sfmnn.world.neighbours import cell_runs
    from sfmnn.world.social import ROW_BLOCK

    rng = np.random.default_rng(8)
    n = 2 * ROW_BLOCK + 88  # three blocks, the last one starting inside the second
    sites = np.stack(np.meshgrid(np.arange(40), np.arange(40)), -1).reshape(-1, 2)[rng.choice(1600, n, replace=False)]
    p = (sites * 0.75 + rng.uniform(-0.2, 0.2, (n, 2))).astype(np.float32)  # >= 0.35 m apart: no pair all but on top
    v = rng.normal(0, 1, (n, 2)).astype(np.float32)
    e = v / np.linalg.norm(v, axis=1, keepdims=True)
    mass, radius = rng.uniform(50, 90, n).astype(np.float32), rng.uniform(0.25, 0.35, n).astype(np.float32)
    near = (np.linalg.norm(p[:, None] - p[None], axis=-1) < 2.0) & ~np.eye(n, dtype=bool)
    if form == "runs":
        neighbours = cell_runs(jnp.asarray(p), 2.0, 64)[0]
    elif form == "indices":
        neighbours = jnp.asarray(np.where(near, np.arange(n)[None], n))
    else:
        neighbours = jnp.asarray(near)
    body = BodyContact()
    got = np.asarray(social_acceleration_m_s2(*(jnp.asarray(a) for a in (p, v, e)), neighbours, jnp.asarray(mass),
                                              jnp.asarray(radius), HM, body))
    a, b = np.nonzero(near)
    pair = np.array(anisotropic_repulsion_m_s2(jnp.asarray(p[a] - p[b]), jnp.asarray(np.linalg.norm(v[b], axis=1, keepdims=True)
                                                 * HM.dt_s * e[b]), jnp.asarray(e[a]), HM))
    pair += np.asarray(body_contact_n(jnp.asarray(p[a] - p[b]), jnp.asarray(v[a]), jnp.asarray(v[b]),
                                      jnp.asarray(radius[a] + radius[b]), body)) / mass[a, None]
    want = np.zeros((n, 2))
    np.add.at(want, a, pair)
    assert np.abs(want).max() > 1.0 and (np.abs(want).sum(1) > 0).sum() > n // 2  # most are pushed, some hard
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-3)  # float32 sums of overlapping bodies' 1e2 m/s^2


def test_the_gradient_through_blocks_of_rows_is_the_gradient_over_all_rows(monkeypatch):
    """The social branch is fitted through these sums (sfmnn.learn.train_social): past ROW_BLOCK
    pedestrians, the gradient in the law's numbers and in the positions is the one over all rows at once."""
    import jax

    from sfmnn.world import social
    from sfmnn.world.neighbours import cell_runs

    rng = np.random.default_rng(9)
    n = social.ROW_BLOCK + 77
    sites = np.stack(np.meshgrid(np.arange(30), np.arange(30)), -1).reshape(-1, 2)[rng.choice(900, n, replace=False)]
    p = jnp.asarray(sites * 0.75 + rng.uniform(-0.2, 0.2, (n, 2)), jnp.float32)
    v = jnp.asarray(rng.normal(0, 1, (n, 2)), jnp.float32)
    e = v / jnp.linalg.norm(v, axis=1, keepdims=True)
    runs = cell_runs(p, 2.0, 64)[0]

    def loss(V0, p):
        law = HM.terms()._replace(V0=V0)
        return jnp.sum(social.social_acceleration_m_s2(p, v, e, runs, None, None, law, None) ** 2)

    blocked = jax.grad(loss, argnums=(0, 1))(jnp.float32(2.1), p)
    monkeypatch.setattr(social, "ROW_BLOCK", 10 * n)
    whole = jax.grad(loss, argnums=(0, 1))(jnp.float32(2.1), p)
    assert float(jnp.abs(whole[1]).max()) > 1.0
    np.testing.assert_allclose(blocked[0], whole[0], rtol=1e-5)
    scale = float(jnp.abs(whole[1]).max())  # float32 sums of second derivatives that nearly cancel
    np.testing.assert_allclose(blocked[1], whole[1], rtol=1e-4, atol=2e-3 * scale)


# Mutation testing (docs/reliability.md section 6) found these cases pinned by no test above.

def test_a_law_s_bounds_are_checked_and_its_edges_allowed():
    for bad in ({"V0": -0.1}, {"sigma": 0.0}, {"dt_s": -0.1}, {"phi_deg": -1.0}, {"phi_deg": 180.5}, {"c": -0.1}, {"c": 1.1}):
        with pytest.raises(ValueError, match="anisotropic repulsion needs V0 >= 0, sigma > 0"):
            AnisotropicRepulsion(**bad)
    AnisotropicRepulsion(V0=0.0, dt_s=0.0, phi_deg=0.0, c=0.0)
    AnisotropicRepulsion(phi_deg=180.0, c=1.0)
    for bad in ({"A": -1.0}, {"B": 0.0}, {"k1": -1.0}, {"k2": -1.0}):
        with pytest.raises(ValueError, match="body contact needs A, k1, k2 >= 0 and B > 0"):
            BodyContact(**bad)
    BodyContact(A=0.0, k1=0.0, k2=0.0)
    terms = AnisotropicRepulsion(V0=1.5, sigma=0.4, dt_s=0.7, phi_deg=60.0, c=0.25).terms()
    assert terms == (1.5, 0.4, 0.7, pytest.approx(0.5, abs=1e-12), 0.25)  # cos 60 deg = 0.5


def test_the_direction_of_motion_is_the_unit_velocity_or_zero_when_standing():
    from sfmnn.world.social import motion_direction

    ex, ey = motion_direction(jnp.array([3.0, 0.0, 0.0, 2e-6, 5e-7]), jnp.array([-4.0, 0.0, 2.0, 0.0, 0.0]))
    np.testing.assert_allclose(ex, [0.6, 0.0, 0.0, 1.0, 0.0], rtol=1e-6)
    np.testing.assert_allclose(ey, [-0.8, 0.0, 1.0, 0.0, 0.0], rtol=1e-6)


def test_the_field_of_view_s_edge_and_a_walker_too_slow_to_face_anywhere():
    """phi = 0: only a neighbour straight ahead is seen (the edge is in view); phi = 180: even one straight
    behind; a direction shorter than sqrt(0.5) is a standing walker's (sees all round)."""
    d = 0.8
    full = HM.V0 / HM.sigma * math.exp(-d / HM.sigma)  # standing neighbour: closed form above
    r = jnp.array([-d, 0.0])  # b straight ahead of a facing +x
    narrow, wide = AnisotropicRepulsion(phi_deg=0.0, c=0.5), AnisotropicRepulsion(phi_deg=180.0, c=0.5)
    np.testing.assert_allclose(anisotropic_repulsion_m_s2(r, jnp.zeros(2), jnp.array([1.0, 0.0]), narrow), [-full, 0.0], rtol=1e-5)
    np.testing.assert_allclose(anisotropic_repulsion_m_s2(-r, jnp.zeros(2), jnp.array([1.0, 0.0]), wide), [full, 0.0], rtol=1e-5)
    np.testing.assert_allclose(anisotropic_repulsion_m_s2(-r, jnp.zeros(2), jnp.array([0.7, 0.0]), HM), [full, 0.0], rtol=1e-5)
    np.testing.assert_allclose(anisotropic_repulsion_m_s2(-r, jnp.zeros(2), jnp.array([0.71, 0.0]), HM), [HM.c * full, 0.0],
                               rtol=1e-5)


def test_the_ellipse_is_kept_open_on_the_segment_between_its_foci():
    from sfmnn.world.social import B_MIN

    s = jnp.array([1.0, 0.0])
    for x in (0.0, 0.3, 0.5, 1.0):  # on the segment from b now to b after its step: the ellipse is flat there
        assert float(ellipse_semi_minor_m(jnp.array([x, 0.0]), s)) == pytest.approx(B_MIN, rel=1e-3)
    f = anisotropic_repulsion_m_s2(jnp.array([0.3, 0.0]), s, jnp.array([0.0, 1.0]), HM)
    assert np.all(np.isfinite(np.asarray(f)))  # on the segment the two unit vectors cancel: no push along it
    np.testing.assert_allclose(f, [0.0, 0.0], atol=1e-6)


def test_the_contact_friction_matrix_is_k2_overlap_t_t_over_the_mass():
    """Two bodies touching along the diagonal: t t^T = [[1, -1], [-1, 1]] / 2, so (kxx, kxy, kyy) =
    k2 g (1, -1, 1) / (2 m); the friction is -K v_a; the acceleration is the one without the matrix."""
    law = BodyContact()
    d = 0.5
    p = jnp.array([[0.0, 0.0], [d / math.sqrt(2), d / math.sqrt(2)]])
    v = jnp.array([[0.4, -0.3], [0.0, 0.0]])
    e, mass, radius = jnp.zeros((2, 2)), jnp.array([70.0, 50.0]), jnp.array([0.3, 0.32])
    others = jnp.asarray(all_neighbours(2))
    acc, (kxx, kxy, kyy) = social_acceleration_m_s2(p, v, e, others, mass, radius, None, law, with_friction=True)
    g = 0.62 - d
    np.testing.assert_allclose(kxx, law.k2 * g / (2 * np.array([70.0, 50.0])), rtol=1e-5)
    np.testing.assert_allclose(kyy, kxx, rtol=1e-6)
    np.testing.assert_allclose(kxy, -kxx, rtol=1e-6)
    np.testing.assert_allclose(acc, social_acceleration_m_s2(p, v, e, others, mass, radius, None, law), rtol=1e-6)
    still = social_acceleration_m_s2(p, jnp.zeros((2, 2)), e, others, mass, radius, None, law)
    k0 = np.array([[kxx[0], kxy[0]], [kxy[0], kyy[0]]])
    np.testing.assert_allclose(acc[0] - still[0], -k0 @ np.asarray(v[0]), rtol=1e-4)  # walker 0 slides, 1 stands
    # without body contact there is no friction: its matrix is zeros, the acceleration the repulsion's
    acc, k = social_acceleration_m_s2(p, v, e, others, mass, radius, HM, None, with_friction=True)
    assert len(k) == 3 and not any(np.asarray(c).any() for c in k) and np.asarray(acc).any()
    np.testing.assert_allclose(acc, social_acceleration_m_s2(p, v, e, others, mass, radius, HM, None), rtol=1e-6)


def test_a_periodic_corridor_pairs_each_two_through_their_nearest_image():
    """x = 0.1 and 9.8 in a 10 m corridor are 0.3 m apart across the seam, as x = 0.1 and -0.2 are."""
    from sfmnn.world.neighbours import cell_runs

    v = jnp.array([[1.0, 0.2], [-0.5, 0.1]])
    e = v / jnp.linalg.norm(v, axis=1, keepdims=True)
    mass, radius = jnp.array([70.0, 60.0]), jnp.array([0.3, 0.25])
    others = jnp.asarray(all_neighbours(2))
    across = social_acceleration_m_s2(jnp.array([[0.1, 1.0], [9.8, 1.2]]), v, e, others, mass, radius, HM, BodyContact(),
                                      period_x_m=10.0)
    beside = social_acceleration_m_s2(jnp.array([[0.1, 1.0], [-0.2, 1.2]]), v, e, others, mass, radius, HM, BodyContact())
    assert float(jnp.abs(beside).max()) > 10.0  # they overlap: pushed hard
    np.testing.assert_allclose(across, beside, rtol=1e-4)
    runs = cell_runs(jnp.array([[0.1, 1.0], [9.8, 1.2]]), 2.0, 4)[0]
    with pytest.raises(ValueError, match="cell runs do not reach across a period"):
        social_acceleration_m_s2(jnp.array([[0.1, 1.0], [9.8, 1.2]]), v, e, runs, mass, radius, HM, None, period_x_m=10.0)


def test_a_switched_off_law_adds_nothing_and_everyone_s_list_is_everyone_else():
    assert all_neighbours(3).tolist() == [[1, 2], [0, 2], [0, 1]] and all_neighbours(3).dtype == np.int32
    assert all_neighbours(1).shape == (1, 0) and all_neighbours(0).shape == (0, 0)
    rng = np.random.default_rng(3)
    p, v = jnp.asarray(rng.uniform(0, 1.2, (4, 2)), jnp.float32), jnp.asarray(rng.normal(0, 1, (4, 2)), jnp.float32)
    e = v / jnp.linalg.norm(v, axis=1, keepdims=True)
    mass, radius = jnp.full(4, 70.0), jnp.full(4, 0.3)
    others = jnp.asarray(all_neighbours(4))
    both = social_acceleration_m_s2(p, v, e, others, mass, radius, HM, BodyContact())
    body = social_acceleration_m_s2(p, v, e, others, mass, radius, AnisotropicRepulsion(V0=0.0), BodyContact())
    repulsion = social_acceleration_m_s2(p, v, e, others, mass, radius, HM.terms(), None)
    np.testing.assert_allclose(body + repulsion, both, rtol=1e-4, atol=1e-4)
    assert np.asarray(body).any() and np.asarray(repulsion).any()
    # the learned form (RepulsionTerms) is the dataclass law's own numbers
    np.testing.assert_allclose(repulsion, social_acceleration_m_s2(p, v, e, others, mass, radius, HM, None), rtol=1e-6)
