"""Pedestrian histories made into network input for the Predictor (numpy, float64).

`prepare` validates positions and time stamps, sorts each pedestrian's valid samples, shifts them to
its own last sample, estimates its position and velocity there from the whole history with the
Kalman filter of sfmnn.predict.state_estimate, and builds the network's window from that state (the
last 10 points of the 0.1 s grid on the straight line through the estimate, so tracker noise does
not reach the network's direction and speed). The goal filter's longer grid is the samples linearly
resampled onto the same 0.1 s grid. Both are relative to the estimated position (the origin). Then
each pedestrian gets its status. The rules, in the order they are checked, and what each status
predicts: sfmnn.predict.predictor's docstring (the one place they are written down). Bad input raises InputError with one line naming what was wrong.
"""

import functools
import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from sfmnn.errors import InputError
from sfmnn.learn.features import WINDOW
from sfmnn.predict.state_estimate import TrackingNoise, kalman_filter, kalman_weights
from sfmnn.predict.units import check_samples

STATUS = ("ok", "padded", "still", "short", "empty", "stale")
OK, PADDED, STILL_, SHORT, EMPTY, STALE = range(len(STATUS))


@dataclass(frozen=True)
class PreparedHistories:
    """Histories prepared for the network, per pedestrian (N rows)."""

    origin: np.ndarray  # (N, 2) float64 m, estimated position at the last valid sample (0 for empty)
    velocity: np.ndarray  # (N, 2) float64 m/s, estimated velocity there (also for the ones held still; 0 for empty)
    window: np.ndarray  # (N, 10, 2) float32 m, relative to origin
    state_cov: np.ndarray  # (N, 3) float64 (pp, pv, vv) per axis, m^2, m^2/s, m^2/s^2 (NaN for empty)
    grid: np.ndarray | None  # (G, N, 2) float32 m relative to origin, NaN before the first sample
    lag: np.ndarray  # (N,) float64 s, t0 - own last sample time
    status: np.ndarray  # (N,) int8 codes into STATUS
    t0: float


def _fail(message: str):
    raise InputError(message)



def padded_state(hist: PreparedHistories, b: int):
    """Each pedestrian's estimated state padded to a batch of b for a compiled call: velocity (B, 2)
    m/s, lag (B,) s, the filter's state_cov (B, 3), float32 (zeros in the padding), and hold (B,) bool,
    whether it is held where it is (standing, or padding)."""
    n = hist.origin.shape[0]
    v0, lag, state_cov = np.zeros((b, 2), np.float32), np.zeros(b, np.float32), np.zeros((b, 3), np.float32)
    v0[:n], lag[:n], state_cov[:n] = hist.velocity, hist.lag, hist.state_cov
    hold = np.ones(b, bool)
    hold[:n] = hist.status >= STILL_
    return v0, lag, state_cov, hold

def _sample_times(n: int, t: int, dt, times, model_dt: float) -> tuple[np.ndarray, bool]:
    """Time stamps (T,) shared or (N, T) per pedestrian, float64 s, and whether they are shared."""
    if dt is not None and times is not None:
        _fail("give either dt or times, not both")
    if times is None:
        dt = model_dt if dt is None else dt
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            _fail(f"dt must be a number of seconds, got {dt!r}")
        if not (math.isfinite(dt) and dt > 0):
            _fail(f"dt must be a finite number > 0 s, got {dt}")
        return np.arange(t, dtype=np.float64) * dt, True
    try:
        ts = np.asarray(times, dtype=np.float64)
    except (TypeError, ValueError):
        _fail("times must be numbers (seconds)")
    if ts.shape not in ((t,), (n, t)):
        _fail(f"times must have shape ({t},) or ({n}, {t}) to match positions, got {ts.shape}")
    if np.isinf(ts).any():
        where = np.argwhere(np.isinf(ts))[0].tolist()
        _fail(f"times must be finite (NaN marks a missing sample), found inf at index {where}")
    return ts, ts.ndim == 1


