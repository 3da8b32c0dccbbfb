"""The crowd simulator against measured crowds (issue 30): the fundamental diagram in a periodic
corridor (Weidmann 1993), bottleneck flow (Seyfried et al. 2009, Kretz et al. 2006) and the RiMEA
verification tests that apply to a 2D model, measured with PedPy (the Jülich group's analysis
library: densities, speeds and flows the way the field measures them; imported only here, lazily).

Runs use the simulator's step (sfmnn.world.crowd_step: attraction, walls, the anisotropic repulsion
and body contact, friction implicit, 0.01 s) and its walkers' ranges (sfmnn.data.crowd.CrowdConfig).
"""

from __future__ import annotations

import numpy as np

from sfmnn.errors import InputError
from sfmnn.experiments.lanes import PeriodicCorridor, simulate_corridor
from sfmnn.world.social import BodyContact

WEIDMANN_V0 = 1.34  # m/s, free walking speed (Weidmann 1993)
WEIDMANN_GAMMA = 1.913  # 1/m^2 (Weidmann 1993)
WEIDMANN_JAM = 5.4  # 1/m^2, the density at which everyone stands (Weidmann 1993)


def weidmann_speed(density):
    """Weidmann (1993)'s fundamental diagram: v(rho) = v0 (1 - exp(-gamma (1/rho - 1/rho_max))) m/s,
    v0 = 1.34 m/s, gamma = 1.913 /m^2, rho_max = 5.4 /m^2; density (...) walkers/m^2 > 0 (0 above rho_max)."""
    rho = np.asarray(density, float)
    return np.maximum(WEIDMANN_V0 * (1 - np.exp(-WEIDMANN_GAMMA * (1 / rho - 1 / WEIDMANN_JAM))), 0.0)


