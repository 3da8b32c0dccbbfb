"""The invariances a physicist checks, as property tests through the public Predictor API (issue 29):
permuting the pedestrians permutes the answers (alone, joint, robot-aware, goals, modes, site); shifting
every stamp by a constant changes nothing but t0; the time reversal of a straight walk is predicted as the
straight walk the other way. (A rotated or shifted scene: tests/test_heading.py.)

Scenes: N walkers, T samples at 0.1 s, one walker with a hole in its history and one seen for its last
samples only (the rules that answer them must follow them through the permutation). Shapes are fixed,
so each model compiles once per variant.
"""

import math

import numpy as np
import pytest
from budget import examples
from hypothesis import given, settings
from hypothesis import strategies as st

import sfmnn
from sfmnn.predict.site import Site

N, T, DT = 4, 20, 0.1
# float32 rollouts: the same walker in another row of the batch is the same arithmetic; the joint and
# robot-aware sums over neighbours may be added in another order
TOL = 1e-5
WALLS = np.array([[[-20.0, -10.0], [20.0, -10.0]], [[-20.0, 10.0], [20.0, 10.0]]])
GOALS = np.array([[16.0, 0.0], [-16.0, 4.0], [0.0, 9.0]])


@pytest.fixture(scope="module")
def shipped():
    return {name: sfmnn.Predictor.from_pretrained(name) for name in ("net1", "net2", "modes-3")}


def scene(seed: int, speed: float) -> np.ndarray:
    """Histories (N, T, 2) m: turning walkers near the origin; walker 1 misses samples 5-9, walker 2 is
    seen for its last 6 samples only."""
    rng = np.random.default_rng(seed)
    heading = rng.uniform(-np.pi, np.pi, (N, 1)) + 0.3 * rng.uniform(-1, 1, (N, 1)) * np.arange(T) * DT
    steps = speed * rng.uniform(0.8, 1.2, (N, 1, 1)) * DT * np.stack([np.cos(heading), np.sin(heading)], -1)
    hist = rng.uniform(-3.0, 3.0, (N, 1, 2)) + np.cumsum(steps, axis=1) + rng.normal(0, 0.02, (N, T, 2))
    hist[1, 5:10] = np.nan
    hist[2, : T - 6] = np.nan
    return hist


def two_door_site() -> Site:
    """Destinations at (10, 0) and (0, 10), learned from five walkers each."""
    site = Site(min_count=1)
    t = np.arange(51) * DT
    for i in range(5):
        site.add_track(t, np.array([4.0, 0.1 * i]) + t[:, None] * [1.2, 0.0])
        site.add_track(t, np.array([0.1 * i, 4.0]) + t[:, None] * [0.0, 1.2])
    return site


# name: (model, keyword arguments built from the permutation p, fields compared)
VARIANTS = {
    "alone": ("net1", lambda p: {}, ("positions", "covariance")),
    "joint": ("net1", lambda p: {"joint": True}, ("positions",)),
    "robot": ("net1", lambda p: {"robot": np.outer(np.arange(1, 49) * DT, [0.8, 0.3]) - [2.0, 1.0]}, ("positions",)),
    "goals": ("net2", lambda p: {"goals": GOALS, "walls": WALLS}, ("positions", "goal_paths", "goal_probs")),
    "goals per walker": ("net2", lambda p: {"goals": np.stack([GOALS + k for k in range(N)])[p], "walls": WALLS},
                         ("positions", "goal_paths", "goal_probs")),
    "modes": ("modes-3", lambda p: {}, ("positions", "mode_paths", "mode_probs", "covariance")),
    "modes robot": ("modes-3", lambda p: {"robot": np.outer(np.arange(1, 49) * DT, [0.0, 0.9]) - [0.0, 2.0]},
                    ("positions", "mode_paths")),
    "site": ("net1", lambda p: {"site": two_door_site()}, ("positions", "goal_paths", "goal_probs")),
}


@pytest.mark.parametrize("variant", sorted(VARIANTS))
@settings(max_examples=examples(2))
@given(seed=st.integers(0, 2**32 - 1), speed=st.floats(0.4, 1.8), perm=st.permutations(range(N)))
def test_permuting_the_pedestrians_permutes_the_answers(shipped, variant, seed, speed, perm):
    model, kwargs, fields = VARIANTS[variant]
    p = np.array(perm)
    hist = scene(seed, speed)
    want = shipped[model].predict(hist, dt=DT, **kwargs(np.arange(N)))
    got = shipped[model].predict(hist[p], dt=DT, **kwargs(p))
    np.testing.assert_array_equal(got.status, want.status[p])
    for name in fields:
        np.testing.assert_allclose(getattr(got, name), getattr(want, name)[p], rtol=0, atol=TOL, err_msg=f"{variant}: {name}")


@settings(max_examples=examples(6))
@given(model=st.sampled_from(["net1", "modes-3"]), seed=st.integers(0, 2**32 - 1),
       offset=st.sampled_from([-1000.0, 0.35, 86400.0, 1.734790000123e9]))
def test_shifting_every_stamp_changes_nothing_but_t0(shipped, model, seed, offset):
    """Absolute stamps (a ROS clock at 1.7e9 s keeps about 2e-7 s in float64): the same answer, t0 moved."""
    hist = scene(seed, 1.2)
    times = np.arange(T) * DT + 3.0
    want = shipped[model].predict(hist, times=times)
    got = shipped[model].predict(hist, times=times + offset)
    assert got.t0 == pytest.approx(want.t0 + offset, abs=1e-6)
    np.testing.assert_array_equal(got.times, want.times)
    np.testing.assert_array_equal(got.status, want.status)
    np.testing.assert_allclose(got.positions, want.positions, rtol=0, atol=1e-4)
    np.testing.assert_allclose(got.covariance, want.covariance, rtol=0, atol=1e-6)


@settings(max_examples=examples(6))
@given(model=st.sampled_from(["net1", "modes-3"]), speed=st.floats(0.4, 1.8), angle=st.floats(0.0, 2 * math.pi),
       start=st.tuples(st.floats(-20.0, 20.0), st.floats(-20.0, 20.0)))
def test_a_straight_walk_reversed_in_time_is_predicted_as_the_straight_walk_back(shipped, model, speed, angle, start):
    """A walk from A to B at constant speed, and the same samples in reverse order (from B to A): the
    two predictions are mirror images, reversed - A = -(forward - B) (the mode weights equal too), each
    ahead along its own heading; net1's a straight line (modes-3's most probable mode drifts 5 cm to the
    right over 4.8 s, in both directions alike)."""
    d = np.array([math.cos(angle), math.sin(angle)])
    walk = np.asarray(start) + np.outer(np.arange(T) * DT * speed, d)
    forward = shipped[model].predict(walk[None], dt=DT)
    back = shipped[model].predict(walk[::-1][None].copy(), dt=DT)
    ahead = (forward.positions[0] - walk[-1]) @ d  # along the walk, m
    across = (forward.positions[0] - walk[-1]) @ [-d[1], d[0]]
    assert np.all(np.diff(ahead) > 0) and np.abs(across).max() < (1e-3 if model == "net1" else 0.1)
    np.testing.assert_allclose(back.positions[0] - walk[0], -(forward.positions[0] - walk[-1]), rtol=0, atol=1e-4)
    if forward.mode_probs is not None:
        np.testing.assert_allclose(back.mode_probs, forward.mode_probs, rtol=0, atol=1e-5)
