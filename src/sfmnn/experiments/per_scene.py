"""Benchmark methods with a model per left-out scene, and training those models side by side.

A leave-one-out method (FF/LSTM (LOO), the mode models, CV-S) needs one model per test scene, trained
on the other scenes. `PerScene` is such a method: `model(scene)` trains the scene's model (or reads
it from the cache) once, `answer` predicts with it. `train_per_scene` gets every model of every such
method before the table is scored, several at a time on threads: jax releases the interpreter lock
while it computes, and a training here keeps about one core busy, so two trainings on two cores
take about the time of one (docs/benchmarks.md). Each training is deterministic on its own, so the
models are bit for bit the ones trained one after the other (tested).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class PerScene:
    """A benchmark method (observed (N, 8, 2) m, dt s, scene) -> answer, from a model per scene.

    train(scene): the model for that test scene (trained without it, or read from the cache);
    answer(model, observed, dt): the method's answer. cost: a training's rough duration relative to
    FF (LOO)'s, used only to start the longest first."""

    train: Callable[[str], Any]
    answer: Callable[[Any, np.ndarray, float], Any]
    cost: float = 1.0
    _models: dict = field(default_factory=dict, repr=False, compare=False)

    def model(self, scene: str):
        """The scene's model, trained (or read) on first need and kept."""
        if scene not in self._models:
            self._models[scene] = self.train(scene)
        return self._models[scene]

    def __call__(self, observed: np.ndarray, dt: float, scene: str):
        return self.answer(self.model(scene), observed, dt)


def train_per_scene(methods: dict, scenes, workers: int | None = None, log=None) -> None:
    """Get the model of every PerScene method in `methods` for every scene in `scenes`, `workers` at a
    time (default: one per core), the costliest first. A failed training stops the ones not yet
    started and raises its error; so does Ctrl-C, after the trainings under way have finished and
    been cached."""
    unique = {id(m): m for m in methods.values() if isinstance(m, PerScene)}.values()  # one method under two names: once
    jobs = sorted(((m, s) for m in unique for s in dict.fromkeys(scenes) if s not in m._models),
                  key=lambda job: -job[0].cost)  # stable: equal costs keep the table's order
    workers = max(1, min(workers or os.cpu_count() or 1, len(jobs)))
    if workers == 1:
        for m, s in jobs:
            m.model(s)
        return
    with ThreadPoolExecutor(workers, thread_name_prefix="sfmnn-train") as pool:
        futures = [pool.submit(m.model, s) for m, s in jobs]  # distinct (method, scene): no model is trained twice
        try:
            done, _ = wait(futures, return_when=FIRST_EXCEPTION)  # all, or up to the first failure, whichever job it is
            for f in futures:
                if f in done:
                    f.result()  # raises a failed job's error
        except BaseException as exc:
            pool.shutdown(wait=False, cancel_futures=True)
            if isinstance(exc, KeyboardInterrupt) and log is not None:
                log("interrupted: waiting for the trainings under way to finish (they are kept in the cache)")
            raise


__all__ = ["PerScene", "train_per_scene"]
