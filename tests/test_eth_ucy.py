"""ETH/UCY reading, tracks, scenes, windows and resampling: fixtures with known contents, real-data facts."""

import shutil
from pathlib import Path

import numpy as np
import pytest

from sfmnn.data import eth_ucy
from sfmnn.errors import DataFileError, InputError

FIXTURES = Path(__file__).parent / "fixtures" / "eth_ucy"
DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "eth_ucy"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"ETH/UCY data not found at {DATA}")


@pytest.mark.parametrize("name", ["good_tab.txt", "good_spaces.txt"])
def test_read_benchmark_gives_the_fixture_rows(name):
    rows = eth_ucy.read_benchmark(FIXTURES / name)
    assert rows.frame.tolist() == [0, 10, 10, 20, 20, 30, 30, 50, 60]
    assert rows.ped.tolist() == [1, 1, 2, 1, 2, 1, 2, 1, 1]
    assert rows.position[2].tolist() == [5.0, 5.0]
    assert rows.position.shape == (9, 2)


def test_read_obsmat_keeps_pos_x_and_pos_y():
    rows = eth_ucy.read_obsmat(FIXTURES / "obsmat_small.txt")
    assert rows.frame.tolist() == [780, 786, 786, 792]
    assert rows.ped.tolist() == [1, 1, 2, 1]
    np.testing.assert_array_equal(rows.position[0], [8.4568443, 3.5880664])
    np.testing.assert_array_equal(rows.position[2], [1.0, 2.0])


@pytest.mark.parametrize(
    ("name", "line", "words"),
    [
        ("bad_columns.txt", 3, "expected 4 columns"),
        ("bad_text.txt", 2, "non-numeric"),
        ("bad_nan.txt", 4, "non-finite"),
        ("bad_inf.txt", 2, "non-finite"),
        ("bad_duplicate.txt", 5, "duplicate (frame, ped) pair, first on line 2"),
        ("bad_fraction.txt", 2, "frame id is not a whole number"),
    ],
)
def test_malformed_file_error_names_file_and_line(name, line, words):
    path = FIXTURES / name
    with pytest.raises(DataFileError) as caught:
        eth_ucy.read_benchmark(path)
    assert caught.value.line == line
    assert str(caught.value).startswith(f"{path}:{line}: ")
    assert words in str(caught.value)


def test_empty_missing_and_wrong_format_files_raise():
    with pytest.raises(DataFileError, match="empty file") as caught:
        eth_ucy.read_benchmark(FIXTURES / "empty.txt")
    assert "empty.txt" in str(caught.value)
    with pytest.raises(DataFileError, match="cannot read"):
        eth_ucy.read_benchmark(FIXTURES / "no_such_file.txt")
    with pytest.raises(DataFileError, match="expected 8 columns") as caught:
        eth_ucy.read_obsmat(FIXTURES / "good_tab.txt")
    assert caught.value.line == 1


def test_split_tracks_sorts_by_frame_and_cuts_at_gaps():
    rows = eth_ucy.read_benchmark(FIXTURES / "good_tab.txt")
    shuffled = eth_ucy.Rows(rows.path, rows.frame[::-1], rows.ped[::-1], rows.position[::-1])
    tracks = eth_ucy.split_tracks(shuffled)
    assert [(t.ped, t.frame.tolist()) for t in tracks] == [
        (1, [0, 10, 20, 30]),
        (1, [50, 60]),
        (2, [10, 20, 30]),
    ]
    np.testing.assert_array_equal(tracks[0].position[:, 0], [1.0, 1.5, 2.0, 2.5])
    assert tracks[0].source == "good_tab.txt"
    assert len(eth_ucy.split_tracks(shuffled, frame_step=5)) == 9  # every row on its own
    with pytest.raises(InputError):
        eth_ucy.split_tracks(rows, frame_step=0)


