"""TrajNet++ files and metrics: against trajnetplusplustools (the benchmark's own tools, a test-only
dependency), hand-computed cases, and the ETH/UCY evaluator on the same windows."""

import json
from pathlib import Path

import numpy as np
import pytest
import trajnetplusplustools as tnt
from trajnetplusplustools.data import TrackRow

from sfmnn.cli import main
from sfmnn.data.trajnet import eth_ucy_to_ndjson, read_ndjson, read_trajnet, write_ndjson
from sfmnn.errors import InputError
from sfmnn.experiments.baselines import constant_velocity
from sfmnn.experiments.benchmark import evaluate_eth_ucy
from sfmnn.experiments.trajnet import collision, evaluate_trajnet
from sfmnn.predict.predictor import pretrained_path

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "eth_ucy"


def _random_file(path, seed: int, scenes: int = 6):
    """A file with gaps, pedestrians outside the scenes' frames and shuffled rows."""
    rng = np.random.default_rng(seed)
    tracks, rows = [], []
    for p in range(12):
        first = int(rng.integers(0, 30))
        for f in range(first, first + int(rng.integers(5, 40))):
            if rng.uniform() > 0.1:  # gaps
                tracks.append((f, p, *rng.normal(0, 5, 2)))
    for i in range(scenes):
        p = int(rng.integers(0, 12))
        frames = sorted({f for f, q, _, _ in tracks if q == p})
        if len(frames) < 3:
            continue
        rows.append({"id": i, "p": p, "s": frames[0], "e": frames[min(len(frames) - 1, 20)], "fps": 2.5})
    path = write_ndjson(path, rows, tracks)
    lines = path.read_text().splitlines()
    rng.shuffle(lines)  # rows in any order, scenes among the tracks
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("seed", range(3))
def test_scenes_read_as_trajnetplusplustools_reads_them(tmp_path, seed):
    path = _random_file(tmp_path / "s.ndjson", seed)
    ours = read_ndjson(path)
    reader = tnt.Reader(str(path), scene_type="paths")
    assert len(ours) == len(reader.scenes_by_id) > 0
    for scene in ours:
        _, paths = reader.scene(scene.id)
        xy = tnt.Reader.paths_to_xy(paths)
        np.testing.assert_array_equal(scene.positions, xy)
        assert scene.pedestrians[0] == scene.primary == paths[0][0].pedestrian


def _rows(path, frames, prediction_number=None):
    return [TrackRow(int(f), 0, float(x), float(y), prediction_number) for f, (x, y) in zip(frames, path)]


def test_collision_is_trajnetplusplustools_collision():
    rng = np.random.default_rng(7)
    frames = np.arange(12)
    agree = {True: 0, False: 0}
    for _ in range(400):
        a = rng.normal(0, 0.3, (12, 2)).cumsum(axis=0)
        b = a + rng.normal(0, 0.25, (12, 2)) + rng.normal(0, 0.3, 2)
        gaps = rng.uniform(size=12) < 0.2  # b absent on some frames
        b_rows = [r for r, g in zip(_rows(b, frames), gaps) if not g]
        want = tnt.metrics.collision(_rows(a, frames), b_rows)
        got = collision(a, np.where(gaps[:, None], np.nan, b))
        assert got == want
        agree[got] += 1
    assert min(agree.values()) > 50  # both answers were exercised


def test_collision_by_hand():
    t = np.arange(12)[:, None] * np.array([[1.0, 0.0]])
    assert collision(t, t + [0.0, 0.15])  # side by side 0.15 m apart: closer than 2 x 0.1 m
    assert not collision(t, t + [0.0, 0.25])
    a = np.array([[0.0, -1.0], [0.0, 1.0]])  # crossing paths that meet halfway between the frames
    b = np.array([[-1.0, 0.0], [1.0, 0.0]])
    assert collision(a, b)
    assert not collision(a, b, inter_parts=1)  # only the frames themselves: 1 m and more apart


def test_ade_fde_and_top_k_are_trajnetplusplustools(tmp_path):
    rng = np.random.default_rng(2)
    truth = rng.normal(0, 1, (12, 2)).cumsum(axis=0)
    modes = truth[None] + rng.normal(0, 0.5, (3, 12, 2))
    frames = np.arange(9, 21)
    gt_rows = _rows(truth, frames)
    pred_rows = [r for k in range(3) for r in _rows(modes[k], frames, k)]
    ade, fde = tnt.metrics.topk(pred_rows, gt_rows, k_samples=3)
    errors = np.linalg.norm(modes - truth[None], axis=-1)
    k = np.argmin(errors.mean(axis=1))
    assert errors[k].mean() == pytest.approx(ade) and errors[k, -1] == pytest.approx(fde)
    # and through the evaluator: one scene, the primary alone, a method answering these modes
    tracks = [(f, 1, *p) for f, p in zip(range(21), np.concatenate([truth[:1] - np.arange(9, 0, -1)[:, None] * 0.1, truth]))]
    path = write_ndjson(tmp_path / "one.ndjson", [{"id": 0, "p": 1, "s": 0, "e": 20, "fps": 2.5}], tracks)
    probs = np.array([[0.2, 0.5, 0.3]])
    result = evaluate_trajnet(read_trajnet(path), {"m": lambda o, dt, scene: (modes[None], probs)})["overall"]["m"]
    assert result["topk_ade"] == pytest.approx(ade) and result["topk_fde"] == pytest.approx(fde)
    assert result["ade"] == pytest.approx(tnt.metrics.average_l2(gt_rows, _rows(modes[1], frames)))  # the most probable
    assert result["fde"] == pytest.approx(tnt.metrics.final_l2(gt_rows, _rows(modes[1], frames)))


