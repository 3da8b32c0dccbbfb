"""The goal direction e_d: toward the next waypoint of the shortest collision-free path to the goal.

The path runs over a visibility graph whose nodes stand off the walls' convex corners and free ends
(at 1.5 x clearance, so that rounding a corner keeps the clearance). The graph is built once per scene
(numpy); the query `desired_direction` is pure jax.numpy, vectorised over pedestrians and goals, and
used alike by the simulator, by Net2 at prediction time and by the goal estimator.
In open space (no walls) e_d points straight at the goal.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sfmnn.world.geometry import EPS, distances_normals, visible

_visible = jax.jit(visible)  # one compiled call instead of op-by-op dispatch while building the graph
_wall_distances = jax.jit(lambda p, walls: distances_normals(p, walls)[0])

CLEARANCE = 0.5  # m kept from walls by the planned path
NODE_STANDOFF = 1.5  # node distance from its corner, in clearances


class Navigator(NamedTuple):
    """Visibility graph of a scene: walls (W, 2, 2) m; nodes (M, 2) m; node_dist (M, M) m, shortest
    path lengths between nodes (inf: none); node_wall (M, W) m, each node's wall distances."""

    walls: jnp.ndarray
    nodes: jnp.ndarray
    node_dist: jnp.ndarray
    node_wall: jnp.ndarray
    clearance: float


class GoalPlan(NamedTuple):
    """What a goal (..., 2) m contributes to every query: its wall distances (..., W) m and the
    shortest path length from each node to it, (..., M) m (inf: the node cannot reach it)."""

    goal: jnp.ndarray
    goal_wall: jnp.ndarray
    via: jnp.ndarray


def _corner_nodes(walls: np.ndarray, clearance: float) -> np.ndarray:
    """Candidate waypoints in every free wedge wider than 180 degrees at every wall end point."""
    ends = walls.reshape(-1, 2)
    keys = np.round(ends, 6)
    nodes = []
    for q in np.unique(keys, axis=0):
        outgoing = []
        for a, b in walls:
            for start, end in ((a, b), (b, a)):
                if np.allclose(np.round(start, 6), q) and np.linalg.norm(end - start) > EPS:
                    outgoing.append(np.arctan2(*(end - start)[::-1]))
        if not outgoing:
            continue
        angles = np.sort(np.asarray(outgoing))
        gaps = np.diff(np.append(angles, angles[0] + 2 * np.pi))
        for start_angle, gap in zip(angles, gaps):
            span = gap - np.pi  # angles within 90 degrees of a wall are its own side
            if span <= 1e-9:
                continue
            count = 1 if span <= np.pi / 2 + 1e-9 else int(np.ceil(span / (np.pi / 2) - 1e-9)) + 1
            offsets = [gap / 2] if count == 1 else np.linspace(np.pi / 2, gap - np.pi / 2, count)
            for off in offsets:
                ang = start_angle + off
                nodes.append(q + NODE_STANDOFF * clearance * np.array([np.cos(ang), np.sin(ang)]))
    return np.asarray(nodes, dtype=np.float64).reshape(-1, 2)


def build_navigator(walls, clearance: float = CLEARANCE, anchors=None) -> Navigator:
    """Build the visibility graph of walls (W, 2, 2) m, keeping `clearance` m from them.

    anchors: optional points (K, 2) m known to lie in the walkable space (goal areas, say); nodes
    that no anchor can reach (those outside a closed building) are then dropped, which makes every
    query cheaper.
    """
    walls = np.asarray(walls, dtype=np.float64).reshape(-1, 2, 2)
    nodes = _corner_nodes(walls, clearance)
    if len(nodes):
        d = _wall_distances(jnp.asarray(nodes), jnp.asarray(walls))
        nodes = nodes[np.all(np.asarray(d) >= clearance * 0.999, axis=-1)]
    dist = _shortest_paths(nodes, walls, clearance)
    if anchors is not None and len(nodes):
        anchors = np.asarray(anchors, dtype=np.float64).reshape(-1, 2)
        seen = np.asarray(_visible(jnp.asarray(anchors)[:, None], jnp.asarray(nodes)[None], jnp.asarray(walls), clearance))
        keep = np.isfinite(dist[seen.any(axis=0)]).any(axis=0)
        nodes, dist = nodes[keep], dist[np.ix_(keep, keep)]
    walls_j, nodes_j = jnp.asarray(walls, dtype=jnp.float32), jnp.asarray(nodes, dtype=jnp.float32)
    return Navigator(
        walls=walls_j,
        nodes=nodes_j,
        node_dist=jnp.asarray(dist, dtype=jnp.float32),
        node_wall=_wall_distances(nodes_j, walls_j),
        clearance=float(clearance),
    )


