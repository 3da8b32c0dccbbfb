"""A crowd's trajectories out (`sfmnn export crowd.safetensors --format {csv,trajnet,eth}`, Crowd.to_dataframe,
Crowd.to_pedpy): one row per walker and recorded step while the walker is in the scene.

Walker ids are 0 .. N-1 (the crowd's walker index); step k is t = k dt s, frame k. Positions in m.

- csv: `id,t,x,y` with a header (what `sfmnn predict --input` reads), t in s, x and y to the micrometre.
- trajnet: TrajNet++ .ndjson (sfmnn.data.trajnet.write_ndjson): one scene per walker from its first to
  its last frame (primary = that walker), fps 1/dt, then the track rows by frame.
- eth: ETH/UCY text `frame id x y`, tab-separated, frame k (read it with frame_seconds = dt, e.g.
  `sfmnn predict --frame-seconds 0.1`: the benchmark's 0.04 s per frame id does not divide 0.1 s).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sfmnn.errors import InputError, seconds
from sfmnn.files import atomic_write

FORMATS = ("csv", "trajnet", "eth")


def track_rows(crowd) -> dict[str, np.ndarray]:
    """The rows: walker id (R,) int64, step k (R,) int64, t (R,) s, x and y (R,) m, sorted by step then id."""
    here = np.isfinite(crowd.positions).all(axis=-1)  # (T, N)
    k, i = np.nonzero(here)
    p = crowd.positions[k, i].astype(np.float64)
    return {"id": i.astype(np.int64), "k": k.astype(np.int64), "t": k * float(crowd.dt), "x": p[:, 0], "y": p[:, 1]}


def write_tracks(crowd, path, fmt: str) -> Path:
    """Write the crowd's trajectories to path in `fmt` (csv, trajnet, eth); returns the path."""
    if fmt not in FORMATS:
        raise InputError(f"unknown export format {fmt!r}: choose one of {', '.join(FORMATS)}")
    r = track_rows(crowd)
    if fmt == "trajnet":
        from sfmnn.data.trajnet import write_ndjson

        scenes = []
        for walker in np.unique(r["id"]):
            ks = r["k"][r["id"] == walker]
            scenes.append({"id": int(walker), "p": int(walker), "s": int(ks.min()), "e": int(ks.max()), "fps": 1.0 / float(crowd.dt)})
        return write_ndjson(path, scenes, list(zip(r["k"], r["id"], r["x"], r["y"])))
    if fmt == "csv":
        lines = ["id,t,x,y"] + [f"{i},{seconds(t)},{x:.6f},{y:.6f}" for i, t, x, y in zip(r["id"], r["t"], r["x"], r["y"])]
    else:
        lines = [f"{k}\t{i}\t{x:.6f}\t{y:.6f}" for k, i, x, y in zip(r["k"], r["id"], r["x"], r["y"])]
    return atomic_write(Path(path), ("\n".join(lines) + "\n").encode())


def to_dataframe(crowd):
    """A pandas DataFrame with columns id, frame, t (s), x, y (m), flow (each walker's flow index),
    one row per walker and recorded step while present; pandas is needed (it comes with pedpy)."""
    try:
        import pandas as pd
    except ImportError:
        raise InputError("Crowd.to_dataframe needs pandas (pip install pandas, or sfmnn[pedpy]); "
                         "sfmnn.data.crowd_tracks.track_rows gives the same columns as numpy arrays") from None
    r = track_rows(crowd)
    return pd.DataFrame({"id": r["id"], "frame": r["k"], "t": r["t"], "x": r["x"], "y": r["y"],
                         "flow": np.asarray(crowd.flow, np.int64)[r["id"]]})


def to_pedpy(crowd):
    """pedpy.TrajectoryData (columns id, frame, x, y at frame_rate 1/dt) for PedPy's densities, speeds
    and flows; needs the pedpy extra (pip install 'sfmnn[pedpy]'). The walkable area PedPy's
    measurements take: walkable_area(crowd)."""
    try:
        import pedpy
    except ImportError:
        raise InputError("Crowd.to_pedpy needs pedpy: pip install 'sfmnn[pedpy]'") from None
    r = track_rows(crowd)
    import pandas as pd

    frame = pd.DataFrame({"id": r["id"], "frame": r["k"], "x": r["x"], "y": r["y"]})
    return pedpy.TrajectoryData(data=frame, frame_rate=1.0 / float(crowd.dt))


def walkable_area(crowd):
    """pedpy.WalkableArea of the crowd's layout (sfmnn.world.crowd_scene.walkable_polygon)."""
    try:
        import pedpy
    except ImportError:
        raise InputError("walkable_area needs pedpy: pip install 'sfmnn[pedpy]'") from None
    from sfmnn.world.crowd_scene import walkable_polygon

    return pedpy.WalkableArea(walkable_polygon(crowd.layout))


__all__ = ["FORMATS", "to_dataframe", "to_pedpy", "track_rows", "walkable_area", "write_tracks"]