def test_col_i_and_col_ii_count_scenes_with_a_collision(tmp_path):
    """Scene 0: a neighbour walks 0.15 m beside the primary (both columns); scene 1: 3 m away (neither);
    scene 2: a neighbour walks beside the primary while observed, then stops (only Col-I: its CV
    prediction runs on beside the primary, its true path stays behind). CV predicts straight walks exactly."""
    tracks = []
    for f in range(21):
        tracks += [(f, 1, 0.4 * f, 0.0), (f, 2, 0.4 * f, 0.15), (100 + f, 3, 0.4 * f, 0.0), (100 + f, 4, 0.4 * f, 3.0),
                   (200 + f, 5, 0.4 * f, 0.0), (200 + f, 6, 0.4 * min(f, 8), 0.15)]
    scenes = [{"id": k, "p": p, "s": 100 * k, "e": 100 * k + 20, "fps": 2.5} for k, p in enumerate((1, 3, 5))]
    path = write_ndjson(tmp_path / "c.ndjson", scenes, tracks)
    result = evaluate_trajnet(read_trajnet(path), {"CV": lambda o, dt, scene: constant_velocity(o, dt)})["overall"]["CV"]
    assert result["col_i"] == pytest.approx(200 / 3) and result["col_ii"] == pytest.approx(100 / 3) and result["n"] == 3
    assert result["ade"] == pytest.approx(0.0, abs=1e-9)


def test_a_converted_scene_has_exactly_its_20_frames_and_every_full_window_is_one(tmp_path):
    # a hand-made benchmark file (frame step 10): pedestrian 1 on 25 rows has 25 - 20 + 1 = 6 windows of 8 observed and
    # 12 future steps, pedestrian 2 on 20 rows (from frame 50) has 1; each scene is 20 frames, 0.4 s apart, its own
    (tmp_path / "zara1" / "test").mkdir(parents=True)
    rows = [(10 * f, 1, 0.4 * f + 3.0, -2.0) for f in range(25)] + [(10 * f + 50, 2, 1.0, 0.5 * f) for f in range(20)]
    (tmp_path / "zara1" / "test" / "a.txt").write_text("\n".join(f"{f}\t{p}\t{x}\t{y}" for f, p, x, y in sorted(rows)) + "\n")
    (scenes,) = read_trajnet(eth_ucy_to_ndjson(tmp_path, "zara1", "test", tmp_path / "z.ndjson")).values()
    assert len(scenes) == 7
    assert [(int(s.frames[0]), int(s.frames[-1]), len(s.frames)) for s in scenes] == [(10 * k, 10 * k + 190, 20) for k in range(6)] + [(50, 240, 20)]
    assert all(s.fps == pytest.approx(2.5) for s in scenes)
    for k, scene in enumerate(scenes[:6]):  # the primary's own rows, in order
        np.testing.assert_allclose(scene.positions[:, 0], [(0.4 * f + 3.0, -2.0) for f in range(k, k + 20)])
    np.testing.assert_allclose(scenes[6].positions[:, 0], [(1.0, 0.5 * f) for f in range(20)])