def prepare(positions, dt, times, model_dt: float, grid_len: int, max_gap: float, still_speed: float,
            noise: TrackingNoise = TrackingNoise(), grid_dt: float | None = None) -> PreparedHistories:
    """Validate, estimate and resample (the rules: sfmnn.predict.predictor's docstring). grid_len:
    points of the resampled grid (0: none), grid_dt: s between them (default model_dt), the last at
    each one's last sample."""
    try:
        pos = np.asarray(positions, dtype=np.float64)
    except (TypeError, ValueError):
        _fail("positions must be numbers: an (N, T, 2) array in m")
    if pos.ndim != 3 or pos.shape[2] != 2:
        hint = " (one pedestrian: positions[None])" if pos.ndim == 2 else ""
        _fail(f"positions must have shape (N, T, 2) in m, got {pos.shape}{hint}")
    n, t = pos.shape[:2]
    finite = bool(np.isfinite(pos).all())
    if not finite and np.isinf(pos).any():
        i, j, _ = np.argwhere(np.isinf(pos))[0]
        _fail(f"positions must be finite (NaN marks a missing sample), found inf at pedestrian {i}, sample {j}")
    ts, shared = _sample_times(n, t, dt, times, model_dt)
    g = max(grid_len, 1)
    grid_dt = model_dt if grid_dt is None else grid_dt
    base = _common_base(pos, ts, shared, finite) if n and t else None
    if base is not None:
        rel, count = base
        _check_units(pos, np.broadcast_to(rel, (n, t)))
        return _prepare_regular(pos, rel, ts[-1] if shared else ts[:, -1], count, model_dt, grid_dt, g, grid_len > 0, max_gap, still_speed, noise)
    valid = ~np.isnan(pos).any(axis=-1) & ~np.isnan(ts)
    # sort by time, invalid samples last; of equal time stamps keep the one given last
    tt = np.broadcast_to(ts, (n, t))
    order = np.argsort(np.where(valid, tt, np.inf), axis=1, kind="stable")
    tt, pos, valid = (np.take_along_axis(a, order if a.ndim == 2 else order[..., None], axis=1)
                      for a in (tt, pos, valid))
    dup = valid[:, :-1] & valid[:, 1:] & (tt[:, 1:] == tt[:, :-1])
    valid[:, :-1] &= ~dup
    order = np.argsort(np.where(valid, tt, np.inf), axis=1, kind="stable")
    tt, pos, valid = (np.take_along_axis(a, order if a.ndim == 2 else order[..., None], axis=1)
                      for a in (tt, pos, valid))
    count = valid.sum(axis=1)
    _check_units(np.where(valid[..., None], pos, np.nan), tt)  # valid samples come first, sorted
    rows = np.arange(n)
    last = np.maximum(count - 1, 0)
    t_last = np.where(count > 0, tt[rows, last] if t else 0.0, -np.inf)
    origin = np.where(count[:, None] > 0, pos[rows, last] if t else 0.0, 0.0)
    t0 = float(t_last.max()) if n and (count > 0).any() else 0.0
    lag = np.where(count > 0, t0 - t_last, 0.0)
    grid = resample_grid(tt, pos, count, t_last, origin, grid_dt, g).transpose(1, 0, 2) if grid_len > 0 else None
    rel = np.where(valid[..., None], pos - origin[:, None], 0.0)
    shift, velocity, cov = kalman_filter(np.where(valid, tt, 0.0), valid, rel, noise)  # shift: estimate - last sample
    t_first = np.where(count > 0, tt[:, 0] if t else 0.0, 0.0)
    padded = t_last - t_first < (WINDOW - 1) * model_dt - 1e-9
    return _finish(origin + shift, velocity, grid - shift[None] if grid_len > 0 else None, cov, lag, padded, count,
                   t0, model_dt, max_gap, still_speed)


@functools.cache
def _offsets(model_dt: float) -> np.ndarray:
    """The window's times relative to its last sample, (10, 1) s: -0.9 .. 0 at 0.1 s (read-only)."""
    offsets = ((np.arange(WINDOW) - (WINDOW - 1)) * model_dt)[:, None]
    offsets.flags.writeable = False
    return offsets


def _finish(origin, velocity, grid, cov, lag, padded, count, t0, model_dt, max_gap, still_speed) -> PreparedHistories:
    """Each pedestrian's rule (sfmnn.predict.predictor's docstring), and the arrays for the network
    (the window: the last 10 points of the 0.1 s grid on the line through the estimated state)."""
    n = origin.shape[0]
    window = _offsets(model_dt)[None] * velocity[:, None]
    speed = np.sqrt(velocity[:, 0] ** 2 + velocity[:, 1] ** 2)  # np.hypot is several times slower
    status = np.full(n, OK, np.int8)
    status[padded] = PADDED
    status[speed < still_speed] = STILL_
    status[lag > max_gap] = STALE
    status[count == 1] = SHORT
    status[count == 0] = EMPTY
    hold = status >= STILL_
    if hold.any():
        window = np.where(hold[:, None, None], 0.0, window)
        if grid is not None:
            grid = np.where(hold[None, :, None], np.nan, grid)
    return PreparedHistories(origin, velocity, window.astype(np.float32), cov,
                             None if grid is None else grid.astype(np.float32), lag, status, t0)


