"""Property tests (issue 7, item 1): the numerical core and the prediction API on random and hostile input.

Every case either returns finite results (or NaN exactly where a docstring says so) or raises the
library's own error (sfmnn.errors.SfmnnError, a one-line message); any other exception fails the test.
Inputs: random sizes (N pedestrians, T samples, W walls, including 0 and 1), NaN/inf patterns,
unsorted and duplicated time stamps, coordinates around 1e6 m, pedestrians inside, exactly on and at the
end of walls, zero-length wall segments, goals at the pedestrian's position, standing pedestrians.

Shapes are drawn from small sets (JAX compiles once per shape; the goal filter of a Net2 Predictor costs
3-30 s to compile per history length beyond 1 s, so those tests keep that length fixed) and values freely.
Counts per test: `examples(n)` (tests/budget.py; HYPOTHESIS_PROFILE=deep runs 20 x n).
Extends tests/test_features.py (translation invariance) and tests/test_predictor.py (Net1 on random
histories: random lags and per-pedestrian times), which are not repeated here.
"""

import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from budget import examples
from common import finite
from hypothesis import event, given, settings
from hypothesis import strategies as st

from sfmnn.errors import InputError, SfmnnError
from sfmnn.learn.features import STILL, WINDOW, Features, array_samples, window_features
from sfmnn.learn.nets import NetSpec, apply, init
from sfmnn.predict.dynamics import rollout
from sfmnn.predict.goals import GoalConfig, make_estimator, net2_mode, sfm_mode
from sfmnn.predict.predictor import STATUSES, Predictor
from sfmnn.predict.state_estimate import TrackingNoise, kalman_weights
from sfmnn.world.geometry import closest_points, distances_normals
from sfmnn.world.navigation import build_navigator
from sfmnn.world.physics import MAX_EXPONENT, WallParams, wall_force
from sfmnn.world.scenes import make_scene

N_SIZES = [0, 1, 3, 8]  # Predictor pads N to 8 (one compiled size); the compiled kernels get 0, 1, 3
SMALL_N = [0, 1, 3]
T_SIZES = [0, 1, 2, 5, 10, 15, 32]
W_SIZES = [0, 1, 3]
FAR = 1e6  # m
EPS32 = float(np.finfo(np.float32).eps)
# A corner (two walls meeting at (1, -1)), a free-standing wall and a zero-length segment (a post).
WALLS = np.array([[[-1.0, -1.0], [1.0, -1.0]], [[1.0, -1.0], [1.0, 1.0]], [[-3.0, 2.0], [-1.0, 2.0]],
                  [[0.5, 0.5], [0.5, 0.5]]])
ON_WALLS = np.array([[0.0, -1.0], [1.0, -1.0], [1.0, 0.0], [-3.0, 2.0], [0.5, 0.5], [0.9, -0.9]])  # on, ends, inside


# JAX compiles eager calls op by op for every new shape (about 1 s); one compiled call per shape is ~0.3 s
_window_features = jax.jit(window_features)
_apply = jax.jit(apply, static_argnums=0)
_distances_normals = jax.jit(distances_normals)
_closest_points = jax.jit(closest_points)


def outcome(call):
    """(result, None) or (None, the library's error); any other exception propagates (fails the test)."""
    try:
        return call(), None
    except SfmnnError as error:
        message = str(error)
        assert message and "\n" not in message, f"not a one-line message: {message!r}"
        return None, error


def note_outcome(pred, error) -> None:
    """Hypothesis events (pytest --hypothesis-show-statistics): raised or returned, and the statuses seen."""
    event("raised" if error is not None else "returned")
    for status in [] if pred is None else sorted(set(pred.status)):
        event(f"status {status}")


def walks(rng, n, t, dt=0.1, speed=1.3, start_scale=3.0):
    """Random walks (n, t, 2) m: a start, a heading that wanders, speed about `speed` m/s."""
    heading = rng.uniform(0, 2 * np.pi, (n, 1)) + np.cumsum(rng.normal(0, 0.15, (n, t)), axis=1)
    step = speed * dt * rng.uniform(0.5, 1.5, (n, 1, 1)) * np.stack([np.cos(heading), np.sin(heading)], -1)
    return rng.uniform(-start_scale, start_scale, (n, 1, 2)) + np.cumsum(step, axis=1) - step[:, :1]


def random_walls(rng, w, scale=3.0):
    """w wall segments (w, 2, 2) m of length 0..4 m; about one in four has zero length."""
    a = rng.uniform(-scale, scale, (w, 2))
    b = a + rng.uniform(-4, 4, (w, 2)) * (rng.random((w, 1)) > 0.25)
    return np.stack([a, b], axis=1)


@pytest.fixture(scope="module")
def small_nav():
    return build_navigator(WALLS)


@pytest.fixture(scope="module")
def cross():
    scene = make_scene("cross")
    return scene, scene.navigator()


# ---------------------------------------------------------------------------------------------
# features


ROW_KINDS = ["walk", "standing", "tiny", "jumpy", "far", "on_wall", "nan", "inf"]