def packed_walkers(cfg: PeriodicCorridor, east_share: float = 1.0) -> dict[str, np.ndarray]:
    """cfg.peds walkers on an even lattice filling the periodic corridor (at any density: bodies may
    overlap at the start, as in a dense crowd; body contact parts them), at least the largest radius
    from the walls, a little jitter along x; a share east_share (rounded) bound east, the rest west;
    v_d, tau, mass, radius from cfg.walkers' ranges. All from cfg.seed (draw_walkers' keys)."""
    rng = np.random.default_rng(cfg.seed)
    n, r_max = cfg.peds, cfg.walkers.radius[1]
    across = cfg.width - 2 * r_max
    rows = int(np.clip(np.round(np.sqrt(n * across / cfg.length)), 1, max(int(across / 0.2) + 1, 1)))
    cols = -(-n // rows)
    cells = rng.permutation(rows * cols)[:n]
    x = (cells // rows + 0.5 + rng.uniform(-0.2, 0.2, n)) * cfg.length / cols
    y = r_max + (cells % rows + 0.5) * across / rows
    direction = np.where(rng.permutation(n) < int(round(east_share * n)), 1.0, -1.0)
    draw = {name: rng.uniform(*getattr(cfg.walkers, name), n) for name in ("v_d", "tau", "mass", "radius")}
    return {"start": np.stack([x % cfg.length, y], -1), "direction": direction} | draw


def fundamental_corridor(density: float, bidirectional: bool, length: float = 20.0, width: float = 4.0, seconds: float = 40.0,
                         seed: int = 0) -> tuple[PeriodicCorridor, np.ndarray, np.ndarray]:
    """(the corridor, positions (T, N, 2) m every 0.1 s, directions (N,)) of a periodic corridor at
    `density` walkers/m^2 (N = density x length x width), everyone east or half each way, with body
    contact on."""
    peds = int(round(density * length * width))
    if peds < 2:
        raise InputError(f"fundamental diagram: {density} walkers/m^2 in {length} m x {width} m is fewer than 2 walkers")
    cfg = PeriodicCorridor(length=length, width=width, peds=peds, seconds=seconds, seed=seed, body=BodyContact())
    ps, direction = simulate_corridor(cfg, packed_walkers(cfg, 0.5 if bidirectional else 1.0))
    return cfg, ps, direction


def trajectory_data(positions: np.ndarray, dt: float, period_x_m: float | None = None):
    """PedPy's TrajectoryData of positions (T, N, 2) m every dt s (NaN: absent). In a periodic corridor
    each pass is its own trajectory (a new id where a walker wraps round), so that nobody jumps."""
    import pandas as pd
    import pedpy

    t, n = positions.shape[:2]
    here = np.isfinite(positions).all(-1)
    ids = np.broadcast_to(np.arange(n), (t, n)).copy()
    if period_x_m is not None:
        jump = np.abs(np.diff(positions[..., 0], axis=0)) > period_x_m / 2
        passes = np.concatenate([np.zeros((1, n), int), np.cumsum(jump, axis=0)])
        ids = passes * n + ids
    frame = np.broadcast_to(np.arange(t)[:, None], (t, n))
    table = pd.DataFrame({"id": ids[here], "frame": frame[here], "x": positions[..., 0][here], "y": positions[..., 1][here]})
    return pedpy.TrajectoryData(data=table, frame_rate=1.0 / dt)


def area_density_speed(traj, area_xy, frame_step: int = 5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(frames, classic density /m^2, mean speed m/s) per frame in the measurement area (a polygon, (K, 2) m),
    PedPy's compute_classic_density and compute_mean_speed_per_frame (each walker's speed from its
    displacement over +-frame_step frames, one-sided at the ends of its trajectory)."""
    import pedpy

    area = pedpy.MeasurementArea(area_xy)
    density = pedpy.compute_classic_density(traj_data=traj, measurement_area=area)
    speed = pedpy.compute_individual_speed(traj_data=traj, frame_step=frame_step,
                                           speed_calculation=pedpy.SpeedCalculation.BORDER_SINGLE_SIDED)
    mean = pedpy.compute_mean_speed_per_frame(traj_data=traj, individual_speed=speed, measurement_area=area)
    both = density.merge(mean, on=pedpy.FRAME_COL)
    return both[pedpy.FRAME_COL].to_numpy(), both[pedpy.DENSITY_COL].to_numpy(), both[pedpy.SPEED_COL].to_numpy()


def fundamental_point(density: float, bidirectional: bool, length: float = 20.0, width: float = 4.0, seconds: float = 40.0,
                      settle: float = 20.0, seed: int = 0) -> dict:
    """One point of the fundamental diagram: the periodic corridor's measured density and speed (PedPy,
    a measurement area of the corridor's middle 4 m (or half its length if shorter) across its width),
    averaged over the frames after `settle` s; with the prescribed density and Weidmann's speed at it."""
    cfg, ps, _ = fundamental_corridor(density, bidirectional, length, width, seconds, seed)
    half = min(2.0, length / 4)
    area = [(length / 2 - half, 0.0), (length / 2 + half, 0.0), (length / 2 + half, width), (length / 2 - half, width)]
    frames, rho, v = area_density_speed(trajectory_data(ps, cfg.dt, cfg.length), area)
    late = frames * cfg.dt >= settle
    speeds = np.hypot(*np.moveaxis(np.diff(ps, axis=0), -1, 0))
    return {"density_set": density, "bidirectional": bidirectional, "density": float(np.mean(rho[late])),
            "speed": float(np.mean(v[late])), "weidmann": float(weidmann_speed(density)),
            "finite": bool(np.isfinite(ps).all()), "inside": bool((ps[..., 1] > 0).all() and (ps[..., 1] < width).all()),
            "max_step_speed": float(np.max(np.where(speeds < length / 2, speeds, 0.0)) / cfg.dt)}



def _walkers(start, goal, v_d, seed: int = 0) -> dict[str, np.ndarray]:
    """Walkers at given starts (N, 2) m bound for goals (N, 2) m at desired speeds v_d (N,) m/s, the
    rest (tau, mass, radius) drawn from CrowdConfig's ranges with Generator(seed)."""
    from sfmnn.data.crowd import CrowdConfig

    cfg, n = CrowdConfig(), len(start)
    rng = np.random.default_rng(seed)
    draw = {name: rng.uniform(*getattr(cfg, name), n) for name in ("tau", "mass", "radius")}
    return {"flow": np.zeros(n, np.int32), "start": np.asarray(start, float), "goal": np.asarray(goal, float),
            "v_d": np.broadcast_to(np.asarray(v_d, float), (n,)).copy()} | draw


def rimea_1(seconds: float = 40.0) -> dict:
    """RiMEA test 1 (straight corridor): one walker at 1.33 m/s in a corridor 2 m wide and 40 m long
    must cover the 40 m in 26 to 34 s. Returns {"time": s to cross x = 40 m (NaN if never), "walls":
    the corridor}."""
    from sfmnn.data.crowd import CrowdConfig, simulate_walkers
    from sfmnn.world.crowds import CrowdLayout, Flow
    from sfmnn.world.scenes import Area, polyline_segments

    walls = polyline_segments(((0.0, 0.0), (45.0, 0.0)), ((0.0, 2.0), (45.0, 2.0)), ((0.0, 0.0), (0.0, 2.0)))
    layout = CrowdLayout("rimea-1", walls, (Flow(Area("start", (0.0, 0.0), (1.0, 2.0)), Area("end", (44.0, 0.0), (45.0, 2.0))),))
    walker = _walkers([[0.5, 1.0]], [[44.5, 1.0]], 1.33)
    crowd = simulate_walkers(layout, walker, CrowdConfig(peds=1, seconds=seconds))
    x = crowd.positions[:, 0, 0]
    past = np.flatnonzero(np.nan_to_num(x, nan=np.inf) >= 40.5)  # 40 m from its start
    return {"time": float(past[0] * crowd.dt) if len(past) else float("nan"), "walls": walls}


def rimea_6(turn: str = "left", seconds: float = 40.0, seed: int = 0) -> dict:
    """RiMEA test 6 (movement around a corner): 20 walkers spread over the first 6 m of a corridor 2 m
    wide turn a 90-degree corner (left or right) into a 12 m arm and must do so without passing
    through walls. Returns {"positions": (T, 20, 2) m, "arrived": how many reached the arm's end,
    "inside": nobody's centre outside the corridor's L at any time}. (The arm measured from the
    corridor's outer wall: 12 m up turning left, 12 m down from its inner wall turning right.)"""
    from sfmnn.data.crowd import CrowdConfig, simulate_walkers
    from sfmnn.world.crowds import CrowdLayout, Flow
    from sfmnn.world.scenes import Area, polyline_segments

    s = 1.0 if turn == "left" else -1.0  # the arm goes up (left turn, walking east) or down
    far = 14.0 if s > 0 else -12.0  # the arm's walls run 2 m past its 12 m (an open end: walkers overshoot their goals)
    outer, inner = ((0.0, 0.0), (14.0, 0.0), (14.0, far)), ((0.0, 2.0), (12.0, 2.0), (12.0, far))
    if s < 0:
        outer, inner = ((0.0, 2.0), (14.0, 2.0), (14.0, far)), ((0.0, 0.0), (12.0, 0.0), (12.0, far))
    walls = polyline_segments(outer, inner, ((0.0, 0.0), (0.0, 2.0)))
    end_y = (11.0, 12.0) if s > 0 else (-10.0, -9.0)
    goal_area = Area("arm end", (12.0, end_y[0]), (14.0, end_y[1]))
    layout = CrowdLayout(f"rimea-6-{turn}", walls, (Flow(Area("start", (0.0, 0.0), (6.0, 2.0)), goal_area),))
    rng = np.random.default_rng(seed)
    # three staggered rows across the 2 m (0.71 m between neighbouring sites: bodies of up to 0.35 m apart)
    sites = np.array([(x + 0.375 * (row % 2), 0.4 + 0.6 * row) for row in range(3) for x in np.arange(0.4, 5.6, 0.75)])
    start = sites[rng.choice(len(sites), 20, replace=False)]
    goal = np.stack([rng.uniform(12.5, 13.5, 20), rng.uniform(*end_y, 20)], -1)
    crowd = simulate_walkers(layout, _walkers(start, goal, rng.uniform(1.0, 1.6, 20), seed), CrowdConfig(peds=20, seconds=seconds))
    p = crowd.positions
    x, y = p[..., 0], p[..., 1]
    in_corridor = (x >= 0) & (x <= 14.0) & (y >= 0) & (y <= 2.0)
    in_arm = (x >= 12.0) & (x <= 14.0) & ((y >= 0) & (y <= far) if s > 0 else (y <= 2.0) & (y >= far))
    here = np.isfinite(x)
    return {"positions": p, "arrived": crowd.arrived, "inside": bool(np.all(~here | in_corridor | in_arm)), "walls": walls}


SEYFRIED_SPECIFIC_FLOW = 1.9  # walkers/(m s) through bottlenecks 0.8-2.5 m wide (Seyfried et al. 2009; Kretz et al. 2006)


def bottleneck_flow(door: float, peds: int = 80, seconds: float = 25.0, seed: int = 0, **config) -> dict:
    """The specific flow through the bottleneck layout's door (sfmnn.world.crowds.bottleneck, an 8 m
    room): walkers drawn as sfmnn simulate crowd draws them (CrowdConfig(**config) otherwise), N(t)
    across a line in the door's plane by PedPy's compute_n_t, the flow the slope of N(t) between the
    10th and the 80th percent of those who passed (the steady phase, as the experiments measure it),
    per metre of door. Returns {"door", "passed", "flow" 1/s, "specific_flow" 1/(m s) (NaN if fewer
    than 20 passed: clogged)}."""
    import pedpy

    from sfmnn.data.crowd import CrowdConfig, simulate_crowd
    from sfmnn.world.crowds import bottleneck

    crowd = simulate_crowd(bottleneck(door=door), CrowdConfig(peds=peds, seconds=seconds, seed=seed, **config))
    traj = trajectory_data(crowd.positions, crowd.dt)
    line = pedpy.MeasurementLine([(0.0, -door / 2), (0.0, door / 2)])
    nt, _ = pedpy.compute_n_t(traj_data=traj, measurement_line=line)
    count, time = nt[pedpy.CUMULATED_COL].to_numpy(), nt[pedpy.TIME_COL].to_numpy()
    passed = int(count.max()) if len(count) else 0
    flow = float("nan")
    if passed >= 20:
        lo, hi = (np.searchsorted(count, q * passed) for q in (0.1, 0.8))
        flow = float((count[hi] - count[lo]) / (time[hi] - time[lo]))
    return {"door": door, "passed": passed, "flow": flow, "specific_flow": flow / door}


def rimea_9(open_exits: int = 4, scale: float = 1.0, seconds: float = 400.0, seed: int = 0, radius=(0.2, 0.25)) -> dict:
    """RiMEA test 9 (a large room emptying): a room 30 m x 20 m (times `scale` along each side) with
    1000 walkers (times scale^2) on an even lattice filling it and four exits 1 m wide (not scaled),
    two in each 20 m wall, their centres 2 m from the corners (our placement); open_exits 4, or 2
    (the right wall's closed). Each walker walks to the nearest open exit and on to 2-3 m beyond it;
    v_d U[1.0, 1.6] m/s, tau, mass from CrowdConfig's ranges, radii `radius` m (the setting for flows,
    "Bottleneck flow": the default bodies clog doors below 1.2 m). The guideline: with two exits
    closed the evacuation time about doubles. Returns {"time": s until the last walker left (NaN if
    some are still inside at `seconds`), "times": {q: s until the fraction q of them left, for q = 0.5,
    0.9, 0.95, 1}, "left_inside": walkers still in the room at the end, "peds"}."""
    from sfmnn.data.crowd import CrowdConfig, simulate_walkers
    from sfmnn.world.crowds import CrowdLayout, Flow
    from sfmnn.world.scenes import Area, polyline_segments

    if open_exits not in (2, 4):
        raise InputError(f"RiMEA test 9: open_exits is 4 or 2, got {open_exits}")
    width, height, door, inset = 30.0 * scale, 20.0 * scale, 1.0, 2.0
    ys = (inset - door / 2, inset + door / 2, height - inset - door / 2, height - inset + door / 2)  # each exit's edges
    left = ((0.0, 0.0), (0.0, ys[0])), ((0.0, ys[1]), (0.0, ys[2])), ((0.0, ys[3]), (0.0, height))
    right = (((width, 0.0), (width, height)),) if open_exits == 2 else tuple(((width, a), (width, b)) for (_, a), (_, b) in left)
    walls = polyline_segments(((0.0, 0.0), (width, 0.0)), ((0.0, height), (width, height)), *left, *right)
    exits = [(0.0, inset), (0.0, height - inset)] + ([(width, inset), (width, height - inset)] if open_exits == 4 else [])
    room = Area("room", (0.0, 0.0), (width, height))
    beyond = [Area(f"beyond exit {k}", (x - 3.0, y - 1.0) if x == 0 else (x + 2.0, y - 1.0), (x - 2.0, y + 1.0) if x == 0 else (x + 3.0, y + 1.0))
              for k, (x, y) in enumerate(exits)]
    layout = CrowdLayout(f"rimea-9-{open_exits}", walls, tuple(Flow(room, b) for b in beyond))
    n = int(round(1000 * scale * scale))
    rng = np.random.default_rng(seed)
    margin = 0.3  # m from the walls to a centre
    rows = int(np.round(np.sqrt(n * (height - 2 * margin) / (width - 2 * margin))))
    cols = -(-n // rows)
    cells = rng.permutation(rows * cols)[:n]
    start = np.stack([margin + (cells // rows + 0.5) * (width - 2 * margin) / cols,
                      margin + (cells % rows + 0.5) * (height - 2 * margin) / rows], -1)
    flow = np.argmin(np.linalg.norm(start[:, None] - np.asarray(exits)[None], axis=-1), axis=1).astype(np.int32)
    goal = np.array([[rng.uniform(b.lo[0], b.hi[0]), rng.uniform(b.lo[1], b.hi[1])] for b in (beyond[k] for k in flow)])
    cfg = CrowdConfig(peds=n, seconds=seconds, seed=seed, radius=tuple(radius))
    walkers = _walkers(start, goal, rng.uniform(*cfg.v_d, n), seed) | {"flow": flow}
    walkers["radius"] = rng.uniform(*cfg.radius, n)
    crowd = simulate_walkers(layout, walkers, cfg)
    x = crowd.positions[..., 0]
    inside = np.isfinite(x) & (x > 0.0) & (x < width)
    out = (~inside).sum(axis=1)  # walkers out of the room at each record
    when = {q: float(np.searchsorted(out, int(np.ceil(q * n))) * crowd.dt) if out[-1] >= np.ceil(q * n) else float("nan")
            for q in (0.5, 0.9, 0.95, 1.0)}
    return {"time": when[1.0], "times": when, "left_inside": int(inside[-1].sum()), "peds": n}


STALLED_M_S = 0.1  # m/s: a walker slower than this counts as standing (issue 30's gridlock measure)


def crossing_flow(peds: int = 60, seconds: float = 20.0, seed: int = 0, times=(10.0, 20.0), **config) -> dict:
    """Two orthogonal flows in the crossing layout (sfmnn.world.crowds.crossing: corridors 4 m wide at
    90 degrees; west arm to east end, south arm to north end), `peds` walkers drawn as sfmnn simulate
    crowd draws them (CrowdConfig(**config) otherwise). Returns {"density": walkers per m^2 of the
    flows' start areas (9 m x 4 m each), "arrived": {t: the fraction of all walkers that reached their
    goal by t s}, "stalled": {t: the fraction of those still walking that are slower than STALLED_M_S}}
    at each of `times` s (within `seconds`)."""
    from sfmnn.data.crowd import CrowdConfig, simulate_crowd
    from sfmnn.world.crowds import crossing, ring

    layout = crossing()
    crowd = simulate_crowd(layout, CrowdConfig(peds=peds, seconds=seconds, seed=seed, **config))
    area = sum(float(np.prod(np.ptp(ring(f.start), axis=0))) for f in layout.flows)
    arrived, stalled = {}, {}
    for t in times:
        i = int(round(t / crowd.dt))
        here = np.isfinite(crowd.velocities[i, :, 0])
        slow = here & (np.hypot(crowd.velocities[i, :, 0], crowd.velocities[i, :, 1]) < STALLED_M_S)
        arrived[t], stalled[t] = float(np.mean(~here)), float(slow.sum() / max(here.sum(), 1))
    return {"density": peds / area, "arrived": arrived, "stalled": stalled}


__all__ = ["SEYFRIED_SPECIFIC_FLOW", "STALLED_M_S", "area_density_speed", "bottleneck_flow", "crossing_flow", "fundamental_corridor", "fundamental_point",
           "packed_walkers", "rimea_1", "rimea_6", "rimea_9", "trajectory_data", "weidmann_speed"]
