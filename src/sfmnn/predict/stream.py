"""A tracker's frames in, predictions out: a robot's 10 Hz loop (DESIGN 2.11).

    stream = predictor.stream(history=3.2)        # s of detections kept per track
    stream.warmup(50)                             # compile every shape up to 50 people, before the loop
    while running:
        stream.update(stamp, ids, positions)      # each tracker frame: stamp s, ids, positions (n, 2) m
        pred = stream.predict(horizon=4.8)        # a Prediction; pred.ids names each row

The stream keeps the frames of the last `history` s: one time stamp per frame and, per track, its
detection in that frame (NaN where the tracker did not see it: people appear, leave and drop out).
A track unseen for longer than `max_gap` s is forgotten. `predict` resamples each track onto the
model's 0.1 s grid ending at its own last detection (linearly between detections, across a dropout
too) and hands these histories to `Predictor.predict`, so every rule of the Predictor holds (a
walker whose latest detections are missing is rolled out from its last one and read at the common
times); rows are the tracks in the order they first appeared. Resampled, every history has the same
stamps relative to its last sample, whatever the tracker's rate, jitter and dropouts: the state
estimate is one cached matrix product instead of a filter loop over irregular samples.

Nothing compiles inside the loop once `warmup` has run: the Predictor's compiled shapes depend on the
bucket of the number of people (1, 8, 16, 32, ...), on whether someone's latest detection is missing,
and (with goals) on whether someone has just appeared, and `warmup` compiles them all, and builds
the state estimate's maps for every number of grid points a track can have (tests/test_stream.py
counts compilations and maps; bench/stream.py measures the latency of replayed recordings).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections import deque
from collections.abc import Hashable
from typing import TYPE_CHECKING

import numpy as np

from sfmnn.errors import InputError, seconds
from sfmnn.predict.histories import resample_frames
from sfmnn.predict.prediction import Prediction
from sfmnn.predict.predictions_io import robot_at
from sfmnn.predict.site import Destinations, Site
from sfmnn.predict.units import check_spacing, length_factor, scaled, time_factor

if TYPE_CHECKING:
    from sfmnn.predict.predictor import Predictor

GAPS_KEPT = 16  # recent gaps between frames whose median is checked
SAME_FRAME = 1e-6  # s: a frame stamped within this of the previous one updates it instead of adding one
SLOTS_GROWN = 8  # slots added at least when a new track finds none free
TRAIL_STEP = 0.5  # m between the points of a track's way kept for the site (its flows' cells are 1 m)


def _fail(message: str):
    raise InputError(message)


def _id(value):
    """A track id as it is kept and given back: numpy scalars as the Python number they hold."""
    value = value.item() if isinstance(value, np.generic) else value
    if not isinstance(value, Hashable):
        _fail(f"track ids must be hashable (numbers or strings), got {type(value).__name__}")
    return value


def people_buckets(max_people: int) -> list[int]:
    """The padded batch sizes a loop of 1 .. max_people pedestrians meets (the Predictor's buckets:
    1, 8, 16, 32, 64, ...)."""
    from sfmnn.predict.predictor import padded_size  # predictor imports this module

    return sorted({padded_size(n) for n in range(1, max(int(max_people), 1) + 1)})


class PredictionStream:
    """Per-track buffers of a tracker's frames for `Predictor.predict` (module docstring).

    history: s of frames kept. max_gap: s a track may go unseen before it is forgotten (None: the
    Predictor's max_gap). time_unit, length_unit: the units of the stamps and of every length given
    (positions, goals, walls, the robot's plan and radius); history, max_gap, horizon and step are
    in s, and predictions in s and m. site: a sfmnn.Site: every track the stream forgets (it ended)
    teaches it (`Site.add_track` with the track's way, a point every TRAIL_STEP m), and `predict` uses its
    destinations as goal hypotheses (`Predictor.predict(site=)`).
    """

    def __init__(self, predictor: Predictor, *, history: float = 3.2, max_gap: float | None = None,
                 time_unit: str = "s", length_unit: str = "m", site=None):
        self._seconds, self._metres = time_factor(time_unit), length_factor(length_unit)
        max_gap = predictor.max_gap if max_gap is None else max_gap
        for name, value in (("history", history), ("max_gap", max_gap)):
            if not (isinstance(value, numbers.Real) and math.isfinite(value) and value > 0):
                _fail(f"{name} must be a finite number of seconds > 0, got {value!r}")
        self.predictor = predictor
        self.history = float(history)
        self.max_gap = float(max_gap)
        self._stamps = np.zeros(0)  # (L,) s, the kept frames' stamps, oldest first
        self._positions = np.full((0, 0, 2), np.nan)  # (S, L, 2) m per slot and frame, NaN: not detected
        self._last_seen = np.zeros(0)  # (S,) s, each slot's latest detection
        self._slots: dict = {}  # track id -> slot, in the order the tracks first appeared
        self._free: list[int] = []
        self._gaps: deque = deque(maxlen=GAPS_KEPT)  # s between recent frames, for the units check
        if site is not None and not isinstance(site, Site):
            _fail(f"site must be a sfmnn.Site, got {type(site).__name__}")
        self.site = site
        self._trails: dict = {}  # slot -> (first stamp s, [positions (2,) m every TRAIL_STEP m], last position (2,) m): what the site learns

    @property
    def ids(self) -> tuple:
        """The tracks kept, in the order of the Prediction's rows."""
        return tuple(self._slots)

    @property
    def stamp(self) -> float | None:
        """The latest frame's stamp in s (None before the first frame)."""
        return float(self._stamps[-1]) if len(self._stamps) else None

    def update(self, stamp: float, ids, positions) -> None:
        """Add one tracker frame: stamp (in time_unit; after the previous frame's, or equal to it to
        amend that frame), ids (n,) of any hashable type, unique, positions (n, 2) in length_unit (a NaN
        row: that track not detected in this frame). Everything is checked before anything is kept."""
        if isinstance(stamp, bool) or not isinstance(stamp, numbers.Real | np.floating | np.integer) or not math.isfinite(stamp):
            _fail(f"the frame's stamp must be a finite number of seconds, got {stamp!r}")
        t = float(stamp) * self._seconds
        ids = [_id(i) for i in (ids.tolist() if isinstance(ids, np.ndarray) else ids)]
        xy = scaled(positions, self._metres, "positions")
        if xy.size == 0 and not ids:
            xy = xy.reshape(0, 2)
        if xy.shape != (len(ids), 2):
            _fail(f"positions must be (n, 2) for the frame's {len(ids)} ids, got shape {xy.shape}")
        if np.isinf(xy).any():
            _fail(f"positions must be finite (NaN: not detected), track {ids[int(np.argwhere(np.isinf(xy))[0, 0])]!r} has inf")
        if len(set(ids)) != len(ids):
            seen = set()
            _fail(f"track ids must be unique within a frame: {next(i for i in ids if i in seen or seen.add(i))!r} is given twice")
        last = self.stamp
        if last is not None and t < last - SAME_FRAME:
            _fail(f"frames must come in time order: stamp {seconds(t)} s is before the previous frame's {seconds(last)} s")
        if last is None or t > last + SAME_FRAME:
            if last is not None:
                self._gaps.append(t - last)
            self._stamps = np.append(self._stamps, t)
            self._positions = np.concatenate([self._positions, np.full((self._positions.shape[0], 1, 2), np.nan)], axis=1)
        seen = ~np.isnan(xy).any(axis=1)
        for i in np.flatnonzero(seen):
            slot = self._slot(ids[i])
            self._positions[slot, -1] = xy[i]
            self._last_seen[slot] = t
            if self.site is not None:
                trail = self._trails.get(slot)
                if trail is None:
                    self._trails[slot] = (t, [xy[i].copy()], xy[i].copy())
                else:
                    if np.hypot(*(xy[i] - trail[1][-1])) >= TRAIL_STEP:  # the site's flows need the way, not every sample
                        trail[1].append(xy[i].copy())
                    self._trails[slot] = (trail[0], trail[1], xy[i].copy())
        self._forget(t)

    def _slot(self, track) -> int:
        """The slot of a track, a new one for a track not kept yet."""
        if track in self._slots:
            return self._slots[track]
        if not self._free:
            s = self._positions.shape[0]
            grow = max(s, SLOTS_GROWN)
            self._positions = np.concatenate([self._positions, np.full((grow, len(self._stamps), 2), np.nan)])
            self._last_seen = np.concatenate([self._last_seen, np.full(grow, -np.inf)])
            self._free = list(range(s + grow - 1, s - 1, -1))
        self._slots[track] = slot = self._free.pop()
        return slot

    def _forget(self, now: float) -> None:
        """Drop the frames older than `history` and the tracks unseen for longer than `max_gap` (or
        not seen in any frame kept)."""
        keep = self._stamps >= now - self.history - SAME_FRAME
        if not keep.all():
            self._stamps, self._positions = self._stamps[keep], self._positions[:, keep]
        oldest = self._stamps[0]
        for track, slot in list(self._slots.items()):
            if self._last_seen[slot] < max(now - self.max_gap, oldest) - SAME_FRAME:
                if self.site is not None and slot in self._trails:  # the track ended: the site learns where it went
                    t_first, way, p_last = self._trails.pop(slot)
                    way = np.array(way + [p_last])
                    self.site.add_track(np.linspace(t_first, self._last_seen[slot], len(way)), way)
                del self._slots[track]
                self._positions[slot] = np.nan
                self._last_seen[slot] = -np.inf
                self._free.append(slot)

    def predict(self, *, horizon: float = 4.8, step: float = 0.1, robot=None, robot_radius: float | None = None,
                goals=None, walls=None, joint: bool = False) -> Prediction:
        """Every kept track's prediction (`Predictor.predict` on the kept frames; `Prediction.ids`
        names the rows). horizon, step: s. goals, walls: as `Predictor.predict`, in length_unit.
        robot: the robot's plan, either (H, 2) positions at the prediction times
        (`Predictor.prediction_times`) or a pair (stamps (R,), positions (R, 2)) on the tracker's
        clock in time_unit, read at t0 + those times (linearly, holding its ends; a plan whose
        stamps miss the prediction's span is refused: relative stamps against absolute ones?).
        robot_radius: in length_unit (None: the Predictor's default)."""
        check_spacing(np.asarray(self._gaps))  # stamps not in seconds would otherwise leave one frame each
        rows = list(self._slots.values())
        positions, times = self._grids(rows)
        t0 = float(self._last_seen[rows].max()) if rows else (self.stamp or 0.0)  # the Predictor's t0: the latest detection
        extra = {}
        if robot is not None:
            extra["robot"] = self._robot(robot, t0 + self.predictor.prediction_times(horizon, step), t0)
        if robot_radius is not None:
            extra["robot_radius"] = robot_radius * self._metres if isinstance(robot_radius, numbers.Real) else robot_radius
        if self.site is not None and self.site.destinations().points.shape[0]:
            extra["site"] = self.site
        pred = self.predictor.predict(positions, times=times, horizon=horizon, step=step, joint=joint,
                                      goals=scaled(goals, self._metres, "goals"), walls=scaled(walls, self._metres, "walls"), **extra)
        return dataclasses.replace(pred, ids=tuple(self._slots))

    def _grids(self, rows: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """The tracks of slots rows as histories on the model's grid: positions (N, G, 2) m, linearly
        interpolated between each one's detections at its last detection - (G - 1 - j) dt (NaN
        before its first), and those stamps (N, G) s. Each history then has the same stamps
        relative to its last sample, whatever the tracker's jitter and dropouts, and the Predictor's
        state estimate is one cached matrix product (sfmnn.predict.histories)."""
        offsets = self._grid_offsets()
        t_last = self._last_seen[rows]
        grid = resample_frames(self._stamps, self._positions[rows], t_last, self.predictor.dt, len(offsets))
        return grid, t_last[:, None] + offsets

    def _grid_offsets(self) -> np.ndarray:
        """The model's grid over the kept history, relative to a track's last detection: (G,) s, <= 0."""
        dt = self.predictor.dt
        g = int(math.floor(self.history / dt + 1e-6)) + 1
        return (np.arange(g) - (g - 1)) * dt

    def _robot(self, robot, at: np.ndarray, t0: float) -> np.ndarray:
        """The robot's positions (H, 2) m at the times at (s, the tracker's clock)."""
        if isinstance(robot, tuple) and len(robot) == 2:
            stamps = scaled(robot[0], self._seconds, "the robot plan's stamps")
            path = scaled(robot[1], self._metres, "the robot plan's positions")
            return robot_at(stamps, path, at, t0)
        return scaled(robot, self._metres, "robot")

    def warmup(self, max_people: int, *, goals: int = 0, walls=None, horizon: float = 4.8, step: float = 0.1,
               joint: bool = False, robot: bool = False) -> None:
        """Compile every shape a loop of up to max_people people meets (`people_buckets`; with
        `goals` candidate goals and these walls in length_unit; jointly; with robot=True both
        with and without a robot's plan; with the stream's site every number of destinations it can
        give), so that no call inside the loop compiles."""
        if isinstance(max_people, bool) or not isinstance(max_people, numbers.Integral) or max_people < 1:
            _fail(f"max_people must be a whole number >= 1, got {max_people!r}")
        walls = scaled(walls, self._metres, "walls")
        for n in people_buckets(int(max_people)):
            for with_robot in (False, True) if robot else (False,):
                self.predictor.warmup(n, goals=goals, walls=walls, horizon=horizon, step=step, joint=joint, robot=with_robot,
                                      site=0 if self.site is None else self.site.config.max_destinations)
        self._warm_maps(int(max_people), goals, walls, horizon, step, joint)

    def _warm_maps(self, max_people: int, goals: int, walls, horizon: float, step: float, joint: bool) -> None:
        """Have the Predictor build its state estimate's maps for every number of grid points a track
        can have (1 .. the grid's length; cached per time base, sfmnn.predict.histories), so that a
        track's first call with a new count does not pay for them inside the loop."""
        offsets = self._grid_offsets()
        g = len(offsets)
        counts = np.arange(1, g + 1)
        walk = np.stack([offsets * 1.0, offsets * 0.5], -1)  # 1.1 m/s, the last point at the origin
        pos = np.where((np.arange(g) >= g - counts[:, None])[..., None], walk[None], np.nan) + np.stack([np.zeros(g), 2.0 * counts], -1)[:, None]
        gs = None if goals == 0 else np.stack([np.linspace(5, 6, goals), np.full(goals, 5.0)], -1)
        for rows in np.array_split(np.arange(g), math.ceil(g / max_people)):  # batches of a size warmed up
            times = np.broadcast_to(offsets, (len(rows), g))
            self.predictor.predict(pos[rows], times=times, walls=walls, goals=gs, horizon=horizon, step=step, joint=joint)
            if self.site is not None:  # the site goals' filter reads a grid of its own
                ahead = np.zeros((len(rows), 4, 2)) + [20.0, 0.0]
                ones = np.ones((len(rows), 4))
                self.predictor.predict(pos[rows], times=times, horizon=horizon, step=step, site=Destinations(ahead, ones, ones, ones))


__all__ = ["PredictionStream", "people_buckets"]