@pytest.mark.parametrize(
    ("frames", "step", "tracks"),
    [
        ([0, 10, 20, 30], 10, [[0, 10, 20, 30]]),  # every gap equal to the step: one track
        ([0, 5, 10, 20], 10, [[0], [5], [10, 20]]),  # gaps smaller than the step cut too
        ([0, 10, 30, 40], 10, [[0, 10], [30, 40]]),  # a larger gap (a missing row)
        ([0, 10, 17, 27, 42], 10, [[0, 10], [17, 27], [42]]),  # a non-multiple below, then above, the step
        ([0, 6, 12, 20, 26], 6, [[0, 6, 12], [20, 26]]),  # ETH's obsmat step
        ([7], 10, [[7]]),
    ],
)
def test_split_tracks_cuts_wherever_the_gap_is_not_the_step(frames, step, tracks):
    """Tracks are exactly the runs of frames spaced `step` apart; any other gap, smaller or larger, cuts."""
    frames = np.array(frames)
    order = np.random.default_rng(0).permutation(len(frames))  # file order must not matter
    rows = eth_ucy.Rows(Path("hand.txt"), frames[order], np.full(len(frames), 3), np.stack([frames, -frames], 1)[order] * 0.1)
    got = eth_ucy.split_tracks(rows, frame_step=step)
    assert [t.frame.tolist() for t in got] == tracks
    for t in got:
        assert t.ped == 3 and t.source == "hand.txt"
        np.testing.assert_array_equal(t.position, np.stack([t.frame, -t.frame], 1) * 0.1)  # rows stay with their frame


def _line_track(length: int) -> eth_ucy.Track:
    steps = np.arange(length, dtype=float)
    frames = 100 + 10 * np.arange(length)
    return eth_ucy.Track("synthetic.txt", 7, frames, np.stack([steps, -steps], axis=1))


@pytest.mark.parametrize(
    ("length", "schoeller", "sgan"), [(9, 0, 0), (10, 1, 0), (19, 10, 0), (20, 11, 1), (25, 16, 6)]
)
def test_window_counts_slide_by_one_step(length, schoeller, sgan):
    assert len(eth_ucy.benchmark_windows([_line_track(length)], "schoeller")) == schoeller
    assert len(eth_ucy.benchmark_windows([_line_track(length)], "sgan")) == sgan


def test_window_contents_mask_and_identity():
    windows = eth_ucy.benchmark_windows([_line_track(25), _line_track(10)])
    assert windows.observed.shape == (17, 8, 2) and windows.future.shape == (17, 12, 2)
    assert windows.mask.shape == (17, 12) and windows.mask.dtype == bool
    np.testing.assert_array_equal(windows.observed[3, :, 0], np.arange(3, 11))
    np.testing.assert_array_equal(windows.future[3, :, 0], np.arange(11, 23))
    assert windows.mask.sum(axis=1).tolist() == [12] * 6 + list(range(11, 1, -1)) + [2]
    last = windows.mask[15]
    np.testing.assert_array_equal(windows.future[15, last, 0], [23, 24])
    assert np.isnan(windows.future[15, ~last]).all()
    assert windows.frame[:2].tolist() == [170, 180] and windows.frame[16] == 170
    assert set(windows.ped) == {7} and set(windows.source) == {"synthetic.txt"}
    assert len(eth_ucy.benchmark_windows([])) == 0
    with pytest.raises(InputError, match="unknown protocol"):
        eth_ucy.benchmark_windows([_line_track(25)], "trajectron")


def test_scene_files_errors_and_read_only_use(tmp_path):
    with pytest.raises(DataFileError, match="folder not found"):
        eth_ucy.scene_files(tmp_path, "eth")
    (tmp_path / "eth" / "test").mkdir(parents=True)
    with pytest.raises(DataFileError, match=r"no \*\.txt files"):
        eth_ucy.scene_files(tmp_path, "eth")
    with pytest.raises(InputError, match="unknown scene"):
        eth_ucy.scene_files(tmp_path, "zara3")
    with pytest.raises(InputError, match="unknown split"):
        eth_ucy.scene_files(tmp_path, "eth", "dev")
    shutil.copy(FIXTURES / "good_tab.txt", tmp_path / "eth" / "test")
    before = sorted(p.name for p in tmp_path.rglob("*"))
    assert len(eth_ucy.scene_windows(tmp_path, "eth")) == 0  # tracks of 4, 2 and 3 steps
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


