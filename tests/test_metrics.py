"""ADE/FDE, best-of-K and probability-weighted errors on hand-made trajectories with known values."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from sfmnn.errors import InputError
from sfmnn.experiments import metrics


def _along_x(distances) -> np.ndarray:
    """A (H, 2) prediction at the given x-distances from a truth resting at the origin."""
    return np.stack([np.asarray(distances, float), np.zeros(len(distances))], axis=-1)


TRUTH = np.zeros((1, 4, 2))


def test_ade_fde_known_values():
    predicted = _along_x([1, 2, 3, 4])[None]
    assert metrics.ade(predicted, TRUTH).tolist() == [2.5]
    assert metrics.fde(predicted, TRUTH).tolist() == [4.0]
    offset = np.full((1, 4, 2), [3.0, 4.0])  # a 3-4-5 triangle at every step
    assert metrics.ade(offset, TRUTH).tolist() == [5.0]
    assert metrics.fde(offset, TRUTH).tolist() == [5.0]


def test_mask_scores_only_present_steps_and_ignores_nan_padding():
    predicted = np.stack([_along_x([1, 2, 3, 4]), _along_x([1, 2, 3, 4])])
    truth = np.zeros((2, 4, 2))
    truth[0, 2:] = np.nan
    mask = np.array([[True, True, False, False], [True, False, True, False]])
    np.testing.assert_array_equal(metrics.ade(predicted, truth, mask), [1.5, 2.0])
    np.testing.assert_array_equal(metrics.fde(predicted, truth, mask), [2.0, 3.0])
    assert metrics.scene_mean(metrics.ade(predicted, truth, mask)) == 1.75


def test_masked_ade_divides_by_scored_steps_and_fde_reads_the_last_scored_step():
    """Over H = 12 steps at distance 5k (a 3-4-5 offset growing with k = 1..12), scoring only k = 2, 5, 6
    gives ADE (10 + 25 + 30) / 3 and FDE 30 (not / 12, not the last step's 60); NaN off the mask is ignored."""
    k = np.arange(1, 13, dtype=float)
    predicted = np.stack([3 * k, 4 * k], axis=-1)[None].repeat(2, axis=0)  # (2, 12, 2)
    truth = np.zeros((2, 12, 2))
    mask = np.zeros((2, 12), bool)
    mask[0, [1, 4, 5]] = True
    mask[1] = True
    truth[0, ~mask[0]] = np.nan
    np.testing.assert_allclose(metrics.ade(predicted, truth, mask), [65 / 3, 5 * 78 / 12], rtol=1e-14)
    np.testing.assert_allclose(metrics.fde(predicted, truth, mask), [30.0, 60.0], rtol=1e-14)
    min_ade, min_fde = metrics.best_of_k(predicted[:, None], truth, mask)  # the multimodal path
    np.testing.assert_allclose([min_ade[0], min_fde[0]], [65 / 3, 30.0], rtol=1e-14)


def test_bad_arguments_raise_input_error():
    predicted = _along_x([1, 2, 3, 4])[None]
    with pytest.raises(InputError, match="no"):
        metrics.ade(predicted, TRUTH, np.zeros((1, 4), bool))
    with pytest.raises(InputError, match="truth must have shape"):
        metrics.fde(predicted, np.zeros((1, 3, 2)))
    with pytest.raises(InputError, match=r"bool array of shape \(1, 4\), got float64"):
        metrics.ade(predicted, TRUTH, np.ones((1, 4)))
    with pytest.raises(InputError, match="finite"):
        metrics.ade(np.full((1, 4, 2), np.nan), TRUTH)
    with pytest.raises(InputError, match="predicted must have shape"):
        metrics.ade(np.zeros((4, 2)), TRUTH)
    with pytest.raises(InputError):
        metrics.scene_mean(np.array([]))


# Mode 0 is best on average (ADE 1, FDE 4); mode 1 is best at the end (ADE 2, FDE 2).
MODES = np.stack([_along_x([0, 0, 0, 4]), _along_x([2, 2, 2, 2])])[None]  # (1, 2, 4, 2)


def test_best_of_k_takes_each_metrics_own_best_mode():
    min_ade, min_fde = metrics.best_of_k(MODES, TRUTH)
    assert (min_ade.tolist(), min_fde.tolist()) == ([1.0], [2.0])
    min_ade, min_fde = metrics.best_of_k(MODES, TRUTH, np.array([[True, True, False, False]]))
    assert (min_ade.tolist(), min_fde.tolist()) == ([0.0], [0.0])


def test_probability_weighted_known_values():
    ade_w, fde_w = metrics.probability_weighted(MODES, np.array([[0.25, 0.75]]), TRUTH)
    assert (ade_w.tolist(), fde_w.tolist()) == ([1.75], [2.5])
    for bad in ([[0.5, 0.6]], [[1.5, -0.5]], [[1.0]]):
        with pytest.raises(InputError, match="probabilities"):
            metrics.probability_weighted(MODES, np.array(bad), TRUTH)


def test_single_mode_agrees_with_unimodal_metrics():
    rng = np.random.default_rng(0)
    predicted, truth = rng.normal(size=(5, 12, 2)), rng.normal(size=(5, 12, 2))
    mask = np.arange(12) < rng.integers(1, 13, size=5)[:, None]
    min_ade, min_fde = metrics.best_of_k(predicted[:, None], truth, mask)
    np.testing.assert_allclose(min_ade, metrics.ade(predicted, truth, mask))
    np.testing.assert_allclose(min_fde, metrics.fde(predicted, truth, mask))


@settings(max_examples=50, deadline=None)
@given(
    modes=arrays(np.float64, (2, 3, 6, 2), elements=st.floats(-10, 10)),
    weights=arrays(np.float64, (2, 3), elements=st.floats(0.01, 1)),
)
def test_weighted_lies_between_best_and_worst_mode(modes, weights):
    truth = np.zeros((2, 6, 2))
    probabilities = weights / weights.sum(axis=1, keepdims=True)
    best = metrics.best_of_k(modes, truth)
    weighted = metrics.probability_weighted(modes, probabilities, truth)
    worst = [np.max([metric(modes[:, k], truth) for k in range(3)], axis=0)
             for metric in (metrics.ade, metrics.fde)]
    for low, mid, high in zip(best, weighted, worst):
        assert (low <= mid + 1e-9).all() and (mid <= high + 1e-9).all()


def test_scene_mean_and_probability_checks_at_their_edges():
    assert metrics.scene_mean([1, 2]) == 1.5 and isinstance(metrics.scene_mean([1, 2]), float)
    with pytest.raises(InputError, match=r"^per_window must be a non-empty \(N,\) array, got shape \(0,\)$"):
        metrics.scene_mean([])
    predicted = np.stack([_along_x([1, 1, 1, 1]), _along_x([3, 3, 3, 3])])[None]  # two modes, 1 m and 3 m off
    # a mode of probability 0 is allowed (non-negative, not positive); the weights are whole numbers here
    assert [v.tolist() for v in metrics.probability_weighted(predicted, [[1, 0]], TRUTH)] == [[1.0], [1.0]]
    with pytest.raises(InputError, match=r"^probabilities must be finite and non-negative$"):
        metrics.probability_weighted(predicted, [[1.5, -0.5]], TRUTH)
    # the sum to 1 is checked to 1e-6 absolute, no more and no less
    ade, _ = metrics.probability_weighted(predicted, [[0.5, 0.5000005]], TRUTH)
    assert ade[0] == pytest.approx(2.0, abs=1e-5)
    with pytest.raises(InputError, match="sum to 1"):
        metrics.probability_weighted(predicted, [[0.5, 0.500005]], TRUTH)


def _three_windows():
    """Three windows, two modes, two steps, by hand (errors per step in the comments):
    w0: mode 0 exact (0, 0), mode 1 3 m off (3, 3); probabilities 0.3 / 0.7: the top mode is not the best.
    w1: mode 0 (0, 2) is best in ADE (1), mode 1 (1.5, 1.5) in FDE; 0.9 / 0.1: top = best.
    w2: only step 0 scored (the second NaN, masked): mode 0 0.5 m, mode 1 0.2 m; 0.55 / 0.45: top != best."""
    truth = np.array([[[1, 0], [2, 0]], [[0, 1], [0, 2]], [[1, 1], [np.nan, np.nan]]], float)
    mask = np.array([[True, True], [True, True], [True, False]])
    predicted = np.array([
        [[[1, 0], [2, 0]], [[1, 3], [2, 3]]],
        [[[0, 1], [2, 2]], [[1.5, 1], [1.5, 2]]],
        [[[1.5, 1], [9, 9]], [[1, 1.2], [-5, -5]]],
    ], float)
    probabilities = np.array([[0.3, 0.7], [0.9, 0.1], [0.55, 0.45]])
    return predicted, probabilities, truth, mask


def test_mode_scores_by_hand():
    s = metrics.mode_scores(*_three_windows())
    assert s["ade"] == pytest.approx((0 + 1 + 0.2) / 3) and s["fde"] == pytest.approx((0 + 1.5 + 0.2) / 3)
    assert s["top1_ade"] == pytest.approx((3 + 1 + 0.5) / 3) and s["top1_fde"] == pytest.approx((3 + 2 + 0.5) / 3)
    assert s["top1_accuracy"] == pytest.approx(1 / 3)
    assert s["nll"] == pytest.approx(-(np.log(0.3) + np.log(0.9) + np.log(0.45)) / 3)
    # ten bins: each window alone in its bin (0.7 -> 7, 0.9 -> 9, 0.55 -> 5): |accuracy - confidence| weighted by count
    assert s["ece"] == pytest.approx((0.7 + 0.1 + 0.55) / 3)
    assert metrics.mode_scores(*_three_windows(), bins=2)["ece"] == pytest.approx(abs(1 / 3 - (0.7 + 0.9 + 0.55) / 3))


def test_top1_reliability_bins_by_hand():
    predicted, probabilities, truth, mask = _three_windows()
    table = metrics.top1_reliability(predicted, probabilities, truth, mask, bins=2)
    assert table["count"].tolist() == [0.0, 3.0]  # every top-1 probability is >= 0.5
    assert np.isnan(table["accuracy"][0]) and np.isnan(table["confidence"][0])
    assert table["accuracy"][1] == pytest.approx(1 / 3) and table["confidence"][1] == pytest.approx((0.7 + 0.9 + 0.55) / 3)
    ten = metrics.top1_reliability(predicted, probabilities, truth, mask)
    assert ten["count"].tolist() == [0, 0, 0, 0, 0, 1, 0, 1, 0, 1]
    assert ten["accuracy"][[5, 7, 9]].tolist() == [0.0, 0.0, 1.0]
    # a certain top mode (probability 1) falls in the last bin, not past it
    certain = metrics.top1_reliability(predicted[:1], np.array([[1.0, 0.0]]), truth[:1], mask[:1], bins=4)
    assert certain["count"].tolist() == [0, 0, 0, 1] and certain["accuracy"][3] == 1.0


@pytest.mark.parametrize("probabilities, match", [
    (np.full((3, 3), 1 / 3), r"probabilities must have shape \(3, 2\)"),
    (np.array([[0.3, 0.7], [0.9, 0.2], [0.5, 0.5]]), "sum to 1"),
    (np.array([[1.3, -0.3], [0.9, 0.1], [0.5, 0.5]]), "non-negative"),
    (np.array([[np.nan, 0.5], [0.9, 0.1], [0.5, 0.5]]), "finite"),
])
def test_mode_scores_refuses_bad_probabilities(probabilities, match):
    predicted, _, truth, mask = _three_windows()
    with pytest.raises(InputError, match=match):
        metrics.mode_scores(predicted, probabilities, truth, mask)


def test_errors_away_from_the_origin_and_the_refusals_name_what_and_where():
    """A truth that is not at rest at the origin (the error is predicted - truth, not a sum), and the
    messages: the expected shape of each kind of prediction, the window with nothing to score."""
    truth = np.array([[[5.0, 1.0], [6.0, 1.0]]])
    assert metrics.ade(truth + [0.0, 2.0], truth).tolist() == [2.0] and metrics.fde(truth - [3.0, 4.0], truth).tolist() == [5.0]
    with pytest.raises(InputError, match=r"predicted must have shape \(N, H, 2\), got \(2, 2\)"):
        metrics.ade(np.zeros((2, 2)), truth)
    with pytest.raises(InputError, match=r"predicted must have shape \(N, K, H, 2\), got \(1, 2, 2\)"):
        metrics.best_of_k(np.zeros((1, 2, 2)), truth)
    two = np.concatenate([truth, truth])
    with pytest.raises(InputError, match="every window needs a scored step; window 1 has none"):
        metrics.ade(two, two, np.array([[True, True], [False, False]]))


def test_probability_weighted_reads_only_the_scored_steps():
    """Mode 1 is far off only at the unscored last step: masked, its weighted error is its scored one."""
    predicted = np.stack([_along_x([1, 1, 1, 1]), _along_x([2, 2, 2, 50])])[None]
    mask = np.array([[True, True, True, False]])
    ade_w, fde_w = metrics.probability_weighted(predicted, np.array([[0.5, 0.5]]), TRUTH, mask)
    assert ade_w.tolist() == [1.5] and fde_w.tolist() == [1.5]
    with pytest.raises(InputError, match="^probabilities must sum to 1 over the K modes of each window$"):
        metrics.probability_weighted(predicted, np.array([[0.5, 0.6]]), TRUTH, mask)


def test_mode_scores_tolerances_and_bins_at_their_edges():
    """Sums within 1e-6 of 1 pass and beyond it are refused (no relative slack); a zero probability is
    allowed; ten bins by default (0.5 and 0.59 share one of ten, not of eleven); an empty last bin
    still counted; no warning for the empty bins' 0 / 0."""
    import warnings

    predicted, probabilities, truth, mask = _three_windows()
    metrics.mode_scores(predicted, probabilities + [[5e-7, 0.0]] * 3, truth, mask)
    with pytest.raises(InputError, match="^probabilities must be finite, non-negative and sum to 1 over the K modes of each window$"):
        metrics.mode_scores(predicted, probabilities + [[5e-6, 0.0]] * 3, truth, mask)
    assert metrics.mode_scores(predicted[:1], np.array([[1.0, 0.0]]), truth[:1], mask[:1])["nll"] == 0.0
    shared = metrics.mode_scores(predicted[1:], np.array([[0.5, 0.5], [0.59, 0.41]]), truth[1:], mask[1:])
    # both in the bin [0.5, 0.6): confidence 0.545, accuracy 1/2 (w1's top is its best, w2's is not)
    assert shared["ece"] == pytest.approx(abs(0.5 - 0.545))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        table = metrics.top1_reliability(predicted[:1], probabilities[:1], truth[:1], mask[:1], bins=4)
    assert table["count"].tolist() == [0, 0, 1, 0] and table["confidence"][2] == pytest.approx(0.7)


def test_nan_at_an_unscored_step_is_ignored_even_where_another_window_scores_that_step():
    predicted = np.stack([_along_x([1, np.nan]), _along_x([1, 1])])
    truth = np.zeros((2, 2, 2))
    mask = np.array([[True, False], [True, True]])
    assert metrics.ade(predicted, truth, mask).tolist() == [1.0, 1.0]
    assert metrics.best_of_k(predicted[:, None], truth, mask)[0].tolist() == [1.0, 1.0]


def test_float32_inputs_are_scored_in_float64():
    """Numbers given in float32 are taken at their exact value, in float64: a mean of float32 errors is
    the float64 mean; 0.5 + 17 * 2**-24 (exact in float32) makes a row sum 1 + 1.013e-6, refused, though
    float32 would round that sum to 1 + 9.5e-7; a top-1 probability float32(0.7) = 0.69999998808 is
    below 0.7 and falls in bin 6 of ten (float32 would round 10 x it to 7.0)."""
    errors = np.array([0.1, 0.2], np.float32)
    assert metrics.scene_mean(errors) == (float(errors[0]) + float(errors[1])) / 2
    predicted, _, truth, mask = _three_windows()
    near = np.array([[0.5, 0.5 + 17 * 2.0**-24]] * 3, np.float32)
    with pytest.raises(InputError, match="sum to 1"):
        metrics.probability_weighted(predicted, near, truth, mask)
    with pytest.raises(InputError, match="sum to 1"):
        metrics.mode_scores(predicted, near, truth, mask)
    table = metrics.top1_reliability(predicted[:1], np.array([[0.3, 0.7]], np.float32), truth[:1], mask[:1])
    assert table["count"].tolist() == [0, 0, 0, 0, 0, 0, 1, 0, 0, 0]


def test_a_non_finite_scored_value_is_refused_in_one_line():
    with pytest.raises(InputError, match="^predicted and truth must be finite at every scored step$"):
        metrics.ade(_along_x([1, 2, 3, np.inf])[None], TRUTH)
    with pytest.raises(InputError, match="^predicted and truth must be finite at every scored step$"):
        metrics.best_of_k(MODES, np.full((1, 4, 2), np.nan))
