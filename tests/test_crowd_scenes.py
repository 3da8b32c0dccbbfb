"""Crowd scene files (issue 30): a hall drawn in a file is filled, simulated, described, animated and
exported with the CLI; bad scenes are refused in one line naming the element; the built-in layouts
read as scene documents are the same layouts; larger layouts hold 300 walkers."""

import json

import numpy as np
import pytest

from sfmnn import files
from sfmnn.cli import main
from sfmnn.data.crowd import CrowdConfig, draw_crowd, load_crowd
from sfmnn.data.eth_ucy import read_benchmark
from sfmnn.data.trajnet import read_ndjson
from sfmnn.errors import InputError
from sfmnn.predict.predictions_io import read_csv
from sfmnn.world.crowd_scene import read_scene, scene_document, scene_layout
from sfmnn.world.crowds import LAYOUTS, layout_size, make_layout

HALL = {"name": "hall_with_pillar", "walkable": [[0, 0], [12, 0], [12, 6], [0, 6]], "obstacles": [[[5.5, 2.5], [6.5, 2.5], [6.5, 3.5], [5.5, 3.5]]],
        "flows": [{"name": "eastbound", "spawn": {"name": "west side", "polygon": [[0.5, 0.5], [3, 0.5], [3, 5.5], [0.5, 5.5]]}, "count": 5,
                   "goal": {"name": "east exit", "polygon": [[10.5, 2], [12, 2], [12, 4], [10.5, 4]]}},
                  {"name": "westbound", "spawn": {"name": "east side", "polygon": [[9, 0.5], [11.5, 0.5], [11.5, 5.5], [9, 5.5]]}, "count": 4,
                   "goal": {"name": "west exit", "polygon": [[0, 2], [1.5, 2], [1.5, 4], [0, 4]]}}]}
TOML = """name = "hall_with_pillar"
walkable = [[0, 0], [12, 0], [12, 6], [0, 6]]
obstacles = ["POLYGON ((5.5 2.5, 6.5 2.5, 6.5 3.5, 5.5 3.5, 5.5 2.5))"]
[[flows]]
name = "eastbound"
count = 5
spawn = {name = "west side", polygon = [[0.5, 0.5], [3, 0.5], [3, 5.5], [0.5, 5.5]]}
goal = {name = "east exit", polygon = [[10.5, 2], [12, 2], [12, 4], [10.5, 4]]}
[[flows]]
name = "westbound"
count = 4
spawn = {name = "east side", polygon = [[9, 0.5], [11.5, 0.5], [11.5, 5.5], [9, 5.5]]}
goal = {name = "west exit", polygon = [[0, 2], [1.5, 2], [1.5, 4], [0, 4]]}
"""


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def hall_crowd(tmp_path_factory):
    """The hall simulated for 1 s through the CLI: (its folder, the crowd file)."""
    folder = tmp_path_factory.mktemp("hall")
    scene = folder / "hall.json"
    scene.write_text(json.dumps(HALL))
    assert main(["simulate", "crowd", "--scene", str(scene), "--seconds", "1", "--seed", "3", "--out", str(folder / "hall.safetensors"),
                 "--quiet"]) == 0
    return folder, folder / "hall.safetensors"


def test_a_scene_file_is_simulated_described_animated_and_exported(hall_crowd, capsys):
    folder, path = hall_crowd
    crowd = load_crowd(path)
    assert crowd.layout.name == "hall_with_pillar" and crowd.positions.shape == (11, 9, 2)
    assert np.bincount(crowd.flow).tolist() == [5, 4]
    assert len(crowd.layout.walls) == 8  # the hall's 4 edges and the pillar's 4
    start = crowd.positions[0]
    assert (start[crowd.flow == 0, 0] < 3).all() and (start[crowd.flow == 1, 0] > 9).all()  # each flow in its spawn area
    code, out, _ = run(capsys, "info", path, "--json")
    info = json.loads(out)
    assert code == 0 and info["kind"] == "crowd" and info["flows"] == {"eastbound": 5, "westbound": 4} and info["walkers"] == 9
    code, out, _ = run(capsys, "animate", path, "--out", folder / "hall.gif", "--json")
    assert code == 0 and json.loads(out)["frames"] == 11
    for fmt, name in (("csv", "hall.csv"), ("trajnet", "hall.ndjson"), ("eth", "hall.txt")):
        assert run(capsys, "export", path, "--format", fmt, "--out", folder / name)[0] == 0


def test_the_csv_export_reads_back_through_sfmnn_predicts_reader(hall_crowd):
    folder, path = hall_crowd
    crowd = load_crowd(path)
    h = read_csv(folder / "hall.csv", history=None)
    assert h.ids.tolist() == [str(i) for i in range(9)]
    assert np.allclose(h.times[0], np.arange(11) * 0.1, atol=1e-9)
    here = np.isfinite(h.positions).all(-1)
    assert np.abs(h.positions - np.swapaxes(crowd.positions, 0, 1))[here].max() <= 5e-7  # written to the micrometre
    assert (here == np.isfinite(np.swapaxes(crowd.positions, 0, 1)).all(-1)).all()


