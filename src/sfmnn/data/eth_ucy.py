"""ETH/UCY pedestrian benchmark: file reading, tracks, leave-one-out scenes, windows, resampling.

Benchmark files (Social-LSTM / Social-GAN format) hold one observation per line,
``frame_id ped_id x y`` (tab- or whitespace-separated, positions in m). The raw BIWI
``obsmat.txt`` files hold 8 columns ``frame id pos_x pos_z pos_y v_x v_z v_y``.

Time step: by benchmark convention one step (10 frame ids) is 0.4 s in every scene. ETH's
benchmark file is really ETH's annotation (every 6 frame ids at 0.4 s) interpolated onto a
10-frame-id grid, so one of its steps spans 10/6 x 0.4 s ~ 0.667 s of real time;
``step_seconds("eth", eth_true_time=True)`` gives that value. The convention is the default so
that results stay comparable with the literature.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from sfmnn.errors import DataFileError, InputError, clip

SCENES = ("eth", "hotel", "univ", "zara1", "zara2")
SPLITS = ("train", "val", "test")
BENCHMARK_FRAME_STEP = 10  # frame ids between consecutive rows of a benchmark track
STEP_S = 0.4  # s per benchmark step, by convention in every scene
ETH_TRUE_STEP_S = STEP_S * 10 / 6  # s of real time per step of ETH's benchmark file
OBS_STEPS = 8  # observed steps per window (3.2 s)
FUTURE_STEPS = 12  # predicted steps per window (4.8 s)
Protocol = Literal["schoeller", "sgan"]
MIN_FUTURE_STEPS = {"schoeller": 2, "sgan": FUTURE_STEPS}  # fewest future steps a window keeps

BENCHMARK_COLUMNS = ("frame", "ped", "x", "y")
MAX_ID = 2.0**53  # largest frame or pedestrian id: every whole number up to it is exact in a float
OBSMAT_COLUMNS = ("frame", "ped", "pos_x", "pos_z", "pos_y", "v_x", "v_z", "v_y")


@dataclass(frozen=True)
class Rows:
    """The observations of one file, in file order."""

    path: Path  # file the rows were read from
    frame: np.ndarray  # (N,) int frame ids
    ped: np.ndarray  # (N,) int pedestrian ids (unique within one file only)
    position: np.ndarray  # (N, 2) float world-plane position, m


@dataclass(frozen=True)
class Track:
    """One pedestrian's uninterrupted track, sorted by frame."""

    source: str  # name of the file it came from
    ped: int  # pedestrian id within that file
    frame: np.ndarray  # (T,) int frame ids, evenly spaced
    position: np.ndarray  # (T, 2) float positions, m


@dataclass(frozen=True)
class Windows:
    """Benchmark windows: 8 observed steps and up to 12 future steps of one pedestrian each."""

    observed: np.ndarray  # (N, 8, 2) positions, m
    future: np.ndarray  # (N, 12, 2) positions, m; NaN where mask is False
    mask: np.ndarray  # (N, 12) bool, True for the scored (present) future steps
    source: np.ndarray  # (N,) str file name of each window
    ped: np.ndarray  # (N,) int pedestrian id within that file
    frame: np.ndarray  # (N,) int frame id of the last observed step

    def __len__(self) -> int:
        return len(self.observed)


