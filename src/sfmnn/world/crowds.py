"""Crowd layouts (issue 15): walls plus flows of walkers, each from a start area to a goal area.

Coordinates in m. A walker of a flow starts at a uniform point of the flow's start area and walks to
a uniform point of its goal area (the plaza: random goals across the whole square).

- corridor: a straight corridor along x, walls on both sides; two flows starting all along it, bound
  east and west (bidirectional flow; lanes form).
- crossing: two corridors crossing at 90 degrees; a west-to-east and a south-to-north flow.
- bottleneck: a room on the left with a door of `door` m in its right wall; everyone walks through it
  to an area beyond.
- plaza: an open square, random starts and goals in it.

A layout from a scene file (sfmnn.world.crowd_scene) adds polygons: the walkable area and obstacles
(their edges are among the walls), spawn and goal areas of any shape (Region), and how many walkers
each flow has. Start places are the sites of one square lattice (SPACING m apart, so that no two
bodies overlap) inside a flow's start area at least half a spacing from its edges and from every
wall, outside the obstacles; goals are uniform points of the goal area outside the obstacles.
"""

from dataclasses import dataclass, field

import numpy as np

from sfmnn.errors import InputError
from sfmnn.world.scenes import Area, build, polyline_segments

SPACING = 0.75  # m between start sites (> the largest body diameter, 0.7 m)


@dataclass(frozen=True)
class Region:
    """A polygon area: its ring (K, 2) m, K >= 3, not closed (the last point is not the first again)."""

    name: str
    ring: np.ndarray = field(repr=False)

    @property
    def centroid(self) -> np.ndarray:
        """A point inside it (shapely's representative point: the centroid of a concave shape may lie outside), (2,) m."""
        from shapely import Polygon

        q = Polygon(self.ring).representative_point()
        return np.array([q.x, q.y])


def ring(area) -> np.ndarray:
    """An Area's (rectangle) or a Region's ring (K, 2) m, counter-clockwise for a rectangle."""
    if isinstance(area, Region):
        return np.asarray(area.ring, dtype=np.float64)
    (x0, y0), (x1, y1) = area.lo, area.hi
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


@dataclass(frozen=True)
class Flow:
    """Walkers that start in `start` and walk to a point of `goal` (each an Area or a Region)."""

    start: Area | Region
    goal: Area | Region
    name: str = ""  # "" : "start -> goal"

    @property
    def label(self) -> str:
        return self.name or f"{self.start.name} -> {self.goal.name}"


