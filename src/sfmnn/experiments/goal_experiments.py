"""The goal experiments (paper Fig. 4 and Fig. 8-9) and the numbers behind `sfmnn goals`.

corridor (scene cross): the validation runs of the data the model was trained on (its context names
the scene, run count and seed; other models get the paper's 1200 cross runs, seed 0). Each pedestrian
starts in one waypoint area and walks to one of the other three: its candidate goals are the centroids
of those three areas. hallway: runs simulated in the hallway, a scene Net2 never saw (start area, three
exits: left, right, ahead), all of them used.
Two mode models run the same estimator: Net2, and the oracle (the true SFM with each run's m, tau, v_d
and the data's wall parameters), which separates what the model gets wrong from what the scene leaves
ambiguous. Observations are the simulated positions plus optional Gaussian noise (seeded).

Accuracy: the fraction of runs whose true goal is strictly the most probable, after the observation at
t s since the start, or at a fraction f of the run's duration (sample round(f (length - 1))); once a
run has ended its last estimate stands. The curves drawn credit a run whose true goal ties with m - 1
others for the top 1/m (a pick among them at random): during the warm-up, when every goal keeps its
prior 1/K, they sit at chance 1/K instead of 0. Multimodal scores: at each t in TIMES, every run with a future
predicts the horizon per goal; ADE/FDE (m, over the steps the run still has) of the trajectory toward
the true goal (known goal), of the most probable goal's, best-of-K, and probability-weighted.
"""

from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from sfmnn.data.simulate import PAPER_SIMS, SimConfig, simulate
from sfmnn.data.synthetic import VAL, Dataset
from sfmnn.errors import InputError
from sfmnn.experiments.metrics import ade, best_of_k, fde, probability_weighted
from sfmnn.experiments.plots import draw_scene, pyplot, save_figure
from sfmnn.files import check_writable
from sfmnn.predict.goals import HORIZON, GoalConfig, GoalEstimator, make_estimator, net2_mode, sfm_mode
from sfmnn.world.physics import WallParams
from sfmnn.world.scenes import Scene, make_scene

SCENES = ("cross", "hallway")
TIMES = (1.0, 2.0, 3.0, 4.0)  # s since the start at which accuracy and multimodal scores are reported
FRACTIONS = (0.25, 0.5, 0.75)  # of each run's duration
EXAMPLE = {"cross": ("north", "east"), "hallway": ("start", "ahead")}  # (start, goal) area of the example run
OBSERVED = 1.0  # s observed before the example's predicted trajectories are drawn
MIN_OBS_NOISE = 1e-4  # m: the estimator's measurement noise at noise 0 (a numerical floor; float32 resolves ~1e-6 m)


@dataclass(frozen=True)
class ExperimentConfig:
    """One goal experiment."""

    scene: str = "cross"  # "cross" (validation runs of the model's data) or "hallway" (novel scene)
    runs: int | None = None  # score at most this many runs, in run order (None: all)
    noise: float = 0.0  # m: std of the Gaussian noise added to each observed coordinate
    seed: int = 0  # seed of that noise (and of the hallway's simulation)
    estimator: GoalConfig | None = None  # None: GoalConfig() with obs_noise = max(noise, MIN_OBS_NOISE)

    def __post_init__(self):
        if self.scene not in SCENES:
            raise InputError(f"--scene must be one of {', '.join(SCENES)}, got {self.scene!r}")
        if self.runs is not None and not (isinstance(self.runs, int) and self.runs >= 1):
            raise InputError(f"--runs must be a whole number >= 1, got {self.runs}")
        if not (np.isfinite(self.noise) and self.noise >= 0):
            raise InputError(f"--noise must be >= 0 m, got {self.noise}")

    @property
    def goal_config(self) -> GoalConfig:
        return self.estimator or GoalConfig(obs_noise=max(self.noise, MIN_OBS_NOISE))


class GoalRuns(NamedTuple):
    """The runs of an experiment: R runs, K candidate goals each, T samples."""

    data: Dataset  # the simulated data they come from
    runs: np.ndarray  # (R,) run indices into data
    observations: np.ndarray  # (R, T, 2) m, NaN after each run's end
    goals: np.ndarray  # (R, K, 2) m, candidate goal points
    goal_areas: np.ndarray  # (R, K) int, their indices into data.scene.areas
    truth: np.ndarray  # (R,) int, index of the true goal among the K


def start_areas(scene: Scene, points) -> np.ndarray:
    """Index of the area containing each point (N, 2) m; raises InputError if one lies in none."""
    points = np.asarray(points, np.float64).reshape(-1, 2)
    inside = np.stack([np.all((points >= a.lo) & (points <= a.hi), axis=-1) for a in scene.areas], axis=-1)
    if not inside.any(axis=-1).all():
        raise InputError(f"scene {scene.name}: start point {points[~inside.any(-1)][0]} lies in no area")
    return np.argmax(inside, axis=-1)


