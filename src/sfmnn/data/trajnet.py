"""TrajNet++ files (.ndjson): one JSON object per line, a scene row or a track row.

    {"scene": {"id": 0, "p": 7, "s": 100, "e": 300, "fps": 2.5, "tag": [1, []]}}
    {"track": {"f": 100, "p": 7, "x": 1.23, "y": -4.5}}

A scene is its primary pedestrian p from frame s to frame e (inclusive, frame ids in the file's own
numbering). As trajnetplusplustools' Reader does it: the scene's frames are the primary's frames in
[s, e]; its pedestrians are everyone with a row in one of those frames, the primary first, the others
in the order their rows first appear; positions (T, P, 2) m with NaN where a pedestrian has no row.
Checked on reading: every line is JSON with a scene or a track of the right fields and types (frames
and ids whole numbers of at most 2**53 in size, coordinates finite); errors name the file and line.
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sfmnn.data.eth_ucy import MAX_ID, Rows
from sfmnn.errors import InputError, clip
from sfmnn.files import atomic_write


@dataclass(frozen=True)
class TrajnetScene:
    """One scene: id, primary pedestrian id, first and last frame, fps (None if the file gives none),
    frames (T,) ids, pedestrians (P,) ids (primary first) and positions (T, P, 2) m, NaN for no row."""

    id: int
    primary: int
    start: int
    end: int
    fps: float | None
    frames: np.ndarray
    pedestrians: np.ndarray
    positions: np.ndarray


def _number(value, what: str, where: str, whole: bool = False):
    """value as an int (whole: a frame or id, at most 2**53 in size as in the benchmark files) or a finite float."""
    # abs(...) <= max, not math.isfinite: JSON's integers have no bound, and one beyond float's range is refused, not raised on
    ok = isinstance(value, int | float) and not isinstance(value, bool) and abs(value) <= sys.float_info.max
    if not ok or (whole and value != int(value)):
        raise InputError(f"{where}: {what} must be a {'whole number' if whole else 'finite number'}, got {clip(repr(value))}")
    if whole and abs(value) > MAX_ID:
        raise InputError(f"{where}: {what} is too large (beyond 2**53), got {clip(repr(value))}")
    return int(value) if whole else float(value)


def read_ndjson(path) -> list[TrajnetScene]:
    """The scenes of one TrajNet++ file, in the order of their scene rows."""
    path = Path(path)
    tracks, scenes = _parse(path)
    frames = np.array(sorted(tracks), dtype=np.int64)
    return [_scene(*s, tracks, frames) for s in scenes]


def read_ndjson_rows(path) -> Rows:
    """Every track row of one TrajNet++ file (in or out of its scenes), sorted by frame then pedestrian."""
    path = Path(path)
    tracks, _ = _parse(path)
    rows = [(f, p, x, y) for f in sorted(tracks) for p, x, y in sorted(tracks[f], key=lambda r: r[0])]
    table = np.array([r[2:] for r in rows], dtype=float).reshape(-1, 2)
    return Rows(path, np.array([r[0] for r in rows], np.int64), np.array([r[1] for r in rows], np.int64), table)


def _parse(path: Path) -> tuple[dict, list]:
    """(frame -> [(pedestrian, x, y)] in file order, [(id, primary, start, end, fps)]), every row checked."""
    tracks = defaultdict(list)  # frame -> [(pedestrian, x, y)] in file order
    scenes = []
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read it as text ({exc.__class__.__name__})") from None
    for number, text in enumerate(lines, 1):
        if not text.strip():
            continue
        where = f"{path}, line {number}"
        try:
            row = json.loads(text)
        except json.JSONDecodeError:
            raise InputError(f"{where}: not JSON") from None
        if not isinstance(row, dict) or not (("track" in row) ^ ("scene" in row)):
            raise InputError(f'{where}: expected an object with "track" or "scene"')
        if "track" in row:
            t = row["track"]
            if not isinstance(t, dict) or not {"f", "p", "x", "y"} <= t.keys():
                raise InputError(f'{where}: a track needs "f", "p", "x" and "y"')
            tracks[_number(t["f"], "frame f", where, True)].append(
                (_number(t["p"], "pedestrian p", where, True), _number(t["x"], "x", where), _number(t["y"], "y", where)))
        else:
            s = row["scene"]
            if not isinstance(s, dict) or not {"id", "p", "s", "e"} <= s.keys():
                raise InputError(f'{where}: a scene needs "id", "p", "s" and "e"')
            first, last = _number(s["s"], "start s", where, True), _number(s["e"], "end e", where, True)
            if last < first:
                raise InputError(f"{where}: the scene ends (e = {last}) before it starts (s = {first})")
            fps = s.get("fps")
            if fps is not None and not _number(fps, "fps", where) > 0:
                raise InputError(f"{where}: fps must be > 0, got {fps!r}")
            scenes.append((_number(s["id"], "id", where, True), _number(s["p"], "pedestrian p", where, True), first, last,
                           None if fps is None else float(fps)))
    if not scenes:
        raise InputError(f"{path}: no scene rows (a TrajNet++ file names its scenes in lines {{\"scene\": ...}})")
    return tracks, scenes


def _scene(scene_id, primary, start, end, fps, tracks, frames_with_rows: np.ndarray) -> TrajnetScene:
    lo, hi = np.searchsorted(frames_with_rows, [start, end + 1])  # the frames in [start, end] that have rows
    rows = [(int(f), p, x, y) for f in frames_with_rows[lo:hi] for p, x, y in tracks[int(f)]]
    frames = sorted({f for f, p, _, _ in rows if p == primary})
    in_frames = set(frames)
    seen = {p for f, p, _, _ in rows if f in in_frames}  # in one of the primary's frames
    order = [primary] + [p for p in dict.fromkeys(p for _, p, _, _ in rows) if p != primary and p in seen]
    column = {p: i for i, p in enumerate(order)}
    index = {f: i for i, f in enumerate(frames)}
    xy = np.full((len(frames), len(order), 2), np.nan)
    for f, p, x, y in rows:
        if f in index:
            xy[index[f], column[p]] = (x, y)
    return TrajnetScene(scene_id, primary, start, end, fps, np.asarray(frames, np.int64), np.asarray(order, np.int64), xy)


def read_trajnet(path) -> dict[str, list[TrajnetScene]]:
    """{file name: its scenes} for one .ndjson file or every .ndjson file under a folder (sorted)."""
    return {name: read_ndjson(f) for name, f in _ndjson_files(path).items()}


def read_trajnet_rows(path) -> dict[str, Rows]:
    """{file name: every track row} for the files `read_trajnet` reads (for the online protocol's tracks)."""
    return {name: read_ndjson_rows(f) for name, f in _ndjson_files(path).items()}


def _ndjson_files(path) -> dict[str, Path]:
    path = Path(path)
    if path.is_dir():
        files = sorted(path.rglob("*.ndjson"))
        if not files:
            raise InputError(f"{path}: no .ndjson files in this folder")
    elif path.is_file():
        files = [path]
    else:
        raise InputError(f"{path}: no such file or folder")
    return {str(f.relative_to(path) if path.is_dir() else f.name): f for f in files}


def write_ndjson(path, scenes: list[dict], tracks: list[tuple[int, int, float, float]]) -> Path:
    """Write a TrajNet++ file: scene rows {"id", "p", "s", "e", "fps"} then track rows (frame, pedestrian,
    x, y), sorted by frame as TrajNet++'s files are."""
    lines = [json.dumps({"scene": s}) for s in scenes]
    lines += [json.dumps({"track": {"f": int(f), "p": int(p), "x": float(x), "y": float(y)}})
              for f, p, x, y in sorted(tracks, key=lambda r: (r[0], r[1]))]
    return atomic_write(Path(path), ("\n".join(lines) + "\n").encode())


def eth_ucy_to_ndjson(data_dir, scene: str, split: str, path) -> Path:
    """Write one ETH/UCY scene's split as a TrajNet++ file: every benchmark window with a full 12-step
    future (the sgan protocol) a scene of 20 frames (8 observed), its files' rows as tracks, at 2.5 fps
    (the benchmark's 0.4 s per step). Pedestrian ids and frames are offset per file so that the files
    of one scene (UCY's two) stay apart. scene "all": the split's files of all five scenes, each once."""
    from sfmnn.data import eth_ucy

    scenes, tracks = [], []
    step = eth_ucy.BENCHMARK_FRAME_STEP
    paths = eth_ucy.pooled_files(data_dir, split) if scene == "all" else eth_ucy.scene_files(data_dir, scene, split)
    for k, file in enumerate(paths):
        rows = eth_ucy.read_benchmark(file)
        ped0, frame0 = 1_000_000 * k, 100_000_000 * k
        tracks += [(frame0 + int(f), ped0 + int(p), float(x), float(y)) for f, p, (x, y) in zip(rows.frame, rows.ped, rows.position)]
        w = eth_ucy.benchmark_windows(eth_ucy.split_tracks(rows), "sgan")
        for ped, last in zip(w.ped, w.frame):
            scenes.append({"id": len(scenes), "p": ped0 + int(ped), "s": frame0 + int(last) - (eth_ucy.OBS_STEPS - 1) * step,
                           "e": frame0 + int(last) + eth_ucy.FUTURE_STEPS * step, "fps": 1.0 / eth_ucy.STEP_S})
    return write_ndjson(path, scenes, tracks)


__all__ = ["TrajnetScene", "eth_ucy_to_ndjson", "read_ndjson", "read_trajnet", "write_ndjson"]
