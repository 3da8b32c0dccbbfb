"""The online protocol (issue 27, DESIGN 2.12): ETH/UCY's test recordings replayed in time order, each
window predicted with only what a robot standing there would have seen.

Each test file is one recording. Its windows are the benchmark's (protocol "online": the schoeller
windows, >= 2 future steps, scored where present; "sgan-online": the sgan windows, all 12 future
steps), and a window whose last observation is at frame f may use only the tracks of that recording
that ended before f (last frame < f): the site (sfmnn.predict.site) is fed those tracks in the
order they end and read at f, so nothing of the window's own future, or anyone else's, leaks in.
Time: a frame id is 0.04 s (10 ids per 0.4 s step, the benchmark's convention).

Columns: CV (the last displacement), SFM-NN (the shipped net1's Predictor: the no-goal hypothesis),
SFM-NN real (the one-mode model trained leave-one-out, optional), SFM-NN site (the blend of the
site's goal paths, one guess), SFM-NN site@3 (its three most probable hypotheses, best of 3),
CV-S@3 (sfmnn.experiments.mode_methods), and the ring control SFM-NN ring / ring@3: the same
machinery with `ring_goals` destinations on a circle of `ring_radius` m around each walker's last
observation (nothing learned from the place; what the place itself adds is site minus ring). Each
scene also gets the gain of SFM-NN site over CV per quarter of its recording time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sfmnn.data import eth_ucy
from sfmnn.errors import InputError
from sfmnn.experiments.baselines import constant_velocity
from sfmnn.experiments.benchmark import UNITS
from sfmnn.experiments.metrics import ade, fde, mode_scores, scene_mean
from sfmnn.predict.site import Destinations, Site, SiteConfig
from sfmnn.predict.site_goals import SiteGoalConfig

PROTOCOLS = {"online": "schoeller", "sgan-online": "sgan"}  # online protocol -> the benchmark windows it scores
FRAME_S = eth_ucy.STEP_S / eth_ucy.BENCHMARK_FRAME_STEP  # s per frame id (0.04)
QUARTERS = 4


@dataclass(frozen=True)
class OnlineConfig:
    """The online protocol's settings."""

    site: SiteConfig = field(default_factory=SiteConfig)  # how destinations are learned
    goals: SiteGoalConfig = field(default_factory=SiteGoalConfig)  # how they become hypotheses
    ring_goals: int = 12  # the ring control's destinations per walker
    ring_radius: float = 8.0  # m: their distance from the walker's last observation
    top: int = 3  # SFM-NN site@top: best of this many most probable hypotheses


@dataclass
class Recording:
    """One test file's windows and, per window, the destinations the site held at its last observation."""

    scene: str
    windows: eth_ucy.Windows
    points: np.ndarray  # (N, K, 2) m
    counts: np.ndarray  # (N, K), 0: no destination
    quarter: np.ndarray  # (N,) int 0..3, which quarter of the recording's frames the window's last observation is in


