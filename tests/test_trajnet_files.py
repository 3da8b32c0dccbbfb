"""TrajNet++ files (sfmnn.data.trajnet) on hand-made files: which frames and pedestrians a scene holds, the
rows in their order, every refusal's message, the folder's file names, the written text, and an ETH/UCY
split converted with its per-file offsets. No ../shared/data: everything is built here."""

import json
import re
import sys

import numpy as np
import pytest

from sfmnn.data.trajnet import eth_ucy_to_ndjson, read_ndjson, read_ndjson_rows, read_trajnet, read_trajnet_rows, write_ndjson
from sfmnn.errors import InputError

NAN = np.nan


def _track(f, p, x, y) -> str:
    return json.dumps({"track": {"f": f, "p": p, "x": x, "y": y}})


def _lines(path, lines) -> object:
    path.write_text("\n".join(lines) + "\n")
    return path


def _hand_made(path):
    """Scene 5 (primary 7, frames 10..14) and scene 2 (primary 3, frame 12 alone, no fps), the second row
    last, among tracks in file order (not sorted by pedestrian):
    f 9: 7 and 8 (before scene 5: not in it); f 10: 9 then 7; f 11: 4 alone (the primary is absent: not
    one of the scene's frames, and 4, seen only there, not one of its pedestrians); f 12: 7, 3, 2;
    f 14: 7, 9 (the end is inclusive); f 15: 7, 1 (after the end). A blank and a spaces-only line."""
    return _lines(path, [
        json.dumps({"scene": {"id": 5, "p": 7, "s": 10, "e": 14, "fps": 2.5}}),
        _track(9, 7, -1.0, -1.0), _track(9, 8, -2.0, -2.0),
        _track(10, 9, 1.0, 1.5), _track(10, 7, 10.5, -2.0),
        "",
        _track(11, 4, 4.0, 4.0),
        _track(12, 7, 11.0, -2.0), _track(12, 3, 3.0, 3.5), _track(12, 2, 2.0, 2.5),
        "   ",
        _track(14, 7, 12.0, -2.0), _track(14, 9, 1.5, 1.5),
        _track(15, 7, 13.0, -2.0), _track(15, 1, 0.5, 0.5),
        json.dumps({"scene": {"id": 2, "p": 3, "s": 12, "e": 12}}),
    ])


def test_a_scene_holds_the_primary_s_frames_in_its_span_and_everyone_seen_in_them(tmp_path):
    five, two = read_ndjson(_hand_made(tmp_path / "h.ndjson"))  # in the order of the scene rows
    assert (five.id, five.primary, five.start, five.end, five.fps) == (5, 7, 10, 14, 2.5)
    assert five.frames.tolist() == [10, 12, 14] and five.frames.dtype == np.int64
    assert five.pedestrians.tolist() == [7, 9, 3, 2] and five.pedestrians.dtype == np.int64  # first appearance
    np.testing.assert_array_equal(five.positions, [
        [[10.5, -2.0], [1.0, 1.5], [NAN, NAN], [NAN, NAN]],
        [[11.0, -2.0], [NAN, NAN], [3.0, 3.5], [2.0, 2.5]],
        [[12.0, -2.0], [1.5, 1.5], [NAN, NAN], [NAN, NAN]],
    ])
    assert (two.id, two.primary, two.start, two.end, two.fps) == (2, 3, 12, 12, None)
    assert two.frames.tolist() == [12] and two.pedestrians.tolist() == [3, 7, 2]
    np.testing.assert_array_equal(two.positions, [[[3.0, 3.5], [11.0, -2.0], [2.0, 2.5]]])


def test_the_rows_of_a_file_sorted_by_frame_then_pedestrian(tmp_path):
    path = _hand_made(tmp_path / "h.ndjson")
    rows = read_ndjson_rows(path)
    assert rows.path == path
    assert rows.frame.tolist() == [9, 9, 10, 10, 11, 12, 12, 12, 14, 14, 15, 15] and rows.frame.dtype == np.int64
    assert rows.ped.tolist() == [7, 8, 7, 9, 4, 2, 3, 7, 7, 9, 1, 7] and rows.ped.dtype == np.int64
    assert rows.position.tolist() == [[-1, -1], [-2, -2], [10.5, -2], [1, 1.5], [4, 4], [2, 2.5], [3, 3.5], [11, -2],
                                      [12, -2], [1.5, 1.5], [0.5, 0.5], [13, -2]]
    empty = read_ndjson_rows(_lines(tmp_path / "e.ndjson", [json.dumps({"scene": {"id": 0, "p": 1, "s": 0, "e": 3}})]))
    assert empty.frame.shape == empty.ped.shape == (0,) and empty.position.shape == (0, 2)
    assert empty.frame.dtype == empty.ped.dtype == np.int64 and empty.position.dtype == np.float64
    (scene,) = read_ndjson(tmp_path / "e.ndjson")  # a scene whose primary has no row: no frames, the primary alone
    assert scene.frames.tolist() == [] and scene.pedestrians.tolist() == [1] and scene.positions.shape == (0, 1, 2)
    assert scene.frames.dtype == np.int64