def _shortest_paths(nodes: np.ndarray, walls: np.ndarray, clearance: float) -> np.ndarray:
    """All-pairs shortest path lengths (M, M) m over mutually visible nodes (Floyd-Warshall)."""
    m = len(nodes)
    if not m:
        return np.zeros((0, 0))
    vis = np.asarray(_visible(jnp.asarray(nodes)[:, None], jnp.asarray(nodes)[None], jnp.asarray(walls), clearance))
    dist = np.where(vis, np.linalg.norm(nodes[:, None] - nodes[None], axis=-1), np.inf)
    np.fill_diagonal(dist, 0.0)
    for k in range(m):
        dist = np.minimum(dist, dist[:, k : k + 1] + dist[k : k + 1, :])
    return dist


@jax.jit
def plan_goal(nav: Navigator, goal) -> GoalPlan:
    """Precompute the goal's part of every query (goals are fixed while pedestrians move)."""
    goal = jnp.asarray(goal, dtype=nav.nodes.dtype)
    goal_wall = distances_normals(goal, nav.walls)[0]
    if nav.nodes.shape[0] == 0:
        return GoalPlan(goal, goal_wall, jnp.zeros(goal.shape[:-1] + (0,), goal.dtype))
    g = goal[..., None, :]
    seen = visible(nav.nodes, g, nav.walls, nav.clearance, nav.node_wall, goal_wall[..., None, :])
    to_goal = jnp.where(seen, jnp.linalg.norm(nav.nodes - g, axis=-1), jnp.inf)
    return GoalPlan(goal, goal_wall, jnp.min(nav.node_dist + to_goal[..., None, :], axis=-1))


@jax.jit
def next_waypoint(nav: Navigator, p, goal):
    """The point to walk toward now: the goal if in sight, else the first node of the shortest path.

    p: (..., 2) m; goal: (..., 2) m or a GoalPlan (broadcast against p). Returns (..., 2) m.
    Where no path exists, the goal itself.
    """
    plan = goal if isinstance(goal, GoalPlan) else plan_goal(nav, goal)
    p = jnp.asarray(p, dtype=nav.nodes.dtype)
    shape = jnp.broadcast_shapes(p.shape, plan.goal.shape)
    target = jnp.broadcast_to(plan.goal, shape)
    if nav.nodes.shape[0] == 0:
        return target
    p_wall = distances_normals(p, nav.walls)[0]
    direct = visible(p, plan.goal, nav.walls, nav.clearance, p_wall, plan.goal_wall)
    p_sees = visible(p[..., None, :], nav.nodes, nav.walls, nav.clearance, p_wall[..., None, :], nav.node_wall)
    cost = jnp.where(p_sees, jnp.linalg.norm(nav.nodes - p[..., None, :], axis=-1) + plan.via, jnp.inf)
    waypoint = nav.nodes[jnp.argmin(cost, axis=-1)]
    use_goal = direct | ~jnp.isfinite(jnp.min(cost, axis=-1))
    return jnp.where(use_goal[..., None], target, waypoint)


@jax.jit
def desired_direction(nav: Navigator, p, goal):
    """Unit goal direction e_d (..., 2) at positions p (..., 2) m toward goal (..., 2) m or a GoalPlan;
    zero at the goal."""
    diff = next_waypoint(nav, p, goal) - jnp.asarray(p, dtype=nav.nodes.dtype)
    n2 = jnp.sum(diff * diff, axis=-1, keepdims=True)
    away = n2 > EPS * EPS
    norm = jnp.sqrt(jnp.where(away, n2, 1.0))  # never sqrt(0): its gradient would be NaN at the goal
    return jnp.where(away, diff / norm, 0.0)
