"""Mode models (sfmnn.learn.modes, train_modes) and their benchmark columns (experiments.mode_methods):
closed forms of the dynamics, parameter recovery, reproducibility, files, the scores and the input checks."""

import math

import jax.numpy as jnp
import numpy as np
import pytest
from fixtures.synthetic_eth_ucy import write_eth_ucy

from sfmnn.errors import DataFileError, InputError
from sfmnn.experiments.benchmark import check_eth_ucy, evaluate_eth_ucy
from sfmnn.experiments.metrics import mode_scores
from sfmnn.experiments.mode_methods import ModeTableConfig, cv_sampled, mode_methods, predict_modes
from sfmnn.learn.modes import DT, ModeModel, ModeSpec, at_times, init_params, load_modes, mode_paths, readout, save_modes
from sfmnn.learn.train_modes import ModeFitConfig, ModeWindows, fit_modes, mode_errors


def _params(spec, **values):
    p = {k: jnp.asarray(v) for k, v in init_params(spec).items()}
    p |= {"theta": jnp.zeros(spec.modes), "log_speed_factor": jnp.zeros(spec.modes)}
    return p | {k: jnp.asarray(v, jnp.float32) for k, v in values.items()}


def test_a_mode_at_its_desired_velocity_walks_straight_on():
    """theta 0, speed factor 1, g the identity: v_d = v0, no force, p(t) = p0 + v0 t."""
    spec = ModeSpec(1)
    p0, v0 = jnp.array([[1.0, -2.0]]), jnp.array([[0.9, 0.6]])
    path = np.asarray(mode_paths(spec, _params(spec), p0, v0, 20))
    t = DT * np.arange(1, 21)[:, None]
    np.testing.assert_allclose(path[0, 0], np.asarray(p0) + t * np.asarray(v0), atol=1e-5)


def test_the_standing_mode_slows_as_the_integrator_says():
    """v_d = 0: v_n = v0 (1 - DT / tau)^n and p_n = p0 + DT sum_{j <= n} v_j (semi-implicit Euler)."""
    spec = ModeSpec(2, standing=True)
    tau = 1.5
    p0, v0 = np.array([[0.0, 0.0]]), np.array([[1.2, 0.0]])
    path = np.asarray(mode_paths(spec, _params(spec, log_tau=np.full(2, math.log(tau))), jnp.asarray(p0), jnp.asarray(v0), 30))
    v = 1.2 * (1 - DT / tau) ** np.arange(1, 31)
    np.testing.assert_allclose(path[0, 1, :, 0], DT * np.cumsum(v), rtol=1e-5)
    np.testing.assert_allclose(path[0, 1, :, 1], 0.0, atol=1e-6)


def test_a_turning_mode_turns_counter_clockwise_by_theta():
    """tau = DT: one step reaches v_d, so a mode of theta = +90 deg walks along +y at |v0| after the first step."""
    spec = ModeSpec(1)
    params = _params(spec, theta=[math.pi / 2], log_tau=[math.log(DT)])
    path = np.asarray(mode_paths(spec, params, jnp.zeros((1, 2)), jnp.array([[1.0, 0.0]]), 5))
    np.testing.assert_allclose(np.diff(path[0, 0], axis=0) / DT, np.tile([0.0, 1.0], (4, 1)), atol=1e-5)


def test_the_readout_after_4_8_s_is_the_relaxation_in_closed_form():
    """Semi-implicit Euler: v_n = v_d + (v0 - v_d)(1 - DT/tau)^n, and the last step's displacement / DT is
    v_48; the readout's heading and speed after 4.8 s are that vector's, for v0 = (1, 0) m/s."""
    spec = ModeSpec(1)
    theta, factor, tau = 0.5, 0.8, 2.0
    params = {k: np.asarray(v) for k, v in _params(spec, theta=[theta], log_speed_factor=[math.log(factor)],
                                                    log_tau=[math.log(tau)]).items()}
    v_d = factor * np.array([math.cos(theta), math.sin(theta)])
    v48 = v_d + (np.array([1.0, 0.0]) - v_d) * (1 - DT / tau) ** 48
    (row,) = readout(spec, params)
    assert row["heading_after_4_8_s_deg"] == pytest.approx(math.degrees(math.atan2(v48[1], v48[0])), abs=1e-3)
    assert row["speed_after_4_8_s"] == pytest.approx(np.linalg.norm(v48), rel=1e-4)
    assert row["turn_deg"] == pytest.approx(math.degrees(theta), abs=1e-4)
    # the values kept as logarithms read back in their own units, not inverted: tau 2 s (not 0.5), factor 0.8 (not 1.25)
    assert row["tau_s"] == pytest.approx(tau, rel=1e-6) and row["speed_factor"] == pytest.approx(factor, rel=1e-6)