def test_whole_numbers_written_as_floats_and_coordinates_written_as_integers_are_read_as_such(tmp_path):
    path = _lines(tmp_path / "w.ndjson", [json.dumps({"scene": {"id": 1.0, "p": 4.0, "s": 3.0, "e": 4, "fps": 5}}),
                                          _track(3.0, 4.0, 2, -1), _track(4, 4, 0.25, 7)])
    (scene,) = read_ndjson(path)
    assert (scene.id, scene.primary, scene.start, scene.end, scene.fps) == (1, 4, 3, 4, 5.0)
    assert all(type(v) is int for v in (scene.id, scene.primary, scene.start, scene.end)) and type(scene.fps) is float
    assert scene.frames.tolist() == [3, 4] and scene.positions[:, 0].tolist() == [[2.0, -1.0], [0.25, 7.0]]


SCENE = '{"scene": {"id": 0, "p": 1, "s": 0, "e": 9}}'


@pytest.mark.parametrize("line, message", [
    ("[1, 2]", 'expected an object with "track" or "scene"'),
    ('{"other": 1}', 'expected an object with "track" or "scene"'),
    ('{"track": {"f": 1, "p": 1, "x": 0, "y": 0}, "scene": {"id": 0, "p": 1, "s": 0, "e": 1}}',
     'expected an object with "track" or "scene"'),
    ('{"track": [1, 1, 0, 0]}', 'a track needs "f", "p", "x" and "y"'),
    ('{"track": {"f": 1, "p": 1, "x": 0}}', 'a track needs "f", "p", "x" and "y"'),
    ('{"scene": [0, 1, 0, 9]}', 'a scene needs "id", "p", "s" and "e"'),
    ('{"scene": {"id": 0, "p": 1, "s": 0}}', 'a scene needs "id", "p", "s" and "e"'),
    (_track(1.5, 1, 0, 0), "frame f must be a whole number, got 1.5"),
    (_track(True, 1, 0, 0), "frame f must be a whole number, got True"),
    (_track(1, "7", 0, 0), "pedestrian p must be a whole number, got '7'"),
    (_track(1, 1, "a", 0), "x must be a finite number, got 'a'"),
    ('{"track": {"f": 1, "p": 1, "x": NaN, "y": 0}}', "x must be a finite number, got nan"),
    ('{"track": {"f": 1, "p": 1, "x": 0, "y": Infinity}}', "y must be a finite number, got inf"),
    (_track(1, 1, 0, False), "y must be a finite number, got False"),
    ('{"scene": {"id": 0.5, "p": 1, "s": 0, "e": 9}}', "id must be a whole number, got 0.5"),
    ('{"scene": {"id": 0, "p": 1.5, "s": 0, "e": 9}}', "pedestrian p must be a whole number, got 1.5"),
    ('{"scene": {"id": 0, "p": 1, "s": "0", "e": 9}}', "start s must be a whole number, got '0'"),
    ('{"scene": {"id": 0, "p": 1, "s": 0, "e": 9.5}}', "end e must be a whole number, got 9.5"),
    ('{"scene": {"id": 0, "p": 1, "s": 5, "e": 4}}', "the scene ends (e = 4) before it starts (s = 5)"),
    ('{"scene": {"id": 0, "p": 1, "s": 0, "e": 9, "fps": 0}}', "fps must be > 0, got 0"),
    ('{"scene": {"id": 0, "p": 1, "s": 0, "e": 9, "fps": "fast"}}', "fps must be a finite number, got 'fast'"),
    ('{"scene": {"id": 0, "p": 1, "s": 0, "e": 9, "fps": true}}', "fps must be a finite number, got True"),
    ("{not json", "not JSON"),
    (_track(2**53 + 1, 1, 0, 0), "frame f is too large (beyond 2**53), got 9007199254740993"),
    ('{"scene": {"id": -9007199254740993, "p": 1, "s": 0, "e": 9}}', "id is too large (beyond 2**53), got -9007199254740993"),
    (_track(1, 2**63, 0, 0), "pedestrian p is too large (beyond 2**53), got 9223372036854775808"),
    ('{"track": {"f": 1, "p": 1, "x": 1e400, "y": 0}}', "x must be a finite number, got inf"),
    (_track(1, 1, 0, 10**400), f"y must be a finite number, got {str(10**400)[:60]}..."),
])
def test_every_refusal_names_the_file_the_line_and_what(tmp_path, line, message):
    """The bad line is the third (after a good scene and a blank line: blank lines still count)."""
    path = _lines(tmp_path / "bad.ndjson", [SCENE, "", line])
    with pytest.raises(InputError, match=f"^{re.escape(f'{path}, line 3: {message}')}$"):
        read_ndjson(path)


