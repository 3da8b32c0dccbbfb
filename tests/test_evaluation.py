"""The evaluators as a public API (sfmnn.evaluate_eth_ucy, sfmnn.evaluate_trajnet; docs/evaluation.md):
what their results say about units and windows, the one-line errors for a method that answers wrong,
the progress bar on stderr, and the docs' damped constant velocity example, run as written."""

import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from fixtures.synthetic_eth_ucy import SCENES, write_eth_ucy

import sfmnn
from sfmnn.cli import main
from sfmnn.data.eth_ucy import scene_windows
from sfmnn.data.trajnet import write_ndjson
from sfmnn.errors import InputError
from sfmnn.experiments.baselines import constant_velocity
from sfmnn.predict.predictor import pretrained_path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / ".." / "shared" / "data" / "eth_ucy"
LENGTHS = {s: [25, 21] for s in SCENES}  # schoeller: 16 + 12 windows a scene
SPEED = 0.5  # m per 0.4 s step: 1.25 m/s along x


def cv(observed, dt, scene):
    return constant_velocity(observed, dt)


@pytest.fixture
def straight(tmp_path):
    """A data folder whose walkers go straight at 1.25 m/s: constant velocity is exact there."""
    return write_eth_ucy(tmp_path / "eth_ucy", LENGTHS, speed=SPEED, splits=("test",))


def _trajnet_file(path, fps=2.5):
    tracks = [(f, p, SPEED * f * (1 if p == 1 else -1), 0.5 * p) for f in range(21) for p in (1, 2)]
    return write_ndjson(path, [{"id": 0, "p": 1, "s": 0, "e": 20, "fps": fps}, {"id": 1, "p": 2, "s": 0, "e": 20, "fps": fps}], tracks)


def test_eth_ucy_result_says_its_units_time_step_horizon_and_protocol(straight):
    result = sfmnn.evaluate_eth_ucy(straight, {"CV here": cv}, shipped=(), protocol="sgan", eth_true_time=True)
    meta = {k: result[k] for k in ("protocol", "units", "observed_steps", "horizon_steps", "dt_s", "horizon_s", "eth_true_time")}
    assert meta == {"protocol": "sgan", "units": {"length": "m", "time": "s"}, "observed_steps": 8, "horizon_steps": 12,
                    "dt_s": {"eth": 0.4 * 10 / 6, "hotel": 0.4, "univ": 0.4, "zara1": 0.4, "zara2": 0.4},
                    "horizon_s": {"eth": 8.0, "hotel": 4.8, "univ": 4.8, "zara1": 4.8, "zara2": 4.8}, "eth_true_time": True}
    assert result["average"]["CV here"] == {"ade": 0.0, "fde": 0.0}  # straight walkers: exact
    one = sfmnn.evaluate_eth_ucy(straight, {"CV here": cv}, shipped="CA", scenes="hotel")  # one name as a string
    assert list(one["average"]) == ["CA", "CV here"] and list(one["scenes"]) == ["hotel"]
    assert {s: r["CV here"]["n"] for s, r in result["scenes"].items()} == {s: 6 + 2 for s in SCENES}  # sgan: full futures


def test_trajnet_result_says_its_units_time_step_horizon_and_protocol(tmp_path):
    _trajnet_file(tmp_path / "a.ndjson")
    _trajnet_file(tmp_path / "b.ndjson", fps=5.0)
    result = sfmnn.evaluate_trajnet(tmp_path, {"CV here": cv}, shipped=())
    meta = {k: result[k] for k in ("protocol", "units", "observed_steps", "horizon_steps", "dt_s", "horizon_s")}
    assert meta == {"protocol": "trajnet++", "units": {"length": "m", "time": "s", "col_i": "%", "col_ii": "%"},
                    "observed_steps": 8, "horizon_steps": 12, "dt_s": {"a.ndjson": [0.4], "b.ndjson": [0.2]},
                    "horizon_s": {"a.ndjson": [4.8], "b.ndjson": [2.4]}}
    assert result["overall"]["CV here"]["n"] == 4 and result["overall"]["CV here"]["ade"] == pytest.approx(0.0, abs=1e-12)


def _shape_bug(observed, dt, scene):
    return constant_velocity(observed, dt)[:, :6]  # half the horizon


