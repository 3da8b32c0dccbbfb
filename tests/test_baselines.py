"""CV and CA: exact on the motion they assume, and the paper's Table I columns on the real benchmark."""

from pathlib import Path

import numpy as np
import pytest

from sfmnn.data import eth_ucy
from sfmnn.errors import InputError
from sfmnn.experiments import baselines, metrics

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "eth_ucy"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"ETH/UCY data not found at {DATA}")

P0, V0, A0 = np.array([1.0, -2.0]), np.array([1.2, 0.5]), np.array([-0.3, 0.4])  # m, m/s, m/s^2


def _walker(times: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
    """Positions (1, T, 2) m at the given times, s, under constant acceleration."""
    t = times[:, None]
    return (P0 + V0 * t + 0.5 * acceleration * t**2)[None]


OBS_T = np.arange(8) * 0.4  # s
FUTURE_T = OBS_T[-1] + np.arange(1, 13) * 0.4
FINE_T = OBS_T[-1] + np.arange(1, 49) * 0.1


def test_cv_is_exact_on_a_straight_line_walker():
    observed, zero = _walker(OBS_T, 0 * A0), 0 * A0
    predicted = baselines.constant_velocity(observed, 0.4)
    assert metrics.ade(predicted, _walker(FUTURE_T, zero)).item() == pytest.approx(0.0, abs=1e-12)
    fine = baselines.constant_velocity(observed, 0.4, horizon=48, dt_out=0.1)
    np.testing.assert_allclose(fine, _walker(FINE_T, zero), atol=1e-12)


def test_ca_is_exact_on_a_constant_acceleration_walker():
    observed = _walker(OBS_T, A0)
    predicted = baselines.constant_acceleration(observed, 0.4)
    np.testing.assert_allclose(predicted, _walker(FUTURE_T, A0), atol=1e-12)
    fine = baselines.constant_acceleration(observed, 0.4, horizon=48, dt_out=0.1)
    np.testing.assert_allclose(fine, _walker(FINE_T, A0), atol=1e-12)


def test_central_ca_lags_by_one_step_of_velocity():
    """The 'central' velocity is the velocity one step back: its error is -a dt s at time s ahead."""
    observed = _walker(OBS_T, A0)
    predicted = baselines.constant_acceleration(observed, 0.4, velocity_estimate="central")
    ahead = (FUTURE_T - OBS_T[-1])[:, None]
    np.testing.assert_allclose(predicted - _walker(FUTURE_T, A0), (-A0 * 0.4 * ahead)[None], atol=1e-12)


def test_cv_ignores_all_but_the_last_displacement():
    observed = np.array([[[5.0, 5.0], [0.0, 0.0], [1.0, 0.5]]])
    predicted = baselines.constant_velocity(observed, 0.4, horizon=2)
    np.testing.assert_allclose(predicted, [[[2.0, 1.0], [3.0, 1.5]]])


def test_bad_arguments_raise_input_error():
    with pytest.raises(InputError, match="T>=2"):
        baselines.constant_velocity(np.zeros((3, 1, 2)), 0.4)
    with pytest.raises(InputError, match="T>=3"):
        baselines.constant_acceleration(np.zeros((3, 2, 2)), 0.4)
    with pytest.raises(InputError, match="velocity_estimate"):
        baselines.constant_acceleration(np.zeros((3, 8, 2)), 0.4, velocity_estimate="forward")
    with pytest.raises(InputError, match="horizon"):
        baselines.constant_velocity(np.zeros((3, 8, 2)), 0.4, horizon=0)
    with pytest.raises(InputError, match="positive"):
        baselines.constant_velocity(np.zeros((3, 8, 2)), -0.4)
    with pytest.raises(InputError, match="finite"):
        baselines.constant_velocity(np.full((3, 8, 2), np.nan), 0.4)


# SFM-NN paper, Table I (quoted from Schoeller et al. 2020): (ADE, FDE) in m per scene.
PAPER_CV = {"eth": (0.58, 1.15), "hotel": (0.27, 0.51), "univ": (0.46, 1.02),
            "zara1": (0.34, 0.76), "zara2": (0.31, 0.69)}
PAPER_CA = {"eth": (1.35, 3.29), "hotel": (0.95, 2.41), "univ": (0.79, 2.03),
            "zara1": (0.59, 1.50), "zara2": (0.50, 1.30)}


def _table(predict, protocol: str) -> dict[str, tuple[float, float]]:
    table = {}
    for scene in eth_ucy.SCENES:
        w = eth_ucy.scene_windows(DATA, scene, protocol=protocol)
        predicted = predict(w.observed, eth_ucy.step_seconds(scene))
        table[scene] = (metrics.scene_mean(metrics.ade(predicted, w.future, w.mask)),
                        metrics.scene_mean(metrics.fde(predicted, w.future, w.mask)))
    return table


def _assert_matches(ours: dict, reference: dict, tolerance: float) -> None:
    for scene, (ade, fde) in reference.items():
        assert ours[scene] == pytest.approx((ade, fde), abs=tolerance), scene
    average = np.mean(list(ours.values()), axis=0)
    assert average == pytest.approx(np.mean(list(reference.values()), axis=0), abs=tolerance)


@needs_data
def test_cv_reproduces_the_paper_column_under_the_schoeller_protocol():
    _assert_matches(_table(baselines.constant_velocity, "schoeller"), PAPER_CV, 0.02)


@needs_data
def test_central_ca_reproduces_the_paper_column_under_the_schoeller_protocol():
    def predict(observed, dt):
        return baselines.constant_acceleration(observed, dt, velocity_estimate="central")

    _assert_matches(_table(predict, "schoeller"), PAPER_CA, 0.02)


@needs_data
def test_cv_under_the_sgan_protocol_measured():
    measured = {"eth": (1.075, 2.282), "hotel": (0.319, 0.614), "univ": (0.524, 1.165),
                "zara1": (0.427, 0.952), "zara2": (0.324, 0.724)}
    _assert_matches(_table(baselines.constant_velocity, "sgan"), measured, 0.0006)