@settings(max_examples=examples(400))
@given(n=st.sampled_from(SMALL_N), w=st.sampled_from(W_SIZES), seed=st.integers(0, 2**32 - 1),
       kinds=st.lists(st.sampled_from(ROW_KINDS), min_size=3, max_size=3), given_e_d=st.booleans(),
       bad_shape=st.sampled_from([None, None, None, None, "windows", "e_d", "walls"]))
def test_window_features_are_finite_row_by_row(n, w, seed, kinds, given_e_d, bad_shape):
    rng = np.random.default_rng(seed)
    windows = walks(rng, n, WINDOW)
    walls = random_walls(rng, w)
    for i, kind in enumerate(kinds[:n]):
        if kind == "standing":
            windows[i] = windows[i, -1]
        elif kind == "tiny":  # steps shorter than STILL: no direction
            windows[i] = windows[i, :1] + np.arange(WINDOW)[:, None] * STILL / 4
        elif kind == "jumpy":
            windows[i] = rng.uniform(-1e3, 1e3, (WINDOW, 2))
        elif kind == "far":
            windows[i] += rng.choice([-FAR, FAR], 2)
        elif kind == "on_wall" and w:  # the last sample at a wall's end, middle (float32-rounded) or post
            a, b = walls[rng.integers(w)]
            windows[i, -1] = a + rng.choice([0.0, 0.5, 1.0]) * (b - a)
        elif kind in ("nan", "inf"):
            bad = np.nan if kind == "nan" else rng.choice([-1, 1]) * np.inf
            windows[i, rng.integers(WINDOW), rng.integers(2)] = bad
    windows = windows.astype(np.float32)
    e_d = None
    if given_e_d:
        e_d = rng.normal(size=(n, 2))
        e_d = (e_d / np.linalg.norm(e_d, axis=-1, keepdims=True) * (rng.random((n, 1)) > 0.3)).astype(np.float32)
    if bad_shape == "windows":
        windows = windows[:, 1:]
    elif bad_shape == "e_d":
        e_d = np.zeros((n + 1, 2), np.float32)
    elif bad_shape == "walls":
        walls = walls.reshape(-1, 4)
    x, error = outcome(lambda: _window_features(windows, e_d, walls))
    assert (error is None) == (bad_shape is None)
    if error is not None:
        return
    want = {"dP": (n, WINDOW, 2), "D": (n, WINDOW - 1), "dp1": (n, 2), "e_d": (n, 2), "d_w": (n, w), "n_w": (n, w, 2)}
    assert {k: getattr(x, k).shape for k in want} == want
    bad = ~np.isfinite(windows).all(axis=(1, 2))
    rows = np.stack([np.isfinite(a).all(axis=tuple(range(1, a.ndim))) for a in map(np.asarray, x)], axis=1)
    # the documented rule: a window that is not finite gives non-finite features in its own row only
    np.testing.assert_array_equal(rows.all(axis=1), ~bad)
    ok = ~bad
    dP, D, dp1, ed, d_w, n_w = (np.asarray(a)[ok] for a in x)
    assert (dP[:, 0] == 0).all() and (D >= 0).all() and (d_w >= 0).all()
    np.testing.assert_allclose(np.linalg.norm(n_w, axis=-1), 1.0, atol=1e-5)
    if e_d is None:
        moving = np.linalg.norm(dp1, axis=-1) > STILL * (1 + 1e-3)
        still = np.linalg.norm(dp1, axis=-1) < STILL * (1 - 1e-3)
        np.testing.assert_allclose(np.linalg.norm(ed[moving], axis=-1), 1.0, atol=1e-5)
        np.testing.assert_array_equal(ed[still], 0.0)
    else:
        np.testing.assert_array_equal(ed, e_d[ok])
    if bad.any():  # rows are independent: the finite rows' features do not change when the others do
        again = _window_features(np.where(bad[:, None, None], 0.0, windows).astype(np.float32), e_d, walls)
        for a, b in zip(again, x):
            np.testing.assert_array_equal(np.asarray(a)[ok], np.asarray(b)[ok])


@settings(max_examples=examples(150))
@given(s=st.sampled_from([0, 1, 3]), t=st.sampled_from(T_SIZES), seed=st.integers(0, 2**32 - 1),
       direction=st.sampled_from(["motion", "goal"]), far=st.booleans(),
       fault=st.sampled_from([None, None, None, "nan_inside", "inf_inside", "length", "walls_nan", "walls_shape",
                              "goal_nan"]))