def test_read_at_the_observation_step_is_the_rollout_itself():
    spec = ModeSpec(3)
    params = {k: jnp.asarray(v) for k, v in init_params(spec, seed=1).items()}
    p0, v0 = jnp.array([[0.1, 0.0], [0.0, 0.2]]), jnp.array([[1.0, 0.3], [-0.5, 1.0]])
    full = np.asarray(mode_paths(spec, params, p0, v0, 48))
    np.testing.assert_array_equal(np.asarray(at_times(spec, params, p0, v0, 0.4, 12)), full[:, :, 3::4])


@pytest.mark.parametrize("dt_obs", [0.4, 0.1])
def test_the_training_errors_are_those_of_the_reference_paths(dt_obs):
    """mode_errors (per component, read inside its loop) = ADE and FDE of at_times' paths."""
    spec = ModeSpec(4, standing=True)
    rng = np.random.default_rng(3)
    params = {k: jnp.asarray(v) for k, v in init_params(spec, seed=2).items()} | {"trend": jnp.array([-3.0, 0.5], jnp.float32)}
    n, h = 50, 9
    p0, v0, back_v = (jnp.asarray(rng.normal(0, s, (n, 2)), jnp.float32) for s in (0.1, 1.0, 1.0))
    future = rng.normal(0, 2.0, (n, h, 2))
    mask = rng.random((n, h)) < 0.8
    mask[:, 0] = True
    future[~mask] = 0.0
    ade, fde = mode_errors(spec, params, p0, v0, back_v, jnp.asarray(future, jnp.float32), jnp.asarray(mask, jnp.float32), dt_obs)
    path = np.asarray(at_times(spec, params, p0, v0, dt_obs, h, back_v), np.float64)  # (N, K, H, 2)
    dist = np.linalg.norm(path - future[:, None], axis=-1)
    last = h - 1 - np.argmax(mask[:, ::-1], axis=1)
    np.testing.assert_allclose(np.asarray(ade), (dist * mask[:, None]).sum(-1) / mask.sum(-1)[:, None], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(fde), dist[np.arange(n), :, last], rtol=1e-5, atol=1e-5)
    with pytest.raises(InputError, match="whole multiple of 0.1 s"):
        mode_errors(spec, params, p0, v0, back_v, jnp.asarray(future, jnp.float32), jnp.asarray(mask, jnp.float32), 0.25)