def _parse(path: str | Path, columns: tuple[str, ...]) -> tuple[Path, np.ndarray]:
    """Rows of ``len(columns)`` finite numbers; blank lines are skipped. Returns (path, (N, C))."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise DataFileError(path, f"cannot read file ({err.__class__.__name__}: {err})") from None
    values, lines = [], []
    for number, line in enumerate(text.split("\n"), start=1):  # read_text made every line end "\n"
        fields = line.split()
        if not fields:
            continue
        if len(fields) != len(columns):
            problem = f"expected {len(columns)} columns {columns}, found {len(fields)}"
            raise DataFileError(path, problem, number)
        try:
            row = [float(field) for field in fields]
        except ValueError:
            raise DataFileError(path, f"non-numeric value in {clip(line.strip())!r}", number) from None
        values.append(row)
        lines.append(number)
    if not values:
        raise DataFileError(path, "no data rows (empty file)")
    table = np.array(values)
    finite = np.isfinite(table).all(axis=1)
    if not finite.all():
        raise DataFileError(path, "non-finite value (NaN or inf)", lines[int(np.argmin(finite))])
    for name in ("frame", "ped"):
        whole = table[:, columns.index(name)] == np.round(table[:, columns.index(name)])
        if not whole.all():
            raise DataFileError(path, f"{name} id is not a whole number", lines[int(np.argmin(whole))])
        small = np.abs(table[:, columns.index(name)]) <= MAX_ID
        if not small.all():
            raise DataFileError(path, f"{name} id is too large (beyond 2**53)", lines[int(np.argmin(small))])
    keys = table[:, [columns.index("frame"), columns.index("ped")]]
    order = np.lexsort((np.arange(len(keys)), keys[:, 1], keys[:, 0]))
    repeated = np.all(keys[order[1:]] == keys[order[:-1]], axis=1)
    if repeated.any():
        first, second = order[np.argmax(repeated)], order[np.argmax(repeated) + 1]
        problem = f"duplicate (frame, ped) pair, first on line {lines[first]}"
        raise DataFileError(path, problem, lines[second])
    return path, table


def _rows(path: Path, table: np.ndarray, columns: tuple[str, ...], x: str, y: str) -> Rows:
    return Rows(
        path=path,
        frame=table[:, columns.index("frame")].astype(np.int64),
        ped=table[:, columns.index("ped")].astype(np.int64),
        position=table[:, [columns.index(x), columns.index(y)]],
    )


def read_benchmark(path: str | Path) -> Rows:
    """Read a benchmark file (``frame_id ped_id x y``, any whitespace). Raises DataFileError."""
    path, table = _parse(path, BENCHMARK_COLUMNS)
    return _rows(path, table, BENCHMARK_COLUMNS, "x", "y")


def read_obsmat(path: str | Path) -> Rows:
    """Read a raw BIWI ``obsmat.txt`` (8 columns); keeps frame, id, pos_x, pos_y. Raises DataFileError."""
    path, table = _parse(path, OBSMAT_COLUMNS)
    return _rows(path, table, OBSMAT_COLUMNS, "pos_x", "pos_y")


def split_tracks(rows: Rows, frame_step: int = BENCHMARK_FRAME_STEP) -> list[Track]:
    """Per-pedestrian tracks sorted by frame, cut wherever the frame step is not ``frame_step``.

    frame_step: regular frame-id step within a track (10 for benchmark files, 6 for ETH's obsmat).
    Tracks are ordered by (ped, first frame).
    """
    if frame_step <= 0:
        raise InputError(f"frame_step must be positive, got {frame_step}")
    order = np.lexsort((rows.frame, rows.ped))
    frame, ped, position = rows.frame[order], rows.ped[order], rows.position[order]
    breaks = (np.diff(ped) != 0) | (np.diff(frame) != frame_step)
    starts = np.concatenate(([0], np.flatnonzero(breaks) + 1, [len(frame)]))
    return [
        Track(rows.path.name, int(ped[a]), frame[a:b], position[a:b])
        for a, b in zip(starts[:-1], starts[1:])
    ]


def benchmark_windows(tracks: list[Track], protocol: Protocol = "schoeller") -> Windows:
    """Windows sliding by one step along each track: 8 observed + up to 12 future steps.

    protocol: ``schoeller`` (Schoeller et al. 2020 as in their corrected public loader; the source of
    the paper's CV/CA numbers) keeps windows with at least 2 future steps and scores only the steps
    present; ``sgan`` (Social-GAN / Trajectron++) keeps only windows with all 12 future steps.
    """
    if protocol not in MIN_FUTURE_STEPS:
        raise InputError(f"unknown protocol {protocol!r}; expected one of {tuple(MIN_FUTURE_STEPS)}")
    span = OBS_STEPS + FUTURE_STEPS
    steps, present, source, ped, frame = [], [], [], [], []
    for track in tracks:
        length = len(track.frame)
        n_windows = length - OBS_STEPS - MIN_FUTURE_STEPS[protocol] + 1
        if n_windows <= 0:
            continue
        index = np.arange(n_windows)[:, None] + np.arange(span)  # (n_windows, span) track steps
        inside = index < length
        steps.append(np.where(inside[..., None], track.position[np.minimum(index, length - 1)], np.nan))
        present.append(inside)
        source += [track.source] * n_windows
        ped += [track.ped] * n_windows
        frame.append(track.frame[index[:, OBS_STEPS - 1]])
    if not steps:
        steps, present, frame = [np.empty((0, span, 2))], [np.empty((0, span), bool)], [np.empty(0, int)]
    steps_all, present_all = np.concatenate(steps), np.concatenate(present)
    return Windows(
        observed=steps_all[:, :OBS_STEPS],
        future=steps_all[:, OBS_STEPS:],
        mask=present_all[:, OBS_STEPS:],
        source=np.array(source, dtype=str),
        ped=np.array(ped, dtype=np.int64),
        frame=np.concatenate(frame).astype(np.int64),
    )


def scene_files(data_dir: str | Path, scene: str, split: str = "test") -> list[Path]:
    """The ``*.txt`` files of one leave-one-out scene and split: ``<data_dir>/<scene>/<split>/*.txt``."""
    if scene not in SCENES:
        raise InputError(f"unknown scene {scene!r}; expected one of {SCENES}")
    if split not in SPLITS:
        raise InputError(f"unknown split {split!r}; expected one of {SPLITS}")
    folder = Path(data_dir) / scene / split
    if not folder.is_dir():
        raise DataFileError(folder, "folder not found (expected layout <data_dir>/<scene>/<split>/*.txt)")
    files = sorted(folder.glob("*.txt"))
    if not files:
        raise DataFileError(folder, "no *.txt files in folder")
    return files


def scene_windows(
    data_dir: str | Path, scene: str, split: str = "test", protocol: Protocol = "schoeller"
) -> Windows:
    """Benchmark windows of every file of a scene split, pooled (UCY = students001 + students003)."""
    tracks = [t for path in scene_files(data_dir, scene, split) for t in split_tracks(read_benchmark(path))]
    return benchmark_windows(tracks, protocol)


def pooled_files(data_dir: str | Path, split: str = "train") -> list[Path]:
    """Every distinct file (by name) of one split across the five scene folders, sorted by name: all
    five recordings' `split` parts once each (a file sits in the four folds that hold it)."""
    files = {path.name: path for scene in SCENES for path in scene_files(data_dir, scene, split)}
    return [files[name] for name in sorted(files)]


def pooled_windows(data_dir: str | Path, split: str = "train", protocol: Protocol = "schoeller") -> Windows:
    """Benchmark windows of every `pooled_files` file of one split."""
    tracks = [t for path in pooled_files(data_dir, split) for t in split_tracks(read_benchmark(path))]
    return benchmark_windows(tracks, protocol)


def step_seconds(scene: str, eth_true_time: bool = False) -> float:
    """Seconds per benchmark step: 0.4 s by convention; ETH's real 10/6 x 0.4 s if ``eth_true_time``."""
    if scene not in SCENES:
        raise InputError(f"unknown scene {scene!r}; expected one of {SCENES}")
    return ETH_TRUE_STEP_S if (eth_true_time and scene == "eth") else STEP_S


def resample(positions: np.ndarray, dt_in: float, dt_out: float, n_out: int | None = None) -> np.ndarray:
    """Linearly resample evenly spaced positions onto a grid of step ``dt_out`` ending at the last one.

    positions: (N, T, 2) m, sampled every dt_in s (T >= 2). Output sample j (of M) sits at time
    t_last - (M - 1 - j) dt_out. n_out: number of output samples M; by default as many as fit in the
    observed span without extrapolating. Returns (N, M, 2) m.
    Example: 8 steps at 0.4 s -> ``resample(obs, 0.4, 0.1, n_out=10)`` gives the last 0.9 s at 0.1 s.
    """
    positions = np.asarray(positions, dtype=float)
    if positions.ndim != 3 or positions.shape[1] < 2 or positions.shape[2] != 2:
        raise InputError(f"positions must have shape (N, T>=2, 2), got {positions.shape}")
    if not (dt_in > 0 and dt_out > 0):
        raise InputError(f"dt_in and dt_out must be positive, got {dt_in}, {dt_out}")
    last = positions.shape[1] - 1
    fits = int(np.floor(last * dt_in / dt_out + 1e-9)) + 1
    n_out = fits if n_out is None else n_out
    if not 1 <= n_out <= fits:
        raise InputError(f"n_out must be in [1, {fits}] to stay inside the observed span, got {n_out}")
    u = last - np.arange(n_out - 1, -1, -1) * (dt_out / dt_in)  # fractional input index
    u = np.clip(u, 0.0, last)
    left = np.minimum(np.floor(u).astype(int), last - 1)
    weight = (u - left)[None, :, None]
    return (1 - weight) * positions[:, left] + weight * positions[:, left + 1]
