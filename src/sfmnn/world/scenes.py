"""Scenes: walls plus named waypoint areas. Builders for `open`, `cross` and `hallway`.

Coordinates in m. A scene with no areas (`open`) places start and goal by the paper's open-space rule
(see sfmnn.data.simulate); a scene with areas starts pedestrians in one of its start areas and sends them to
the centroid of one of its goal areas (never the area they started in).
"""

from dataclasses import dataclass, field

import numpy as np

from sfmnn.errors import InputError


@dataclass(frozen=True)
class Area:
    """An axis-aligned rectangle: lo = (x_min, y_min), hi = (x_max, y_max), m."""

    name: str
    lo: tuple[float, float]
    hi: tuple[float, float]

    @property
    def centroid(self) -> np.ndarray:
        return (np.asarray(self.lo) + np.asarray(self.hi)) / 2


@dataclass(frozen=True)
class Scene:
    """Walls (W, 2, 2) m, waypoint areas, and which areas pedestrians start in and walk to."""

    name: str
    walls: np.ndarray = field(repr=False)
    areas: tuple[Area, ...] = ()
    starts: tuple[int, ...] = ()  # indices into areas
    goals: tuple[int, ...] = ()  # indices into areas
    size: dict = field(default_factory=dict)  # the builder's arguments, for the record

    def navigator(self):
        """The scene's visibility graph (navigation.Navigator), pruned to what its areas can reach."""
        from sfmnn.world.navigation import build_navigator

        anchors = np.array([a.centroid for a in self.areas]).reshape(-1, 2)
        return build_navigator(self.walls, anchors=anchors if len(anchors) else None)

    @property
    def goal_points(self) -> np.ndarray:
        """Centroids of the goal areas, (K, 2) m."""
        return np.array([self.areas[k].centroid for k in self.goals]).reshape(-1, 2)


def polyline_segments(*polylines) -> np.ndarray:
    segs = [(a, b) for line in polylines for a, b in zip(line[:-1], line[1:])]
    return np.asarray(segs, dtype=np.float64).reshape(-1, 2, 2)


def open_scene() -> Scene:
    """No walls; goal at the origin (the paper's Net1 data)."""
    return Scene("open", np.zeros((0, 2, 2)))


def cross(width: float = 3.0, arm: float = 10.0, area_depth: float = 2.0) -> Scene:
    """Two corridors `width` m wide crossing at the origin, arms `arm` m from the centre, closed ends.

    Four waypoint areas (north, east, south, west) fill the last `area_depth` m of each arm.
    """
    if not (width > 0 and arm > width / 2 + area_depth and area_depth > 0):
        raise InputError(f"cross: need width > 0, area_depth > 0 and arm > width/2 + area_depth, got {width}, {arm}, {area_depth}")
    h = width / 2
    quadrant = [((sx * arm, sy * h), (sx * h, sy * h), (sx * h, sy * arm)) for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
    caps = [((-h, arm), (h, arm)), ((arm, -h), (arm, h)), ((-h, -arm), (h, -arm)), ((-arm, -h), (-arm, h))]
    walls = polyline_segments(*quadrant, *caps)
    areas = (
        Area("north", (-h, arm - area_depth), (h, arm)),
        Area("east", (arm - area_depth, -h), (arm, h)),
        Area("south", (-h, -arm), (h, -arm + area_depth)),
        Area("west", (-arm, -h), (-arm + area_depth, h)),
    )
    size = {"width": width, "arm": arm, "area_depth": area_depth}
    return Scene("cross", walls, areas, starts=(0, 1, 2, 3), goals=(0, 1, 2, 3), size=size)


def hallway(
    width: float = 3.0,
    length: float = 16.0,
    exit_width: float = 2.5,
    side_length: float = 6.0,
    left_at: float = 4.0,
    right_at: float = 9.0,
    area_depth: float = 2.0,
) -> Scene:
    """A closed hallway along +y with three exits (left, right, straight ahead), each a dead-end arm.

    The hallway spans x in [-width/2, width/2], y in [0, length]. Side corridors `exit_width` m wide
    open at y = left_at (to -x) and y = right_at (to +x) and run `side_length` m. Start area: the first
    `area_depth` m; goal areas: the last `area_depth` m of each exit.
    """
    h = width / 2
    ok = (
        width > 0 and exit_width > 0 and side_length > area_depth > 0
        and area_depth < left_at and left_at + exit_width < length and area_depth < right_at
        and right_at + exit_width < length - area_depth
    )
    if not ok:
        raise InputError("hallway: the exits must fit between the start area and the far end, all sizes > 0")
    lt, rt, e, s = left_at, right_at, exit_width, side_length
    walls = polyline_segments(
        ((-h - s, lt + e), (-h - s, lt), (-h, lt), (-h, 0.0), (h, 0.0), (h, rt), (h + s, rt), (h + s, rt + e)),
        ((-h - s, lt + e), (-h, lt + e), (-h, length), (h, length), (h, rt + e), (h + s, rt + e)),
    )
    areas = (
        Area("start", (-h, 0.0), (h, area_depth)),
        Area("left", (-h - s, lt), (-h - s + area_depth, lt + e)),
        Area("right", (h + s - area_depth, rt), (h + s, rt + e)),
        Area("ahead", (-h, length - area_depth), (h, length)),
    )
    size = dict(width=width, length=length, exit_width=exit_width, side_length=side_length,
                left_at=left_at, right_at=right_at, area_depth=area_depth)
    return Scene("hallway", walls, areas, starts=(0,), goals=(1, 2, 3), size=size)


BUILDERS = {"open": open_scene, "cross": cross, "hallway": hallway}


def build(builders: dict, what: str, name: str, **size):
    """builders[name](**size), or InputError naming `what` (scene, crowd layout) and the choices."""
    if name not in builders:
        raise InputError(f"unknown {what} {name!r}: choose one of {', '.join(builders)}")
    try:
        return builders[name](**size)
    except TypeError as exc:
        raise InputError(f"{what} {name}: {exc}") from None


def make_scene(name: str, **size) -> Scene:
    """The scene called `name` (open, cross, hallway) with optional size arguments."""
    return build(BUILDERS, "scene", name, **size)
