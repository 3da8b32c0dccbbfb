"""`sfmnn animate`: crowd files, datasets and predictions become GIFs with one frame per shown step."""

import json

import numpy as np
import pytest
from PIL import Image

from sfmnn.cli import main
from sfmnn.data.crowd import CrowdConfig, simulate_crowd
from sfmnn.data.simulate import SimConfig, simulate
from sfmnn.world.crowds import make_layout
from sfmnn.world.scenes import make_scene


def _frames(path) -> int:
    with Image.open(path) as im:
        return im.n_frames


def test_a_crowd_a_dataset_and_sfmnn_predict_s_file_animate(tmp_path, capsys):
    crowd = simulate_crowd(make_layout("corridor", length=8.0), CrowdConfig(peds=12, seconds=1.9, seed=1)).save(tmp_path / "c.safetensors")
    assert main(["animate", str(crowd), "--out", str(tmp_path / "c.gif"), "--every", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["frames"] == 10 == _frames(tmp_path / "c.gif")  # 20 samples, every 2nd
    data = tmp_path / "d.safetensors"
    simulate(make_scene("cross"), SimConfig(sims=3, seed=2, duration=2.0)).save(data)
    assert main(["animate", str(data), "--out", str(tmp_path / "d.gif")]) == 0
    assert _frames(tmp_path / "d.gif") == 21
    history = tmp_path / "h.csv"
    history.write_text("id,t,x,y\n" + "".join(f"{i},{k * 0.4:.1f},{k * 0.5},{i}\n" for i in (1, 2) for k in range(8)))
    assert main(["predict", "--model", "modes-3", "--input", str(history), "--out", str(tmp_path / "p.json")]) == 0
    assert main(["animate", str(tmp_path / "p.json"), "--out", str(tmp_path / "p.gif")]) == 0
    assert _frames(tmp_path / "p.gif") == 48  # 4.8 s ahead at 0.1 s
    capsys.readouterr()


def test_a_prediction_file_animates_with_its_modes(tmp_path, capsys):
    t = np.arange(1, 13) * 0.4
    peds = [{"id": str(i), "status": "ok", "positions": [[float(x), float(i)] for x in t],
             "modes": [{"mode": 0, "prob": 0.7, "positions": [[float(x), float(i)] for x in t]},
                       {"mode": 1, "prob": 0.3, "positions": [[float(x), float(i) + 0.1 * x] for x in t]}]} for i in range(3)]
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"t0": 0.0, "times": t.tolist(), "pedestrians": peds}))
    assert main(["animate", str(path), "--out", str(tmp_path / "p.gif")]) == 0
    assert _frames(tmp_path / "p.gif") == 12
    path.write_text(json.dumps({"times": [0.4]}))
    assert main(["animate", str(path), "--out", str(tmp_path / "q.gif")]) == 1
    assert "not a prediction file" in capsys.readouterr().err


def test_bad_requests_leave_no_file(tmp_path, capsys):
    crowd = simulate_crowd(make_layout("plaza", side=5.0), CrowdConfig(peds=3, seconds=0.5)).save(tmp_path / "c.safetensors")
    assert main(["animate", str(crowd), "--out", str(tmp_path / "c.png")]) == 1
    assert ".gif or an .mp4" in capsys.readouterr().err
    assert main(["animate", str(tmp_path / "none.safetensors"), "--out", str(tmp_path / "x.gif")]) == 1
    assert "no such file" in capsys.readouterr().err
    (tmp_path / "junk.bin").write_bytes(b"12345")
    assert main(["animate", str(tmp_path / "junk.bin"), "--out", str(tmp_path / "x.gif")]) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.safetensors", "junk.bin"]


@pytest.mark.parametrize("every", [1, 3])
def test_frames_follow_every(tmp_path, every):
    from sfmnn.experiments.animation import Film, animate

    film = Film(np.cumsum(np.ones((7, 2, 2)) * 0.1, axis=0), 0.1, np.zeros((0, 2, 2)))
    assert _frames(animate(film, tmp_path / "f.gif", every=every)) == -(-7 // every)
