"""A place's destinations, learned online from the walkers already seen (issue 27, DESIGN 2.12).

    site = sfmnn.Site(time_scale=3600.0)                 # forget on a 1 h time scale
    site.add_track(times, positions)                     # each finished track: (T,) s, (T, 2) m
    site.destinations().points                           # (K, 2) m, most visited first
    site.save("hall.sfmnn"); sfmnn.Site.load("hall.sfmnn")

Where people end (and start) their tracks repeats: doors, shop entrances, street ends. Each finished
track that travelled at least `min_travel` m gives two points, its end and its start, at its end
time. A point joins the nearest destination closer than `radius` m (its centre moves to the
weighted mean), else it founds a new one. Counts decay as exp(-age / time_scale): a destination
nobody uses fades, and past `max_kept` the weakest is dropped. Every destination carries its count
(evidence), its spread (the std of its points, m) and the std of its centre, which shrinks with the
count from the prior spread `prior_spread` as if `prior_count` points had been seen at that spread:
a destination seen once is uncertain by `prior_spread` / sqrt(1 + prior_count) and counts little.

The site also counts, per `flow_cell` m cell and heading sector, where the walkers who passed
there in that direction went (and, walking backwards, where they came from): `destinations_for`
gives each walker counts of its own, the flows of its cell and the eight around it plus `flow_prior`
pseudo-walkers spread as the destinations' counts.

`destinations(at)` reads the state at time `at` (s, the tracks' clock; default: the latest end
seen): the `max_destinations` with a decayed count of at least `min_count`. The file keeps the
destinations, the settings and the area the tracks covered, so that a site learned elsewhere
(another place's coordinates) is refused by `check_area`, not silently used.

`SiteModel` is Site under the issue's name.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from sfmnn import files
from sfmnn.errors import DataFileError, InputError

KIND = "site"
VERSION = 1
AREA_MARGIN = 10.0  # m: tracks within this of the site's learned area overlap it


def _fail(message: str):
    raise InputError(message)


@dataclass(frozen=True)
class SiteConfig:
    """How destinations are learned (defaults chosen on the five ETH/UCY scenes' online protocol, docs/site.md)."""

    time_scale: float = 3600.0  # s: a count decays as exp(-age / time_scale) (math.inf: never forget)
    radius: float = 2.0  # m: a point closer than this to a destination's centre joins it
    min_travel: float = 2.0  # m: tracks whose end is closer than this to their start teach nothing (standing, milling)
    min_count: float = 2.0  # decayed count a destination needs to be used
    max_destinations: int = 12  # at most this many are read out (most visited first)
    max_kept: int = 64  # destinations kept while learning (the weakest dropped beyond)
    prior_count: float = 1.0  # pseudo-points at prior_spread behind every destination's centre
    prior_spread: float = 1.0  # m: the std of a destination's points before any is seen
    use_starts: bool = True  # a track's start point is a destination too (entrances are exits)
    flow_cell: float = 1.0  # m: side of the cells in which the site counts where walkers passing through went
    flow_bins: int = 8  # heading sectors per cell
    flow_prior: float = 1.0  # pseudo-walkers per walker spread as the destinations' counts (inf: the counts alone, no flows)

    def __post_init__(self):
        for name in ("time_scale", "radius", "prior_spread", "flow_cell", "flow_prior"):
            v = getattr(self, name)
            if not (isinstance(v, numbers.Real) and v > 0 and not math.isnan(v)):
                _fail(f"site: {name} must be a number > 0, got {v!r}")
        for name in ("min_travel", "min_count", "prior_count"):
            v = getattr(self, name)
            if not (isinstance(v, numbers.Real) and math.isfinite(v) and v >= 0):
                _fail(f"site: {name} must be a finite number >= 0, got {v!r}")
        for name in ("max_destinations", "max_kept", "flow_bins"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < 1:
                _fail(f"site: {name} must be a whole number >= 1, got {v!r}")


class Destinations(NamedTuple):
    """A site's destinations at one time, most visited first (K may be 0)."""

    points: np.ndarray  # (K, 2) m, the centres
    counts: np.ndarray  # (K,) decayed number of track ends and starts seen there
    spread: np.ndarray  # (K,) m, std of the points around the centre (with the prior's pseudo-points)
    centre_sd: np.ndarray  # (K,) m, std of the centre itself: spread / sqrt(count + prior_count)
    ids: np.ndarray | None = None  # (K,) int, each destination's id in its site (None: not from a site)


class Site:
    """A place's destinations learned from finished tracks (module docstring). Keyword arguments
    are SiteConfig's fields; or pass config=SiteConfig(...)."""

    def __init__(self, config: SiteConfig | None = None, **settings):
        if config is not None and settings:
            _fail("site: give either config or keyword settings, not both")
        if config is not None and not isinstance(config, SiteConfig):
            _fail(f"site: config must be a sfmnn.predict.site.SiteConfig, got {type(config).__name__}")
        try:
            self.config = config or SiteConfig(**settings)
        except TypeError as exc:
            raise InputError(f"site: {exc}") from None
        self._centre = np.zeros((0, 2))  # (C, 2) m
        self._count = np.zeros(0)  # (C,) count at self._time
        self._m2 = np.zeros(0)  # (C,) decayed sum of squared distances to the centre, m^2
        self._ids = np.zeros(0, np.int64)  # (C,) each destination's id (never reused)
        self._next_id = 0
        self._flow: dict = {}  # (cell x, cell y, heading sector) -> {destination id: count / self._scale}
        self._scale = 1.0  # the flows' common decay factor since they were last renormalised
        self._time = -math.inf  # s: when the counts were last decayed to
        self._area = np.array([np.inf, np.inf, -np.inf, -np.inf])  # x_min, y_min, x_max, y_max of the points, m
        self.tracks = 0  # tracks learned from
        self.source: str | None = None  # the file this site was loaded from (named in refusals)

    # -- learning ---------------------------------------------------------------------------------

    def add_track(self, times, positions) -> bool:
        """Learn from one finished track: times (T,) s increasing, positions (T, 2) m (NaN rows are
        skipped). Returns whether it taught anything (False: too short a travel). Tracks should come
        in the order they end; one ending before the latest seen is learned at that latest time."""
        t = np.asarray(times, dtype=np.float64).reshape(-1)
        p = np.asarray(positions, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] != t.shape[0]:
            _fail(f"add_track: positions must be (T, 2) m for the {t.shape[0]} times, got shape {p.shape}")
        ok = np.isfinite(t) & np.isfinite(p).all(axis=1)
        if ok.sum() < 2:
            return False
        t, p = t[ok], p[ok]
        if np.any(np.diff(t) < 0):
            _fail("add_track: times must increase (oldest sample first)")
        start, end = p[0], p[-1]
        if np.hypot(*(end - start)) < self.config.min_travel:
            return False
        self._decay_to(max(float(t[-1]), self._time))
        end_id = self._join(end)
        start_id = self._join(start) if self.config.use_starts else None
        if math.isfinite(self.config.flow_prior):
            self._add_flow(p, end_id, start_id)
        self._area = np.concatenate([np.minimum(self._area[:2], p.min(0)), np.maximum(self._area[2:], p.max(0))])
        self.tracks += 1
        return True

    def _decay_to(self, t: float) -> None:
        if math.isfinite(self._time) and t > self._time and math.isfinite(self.config.time_scale):
            f = math.exp(-(t - self._time) / self.config.time_scale)
            self._count, self._m2 = self._count * f, self._m2 * f
            self._scale *= f
            if self._scale < 1e-100:  # renormalise the flows before their stored values overflow
                self._flow = {key: {j: c * self._scale for j, c in row.items()} for key, row in self._flow.items()}
                self._scale = 1.0
        self._time = t

    def _cells(self, p: np.ndarray, d: np.ndarray) -> np.ndarray:
        """(cell x, cell y, heading sector) (M, 3) int of positions p (M, 2) m moving along d (M, 2)."""
        c = self.config
        sector = np.floor((np.arctan2(d[:, 1], d[:, 0]) / (2 * np.pi)) * c.flow_bins + 0.5).astype(np.int64) % c.flow_bins
        return np.concatenate([np.floor(p / c.flow_cell).astype(np.int64), sector[:, None]], axis=1)

    def _add_flow(self, p: np.ndarray, end_id: int, start_id: int | None) -> None:
        """Count, in every cell and heading sector the track passed through, that it went to end_id (and,
        walking it backwards, to start_id); each cell and sector once per track."""
        d = np.diff(p, axis=0)
        moved = np.hypot(d[:, 0], d[:, 1]) > 1e-6
        if not moved.any():
            return
        cells = self._cells(p[:-1][moved], d[moved])
        half = self.config.flow_bins // 2
        back = cells.copy()
        back[:, 2] = (back[:, 2] + half) % self.config.flow_bins
        for keys, dest in ((cells, end_id), (back, start_id)):
            if dest is None:
                continue
            for key in {tuple(k) for k in keys.tolist()}:
                row = self._flow.setdefault(key, {})
                row[dest] = row.get(dest, 0.0) + 1.0 / self._scale

    def destinations_for(self, positions, velocities, at: float | None = None) -> Destinations:
        """`destinations(at)` for N walkers at positions (N, 2) m moving with velocities (N, 2) m/s, with
        counts (N, K) of their own: how many past walkers passing through each one's cell (and the
        eight around it) in its heading sector went to each destination, plus `flow_prior` pseudo-walkers
        spread as the destinations' counts (flow_prior inf: the destinations' counts for everyone)."""
        d = self.destinations(at)
        p = np.asarray(positions, np.float64).reshape(-1, 2)
        n, k = p.shape[0], len(d.counts)
        points = np.broadcast_to(d.points, (n, k, 2))
        if not math.isfinite(self.config.flow_prior) or k == 0:
            return d._replace(points=points, counts=np.broadcast_to(d.counts, (n, k)))
        decay = self._scale
        if at is not None and math.isfinite(self._time) and at > self._time and math.isfinite(self.config.time_scale):
            decay *= math.exp(-(float(at) - self._time) / self.config.time_scale)
        column = {int(j): i for i, j in enumerate(d.ids)}
        counts = np.broadcast_to(self.config.flow_prior * d.counts / d.counts.sum(), (n, k)).copy()
        cells = self._cells(p, np.asarray(velocities, np.float64).reshape(-1, 2))
        for i, (cx, cy, b) in enumerate(cells.tolist()):
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    for j, c in self._flow.get((cx + dx, cy + dy, b), {}).items():
                        if j in column:
                            counts[i, column[j]] += c * decay
        return d._replace(points=points, counts=counts)

    def _join(self, x: np.ndarray) -> int:
        """Add one point x (2,) m: to the nearest destination within radius, else a new one; returns its id."""
        if len(self._count):
            d = np.hypot(*(self._centre - x).T)
            j = int(np.argmin(d))
            if d[j] < self.config.radius:
                w = self._count[j] + 1.0
                delta = x - self._centre[j]
                self._centre[j] = self._centre[j] + delta / w
                self._m2[j] += float(delta @ (x - self._centre[j]))  # Welford's update, weighted
                self._count[j] = w
                return int(self._ids[j])
        self._centre = np.vstack([self._centre, x[None]])
        self._count = np.append(self._count, 1.0)
        self._m2 = np.append(self._m2, 0.0)
        self._ids = np.append(self._ids, self._next_id)
        self._next_id += 1
        if len(self._count) > self.config.max_kept:
            keep = np.argsort(-self._count, kind="stable")[: self.config.max_kept]
            keep.sort()
            self._centre, self._count, self._m2, self._ids = self._centre[keep], self._count[keep], self._m2[keep], self._ids[keep]
        return self._next_id - 1

    # -- reading ----------------------------------------------------------------------------------

    def destinations(self, at: float | None = None) -> Destinations:
        """The destinations at time `at` s (default: the latest track end seen; never earlier than
        that), most visited first: at most max_destinations, each with a count >= min_count."""
        c = self.config
        count = self._count
        if at is not None and math.isfinite(self._time) and at > self._time and math.isfinite(c.time_scale):
            count = count * math.exp(-(float(at) - self._time) / c.time_scale)
        use = np.flatnonzero(count >= max(c.min_count, 1e-12))
        use = use[np.argsort(-count[use], kind="stable")][: c.max_destinations]
        n = count[use] + c.prior_count
        spread = np.sqrt((self._m2[use] * (count[use] / np.maximum(self._count[use], 1e-300)) + c.prior_count * c.prior_spread**2)
                         / np.maximum(n, 1e-300))
        return Destinations(self._centre[use].copy(), count[use].copy(), spread, spread / np.sqrt(np.maximum(n, 1e-300)), self._ids[use].copy())

    @property
    def area(self) -> np.ndarray | None:
        """(x_min, y_min, x_max, y_max) m of the tracks learned from (None: none yet)."""
        return None if not np.isfinite(self._area).all() else self._area.copy()

    def check_area(self, positions) -> None:
        """InputError (naming the site's file) if the finite positions (..., 2) m lie nowhere near the
        area the site was learned on (more than AREA_MARGIN m outside it): another place's coordinates."""
        area = self.area
        p = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        p = p[np.isfinite(p).all(axis=1)]
        if area is None or not len(p):
            return
        lo, hi = p.min(0), p.max(0)
        if (lo > area[2:] + AREA_MARGIN).any() or (hi < area[:2] - AREA_MARGIN).any():
            where = f"site file {self.source}" if self.source else "the site"
            _fail(f"{where} was learned on x {area[0]:.1f}..{area[2]:.1f} m, y {area[1]:.1f}..{area[3]:.1f} m; the tracks lie at "
                  f"x {lo[0]:.1f}..{hi[0]:.1f} m, y {lo[1]:.1f}..{hi[1]:.1f} m (no overlap): a site from another place's coordinates?")

    def copy(self) -> Site:
        new = Site(self.config)
        new._centre, new._count, new._m2, new._ids = self._centre.copy(), self._count.copy(), self._m2.copy(), self._ids.copy()
        new._next_id, new._flow, new._scale = self._next_id, {key: dict(row) for key, row in self._flow.items()}, self._scale
        new._time, new._area, new.tracks, new.source = self._time, self._area.copy(), self.tracks, self.source
        return new

    def __repr__(self) -> str:
        return f"Site({len(self.destinations().points)} destinations from {self.tracks} tracks)"

    # -- files ------------------------------------------------------------------------------------

    def save(self, path) -> Path:
        """Write the site as an sfmnn file (safetensors + JSON, no pickle)."""
        meta = {"config": {k: (None if isinstance(v, float) and math.isinf(v) else v) for k, v in asdict(self.config).items()},
                "time": None if not math.isfinite(self._time) else self._time, "tracks": self.tracks,
                "area": None if self.area is None else [float(a) for a in self._area]}
        flows = [(key, j, c * self._scale) for key, row in self._flow.items() for j, c in row.items()]
        tensors = {"centre": self._centre.astype(np.float64), "count": self._count.astype(np.float64), "m2": self._m2.astype(np.float64),
                   "ids": self._ids.astype(np.int64),
                   "flow_cell": np.array([f[0] for f in flows], np.int64).reshape(-1, 3),
                   "flow_destination": np.array([f[1] for f in flows], np.int64), "flow_count": np.array([f[2] for f in flows], np.float64)}
        meta["next_id"] = self._next_id
        return files.save(path, tensors, KIND, VERSION, meta)

    @classmethod
    def load(cls, path) -> Site:
        """The site of an sfmnn site file (DataFileError naming the file for anything unexpected)."""
        path = Path(path)
        tensors, meta = files.load(path, KIND, VERSION)
        centre = files.require(path, tensors, "centre", (None, 2), np.float64)
        count = files.require(path, tensors, "count", (centre.shape[0],), np.float64)
        m2 = files.require(path, tensors, "m2", (centre.shape[0],), np.float64)
        ids = files.require(path, tensors, "ids", (centre.shape[0],), np.int64)
        flow_cell = files.require(path, tensors, "flow_cell", (None, 3), np.int64)
        flow_dest = files.require(path, tensors, "flow_destination", (flow_cell.shape[0],), np.int64)
        flow_count = files.require(path, tensors, "flow_count", (flow_cell.shape[0],), np.float64)
        if not (np.isfinite(flow_count).all() and (flow_count >= 0).all()):
            raise DataFileError(path, "flow counts must be finite and >= 0")
        if not (np.isfinite(centre).all() and np.isfinite(count).all() and (count >= 0).all() and np.isfinite(m2).all() and (m2 >= 0).all()):
            raise DataFileError(path, "destinations must be finite, with counts and spreads >= 0")
        raw = meta.get("config")
        if not isinstance(raw, dict) or set(raw) != set(SiteConfig.__dataclass_fields__):
            raise DataFileError(path, "site settings are missing or unknown")
        raw = {k: (math.inf if k in ("time_scale", "flow_prior") and v is None else v) for k, v in raw.items()}
        try:
            config = SiteConfig(**raw)
        except InputError as exc:
            raise DataFileError(path, str(exc)) from None
        t, tracks, area, next_id = meta.get("time"), meta.get("tracks"), meta.get("area"), meta.get("next_id")
        if not ((t is None or files.is_number(t)) and isinstance(tracks, int) and tracks >= 0 and isinstance(next_id, int)
                and (len(ids) == 0 or int(ids.max()) < next_id)
                and (area is None or (isinstance(area, list) and len(area) == 4 and all(files.is_number(a) for a in area)))):
            raise DataFileError(path, "site metadata (time, tracks, area) is malformed")
        site = cls(config)
        site._centre, site._count, site._m2, site._ids, site._next_id = centre.copy(), count.copy(), m2.copy(), ids.copy(), next_id
        for key, j, c in zip(flow_cell.tolist(), flow_dest.tolist(), flow_count.tolist()):
            site._flow.setdefault(tuple(key), {})[j] = c
        site._time = -math.inf if t is None else float(t)
        site._area = np.array([np.inf, np.inf, -np.inf, -np.inf]) if area is None else np.asarray(area, np.float64)
        site.tracks, site.source = tracks, str(path)
        return site


class SiteModel(Site):
    """Site under the issue's name (a Site in every respect; `Site.load` gives a Site)."""

__all__ = ["AREA_MARGIN", "Destinations", "Site", "SiteConfig", "SiteModel"]
