"""The site model (sfmnn.predict.site) and its destinations as goal hypotheses (Predictor.predict(site=),
sfmnn.predict.site_goals), the causal online protocol's destinations (sfmnn.experiments.online)."""

import json
from pathlib import Path

import numpy as np
import pytest

import sfmnn
from sfmnn.data.eth_ucy import Track
from sfmnn.data.simulate import SimConfig, simulate
from sfmnn.errors import DataFileError, InputError
from sfmnn.experiments.online import causal_destinations, ring_destinations
from sfmnn.predict.predictor import Predictor, pretrained_path
from sfmnn.predict.site import Destinations, Site, SiteConfig
from sfmnn.predict.site_goals import goal_rollout


@pytest.fixture(scope="module")
def predictor():
    return Predictor.from_pretrained("net1")


def straight(start, velocity, n=30, dt=0.1):
    """A walker at constant velocity: times (n,) s, positions (n, 2) m."""
    t = np.arange(n) * dt
    return t, np.asarray(start, float) + t[:, None] * np.asarray(velocity, float)


def two_door_site(**settings) -> Site:
    """Five walkers each to (10, 0) from (4, 0) and to (0, 10) from (0, 4): four destinations of count 5."""
    site = Site(min_count=1, **settings)
    for i in range(5):
        site.add_track(*straight([4.0, 0.1 * i], [1.2, 0.0], 51))
        site.add_track(*straight([0.1 * i, 4.0], [0.0, 1.2], 51))
    return site


def test_destinations_are_the_clustered_ends_and_starts_with_their_counts_and_spread():
    d = two_door_site().destinations()
    assert d.points.shape == (4, 2) and np.allclose(d.counts, 5.0)
    expect = {(10.0, 0.2), (4.0, 0.2), (0.2, 10.0), (0.2, 4.0)}  # ends at 4 + 1.2 * 5 s, spread 0..0.4 across
    assert {tuple(np.round(p, 6)) for p in d.points} == expect
    # the points' std across (0, 0.1, .. 0.4: 0.1414 m) pooled with one prior point at 1 m: sqrt((5 * 0.02 + 1) / 6)
    assert np.allclose(d.spread, np.sqrt((5 * 0.02 + 1.0) / 6))
    assert np.allclose(d.centre_sd, d.spread / np.sqrt(6))


def test_short_travels_teach_nothing_and_counts_decay_on_the_time_scale():
    site = Site(min_count=0.0, time_scale=100.0)
    assert not site.add_track(*straight([0, 0], [0.1, 0], 10))  # 0.09 m: a standing walker
    assert site.add_track(*straight([0, 0], [1.0, 0], 31))  # ends at 3.0 s
    assert np.allclose(site.destinations(at=103.0).counts, np.exp(-1.0))  # 100 s later: e^-1 of one point each
    assert Site(min_count=2).destinations().points.shape == (0, 2)


def test_save_load_round_trip_and_refusals(tmp_path):
    site = two_door_site(time_scale=float("inf"))
    path = site.save(tmp_path / "site.sfmnn")
    back = sfmnn.Site.load(path)
    a, b = site.destinations(), back.destinations()
    assert all(np.array_equal(x, y) for x, y in zip(a, b)) and back.config == site.config and back.tracks == 10
    assert np.array_equal(back.area, site.area) and back.source == str(path)
    blob = bytearray(path.read_bytes())
    blob[-3] ^= 0xFF  # a tensor byte changed
    (tmp_path / "bad.sfmnn").write_bytes(bytes(blob))
    with pytest.raises(DataFileError, match="bad.sfmnn.*checksum"):
        Site.load(tmp_path / "bad.sfmnn")
    with pytest.raises(DataFileError, match="'model' file, not a site"):  # another sfmnn file
        Site.load(pretrained_path("net1"))


def test_a_site_from_another_place_is_refused_naming_its_file(tmp_path, predictor):
    path = two_door_site().save(tmp_path / "hall.sfmnn")
    site = Site.load(path)
    far = straight([1000.0, 1000.0], [1.0, 0.0])[1][None]
    with pytest.raises(InputError, match="hall.sfmnn.*no overlap"):
        predictor.predict(far, dt=0.1, site=site)
    predictor.predict(far - 1000.0, dt=0.1, site=site)  # the same walker in the site's coordinates is fine