def experiment_data(cfg: ExperimentConfig, context: dict) -> tuple[Dataset, np.ndarray]:
    """The simulated data and the run indices to score (see the module docstring)."""
    if cfg.scene == "hallway":
        data = simulate(make_scene("hallway"), SimConfig(sims=PAPER_SIMS["hallway"], seed=cfg.seed))
        runs = data.runs()
    else:
        trained = (context or {}).get("data") or {}
        own = trained.get("scene") == "cross" and trained.get("sims") and trained.get("seed") is not None
        sim = SimConfig(sims=int(trained["sims"]), seed=int(trained["seed"])) if own else SimConfig(sims=PAPER_SIMS["cross"], seed=0)
        data = simulate(make_scene("cross"), sim)
        runs = data.runs(VAL)
    return data, runs[: cfg.runs]


def goal_runs(data: Dataset, runs, noise: float = 0.0, seed: int = 0) -> GoalRuns:
    """Observations, candidate goals and true goal of `runs` of `data`; noise: m, Gaussian, seeded."""
    runs = np.asarray(runs)
    scene = data.scene
    start = start_areas(scene, data.start[runs])
    candidates = np.array([[g for g in scene.goals if g != s] for s in start])
    truth = np.argmax(candidates == data.goal_area[runs][:, None], axis=1)
    if not (candidates[np.arange(len(runs)), truth] == data.goal_area[runs]).all():
        raise InputError("goal_runs: a run's goal is not among its candidate areas")
    goals = np.stack([[scene.areas[k].centroid for k in row] for row in candidates]).astype(np.float32)
    obs = data.positions[runs].astype(np.float64)
    if noise > 0:
        obs = obs + np.random.default_rng(seed).normal(0.0, noise, obs.shape)
    return GoalRuns(data, runs, obs.astype(np.float32), goals, candidates, truth)


def estimators(model, gr: GoalRuns, config: GoalConfig) -> dict[str, GoalEstimator]:
    """The Net2 estimator and the oracle (true SFM, each run's parameters) for the runs."""
    nav = gr.data.scene.navigator()
    d, r = gr.data, gr.runs
    wall = WallParams(**{k: v for k, v in (d.config.get("wall") or {}).items()})
    oracle = sfm_mode(d.m[r], d.tau[r], d.v_d[r], wall)
    return {"net2": make_estimator(nav, gr.goals, net2_mode(model), config),
            "oracle": make_estimator(nav, gr.goals, oracle, config)}


def correct(probabilities, truth) -> np.ndarray:
    """(R, T) bool: the true goal strictly more probable than every other mode, after each observation."""
    p = np.asarray(probabilities, np.float64)
    true = np.take_along_axis(p, truth[:, None, None], axis=2)[..., 0]
    others = np.where(np.arange(p.shape[2]) == truth[:, None, None], -np.inf, p).max(axis=2)
    return true > others


def tie_credit(probabilities, truth) -> np.ndarray:
    """(R, T) float: 1 where the true goal is strictly the most probable, 1/m where it ties with m - 1
    others for the top (a pick among them at random is right 1 in m), else 0."""
    p = np.asarray(probabilities, np.float64)
    top = p == p.max(axis=2, keepdims=True)
    true_top = np.take_along_axis(top, truth[:, None, None], axis=2)[..., 0]
    return np.where(true_top, 1.0 / top.sum(axis=2), 0.0)


def accuracy(probabilities, truth, length, dt: float) -> dict:
    """Accuracy at TIMES (s since the start) and FRACTIONS of each run's duration (strict: ties count as
    wrong), and both curves (ties credited 1/m, `tie_credit`: chance 1/K during the warm-up).

    probabilities: (R, T, M); truth: (R,) int; length: (R,) samples per run.
    Returns {"accuracy_at": {"1.0": ..}, "accuracy_at_fraction": {"0.25": ..}, "curve_time": (t s,
    accuracy), "curve_fraction": (f, accuracy)} (curves as lists), and "warmup_samples": how many first
    samples every run spends at its prior (all goals equally probable).
    """
    ok, credit = correct(probabilities, truth), tie_credit(probabilities, truth)
    p = np.asarray(probabilities)
    at_prior = np.all(p.max(axis=2) == p.min(axis=2), axis=0)  # (T,)
    warmup = int(np.argmin(at_prior)) if not at_prior.all() else len(at_prior)
    R, T = ok.shape
    length = np.asarray(length)
    at = {f"{t:.1f}": float(ok[:, min(int(round(t / dt)), T - 1)].mean()) for t in TIMES}
    grid = np.linspace(0.0, 1.0, 41)
    sample = lambda f: np.round(f * (length - 1)).astype(int)  # noqa: E731
    return {
        "accuracy_at": at,
        "accuracy_at_fraction": {f"{f:g}": float(ok[np.arange(R), sample(f)].mean()) for f in FRACTIONS},
        "curve_time": [(np.arange(T) * dt).tolist(), credit.mean(axis=0).tolist()],
        "curve_fraction": [grid.tolist(), [float(credit[np.arange(R), sample(f)].mean()) for f in grid]],
        "warmup_samples": warmup,
    }


