"""Leave-one-out methods and their trainings side by side (sfmnn.experiments.per_scene)."""

import threading
import time
from dataclasses import replace

import numpy as np
import pytest

from sfmnn.errors import InputError
from sfmnn.experiments import learned_baselines as nb
from sfmnn.experiments.per_scene import PerScene, train_per_scene
from sfmnn.learn.modes import ModeSpec
from sfmnn.learn.train_modes import ModeFitConfig, fit_modes
from tests.test_learned_baselines import _walkers
from tests.test_modes import _synthetic_windows


def _mode_windows(seed: int):
    """Training and validation windows of one 'scene' (two validation recordings, so that the
    calibration holds each out)."""
    rng = np.random.default_rng(seed)
    train, val = (_synthetic_windows(rng, n, 3.0, 0.8, noise=0.05, turn=0.2) for n in (600, 200))
    return train, replace(val, group=np.arange(len(val)) % 2)


def _methods():
    """An LSTM and a 3-mode model per 'scene', each scene its own seeded data: real trainings, small."""
    lstm = PerScene(lambda s: nb.fit(nb.LSTMSpec(), _walkers(600, int(s)), _walkers(200, 50 + int(s)), nb.FitConfig(epochs=3)),
                    lambda m, o, dt: m.predict(o), cost=2.0)
    modes = PerScene(lambda s: fit_modes(ModeSpec(3), *_mode_windows(int(s)), ModeFitConfig(epochs=3, calibration_steps=20)),
                     lambda m, o, dt: m.params, cost=1.0)
    return {"LSTM": lstm, "modes": modes, "CV": lambda o, dt, scene: o[:, -1]}


def test_trainings_on_threads_are_bit_for_bit_the_sequential_ones():
    scenes = ("1", "2", "3")
    alone, together = _methods(), _methods()
    train_per_scene(alone, scenes, workers=1)
    train_per_scene(together, scenes, workers=2)
    for name in ("LSTM", "modes"):
        for s in scenes:
            a, b = alone[name].model(s).params, together[name].model(s).params
            assert a.keys() == b.keys()
            for k in a:
                np.testing.assert_array_equal(a[k], b[k], err_msg=f"{name} {s} {k}")
    # each scene's model is its own: the trainings did not share state
    assert not np.array_equal(together["LSTM"].model("1").params["out/W"], together["LSTM"].model("2").params["out/W"])


def test_each_model_is_trained_once_and_the_costliest_first():
    calls, lock = [], threading.Lock()

    def trainer(name):
        def train(scene):
            with lock:
                calls.append((name, scene))
            return f"{name}:{scene}"
        return train

    methods = {"cheap": PerScene(trainer("cheap"), lambda m, o, dt: m, cost=0.5),
               "dear": PerScene(trainer("dear"), lambda m, o, dt: m, cost=5.0)}
    train_per_scene(methods, ("a", "b"), workers=1)
    assert calls == [("dear", "a"), ("dear", "b"), ("cheap", "a"), ("cheap", "b")]
    train_per_scene(methods, ("a", "b", "c"), workers=2)  # only what is missing
    assert sorted(calls[4:]) == [("cheap", "c"), ("dear", "c")]
    assert methods["cheap"](None, 0.4, "b") == "cheap:b" and len(calls) == 6  # answered from the kept model


@pytest.mark.parametrize("failing", [0, 2])  # the first job, or one started after a longer one
def test_a_failed_training_raises_its_error_and_stops_the_ones_not_started(failing):
    ran = []

    def train(scene):
        if scene == str(failing):
            raise InputError(f"scene {scene}, split train: no benchmark windows")
        time.sleep(1.0 if scene == "0" else 0.2)
        ran.append(scene)
        return scene

    methods = {"m": PerScene(train, lambda m, o, dt: m), "m again": None}
    methods["m again"] = methods["m"]  # the same method under two names is trained once
    scenes = tuple(str(i) for i in range(12))
    start = time.perf_counter()
    with pytest.raises(InputError, match=f"scene {failing}, split train"):
        train_per_scene(methods, scenes, workers=2)
    assert time.perf_counter() - start < 1.0 + 0.6  # said as soon as it failed, not after the others
    assert len(ran) <= 3  # the ones still waiting were cancelled (a worker may take one more as the error arrives)
