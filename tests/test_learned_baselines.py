"""FF and LSTM baselines: hand-computed cell and wiring, learning constant-velocity walkers, windows, files."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sfmnn import files
from sfmnn.data import eth_ucy
from sfmnn.data.simulate import SimConfig, simulate
from sfmnn.data.synthetic import TRAIN, VAL
from sfmnn.errors import DataFileError, InputError
from sfmnn.experiments import baselines, metrics
from sfmnn.experiments import learned_baselines as nb
from sfmnn.world.scenes import make_scene

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "eth_ucy"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"ETH/UCY data not found at {DATA}")

SPECS = {"ff": nb.FFSpec(hidden=(32, 32)), "lstm": nb.LSTMSpec(embed=8, hidden=16)}
CONFIG = nb.FitConfig(epochs=80, patience=80, batch=64, lr=3e-3, seed=3)


def _sigmoid(z):
    return 1.0 / (1.0 + np.exp(-z))


def test_lstm_cell_matches_a_hand_computed_step():
    """E = 1 input, H = 2 units: each gate's pre-activation written out by hand."""
    W_x = np.array([[0.5, -1.0, 0.25, 2.0, 1.5, -0.5, 0.1, 0.3]])  # (1, 8): i1 i2 f1 f2 g1 g2 o1 o2
    W_h = np.array([[0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8],
                    [-0.1, -0.2, -0.3, -0.4, -0.5, -0.6, -0.7, -0.8]])
    b = np.array([0.0, 0.1, 1.0, 1.0, 0.0, -0.1, 0.2, 0.0])
    x, h, c = np.array([0.8]), np.array([0.3, -0.6]), np.array([0.5, -1.5])
    z = [x[0] * W_x[0, k] + h[0] * W_h[0, k] + h[1] * W_h[1, k] + b[k] for k in range(8)]
    z = np.array(z)
    i, f, g, o = _sigmoid(z[0:2]), _sigmoid(z[2:4]), np.tanh(z[4:6]), _sigmoid(z[6:8])
    c_new = f * c + i * g
    h_new = o * np.tanh(c_new)
    got_h, got_c = nb.lstm_cell(*(jnp.asarray(a, jnp.float32) for a in (W_x, W_h, b, x, h, c)))
    np.testing.assert_allclose(got_c, c_new, rtol=1e-6)
    np.testing.assert_allclose(got_h, h_new, rtol=1e-6)


def test_hand_wired_ff_is_exactly_constant_velocity():
    """Hidden units relu(+-d_7) and outputs relu(d) - relu(-d) at every step: the network is CV."""
    spec = nb.FFSpec(hidden=(4,))
    W0 = np.zeros((14, 4), np.float32)
    W0[12, 0], W0[13, 1], W0[12, 2], W0[13, 3] = 1, 1, -1, -1  # inputs 12, 13: the last displacement
    W1 = np.zeros((4, 24), np.float32)
    W1[0, 0::2], W1[2, 0::2], W1[1, 1::2], W1[3, 1::2] = 1, -1, 1, -1
    params = {"ff/0/W": W0, "ff/0/b": np.zeros(4, np.float32), "ff/1/W": W1, "ff/1/b": np.zeros(24, np.float32)}
    observed = np.random.default_rng(0).normal(size=(5, 8, 2)).cumsum(axis=1)
    np.testing.assert_allclose(nb.predict(spec, params, observed), baselines.constant_velocity(observed, 0.4), atol=1e-5)


def _walkers(n: int, seed: int) -> nb.WindowSet:
    """Straight constant-velocity walkers: random start, heading, speed 0.5-2 m/s, 20 steps at 0.4 s."""
    rng = np.random.default_rng(seed)
    start = rng.uniform(-10, 10, (n, 1, 2))
    heading = rng.uniform(0, 2 * np.pi, n)
    velocity = rng.uniform(0.5, 2.0, n)[:, None] * np.stack([np.cos(heading), np.sin(heading)], -1)
    track = start + velocity[:, None] * (np.arange(20) * 0.4)[None, :, None]
    mask = np.ones((n, 12), bool)
    return nb.WindowSet(track[:, :8], track[:, 8:], mask, {"data": "cv walkers", "seed": seed})


@pytest.fixture(scope="module")
def trained():
    train, val = _walkers(1500, 1), _walkers(300, 2)
    return {kind: nb.fit(spec, train, val, CONFIG) for kind, spec in SPECS.items()}


@pytest.mark.parametrize("kind", ["ff", "lstm"])
def test_learns_constant_velocity_walkers(trained, kind):
    test = _walkers(500, 4)
    predicted = trained[kind].predict(test.observed)
    ade = metrics.scene_mean(metrics.ade(predicted, test.future))
    fde = metrics.scene_mean(metrics.fde(predicted, test.future))
    standing = np.repeat(test.observed[:, -1:], 12, axis=1)
    zero_ade = metrics.scene_mean(metrics.ade(standing, test.future))  # ~3.2 m
    assert ade < 0.05 and fde < 0.10, (ade, fde)
    assert ade < zero_ade / 50
    assert trained[kind].metrics["val_ade"] < 0.05
    assert trained[kind].trained_on["train"]["data"] == "cv walkers"


@pytest.mark.parametrize("kind", ["ff", "lstm"])
def test_same_seed_gives_identical_parameters(trained, kind):
    train, val = _walkers(1500, 1), _walkers(300, 2)
    again = nb.fit(SPECS[kind], train, val, CONFIG)
    assert again.params.keys() == trained[kind].params.keys()
    for name, value in trained[kind].params.items():
        np.testing.assert_array_equal(again.params[name], value)
    other = nb.fit(SPECS[kind], train, val, nb.FitConfig(epochs=1, batch=64, lr=3e-3, seed=4))
    assert any(not np.array_equal(other.params[k], v) for k, v in trained[kind].params.items())