_MATRICES: OrderedDict = OrderedDict()
MATRICES_KEPT = 128  # time bases cached: a stream meets one per number of samples a track has (up to history / 0.1 s + 1)


def _regular_matrices(ts: np.ndarray, model_dt: float, grid_dt: float, g: int, noise: TrackingNoise):
    """For one increasing time base ts (T,): the filter's position map wp (T,) (the estimate minus
    the last sample = wp @ (z - z_last)), its velocity map wv (T,), the interpolation matrix (g, T)
    of the grid at grid_dt s (NaN rows before the first sample), the state covariance (3,), and
    whether less than the window's span (at model_dt) was observed.

    They depend on the stamps relative to the last one only, which are rounded to 1 us and are the
    cache key: a loop passing absolute stamps (a clock at 1.7e9 s carries ~2e-7 s of float64 noise)
    meets the same maps at every call, and the answer never depends on what was cached before."""
    ts = np.round(ts - ts[-1], 6)
    key = (ts.tobytes(), model_dt, grid_dt, g, noise)
    if key in _MATRICES:
        _MATRICES.move_to_end(key)
        return _MATRICES[key]
    t = len(ts)
    q = ts[-1] + (np.arange(g) - (g - 1)) * grid_dt
    right = np.clip(np.searchsorted(ts, q, side="right"), 1, max(t - 1, 1))
    left = right - 1 if t > 1 else np.zeros(g, int)
    right = np.minimum(right, t - 1)
    span = ts[right] - ts[left]
    w = np.where(span > 0, (q - ts[left]) / np.where(span > 0, span, 1.0), 0.0)
    M = np.zeros((g, t))
    M[np.arange(g), left] += 1 - w
    M[np.arange(g), right] += w
    M[q < ts[0] - 1e-9] = np.nan
    wp, wv, cov = kalman_weights(ts[None], np.ones((1, t), bool), noise)
    entry = (wp[0], wv[0], M - wp, cov[0], bool(ts[-1] - ts[0] < (WINDOW - 1) * model_dt - 1e-9))
    _MATRICES[key] = entry
    if len(_MATRICES) > MATRICES_KEPT:
        _MATRICES.popitem(last=False)
    return entry


def _check_units(pos, tt) -> None:
    """sfmnn.predict.units.check_samples over the steps between consecutive valid samples (pos (N,
    T, 2) m, NaN where missing, and its stamps tt (N, T) s, each row's valid samples consecutive)."""
    step = np.diff(pos, axis=1)
    ok = ~np.isnan(step).any(axis=-1)
    dist = np.sqrt(step[..., 0][ok] ** 2 + step[..., 1][ok] ** 2)
    check_samples(np.diff(tt, axis=1)[ok], dist)


def _common_base(pos, ts, shared: bool, finite: bool):
    """(rel (T,) s, count (N,)) when prepare's common case holds: each row's valid samples are its
    last count[i] ones, at the same stamps relative to its last one (rel[-count[i]:]; shared stamps
    increasing, or each row's a shifted copy to 1 us: histories resampled onto a grid ending at each
    one's last sample, as a PredictionStream gives them); else None."""
    n, t = pos.shape[:2]
    if shared:
        if not (np.isfinite(ts).all() and (t < 2 or (np.diff(ts) > 0).all())):
            return None
        if finite:
            return ts - ts[-1], np.full(n, t)
        valid = ~np.isnan(pos).any(axis=-1)
    else:
        valid = ~(np.isnan(pos).any(axis=-1) | np.isnan(ts))
    if (valid[:, :-1] & ~valid[:, 1:]).any():  # a valid sample before a missing one
        return None
    count = valid.sum(axis=1)
    if shared:
        return ts - ts[-1], count
    with np.errstate(invalid="ignore"):
        rel = ts - ts[:, -1:]  # NaN where missing
    full = int(np.argmax(count))
    # the longest row's stamps, also where its positions are missing (a stream gives every row the
    # whole grid's stamps): the same time base, so the same cached maps, whoever is the longest
    base = np.where(np.isfinite(rel[full]), rel[full], 0.0)
    if np.abs(np.where(valid, rel - base, 0.0)).max(initial=0.0) > 1e-6:
        return None
    c = count[full]
    if c > 1 and not (np.diff(base[t - c:]) > 0).all():
        return None
    return base, count