def test_the_trajnet_and_eth_exports_read_back_through_sfmnns_readers(hall_crowd):
    folder, path = hall_crowd
    crowd = load_crowd(path)
    scenes = read_ndjson(folder / "hall.ndjson")
    assert [s.primary for s in scenes] == list(range(9)) and scenes[0].fps == pytest.approx(10.0)
    s = scenes[4]
    assert np.abs(s.positions[:, 0] - crowd.positions[s.frames, 4]).max() <= 5e-7
    rows = read_benchmark(folder / "hall.txt")
    assert np.abs(rows.position - crowd.positions[rows.frame, rows.ped]).max() <= 5e-7
    assert len(rows.frame) == np.isfinite(crowd.positions[..., 0]).sum()


def test_to_dataframe_and_to_pedpy(hall_crowd):
    pytest.importorskip("pedpy")
    crowd = load_crowd(hall_crowd[1])
    df = crowd.to_dataframe()
    assert list(df.columns) == ["id", "frame", "t", "x", "y", "flow"] and len(df) == np.isfinite(crowd.positions[..., 0]).sum()
    traj = crowd.to_pedpy()
    assert traj.frame_rate == pytest.approx(10.0)
    assert np.allclose(traj.data.sort_values(["frame", "id"])[["x", "y"]].to_numpy(), df[["x", "y"]].to_numpy())
    import pedpy

    from sfmnn.data.crowd_tracks import walkable_area

    assert walkable_area(crowd).polygon.area == pytest.approx(12 * 6 - 1)  # the hall less the pillar
    speed = pedpy.compute_individual_speed(traj_data=traj, frame_step=2)  # the docs' example
    assert len(speed) > 0 and (speed["speed"] < 3.0).all()


def test_a_toml_scene_is_the_json_one(tmp_path):
    (tmp_path / "a.json").write_text(json.dumps(HALL))
    (tmp_path / "b.toml").write_text(TOML)
    a, b = read_scene(tmp_path / "a.json"), read_scene(tmp_path / "b.toml")
    assert np.array_equal(a.walls, b.walls) and a.counts == b.counts == (5, 4)
    cfg = CrowdConfig(peds=9, seed=5)
    assert all(np.array_equal(x, y) for x, y in zip(draw_crowd(a, cfg).values(), draw_crowd(b, cfg).values()))


def _bad(tmp_path, capsys, change, *extra):
    doc = json.loads(json.dumps(HALL))
    change(doc)
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    code, out, err = run(capsys, "simulate", "crowd", "--scene", tmp_path / "bad.json", "--out", tmp_path / "c.safetensors", *extra)
    assert code == 1 and not (tmp_path / "c.safetensors").exists() and err.count("\n") == 1
    return err


def test_bad_scenes_are_refused_in_one_line_naming_the_element(tmp_path, capsys):
    def bowtie(doc):
        doc["flows"][1]["spawn"]["polygon"] = [[9, 0.5], [11.5, 5.5], [11.5, 0.5], [9, 5.5]]
    assert "flow 'westbound': its spawn area 'east side' is not a valid polygon: self-intersecting at (10.25, 3)" in _bad(tmp_path, capsys, bowtie)

    def outside(doc):
        doc["flows"][0]["spawn"]["polygon"] = [[-2, 0.5], [3, 0.5], [3, 5.5], [-2, 5.5]]
    assert "flow 'eastbound': its spawn area 'west side' lies (partly) outside the walkable area" in _bad(tmp_path, capsys, outside)

    def walled_off(doc):  # a wall across the hall, with a 0.3 m slit: no body passes
        doc["walls"] = [[[7, 0], [7, 2.85]], [[7, 3.15], [7, 6]]]
    err = _bad(tmp_path, capsys, walled_off)
    assert "flow 'eastbound': nobody can reach its goal 'east exit' from its spawn area 'west side'" in err

    def crowded(doc):
        doc["flows"][0]["count"] = 500
    err = _bad(tmp_path, capsys, crowded)
    assert "flow 'eastbound': 500 walkers do not fit the 10 start places of its start area 'west side'" in err
    assert "enlarge the spawn area or lower its count" in err
    assert "drop --peds" in _bad(tmp_path, capsys, lambda doc: None, "--peds", "9")