def test_no_known_goal_is_predicted_as_today(predictor):
    """A walker heading nowhere known (the destinations behind it), and any walker at a site that knows
    no destination, gets today's path; the site's walker heading to a door gets that door."""
    site = two_door_site()
    away = straight([-3.0, -3.0], [-0.8, -0.8])[1]  # walks away from every destination (all more than 120 deg off its heading)
    toward = straight([2.0, 0.1], [1.2, 0.0])[1]  # walks to (10, 0.2) (and (4, 0.2), closer than min_distance at the end)
    pos = np.stack([away, toward])
    today = predictor.predict(pos, dt=0.1)
    pred = predictor.predict(pos, dt=0.1, site=site)
    assert np.abs(pred.positions[0] - today.positions[0]).max() < 1e-6
    assert pred.goal_probs[0, -1] == 1.0 and np.array_equal(pred.goal_paths[:, -1], today.positions)
    assert pred.goal_probs.shape == (2, 5) and pred.goal_paths.shape == (2, 5, 48, 2) and np.allclose(pred.goal_probs.sum(1), 1)
    door = int(np.argmin(np.hypot(*(site.destinations().points - [10.0, 0.2]).T)))
    assert pred.goal_probs[1, door] > 0.5 and pred.goal_probs[1, door] == pred.goal_probs[1, :-1].max()
    blend = np.einsum("k,khc->hc", pred.goal_probs[1], pred.goal_paths[1])
    assert np.allclose(pred.positions[1], blend)
    assert pred.covariance.shape == (2, 48, 2, 2) and pred.goal_covariance.shape == (2, 5, 48, 2, 2)
    empty = predictor.predict(pos, dt=0.1, site=Site())
    assert np.array_equal(empty.positions, today.positions) and empty.goal_probs.shape == (2, 1)


def test_a_goal_straight_ahead_is_walked_to_at_the_observed_speed():
    """With the goal along the velocity the heading has nothing to relax: a straight line at |v0|,
    until within `arrive` of the goal, where the walker stops."""
    paths = np.asarray(goal_rollout(np.array([[1.5, 0.0]], np.float32), np.array([[[6.0, 0.0]]], np.float32), 48, 0.1, 2.0, 0.5))
    walk = 0.15 * np.arange(1, 49)
    arrived = np.flatnonzero(walk > 5.5 + 1e-6)[0]  # the first position within 0.5 m of the goal: 5.55 m, then it stands
    assert np.allclose(paths[: arrived + 1, 0, 0], walk[: arrived + 1], atol=1e-5) and np.abs(paths[:, 1]).max() == 0.0
    assert np.allclose(paths[arrived:, 0, 0], walk[arrived], atol=1e-5)


def tracks_of(runs) -> list:
    """A Dataset's runs as eth_ucy Tracks (frame = step index)."""
    return [Track("sim", i, np.arange(int(n)), p[: int(n)]) for i, (p, n) in enumerate(zip(runs.positions, runs.length))]


@pytest.mark.parametrize("scene_name", ["cross", "hallway"])
def test_known_destinations_are_recovered_from_simulated_tracks(scene_name):
    scene = sfmnn.make_scene(scene_name)
    runs = simulate(scene, SimConfig(sims=40, seed=3, initial="walking", duration=15.0))
    site = Site(radius=2.5, min_count=3)
    for p, n in zip(runs.positions, runs.length):
        site.add_track(np.arange(int(n)) * 0.1, p[: int(n)])
    found = site.destinations().points
    used = {int(a) for a in np.concatenate([runs.goal_area, [scene.areas.index(a) for a in scene.areas if scene.areas.index(a) in scene.starts]])}
    for k in used:  # every area walkers went to or came from, within the goal radius plus a start margin
        assert np.hypot(*(found - scene.areas[k].centroid).T).min() < 1.5, scene.areas[k].name
    assert len(found) <= len(scene.areas) + 2  # and few others (runs stopped short in a corner)