def predict_at(est: GoalEstimator, gr: GoalRuns, k: int, steps: int = HORIZON):
    """Per-goal predictions (goals.GoalPaths, (R, K, steps, 2) m) after observation k of every run.

    The later observations are masked (NaN: not observed) rather than cut, so every call has the
    shape of the whole batch and compiles once.
    """
    obs = gr.observations.copy()
    obs[:, k + 1 :] = np.nan
    return est.predict(est.run(obs).state, steps)


def multimodal_scores(est: GoalEstimator, gr: GoalRuns, steps: int = HORIZON) -> dict:
    """ADE/FDE (m) at every t in TIMES: {t: {"known_goal", "most_probable", "best_of_k",
    "probability_weighted": {"ade", "fde"}, "windows": n}}; truth = the simulated positions."""
    out, data = {}, gr.data
    length = data.length[gr.runs]
    for t in TIMES:
        k = int(round(t / data.dt))
        keep = length > k + 1
        if not keep.any():
            continue
        pred = predict_at(est, gr, k, steps)
        paths = np.asarray(pred.paths)[keep]
        prob = np.asarray(pred.probabilities, np.float64)[keep]
        prob = prob / prob.sum(axis=1, keepdims=True)
        future = data.positions[gr.runs[keep], k + 1 : k + 1 + steps].astype(np.float64)
        future = np.pad(future, ((0, 0), (0, steps - future.shape[1]), (0, 0)), constant_values=np.nan)
        mask = np.isfinite(future).all(axis=-1)
        rows = np.arange(len(paths))
        known = paths[rows, gr.truth[keep]]
        top = paths[rows, np.argmax(prob, axis=1)]
        scores = {
            "known_goal": (ade(known, future, mask), fde(known, future, mask)),
            "most_probable": (ade(top, future, mask), fde(top, future, mask)),
            "best_of_k": best_of_k(paths, future, mask),
            "probability_weighted": probability_weighted(paths, prob, future, mask),
        }
        row = {name: {"ade": float(np.mean(a)), "fde": float(np.mean(f))} for name, (a, f) in scores.items()}
        out[f"{t:.1f}"] = row | {"windows": int(keep.sum())}
    return out


def example_run(gr: GoalRuns, scene_name: str) -> int:
    """Index (into gr.runs) of the first run from EXAMPLE's start area to its goal area (else 0)."""
    start_name, goal_name = EXAMPLE[scene_name]
    names = [a.name for a in gr.data.scene.areas]
    start = start_areas(gr.data.scene, gr.data.start[gr.runs])
    hit = np.flatnonzero((start == names.index(start_name)) & (gr.data.goal_area[gr.runs] == names.index(goal_name)))
    return int(hit[0]) if len(hit) else 0


def plot_example(gr: GoalRuns, i: int, tracks: dict, paths: np.ndarray, path) -> Path:
    """Left: run i's trajectory, its candidate goals and the Net2 trajectory per goal after OBSERVED s;
    right: the goal probabilities over time (Net2 solid, oracle dashed)."""
    plt = pyplot()
    data, r = gr.data, gr.runs[i]
    n = int(data.length[r])
    colors = plt.cm.tab10(np.arange(gr.goals.shape[1]))
    names = [data.scene.areas[k].name for k in gr.goal_areas[i]]
    fig, (ax, ax_p) = plt.subplots(1, 2, figsize=(12, 5), gridspec_kw={"width_ratios": [1, 1.3]})
    draw_scene(ax, data.scene)
    p = data.positions[r, :n]
    k0 = int(round(OBSERVED / data.dt))
    ax.plot(p[:, 0], p[:, 1], color="black", lw=1.5, label="truth")
    ax.plot(p[: k0 + 1, 0], p[: k0 + 1, 1], color="black", lw=4, alpha=0.5, label=f"observed {OBSERVED:g} s")
    for k, (c, name) in enumerate(zip(colors, names)):
        ax.plot(*gr.goals[i, k], "x", color=c, ms=10, mew=2)
        ax.plot(paths[k, :, 0], paths[k, :, 1], "--", color=c, lw=1.5, label=f"net2 toward {name}")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="best", fontsize=7)
    t = np.arange(n) * data.dt
    for name_model, style in (("net2", "-"), ("oracle", "--")):
        prob = np.asarray(tracks[name_model])[i, :n]
        for k, (c, name) in enumerate(zip(colors, names)):
            ax_p.plot(t, prob[:, k], style, color=c, label=f"{name_model}: {name}" + (" (true)" if k == gr.truth[i] else ""))
    ax_p.set_xlabel("time since start (s)")
    ax_p.set_ylabel("goal probability")
    ax_p.set_ylim(-0.02, 1.02)
    ax_p.grid(alpha=0.3)
    ax_p.legend(loc="best", fontsize=7)
    fig.suptitle(f"{data.scene.name} run {r}: goal {names[gr.truth[i]]}")
    return save_figure(fig, path)