def test_more_walkers_than_fit_a_built_in_layout_names_the_most_and_the_size_that_makes_room(tmp_path, capsys):
    code, _, err = run(capsys, "simulate", "crowd", "--layout", "corridor", "--peds", "300", "--out", tmp_path / "c.safetensors")
    assert code == 1 and err.count("\n") == 1
    assert "at most 104 walkers fit" in err and "--size 1.6 makes room for 300" in err
    layout = make_layout("corridor", **layout_size("corridor", 1.6))
    assert layout.fit_problem(300) is None and make_layout("corridor", **layout_size("corridor", 1.5)).fit_problem(300) is not None
    for name, size in (("corridor", {"length": 40.0, "width": 6.0}), ("crossing", {"arm": 22.0, "width": 6.0}), ("bottleneck", {"room": 15.0}),
                       ("plaza", {"side": 20.0})):
        walkers = draw_crowd(make_layout(name, **size), CrowdConfig(peds=300, seed=0))  # 300 distinct start sites
        assert len(np.unique(walkers["start"], axis=0)) == 300
    assert layout_size("crossing", width=6.0, length=20.0) == {"arm": 20.0, "width": 6.0}


def test_the_crossing_holds_100_walkers_at_every_seed():
    layout = make_layout("crossing")
    for seed in range(5):
        assert np.bincount(draw_crowd(layout, CrowdConfig(peds=100, seed=seed))["flow"]).tolist() == [50, 50]


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_a_built_in_layout_as_a_scene_document_is_the_same_layout(name):
    layout = make_layout(name)
    again = scene_layout(json.loads(json.dumps(scene_document(layout))))
    assert np.array_equal(again.walls, layout.walls) and again.name == name and again.size == layout.size
    cfg = CrowdConfig(peds=40, seed=2)
    a, b = draw_crowd(layout, cfg), draw_crowd(again, cfg)
    assert all(np.array_equal(a[k], b[k]) for k in a)  # the same start places and goals from the same draws


def test_a_version_1_crowd_file_still_loads(hall_crowd, tmp_path):
    crowd = load_crowd(hall_crowd[1])
    tensors, meta = files.load(hall_crowd[1], "crowd", 2)
    meta = {k: v for k, v in meta.items() if k != "scene"} | {"layout": "corridor", "size": {"length": 12.0}}
    files.save(tmp_path / "old.safetensors", tensors, "crowd", 1, meta)
    old = load_crowd(tmp_path / "old.safetensors")
    assert old.layout.name == "corridor" and np.array_equal(old.layout.walls, make_layout("corridor", length=12.0).walls)
    assert np.array_equal(old.positions, crowd.positions, equal_nan=True)


def test_a_scene_refuses_unknown_keys_and_mixed_counts():
    with pytest.raises(InputError, match="unknown key 'waypoint'"):
        scene_layout(HALL | {"waypoint": []}, "hall.json")
    doc = json.loads(json.dumps(HALL))
    del doc["flows"][1]["count"]
    with pytest.raises(InputError, match='give every flow a "count" or none'):
        scene_layout(doc, "hall.json")


def test_a_custom_layout_built_in_python_is_described_and_animated_again(tmp_path, capsys):
    from sfmnn.data.crowd import Crowd
    from sfmnn.world.crowds import CrowdLayout, Flow
    from sfmnn.world.scenes import Area, polyline_segments

    walls = polyline_segments(((0, 0), (10, 0), (10, 5), (0, 5), (0, 0)), ((4, 2), (6, 2), (6, 3), (4, 3), (4, 2)))
    layout = CrowdLayout("hall_with_pillar", walls, (Flow(Area("west", (0, 0), (3, 5)), Area("east", (8, 1), (10, 4))),))
    t, n = 4, 3
    p = np.stack([np.stack([np.full(n, 1.0 + k), np.arange(n) + 1.0], -1) for k in range(t)]).astype(np.float32)
    crowd = Crowd(layout, p, np.ones_like(p), np.zeros(n, np.int32), np.full((n, 2), 9.0, np.float32),
                  *(np.full(n, v, np.float32) for v in (1.3, 0.5, 70.0, 0.3)), dt=0.1, config={"seed": 0})
    path = crowd.save(tmp_path / "c.safetensors")
    again = load_crowd(path)
    assert again.layout.name == "hall_with_pillar" and np.array_equal(again.layout.walls, walls)
    assert run(capsys, "info", path)[0] == 0
    assert run(capsys, "animate", path, "--out", tmp_path / "c.gif")[0] == 0


def test_the_docs_example_scene_is_a_valid_scene():
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "simulator.md").read_text()
    (block,) = [b for b in re.findall(r"```json\n(.*?)```", text, re.S) if "hall_with_pillar" in b]
    from sfmnn.world.crowd_scene import check_layout

    layout = scene_layout(json.loads(block), "docs/simulator.md")
    check_layout(layout, "docs/simulator.md")
    assert layout.counts == (30, 30) and len(layout.walls) == 8