def test_causal_destinations_ignore_tracks_that_end_later():
    """A window's destinations (hence its answer) are unchanged when tracks ending at or after its last
    observation are added; a track that ended before it counts."""
    rng = np.random.default_rng(0)
    tracks = [Track("f", i, 10 * np.arange(i * 5, i * 5 + 30), np.cumsum(rng.normal(0.3, 0.1, (30, 2)), 0) + [i, 0]) for i in range(8)]
    frames = np.array([300, 400, 600, 700])
    cfg = SiteConfig(min_count=0.5)  # one point, decayed a little: counts
    before = causal_destinations(tracks, frames, cfg)
    later = [Track("f", 100 + i, 10 * np.arange(70, 100), rng.normal(0, 5, (30, 2))) for i in range(3)]  # end at frame 990
    after = causal_destinations(tracks + later, frames, cfg)
    assert np.array_equal(before[0], after[0]) and np.array_equal(before[1], after[1])
    ends = np.array([t.frame[-1] for t in tracks])
    assert np.array_equal((before[1] > 0).any(axis=1), [(ends < f).any() for f in frames])


def test_ring_control_places_its_goals_around_each_walker():
    obs = np.stack([straight([5, 5], [1, 1], 8, 0.4)[1]])
    points, counts = ring_destinations(obs, 4, 8.0)
    assert np.allclose(np.hypot(*(points[0] - obs[0, -1]).T), 8.0) and np.allclose(counts, 1)
    assert np.allclose(points[0, 0] - obs[0, -1], 8.0 * np.array([1, 1]) / np.sqrt(2))


def test_the_stream_feeds_the_site_when_a_track_ends(predictor):
    site = Site(min_count=1)
    stream = predictor.stream(site=site, max_gap=1.0)
    for k in range(40):  # track "a" walks 4 m along x in 4 s, then leaves; "b" stays
        ids, pos = (["a", "b"], [[0.1 * k, 0.0], [0.0, 5.0]]) if k < 40 else (["b"], [[0.0, 5.0]])
        stream.update(0.1 * k, ids, pos)
    assert site.tracks == 0
    for k in range(40, 60):
        stream.update(0.1 * k, ["b"], [[0.0, 5.0]])
    assert site.tracks == 1 and {tuple(np.round(p, 6)) for p in site.destinations().points} == {(0.0, 0.0), (3.9, 0.0)}
    assert stream.predict().goal_probs.shape == (1, 3)  # b: the two destinations and "no known goal"
    d = site.destinations_for([[2.0, 0.0]], [[1.0, 0.0]])  # someone where a walked, heading its way: a's end
    end = int(np.argmax(d.points[0, :, 0]))
    assert d.counts[0, end] >= 3.0 and d.counts[0, 1 - end] == 0.5  # three of a's cells around it; the other: the prior's half


def test_destinations_per_pedestrian_are_checked(predictor):
    pos = np.stack([straight([0, 0], [1, 0])[1]])
    with pytest.raises(InputError, match="site destinations must be points"):
        predictor.predict(pos, dt=0.1, site=Destinations(np.zeros((2, 3, 2)), np.ones((2, 3)), None, None))