@dataclass(frozen=True)
class CrowdLayout:
    """Walls (W, 2, 2) m and the flows walkers are drawn from; with a scene file's polygons: the
    walkable area (a ring (K, 2) m; None: anywhere) and obstacles (rings), whose edges are among the
    walls, and the walkers per flow (None: split evenly, see flow_counts)."""

    name: str
    walls: np.ndarray = field(repr=False)
    flows: tuple[Flow, ...]
    size: dict = field(default_factory=dict)  # the builder's arguments, for the record
    walkable: np.ndarray | None = field(default=None, repr=False)
    obstacles: tuple[np.ndarray, ...] = field(default=(), repr=False)
    counts: tuple[int, ...] | None = None
    extra_walls: np.ndarray | None = field(default=None, repr=False)  # scene files: the walls not on a polygon's edge (None: all)

    def navigator(self):
        from sfmnn.world.navigation import build_navigator

        anchors = np.array([a.centroid for f in self.flows for a in (f.start, f.goal)]).reshape(-1, 2)
        return build_navigator(self.walls, anchors=anchors)

    def flow_counts(self, n: int | None = None) -> np.ndarray:
        """Walkers per flow (F,): the layout's counts, or n split evenly (the first n mod F flows one more)."""
        if self.counts is not None:
            return np.asarray(self.counts, dtype=np.int64)
        if n is None:
            raise InputError(f"layout {self.name}: its flows have no counts; say how many walkers (--peds)")
        f = len(self.flows)
        return np.array([n // f + (k < n % f) for k in range(f)], dtype=np.int64)

    def free(self, points: np.ndarray, clearance: float = 0.0) -> np.ndarray:
        """Which points (M, 2) m lie in the walkable area, outside every obstacle and at least
        `clearance` m from every wall: (M,) bool."""
        import shapely

        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        ok = np.ones(len(pts), bool)
        if self.walkable is not None:
            ok &= shapely.contains_xy(shapely.Polygon(self.walkable), pts[:, 0], pts[:, 1])
        for ob in self.obstacles:
            ok &= ~shapely.contains_xy(shapely.Polygon(ob), pts[:, 0], pts[:, 1])
        if clearance > 0 and len(self.walls) and len(pts):
            ok &= shapely.distance(shapely.MultiLineString(list(self.walls)), shapely.points(pts)) >= clearance - 1e-9
        return ok

    def start_sites(self, k: int, spacing: float = SPACING) -> np.ndarray:
        """Flow k's start places as lattice indices (M, 2) int64 (the site is index x spacing m): at
        least spacing / 2 from the start area's edges and from every wall, outside the obstacles."""
        area = self.flows[k].start
        if isinstance(area, Region):
            import shapely

            r = ring(area)
            lo, hi = r.min(axis=0) / spacing, r.max(axis=0) / spacing
            grid = _lattice(np.ceil(lo - 1e-9), np.floor(hi + 1e-9))
            pts = grid * spacing
            poly = shapely.Polygon(r)
            inside = shapely.contains_xy(poly, pts[:, 0], pts[:, 1])
            inside &= shapely.distance(poly.exterior, shapely.points(pts)) >= spacing / 2 - 1e-9
            grid = grid[inside]
        else:
            lo, hi = np.asarray(area.lo) / spacing + 0.5, np.asarray(area.hi) / spacing - 0.5
            grid = _lattice(np.ceil(lo - 1e-9), np.floor(hi + 1e-9))
        return grid[self.free(grid * spacing, spacing / 2)] if len(grid) else grid

    def goal_points(self, k: int, rng: np.random.Generator, n: int) -> np.ndarray:
        """n uniform points (n, 2) m of flow k's goal area outside the obstacles (and inside the
        walkable area): uniform in its bounding box, those outside drawn again."""
        area = self.flows[k].goal
        r = ring(area)
        lo, hi = r.min(axis=0), r.max(axis=0)
        out = np.zeros((0, 2))
        for _ in range(1000):
            if len(out) >= n:
                break
            p = lo + rng.uniform(size=(n - len(out), 2)) * (hi - lo)
            if isinstance(area, Region) or self.walkable is not None or self.obstacles:
                import shapely

                p = p[shapely.contains_xy(shapely.Polygon(r), p[:, 0], p[:, 1]) & self.free(p)]
            out = np.concatenate([out, p])
        if len(out) < n:
            raise InputError(f"layout {self.name}: the goal area '{area.name}' has no free point (inside an obstacle?)")
        return out

    def fit_problem(self, n: int | None = None, spacing: float = SPACING) -> str | None:
        """Why n walkers (or the layout's counts) do not fit the start places, or None: each flow's
        count within its area's sites, and flows whose areas share sites within their union's."""
        return _fit_problem(self, self.flow_counts(n), self._site_sets(spacing), spacing)

    def most_walkers(self, spacing: float = SPACING) -> int:
        """The most walkers that fit the start places when split evenly over the flows (--peds)."""
        sites = self._site_sets(spacing)
        bare = CrowdLayout(self.name, self.walls, self.flows)  # no counts: split evenly
        lo, hi = 0, len(set().union(*sites))  # each flow's count grows with n: bisect for the last n that fits
        while lo < hi:
            mid = (lo + hi + 1) // 2
            lo, hi = (mid, hi) if _fit_problem(self, bare.flow_counts(mid), sites, spacing) is None else (lo, mid - 1)
        return lo

    def _site_sets(self, spacing: float) -> list[set]:
        return [set(map(tuple, self.start_sites(k, spacing))) for k in range(len(self.flows))]


def _fit_problem(layout: CrowdLayout, counts, sites: list[set], spacing: float) -> str | None:
    for k, (c, s) in enumerate(zip(counts, sites)):
        if c > len(s):
            f = layout.flows[k]
            return (f"flow '{f.label}': {c} walkers do not fit the {len(s)} start places of its start area '{f.start.name}' "
                    f"({spacing} m apart, clear of walls)")
    group = list(range(len(sites)))  # flows whose start places overlap, joined (few flows: quadratic is fine)
    for a in range(len(sites)):
        for b in range(a):
            if group[a] != group[b] and sites[a] & sites[b]:
                ga, gb = group[a], group[b]
                group = [gb if g == ga else g for g in group]
    for g in set(group):
        members = [k for k in range(len(sites)) if group[k] == g]
        union = set().union(*(sites[k] for k in members))
        if len(members) > 1 and sum(counts[k] for k in members) > len(union):
            names = ", ".join(dict.fromkeys(f"'{layout.flows[k].start.name}'" for k in members))
            return f"{sum(int(counts[k]) for k in members)} walkers do not fit the {len(union)} start places of the start area(s) {names}"
    return None


def _lattice(lo, hi) -> np.ndarray:
    """Integer lattice points (M, 2) int64 from lo to hi (inclusive) per axis, x outermost."""
    axes = [np.arange(lo[i], hi[i] + 1) for i in (0, 1)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 2).astype(np.int64)


def corridor(length: float = 20.0, width: float = 4.0, area_depth: float = 3.0) -> CrowdLayout:
    """Along x from 0 to `length`, y from 0 to `width`, open ends: everyone starts anywhere in it,
    bound (each at random) for `area_depth` m beyond its east end or beyond its west end."""
    if not (length > 0 and width > 0 and area_depth > 0):
        raise InputError(f"corridor: need length, width and area_depth > 0, got {length}, {width}, {area_depth}")
    walls = polyline_segments(((-area_depth, 0.0), (length + area_depth, 0.0)), ((-area_depth, width), (length + area_depth, width)))
    inside = Area("corridor", (0.0, 0.0), (length, width))
    flows = (Flow(inside, Area("beyond east", (length, 0.0), (length + area_depth, width))),
             Flow(inside, Area("beyond west", (-area_depth, 0.0), (0.0, width))))
    return CrowdLayout("corridor", walls, flows, {"length": length, "width": width, "area_depth": area_depth})


def crossing(width: float = 4.0, arm: float = 12.0, area_depth: float = 3.0) -> CrowdLayout:
    """Corridors `width` m wide along x and y crossing at the origin, arms `arm` m long; flows from the
    west arm to the east end and from the south arm to the north end (starts up to 1 m short of the
    junction)."""
    if not (width > 0 and arm > width / 2 + max(area_depth, 1.0) and area_depth > 0):
        raise InputError(f"crossing: need width > 0, area_depth > 0 and arm > width/2 + max(area_depth, 1 m), got {width}, {arm}, {area_depth}")
    h = width / 2
    walls = polyline_segments(*[((sx * arm, sy * h), (sx * h, sy * h), (sx * h, sy * arm)) for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))])
    flows = (Flow(Area("west arm", (-arm, -h), (-h - 1.0, h)), Area("east end", (arm - area_depth, -h), (arm, h))),
             Flow(Area("south arm", (-h, -arm), (h, -h - 1.0)), Area("north end", (-h, arm - area_depth), (h, arm))))
    return CrowdLayout("crossing", walls, flows, {"width": width, "arm": arm, "area_depth": area_depth})