def test_array_samples_finite_or_input_error(cross, s, t, seed, direction, far, fault):
    rng = np.random.default_rng(seed)
    nav = cross[1]
    positions = walks(rng, s, t) + (rng.choice([-FAR, FAR], (s, 1, 2)) if far else 0.0)
    length = rng.integers(0, t + 1, s)
    padding = rng.choice([np.nan, np.inf, -np.inf, 1e30], positions.shape)
    positions = np.where(np.arange(t)[None, :, None] < length[:, None, None], positions, padding)
    goal = positions[np.arange(s), np.maximum(length - 1, 0)] if t else np.zeros((s, 2))  # at the last sample
    goal = np.where(np.isfinite(goal), goal, 0.0)
    goal[rng.random(s) < 0.5] = rng.uniform(-9, 9, 2)
    walls = random_walls(rng, int(rng.integers(0, 4)))
    long_run = np.flatnonzero(length >= WINDOW)  # a run shorter than a window gives no sample: never read
    expect_error = fault is not None
    if fault in ("nan_inside", "inf_inside") and long_run.size:
        i = rng.choice(long_run)
        positions[i, rng.integers(length[i]), rng.integers(2)] = np.nan if fault == "nan_inside" else np.inf
    elif fault == "length" and s:
        length[rng.integers(s)] = rng.choice([-1, t + 1])
    elif fault == "walls_nan" and direction == "motion" and len(walls):
        walls[rng.integers(len(walls)), 0, 1] = np.nan
    elif fault == "walls_shape" and direction == "motion":
        walls = np.zeros((2, 3))
    elif fault == "goal_nan" and direction == "goal" and s:
        goal[rng.integers(s), rng.integers(2)] = rng.choice([np.nan, np.inf])
    else:
        expect_error = False
    kw = dict(direction="goal", nav=nav, goal=goal) if direction == "goal" else dict(walls=walls)
    out, error = outcome(lambda: array_samples(positions, length, **kw))
    assert (error is not None) == expect_error, error
    if error is not None:
        return
    K = int(np.maximum(length - (WINDOW - 1), 0).sum())
    assert out.run.shape == out.t.shape == (K,) and out.y is None
    assert finite(*out.x) and np.isnan(out.m).all()  # m: NaN where unknown (documented)
    if direction == "goal" and K:
        e_d = np.asarray(out.x.e_d)
        np.testing.assert_allclose(np.linalg.norm(e_d, axis=-1)[np.abs(e_d).sum(-1) > 0], 1.0, atol=1e-5)
        at_goal = (positions[out.run, out.t].astype(np.float32) == goal[out.run].astype(np.float32)).all(-1)
        np.testing.assert_array_equal(e_d[at_goal], 0.0)  # a goal reached: e_d = 0


# ---------------------------------------------------------------------------------------------
# networks


def random_features(rng, n, w, scale):
    """Features of the kind window_features produces (D, d_w >= 0, unit or zero e_d, unit n_w),
    otherwise random, up to `scale` m; some exact zeros (standing, on a wall)."""
    def unit(shape, zero=0.0):
        u = rng.normal(size=shape + (2,))
        return u / np.linalg.norm(u, axis=-1, keepdims=True) * (rng.random(shape + (1,)) >= zero)

    dP = rng.normal(0, scale, (n, WINDOW, 2)) * (rng.random((n, 1, 1)) > 0.2)
    dP[:, 0] = 0.0
    D = np.abs(rng.normal(0, scale, (n, WINDOW - 1))) * (rng.random((n, 1)) > 0.2)
    d_w = np.abs(rng.normal(0, scale, (n, w))) * (rng.random((n, w)) > 0.3)
    arrays = (dP, D, rng.normal(0, scale, (n, 2)), unit((n,), zero=0.3), d_w, unit((n, w)))
    return Features(*(jnp.asarray(a, jnp.float32) for a in arrays))


def random_params(rng, kind):
    """Untrained weights far from any physical value: log-scales e^-10 .. e^10, ranges B down to e^-30 m."""
    p = {k: rng.normal(0, 3, v.shape) for k, v in init(kind, jax.random.key(0)).items()}
    p["w_Vs"] = rng.uniform(-10, 10, 2)
    if kind == "net2":
        p |= {"w_A": rng.uniform(-20, 20, 1), "w_B": rng.uniform(-30, 5, 1)}
    return {k: jnp.asarray(v, jnp.float32) for k, v in p.items()}


NETS = (NetSpec("net1"), NetSpec("net2", "sum"), NetSpec("net2", "closest"))


@jax.jit
def _all_nets(params1, params2, x):
    """Net1, Net2 summed over walls and Net2 at the closest wall on the same features: one compiled call."""
    return tuple(apply(spec, params1 if spec.kind == "net1" else params2, x) for spec in NETS)


@settings(max_examples=examples(300))
@given(n=st.sampled_from(SMALL_N), w=st.sampled_from(W_SIZES), seed=st.integers(0, 2**32 - 1),
       weights=st.sampled_from(["pretrained", "physical", "glorot", "random"]),
       scale=st.sampled_from([1e-3, 1.0, 1e3, FAR]))
def test_networks_are_finite_on_random_finite_features(models, n, w, seed, weights, scale):
    rng = np.random.default_rng(seed)
    params = {}
    for kind in ("net1", "net2"):
        if weights == "pretrained":
            params[kind] = {k: jnp.asarray(v) for k, v in models[kind].params.items()}
        elif weights == "random":
            params[kind] = random_params(rng, kind)
        else:
            params[kind] = init(kind, jax.random.key(seed % 1000), weights)
    x = random_features(rng, n, w, scale)
    forces, error = outcome(lambda: _all_nets(params["net1"], params["net2"], x))
    assert error is None
    for f in forces:
        assert f.shape == (n, 2) and finite(f)
    if w == 0:  # no walls: Net2 is exactly Net1 on Net2's weights
        net1_part = {k: v for k, v in params["net2"].items() if k in params["net1"]}
        np.testing.assert_array_equal(np.asarray(forces[1]), np.asarray(_apply(NETS[0], net1_part, x)))
        np.testing.assert_array_equal(np.asarray(forces[2]), np.asarray(forces[1]))