def _prepare_regular(pos, rel, t_last, count, model_dt, grid_dt, g, need_grid, max_gap, still_speed, noise) -> PreparedHistories:
    """prepare's common case (`_common_base`): rel (T,) s; t_last: each row's last stamp, (N,) or one
    for all; count (N,). Everyone with all T samples: one matrix product; otherwise each row's maps
    are gathered from `_suffix_maps` (one row per number of samples) and applied in one product."""
    n, t = pos.shape[:2]
    if (count == t).all():
        wp, wv, Mg, cov, padded = _regular_matrices(rel, model_dt, grid_dt, g, noise)
        last = pos[:, -1]
        z = (pos - last[:, None]).transpose(1, 0, 2).reshape(t, 2 * n)  # one GEMM for all rows
        origin = last + (wp @ z).reshape(n, 2)
        velocity = (wv @ z).reshape(n, 2)
        # einsum, not @: a product this size starts OpenBLAS's worker threads, which then spin for a
        # while and take a core from the compiled rollout (docs/benchmarks.md)
        grid = np.einsum("gt,tk->gk", Mg, z).reshape(g, n, 2) if need_grid else None
        cov, padded = np.broadcast_to(cov, (n, 3)), np.full(n, padded and t > 1)
    else:
        wp, wv, Mg, cov, padded = _suffix_maps(rel, count, model_dt, grid_dt, g, noise, need_grid)
        last = np.where((count > 0)[:, None], pos[:, -1], 0.0)
        z = np.where(np.isnan(pos), 0.0, pos - last[:, None])  # (N, T, 2); the missing samples weigh 0
        origin = last + np.einsum("nt,ntk->nk", wp, z)
        velocity = np.einsum("nt,ntk->nk", wv, z)
        grid = np.einsum("ngt,ntk->gnk", Mg, z) if need_grid else None
    seen = count > 0
    t_last = np.broadcast_to(np.asarray(t_last, np.float64), (n,))
    t0 = float(t_last[seen].max()) if seen.any() else 0.0
    lag = np.where(seen, t0 - np.where(seen, t_last, t0), 0.0)
    return _finish(origin, velocity, grid, cov, lag, padded, count, t0, model_dt, max_gap, still_speed)


_SUFFIX_MAPS: OrderedDict = OrderedDict()
SUFFIX_MAPS_KEPT = 8  # time bases whose per-count maps are kept (a stream meets one)


def _suffix_maps(rel, count, model_dt, grid_dt, g, noise, need_grid):
    """Each row's maps when its valid samples are the last count[i] of the time base rel (T,) s:
    `_regular_matrices` of rel[-c:] zero-padded to T, for c = count[i]: wp, wv (N, T), the grid's
    map (N, g, T) (None without need_grid), cov (N, 3) (NaN for c = 0), padded (N,). The padded
    maps of each c are computed once per time base (rounded to 1 us, as `_regular_matrices`)."""
    t = len(rel)
    key = (np.round(rel - rel[-1], 6).tobytes(), model_dt, grid_dt, g, noise)
    if key not in _SUFFIX_MAPS:
        cov0 = np.full((t + 1, 3), np.nan)
        _SUFFIX_MAPS[key] = {"wp": np.zeros((t + 1, t)), "wv": np.zeros((t + 1, t)), "cov": cov0, "padded": np.zeros(t + 1, bool),
                             "grid": np.full((t + 1, g, t), np.nan), "done": np.zeros(t + 1, bool)}
        if len(_SUFFIX_MAPS) > SUFFIX_MAPS_KEPT:
            _SUFFIX_MAPS.popitem(last=False)
    _SUFFIX_MAPS.move_to_end(key)
    maps = _SUFFIX_MAPS[key]
    for c in np.unique(count):
        if c and not maps["done"][c]:
            wp, wv, Mg, cov, padded = _regular_matrices(rel[t - c:], model_dt, grid_dt, g, noise)
            maps["wp"][c, t - c:], maps["wv"][c, t - c:], maps["cov"][c], maps["padded"][c] = wp, wv, cov, padded and c > 1
            maps["grid"][c] = 0.0
            maps["grid"][c, :, t - c:] = Mg  # NaN rows before the first sample stay NaN
            maps["done"][c] = True
    return (maps["wp"][count], maps["wv"][count], maps["grid"][count] if need_grid else None, maps["cov"][count],
            maps["padded"][count])