def test_site_learn_and_predict_with_it_from_the_command_line(tmp_path, capsys):
    from sfmnn.cli import main

    rows = ["t,id,x,y"]
    for i in range(4):  # four walkers from (0, 2i) to (6, 2i) in 5 s, one after the other
        rows += [f"{10 * i + 0.5 * k:.1f},w{i},{0.6 * k:.1f},{0.1 * i}" for k in range(11)]
    rows += [f"{40 + 0.1 * k:.1f},now,{0.12 * k:.2f},0.0" for k in range(30)]  # the one predicted, walking to x = 6
    tracks = tmp_path / "tracks.csv"
    tracks.write_text("\n".join(rows) + "\n")
    assert main(["site", "learn", "--input", str(tracks), "--out", str(tmp_path / "s.sfmnn"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["tracks"] == 5 and out["learned"] == 5 and len(out["destinations"]) == 2  # x = 0 and x = 6 (the last one's start: 0)
    assert sorted(round(d["x"], 1) for d in out["destinations"]) == [0.0, 6.0]
    assert main(["predict", "--input", str(tracks), "--site", str(tmp_path / "s.sfmnn"), "--out", str(tmp_path / "p.json"), "--quiet"]) == 0
    assert main(["site", "learn", "--input", str(tmp_path / "nope.csv"), "--out", str(tmp_path / "x.sfmnn")]) != 0
    assert "nope.csv" in capsys.readouterr().err


def test_flows_give_each_walker_the_destinations_of_those_who_passed_its_way():
    """Walkers crossing the middle eastward went to the east door, northward to the north door: a walker
    there heading east gets the east door's count, one heading north the north door's (plus the
    flow prior spread as the global counts), one heading west the east walkers' start (walked backwards)."""
    site = Site(min_count=1, flow_prior=1.0, flow_cell=1.0, use_starts=True)
    for i in range(3):
        site.add_track(*straight([-5.0, 0.1 * i], [1.0, 0.0], 101))  # (-5, y) -> (5, y)
    for i in range(2):
        site.add_track(*straight([0.1 * i, -5.0], [0.0, 1.0], 101))  # (x, -5) -> (x, 5)
    d = site.destinations_for([[0.2, 0.2], [0.2, 0.2], [0.2, 0.2]], [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
    near = lambda x, y: int(np.argmin(np.hypot(*(d.points[0] - [x, y]).T)))  # noqa: E731
    east, north, west = near(5, 0.1), near(0.05, 5), near(-5, 0.1)
    share = d.counts.copy()
    prior = 1.0 * site.destinations().counts / site.destinations().counts.sum()
    # each track counts once in each cell it crossed; the nine cells around the walker hold three of its row or column
    assert np.allclose(share[0, east] - prior[east], 3 * 3) and np.allclose(share[1, north] - prior[north], 2 * 3)
    assert np.allclose(share[2, west] - prior[west], 3 * 3) and np.allclose(share[0, north], prior[north])


def test_online_protocol_from_the_command_line(tmp_path, capsys):
    """sfmnn evaluate eth-ucy --protocol sgan-online on a small folder in the ETH/UCY layout: six walkers
    per scene crossing from x = 0 to x = 12 m one after the other; each window's count and columns."""
    from sfmnn.cli import main
    from sfmnn.data.eth_ucy import SCENES

    for scene in SCENES:
        folder = tmp_path / scene / "test"
        folder.mkdir(parents=True)
        rows = [f"{10 * (12 * i + k)}\t{i}\t{0.5 * k:.2f}\t{0.3 * i + 0.01 * k:.2f}" for i in range(6) for k in range(25)]
        (folder / f"{scene}.txt").write_text("\n".join(rows) + "\n")
    assert main(["evaluate", "eth-ucy", "--data-dir", str(tmp_path), "--protocol", "sgan-online", "--no-modes", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["protocol"] == "sgan-online" and result["windows"] == "sgan"
    row = result["scenes"]["eth"]
    assert set(row) == {"CV", "SFM-NN", "SFM-NN site", "SFM-NN site@3", "SFM-NN ring", "SFM-NN ring@3"}
    assert all(v["n"] == 6 * (25 - 20 + 1) for v in row.values())  # sgan windows: 8 observed + 12 future steps
    assert row["CV"]["ade"] < 1e-9  # straight walkers: CV is exact
    assert len(result["quarters"]["eth"]) == 4 and sum(result["quarter_windows"]["eth"]) == 36
    assert main(["evaluate", "eth-ucy", "--data-dir", str(tmp_path), "--protocol", "sgan", "--still-speed", "0.05"]) != 0
    assert "--still-speed is for the online protocols" in capsys.readouterr().err


def door_file(path, walkers: int = 12, late_stranger: bool = False):
    """A TrajNet++ file (2.5 fps): walkers one after the other from (0, y) to a door at (8, 0) at 0.48 m
    per frame, stopping there for 5 frames before they leave; one scene per walker (its first 20 frames).
    late_stranger: someone far off, seen only in the last scene's future frames, whose track ends after
    every observation."""
    from sfmnn.data.trajnet import write_ndjson

    door, tracks, scenes = np.array([8.0, 0.0]), [], []
    for k in range(walkers):
        start = np.array([0.0, 0.4 * (k % 5) - 0.8])
        reach = int(np.ceil(np.linalg.norm(door - start) / 0.48))
        for i in range(reach + 5):
            x, y = start + min(i / reach, 1.0) * (door - start)
            tracks.append((30 * k + i, k, x, y))
        scenes.append({"id": k, "p": k, "s": 30 * k, "e": 30 * k + 19, "fps": 2.5})
    if late_stranger:
        last = 30 * (walkers - 1)
        tracks += [(f, 99, -30.0 + 0.4 * (f - last), 30.0) for f in range(last + 8, last + 40)]
    return write_ndjson(path, scenes, tracks)


def test_trajnet_online_learns_the_door_causally(tmp_path, capsys):
    """sfmnn evaluate trajnet --online: walkers who stop at a door. Once earlier walkers have ended there,
    the site's door stops the prediction where CV walks on; the first walker has no destination (the site
    column is today's, SFM-NN); a track ending after every scene changes nothing (causal)."""
    from sfmnn.cli import main
    from sfmnn.data.trajnet import read_trajnet, read_trajnet_rows
    from sfmnn.experiments.online import evaluate_online_trajnet, markdown_online

    predictor = Predictor.from_pretrained("net1")
    path = door_file(tmp_path / "door.ndjson")
    files, rows = read_trajnet(path), read_trajnet_rows(path)
    result = evaluate_online_trajnet(files, rows, predictor)
    row = result["scenes"]["door.ndjson"]
    assert result["protocol"] == "trajnet-online" and result["dt_s"] == {"door.ndjson": 0.4} and row["CV"]["n"] == 12
    assert row["SFM-NN site"]["fde"] < 0.6 * row["CV"]["fde"] and row["SFM-NN site"]["ade"] < row["CV"]["ade"]
    gains = result["quarters"]["door.ndjson"]  # the first quarter's walkers meet a site that knows little or nothing
    assert result["quarter_windows"]["door.ndjson"] == [3, 3, 3, 3] and min(gains[1:]) > 0.1 and gains[0] < min(gains[1:])
    first = evaluate_online_trajnet({"one": files["door.ndjson"][:1]}, {"one": rows["door.ndjson"]}, predictor)["scenes"]["one"]
    assert first["SFM-NN site"] == first["SFM-NN"]
    path = door_file(tmp_path / "door.ndjson", late_stranger=True)
    stranger = evaluate_online_trajnet(read_trajnet(path), read_trajnet_rows(path), predictor)
    assert stranger["scenes"] == result["scenes"]
    assert main(["evaluate", "trajnet", "--online", "--data", str(tmp_path / "door.ndjson"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["scenes"] == json.loads(json.dumps(result["scenes"]))
    table = markdown_online(result)  # both tables name their rows' kind: files here
    assert "| File | n | CV |" in table and "| File | Q1 | Q2 | Q3 | Q4 |" in table and "| door.ndjson | 12 |" in table
    assert main(["evaluate", "trajnet", "--protocol", "online", "--data", str(tmp_path / "door.ndjson")]) == 1
    assert "TrajNet++ files take --online" in capsys.readouterr().err
    assert main(["evaluate", "eth-ucy", "--online"]) == 1
    assert "--online is for sfmnn evaluate trajnet" in capsys.readouterr().err


DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "eth_ucy"


@pytest.mark.skipif(not DATA.is_dir(), reason="needs ../shared/data/eth_ucy")
def test_trajnet_online_on_a_converted_recording_is_the_eth_ucy_online_protocol(tmp_path):
    """ETH's test recording converted to TrajNet++ (one scene per full window) and replayed by the TrajNet++
    online protocol scores as the ETH/UCY sgan-online protocol: the same windows, and the destinations of
    the same tracks (up to the file's rounding of positions)."""
    from sfmnn.data.trajnet import eth_ucy_to_ndjson, read_trajnet, read_trajnet_rows
    from sfmnn.experiments.online import evaluate_online, evaluate_online_trajnet

    predictor = Predictor.from_pretrained("net1")
    path = eth_ucy_to_ndjson(DATA, "eth", "test", tmp_path / "eth.ndjson")
    ours = evaluate_online_trajnet(read_trajnet(path), read_trajnet_rows(path), predictor)["scenes"]["eth.ndjson"]
    theirs = evaluate_online(DATA, predictor, "sgan-online", scenes=("eth",))["scenes"]["eth"]
    assert set(ours) == set(theirs)
    for column, scores in theirs.items():
        assert ours[column]["n"] == scores["n"]
        for metric in ("ade", "fde"):
            assert ours[column][metric] == pytest.approx(scores[metric], abs=1e-4), (column, metric)
