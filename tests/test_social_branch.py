"""The social branch (sfmnn.learn.social): its numbers read out in physical units, its file checked on
load, and its fit on a simulated crowd recovers the law the crowd was simulated with."""

from dataclasses import replace

import numpy as np
import pytest

from sfmnn.data.crowd import CrowdConfig, crowd_config, load_crowd, simulate_crowd
from sfmnn.errors import DataFileError
from sfmnn.learn.social import SocialModel, init_params, load_social, readout, save_social
from sfmnn.learn.train_social import fit_crowd
from sfmnn.world.crowds import make_layout
from sfmnn.world.social import AnisotropicRepulsion


def test_the_parameters_read_out_as_the_law_they_were_made_from():
    law = AnisotropicRepulsion(V0=1.3, sigma=0.25, dt_s=0.7, c=0.3)
    back = readout(init_params(law))
    for name in ("V0", "sigma", "dt_s", "c", "phi_deg"):
        assert getattr(back, name) == pytest.approx(getattr(law, name), rel=1e-6)


def test_fitting_a_crowd_file_recovers_the_repulsion_it_was_simulated_with(tmp_path):
    cfg = CrowdConfig(peds=40, seconds=3.0, seed=3)  # socialforce's law (V0 2.1, sigma 0.3, dt_s 0.4, c 0.5) and body contact
    path = simulate_crowd(make_layout("corridor"), cfg).save(tmp_path / "crowd.safetensors")
    crowd = load_crowd(path)
    assert crowd_config(crowd) == replace(cfg, run_length=crowd.config["run_length_used"])
    params, history = fit_crowd(crowd, init=AnisotropicRepulsion(V0=1.0, sigma=0.5, dt_s=0.2, c=0.8), steps=120,
                                learning_rate=0.1)
    got = readout(params)
    for name, want in (("V0", 2.1), ("sigma", 0.3), ("dt_s", 0.4), ("c", 0.5)):
        assert getattr(got, name) == pytest.approx(want, rel=0.01), name
    assert history[-1] < 1e-3 * history[0]


def test_a_social_file_round_trips_and_a_broken_one_is_refused(tmp_path):
    model = SocialModel(init_params(AnisotropicRepulsion(V0=0.4, sigma=0.12)), {"steps": 3}, {"data": "x"}, {"ade": 0.5})
    path = save_social(tmp_path / "s.safetensors", model)
    back = load_social(path)
    assert back.law == model.law and back.training == {"steps": 3}
    bad = dict(model.params, log_sigma=np.float32(np.log(1e-6)))
    save_social(tmp_path / "bad.safetensors", SocialModel(bad, {}, {}, {}))
    with pytest.raises(DataFileError, match="range sigma"):
        load_social(tmp_path / "bad.safetensors")