def test_the_held_out_fits_at_once_are_the_fits_one_by_one():
    """_held_out_fn (every speed cap x every left-out group in one call) = _calibration_fn run for each."""
    from sfmnn.learn import train_modes
    from sfmnn.learn.modes import logits_from_evidence

    spec, rng, n = ModeSpec(3), np.random.default_rng(5), 200
    params = {k: jnp.asarray(v) for k, v in init_params(spec, seed=1).items()}
    cal = {k: params[k] for k in train_modes.CALIBRATION}
    rest = {k: v for k, v in params.items() if k not in train_modes.CALIBRATION}
    log_mu = jnp.asarray(np.log(rng.dirichlet(np.ones(3), n)), jnp.float32)
    v0 = jnp.asarray(rng.normal(0, 1.0, (n, 2)), jnp.float32)
    best = jnp.asarray(np.eye(3)[rng.integers(0, 3, n)], jnp.float32)
    group = rng.integers(0, 3, n)
    caps = jnp.asarray([[0.8], [2.0]], jnp.float32)
    weights = jnp.asarray(group[None] != np.arange(3)[:, None], jnp.float32)
    at_once = train_modes._held_out_fn(50, 0.05)(cal, rest, caps, weights, log_mu, v0, best)
    run = train_modes._calibration_fn(50, 0.05)
    for c in range(2):
        for g in range(3):
            with_cap = rest | {"prior_speed_cap": caps[c]}
            one = run(cal, with_cap, weights[g], log_mu, v0, best)[0]
            for k in train_modes.CALIBRATION:
                np.testing.assert_allclose(np.asarray(at_once[k][c, g]), np.asarray(one[k]), rtol=1e-4, atol=1e-5)
    assert not np.allclose(at_once["prior_speed"][0, 0], at_once["prior_speed"][1, 0], atol=1e-3)  # the cap matters here
    # per-window priors (each window its own fit) give each window the logits of its own fit
    own = np.array([0, 2, 1] * (n // 3) + [0] * (n % 3))
    mixed = logits_from_evidence(rest | {"prior_speed_cap": caps[0]} | {k: v[0, own] for k, v in at_once.items()}, log_mu, v0)
    for g in range(3):
        alone = logits_from_evidence(rest | {"prior_speed_cap": caps[0]} | {k: v[0, g] for k, v in at_once.items()}, log_mu, v0)
        np.testing.assert_allclose(np.asarray(mixed)[own == g], np.asarray(alone)[own == g], rtol=1e-5, atol=1e-6)


def _synthetic_windows(rng, n, tau, factor, noise=0.0, turn=0.0):
    """Windows whose futures follow one mode exactly: v_d = factor |v0| turned by `turn` rad."""
    spec = ModeSpec(1)
    heading = rng.uniform(0, 2 * np.pi, n)
    speed = rng.uniform(0.8, 1.6, n)
    v0 = np.stack([np.cos(heading), np.sin(heading)], -1) * speed[:, None]
    truth = _params(spec, theta=[turn], log_speed_factor=[math.log(factor)], log_tau=[math.log(tau)])
    future = np.asarray(at_times(spec, truth, jnp.zeros((n, 2)), jnp.asarray(v0, jnp.float32), 0.4, 12))[:, 0]
    future = future + rng.normal(0, noise, future.shape)
    z = np.zeros((n, 2))
    return ModeWindows(z, v0, future, np.ones((n, 12), bool), z, v0, np.tile([4e-4, 0.0, 0.01], (n, 1)), np.zeros((n, 5, 2)),
                       np.ones((n, 5), bool), 0.4, {})


def test_training_refuses_observations_off_the_rollout_s_steps_before_it_starts(monkeypatch):
    from dataclasses import replace

    from sfmnn.learn import train_modes

    w = replace(_synthetic_windows(np.random.default_rng(0), 50, 2.0, 0.6), dt_obs=0.25)
    monkeypatch.setattr(train_modes, "_epoch_fn", lambda *a: pytest.fail("training started"))
    with pytest.raises(InputError, match="whole multiple of 0.1 s apart, got 0.25 s"):
        fit_modes(ModeSpec(1), w, w)


def test_training_recovers_a_known_mode():
    """Futures drawn from tau 2 s and v_d = 0.6 |v0| turned by 20 deg (2 cm noise): the fitted mode reads them back."""
    rng = np.random.default_rng(0)
    train, val = (_synthetic_windows(rng, n, 2.0, 0.6, noise=0.02, turn=math.radians(20)) for n in (3000, 1000))
    model = fit_modes(ModeSpec(1), train, val, ModeFitConfig(epochs=100, patience=100, lr=0.05, batch=256, anchor=0.0, seed=0))
    row = readout(model.spec, model.params)[0]
    assert row["tau_s"] == pytest.approx(2.0, rel=0.05)
    assert row["desired_speed_at_1_m_s"] == pytest.approx(0.6, rel=0.05)
    assert row["turn_deg"] == pytest.approx(20.0, abs=1.0)
    assert model.metrics["val_ade"] < 0.03


def test_training_is_reproducible_and_the_file_round_trips(tmp_path):
    rng = np.random.default_rng(1)
    train, val = (_synthetic_windows(rng, n, 3.0, 0.8) for n in (600, 200))
    cfg = ModeFitConfig(epochs=3, calibration_steps=20, seed=4)
    a, b = (fit_modes(ModeSpec(3), train, val, cfg) for _ in range(2))
    for k in a.params:
        np.testing.assert_array_equal(a.params[k], b.params[k])
    path = save_modes(tmp_path / "m.safetensors", a)
    back = load_modes(path)
    assert back.spec == a.spec and back.trained_on == a.trained_on
    for k in a.params:
        np.testing.assert_array_equal(back.params[k], a.params[k])
    raw = bytearray(path.read_bytes())
    raw[-3] ^= 0xFF  # a changed byte in the tensors
    (tmp_path / "bad.safetensors").write_bytes(bytes(raw))
    with pytest.raises(DataFileError):
        load_modes(tmp_path / "bad.safetensors")


def test_a_resumed_training_is_bit_for_bit_the_uninterrupted_one(tmp_path):
    """3 epochs with a checkpoint, then resumed to 6: the same parameters as 6 epochs in one go; a
    checkpoint of another config is refused by name."""
    from sfmnn.learn.train_modes import checkpoint_epoch

    rng = np.random.default_rng(2)
    train, val = (_synthetic_windows(rng, n, 3.0, 0.8) for n in (600, 200))
    cfg = ModeFitConfig(epochs=6, patience=10, calibration_steps=20, seed=1)
    whole = fit_modes(ModeSpec(3), train, val, cfg)
    ckpt = tmp_path / "m.checkpoint"
    fit_modes(ModeSpec(3), train, val, ModeFitConfig(epochs=3, patience=10, calibration_steps=20, seed=1), checkpoint=ckpt)
    assert checkpoint_epoch(ckpt) == 3
    ran = []
    resumed = fit_modes(ModeSpec(3), train, val, cfg, progress=lambda epoch, *_: ran.append(epoch), checkpoint=ckpt, resume=True)
    assert ran == [4, 5, 6] and checkpoint_epoch(ckpt) == 6 and resumed.metrics["epochs_run"] == 6
    for k in whole.params:
        np.testing.assert_array_equal(resumed.params[k], whole.params[k])
    stopping = ModeFitConfig(epochs=12, patience=1, calibration_steps=20, seed=1)  # early stopping in the checkpoint too
    early = fit_modes(ModeSpec(3), train, val, stopping, checkpoint=tmp_path / "early.checkpoint")
    assert early.metrics["epochs_run"] < 12
    ran.clear()
    again = fit_modes(ModeSpec(3), train, val, stopping, progress=lambda epoch, *_: ran.append(epoch),
                      checkpoint=tmp_path / "early.checkpoint", resume=True)
    assert ran == [] and again.metrics["epochs_run"] == early.metrics["epochs_run"]
    for k in early.params:
        np.testing.assert_array_equal(again.params[k], early.params[k])
    with pytest.raises(InputError, match="another training.*lr"):
        fit_modes(ModeSpec(3), train, val, ModeFitConfig(epochs=6, patience=10, lr=0.01), checkpoint=ckpt, resume=True)


def test_mode_scores_on_a_hand_case():
    """Two windows, two modes, truth at the origin: mode errors (ADE) 1 and 3 m, then 2 and 0.5 m."""
    truth = np.zeros((2, 2, 2))
    paths = np.zeros((2, 2, 2, 2))
    paths[0, 0, :, 0], paths[0, 1, :, 0] = 1.0, 3.0
    paths[1, 0, :, 1], paths[1, 1, :, 1] = 2.0, 0.5
    probs = np.array([[0.9, 0.1], [0.7, 0.3]])
    s = mode_scores(paths, probs, truth)
    assert s["ade"] == pytest.approx((1 + 0.5) / 2) and s["fde"] == pytest.approx((1 + 0.5) / 2)
    assert s["top1_ade"] == pytest.approx((1 + 2) / 2) and s["top1_accuracy"] == 0.5
    assert s["nll"] == pytest.approx(-(math.log(0.9) + math.log(0.3)) / 2)
    # bins: 0.9 (right) in bin 9, 0.7 (wrong) in bin 7: |1 - 0.9| / 2 + |0 - 0.7| / 2
    assert s["ece"] == pytest.approx(0.05 + 0.35)


def test_cv_s_without_spread_is_constant_velocity():
    obs = np.cumsum(np.random.default_rng(2).normal(0, 0.3, (5, 8, 2)), axis=1)
    paths = cv_sampled(obs, 0.4, 3, 0.0, 12)
    cv = obs[:, -1, None] + (obs[:, -1] - obs[:, -2])[:, None] * np.arange(1, 13)[None, :, None]
    for k in range(3):
        np.testing.assert_allclose(paths[:, k], cv, atol=1e-12)


def test_the_mode_columns_on_a_tiny_benchmark(tmp_path):
    """Straight tracks at 0.5 m per step: every column scores, the single guess is close to exact and
    keys are the issue's; the probabilities are rows summing to 1."""
    lengths = {s: [30, 28, 26] for s in ("eth", "hotel", "univ", "zara1", "zara2")}
    data = write_eth_ucy(tmp_path / "data", lengths)
    cfg = ModeTableConfig(fit=ModeFitConfig(epochs=2, calibration_steps=10))
    methods = mode_methods(data, "schoeller", cfg, cache=tmp_path / "cache")
    result = evaluate_eth_ucy(data, methods)
    assert set(result["average"]) == {"SFM-NN real", "SFM-NN modes@3", "SFM-NN modes@20", "CV-S@3", "CV-S@20"}
    for name in ("SFM-NN modes@3", "SFM-NN modes@20", "CV-S@3", "CV-S@20"):
        assert {"ade", "fde", "top1_ade", "top1_fde", "nll", "ece", "n"} <= set(result["scenes"]["eth"][name])
    assert set(result["scenes"]["eth"]["SFM-NN real"]) == {"ade", "fde", "n"}
    assert len(list((tmp_path / "cache").glob("modes*_loo_*_schoeller.safetensors"))) == 15
    # straight tracks at constant speed: the filter's state is exact and the single guess starts as
    # constant velocity (g the identity); two epochs move it little
    assert max(row["SFM-NN real"]["ade"] for row in result["scenes"].values()) < 0.06  # 0.035 m here
    model = load_modes(next((tmp_path / "cache").glob("modes3_loo_eth_*")))
    assert isinstance(model, ModeModel) and model.trained_on["scene"] == "eth"
    said = []
    again = mode_methods(data, "schoeller", cfg, cache=tmp_path / "cache", log=said.append)["SFM-NN modes@3"]
    observed = np.arange(8)[None, :, None] * np.array([[0.5, 0.0]])
    np.testing.assert_array_equal(again(observed, 0.4, "eth")[0], predict_modes(model, observed, 0.4, 12)[0])
    assert said == []  # read from the cache, not trained again
    paths, probs = predict_modes(model, observed, 0.4, 12)
    assert paths.shape == (1, 3, 12, 2)
    np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-9)


def test_a_scene_without_windows_is_refused_before_any_training(tmp_path):
    lengths = {s: [30] for s in ("eth", "hotel", "univ", "zara1", "zara2")} | {"zara1": [15, 12]}
    data = write_eth_ucy(tmp_path, lengths)
    assert check_eth_ucy(data, "schoeller")["zara1"]["test"] == (15 - 9) + (12 - 9)
    with pytest.raises(InputError, match=r"scene zara1, split test: no benchmark windows under the sgan protocol .*20"):
        check_eth_ucy(data, "sgan")


def test_train_modes_command_then_inspect(tmp_path, capsys):
    """sfmnn train modes on all five scenes of a folder (each file once), then sfmnn inspect reads it in physical units."""
    import json

    from sfmnn.cli import main

    lengths = {s: [30, 28] for s in ("eth", "hotel", "univ", "zara1", "zara2")}
    data = write_eth_ucy(tmp_path / "data", lengths)
    out = tmp_path / "m3.safetensors"
    assert main(["train", "modes", "--data-dir", str(data), "--modes", "3", "--epochs", "2", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    # every scene folder holds the same file name <scene>.txt per split here: pooled once each by name, 5 files
    assert summary["metrics"]["train_windows"] == 5 * ((30 - 9) + (28 - 9)) and len(summary["readout"]) == 3
    assert main(["inspect", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["kind"] == "modes" and {"turn_deg", "tau_s", "prior_at_1_m_s", "desired_speed_at_1_m_s"} <= set(info["modes"][0])
    assert main(["inspect", str(out)]) == 0
    text = capsys.readouterr().out
    assert "a mode model of 3 modes" in text and "after 4.8 s heading" in text and "probabilities: GPB1 filter" in text
    assert main(["train", "modes", "--data", str(out), "--out", str(tmp_path / "x.safetensors")]) == 1
    assert "--data-dir" in capsys.readouterr().err
    (tmp_path / "x.safetensors.checkpoint").write_bytes(b"left over")
    assert main(["train", "modes", "--data-dir", str(data), "--out", str(tmp_path / "x.safetensors")]) == 1
    assert "pass --resume" in capsys.readouterr().err and not (tmp_path / "x.safetensors").exists()


DATA = __import__("pathlib").Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "eth_ucy"


def test_the_predictor_answers_a_mode_model_as_the_benchmark_scores_it():
    """Predictor.from_pretrained("modes-3") on ETH/UCY windows (8 samples at 0.4 s): the same K paths and
    probabilities as the benchmark's predict_modes (float32), sorted by probability, positions = the top one."""
    from sfmnn.data import eth_ucy
    from sfmnn.predict.predictor import Predictor, pretrained_path

    if not DATA.is_dir():
        pytest.skip("ETH/UCY data not found")
    predictor = Predictor.from_pretrained("modes-3")
    observed = eth_ucy.scene_windows(DATA, "zara1", "test").observed[:300]
    pred = predictor.predict(observed, dt=0.4, horizon=4.8, step=0.4)
    paths, probs = predict_modes(load_modes(pretrained_path("modes-3")), observed, 0.4, 12)
    order = np.argsort(-probs, axis=1, kind="stable")
    ok = pred.status == "ok"
    assert ok.mean() > 0.5 and pred.mode_paths.shape == (300, 3, 12, 2) and pred.mode_probs.shape == (300, 3)
    np.testing.assert_allclose(pred.mode_probs[ok], np.take_along_axis(probs, order, 1)[ok], atol=1e-6)
    np.testing.assert_allclose(pred.mode_paths[ok], np.take_along_axis(paths, order[:, :, None, None], 1)[ok], atol=1e-4)
    assert (np.diff(pred.mode_probs, axis=1) <= 0).all()
    np.testing.assert_array_equal(pred.positions, pred.mode_paths[:, 0])
    assert pred.covariance.shape == (300, 12, 2, 2) and pred.mode_covariance.shape == (300, 3, 12, 2, 2)
    np.testing.assert_array_equal(pred.mode_covariance[:, 0], pred.covariance)


def test_a_mode_predictor_at_10_hz_holds_the_standing_and_refuses_goals():
    from sfmnn.errors import InputError as Refused
    from sfmnn.predict.predictor import Predictor

    predictor = Predictor.from_pretrained("modes-20")
    t = np.arange(31) * 0.1
    walking = np.stack([1.2 * t, 0 * t], -1)
    pos = np.stack([walking, np.zeros_like(walking), walking.copy()])
    pos[2, :26] = np.nan  # 0.4 s seen: nothing for the mode filter to score, the priors answer
    pred = predictor.predict(pos, dt=0.1)
    assert list(pred.status) == ["ok", "still", "padded"]
    np.testing.assert_allclose(pred.mode_probs[1], 1 / 20)
    np.testing.assert_allclose(pred.mode_paths[1], 0.0, atol=1e-12)  # held where it stands
    np.testing.assert_allclose(pred.mode_probs.sum(axis=1), 1.0)
    assert np.isfinite(pred.mode_paths).all()
    with pytest.raises(Refused, match="takes no goals"):
        predictor.predict(pos, dt=0.1, goals=[[1.0, 1.0]])


def test_sfmnn_predict_with_a_mode_model_writes_modes(tmp_path, capsys):
    import csv
    import json

    from sfmnn.cli import main

    src = tmp_path / "tracks.csv"
    rows = ["id,t,x,y"] + [f"{i},{k * 0.4:.1f},{0.5 * k + i:.3f},{0.1 * i:.3f}" for i in range(2) for k in range(8)]
    src.write_text("\n".join(rows) + "\n")
    assert main(["predict", "--model", "modes-3", "--input", str(src), "--out", str(tmp_path / "p.json")]) == 0
    out = json.loads((tmp_path / "p.json").read_text())
    modes = out["pedestrians"][0]["modes"]
    assert [m["mode"] for m in modes] == [0, 1, 2] and len(modes[0]["positions"]) == 48
    assert modes[0]["prob"] >= modes[1]["prob"] >= modes[2]["prob"] and abs(sum(m["prob"] for m in modes) - 1) < 1e-6
    assert out["pedestrians"][0]["positions"] == modes[0]["positions"]
    assert main(["predict", "--model", "modes-3", "--input", str(src), "--out", str(tmp_path / "p.csv")]) == 0
    table = list(csv.DictReader((tmp_path / "p.csv").open()))
    assert list(table[0])[:8] == ["id", "k", "t", "x", "y", "mode", "prob", "status"] and len(table) == 2 * 3 * 48
    capsys.readouterr()
