"""Net1/Net2: the parameter count, the SFM force on hand-set weights, the sign of w_B, the read-out."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from sfmnn.data.simulate import SimConfig, simulate
from sfmnn.errors import InputError
from sfmnn.learn.features import WINDOW, Features, dataset_samples, window_features
from sfmnn.learn.nets import NetSpec, apply, check_params, effective, init, param_count, readout, shapes
from sfmnn.world.physics import WallParams, attraction_force
from sfmnn.world.scenes import make_scene

DT = 0.1
V_D, TAU, M = 1.4, 0.65, 70.0  # m/s, s, kg
WALL = WallParams(A=800.0, B=0.12)
GAIN = 1e-3  # tanh argument per m/s: tanh is linear to 1e-6 at walking speeds


def hand_set(kind: str, v_d=V_D, tau=TAU, wall=WALL, m=M) -> dict:
    """Weights that make the network the SFM per unit mass: a constant v_d/tau, the second-order
    backward-difference velocity (exact for constant acceleration) over tau, and A/m exp((r - d)/B)."""
    fd = np.zeros(WINDOW)
    fd[-3:] = np.array([0.5, -2.0, 1.5]) * GAIN / DT
    p = {
        "W_v": np.zeros((WINDOW - 1, 10)),
        "w_vs": np.r_[2 * v_d / tau, np.zeros(9)],  # sig(0) = 1/2
        "W_V": np.stack([fd, fd], -1),
        "w_Vs": np.log(np.full(2, 1 / (tau * GAIN))),
    }
    if kind == "net2":
        p |= {"w_A": [np.log(wall.A / m) + wall.r / wall.B], "w_B": [np.log(wall.B)], "w_fs": np.ones(2)}
    return {k: np.asarray(v, np.float32) for k, v in p.items()}


def test_parameter_counts_are_the_per_axis_reading():
    assert param_count("net1") == 122  # 90 + 10 (v_d) + 2 x (10 + 1) (per-axis velocity layers)
    assert param_count("net2") == 126  # + w_A, w_B, w_fs (2)
    for kind in ("net1", "net2"):
        params = init(kind, jax.random.key(0))
        assert {k: v.shape for k, v in params.items()} == shapes(kind)
        assert sum(v.size for v in params.values()) == param_count(kind)
    assert set(shapes("net1")) == {"W_v", "w_vs", "W_V", "w_Vs"}


def test_init_is_keyed():
    a, b, c = (init("net2", jax.random.key(k), s) for k, s in ((1, "glorot"), (1, "glorot"), (2, "glorot")))
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not np.array_equal(a["W_v"], c["W_v"])
    with pytest.raises(InputError, match="unknown init scheme"):
        init("net1", jax.random.key(0), "zeros")


def test_net1_on_hand_set_weights_is_the_attraction_force():
    """Constant-acceleration walks: finite-difference velocity + known v_d, tau give f_o / m exactly."""
    rng = np.random.default_rng(0)
    K = 64
    p0, v0, acc = rng.normal(size=(K, 2)) * 5, rng.normal(size=(K, 2)), rng.normal(size=(K, 2)) * 0.5
    t = np.arange(WINDOW)[None, :, None] * DT
    windows = (p0[:, None] + v0[:, None] * t + 0.5 * acc[:, None] * t**2).astype(np.float32)
    v_now = v0 + acc * (WINDOW - 1) * DT
    x = window_features(windows)
    want = attraction_force(v_now, np.asarray(x.e_d), np.full(K, V_D), np.full(K, TAU), np.ones(K))
    np.testing.assert_allclose(apply("net1", hand_set("net1"), x), want, rtol=1e-3, atol=2e-3)


def test_net2_on_hand_set_weights_is_the_simulated_force():
    """On the simulator's own data (one m, v_d, tau, A, B) the network's error is exactly the
    finite-difference velocity's error over tau; the wall term alone is exact."""
    cfg = SimConfig(sims=12, seed=2, mass=(M, M), v_d=(V_D, V_D), tau=(TAU, TAU), wall=WALL)
    data = simulate(make_scene("cross"), cfg)
    s = dataset_samples(data, "goal")
    params = hand_set("net2")
    zero = {k: v for k, v in params.items()} | {"w_vs": np.zeros(10, np.float32)}
    x_no_motion = s.x._replace(dP=np.zeros_like(s.x.dP))
    np.testing.assert_allclose(apply("net2", zero, x_no_motion), data.a_w[s.run, s.t], rtol=2e-4, atol=1e-6)
    v_fd = (1.5 * s.x.dP[:, -1] - 2.0 * s.x.dP[:, -2] + 0.5 * s.x.dP[:, -3]) / DT
    v_fd_error = v_fd - data.velocities[s.run, s.t]
    np.testing.assert_allclose(np.asarray(apply("net2", params, s.x)) - s.y, -v_fd_error / TAU, atol=2e-4)
    assert np.sqrt(np.mean(v_fd_error**2)) < 0.01  # m/s: the difference is a good velocity estimate


