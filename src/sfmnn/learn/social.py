"""The social branch (DESIGN 2.10, issue 15): how pedestrians push each other, with the Social Force
Model's structure and learned numbers. It is the anisotropic repulsion of Helbing and Molnar
(sfmnn.world.social), whose strength V0, range sigma and anisotropy (the other's step dt_s ahead, the
weight c behind the field of view) are learned: from simulated crowds (they are recovered) and from
real walkers (sfmnn.experiments.social_fit). The field of view's half-angle phi_deg is a parameter
too, but a step in the force: no gradient reaches it, it is chosen (socialforce's 100 degrees for
crowds; on real walkers by a grid, docs/simulator.md).

Parameters (float32 scalars, stored as (1,) tensors; names in the file): log_V0 (log m^2/s^2), log_sigma (log m), log_dt_s
(log s), logit_c, phi_deg (deg). `readout` gives the law in physical units, which the Predictor takes
(`Predictor(..., social=law)`). No optax here: the Predictor may load a social file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from sfmnn import files
from sfmnn.errors import DataFileError
from sfmnn.world.social import AnisotropicRepulsion, RepulsionTerms

KIND = "social"  # the sfmnn file kind of a social branch
VERSION = 1
NAMES = ("log_V0", "log_sigma", "log_dt_s", "logit_c", "phi_deg")


def init_params(law: AnisotropicRepulsion = AnisotropicRepulsion()) -> dict[str, np.ndarray]:
    """The parameters of law (V0, dt_s and c are kept a hair inside their ranges: 1e-12, 1e-6 and
    1e-4 .. 1 - 1e-4, for the logarithms)."""
    c = min(max(law.c, 1e-4), 1 - 1e-4)
    values = (math.log(max(law.V0, 1e-12)), math.log(law.sigma), math.log(max(law.dt_s, 1e-6)), math.log(c / (1 - c)),
              law.phi_deg)
    return {k: np.float32(v) for k, v in zip(NAMES, values)}


def terms(params) -> RepulsionTerms:
    """The law's numbers as arrays for the force functions (traceable: gradients flow to params but
    phi_deg)."""
    return RepulsionTerms(jnp.exp(params["log_V0"]), jnp.exp(params["log_sigma"]), jnp.exp(params["log_dt_s"]),
                          jnp.cos(jnp.radians(params["phi_deg"])), 1.0 / (1.0 + jnp.exp(-params["logit_c"])))


def readout(params) -> AnisotropicRepulsion:
    """The law in physical units (V0 m^2/s^2, sigma m, dt_s s, phi_deg deg, c)."""
    t = terms(params)
    return AnisotropicRepulsion(V0=float(t.V0), sigma=float(t.sigma), dt_s=float(t.dt_s), phi_deg=float(params["phi_deg"]),
                                c=float(t.c))


@dataclass(frozen=True)
class SocialModel:
    """A trained social branch: params (NAMES -> float32 scalars), how it was trained (training),
    on what (trained_on) and what it scored (metrics): plain JSON-able dicts."""

    params: dict
    training: dict
    trained_on: dict
    metrics: dict

    @property
    def law(self) -> AnisotropicRepulsion:
        return readout(self.params)


def save_social(path, model: SocialModel):
    """Write a social branch to an sfmnn file of kind "social" (atomically)."""
    tensors = {f"params/{k}": np.asarray(model.params[k], np.float32).reshape(1) for k in NAMES}
    meta = {"training": model.training, "trained_on": model.trained_on, "metrics": model.metrics}
    return files.save(path, tensors, KIND, VERSION, meta)


def load_social(path) -> SocialModel:
    """Read a social branch file; DataFileError naming the file if anything does not fit."""
    tensors, meta = files.load(path, KIND, VERSION)
    try:
        training, trained_on, metrics = dict(meta["training"]), dict(meta["trained_on"]), dict(meta["metrics"])
    except (KeyError, TypeError, ValueError) as exc:
        raise DataFileError(path, f"social branch metadata is incomplete or invalid ({exc})") from None
    expected = {f"params/{k}" for k in NAMES}
    if set(tensors) != expected:
        raise DataFileError(path, f"tensors {sorted(set(tensors) ^ expected)} are not a social branch's {', '.join(NAMES)}")
    params = {k: np.float32(files.require(path, tensors, f"params/{k}", (1,), np.float32)[0]) for k in NAMES}
    if not all(np.isfinite(v) for v in params.values()) or not all(abs(float(params[k])) < 80 for k in NAMES[:4]):
        raise DataFileError(path, "social branch parameters must be finite (and their logarithms below 80)")
    if not 1e-3 <= math.exp(float(params["log_sigma"])) <= 100.0:
        raise DataFileError(path, "social branch range sigma must be between 1 mm and 100 m")
    if not 0.0 <= float(params["phi_deg"]) <= 180.0:
        raise DataFileError(path, "social branch field of view phi_deg must be between 0 and 180 degrees")
    return SocialModel(params, training, trained_on, metrics)


__all__ = ["KIND", "NAMES", "SocialModel", "init_params", "load_social", "readout", "save_social", "terms"]
