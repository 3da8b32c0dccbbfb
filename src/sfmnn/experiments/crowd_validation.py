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


__all__ = ["area_density_speed", "fundamental_corridor", "fundamental_point", "packed_walkers", "trajectory_data",
           "weidmann_speed"]