# ---------------------------------------------------------------------------------------------
# geometry and physics


def hostile_points(rng, walls, p_count):
    """Points on, at the ends of, just beside (1e-12 m .. 3 m), inside the body radius of, and far from the
    segments; about one in ten moved at random."""
    w = len(walls)
    k = rng.integers(w, size=p_count)
    a, b = walls[k, 0], walls[k, 1]
    s = rng.choice([0.0, 1.0, 0.5, rng.random()], p_count)
    u = b - a
    normal = np.stack([-u[:, 1], u[:, 0]], -1)
    normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-30)
    offset = rng.choice([0.0, 0.0, 1e-12, -1e-7, 1e-3, -0.2, 0.29, 3.0, -1e3], p_count)[:, None]
    return a + s[:, None] * u + offset * normal + (rng.random((p_count, 1)) < 0.1) * rng.normal(0, 5, (p_count, 2))


@settings(max_examples=examples(500))
@given(w=st.sampled_from([1, 3, 8]), p_count=st.sampled_from([1, 8]), seed=st.integers(0, 2**32 - 1),
       offset=st.sampled_from([0.0, FAR, -FAR, 1e4]), zero_length=st.floats(0.0, 1.0))
def test_wall_distance_and_normal_on_and_inside_walls(w, p_count, seed, offset, zero_length):
    rng = np.random.default_rng(seed)
    walls = random_walls(rng, w)
    short = rng.random(w) < zero_length
    walls[short, 1] = walls[short, 0]
    walls = (walls + offset).astype(np.float32)
    p = hostile_points(rng, walls.astype(np.float64) - offset, p_count) + offset
    p = p.astype(np.float32)
    d, n = (np.asarray(a, np.float64) for a in _distances_normals(jnp.asarray(p), jnp.asarray(walls)))
    c = np.asarray(_closest_points(jnp.asarray(p), jnp.asarray(walls)), np.float64)
    assert d.shape == (p_count, w) and n.shape == (p_count, w, 2) and finite(d, n, c)
    # float64 reference from the same float32 inputs: distance to the segment
    P, A, B = p.astype(np.float64)[:, None], walls[None, :, 0].astype(np.float64), walls[None, :, 1].astype(np.float64)
    U = B - A
    s = np.clip(np.sum((P - A) * U, -1) / np.maximum(np.sum(U * U, -1), 1e-300), 0, 1)
    ref = np.linalg.norm(P - (A + s[..., None] * U), axis=-1)
    scale = np.abs(walls).max() + np.abs(p).max()
    tol = 1e-5 + EPS32 * scale  # ~1 float32 ulp of the coordinates: 0.24 m at 1e6 m (worst seen 0.044 m)
    assert (d >= 0).all() and np.abs(d - ref).max() <= tol
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-5)  # unit, also on the wall
    np.testing.assert_allclose(np.sum((P - c) * n, -1), d, atol=tol)  # the normal points toward p


# Wall-force coefficients (static under jit: one compiled call per set and number of walls): the paper's
# defaults, Helbing 2000's contact terms, contact terms alone without a body radius, and a range so short
# (B = 1e-6 m) that the exponent is capped at MAX_EXPONENT inside the body radius.
WALL_SETS = [WallParams(), WallParams(A=2000.0, B=0.08, r=0.3, k1=1.2e5, k2=2.4e5),
             WallParams(A=0.0, r=0.0, k1=1.2e5, k2=2.4e5), WallParams(A=1e4, B=1e-6, r=1.0, k1=1.2e5, k2=2.4e5)]


def _smooth(wall: WallParams) -> bool:
    """Whether d f / d p is asserted finite: while the repulsion stays below 1e17 N (the paper's A = 1000 N,
    B = 0.08 m, r = 0.3 m: 4e4 N). Beyond, |d f / d p| ~ f / |p - c| overflows float32 within 1e-7 m of a
    wall; nothing differentiates the physical force (training differentiates the network's weights:
    tests/test_numerical_safety.py)."""
    return wall.A * math.exp(min(wall.r / wall.B, MAX_EXPONENT)) <= 1e17


@partial(jax.jit, static_argnums=3)
def _force_and_gradients(p, v, walls, wall: WallParams):
    force = wall_force(p, v, walls, wall)
    if not _smooth(wall):
        return force, None, None
    total = lambda p_, v_: jnp.sum(wall_force(p_, v_, walls, wall))  # noqa: E731
    return force, jax.grad(total, 0)(p, v), jax.grad(total, 1)(p, v)


@settings(max_examples=examples(300))
@given(w=st.sampled_from([1, 8]), seed=st.integers(0, 2**32 - 1), offset=st.sampled_from([0.0, FAR]),
       wall=st.sampled_from(WALL_SETS), speed=st.sampled_from([0.0, 1.3, 1e3]))