def resample_grid(tt, pos, count, t_last, origin, grid_dt: float, g: int):
    """Linear interpolation of each row's valid samples (sorted, first count[i] columns) at
    t_last - (g - 1 - j) grid_dt, j = 0 .. g-1, relative to origin: the grid (N, g, 2), NaN before
    the first sample."""
    n, t = pos.shape[:2]
    offsets = (np.arange(g) - (g - 1)) * grid_dt  # (g,) s, <= 0
    if n == 0 or t == 0:
        return np.full((n, g, 2), np.nan)
    rel_t = np.where(np.arange(t) < count[:, None], tt - t_last[:, None], np.inf)  # (N, T), <= 0 valid
    rel_p = pos - origin[:, None]
    span = float(np.nanmax(np.where(np.isfinite(rel_t), -rel_t, 0.0), initial=0.0))
    big = 2.0 * (span + g * grid_dt + 1.0)
    band = np.arange(n)[:, None] * big
    key = (np.where(np.isfinite(rel_t), rel_t, big / 2) + band).ravel()  # globally increasing
    q = offsets[None] + band  # (N, g)
    c = np.searchsorted(key, q.ravel(), side="right").reshape(n, g) - np.arange(n)[:, None] * t
    c = np.minimum(c, count[:, None])  # samples with time <= query
    left = np.clip(c - 1, 0, t - 1)
    right = np.clip(np.minimum(c, count[:, None] - 1), 0, t - 1)
    before = (c < 1) | (count[:, None] == 0)  # query earlier than the first sample
    return _interpolate(rel_t, rel_p, left, right, offsets, before)


def resample_frames(stamps, pos, t_last, grid_dt: float, g: int):
    """`resample_grid` for tracks detected in shared frames (a PredictionStream's buffer): stamps
    (L,) s increasing, pos (N, L, 2) m with NaN where a track was not detected, t_last (N,) s each
    one's last detection (a frame stamp). The grid (N, g, 2) m at t_last - (g - 1 - j) grid_dt, NaN
    before each one's first detection; equal to resample_grid on each track's detections (tested)."""
    n, length = pos.shape[:2]
    offsets = (np.arange(g) - (g - 1)) * grid_dt
    if n == 0 or length == 0:
        return np.full((n, g, 2), np.nan)
    valid = ~np.isnan(pos[..., 0])
    frame = np.arange(length)
    prev = np.maximum.accumulate(np.where(valid, frame, -1), axis=1)  # (N, L) the latest detection at or before each frame
    after = np.minimum.accumulate(np.where(valid, frame, length)[:, ::-1], axis=1)[:, ::-1]  # the first at or after
    rel_t = stamps[None] - t_last[:, None]  # (N, L) s, as resample_grid's
    k = (rel_t[:, None, :] <= offsets[None, :, None]).sum(-1) - 1  # (N, g): the last frame at or before each query
    rows = np.arange(n)[:, None]
    left = np.where(k >= 0, prev[rows, np.maximum(k, 0)], -1)
    right = np.where(k + 1 < length, after[rows, np.minimum(k + 1, length - 1)], length)
    before = left < 0
    left = np.maximum(left, 0)
    right = np.where(right < length, right, left)  # none later: the query is the last detection
    return _interpolate(rel_t, pos, left, right, offsets, before)


def _interpolate(rel_t, rel_p, left, right, offsets, before):
    """Between samples left and right (N, g) of each row (rel_t (N, T) s, rel_p (N, T, 2) m) at the
    times offsets (g,): the grid (N, g, 2), NaN where before (N, g)."""
    tl, tr = np.take_along_axis(rel_t, left, 1), np.take_along_axis(rel_t, right, 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        span_lr = tr - tl
        w = np.where((right > left) & np.isfinite(span_lr) & (span_lr > 0), (offsets[None] - tl) / span_lr, 0.0)
    pl = np.take_along_axis(rel_p, left[..., None], 1)
    pr = np.take_along_axis(rel_p, right[..., None], 1)
    grid = pl + w[..., None] * (pr - pl)
    return np.where(before[..., None], np.nan, grid)