def causal_destinations(tracks: list, frames: np.ndarray, cfg: SiteConfig, frame_s: float = FRAME_S,
                        observed: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """For windows whose last observation is at frames (N,) (frame ids), the site's destinations
    learned from the tracks (eth_ucy.Track) that ended before each: points (N, K, 2) m, counts (N, K)
    (K = cfg.max_destinations; count 0 pads). Tracks are fed in the order they end. observed: the
    windows' positions (N, T, 2) m, for counts of their own (`Site.destinations_for` the last
    position, moving along the last displacement)."""
    k = cfg.max_destinations
    ends = np.array([t.frame[-1] for t in tracks], dtype=np.int64)
    order = np.argsort(ends, kind="stable")
    site = Site(cfg)
    points, counts = np.zeros((len(frames), k, 2)), np.zeros((len(frames), k))
    next_track, cached = 0, {}
    flows = observed is not None and math.isfinite(cfg.flow_prior)
    for i in np.argsort(frames, kind="stable"):  # in time order: the site only ever learns
        f = int(frames[i])
        while next_track < len(order) and ends[order[next_track]] < f:
            t = tracks[order[next_track]]
            site.add_track(t.frame * frame_s, t.position)
            next_track += 1
        if flows:
            d = site.destinations_for(observed[i, -1], observed[i, -1] - observed[i, -2], at=f * frame_s)
            d = d._replace(points=d.points[0], counts=d.counts[0])
        else:
            d = cached[f] if f in cached else cached.setdefault(f, site.destinations(at=f * frame_s))
        points[i, : len(d.counts)], counts[i, : len(d.counts)] = d.points, d.counts
    return points, counts


def recordings(data_dir, scene: str, protocol: str, cfg: SiteConfig) -> list[Recording]:
    """The scene's test files, each one recording with its causal destinations per window."""
    if protocol not in PROTOCOLS:
        raise InputError(f"unknown online protocol {protocol!r}; expected one of {tuple(PROTOCOLS)}")
    out = []
    for path in eth_ucy.scene_files(data_dir, scene, "test"):
        tracks = eth_ucy.split_tracks(eth_ucy.read_benchmark(path))
        w = eth_ucy.benchmark_windows(tracks, PROTOCOLS[protocol])
        if not len(w):
            continue
        points, counts = causal_destinations(tracks, w.frame, cfg, observed=w.observed)
        lo = min(int(t.frame[0]) for t in tracks)
        hi = max(int(t.frame[-1]) for t in tracks)
        quarter = np.minimum((QUARTERS * (w.frame - lo)) // max(hi - lo + 1, 1), QUARTERS - 1)
        out.append(Recording(scene, w, points, counts, quarter))
    return out


def ring_destinations(observed: np.ndarray, k: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """The ring control's destinations: k points (N, k, 2) m evenly on a circle of radius m around each
    last observation (the first straight ahead of the last displacement), counts all 1."""
    last = observed[:, -1]
    heading = np.arctan2(*(observed[:, -1] - observed[:, -2])[:, ::-1].T)
    angle = heading[:, None] + 2 * np.pi * np.arange(k)[None] / k
    points = last[:, None] + radius * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    return points, np.ones((len(observed), k))


def _site_answer(predictor, observed: np.ndarray, dt: float, points, counts):
    """(blend (N, 12, 2), paths (N, K + 1, 12, 2), probs (N, K + 1)) of the Predictor with these destinations."""
    times = eth_ucy.FUTURE_STEPS * dt
    dest = Destinations(points, counts, np.zeros_like(counts), np.zeros_like(counts))
    pred = predictor.predict(observed, dt=dt, horizon=times, step=dt, site=dest)
    return pred.positions, pred.goal_paths, pred.goal_probs


def _top(paths: np.ndarray, probs: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(-probs, axis=1, kind="stable")[:, :k]
    top_p = np.take_along_axis(probs, order, axis=1)
    top_p = np.where(top_p.sum(1, keepdims=True) > 0, top_p, 1.0)
    return np.take_along_axis(paths, order[:, :, None, None], axis=1), top_p / top_p.sum(axis=1, keepdims=True)


def _scores(predicted: np.ndarray, w) -> dict:
    return {"ade": scene_mean(ade(predicted, w.future, w.mask)), "fde": scene_mean(fde(predicted, w.future, w.mask)), "n": int(len(w))}


def evaluate_online(data_dir, predictor, protocol: str = "sgan-online", cfg: OnlineConfig = OnlineConfig(), scenes=eth_ucy.SCENES,
                    extra: dict | None = None, log=None) -> dict:
    """Score the online protocol's columns (module docstring) on every scene. extra: more methods
    (observed (N, 8, 2) m, dt s, scene) -> predictions (N, 12, 2) or (paths (N, K, 12, 2), probs (N, K)),
    e.g. the leave-one-out SFM-NN real and CV-S@3. Returns {"protocol", "scenes": {scene: {column:
    {"ade", "fde", "n"}}}, "average", "average_without_eth", "quarters": {scene: [gain of SFM-NN site
    over CV in ADE, per quarter]}} with distances in m and gains as fractions (0.1: 10 % lower)."""
    say = log or (lambda msg: None)
    result = {"protocol": protocol, "windows": PROTOCOLS[protocol], "units": UNITS, "dt_s": {s: eth_ucy.step_seconds(s) for s in scenes},
              "scenes": {}, "quarters": {}, "quarter_windows": {}}
    for scene in scenes:
        say(f"online protocol: {scene}")
        recs = recordings(data_dir, scene, protocol, cfg.site)
        w = eth_ucy.Windows(*(np.concatenate([getattr(r.windows, key) for r in recs]) for key in ("observed", "future", "mask", "source", "ped", "frame")))
        points, counts, quarter = (np.concatenate([getattr(r, key) for r in recs]) for key in ("points", "counts", "quarter"))
        _score_columns(result, scene, predictor, w, eth_ucy.step_seconds(scene), points, counts, quarter, cfg, extra)
    return _with_averages(result, scenes)


def _score_columns(result: dict, scene: str, predictor, w, dt: float, points, counts, quarter, cfg: OnlineConfig, extra: dict | None) -> None:
    """Score every column on one scene's (or file's) windows w with their causal destinations; into result."""
    cv = constant_velocity(w.observed, dt, eth_ucy.FUTURE_STEPS)
    blend, paths, probs = _site_answer(predictor, w.observed, dt, points, counts)
    ring = _site_answer(predictor, w.observed, dt, *ring_destinations(w.observed, cfg.ring_goals, cfg.ring_radius))
    row = {"CV": _scores(cv, w), "SFM-NN": _scores(paths[:, -1], w)}
    for name, method in (extra or {}).items():
        answer = method(w.observed, dt, scene)
        row[name] = (mode_scores(*(np.asarray(a) for a in answer), w.future, w.mask) | {"n": int(len(w))}
                     if isinstance(answer, tuple) else _scores(np.asarray(answer), w))
    row["SFM-NN site"] = _scores(blend, w)
    row[f"SFM-NN site@{cfg.top}"] = mode_scores(*_top(paths, probs, cfg.top), w.future, w.mask) | {"n": int(len(w))}
    row["SFM-NN ring"] = _scores(ring[0], w)
    row[f"SFM-NN ring@{cfg.top}"] = mode_scores(*_top(ring[1], ring[2], cfg.top), w.future, w.mask) | {"n": int(len(w))}
    result["scenes"][scene] = row
    e_cv, e_site = ade(cv, w.future, w.mask), ade(blend, w.future, w.mask)
    result["quarters"][scene] = [float(1 - e_site[quarter == q].mean() / e_cv[quarter == q].mean()) if (quarter == q).any() else None
                                 for q in range(QUARTERS)]
    result["quarter_windows"][scene] = [int((quarter == q).sum()) for q in range(QUARTERS)]


def _with_averages(result: dict, scenes, without_eth: bool = True) -> dict:
    scenes = list(scenes)
    columns = list(result["scenes"][scenes[0]])
    groups = (("average", scenes),) + ((("average_without_eth", [s for s in scenes if s != "eth"]),) if without_eth else ())
    for key, use in groups:
        if use:
            result[key] = {c: {m: float(np.mean([result["scenes"][s][c][m] for s in use])) for m in ("ade", "fde")} for c in columns}
    return result


def evaluate_online_trajnet(files: dict, rows: dict, predictor, cfg: OnlineConfig = OnlineConfig(), log=None) -> dict:
    """The online protocol on TrajNet++ files ({file name: its scenes}, sfmnn.data.trajnet.read_trajnet;
    rows: {file name: all its track rows}, read_trajnet_rows): each file one recording replayed in the
    order its scenes' observations end; a scene's primary pedestrian (its last 8 observed frames before
    the 12 predicted, as the TrajNet++ evaluation takes them) is predicted with the destinations of the
    file's tracks (every pedestrian's rows, cut at gaps) that ended before its last observed frame.
    Columns and result as `evaluate_online`, one row per file."""
    from sfmnn.experiments.trajnet import PRED_LENGTH, check_scenes

    say = log or (lambda msg: None)
    inputs = check_scenes(files)  # every scene checked before any prediction
    result = {"protocol": "trajnet-online", "windows": "trajnet++", "units": UNITS, "dt_s": {}, "scenes": {}, "quarters": {}, "quarter_windows": {}}
    for name, scenes in inputs.items():
        say(f"online protocol: {name}")
        dts = sorted({dt for *_, dt in scenes})
        if len(dts) > 1:
            raise InputError(f"{name}: its scenes have different frame rates ({', '.join(f'{1 / d:g}' for d in dts)} fps); "
                             "the online protocol replays one recording at one rate")
        steps = np.concatenate([np.diff(s.frames) for s, *_ in scenes])
        frame_step = max(int(np.median(steps)), 1)
        tracks = eth_ucy.split_tracks(rows[name], frame_step=frame_step)
        observed = np.stack([obs[0] for _, obs, _, _ in scenes])  # (S, 8, 2) the primaries
        future = np.stack([s.positions[len(s.frames) - PRED_LENGTH :, 0] for s, *_ in scenes])
        last = np.array([s.frames[len(s.frames) - PRED_LENGTH - 1] for s, *_ in scenes], dtype=np.int64)
        frame_s = dts[0] / frame_step
        mask = np.isfinite(future).all(axis=-1)
        w = eth_ucy.Windows(observed, future, mask, np.full(len(scenes), name), np.array([s.primary for s, *_ in scenes]), last)
        points, counts = causal_destinations(tracks, last, cfg.site, frame_s=frame_s, observed=observed)
        lo = min(int(s.frames[0]) for s, *_ in scenes)
        hi = max(int(s.frames[-1]) for s, *_ in scenes)
        quarter = np.minimum((QUARTERS * (last - lo)) // max(hi - lo + 1, 1), QUARTERS - 1)
        result["dt_s"][name] = dts[0]
        _score_columns(result, name, predictor, w, dts[0], points, counts, quarter, cfg, None)
    return _with_averages(result, list(inputs), without_eth=False)


def markdown_online(result: dict) -> str:
    """The online table: one row per scene (and the averages), ADE/FDE per column; then the gain of
    SFM-NN site over CV per quarter of recording time."""
    columns = list(result["average"])
    label = "File" if result["windows"] == "trajnet++" else "Scene"
    lines = [f"Protocol: {result['protocol']} (causal replay of each test recording; {result['windows']} windows). ADE / FDE in m.", "",
             f"| {label} | n | " + " | ".join(columns) + " |", "|" + "---|" * (len(columns) + 2)]
    for scene, row in result["scenes"].items():
        n = row["CV"]["n"]
        lines.append(f"| {scene} | {n} | " + " | ".join(f"{row[c]['ade']:.3f} / {row[c]['fde']:.3f}" for c in columns) + " |")
    for key, average in (("average", "Average"), ("average_without_eth", "Average without ETH")):
        if key in result:
            lines.append(f"| {average} | | " + " | ".join(f"{result[key][c]['ade']:.3f} / {result[key][c]['fde']:.3f}" for c in columns) + " |")
    lines += ["", "Gain of SFM-NN site over CV in ADE per quarter of recording time (windows):", "",
              f"| {label} | Q1 | Q2 | Q3 | Q4 |", "|---|---|---|---|---|"]
    for scene, gains in result["quarters"].items():
        cells = [("-" if g is None else f"{100 * g:+.1f} % ({n})") for g, n in zip(gains, result["quarter_windows"][scene])]
        lines.append(f"| {scene} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


__all__ = ["OnlineConfig", "PROTOCOLS", "causal_destinations", "evaluate_online", "evaluate_online_trajnet", "markdown_online", "recordings",
           "ring_destinations"]


def site_figure(data_dir, scene: str, out, cfg: OnlineConfig = OnlineConfig(), predictor=None, examples: int = 4):
    """docs/figures/site_<scene>.png: the scene's first test recording, its tracks in grey, the
    destinations the site held at the end of each quarter of the recording (dots sized by count), and
    `examples` windows of the last quarter with their goal paths (width by probability) and true future."""
    from sfmnn.experiments.plots import pyplot, save_figure

    plt = pyplot()
    path = eth_ucy.scene_files(data_dir, scene, "test")[0]
    tracks = eth_ucy.split_tracks(eth_ucy.read_benchmark(path))
    lo, hi = min(int(t.frame[0]) for t in tracks), max(int(t.frame[-1]) for t in tracks)
    marks = [lo + (hi - lo) * (q + 1) // QUARTERS for q in range(QUARTERS)]
    points, counts = causal_destinations(tracks, np.array(marks), cfg.site)
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.5))
    for ax in axes:
        for t in tracks:
            ax.plot(t.position[:, 0], t.position[:, 1], color="0.85", lw=0.5, zorder=0)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    for q, colour in enumerate(("tab:blue", "tab:green", "tab:orange", "tab:red")):
        use = counts[q] > 0
        axes[0].scatter(points[q, use, 0], points[q, use, 1], s=8 * counts[q, use], color=colour, alpha=0.5, label=f"after Q{q + 1}")
    axes[0].legend(loc="best", fontsize=8)
    axes[0].set_title(f"{scene}: destinations learned causally, by quarter")
    w = eth_ucy.benchmark_windows(tracks, "sgan")
    late = np.flatnonzero(w.frame >= marks[2])
    if predictor is not None and len(late):
        pick = late[np.linspace(0, len(late) - 1, examples).astype(int)]
        pts, cts = causal_destinations(tracks, w.frame[pick], cfg.site, observed=w.observed[pick])
        blend, paths, probs = _site_answer(predictor, w.observed[pick], eth_ucy.step_seconds(scene), pts, cts)
        for i in range(len(pick)):
            axes[1].plot(*w.observed[pick[i]].T, "k.-", lw=1)
            axes[1].plot(*w.future[pick[i]].T, "g--", lw=1)
            for j in np.flatnonzero(probs[i] > 0.01):
                axes[1].plot(*paths[i, j].T, color="tab:purple" if j < paths.shape[1] - 1 else "tab:gray", lw=0.5 + 4 * probs[i, j], alpha=0.7)
            axes[1].plot(*blend[i].T, color="tab:red", lw=1.5)
        axes[1].set_title("windows of Q4: observed (black), truth (green dashed), goal paths (purple; today's grey), blend (red)",
                          fontsize=8)
    return save_figure(fig, out)
