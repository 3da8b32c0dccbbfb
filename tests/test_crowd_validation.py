"""The crowd simulator against measured crowds (issue 30, sfmnn.experiments.crowd_validation): body
contact stable in dense counterflow (the implicit friction step), the fundamental diagram in a
periodic corridor against Weidmann (1993), measured with PedPy."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from budget import PROFILE

from sfmnn.world.physics import WallParams, friction_step, semi_implicit_step, wall_force
from sfmnn.world.social import BodyContact, social_components

pedpy = pytest.importorskip("pedpy")
deep = pytest.mark.skipif(PROFILE != "deep", reason="extended validation: HYPOTHESIS_PROFILE=deep (tests/budget.py)")


def test_the_friction_matrix_is_minus_the_friction_s_derivative_in_the_walker_s_own_velocity():
    """K of body contact and walls is -d a / d v_a: what friction_step takes implicitly is exactly the
    friction of the law (one formula: the law's own derivative, by jax)."""
    p = jnp.array([[0.0, 0.0], [0.45, 0.2], [-0.3, 0.35], [3.0, 3.0]])
    v = jnp.array([[1.0, 0.2], [-0.7, 0.4], [0.3, -1.1], [0.5, 0.5]])
    mass, radius = jnp.array([70.0, 60.0, 90.0, 80.0]), jnp.array([0.3, 0.28, 0.33, 0.3])
    others = ~jnp.eye(4, dtype=bool)
    body = BodyContact()

    def accel(u):
        return jnp.stack(social_components(p[:, 0], p[:, 1], u[:, 0], u[:, 1], jnp.zeros(4), jnp.zeros(4), others, mass, radius, None,
                                           body), -1)

    _, _, kxx, kxy, kyy = social_components(p[:, 0], p[:, 1], v[:, 0], v[:, 1], jnp.zeros(4), jnp.zeros(4), others, mass, radius,
                                            None, body, with_friction=True)
    assert float(kxx[0]) > 100  # walker 0 touches two others: friction of order k2 overlap / m
    jacobian = np.asarray(jax.jit(jax.jacfwd(accel))(v))  # (4, 2, 4, 2): d a_i / d v_j
    for i in range(4):
        np.testing.assert_allclose(-jacobian[i, :, i, :], [[kxx[i], kxy[i]], [kxy[i], kyy[i]]], rtol=1e-4, atol=1e-3)
    walls = jnp.array([[[-1.0, -0.2], [1.0, -0.2]], [[0.2, -1.0], [0.2, 1.0]]])
    law = WallParams(A=2000.0, B=0.08, k1=1.2e5, k2=2.4e5)
    _, (wxx, wxy, wyy) = wall_force(p[:1], v[:1], walls, law, radius[:1], with_friction=True)
    own = jax.jit(jax.jacfwd(lambda u: wall_force(p[:1], u[None], walls, law, radius[:1])[0]))(v[0])
    np.testing.assert_allclose(-np.asarray(own), [[wxx[0], wxy[0]], [wxy[0], wyy[0]]], rtol=1e-4, atol=1e-2)


def test_the_friction_step_is_the_semi_implicit_step_without_friction_and_damps_a_sliding_pair_at_any_step():
    p, v, a = jnp.array([[0.0, 0.0], [1.0, 2.0]]), jnp.array([[1.0, -1.0], [0.5, 0.0]]), jnp.array([[3.0, 4.0], [-1.0, 0.5]])
    zero = (jnp.zeros(2),) * 3
    for got, want in zip(friction_step(p, v, a, zero, 0.01), semi_implicit_step(p, v, a, 0.01)):
        assert np.array_equal(np.asarray(got), np.asarray(want))  # bit for bit
    # two equal bodies sliding past each other (relative tangential speed w, friction rate g each): the
    # implicit step gives w' = w (1 - g h) / (1 + g h), never growing; explicit Euler gives w (1 - 2 g h)
    g, h = 400.0, 0.01  # 1/s: k2 x 10 cm / 60 kg; explicit: |1 - 2 g h| = 7, it explodes
    u = jnp.array([[0.0, 1.0], [0.0, -1.0]])  # contact normal along x: t = y
    k = (jnp.zeros(2), jnp.zeros(2), jnp.full(2, g))
    friction = jnp.stack([jnp.zeros(2), -g * (u[:, 1] - u[::-1, 1])], -1)  # a = k2 g ((v_b - v_a) . t) t / m
    _, u1 = friction_step(jnp.zeros((2, 2)), u, friction, k, h)
    np.testing.assert_allclose(np.asarray(u1[:, 1]), np.asarray(u[:, 1]) * (1 - g * h) / (1 + g * h), rtol=1e-6)


def test_dense_counterflow_with_body_contact_is_stable_at_0_01_s():
    """4 walkers/m^2, half each way, body contact with Helbing, Farkas and Vicsek's friction, 0.01 s
    steps: before the implicit friction walkers reached 62,000 m/s and left the corridor (10 m x 4 m,
    seed 0, 10 s); now nobody is faster than 3 m/s (bodies parting at the packed start included),
    nothing is NaN, nobody crosses a wall."""
    from sfmnn.experiments.crowd_validation import fundamental_corridor

    cfg, ps, _ = fundamental_corridor(4.0, True, length=10.0, width=4.0, seconds=10.0)
    assert cfg.peds == 160 and cfg.inner_steps == 10 and cfg.body is not None
    assert np.isfinite(ps).all()
    step = np.diff(ps, axis=0)
    step[..., 0] -= cfg.length * np.round(step[..., 0] / cfg.length)  # across the periodic ends
    assert np.hypot(step[..., 0], step[..., 1]).max() / cfg.dt < 3.0
    assert (ps[..., 1] > 0).all() and (ps[..., 1] < cfg.width).all()


# The fundamental diagram (Weidmann 1993) in a periodic corridor 10 m x 4 m, measured with PedPy in
# its middle 4 m. Band: +-0.25 m/s around Weidmann's curve (our choice: about the spread of the
# measurements his fit summarises). The full sweep (0.5-4 /m^2, uni- and bidirectional, 20 m x 4 m):
# bench/validation.py, docs/simulator.md.
BAND = 0.25  # m/s


def test_weidmann_s_curve():
    from sfmnn.experiments.crowd_validation import weidmann_speed

    np.testing.assert_allclose(weidmann_speed([0.5, 1.0, 2.0, 4.0]), [1.2984, 1.0581, 0.6062, 0.1563], atol=1e-4)
    assert weidmann_speed(5.4) == 0.0 and weidmann_speed(6.0) == 0.0


def test_free_flow_in_the_periodic_corridor_walks_at_weidmann_s_speed():
    """0.5 walkers/m^2, all bound east: the measured density is the one set, the speed Weidmann's."""
    from sfmnn.experiments.crowd_validation import fundamental_point

    point = fundamental_point(0.5, False, length=10.0, width=4.0, seconds=20.0, settle=10.0)
    assert point["finite"] and point["inside"]
    assert abs(point["density"] - 0.5) < 0.1  # the measurement area sees the corridor's density
    assert abs(point["speed"] - point["weidmann"]) < BAND


@deep
@pytest.mark.xfail(strict=True, reason="at 2 /m^2 unidirectional the anisotropic repulsion of walkers behind (weight c = 0.5 "
                   "outside the field of view) pushes the ones ahead above their desired speed: 1.9 m/s measured, Weidmann 0.6 "
                   "(docs/simulator.md, validation)")
def test_the_speed_at_2_per_m2_is_weidmann_s():
    from sfmnn.experiments.crowd_validation import fundamental_point

    point = fundamental_point(2.0, False, length=10.0, width=4.0, seconds=20.0, settle=10.0)
    assert abs(point["speed"] - point["weidmann"]) < BAND


# Bottleneck flow: about 1.9 walkers/(m s) for doors 0.8-2.5 m wide (Seyfried et al. 2009; Kretz et
# al. 2006). Band 1.4-2.4 /(m s) (our choice, about the spread between the experiments).


def test_bodies_sized_for_weidmann_s_jam_density_pass_a_bottleneck_at_the_measured_specific_flow():
    """Body radii 0.20-0.25 m (disks packed at Weidmann's jam density of 5.4 /m^2 have r = 0.23 m):
    a 1.2 m door lets 1.4-2.4 walkers/(m s) through (1.78 measured, seed 0)."""
    from sfmnn.experiments.crowd_validation import bottleneck_flow

    result = bottleneck_flow(1.2, radius=(0.2, 0.25))
    assert 1.4 <= result["specific_flow"] <= 2.4


@deep
@pytest.mark.xfail(strict=True, reason="the default bodies (radii 0.25-0.35 m, Helbing, Farkas and Vicsek 2000) clog a 0.8 m "
                   "door: 19 of 80 through in 25 s (docs/simulator.md, validation)")
def test_the_default_bodies_pass_a_0_8_m_door_at_the_measured_specific_flow():
    from sfmnn.experiments.crowd_validation import bottleneck_flow

    result = bottleneck_flow(0.8)
    assert 1.4 <= result["specific_flow"] <= 2.4


# RiMEA's verification tests (RiMEA e.V., Richtlinie für Mikroskopische Entfluchtungsanalysen, the
# guideline's test cases; test 1: one walker at 1.33 m/s covers 40 m of a 2 m wide corridor in 26-34 s;
# test 6: 20 walkers turn a corner without passing through walls).


def test_rimea_1_straight_corridor():
    from sfmnn.experiments.crowd_validation import rimea_1

    assert 26.0 <= rimea_1()["time"] <= 34.0


@pytest.mark.parametrize("turn", ["left", pytest.param("right", marks=deep)])
def test_rimea_6_around_a_corner(turn):
    from sfmnn.experiments.crowd_validation import rimea_6

    result = rimea_6(turn)
    assert result["arrived"] == 20 and result["inside"]


# The crossing (issue 30): two orthogonal flows at about 0.8 walkers/m^2 keep moving in the Juelich
# crossing experiments (BaSiGo; Cao et al. 2017, fundamental diagrams of 90-degree crossing flows:
# crossing streams move at these densities). Measure: the fraction arrived by 20 s (a walk is 12-24 m;
# one flow alone: 78% of 45 walkers by 20 s, seed 1) and the fraction of those left below 0.1 m/s.
# Bands ours: at least half arrived, at most a fifth standing.


def test_two_orthogonal_flows_keep_moving_without_body_exclusion():
    """The anisotropic repulsion alone (body contact off): the crossing flows (82% arrived by 20 s,
    nobody standing, seed 0); the gridlock below needs bodies that exclude each other."""
    from sfmnn.experiments.crowd_validation import crossing_flow

    result = crossing_flow(60, body=None)
    assert abs(result["density"] - 60 / 72) < 1e-9
    assert result["arrived"][20.0] >= 0.5 and result["stalled"][20.0] <= 0.2


@deep
@pytest.mark.xfail(strict=True, reason="with body contact on (any of its strengths, friction or not) the junction locks: 10% "
                   "arrived by 20 s, seed 0 (docs/simulator.md, the crossing)")
def test_two_orthogonal_flows_at_0_8_per_m2_keep_moving():
    from sfmnn.experiments.crowd_validation import crossing_flow

    result = crossing_flow(60)
    assert result["arrived"][20.0] >= 0.5 and result["stalled"][20.0] <= 0.2


# RiMEA test 9 (a large room emptying through four 1 m exits, then through two: the evacuation time
# about doubles), at a third of the room's sides (10 m x 6.7 m, 111 walkers; the full size is a
# bench/validation.py row). Band ours: a ratio of 1.6-2.4.


@deep
@pytest.mark.xfail(strict=True, reason="walkers pressed within the navigator's 0.5 m clearance against the wall beside an exit see "
                   "no waypoint and aim straight at their goal, through the wall: 6 of 111 never leave (docs/simulator.md, RiMEA)")
def test_rimea_9_with_two_exits_closed_the_room_takes_about_twice_as_long_to_empty():
    from sfmnn.experiments.crowd_validation import rimea_9

    four, two = (rimea_9(exits, scale=1 / 3, seconds=80.0) for exits in (4, 2))
    assert four["left_inside"] == 0 and two["left_inside"] == 0
    assert 1.6 <= two["time"] / four["time"] <= 2.4