def _nan_bug(observed, dt, scene):
    out = constant_velocity(observed, dt)
    out[-1, 3] = np.nan
    return out


def _modes_bug(observed, dt, scene):
    paths = np.repeat(constant_velocity(observed, dt)[:, None], 2, axis=1)
    return paths, np.full((len(observed), 2), 0.6)  # probabilities summing to 1.2


@pytest.mark.parametrize("method, message", [
    (_shape_bug, r"^method 'mine' returned shape \(28, 6, 2\) on scene eth: expected \(28, 12, 2\) positions in m"),
    (_nan_bug, r"^method 'mine' returned NaN or infinite positions on scene eth \(in row 27 of 28\)$"),
    (_modes_bug, r"^method 'mine' returned probabilities that are not finite, non-negative and summing to 1 over the K modes on scene eth$"),
    (lambda observed, dt, scene: "far away", r"^method 'mine' returned something that is not numbers on scene eth"),
])
def test_a_method_answering_wrong_gets_one_line_naming_it(straight, method, message):
    with pytest.raises(InputError, match=message) as caught:
        sfmnn.evaluate_eth_ucy(straight, {"mine": method}, shipped=("CV",), scenes=("eth",))
    assert "\n" not in str(caught.value)


def test_trajnet_names_the_method_file_and_scene(tmp_path):
    path = _trajnet_file(tmp_path / "a.ndjson")
    with pytest.raises(InputError, match=r"^method 'mine' returned NaN or infinite positions on a.ndjson, scene 0 \(in row 1 of 2\)$"):
        sfmnn.evaluate_trajnet(path, {"mine": _nan_bug}, shipped=())


@pytest.mark.parametrize("kwargs, message", [
    ({"methods": {"mine": 3}}, r"method 'mine' is not a function"),
    ({"methods": [cv]}, r"methods must be a non-empty dict of name -> function\(observed, dt, scene\)"),
    ({"methods": {"CV": cv}}, r"method name 'CV' is a shipped column's"),
    ({"methods": None, "shipped": ()}, r"methods must be a non-empty dict"),
    ({"methods": {"mine": cv}, "shipped": ("LSTM",)}, r"unknown shipped column 'LSTM'; choose from CV, CA, SFM-NN net1$"),
    ({"methods": {"mine": cv}, "scenes": ("eth", "paris")}, r"scenes must be some of eth, hotel, univ, zara1, zara2, got 'paris'"),
    ({"methods": {"mine": cv}, "protocol": "online-ish"}, r"protocol must be one of schoeller, sgan"),
])
def test_bad_arguments_are_refused_before_any_data_is_read(tmp_path, kwargs, message):
    empty = tmp_path / "empty"  # no scene files: reading any would fail differently
    empty.mkdir()
    with pytest.raises(InputError, match=message):
        sfmnn.evaluate_eth_ucy(empty, **kwargs)


def test_evaluate_commands_draw_progress_on_stderr_and_keep_stdout_json(straight, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(sys.stdout, "isatty", lambda: True)  # a terminal: the bar is drawn
    net1 = str(pretrained_path("net1"))
    assert main(["evaluate", "eth-ucy", "--data-dir", str(straight), "--learned", "none", "--no-modes", "--model", net1, "--json"]) == 0
    out, err = capsys.readouterr()
    result = json.loads(out)  # stdout is the JSON alone
    assert result["units"] == {"length": "m", "time": "s"} and result["protocol"] == "schoeller" and result["horizon_steps"] == 12
    assert result["dt_s"] == dict.fromkeys(SCENES, 0.4) and result["horizon_s"] == dict.fromkeys(SCENES, 4.8)
    assert "evaluate eth-ucy (schoeller, 5 scenes)" in err and re.search(r"\b0/15\b", err)  # CV, CA, SFM-NN net1 on 5 scenes
    path = _trajnet_file(tmp_path / "t.ndjson")
    assert main(["evaluate", "trajnet", "--data", str(path), "--learned", "none", "--no-modes", "--model", net1, "--json"]) == 0
    out, err = capsys.readouterr()
    result = json.loads(out)
    assert (result["protocol"], result["dt_s"], result["horizon_s"]) == ("trajnet++", {"t.ndjson": [0.4]}, {"t.ndjson": [4.8]})
    assert "evaluate trajnet" in err and re.search(r"\b0/6\b", err)  # 3 columns x 2 scenes
    monkeypatch.setattr(sys.stdout, "isatty", lambda: False)  # piped: no bar
    assert main(["evaluate", "trajnet", "--data", str(path), "--learned", "none", "--no-modes", "--model", net1, "--json"]) == 0
    assert "evaluate trajnet" not in capsys.readouterr().err


def _example() -> str:
    (code,) = [b for b in re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "evaluation.md").read_text(), re.S) if "damped_cv" in b]
    return code


