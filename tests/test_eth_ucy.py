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


def test_each_refusal_s_problem_in_full(tmp_path):
    """The problem each refusal names, word for word (a changed message would slip past a search for a
    word in it), and the ids at the 2**53 bound: 2**53 itself is read, 2**53 + 2 (the next float) is not."""
    problems = {"bad_nan.txt": "non-finite value (NaN or inf)", "empty.txt": "no data rows (empty file)",
                "bad_fraction.txt": "frame id is not a whole number", "bad_duplicate.txt": "duplicate (frame, ped) pair, first on line 2"}
    for name, problem in problems.items():
        with pytest.raises(DataFileError) as caught:
            eth_ucy.read_benchmark(FIXTURES / name)
        assert caught.value.problem == problem
    far = tmp_path / "far.txt"
    far.write_text(f"0 {2**53} 1.0 2.0\n{-2**53} 3 1.0 2.0\n")
    rows = eth_ucy.read_benchmark(far)
    assert rows.frame.tolist() == [0, -2**53] and rows.ped.tolist() == [2**53, 3]
    assert rows.frame.dtype == rows.ped.dtype == np.int64 and rows.position.dtype == np.float64
    for line, problem in ((f"10 {2**53 + 2} 1.0 2.0", "ped id is too large (beyond 2**53)"),
                          (f"{-2**53 - 2} 1 1.0 2.0", "frame id is too large (beyond 2**53)"), ("10 1.5 1.0 2.0", "ped id is not a whole number")):
        far.write_text(f"0 1 1.0 2.0\n{line}\n")
        with pytest.raises(DataFileError) as caught:
            eth_ucy.read_benchmark(far)
        assert (caught.value.problem, caught.value.line) == (problem, 2)
    far.write_text("0 1 1.0 2.0\n  10 1 abc 2.0 \t\n" + " ".join(["1"] * 3 + ["x" * 100]) + "\n")
    with pytest.raises(DataFileError) as caught:  # the line echoed without its surrounding blanks
        eth_ucy.read_benchmark(far)
    assert (caught.value.problem, caught.value.line) == ("non-numeric value in '10 1 abc 2.0'", 2)
    far.write_text("1 1 1 " + "x" * 100 + "\n")
    with pytest.raises(DataFileError) as caught:  # and cut to 60 characters
        eth_ucy.read_benchmark(far)
    assert caught.value.problem == f"non-numeric value in '1 1 1 {'x' * 54}...'"
    with pytest.raises(DataFileError) as caught:
        eth_ucy.scene_files(tmp_path, "hotel", "val")
    assert caught.value.problem == "folder not found (expected layout <data_dir>/<scene>/<split>/*.txt)"
    (tmp_path / "hotel" / "val").mkdir(parents=True)
    with pytest.raises(DataFileError) as caught:
        eth_ucy.scene_files(tmp_path, "hotel", "val")
    assert caught.value.problem == "no *.txt files in folder" and caught.value.path == str(tmp_path / "hotel" / "val")


def test_a_frame_step_of_one_and_windows_of_no_track():
    rows = eth_ucy.Rows(Path("one.txt"), np.array([3, 1, 2, 5]), np.array([4, 4, 4, 4]), np.zeros((4, 2)))
    assert [t.frame.tolist() for t in eth_ucy.split_tracks(rows, frame_step=1)] == [[1, 2, 3], [5]]
    for tracks in ([], [_line_track(9)]):  # no track, or none long enough: empty arrays of the usual kinds
        w = eth_ucy.benchmark_windows(tracks, "sgan")
        assert (w.observed.shape, w.future.shape, w.mask.shape, w.source.shape, w.ped.shape, w.frame.shape) == (
            (0, 8, 2), (0, 12, 2), (0, 12), (0,), (0,), (0,))
        assert (w.mask.dtype, w.source.dtype.kind, w.ped.dtype, w.frame.dtype) == (bool, "U", np.int64, np.int64)
    w = eth_ucy.benchmark_windows([_line_track(20)], "sgan")
    assert w.ped.dtype == w.frame.dtype == np.int64 and w.frame.tolist() == [170]


def test_pooled_files_hold_each_name_once_and_the_scene_windows_their_protocol(tmp_path):
    """A file in several scene folders (as a recording sits in the four folds that train on it) is pooled
    once, by name, sorted; scene and pooled windows pass the protocol on (a 15-row track: 0 sgan windows,
    6 schoeller ones) and default to the test and train splits with the schoeller protocol."""
    track = "".join(f"{10 * i}\t1\t{0.4 * i}\t0.0\n" for i in range(15))
    for scene in eth_ucy.SCENES:
        for split in ("train", "test"):
            (tmp_path / scene / split).mkdir(parents=True)
            (tmp_path / scene / split / "common.txt").write_text(track)
    (tmp_path / "eth" / "train" / "b_own.txt").write_text(track)
    files = eth_ucy.pooled_files(tmp_path)
    assert [(p.parent.name, p.name) for p in files] == [("train", "b_own.txt"), ("train", "common.txt")]
    assert [p.name for p in eth_ucy.pooled_files(tmp_path, "test")] == ["common.txt"]
    assert len(eth_ucy.pooled_windows(tmp_path)) == 12 and len(eth_ucy.pooled_windows(tmp_path, "train", "sgan")) == 0
    assert len(eth_ucy.pooled_windows(tmp_path, "test")) == 6
    assert len(eth_ucy.scene_windows(tmp_path, "eth")) == 6 and len(eth_ucy.scene_windows(tmp_path, "eth", "train")) == 12
    assert len(eth_ucy.scene_windows(tmp_path, "eth", "train", "sgan")) == 0


