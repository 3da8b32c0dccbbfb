"""Scene files for crowds (`sfmnn simulate crowd --scene hall.json`): a layout's geometry and flows as
JSON or TOML, read into a CrowdLayout (sfmnn.world.crowds) and checked before anything is simulated.

A scene document (docs/simulator.md, "Scene files"); coordinates in m, every polygon a ring of [x, y]
points (closed or not, at least 3 corners; or a WKT string "POLYGON ((x y, ...))", whose holes are
obstacles):

    {"name": "hall",
     "walkable": [[0, 0], [30, 0], [30, 20], [0, 20]],        optional; its edges are walls
     "obstacles": [[[14, 9], [16, 9], [16, 11], [14, 11]]],   optional; their edges are walls
     "walls": [[[x, y], [x, y], ...]],                         optional polylines (thin walls)
     "flows": [{"name": "to the east exit",
                "spawn": {"name": "west", "polygon": [[1, 1], [8, 1], [8, 19], [1, 19]]},
                "count": 120,
                "goal": {"name": "east exit", "polygon": [[28, 8], [30, 8], [30, 12], [28, 12]]}}]}

Every flow gives a count, or none does (then `--peds` walkers are split evenly over the flows).
Checked, each failure one line naming the element: polygons valid (not self-intersecting, >= 3
corners, finite numbers); spawn and goal areas inside the walkable area; every goal reachable from
its spawn area through a passage at least 2 BODY_M wide (the walls thickened by a body's radius
leave a connected way); the walkers fit their start places (CrowdLayout.fit_problem).
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np

from sfmnn.errors import DataFileError, InputError
from sfmnn.world.crowds import CrowdLayout, Flow, Region, ring
from sfmnn.world.scenes import polyline_segments

BODY_M = 0.25  # m: the smallest body radius; a passage narrower than twice this is no way through
TOP_KEYS = {"name", "walkable", "obstacles", "walls", "flows", "size"}
FLOW_KEYS = {"name", "spawn", "goal", "count"}


def read_scene(path) -> CrowdLayout:
    """The layout in a scene file (.json, or .toml), checked (InputError / DataFileError naming the
    file and the element)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DataFileError(path, "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DataFileError(path, f"cannot read ({type(exc).__name__})") from None
    try:
        doc = tomllib.loads(text) if path.suffix.lower() == ".toml" else json.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise DataFileError(path, f"not {'TOML' if path.suffix.lower() == '.toml' else 'JSON'} ({exc})") from None
    layout = scene_layout(doc, str(path), default_name=path.stem)
    check_layout(layout, str(path))
    return layout


def scene_layout(doc, where: str = "scene", default_name: str = "scene") -> CrowdLayout:
    """A scene document (a dict, as read from JSON or TOML) as a CrowdLayout; its polygons are
    checked for validity here, the rest by check_layout."""
    if not isinstance(doc, dict):
        raise InputError(f"{where}: a scene is an object with \"flows\" (and \"walkable\", \"obstacles\", \"walls\")")
    unknown = sorted(set(doc) - TOP_KEYS)
    if unknown:
        raise InputError(f"{where}: unknown key {unknown[0]!r} (a scene has {', '.join(sorted(TOP_KEYS))})")
    name = doc.get("name", default_name)
    if not isinstance(name, str) or not name:
        raise InputError(f"{where}: \"name\" must be a non-empty text")
    walkable, holes = (None, []) if doc.get("walkable") is None else _polygon(doc["walkable"], f"{where}: the walkable area")
    obstacles = list(holes)
    items = doc.get("obstacles") or []
    if not isinstance(items, list):
        raise InputError(f"{where}: \"obstacles\" must be a list of polygons")
    for i, item in enumerate(items):
        outer, inner = _polygon(item, f"{where}: obstacle {i}")
        obstacles += [outer, *inner]
    extra = _polylines(doc.get("walls") or [], f"{where}: walls")
    flows_doc = doc.get("flows")
    if not isinstance(flows_doc, list) or not flows_doc:
        raise InputError(f"{where}: \"flows\" must be a non-empty list (each with a spawn and a goal area)")
    flows, counts = [], []
    for k, f in enumerate(flows_doc):
        if not isinstance(f, dict) or not {"spawn", "goal"} <= f.keys():
            raise InputError(f"{where}: flow {k} needs \"spawn\" and \"goal\" areas")
        bad = sorted(set(f) - FLOW_KEYS)
        if bad:
            raise InputError(f"{where}: flow {k}: unknown key {bad[0]!r} (a flow has {', '.join(sorted(FLOW_KEYS))})")
        label = f.get("name", "")
        if not isinstance(label, str):
            raise InputError(f"{where}: flow {k}: \"name\" must be a text")
        here = f"{where}: flow '{label or k}'"
        start, goal = (_region(f[key], f"{here}: its {key} area", f"flow {k} {key}") for key in ("spawn", "goal"))
        count = f.get("count")
        if count is not None and (isinstance(count, bool) or not isinstance(count, int) or count < 0):
            raise InputError(f"{here}: \"count\" must be a whole number >= 0, got {count!r}")
        flows.append(Flow(start, goal, label))
        counts.append(count)
    if any(c is None for c in counts) and any(c is not None for c in counts):
        raise InputError(f"{where}: give every flow a \"count\" or none (then --peds walkers are split evenly)")
    if counts[0] is not None and sum(counts) < 1:
        raise InputError(f"{where}: the flows' counts add up to 0 walkers")
    edges = [polyline_segments(tuple(map(tuple, np.vstack([r, r[:1]])))) for r in ([walkable] if walkable is not None else []) + obstacles]
    walls = np.concatenate([*edges, extra]).reshape(-1, 2, 2)
    size = doc.get("size") if isinstance(doc.get("size"), dict) else {}
    return CrowdLayout(name, walls, tuple(flows), size, walkable, tuple(obstacles), None if counts[0] is None else tuple(counts), extra)


def scene_document(layout: CrowdLayout) -> dict:
    """A layout as a scene document (JSON-ready; scene_layout reads it back to the same walls and flows)."""
    extra = layout.walls if layout.extra_walls is None else layout.extra_walls
    doc = {"name": layout.name, "walkable": None if layout.walkable is None else _listed(layout.walkable),
           "obstacles": [_listed(r) for r in layout.obstacles], "walls": [_listed(w) for w in np.asarray(extra).reshape(-1, 2, 2)],
           "flows": [{"name": f.name, "spawn": {"name": f.start.name, "polygon": _listed(ring(f.start))},
                      "goal": {"name": f.goal.name, "polygon": _listed(ring(f.goal))}} for f in layout.flows]}
    if layout.counts is not None:
        for f, c in zip(doc["flows"], layout.counts):
            f["count"] = int(c)
    if layout.size:
        doc["size"] = dict(layout.size)
    return doc


def check_layout(layout: CrowdLayout, where: str = "scene") -> None:
    """Spawn and goal areas inside the walkable area, every goal reachable from its spawn area, the
    layout's counts within its start places; InputError (one line naming the element) otherwise."""
    import shapely

    walkable = None if layout.walkable is None else shapely.Polygon(layout.walkable)
    for f in layout.flows:
        for what, area in (("spawn", f.start), ("goal", f.goal)):
            poly = shapely.Polygon(ring(area))
            if walkable is not None and not walkable.buffer(1e-9).covers(poly):
                raise InputError(f"{where}: flow '{f.label}': its {what} area '{area.name}' lies (partly) outside the walkable area")
    free = _free_space(layout)
    parts = list(getattr(free, "geoms", [free]))
    for f in layout.flows:
        start, goal = shapely.Polygon(ring(f.start)), shapely.Polygon(ring(f.goal))
        touched = [p for p in parts if p.intersects(start)]
        if not touched:
            raise InputError(f"{where}: flow '{f.label}': its spawn area '{f.start.name}' has no room to stand (inside obstacles or walls)")
        if not any(p.intersects(goal) for p in touched):
            raise InputError(f"{where}: flow '{f.label}': nobody can reach its goal '{f.goal.name}' from its spawn area "
                             f"'{f.start.name}' (no passage {2 * BODY_M:g} m wide between the walls)")
        if not all(p.intersects(goal) for p in touched):
            raise InputError(f"{where}: flow '{f.label}': part of its spawn area '{f.start.name}' is cut off from its goal "
                             f"'{f.goal.name}' (no passage {2 * BODY_M:g} m wide between the walls)")
    if layout.counts is not None:
        problem = layout.fit_problem()
        if problem:
            raise InputError(f"{where}: {problem}; enlarge the spawn area or lower its count")


def walkable_polygon(layout: CrowdLayout, margin_m: float = 2.0):
    """The walkable area less the obstacles as a shapely Polygon (for PedPy's WalkableArea, say);
    without a walkable area, the bounding box of the walls and areas `margin_m` m wider."""
    import shapely

    if layout.walkable is not None:
        space = shapely.Polygon(layout.walkable)
    else:
        pts = np.concatenate([layout.walls.reshape(-1, 2)] + [ring(a) for f in layout.flows for a in (f.start, f.goal)])
        (x0, y0), (x1, y1) = pts.min(axis=0) - margin_m, pts.max(axis=0) + margin_m
        space = shapely.box(x0, y0, x1, y1)
    for ob in layout.obstacles:
        space = space.difference(shapely.Polygon(ob))
    return space


def _free_space(layout: CrowdLayout):
    """Where a body's centre may be: the walkable area (or the bounding box of everything, 2 m wider)
    less the obstacles and the walls thickened by BODY_M (shapely geometry)."""
    import shapely

    space = walkable_polygon(layout)
    if len(layout.walls):
        space = space.difference(shapely.MultiLineString(list(layout.walls)).buffer(BODY_M))
    return space


def _points(value, where: str, least: int) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{where}: expected a list of [x, y] points in m") from None
    if a.ndim != 2 or a.shape[1] != 2 or len(a) < least:
        raise InputError(f"{where}: expected a list of at least {least} [x, y] points in m")
    if not np.isfinite(a).all():
        raise InputError(f"{where}: its coordinates must be finite numbers")
    return a


def _ring(value, where: str) -> np.ndarray:
    """A ring (K, 2) m, not closed, checked valid (shapely's rules: no self-intersection, an area)."""
    import shapely
    from shapely.validation import explain_validity

    a = _points(value, where, 3)
    if len(a) > 3 and np.array_equal(a[0], a[-1]):
        a = a[:-1]
    poly = shapely.Polygon(a)
    if not poly.is_valid or poly.area <= 0:
        why = explain_validity(poly) if not poly.is_valid else "it encloses no area"
        raise InputError(f"{where} is not a valid polygon: {_why(why)}")
    return a


def _why(text: str) -> str:
    """shapely's 'Self-intersection[1 1]' as 'self-intersecting at (1, 1)'."""
    if "[" in text:
        what, at = text.split("[", 1)
        x, y = at.rstrip("]").split()[:2]
        return f"{what.strip().lower().replace('self-intersection', 'self-intersecting')} at ({float(x):g}, {float(y):g})"
    return text


def _polygon(value, where: str) -> tuple[np.ndarray, list[np.ndarray]]:
    """A polygon (its ring and the rings of its holes) from a list of points or a WKT string."""
    if isinstance(value, str):
        import shapely

        try:
            geom = shapely.from_wkt(value)
        except shapely.errors.GEOSException:
            raise InputError(f"{where}: not a WKT polygon ({value[:40]!r})") from None
        if geom.geom_type != "Polygon":
            raise InputError(f"{where}: a WKT {geom.geom_type}, expected a POLYGON")
        return (_ring(np.asarray(geom.exterior.coords)[:, :2], where),
                [_ring(np.asarray(h.coords)[:, :2], f"{where}, hole {i}") for i, h in enumerate(geom.interiors)])
    return _ring(value, where), []


def _region(value, where: str, default: str) -> Region:
    """An area: {"name", "polygon"} or a bare polygon."""
    if isinstance(value, dict):
        if "polygon" not in value or not set(value) <= {"name", "polygon"}:
            raise InputError(f"{where}: an area is {{\"name\": ..., \"polygon\": [[x, y], ...]}}")
        name = value.get("name", default)
        if not isinstance(name, str) or not name:
            raise InputError(f"{where}: \"name\" must be a non-empty text")
        outer, holes = _polygon(value["polygon"], f"{where} '{name}'")
        if holes:
            raise InputError(f"{where} '{name}': an area has no holes")
        return Region(name, outer)
    return Region(default, _polygon(value, where)[0])


def _polylines(value, where: str) -> np.ndarray:
    if not isinstance(value, list):
        raise InputError(f"{where}: expected a list of polylines, each a list of [x, y] points")
    segs = [polyline_segments(tuple(map(tuple, _points(line, f"{where}, polyline {i}", 2)))) for i, line in enumerate(value)]
    return np.concatenate(segs).reshape(-1, 2, 2) if segs else np.zeros((0, 2, 2))


def _listed(a) -> list:
    return np.asarray(a, dtype=np.float64).tolist()


__all__ = ["BODY_M", "check_layout", "read_scene", "scene_document", "scene_layout", "walkable_polygon"]