def test_wall_force_is_finite_with_finite_gradients_inside_walls(w, seed, offset, wall, speed):
    rng = np.random.default_rng(seed)
    walls = random_walls(rng, w)
    p = hostile_points(rng, walls, 8)
    walls, p = (walls + offset).astype(np.float32), (p + offset).astype(np.float32)
    v = (rng.normal(0, 1, (8, 2)) * speed).astype(np.float32)
    f, g_p, g_v = _force_and_gradients(jnp.asarray(p), jnp.asarray(v), jnp.asarray(walls), wall)
    f = np.asarray(f, np.float64)
    assert f.shape == (8, 2) and finite(f)
    assert (g_p is None) == (not _smooth(wall)) and (g_p is None or finite(g_p, g_v))
    # the same force in float64 numpy from the library's own d and n (the cap on the exponent included)
    d, n = (np.asarray(a, np.float64) for a in _distances_normals(jnp.asarray(p), jnp.asarray(walls)))
    overlap = wall.r - d
    normal = wall.A * np.exp(np.minimum(overlap / wall.B, MAX_EXPONENT)) + wall.k1 * np.maximum(overlap, 0)
    t = np.stack([-n[..., 1], n[..., 0]], -1)
    slide = wall.k2 * np.maximum(overlap, 0) * np.sum(v[:, None].astype(np.float64) * t, -1)
    ref = np.sum(normal[..., None] * n - slide[..., None] * t, axis=1)
    np.testing.assert_allclose(f, ref, rtol=2e-4, atol=1e-4 * (1 + np.abs(ref).max()))


# ---------------------------------------------------------------------------------------------
# rollout


@settings(max_examples=examples(150))
@given(n=st.sampled_from(SMALL_N), net=st.sampled_from(["net1", "net2"]), seed=st.integers(0, 2**32 - 1),
       kinds=st.lists(st.sampled_from(["walk", "standing", "jumpy", "far", "on_wall", "at_goal", "far_goal"]),
                      min_size=3, max_size=3),
       fault=st.sampled_from([None, None, None, "nan", "inf", "goal_nan", "steps", "dt"]))
def test_rollout_is_finite_or_input_error(models, small_nav, n, net, seed, kinds, fault):
    rng = np.random.default_rng(seed)
    model = models[net]
    windows = walks(rng, n, WINDOW)
    goal = rng.uniform(-4, 4, (n, 2))
    for i, kind in enumerate(kinds[:n]):
        if kind == "standing":
            windows[i] = windows[i, -1]
        elif kind == "jumpy":
            windows[i] = rng.uniform(-50, 50, (WINDOW, 2))
        elif kind == "far":
            windows[i] += rng.choice([-FAR, FAR], 2)
        elif kind == "on_wall":  # ends on a wall line, at a wall end, on the post or inside the corner
            windows[i] += ON_WALLS[rng.integers(len(ON_WALLS))] - windows[i, -1]
        elif kind == "at_goal":
            goal[i] = windows[i, -1]
        elif kind == "far_goal":
            goal[i] = rng.choice([-FAR, FAR], 2)
    windows, goal = windows.astype(np.float32), goal.astype(np.float32)
    kw = dict(steps=48)
    if net == "net2":
        kw |= dict(nav=small_nav, goal=goal)
    expect_error = fault in ("steps", "dt") or (n > 0 and fault in ("nan", "inf")) or (
        n > 0 and fault == "goal_nan" and net == "net2")
    if fault in ("nan", "inf") and n:
        windows[rng.integers(n), rng.integers(WINDOW), rng.integers(2)] = np.nan if fault == "nan" else -np.inf
    elif fault == "goal_nan" and net == "net2" and n:
        goal[rng.integers(n), rng.integers(2)] = np.nan
    elif fault == "steps":
        kw["steps"] = int(rng.choice([0, -1]))
    elif fault == "dt":
        kw["dt"] = float(rng.choice([0.0, -0.1, np.nan, np.inf]))
    path, error = outcome(lambda: rollout(model.spec, model.params, windows, **kw))
    assert (error is not None) == expect_error, error
    if error is not None:
        return
    path = np.asarray(path)
    assert path.shape == (n, 48, 2) and finite(path)
    if net == "net1":  # a standing pedestrian has no direction and no velocity: it stays, exactly
        for i, kind in enumerate(kinds[:n]):
            if kind == "standing":
                np.testing.assert_array_equal(path[i], np.broadcast_to(windows[i, -1], (48, 2)))


# ---------------------------------------------------------------------------------------------
# goal estimator


def hostile_observations(rng, scene, n, t, kinds):
    """Observations (n, t, 2) m in the cross scene: walks, standing, at a goal, inside a wall block,
    on a wall end, far away, jumping; with NaN/inf holes per `kinds`."""
    obs = walks(rng, n, t, start_scale=1.0) + [0.0, -6.0]
    for i, kind in enumerate(kinds[:n]):
        if kind == "standing":
            obs[i] = obs[i, :1]
        elif kind == "at_goal":
            obs[i] = scene.goal_points[rng.integers(len(scene.goal_points))]
        elif kind == "inside":
            obs[i] = [4.0, 3.0] + obs[i] - obs[i, :1]
        elif kind == "on_wall":
            obs[i] = scene.walls[rng.integers(len(scene.walls)), rng.integers(2)]
        elif kind == "far":
            obs[i] += rng.choice([-FAR, FAR], 2)
        elif kind == "jumps":
            obs[i, rng.random(t) < 0.2] = rng.uniform(-FAR, FAR, 2)
        elif kind == "holes":
            obs[i][rng.random((t, 2)) < 0.3] = rng.choice([np.nan, np.inf, -np.inf])
        elif kind == "missing":
            obs[i] = np.nan
    return obs.astype(np.float32)


