"""Synthetic SFM datasets in memory and on disk (sfmnn file kind "dataset", format version 1).

Runs are stored padded: S runs of at most T samples at dt; run s has `length[s]` samples and NaN
after them. Tensors (float32 unless said):
    positions, velocities (S, T, 2)   m, m/s
    f_o, f_w            (S, T, 2)   N: attraction and summed wall force at each sample
    a_o, a_w            (S, T, 2)   m/s^2: the same per unit mass
    m, tau, v_d         (S,)        kg, s, m/s: each run's parameters
    start, goal         (S, 2)      m;  goal_area (S,) int32 (index into the scene's areas; -1 in open)
    length (S,) int32;  reached (S,) bool;  split (S,) int8 (0 train, 1 validation)
    walls (W, 2, 2)     m
Metadata: scene name and size, areas, seed, dt, the simulation config and wall parameters.
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sfmnn import files
from sfmnn.errors import DataFileError
from sfmnn.world.scenes import Area, Scene

KIND = "dataset"
VERSION = 1
TRAIN, VAL = 0, 1
_RUN_ARRAYS = ("positions", "velocities", "f_o", "f_w", "a_o", "a_w")
_PER_RUN = ("m", "tau", "v_d")
_WALL = ("A", "B", "r", "k1", "k2")  # physics.WallParams, as recorded in the simulation config


@dataclass
class Dataset:
    """Simulated runs of one scene; see the module docstring for shapes and units."""

    scene: Scene
    positions: np.ndarray
    velocities: np.ndarray
    f_o: np.ndarray
    f_w: np.ndarray
    a_o: np.ndarray
    a_w: np.ndarray
    m: np.ndarray
    tau: np.ndarray
    v_d: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    goal_area: np.ndarray
    length: np.ndarray
    reached: np.ndarray
    split: np.ndarray
    dt: float
    seed: int | None
    config: dict = field(default_factory=dict)

    @property
    def sims(self) -> int:
        return int(self.positions.shape[0])

    @property
    def samples(self) -> int:
        return int(self.length.sum())

    def runs(self, part: int | None = None) -> np.ndarray:
        """Indices of the runs in `part` (TRAIN or VAL), or all runs."""
        return np.arange(self.sims) if part is None else np.flatnonzero(self.split == part)

    def summary(self) -> dict:
        """What `sfmnn info` reports: sizes, dt, seed, and the parameter ranges actually drawn."""
        drawn = {k: [float(getattr(self, k).min()), float(getattr(self, k).max())] for k in _PER_RUN} if self.sims else {}
        return {
            "scene": self.scene.name,
            "sims": self.sims,
            "samples": self.samples,
            "dt": self.dt,
            "seed": self.seed,
            "duration_s": [float(self.length.min() * self.dt), float(self.length.max() * self.dt)] if self.sims else [],
            "reached_goal": int(self.reached.sum()),
            "train_runs": int((self.split == TRAIN).sum()),
            "val_runs": int((self.split == VAL).sum()),
            "walls": int(self.scene.walls.shape[0]),
            "areas": [a.name for a in self.scene.areas],
            "parameter_ranges": drawn,
            "format_version": VERSION,
        }

    def save(self, path) -> Path:
        tensors = {k: getattr(self, k).astype(np.float32) for k in _RUN_ARRAYS + _PER_RUN + ("start", "goal")}
        tensors |= {
            "goal_area": self.goal_area.astype(np.int32),
            "length": self.length.astype(np.int32),
            "reached": self.reached.astype(bool),
            "split": self.split.astype(np.int8),
            "walls": self.scene.walls.astype(np.float32).reshape(-1, 2, 2),
        }
        s = self.scene
        meta = {
            "scene": {"name": s.name, "size": s.size, "starts": list(s.starts), "goals": list(s.goals),
                      "areas": [{"name": a.name, "lo": list(a.lo), "hi": list(a.hi)} for a in s.areas]},
            "dt": self.dt,
            "seed": self.seed,
            "config": self.config,
        }
        return files.save(path, tensors, KIND, VERSION, meta)


def load_dataset(path) -> Dataset:
    """Read and check a dataset file; raises DataFileError naming the file on any problem."""
    t, meta = files.load(path, KIND, VERSION)
    pos = files.require(path, t, "positions", (None, None, 2), np.float32)
    S, T = pos.shape[:2]
    arrays = {k: files.require(path, t, k, (S, T, 2), np.float32) for k in _RUN_ARRAYS}
    per_run = {k: files.require(path, t, k, (S,), np.float32) for k in _PER_RUN}
    ends = {k: files.require(path, t, k, (S, 2), np.float32) for k in ("start", "goal")}
    length = files.require(path, t, "length", (S,), np.int32)
    if S and (length.min() < 1 or length.max() > T):
        raise DataFileError(path, f"run lengths must lie in 1..{T}")
    try:
        sc = meta["scene"]
        areas = tuple(Area(a["name"], tuple(a["lo"]), tuple(a["hi"])) for a in sc["areas"])
        walls = files.require(path, t, "walls", (None, 2, 2), np.float32).astype(np.float64)
        scene = Scene(sc["name"], walls, areas, tuple(sc["starts"]), tuple(sc["goals"]), dict(sc["size"]))
        dt = float(meta["dt"])
    except (KeyError, TypeError, ValueError, OverflowError) as exc:
        raise DataFileError(path, f"metadata is incomplete ({exc})") from None
    indices = scene.starts + scene.goals
    if not all(len(a.lo) == len(a.hi) == 2 and all(map(files.is_number, a.lo + a.hi)) for a in areas) or not all(
            isinstance(k, int) and not isinstance(k, bool) and 0 <= k < len(areas) for k in indices):
        raise DataFileError(path, "metadata 'scene' has malformed areas (lo, hi: 2 numbers), starts or goals (area indices)")
    if not (np.isfinite(dt) and dt > 0):
        raise DataFileError(path, f"dt must be a finite number > 0 s, got {dt}")
    config = meta.get("config", {})
    wall = config.get("wall", {}) if isinstance(config, dict) else None
    if not (isinstance(wall, dict) and set(wall) <= set(_WALL) and all(files.is_number(v) and v >= 0 for v in wall.values())):
        raise DataFileError(path, f"metadata 'config' should be a dict whose 'wall' maps {', '.join(_WALL)} to numbers >= 0")
    inside = np.arange(T) < length[:, None]  # (S, T): the samples of each run, NaN after them
    for name, a in {**arrays, **per_run, **ends, "walls": walls}.items():
        if not np.isfinite(a[inside] if name in arrays else a).all():
            raise DataFileError(path, f"tensor {name!r} holds NaN or inf")
    return Dataset(
        scene=scene, **arrays, **per_run, **ends,
        goal_area=files.require(path, t, "goal_area", (S,), np.int32),
        length=length,
        reached=files.require(path, t, "reached", (S,), bool),
        split=files.require(path, t, "split", (S,), np.int8),
        dt=dt, seed=meta.get("seed"), config=config,
    )