def test_resample_at_its_edges():
    """3 samples 0.3 s apart hold 7 at 0.1 s (2 x 0.3 / 0.1 is 5.999... in floats); one output sample is the
    last observation; two samples are enough; dt_out 0 is refused."""
    observed = np.array([[[0.0, 0.0], [3.0, 0.0], [3.0, 6.0]]])
    fine = eth_ucy.resample(observed, 0.3, 0.1)
    np.testing.assert_allclose(fine[0], [[0, 0], [1, 0], [2, 0], [3, 0], [3, 2], [3, 4], [3, 6]], atol=1e-12)
    assert fine[0, 0].tolist() == [0.0, 0.0] and fine[0, -1].tolist() == [3.0, 6.0]  # exactly the first and last samples
    assert eth_ucy.resample(observed, 0.3, 0.1, n_out=1).tolist() == [[[3.0, 6.0]]]
    np.testing.assert_allclose(eth_ucy.resample(observed[:, 1:], 1.0, 0.5)[0], [[3, 0], [3, 3], [3, 6]])
    with pytest.raises(InputError, match=r"^dt_in and dt_out must be positive, got 0.3, 0.0$"):
        eth_ucy.resample(observed, 0.3, 0.0)
    with pytest.raises(InputError, match=r"^n_out must be in \[1, 7\] to stay inside the observed span, got 0$"):
        eth_ucy.resample(observed, 0.3, 0.1, n_out=0)
    with pytest.raises(InputError, match=r"^positions must have shape \(N, T>=2, 2\), got \(1, 3, 3\)$"):
        eth_ucy.resample(np.zeros((1, 3, 3)), 0.3, 0.1)


def test_refusals_name_their_file_and_tracks_keep_their_own_names(tmp_path):
    missing = tmp_path / "missing.txt"
    with pytest.raises(DataFileError) as caught:
        eth_ucy.read_benchmark(missing)
    assert caught.value.path == str(missing) and caught.value.problem.startswith("cannot read file (FileNotFoundError: ")
    far = tmp_path / "far.txt"
    far.write_text(f"{2**54} 1 1.0 2.0\n")
    with pytest.raises(DataFileError) as caught:
        eth_ucy.read_benchmark(far)
    assert (caught.value.path, caught.value.line) == (str(far), 1)
    with pytest.raises(DataFileError) as caught:
        eth_ucy.scene_files(tmp_path, "univ", "train")
    assert caught.value.path == str(tmp_path / "univ" / "train")
    assert eth_ucy.read_obsmat(FIXTURES / "obsmat_small.txt").path == FIXTURES / "obsmat_small.txt"
    with pytest.raises(InputError, match=r"^frame_step must be positive, got -10$"):
        eth_ucy.split_tracks(eth_ucy.read_benchmark(FIXTURES / "good_tab.txt"), frame_step=-10)
    with pytest.raises(InputError, match=r"^unknown scene 'ETH'; expected one of \('eth', 'hotel', 'univ', 'zara1', 'zara2'\)$"):
        eth_ucy.step_seconds("ETH")
    # a track too short for any window before two that have some: each window keeps its own file and pedestrian
    other = eth_ucy.Track("other.txt", 9, 100 + 10 * np.arange(21), np.zeros((21, 2)))
    w = eth_ucy.benchmark_windows([_line_track(9), _line_track(20), other], "sgan")
    assert w.source.tolist() == ["synthetic.txt", "other.txt", "other.txt"] and w.ped.tolist() == [7, 9, 9]
    assert w.frame.tolist() == [170, 170, 180]


def test_resample_s_first_sample_is_the_first_observation_where_floats_overshoot_it():
    """2 samples 0.7 s apart at 0.1 s: 8 samples; the first, 7 x (0.1 / 0.7) back, lands 2e-16 before the
    first observation in floats: it is that observation, exactly."""
    fine = eth_ucy.resample(np.array([[[1.0, 2.0], [8.0, 2.0]]]), 0.7, 0.1)
    assert fine.shape == (1, 8, 2) and fine[0, 0].tolist() == [1.0, 2.0]
    np.testing.assert_allclose(fine[0, :, 0], np.arange(1.0, 9.0), rtol=1e-15)