GOAL_KINDS = ["walk", "standing", "at_goal", "inside", "on_wall", "far", "jumps", "holes", "missing"]


def _estimator(models, cross, mode_name, n):
    scene, nav = cross
    if mode_name == "net2":
        mode = net2_mode(models["net2"])  # shared by any number of pedestrians
    else:
        mode = sfm_mode(np.full(n, 70.0), np.full(n, 0.6), np.full(n, 1.3))
    return make_estimator(nav, scene.goal_points, mode, GoalConfig(stop_mode=mode_name == "sfm"))


def _check_goal_rules(est, state, probabilities, obs, steps):
    """The estimator's documented rules after observations obs (n, t, 2)."""
    n, M = state.mu.shape
    count = np.isfinite(obs).all(-1).sum(1)
    np.testing.assert_array_equal(np.asarray(state.count), count)  # a non-finite observation: not observed
    assert all(finite(a) for a in state)
    mu = np.asarray(probabilities)
    assert finite(mu)
    np.testing.assert_allclose(mu.sum(-1), 1.0, atol=1e-5)
    early = count <= WINDOW  # modes start with the 11th observation: uniform until then
    np.testing.assert_allclose(np.asarray(state.mu)[early], 1.0 / M, rtol=1e-6)
    assert (np.asarray(state.mu)[~early] >= est.config.floor * (1 - 1e-3)).all()
    pred, error = outcome(lambda: est.predict(state, steps=steps))
    assert error is None
    paths = np.asarray(pred.paths)
    assert paths.shape == (n, M, steps, 2)
    ready = count >= WINDOW  # documented: NaN for pedestrians with fewer than 10 observations
    assert np.isnan(paths[~ready]).all() and finite(paths[ready], pred.probabilities)


@settings(max_examples=examples(100))
@given(n=st.sampled_from(SMALL_N), t=st.sampled_from([0, 1, 2, 5, 9, 10, 11, 15, 32]),
       mode_name=st.sampled_from(["net2", "sfm"]), seed=st.integers(0, 2**32 - 1),
       kinds=st.lists(st.sampled_from(GOAL_KINDS), min_size=3, max_size=3))
def test_goal_estimator_online_updates_follow_the_documented_rules(models, cross, n, t, mode_name, seed, kinds):
    n = n if mode_name == "net2" else 3  # SFM parameters are per pedestrian: one size (compiles)
    rng = np.random.default_rng(seed)
    est = _estimator(models, cross, mode_name, n)
    obs = hostile_observations(rng, cross[0], n, t, kinds)
    state = est.init(n)
    for k in range(t):
        state, error = outcome(lambda: est.update(state, obs[:, k]))
        assert error is None
    _check_goal_rules(est, state, state.mu, obs, steps=12)
    _, error = outcome(lambda: est.update(state, np.zeros((n + 1, 2), np.float32)))
    assert error is not None  # wrong shape: the library's error


@settings(max_examples=examples(60))
@given(t=st.sampled_from([0, 15]), mode_name=st.sampled_from(["net2", "sfm"]), seed=st.integers(0, 2**32 - 1),
       kinds=st.lists(st.sampled_from(GOAL_KINDS), min_size=3, max_size=3))
def test_goal_estimator_batch_run_follows_the_documented_rules(models, cross, t, mode_name, seed, kinds):
    rng = np.random.default_rng(seed)
    est = _estimator(models, cross, mode_name, 3)
    obs = hostile_observations(rng, cross[0], 3, t, kinds)
    track, error = outcome(lambda: est.run(obs))
    assert error is None
    assert track.probabilities.shape == (3, t, est.modes) and finite(track.positions)
    _check_goal_rules(est, track.state, track.probabilities, obs, steps=12)


@pytest.mark.parametrize("which", ["m", "tau", "v_d"])
@pytest.mark.parametrize("value", [np.inf, np.nan, 0.0, -1.0])
def test_sfm_mode_refuses_parameters_that_are_not_finite_and_positive(which, value):
    args = {"m": np.full(3, 70.0), "tau": np.full(3, 0.6), "v_d": np.full(3, 1.3)}
    args[which][1] = value  # pedestrian 1's parameter
    with pytest.raises(InputError, match="finite and > 0"):
        sfm_mode(**args)


# ---------------------------------------------------------------------------------------------
# Predictor.predict


@pytest.fixture(scope="module")
def predictors():
    return {k: Predictor.from_pretrained(k) for k in ("net1", "net2")}