def test_files_that_cannot_be_read_or_name_no_scene(tmp_path):
    binary = tmp_path / "b.ndjson"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(InputError, match=f"^{re.escape(str(binary))}: cannot read it as text \\(UnicodeDecodeError\\)$"):
        read_ndjson(binary)
    with pytest.raises(InputError, match=r": cannot read it as text \(FileNotFoundError\)$"):
        read_ndjson_rows(tmp_path / "missing.ndjson")
    tracks = _lines(tmp_path / "t.ndjson", [_track(1, 1, 0, 0)])
    with pytest.raises(InputError, match=f"^{re.escape(str(tracks))}: no scene rows"):
        read_ndjson_rows(tracks)
    (scene,) = read_ndjson(_lines(tmp_path / "one.ndjson", ['{"scene": {"id": 0, "p": 1, "s": 4, "e": 4}}', _track(4, 1, 1, 2)]))
    assert scene.frames.tolist() == [4]  # a scene of one frame (e = s) is allowed
    (scene,) = read_ndjson(_lines(tmp_path / "far.ndjson", [json.dumps({"scene": {"id": 0, "p": -2**53, "s": 2**53 - 1, "e": 2**53}}),
                                                            _track(2**53, -2**53, 1, 2)]))
    assert scene.frames.tolist() == [2**53] and scene.pedestrians.tolist() == [-2**53]  # 2**53 itself is allowed
    largest = sys.float_info.max  # every finite coordinate is read, the largest too; an fps below 1 is allowed
    (scene,) = read_ndjson(_lines(tmp_path / "big.ndjson", [json.dumps({"scene": {"id": 0, "p": 1, "s": 0, "e": 0, "fps": 0.5}}),
                                                            _track(0, 1, largest, -largest)]))
    assert scene.positions.tolist() == [[[largest, -largest]]] and scene.fps == 0.5


def test_a_folder_s_files_are_named_by_their_path_inside_it(tmp_path):
    _hand_made(tmp_path / "b.ndjson")
    (tmp_path / "a").mkdir()
    _lines(tmp_path / "a" / "c.ndjson", [SCENE, _track(0, 1, 0, 0)])
    (tmp_path / "notes.txt").write_text("not a TrajNet++ file\n")
    files, rows = read_trajnet(tmp_path), read_trajnet_rows(tmp_path)
    assert list(files) == list(rows) == ["a/c.ndjson", "b.ndjson"]
    assert [len(v) for v in files.values()] == [1, 2] and [len(v.frame) for v in rows.values()] == [1, 12]
    assert list(read_trajnet(tmp_path / "a" / "c.ndjson")) == ["c.ndjson"] and list(read_trajnet_rows(tmp_path / "b.ndjson")) == ["b.ndjson"]
    for read in (read_trajnet, read_trajnet_rows):
        with pytest.raises(InputError, match=f"^{re.escape(str(tmp_path / 'missing'))}: no such file or folder$"):
            read(tmp_path / "missing")
        (tmp_path / "a" / "c.ndjson").unlink()
        with pytest.raises(InputError, match=f"^{re.escape(str(tmp_path / 'a'))}: no .ndjson files in this folder$"):
            read(tmp_path / "a")
        _lines(tmp_path / "a" / "c.ndjson", [SCENE])


def test_written_text_scene_rows_first_then_tracks_by_frame_and_pedestrian(tmp_path):
    tracks = [(np.int64(2), 5, 1.5, -0.5), (1, np.int32(9), np.float32(0.25), 2), (2, 3, 4, 5), (1, 4, -1, 0)]
    path = write_ndjson(tmp_path / "w.ndjson", [{"id": 0, "p": 9, "s": 1, "e": 2, "fps": 2.5}], tracks)
    assert path == tmp_path / "w.ndjson"
    assert path.read_text() == "\n".join([
        '{"scene": {"id": 0, "p": 9, "s": 1, "e": 2, "fps": 2.5}}',
        '{"track": {"f": 1, "p": 4, "x": -1.0, "y": 0.0}}',
        '{"track": {"f": 1, "p": 9, "x": 0.25, "y": 2.0}}',
        '{"track": {"f": 2, "p": 3, "x": 4.0, "y": 5.0}}',
        '{"track": {"f": 2, "p": 5, "x": 1.5, "y": -0.5}}',
    ]) + "\n"
    (scene,) = read_ndjson(path)
    assert scene.pedestrians.tolist() == [9, 4] and scene.frames.tolist() == [1]  # 9 has no row at frame 2