def test_save_load_round_trip_and_refusals(trained, tmp_path):
    model = trained["lstm"]
    path = nb.save_baseline(tmp_path / "lstm.sfmnn", model)
    loaded = nb.load_baseline(path)
    for field in ("spec", "config", "trained_on", "metrics"):
        assert getattr(loaded, field) == getattr(model, field), field
    observed = _walkers(20, 5).observed
    np.testing.assert_array_equal(loaded.predict(observed), model.predict(observed))
    ff = nb.load_baseline(nb.save_baseline(tmp_path / "ff.sfmnn", trained["ff"]))
    assert ff.spec == SPECS["ff"] and ff.spec.hidden == (32, 32)

    blob = bytearray(path.read_bytes())
    blob[-5] ^= 0x01  # one bit of the last tensor's bytes
    (tmp_path / "tampered.sfmnn").write_bytes(bytes(blob))
    with pytest.raises(DataFileError, match="checksum"):
        nb.load_baseline(tmp_path / "tampered.sfmnn")

    tensors, meta = files.load(path, nb.KIND, nb.VERSION)
    files.save(tmp_path / "sizes.sfmnn", tensors, nb.KIND, nb.VERSION, meta | {"sizes": {"embed": 8, "hidden": 17}})
    with pytest.raises(DataFileError, match=r"sizes.sfmnn: tensor 'params/enc/W_x' has shape \(8, 64\), expected \(8, 68"):
        nb.load_baseline(tmp_path / "sizes.sfmnn")
    files.save(tmp_path / "names.sfmnn", tensors, nb.KIND, nb.VERSION, meta | {"kind": "ff", "sizes": {"hidden": [16]}})
    with pytest.raises(DataFileError, match="do not fit a ff"):
        nb.load_baseline(tmp_path / "names.sfmnn")
    files.save(tmp_path / "meta.sfmnn", tensors, nb.KIND, nb.VERSION, meta | {"kind": "gru"})
    with pytest.raises(DataFileError, match="metadata is incomplete or invalid"):
        nb.load_baseline(tmp_path / "meta.sfmnn")
    files.save(tmp_path / "model.sfmnn", tensors, "model", 1, meta)
    with pytest.raises(DataFileError, match="not a baseline"):
        nb.load_baseline(tmp_path / "model.sfmnn")


def test_synthetic_windows_are_every_fourth_sample_sliding_within_each_part():
    data = simulate(make_scene("open"), SimConfig(sims=6, seed=1, duration=12.0))
    for part in (TRAIN, VAL):
        w = nb.synthetic_windows(data, part, min_future=3)
        expected_obs, expected_future, expected_mask = [], [], []
        for run in data.runs(part):
            length = int(data.length[run])
            for s in range(length - 4 * (7 + 3)):  # all 8 observed and >= 3 future samples inside the run
                steps = data.positions[run, s::4][:20]
                present = np.arange(s, s + 80, 4)[:len(steps)] < length
                padded = np.full((20, 2), np.nan)
                padded[:len(steps)][present] = steps[present]
                expected_obs.append(padded[:8]), expected_future.append(padded[8:])
                expected_mask.append(np.isfinite(padded[8:, 0]))
        assert len(w) == len(expected_obs) > 0
        np.testing.assert_array_equal(w.observed, np.array(expected_obs))
        np.testing.assert_array_equal(w.mask, np.array(expected_mask))
        np.testing.assert_array_equal(w.future, np.array(expected_future))
        assert w.mask.sum(axis=1).min() == 3 and w.origin["part"] == ("train" if part == TRAIN else "val")
    assert len(nb.synthetic_windows(data, TRAIN, stride=4)) < len(nb.synthetic_windows(data, TRAIN))
    with pytest.raises(InputError, match="part must be"):
        nb.synthetic_windows(data, 2)
    with pytest.raises(InputError, match="min_future"):
        nb.synthetic_windows(data, TRAIN, min_future=0)


@needs_data
def test_eth_ucy_windows_are_the_benchmark_windows_of_the_split():
    w = nb.eth_ucy_windows(DATA, "hotel", "val")
    ref = eth_ucy.scene_windows(DATA, "hotel", "val")
    np.testing.assert_array_equal(w.observed, ref.observed)
    np.testing.assert_array_equal(w.mask, ref.mask)
    np.testing.assert_array_equal(w.future[w.mask], ref.future[ref.mask])
    assert w.origin == {"data": "eth_ucy", "scene": "hotel", "split": "val", "protocol": "schoeller"}


def test_bad_arguments_raise_input_errors():
    key = jax.random.key(0)
    params = nb.init_params(SPECS["ff"], key)
    with pytest.raises(InputError, match="observed must have shape"):
        nb.predict(SPECS["ff"], params, np.zeros((3, 7, 2)))
    with pytest.raises(InputError, match="finite"):
        nb.predict(SPECS["ff"], params, np.full((3, 8, 2), np.nan))
    with pytest.raises(InputError, match="hidden"):
        nb.FFSpec(hidden=())
    with pytest.raises(InputError, match="patience"):
        nb.FitConfig(patience=0)
    walkers = _walkers(5, 1)
    with pytest.raises(InputError, match="need training and validation windows"):
        nb.fit(SPECS["ff"], _walkers(0, 0), walkers)
    with pytest.raises(InputError, match="scored positions must be finite"):
        nb.WindowSet(walkers.observed, np.full((5, 12, 2), np.nan), walkers.mask, {})
    with pytest.raises(InputError, match="every window needs a scored future step"):
        nb.WindowSet(walkers.observed, walkers.future, np.zeros((5, 12), bool), {})
