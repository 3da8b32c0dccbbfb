"""Crowd layouts (issue 15): walls plus flows of walkers, each from a start area to a goal area.

Coordinates in m. A walker of a flow starts at a uniform point of the flow's start area and walks to
a uniform point of its goal area (the plaza: random goals across the whole square).

- corridor: a straight corridor along x, walls on both sides; two flows starting all along it, bound
  east and west (bidirectional flow; lanes form).
- crossing: two corridors crossing at 90 degrees; a west-to-east and a south-to-north flow.
- bottleneck: a room on the left with a door of `door` m in its right wall; everyone walks through it
  to an area beyond.
- plaza: an open square, random starts and goals in it.
"""

from dataclasses import dataclass, field

import numpy as np

from sfmnn.errors import InputError
from sfmnn.world.scenes import Area, build, polyline_segments


@dataclass(frozen=True)
class Flow:
    """Walkers that start in `start` and walk to a point of `goal`."""

    start: Area
    goal: Area


@dataclass(frozen=True)
class CrowdLayout:
    """Walls (W, 2, 2) m and the flows walkers are drawn from (each walker picks one uniformly)."""

    name: str
    walls: np.ndarray = field(repr=False)
    flows: tuple[Flow, ...]
    size: dict = field(default_factory=dict)  # the builder's arguments, for the record

    def navigator(self):
        from sfmnn.world.navigation import build_navigator

        anchors = np.array([a.centroid for f in self.flows for a in (f.start, f.goal)]).reshape(-1, 2)
        return build_navigator(self.walls, anchors=anchors)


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


def make_layout(name: str, **size) -> CrowdLayout:
    """The layout called `name` with optional size arguments."""
    return build(LAYOUTS, "crowd layout", name, **size)


__all__ = ["LAYOUTS", "CrowdLayout", "Flow", "bottleneck", "corridor", "crossing", "make_layout", "plaza"]
