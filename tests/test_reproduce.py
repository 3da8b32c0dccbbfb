"""`sfmnn reproduce --quick`: every stage runs and the report links what it made."""

import json
import re
from functools import partial

import numpy as np
import pytest
from fixtures.synthetic_eth_ucy import SCENES, write_eth_ucy

from sfmnn.cli import main
from sfmnn.experiments import mode_methods, reproduce, table_methods
from sfmnn.experiments.learned_baselines import load_baseline


def test_quick_reproduction_writes_a_complete_report(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("SFMNN_DATA_DIR", raising=False)
    out = tmp_path / "r"
    assert main(["reproduce", "--out", str(out), "--quick", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    report = (out / "report.md").read_text()
    for section in ("## 1. Synthetic datasets", "## 2. Training", "## 3. What the weights mean", "## 4. Force validation",
                    "## 5. Multi-goal", "## 6. ETH/UCY benchmark", "## 7. Beyond the paper: a crowd"):
        assert section in report
    assert report.splitlines()[0] == ("# sfmnn reproduction of the paper: quick run (reduced datasets and epochs), "
                                      "synthetic sections only (Table I needs the ETH/UCY data: section 6)")
    section6 = report[report.index("## 6."):report.index("## 7.")]
    assert "Not run" not in report and "(full run)" not in report  # without data, section 6 says how to get it
    assert "```sh\nsfmnn data download eth-ucy DATA\n" f"sfmnn reproduce --out {out} --quick --data-dir DATA\n```" in section6
    assert "`sfmnn evaluate eth-ucy --data-dir DATA --paper-model models/net1-paper.safetensors" in section6
    # Net2's validation MSE explained by its own samples: the same MSE as training measured, most of it after waypoint switches
    net2 = summary["models"]["net2"]
    switches = net2["val_mse_at_switches"]
    assert switches["mse"] == pytest.approx(net2["val_mse"], rel=1e-4)
    assert switches["share_error"] > 2 * switches["share_samples"] and switches["mse_elsewhere"] < switches["mse"]
    assert (f"Why net2's validation MSE ({switches['mse']:.3g}) is {switches['mse'] / 1.2e-3:.1f} times the paper's 0.0012: "
            "the waypoint switches.") in report
    assert f"carry {100 * switches['share_error']:.0f}% of the squared error" in report
    assert "the first second (shaded) is the filter's warm-up: every goal keeps its prior, so the curves sit at chance, 1/K" in report
    tau = summary["models"]["net1"]["readout"]["tau"]
    assert "tau is the network's reading, not a walker's relaxation time." in report and f"net1 {tau:.3g} s here" in report
    assert "- net1: what a prediction feels is the acceleration along the motion (v_d(s) - s) / tau: 0.1->" in report
    for image in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report):
        assert (out / image).read_bytes()[:4] == (b"GIF8" if image.endswith(".gif") else b"\x89PNG")
    assert summary["crowd"]["peds"] == 60
    assert set(summary["models"]) == {"net1-paper", "net1", "net2-paper", "net2"}
    assert all((out / "models" / f"{name}.safetensors").exists() for name in summary["models"])
    assert summary["datasets"]["cross"]["sims"] == 300 and summary["table"] is None
    assert json.loads((out / "summary.json").read_text())["models"]["net1"]["command"].startswith("sfmnn train net1")


def test_a_wrong_data_folder_stops_reproduce_before_any_work(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["reproduce", "--out", str(out), "--quick", "--data-dir", str(tmp_path / "missing")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "missing (from --data-dir) not found" in err and not out.exists()


@pytest.mark.parametrize("quick, table, words", [
    (True, False, "quick run (reduced datasets and epochs), synthetic sections only (Table I needs the ETH/UCY data: section 6)"),
    (False, False, "full run (the paper's datasets and epochs), synthetic sections only (Table I needs the ETH/UCY data: section 6)"),
    (False, True, "full run (the paper's datasets and epochs), every section"),
])
def test_the_title_says_what_was_run(quick, table, words):
    assert reproduce.title(quick, table) == f"# sfmnn reproduction of the paper: {words}"


def test_the_open_loop_figure_marks_the_observed_second(models, monkeypatch, tmp_path):
    from sfmnn.data.simulate import SimConfig, simulate
    from sfmnn.experiments import plots
    from sfmnn.learn.features import WINDOW
    from sfmnn.world.scenes import make_scene

    data = simulate(make_scene("cross"), SimConfig(sims=6, seed=1))
    figures = []
    monkeypatch.setattr(plots, "save_figure", lambda fig, path: figures.append(fig))
    plots.plot_open_loop(models["net2"], data, range(6), tmp_path / "o.png", steps=20)
    (ax,) = figures[0].axes
    observed = [line for line in ax.lines if line.get_gid() == "observed"]
    assert len(observed) == 6
    for line, run in zip(observed, range(6)):
        np.testing.assert_array_equal(line.get_xydata(), data.positions[run, :WINDOW])  # exactly the first 1 s of each run
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["observed (1 s)", "predicted", "simulated"]
    predicted = [line for line in ax.lines if line.get_linestyle() == "-" and line.get_gid() is None and len(line.get_xydata()) == 21]
    assert all(np.array_equal(p.get_xydata()[0], data.positions[r, WINDOW - 1]) for p, r in zip(predicted, range(6)))  # from "now"


def test_waypoint_switch_mse_splits_the_validation_error(monkeypatch):
    """A model answering 0 everywhere: its MSE is the targets' mean square, and the two parts add up to it."""
    from types import SimpleNamespace

    from sfmnn.data.simulate import SimConfig, simulate
    from sfmnn.data.synthetic import VAL
    from sfmnn.experiments.readout_notes import waypoint_switch_mse
    from sfmnn.world.scenes import make_scene

    data = simulate(make_scene("cross"), SimConfig(sims=20, seed=2))
    zero = SimpleNamespace(config=SimpleNamespace(target="accel"), predict=lambda x: np.zeros((len(x.e_d), 2)))
    r = waypoint_switch_mse(zero, data)
    runs = data.runs(VAL)
    a = (data.a_o + data.a_w)[runs]
    valid = [a[i, 9 : data.length[run]] for i, run in enumerate(runs)]  # every t with a full 10-sample window
    assert r["mse"] == pytest.approx(np.mean(np.concatenate(valid) ** 2), rel=1e-5)
    near = r["share_samples"]
    assert 0 < near < 0.3 and r["share_error"] * r["mse"] + (1 - near) * r["mse_elsewhere"] == pytest.approx(r["mse"], rel=1e-9)


LENGTHS = {s: [12, 25] for s in SCENES}  # schoeller: 3 + 16 windows a scene, sgan: 0 + 6
BEND = {"eth": 0.01, "hotel": 0.02, "univ": 0.03, "zara1": 0.04, "zara2": 0.05}  # m per step^2


def _cv_by_hand(bend: float, lengths: list[int], min_future: int) -> tuple[float, float]:
    """A scene's CV (ADE, FDE) on the fixture: a window scoring K steps errs bend k (k + 1) at step k."""
    scored = [min(12, n - 8 - s) for n in lengths for s in range(n - 8 - min_future + 1)]
    ade = [bend * np.mean([k * (k + 1) for k in range(1, big_k + 1)]) for big_k in scored]
    return float(np.mean(ade)), float(np.mean([bend * big_k * (big_k + 1) for big_k in scored]))


def test_table_stage_scores_every_method_on_both_protocols(tmp_path, models, monkeypatch):
    """The reproduce Table I stage on a tiny data folder: both protocols, five scenes plus the plain-mean
    average for every column, CV equal to its closed form on the fixture, tables and cached baselines written."""
    data = write_eth_ucy(tmp_path / "data", LENGTHS, bend=BEND)
    loo_only = partial(table_methods.TableConfig, learned=("loo",))  # the synthetic-data baselines cost 30 s more
    monkeypatch.setattr(table_methods, "TableConfig", loo_only)
    few_modes = partial(mode_methods.ModeTableConfig, columns=("SFM-NN modes@3", "CV-S@3"))  # modes@20 and real: the same code
    monkeypatch.setattr(mode_methods, "ModeTableConfig", few_modes)
    out, summary, log = tmp_path / "r", {}, []
    lines = reproduce._table_section(out, {"net1-paper": models["net1"], "net1": models["net1"]}, True, data, summary, log.append)
    columns = {"CV", "CA", "FF (LOO)", "LSTM (LOO)", "SFM-NN paper", "SFM-NN default", "SFM-NN modes@3", "CV-S@3"}
    assert set(summary["table"]) == {"schoeller", "sgan"}
    for protocol, min_future in (("schoeller", 2), ("sgan", 12)):
        result = summary["table"][protocol]
        assert result["protocol"] == protocol and list(result["scenes"]) == list(SCENES)
        assert set(result["average"]) == columns
        for scene, row in result["scenes"].items():
            assert set(row) == columns and row["CV"]["n"] == (19 if protocol == "schoeller" else 6)
            ade, fde = _cv_by_hand(BEND[scene], LENGTHS[scene], min_future)
            assert (row["CV"]["ade"], row["CV"]["fde"]) == pytest.approx((ade, fde), abs=1e-9)
            assert f"{protocol},{scene},CV,{ade:.4f},{fde:.4f}," in (out / f"table_{protocol}.csv").read_text()
        for name in columns:
            for m in ("ade", "fde"):
                values = [result["scenes"][s][name][m] for s in SCENES]
                assert np.isfinite(values).all() and result["average"][name][m] == pytest.approx(np.mean(values))
        assert f"Protocol `{protocol}`" in "\n".join(lines)
    assert sorted(p.name for p in out.glob("table_*.md")) == ["table_schoeller.md", "table_sgan.md"]
    report = "\n".join(lines)
    for protocol in ("schoeller", "sgan"):
        for figure in (f"modes_modes3_{protocol}.png", f"reliability_modes3_{protocol}.png"):
            assert f"]({figure})" in report and (out / figure).read_bytes()[:4] == b"\x89PNG"
        top1 = summary["table"][protocol]["average"]["SFM-NN modes@3"]["top1_accuracy"]
        assert "| SFM-NN modes@3 |" in report and f"| {top1:.3f} |" in report
    assert len(list((out / "models").glob("modes3_loo_*.safetensors"))) == 10  # 5 scenes x 2 protocols
    cached = sorted((out / "models").glob("[fl]*.safetensors"))
    assert [p.name for p in cached] == sorted(f"{k}_loo_{s}.safetensors" for k in ("ff", "lstm") for s in SCENES)
    assert {load_baseline(p).trained_on["fit"]["epochs"] for p in cached} == {3}  # quick trains 3 epochs
    assert sum("leave-one-out" in msg and "modes" not in msg for msg in log) == 10  # trained once, reused by the second protocol
    assert sum("modes@3 leave-one-out" in msg for msg in log) == 10  # a mode model per scene and protocol
