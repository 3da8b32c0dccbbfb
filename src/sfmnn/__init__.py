"""sfmnn: pedestrian motion prediction with a neural network wired as the Social Force Model.

The public names: the Predictor (for planners), the error types, what a user needs to simulate,
train, save and load a model, tracks_from_table (a tracker's log to the Predictor's arrays), the
evaluators evaluate_eth_ucy and evaluate_trajnet (one's own predictor scored beside ours), and Site (a
place's destinations learned from the tracks seen there; SiteModel is the same class). All
but the errors are imported on first use, so `import sfmnn` stays light (no jax). Everything else
lives on its floor (docs/architecture.md): sfmnn.world, sfmnn.data, sfmnn.learn, sfmnn.predict,
sfmnn.experiments.
"""

from sfmnn.errors import DataFileError, InputError, SfmnnError
from sfmnn.version import __version__

# public name -> the module that defines it (__getattr__ imports it; tests/test_architecture.py checks both agree)
_LAZY = {
    "Predictor": "sfmnn.predict.predictor",
    "Prediction": "sfmnn.predict.prediction",
    "Model": "sfmnn.learn.model",
    "load_model": "sfmnn.learn.model",
    "save_model": "sfmnn.learn.model",
    "TrainConfig": "sfmnn.learn.train_config",
    "train": "sfmnn.learn.train",
    "SimConfig": "sfmnn.data.simulate",
    "simulate": "sfmnn.data.simulate",
    "make_scene": "sfmnn.world.scenes",
    "tracks_from_table": "sfmnn.predict.predictions_io",
    "evaluate_eth_ucy": "sfmnn.experiments.evaluation",
    "evaluate_trajnet": "sfmnn.experiments.evaluation",
    "Site": "sfmnn.predict.site",
    "SiteModel": "sfmnn.predict.site",
}

__all__ = ["DataFileError", "InputError", "SfmnnError", "__version__", *_LAZY]


def __getattr__(name):
    """The public names of _LAZY, imported on first use (they load jax); plain imports, no importlib."""
    if name == "Predictor":
        from sfmnn.predict import predictor as module
    elif name == "Prediction":
        from sfmnn.predict import prediction as module
    elif name in ("Model", "load_model", "save_model"):
        from sfmnn.learn import model as module
    elif name == "TrainConfig":
        from sfmnn.learn import train_config as module
    elif name == "train":
        from sfmnn.learn import train as module
    elif name in ("SimConfig", "simulate"):
        from sfmnn.data import simulate as module
    elif name == "make_scene":
        from sfmnn.world import scenes as module
    elif name == "tracks_from_table":
        from sfmnn.predict import predictions_io as module
    elif name in ("evaluate_eth_ucy", "evaluate_trajnet"):
        from sfmnn.experiments import evaluation as module
    elif name in ("Site", "SiteModel"):
        from sfmnn.predict import site as module
    else:
        raise AttributeError(f"module 'sfmnn' has no attribute {name!r}")
    return getattr(module, name)


def __dir__():
    return sorted(__all__)