def predictor_history(rng, n, t, dt, kinds, far_mix):
    """Histories (n, t, 2) m, one kind per pedestrian. Every pedestrian that is not empty or stale has
    its latest sample, so no pedestrian is read at a lag (each lag compiles another rollout)."""
    pos = walks(rng, n, t, dt)
    if far_mix:
        pos += rng.choice([0.0, FAR, -FAR], (n, 1, 2))
    stale_cut = int(math.ceil(2.05 / dt)) + 1
    for i, kind in enumerate(kinds[:n]):
        if kind == "standing" and t:  # detection noise of a standing pedestrian
            pos[i] = pos[i, -1] + rng.normal(0, 0.005, (t, 2))
        elif kind == "holes" and t > 1:
            pos[i, :-1][rng.random(t - 1) < 0.4] = np.nan
        elif kind == "one_coordinate" and t > 1:
            pos[i, rng.integers(t - 1), rng.integers(2)] = np.nan
        elif kind == "empty":
            pos[i] = np.nan
        elif kind == "single" and t:
            pos[i, :-1] = np.nan
        elif kind == "stale" and t - stale_cut >= 2:
            pos[i, t - stale_cut:] = np.nan
        elif kind == "jump" and t > 2:
            pos[i, t // 2:] += rng.uniform(-100, 100, 2)
    return pos


def expected_rules(pos, ts, model_dt=0.1):
    """Per pedestrian: number of distinct valid time stamps, its estimated last position (the Kalman
    filter over its distinct valid samples in time order; of equal time stamps the one given last),
    its time span and its lag behind the latest sample of anyone."""
    n, t = pos.shape[:2]
    tt = np.broadcast_to(ts, (n, t))
    valid = np.isfinite(pos).all(-1) & np.isfinite(tt)
    count = np.array([len(np.unique(tt[i][valid[i]])) for i in range(n)], int)
    last = np.zeros((n, 2))
    t_last = np.full(n, -np.inf)
    span = np.zeros(n)
    for i in range(n):
        if count[i]:
            keep = {}  # time -> the position given last at that time
            for j in np.flatnonzero(valid[i]):
                keep[tt[i, j]] = pos[i, j]
            times = np.array(sorted(keep))
            z = np.array([keep[k] for k in times])
            wp, _, _ = kalman_weights(times[None], np.ones((1, len(times)), bool), TrackingNoise())
            last[i], t_last[i] = z[-1] + wp[0] @ (z - z[-1]), times[-1]
            span[i] = t_last[i] - times[0]
    t0 = t_last.max() if (count > 0).any() else 0.0
    return count, last, span, np.where(count > 0, t0 - t_last, 0.0)


def check_prediction(pred, pos, ts, predictor, goals_k=None):
    """The module docstring's rules, status by status, and finite results."""
    n = pos.shape[0]
    count, last, span, lag = expected_rules(pos, ts)
    H = len(pred.times)
    assert pred.positions.shape == (n, H, 2) and finite(pred.positions) and math.isfinite(pred.t0)
    assert pred.status.shape == (n,) and set(pred.status) <= set(STATUSES)
    status = pred.status
    np.testing.assert_array_equal(status == "empty", count == 0)
    np.testing.assert_array_equal(status == "short", count == 1)
    np.testing.assert_array_equal(status == "stale", (count > 1) & (lag > predictor.max_gap))
    assert (span[status == "padded"] < 0.9 - 1e-9).all() and (span[status == "ok"] >= 0.9 - 1e-6).all()
    np.testing.assert_array_equal(pred.positions[status == "empty"], 0.0)
    hold = np.isin(status, ["short", "stale", "still"])
    np.testing.assert_allclose(pred.positions[hold], np.broadcast_to(last[hold][:, None], (hold.sum(), H, 2)),
                               rtol=1e-12, atol=1e-6)
    if goals_k is not None:
        assert pred.goal_paths.shape == (n, goals_k, H, 2) and pred.goal_probs.shape == (n, goals_k)
        assert finite(pred.goal_paths, pred.goal_probs)
        np.testing.assert_allclose(pred.goal_probs.sum(1), 1.0, rtol=1e-9)
        np.testing.assert_array_equal(pred.goal_probs[hold | (status == "empty")], 1.0 / goals_k)
        best = np.argmax(pred.goal_probs, axis=1)
        unknown = status == "goal_unknown"
        np.testing.assert_array_equal(unknown, ~hold & (status != "empty") & (np.ptp(pred.goal_probs, axis=1) < 1e-6))
        np.testing.assert_array_equal(pred.positions[~unknown], pred.goal_paths[np.arange(n), best][~unknown])
        if unknown.any():  # the motion model's (Net1's) answer for the same histories
            alone = predictor._motion.predict(pos, times=np.broadcast_to(ts, pos.shape[:2]) + 0.0)
            np.testing.assert_allclose(pred.positions[unknown], alone.positions[unknown], atol=1e-6)


PRED_KINDS = ["walk", "standing", "holes", "one_coordinate", "empty", "single", "stale", "jump"]


@settings(max_examples=examples(300))
@given(n=st.sampled_from(N_SIZES + [3, 8]), t=st.sampled_from(T_SIZES + [15, 32]), dt=st.sampled_from([0.05, 0.1, 0.3]),
       seed=st.integers(0, 2**32 - 1), kinds=st.lists(st.sampled_from(PRED_KINDS), min_size=8, max_size=8),
       far_mix=st.booleans(), stamps=st.sampled_from(["dt", "increasing", "shuffled", "duplicated", "nan"]),
       fault=st.sampled_from([None, None, None, None, "inf_position", "inf_time"]))
def test_net1_predictor_rules_on_hostile_histories(predictors, n, t, dt, seed, kinds, far_mix, stamps, fault):
    rng = np.random.default_rng(seed)
    pos = predictor_history(rng, n, t, dt, kinds, far_mix)
    ts = np.arange(t) * dt
    kw = {"dt": dt}
    if stamps != "dt":
        order = rng.permutation(t) if stamps in ("shuffled", "duplicated", "nan") else np.arange(t)
        ts_base = ts.copy()
        if stamps == "duplicated" and t > 1:  # a sample repeats the next one's time stamp (maybe the latest)
            i = rng.integers(t - 1)
            ts_base[i] = ts_base[i + 1]
        if stamps == "nan" and t > 2:  # a time stamp missing (not the latest)
            ts_base[rng.integers(t - 1)] = np.nan
        pos, ts = pos[:, order], ts_base[order]
        kw = {"times": ts}
    expect_error = False
    if fault == "inf_position" and n and t:
        pos[rng.integers(n), rng.integers(t), rng.integers(2)] = rng.choice([np.inf, -np.inf])
        expect_error = True
    elif fault == "inf_time" and stamps != "dt" and t:
        ts[rng.integers(t)] = rng.choice([np.inf, -np.inf])
        expect_error = True
    pred, error = outcome(lambda: predictors["net1"].predict(pos, **kw))
    assert (error is not None) == expect_error, error
    note_outcome(pred, error)
    if error is None:
        check_prediction(pred, pos, ts, predictors["net1"])


@settings(max_examples=examples(200))
@given(n=st.sampled_from(N_SIZES), t=st.sampled_from([0, 1, 2, 5, 10, 10, 10]), seed=st.integers(0, 2**32 - 1),
       kinds=st.lists(st.sampled_from(["walk", "standing", "holes", "empty", "single", "jump", "on_wall",
                                       "inside", "at_goal"]), min_size=8, max_size=8),
       walled=st.booleans(), far=st.booleans())
def test_net2_predictor_rules_with_walls_and_goals(predictors, n, t, seed, kinds, walled, far):
    """Histories up to 1 s (the goal filter's warm-up: cheap to compile), 2 goals. Pedestrian 0 keeps its
    first sample, so the filter runs over exactly t steps (one compiled length per t)."""
    rng = np.random.default_rng(seed)
    kinds = ["walk" if k in ("empty", "holes", "single") else k for k in kinds[:1]] + kinds[1:]
    pos = predictor_history(rng, n, t, 0.1, [k if k in PRED_KINDS else "walk" for k in kinds], False)
    goals = np.stack([rng.uniform(-4, 4, 2), rng.uniform(-4, 4, 2)])
    for i, kind in enumerate(kinds[:n]):
        if kind in ("on_wall", "inside") and t:  # ends exactly on a wall, a wall end, the post, or inside the corner
            pos[i] += ON_WALLS[rng.integers(len(ON_WALLS))] - pos[i, -1]
        elif kind == "at_goal" and t:
            goals[1] = pos[i, -1]
    shift = rng.choice([-FAR, FAR], 2) if far else 0.0
    pos, goals = pos + shift, goals + shift
    walls = WALLS + shift if walled else None
    pred, error = outcome(lambda: predictors["net2"].predict(pos, walls=walls, goals=goals))
    assert error is None, error
    note_outcome(pred, error)
    check_prediction(pred, pos, np.arange(t) * 0.1, predictors["net2"], goals_k=2)


@settings(max_examples=examples(40))
@given(seed=st.integers(0, 2**32 - 1), kinds=st.lists(st.sampled_from(["walk", "standing", "holes", "on_wall",
                                                                        "at_goal", "jump"]), min_size=3, max_size=3),
       far=st.booleans())
def test_net2_predictor_past_the_filter_warm_up(predictors, seed, kinds, far):
    """11 samples: the goal filter's modes run (one compiled length; pedestrian 0 is always seen whole)."""
    rng = np.random.default_rng(seed)
    t = WINDOW + 1
    pos = predictor_history(rng, 3, t, 0.1, ["walk"] + [k if k in PRED_KINDS else "walk" for k in kinds[1:]], False)
    goals = np.stack([rng.uniform(-4, 4, 2), rng.uniform(-4, 4, 2)])
    for i, kind in enumerate(kinds[1:], start=1):
        if kind == "on_wall":
            pos[i] += ON_WALLS[rng.integers(len(ON_WALLS))] - pos[i, -1]
        elif kind == "at_goal":
            goals[1] = pos[i, -1]
    shift = rng.choice([-FAR, FAR], 2) if far else 0.0
    pred, error = outcome(lambda: predictors["net2"].predict(pos + shift, walls=WALLS + shift, goals=goals + shift))
    assert error is None, error
    note_outcome(pred, error)
    check_prediction(pred, pos + shift, np.arange(t) * 0.1, predictors["net2"], goals_k=2)


@settings(max_examples=examples(5))
@given(post=st.sampled_from([[0.5, 0.5], [3.0, -2.0]]), count=st.sampled_from([1, 2]))
def test_net2_predictor_with_only_zero_length_walls(predictors, post, count):
    walls = np.repeat(np.array([[post, post]], float), count, axis=0)
    pred, error = outcome(lambda: predictors["net2"].predict(np.zeros((1, 2, 2)), goals=[[1.0, 0.0]], walls=walls))
    assert error is None and finite(pred.positions)
