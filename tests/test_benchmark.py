"""The benchmark table: scoring, layout, cached baselines, and SFM-NN's acceptance on ETH/UCY."""

import json
from pathlib import Path

import numpy as np
import pytest
from fixtures.synthetic_eth_ucy import write_eth_ucy

from sfmnn.cli import main
from sfmnn.data.simulate import SimConfig
from sfmnn.experiments import table_methods
from sfmnn.experiments.baselines import constant_velocity
from sfmnn.experiments.benchmark import PAPER_TABLE, csv_table, evaluate_eth_ucy, markdown_table, sample_path
from sfmnn.experiments.learned_baselines import FitConfig
from sfmnn.learn.recipes import build

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "eth_ucy"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"ETH/UCY data not found at {DATA}")
CV_PAPER = {s: PAPER_TABLE["CV"][s] for s in ("eth", "hotel", "univ", "zara1", "zara2")}


def test_sample_path_interpolates_and_holds_the_end():
    path = np.arange(1, 6, dtype=float)[None, :, None] * np.array([1.0, 0.0])  # x = 1..5 at t = 0.1..0.5 s
    out = sample_path(path, 0.1, np.array([0.1, 0.25, 0.5, 0.9]))
    np.testing.assert_allclose(out[0, :, 0], [1.0, 2.5, 5.0, 5.0])


def test_average_is_the_plain_mean_of_the_five_scenes(tmp_path):
    """On straight tracks CV is exact, so CV shifted by c_s m scores ADE = FDE = c_s in scene s; scenes of
    1 to 17 windows must average to mean(c_s) (0.3 m), not the window-weighted mean (0.46 m)."""
    lengths = {"eth": [10], "hotel": [12, 11], "univ": [20, 15], "zara1": [26], "zara2": [13]}
    offset = {"eth": 0.1, "hotel": 0.2, "univ": 0.6, "zara1": 0.5, "zara2": 0.1}
    data = write_eth_ucy(tmp_path, lengths, splits=("test",))

    def shifted_cv(observed, dt, scene):
        return constant_velocity(observed, dt) + [offset[scene], 0.0]

    result = evaluate_eth_ucy(data, {"shifted": shifted_cv})
    windows = {s: sum(n - 9 for n in ns) for s, ns in lengths.items()}  # schoeller: >= 2 future steps
    assert {s: v["shifted"]["n"] for s, v in result["scenes"].items()} == windows == {
        "eth": 1, "hotel": 5, "univ": 17, "zara1": 17, "zara2": 4}
    for scene, c in offset.items():
        assert result["scenes"][scene]["shifted"]["ade"] == pytest.approx(c, abs=1e-9)
        assert result["scenes"][scene]["shifted"]["fde"] == pytest.approx(c, abs=1e-9)
    plain = sum(offset.values()) / 5
    weighted = sum(offset[s] * windows[s] for s in offset) / sum(windows.values())
    assert abs(plain - weighted) > 0.1
    assert result["average"]["shifted"]["ade"] == pytest.approx(plain, abs=1e-9)
    assert result["average"]["shifted"]["fde"] == pytest.approx(plain, abs=1e-9)


@needs_data
def test_truth_scores_zero_and_cv_matches_the_paper_in_every_cell():
    from sfmnn.data.eth_ucy import scene_windows

    future = {s: np.nan_to_num(scene_windows(DATA, s).future) for s in CV_PAPER}
    calls = []

    def truth_method(observed, dt, scene):
        calls.append(scene)
        return future[scene]

    cv = table_methods.table_methods(DATA, {}, table_methods.TableConfig(learned=()))["CV"]
    result = evaluate_eth_ucy(DATA, {"truth": truth_method, "CV": cv})
    assert calls == list(CV_PAPER)
    for scene, (ade, fde) in CV_PAPER.items():
        assert result["scenes"][scene]["truth"]["ade"] == 0.0
        assert abs(result["scenes"][scene]["CV"]["ade"] - ade) <= 0.02
        assert abs(result["scenes"][scene]["CV"]["fde"] - fde) <= 0.02
    assert abs(result["average"]["CV"]["ade"] - 0.39) <= 0.02 and abs(result["average"]["CV"]["fde"] - 0.83) <= 0.02
    md, csv = markdown_table(result), csv_table(result)
    assert "| ADE | Hotel |" in md and "CV (paper, quoted)" in md and md.index("| ADE |") < md.index("| FDE |")
    assert csv.count("\n") == 1 + 5 * 2 + 2


@needs_data
def test_default_sfmnn_comes_within_002_of_cv_and_paper_config_is_worse():
    models = {"default": build("net1"), "paper": build("net1-paper", epochs=60)}
    methods = table_methods.table_methods(DATA, models, table_methods.TableConfig(learned=()))
    avg = evaluate_eth_ucy(DATA, methods)["average"]
    assert abs(avg["default"]["ade"] - avg["CV"]["ade"]) <= 0.02
    assert abs(avg["default"]["fde"] - avg["CV"]["fde"]) <= 0.02
    assert avg["paper"]["ade"] > avg["default"]["ade"] + 0.02  # clean synthetic data transfers worse


@needs_data
def test_learned_baselines_are_cached_and_reused(tmp_path, monkeypatch):
    cfg = table_methods.TableConfig(learned=("synthetic",), fit=FitConfig(epochs=2), synthetic=SimConfig(sims=40, seed=0))
    first = table_methods.table_methods(DATA, {}, cfg, cache=tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ff_synthetic.safetensors", "lstm_synthetic.safetensors"]
    monkeypatch.setattr(table_methods, "fit", lambda *a, **k: pytest.fail("retrained instead of loading the cache"))
    again = table_methods.table_methods(DATA, {}, cfg, cache=tmp_path)
    obs = np.cumsum(np.full((3, 8, 2), 0.4), axis=1)
    np.testing.assert_array_equal(first["FF (synthetic)"](obs, 0.4, "eth"), again["FF (synthetic)"](obs, 0.4, "eth"))


@needs_data
def test_evaluate_command_json_and_files(tmp_path, capsys):
    from sfmnn.learn.model import save_model

    model = tmp_path / "tiny.safetensors"
    save_model(model, build("net1-paper", epochs=2))
    code = main(["evaluate", "eth-ucy", "--data-dir", str(DATA), "--model", str(model), "--learned", "none",
                 "--no-modes", "--out", str(tmp_path / "table"), "--json", "--protocol", "sgan"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["protocol"] == "sgan"
    assert set(out["scenes"]) == {"eth", "hotel", "univ", "zara1", "zara2"}
    for scene in out["scenes"].values():
        assert set(scene) == {"CV", "CA", "SFM-NN tiny"} and all({"ade", "fde", "n"} <= set(v) for v in scene.values())
    assert set(out["average"]) == {"CV", "CA", "SFM-NN tiny"}
    assert out["reference"]["table"]["CV"]["eth"] == [0.58, 1.15]
    assert sorted(p.name for p in (tmp_path / "table").iterdir()) == ["table_sgan.csv", "table_sgan.md"]


def test_evaluate_without_data_says_what_to_do(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("SFMNN_DATA_DIR", raising=False)
    code = main(["evaluate", "eth-ucy", "--learned", "none"])
    err = capsys.readouterr().err
    assert code == 1 and "SFMNN_DATA_DIR" in err and "sfmnn data download" in err and err.count("\n") == 1