def _run_example(data, monkeypatch, tmp_path, capsys) -> dict:
    monkeypatch.setenv("SFMNN_DATA_DIR", str(data))
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(_example(), "docs/evaluation.md (damped CV)", "exec"), scope)
    scope["printed"] = capsys.readouterr().out
    return scope


def _damped_by_hand(data, scenes, tau=40.0) -> dict:
    """Each scene's damped-CV ADE and FDE from the windows themselves: p(t) = p0 + v tau (1 - exp(-t / tau))."""
    out = {}
    for scene in scenes:
        w = scene_windows(data, scene, "test")
        v = (w.observed[:, -1] - w.observed[:, -2]) / 0.4
        t = 0.4 * np.arange(1, 13)
        pred = w.observed[:, -1:] + (tau * (1 - np.exp(-t / tau)))[None, :, None] * v[:, None]
        err = np.where(w.mask, np.linalg.norm(pred - np.nan_to_num(w.future), axis=-1), np.nan)
        last = np.array([row[m][-1] for row, m in zip(err, w.mask)])
        out[scene] = (float(np.mean(np.nanmean(err, axis=1))), float(np.mean(last)))
    return out


def test_the_damped_cv_example_scores_beside_the_shipped_columns_on_straight_walkers(straight, monkeypatch, tmp_path, capsys):
    """Stand-alone: on straight walkers CV is exact and damped CV falls behind by v (t - tau (1 - exp(-t/tau)))."""
    scope = _run_example(straight, monkeypatch, tmp_path, capsys)
    result = scope["result"]
    assert list(result["average"]) == ["CV", "CA", "SFM-NN net1", "damped CV"]
    assert result["average"]["CV"]["ade"] == pytest.approx(0.0, abs=1e-9)
    t = 0.4 * np.arange(1, 13)
    lag = (SPEED / 0.4) * (t - 40.0 * (1 - np.exp(-t / 40.0)))  # m behind the walker at each step (tau 40 s)
    windows = [min(12, n - 8 - s) for n in LENGTHS["eth"] for s in range(n - 8 - 2 + 1)]  # steps scored per window
    ade, fde = np.mean([lag[:k].mean() for k in windows]), np.mean([lag[k - 1] for k in windows])
    assert result["average"]["damped CV"]["ade"] == pytest.approx(ade, rel=1e-9)
    assert result["average"]["damped CV"]["fde"] == pytest.approx(fde, rel=1e-9)
    assert f"damped CV: ADE {ade:.3f} m, FDE {fde:.3f} m" in scope["printed"]
    assert result["average"]["SFM-NN net1"]["ade"] < 0.05  # a steady walker stays steady


@pytest.mark.skipif(not DATA.is_dir(), reason=f"ETH/UCY data not found at {DATA}")
def test_the_damped_cv_example_on_eth_ucy_matches_its_numbers_by_hand(monkeypatch, tmp_path, capsys):
    scope = _run_example(DATA.resolve(), monkeypatch, tmp_path, capsys)
    result = scope["result"]
    by_hand = _damped_by_hand(DATA, list(result["scenes"]))
    for scene, (ade, fde) in by_hand.items():
        got = result["scenes"][scene]["damped CV"]
        assert (got["ade"], got["fde"]) == pytest.approx((ade, fde), rel=1e-9)
    avg = result["average"]
    assert avg["CV"]["ade"] == pytest.approx(0.398, abs=0.002) and avg["CV"]["fde"] == pytest.approx(0.831, abs=0.002)
    assert avg["damped CV"]["ade"] < avg["CV"]["ade"]  # real walkers slow down and turn: damping helps here (docs/evaluation.md)
    text = (ROOT / "docs" / "evaluation.md").read_text()
    printed = text[text.index("It prints"):].split("```\n")[1]  # the output the docs show
    assert scope["printed"] == printed