def test_step_seconds():
    assert [eth_ucy.step_seconds(s) for s in eth_ucy.SCENES] == [0.4] * 5
    assert eth_ucy.step_seconds("eth", eth_true_time=True) == pytest.approx(2 / 3)
    assert eth_ucy.step_seconds("hotel", eth_true_time=True) == 0.4
    with pytest.raises(InputError):
        eth_ucy.step_seconds("ETH")


def test_resample_is_exact_on_straight_lines_and_ends_at_the_last_observation():
    t = np.arange(8) * 0.4
    observed = np.stack([1.0 + 1.3 * t, 2.0 - 0.7 * t], axis=-1)[None]  # (1, 8, 2)
    fine = eth_ucy.resample(observed, 0.4, 0.1, n_out=10)
    t_fine = t[-1] - np.arange(9, -1, -1) * 0.1
    expected = np.stack([1.0 + 1.3 * t_fine, 2.0 - 0.7 * t_fine], axis=-1)
    np.testing.assert_allclose(fine[0], expected, atol=1e-12)
    np.testing.assert_array_equal(fine[0, -1], observed[0, -1])
    assert eth_ucy.resample(observed, 0.4, 0.1).shape == (1, 29, 2)  # 2.8 s span at 0.1 s


def test_resample_interpolates_between_samples():
    observed = np.array([[[0.0, 0.0], [4.0, 0.0], [4.0, 8.0]]])
    fine = eth_ucy.resample(observed, 1.0, 0.25)
    assert fine.shape == (1, 9, 2)
    np.testing.assert_allclose(fine[0, [0, 2, 4, 6, 8]], [[0, 0], [2, 0], [4, 0], [4, 4], [4, 8]])
    with pytest.raises(InputError, match="n_out"):
        eth_ucy.resample(observed, 1.0, 0.25, n_out=10)
    with pytest.raises(InputError):
        eth_ucy.resample(observed[:, :1], 1.0, 0.25)
    with pytest.raises(InputError):
        eth_ucy.resample(observed, 0.0, 0.25)


@needs_data
def test_real_scene_files():
    counts = {s: tuple(len(eth_ucy.scene_files(DATA, s, split)) for split in ("test", "train", "val"))
              for s in eth_ucy.SCENES}
    assert counts == {"eth": (1, 7, 7), "hotel": (1, 7, 7), "univ": (2, 6, 6),
                      "zara1": (1, 7, 7), "zara2": (1, 7, 7)}
    assert [p.name for p in eth_ucy.scene_files(DATA, "univ")] == ["students001.txt", "students003.txt"]


@needs_data
@pytest.mark.parametrize(
    ("protocol", "counts"),
    [
        ("schoeller", {"eth": 2398, "hotel": 3376, "univ": 32183, "zara1": 3821, "zara2": 7888}),
        ("sgan", {"eth": 364, "hotel": 1197, "univ": 24334, "zara1": 2356, "zara2": 5910}),
    ],
)
def test_real_window_counts(protocol, counts):
    windows = {s: eth_ucy.scene_windows(DATA, s, protocol=protocol) for s in eth_ucy.SCENES}
    assert {s: len(w) for s, w in windows.items()} == counts
    for w in windows.values():
        assert np.isfinite(w.observed).all() and np.isfinite(w.future[w.mask]).all()
        assert w.mask.sum(axis=1).min() == eth_ucy.MIN_FUTURE_STEPS[protocol]


@needs_data
def test_real_obsmat_facts():
    eth = eth_ucy.read_obsmat(DATA / "raw_obsmat" / "seq_eth" / "obsmat.txt")
    assert (len(eth.frame), len(np.unique(eth.ped))) == (8908, 360)
    assert len(eth_ucy.split_tracks(eth, frame_step=6)) == 360  # ETH is annotated every 6 frames
    np.testing.assert_allclose(eth.position.min(axis=0), [-7.45, -3.27], atol=0.005)
    np.testing.assert_allclose(eth.position.max(axis=0), [13.87, 13.29], atol=0.005)
    hotel = eth_ucy.read_obsmat(DATA / "raw_obsmat" / "seq_hotel" / "obsmat.txt")
    assert len(eth_ucy.split_tracks(hotel)) == len(np.unique(hotel.ped)) == 390
