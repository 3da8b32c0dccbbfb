"""The social branch on real walkers (sfmnn.experiments.social_fit): its samples and its rollout are
the Predictor's own, and the shipped branch is the law joint predictions use."""

from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from sfmnn import Predictor
from sfmnn.data.trajnet import eth_ucy_to_ndjson, read_trajnet
from sfmnn.experiments.social_fit import joint_samples, sample_losses
from sfmnn.experiments.trajnet import PRED_LENGTH, check_scenes
from sfmnn.learn.social import init_params, load_social
from sfmnn.predict.predictor import default_social, social_path
from sfmnn.world.social import AnisotropicRepulsion

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "eth_ucy"


@pytest.mark.skipif(not DATA.is_dir(), reason="needs ../shared/data/eth_ucy")
def test_the_fit_s_loss_is_the_error_of_the_predictor_s_joint_prediction(tmp_path):
    files = read_trajnet(eth_ucy_to_ndjson(DATA, "zara1", "test", tmp_path / "z.ndjson"))
    files = {k: v[100:160] for k, v in files.items()}  # scenes with neighbours
    law = AnisotropicRepulsion(V0=1.5, sigma=0.15, phi_deg=45, c=0.05)
    predictor = Predictor.from_pretrained("net1", social=law)
    samples = joint_samples(files, predictor)
    params = {k: jnp.asarray(v) for k, v in init_params(law).items()}
    fit, _, count = (np.asarray(a) for a in sample_losses(params, predictor, samples))
    want = []
    for scene, observed, columns, dt in check_scenes(files)["z.ndjson"]:
        assert len(columns) <= 16  # all of them in the sample: the same crowd as the Predictor's
        pred = predictor.predict(observed, dt=dt, horizon=4.8, step=dt, joint=True).positions
        truth = scene.positions[-PRED_LENGTH:, columns].transpose(1, 0, 2)
        full = np.isfinite(truth).all(axis=(1, 2))
        err = np.linalg.norm(pred - truth, axis=-1)[full]
        want.append(0.5 * (err.mean(axis=1) + err[:, -1]).mean())
    assert (count > 0).all() and max(len(c) for _, _, c, _ in check_scenes(files)["z.ndjson"]) > 1
    np.testing.assert_allclose(fit, want, atol=1e-4)


def test_the_shipped_social_branch_is_the_default_law():
    model = load_social(social_path())
    assert Predictor.from_pretrained("net1").social == model.law == default_social()
    assert model.law.phi_deg == 45.0 and model.trained_on["fold"] == "all"
    assert 0.5 < model.law.V0 < 5.0 and 0.05 < model.law.sigma < 0.3  # what docs/predictor.md reads out