def _benchmark_file(path, rows):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(f"{f}\t{p}\t{x}\t{y}\n" for f, p, x, y in rows))


def test_a_converted_split_keeps_its_files_apart_and_names_every_full_window(tmp_path):
    """UCY's train split as two files with the same pedestrian ids and frames: the second file's ids move
    by 1 000 000 and its frames by 100 000 000. Pedestrian 1 of the first file on 21 rows has two full
    windows (8 observed + 12 future steps of 10 frame ids), of the second on 20 rows one; pedestrian 2 on
    10 rows none, its rows still tracks. Each scene: from its first observed to its last future frame."""
    walk = [(10 * i + 100, 1, 0.4 * i + 2.0, -1.0) for i in range(21)]
    _benchmark_file(tmp_path / "univ" / "train" / "students001.txt", walk + [(10 * i + 100, 2, 5.0, 0.3 * i) for i in range(10)])
    _benchmark_file(tmp_path / "univ" / "train" / "students003.txt", [(f, p, x + 1.0, y) for f, p, x, y in walk[:20]])
    path = eth_ucy_to_ndjson(tmp_path, "univ", "train", tmp_path / "u.ndjson")
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    assert [row["scene"] for row in lines[:3]] == [
        {"id": 0, "p": 1, "s": 100, "e": 290, "fps": 2.5}, {"id": 1, "p": 1, "s": 110, "e": 300, "fps": 2.5},
        {"id": 2, "p": 1_000_001, "s": 100_000_100, "e": 100_000_290, "fps": 2.5}]
    tracks = [row["track"] for row in lines[3:]]
    assert len(tracks) == 21 + 10 + 20 and tracks[0] == {"f": 100, "p": 1, "x": 2.0, "y": -1.0}
    assert {"f": 100_000_290, "p": 1_000_001, "x": 0.4 * 19 + 3.0, "y": -1.0} in tracks
    assert {"f": 190, "p": 2, "x": 5.0, "y": 0.3 * 9} in tracks
    scenes = read_ndjson(path)
    assert [(len(s.frames), len(s.pedestrians)) for s in scenes] == [(20, 2), (20, 2), (20, 1)]
    np.testing.assert_allclose(scenes[2].positions[:, 0], [(0.4 * i + 3.0, -1.0) for i in range(20)])
    np.testing.assert_allclose(scenes[1].positions[:9, 1], [(5.0, 0.3 * i) for i in range(1, 10)])  # 2 until frame 190


def test_a_converted_pool_holds_each_file_of_the_split_once(tmp_path):
    """scene "all": the split's files of the five scene folders, each name once (a file in several folders)."""
    walk = [(10 * i, 7, 0.5 * i, 1.0) for i in range(20)]
    for scene in ("eth", "hotel", "univ", "zara1", "zara2"):
        _benchmark_file(tmp_path / scene / "val" / "shared.txt", walk)
    _benchmark_file(tmp_path / "zara2" / "val" / "own.txt", walk[:19] + [(10 * i, 3, 0.0, 0.1 * i) for i in range(20)])
    path = eth_ucy_to_ndjson(tmp_path, "all", "val", tmp_path / "all.ndjson")
    scenes = read_ndjson(path)  # own.txt (k = 0): pedestrian 3; shared.txt (k = 1): pedestrian 7, once
    assert [(s.id, s.primary, s.start, s.end) for s in scenes] == [(0, 3, 0, 190), (1, 1_000_007, 100_000_000, 100_000_190)]
    assert len(read_ndjson_rows(path).frame) == 19 + 20 + 20


def test_a_repeated_row_keeps_its_place_and_the_later_one_is_the_scene_s(tmp_path):
    """Two rows of pedestrian 1 at frame 0 (x 2 then x 1): written, and read back as rows, in the order given
    (sorted by frame and pedestrian only); the scene takes the later one."""
    path = write_ndjson(tmp_path / "r.ndjson", [{"id": 0, "p": 1, "s": 0, "e": 0}], [(0, 1, 2.0, 0.0), (0, 0, 5.0, 5.0), (0, 1, 1.0, 0.0)])
    assert [json.loads(line)["track"]["x"] for line in path.read_text().splitlines()[1:]] == [5.0, 2.0, 1.0]
    rows = read_ndjson_rows(_lines(tmp_path / "f.ndjson", [SCENE, _track(0, 1, 2.0, 0.0), _track(0, 0, 5.0, 5.0), _track(0, 1, 1.0, 0.0)]))
    assert rows.ped.tolist() == [0, 1, 1] and rows.position[:, 0].tolist() == [5.0, 2.0, 1.0]
    (scene,) = read_ndjson(path)
    assert scene.positions[0].tolist() == [[1.0, 0.0], [5.0, 5.0]]