def test_closest_wall_form_uses_only_the_nearest_segment():
    params = hand_set("net2")
    d_w = np.array([[0.5, 0.9], [1.2, 0.4]], np.float32)
    n_w = np.array([[[0.0, 1.0], [1.0, 0.0]], [[0.0, -1.0], [-1.0, 0.0]]], np.float32)
    x = Features(np.zeros((2, WINDOW, 2)), np.zeros((2, WINDOW - 1)), np.zeros((2, 2)), np.zeros((2, 2)), d_w, n_w)
    strength = lambda d: WALL.A / M * np.exp((WALL.r - d) / WALL.B)  # noqa: E731
    closest = apply(NetSpec("net2", "closest"), params, x)
    summed = apply(NetSpec("net2", "sum"), params, x)
    np.testing.assert_allclose(closest, [[0, strength(0.5)], [-strength(0.4), 0]], rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(summed, [[strength(0.9), strength(0.5)], [-strength(0.4), -strength(1.2)]], rtol=1e-4)


def test_w_B_cannot_change_sign_during_training():
    """Adam with a huge learning rate on a loss that wants w_B > 0 keeps w_B < 0."""
    params = init("net2", jax.random.key(0))
    opt = optax.adam(1.0)
    state = opt.init(params)
    loss = lambda p: jnp.sum((effective(p)["w_B"] - 5.0) ** 2)  # noqa: E731
    for _ in range(50):
        updates, state = opt.update(jax.grad(loss)(params), state)
        params = optax.apply_updates(params, updates)
        assert float(effective(params)["w_B"][0]) < 0


def test_readout_recovers_hand_set_parameters():
    r = readout("net2", hand_set("net2"), mass=M, typical_speed=1.2)
    assert r["v_d"] == pytest.approx(V_D, rel=1e-4)
    assert r["tau"] == pytest.approx(TAU, rel=1e-4)
    assert r["A"] == pytest.approx(WALL.A, rel=1e-4)
    assert r["B"] == pytest.approx(WALL.B, rel=1e-5)
    np.testing.assert_allclose(r["curve"]["v_d"], V_D, rtol=1e-3)
    r1 = readout("net1", hand_set("net1"), typical_speed=0.8)
    assert (r1["v_d"], r1["A"], r1["B"]) == (pytest.approx(V_D, rel=1e-4), None, None)


def test_readout_in_force_units_needs_the_mass():
    params = hand_set("net2")
    force_params = params | {"w_vs": params["w_vs"] * M, "w_Vs": params["w_Vs"] + np.log(M),
                             "w_A": params["w_A"] + np.float32(np.log(M))}
    r = readout("net2", force_params, target="force", mass=M)
    assert (r["tau"], r["A"], r["v_d"]) == (pytest.approx(TAU, rel=1e-4), pytest.approx(WALL.A, rel=1e-4),
                                            pytest.approx(V_D, rel=1e-4))
    assert readout("net2", force_params, target="force")["tau"] is None


def test_readout_v_d_follows_the_speed_layer():
    """A speed layer that reads v_d = 0.5 m/s + 0.5 x observed speed is read back as that line."""
    params = hand_set("net1")
    # unit 1 sees z = eps sum(D) = eps 9 s dt, and sig(z) = 1/2 + z/4 + O(z^3); unit 0 is constant
    eps = 1e-2
    W_v = np.zeros((WINDOW - 1, 10), np.float32)
    W_v[:, 1] = eps
    w_vs = np.zeros(10, np.float32)
    w_vs[1] = (0.5 / TAU) / (eps * 9 * DT / 4)  # v_d / tau rises by 0.5 s / tau
    w_vs[0] = 1 / TAU - w_vs[1]  # v_d / tau = 0.5 / tau at s = 0
    r = readout("net1", params | {"W_v": W_v, "w_vs": w_vs}, speeds=[0.5, 1.0, 2.0])
    np.testing.assert_allclose(r["curve"]["v_d"], [0.75, 1.0, 1.5], rtol=2e-3)


def test_check_params_names_the_problem():
    params = init("net1", jax.random.key(0))
    with pytest.raises(InputError, match=r"missing \['w_Vs'\]"):
        check_params("net1", {k: v for k, v in params.items() if k != "w_Vs"})
    with pytest.raises(InputError, match="W_v has shape"):
        check_params("net1", params | {"W_v": np.zeros((10, 9))})
    with pytest.raises(InputError, match="unknown network"):
        NetSpec("net3")
    with pytest.raises(InputError, match="unknown wall form"):
        NetSpec("net2", "nearest")