def bottleneck(room: float = 8.0, door: float = 1.0, beyond: float = 4.0) -> CrowdLayout:
    """A closed room x in [-room, 0], y in [-room/2, room/2], a door `door` m wide centred in its right
    wall (x = 0), and a goal area `beyond` m past it."""
    if not (room > 0 and 0 < door < room and beyond >= 2.0):
        raise InputError(f"bottleneck: need room > 0, 0 < door < room and beyond >= 2 m, got {room}, {door}, {beyond}")
    h, d = room / 2, door / 2
    walls = polyline_segments(((0.0, d), (0.0, h), (-room, h), (-room, -h), (0.0, -h), (0.0, -d)))
    flows = (Flow(Area("room", (-room, -h), (-1.0, h)), Area("beyond", (beyond - 1.0, -h), (beyond, h))),)
    return CrowdLayout("bottleneck", walls, flows, {"room": room, "door": door, "beyond": beyond})


def plaza(side: float = 20.0) -> CrowdLayout:
    """An open square of `side` m; start and goal uniform over it."""
    if not side > 0:
        raise InputError(f"plaza: need side > 0, got {side}")
    square = Area("plaza", (0.0, 0.0), (side, side))
    return CrowdLayout("plaza", np.zeros((0, 2, 2)), (Flow(square, square),), {"side": side})


LAYOUTS = {"corridor": corridor, "crossing": crossing, "bottleneck": bottleneck, "plaza": plaza}
SCALED = {"corridor": ("length", "width"), "crossing": ("width", "arm"), "bottleneck": ("room",), "plaza": ("side",)}  # what --size scales
LENGTH_WIDTH = {"corridor": ("length", "width"), "crossing": ("arm", "width"), "bottleneck": ("room", "room"), "plaza": ("side", "side")}


def layout_size(name: str, scale: float | None = None, width: float | None = None, length: float | None = None) -> dict:
    """A built-in layout's size arguments from `sfmnn simulate crowd`'s --size (a factor on its
    lengths, SCALED; not the door), --width and --length (m; LENGTH_WIDTH: the crossing's length is
    an arm's, the bottleneck's and the plaza's are the side of their square)."""
    import inspect

    if name not in LAYOUTS:
        return {}
    size = {}
    if scale is not None:
        defaults = {k: v.default for k, v in inspect.signature(LAYOUTS[name]).parameters.items()}
        size = {k: defaults[k] * scale for k in SCALED[name]}
    along, across = LENGTH_WIDTH[name]
    if along == across and width is not None and length is not None and width != length:
        raise InputError(f"the {name} is a square: give --length or --width (its side), not two different ones")
    for key, value in ((along, length), (across, width)):
        if value is not None:
            size[key] = float(value)
    return size


def make_layout(name: str, **size) -> CrowdLayout:
    """The layout called `name` with optional size arguments."""
    return build(LAYOUTS, "crowd layout", name, **size)


__all__ = ["LAYOUTS", "SPACING", "CrowdLayout", "Flow", "Region", "bottleneck", "corridor", "crossing", "layout_size", "make_layout", "plaza", "ring"]