def test_a_partly_observed_neighbour_is_not_predicted_but_its_true_path_still_counts(tmp_path):
    """Scene 0: neighbour 2 appears at the 5th observed frame and walks 0.15 m beside the primary from then on; it is
    not fully observed, so the method is not asked about it (Col-I: none) but its true path collides (Col-II).
    Scene 1: neighbour 4, fully observed 3 m away, is asked about; neighbour 5 walks beside the primary only on the
    last 3 future frames (NaN before): Col-II counts it on the frames it has. The method predicts every row it is
    given straight on beside the primary, so a row it was given for neighbour 2 would collide."""
    tracks = []
    for f in range(21):
        tracks += [(f, 1, 0.4 * f + 7.0, -3.0)] + ([(f, 2, 0.4 * f + 7.0, -2.85)] if f >= 4 else [])
        tracks += [(100 + f, 3, 0.4 * f, 5.0), (100 + f, 4, 0.4 * f, 8.0)] + ([(100 + f, 5, 0.4 * f, 5.1)] if f >= 18 else [])
    scenes = [{"id": k, "p": p, "s": 100 * k, "e": 100 * k + 20, "fps": 2.5} for k, p in enumerate((1, 3))]
    path = write_ndjson(tmp_path / "partly.ndjson", scenes, tracks)
    asked = []

    def beside(observed, dt, scene):
        asked.append(len(observed))
        step = observed[0, -1] - observed[0, -2]
        primary = observed[0, -1] + step * np.arange(1, 13)[:, None]
        return np.stack([primary] + [primary + [0.0, 0.15]] * (len(observed) - 1))

    scores = evaluate_trajnet(read_trajnet(path), {"m": beside})
    assert asked == [1, 2]  # scene 0: the primary alone; scene 1: the primary and neighbour 4
    result = scores["overall"]["m"]
    assert result["n"] == 2 and result["ade"] == pytest.approx(0.0, abs=1e-9)
    assert result["col_i"] == pytest.approx(50.0)  # scene 1 only: the prediction of neighbour 4 is put beside
    assert result["col_ii"] == pytest.approx(100.0)  # neighbour 2's true path (scene 0), neighbour 5's last frames (1)


@pytest.mark.skipif(not DATA.exists(), reason="needs ../shared/data/eth_ucy")
def test_cv_on_converted_eth_ucy_is_the_eth_ucy_evaluator_s_cv(tmp_path):
    scenes = ("eth", "hotel", "zara1")
    for scene in scenes:
        eth_ucy_to_ndjson(DATA, scene, "test", tmp_path / f"{scene}.ndjson")
    cv = {"CV": lambda o, dt, scene: constant_velocity(o, dt)}
    ours = evaluate_trajnet(read_trajnet(tmp_path), cv)["files"]
    theirs = evaluate_eth_ucy(DATA, cv, protocol="sgan", scenes=scenes)["scenes"]
    for scene in scenes:
        got, want = ours[f"{scene}.ndjson"]["CV"], theirs[scene]["CV"]
        assert got["n"] == want["n"] and got["ade"] == pytest.approx(want["ade"], rel=1e-12) and got["fde"] == pytest.approx(want["fde"], rel=1e-12)


@pytest.mark.parametrize("text, match", [
    ('{"scene": {"id": 0, "p": 1, "s": 0, "e": 20}}\n{"track": {"f": 3, "p": 1, "x": "a", "y": 0}}\n',
     r"bad.ndjson, line 2: x must be a finite number"),
    ('{"scene": {"id": 0, "p": 1, "s": 0, "e": 20, "fps": -2.5}}\n', r"bad.ndjson, line 1: fps must be > 0"),
    ('{"track": {"f": 3, "p": 1, "x": 0.0, "y": 0}}\n', r"bad.ndjson: no scene rows"),
    ("not json\n", r"bad.ndjson, line 1: not JSON"),
])
def test_bad_lines_name_the_file_and_line(tmp_path, text, match):
    bad = tmp_path / "bad.ndjson"
    bad.write_text(text)
    with pytest.raises(InputError, match=match):
        read_ndjson(bad)


def test_an_empty_folder_and_a_too_short_scene_are_refused(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no .ndjson files"):
        read_trajnet(tmp_path / "empty")
    short = write_ndjson(tmp_path / "short.ndjson", [{"id": 0, "p": 1, "s": 0, "e": 9}], [(f, 1, f * 0.4, 0.0) for f in range(10)])
    with pytest.raises(InputError, match="scene 0 has 10 frames"):
        evaluate_trajnet(read_trajnet(short), {"CV": lambda o, dt, scene: constant_velocity(o, dt)})


def test_evaluate_trajnet_command(tmp_path, capsys):
    tracks = [(f, p, 0.4 * f * (1 if p == 1 else -1), 0.5 * p) for f in range(21) for p in (1, 2)]
    path = write_ndjson(tmp_path / "t.ndjson", [{"id": 0, "p": 1, "s": 0, "e": 20, "fps": 2.5}], tracks)
    code = main(["evaluate", "trajnet", "--data", str(path), "--learned", "none", "--model", str(pretrained_path("net1")), "--json"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result["overall"]) == {"CV", "CA", "SFM-NN net1", "SFM-NN modes-3", "SFM-NN modes-20"}
    assert result["overall"]["CV"]["ade"] == pytest.approx(0.0, abs=1e-9)
    assert "topk_ade" in result["overall"]["SFM-NN modes-3"] and result["overall"]["CV"]["n"] == 1
    assert main(["evaluate", "trajnet", "--data", str(tmp_path / "missing.ndjson")]) == 1
    assert "no such file or folder" in capsys.readouterr().err
    assert main(["evaluate", "trajnet", "--data", str(path), "--eth-true-time"]) == 1
    assert "--eth-true-time: for sfmnn evaluate eth-ucy" in capsys.readouterr().err