def plot_accuracy(results: dict, scene: str, noise: float, path) -> Path:
    """Accuracy over time since the start and over the fraction of each run's duration, per model."""
    plt = pyplot()
    fig, (ax_t, ax_f) = plt.subplots(1, 2, figsize=(11, 4))
    for name, style in (("net2", "-"), ("oracle", "--")):
        acc = results[name]
        ax_t.plot(*acc["curve_time"], style, label=name)
        ax_f.plot(*acc["curve_fraction"], style, label=name)
    warm = results["net2"]["warmup_samples"]  # the filter keeps its prior until Net2's window is full
    if warm:
        ax_t.axvspan(0.0, results["net2"]["curve_time"][0][warm - 1], color="gray", alpha=0.12, label="warm-up (prior: chance)")
    ax_t.set_xlabel("time since start (s)")
    ax_t.set_xlim(0, 10)
    ax_f.set_xlabel("fraction of the run's duration")
    for ax in (ax_t, ax_f):
        ax.axhline(1.0 / results["goals"], color="gray", lw=0.8, ls=":", label="chance")
        ax.set_ylabel("true goal most probable (fraction of runs; a tie of m shares 1/m)")
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right")
    fig.suptitle(f"{scene}: {results['runs']} runs, observation noise {noise:g} m")
    return save_figure(fig, path)


def goal_experiment(model, cfg: ExperimentConfig = ExperimentConfig(), out=None, multimodal: bool = True) -> dict:
    """Run one experiment for a Net2 model (sfmnn.learn.model.Model). out: folder for the figures
    goals_<scene>[_noise<sigma>]_example.png and _accuracy.png (None: no figures).

    Returns {"scene", "runs", "noise_m", "goals" (K), "net2": accuracy(...), "oracle": accuracy(...),
    "multimodal": {"net2": .., "oracle": ..}, "figures": [paths]}.
    """
    stem = f"goals_{cfg.scene}" + (f"_noise{cfg.noise:g}" if cfg.noise else "")
    figures = [] if out is None else [check_writable(Path(out) / f"{stem}_{kind}.png") for kind in ("example", "accuracy")]
    data, runs = experiment_data(cfg, getattr(model, "context", {}))
    gr = goal_runs(data, runs, cfg.noise, cfg.seed)
    ests = estimators(model, gr, cfg.goal_config)
    tracks = {name: est.run(gr.observations).probabilities for name, est in ests.items()}
    result = {"scene": cfg.scene, "runs": int(len(runs)), "noise_m": float(cfg.noise), "goals": int(gr.goals.shape[1])}
    for name, prob in tracks.items():
        result[name] = accuracy(prob, gr.truth, data.length[runs], data.dt)
    if multimodal:
        result["multimodal"] = {name: multimodal_scores(est, gr) for name, est in ests.items()}
    if figures:
        i = example_run(gr, cfg.scene)
        paths = np.asarray(predict_at(ests["net2"], gr, int(round(OBSERVED / data.dt))).paths)[i]
        plot_example(gr, i, tracks, paths, figures[0])
        plot_accuracy(result, cfg.scene, cfg.noise, figures[1])
    result["figures"] = [str(f) for f in figures]
    return result


def goals_report(model, scene: str = "cross", runs: int | None = None, noise: float = 0.0, out=None, seed: int = 0) -> dict:
    """What `sfmnn goals --json` prints: model is a model file or a Model; figures go to folder `out`.

    {"runs", "noise_m", "accuracy_at", "accuracy_at_fraction", "oracle": {"accuracy_at",
    "accuracy_at_fraction"}} for Net2 and the oracle, plus "scene", "multimodal" and "figures".
    """
    if isinstance(model, (str, Path)):
        from sfmnn.learn.model import load_model

        model = load_model(model, expect="net2")
    r = goal_experiment(model, ExperimentConfig(scene=scene, runs=runs, noise=noise, seed=seed), out)
    keys = ("accuracy_at", "accuracy_at_fraction")
    return {"runs": r["runs"], "noise_m": r["noise_m"], **{k: r["net2"][k] for k in keys},
            "oracle": {k: r["oracle"][k] for k in keys}, "scene": scene, "multimodal": r["multimodal"],
            "figures": r["figures"]}
