"""The prediction call for planners: numpy histories in, numpy trajectories out (issue 6).

    pred = Predictor.from_pretrained("net1").predict(positions, dt=0.1)     # positions (N, T, 2) m
    pred.positions                                                          # (N, H, 2) m, 0.1 .. 4.8 s

Every pedestrian's history is made into the network's input the same way: its valid samples
(finite x and y, finite time) sorted by time (of samples with equal time stamps the one given last
counts) and shifted to its own last sample (so 1e6 m coordinates keep float32 precision: the network
only ever sees metres around the pedestrian). Its position and velocity at the last sample are
estimated from the whole history by the constant-velocity Kalman filter of
sfmnn.predict.state_estimate (tracker noise, `tracking_noise`, is averaged out instead of being read
as a change of direction); the window is the last 10 points of the model's 0.1 s grid on the straight
line through that state, and the estimated position is where the prediction starts. Then one rule
answers (`Prediction.status`, checked in this order):

    "empty"   no valid sample: nothing is known, positions are 0 (meaningless: mask them out)
    "short"   one valid sample: stands still there
    "stale"   last sample more than `max_gap` s before the reference time: stands still at its
              estimated position then
    "still"   estimated speed below `still_speed` m/s: stands still at its estimated position (a
              standing pedestrian's detection noise would otherwise be read as a walking direction)
    "padded"  less than the window's 0.9 s observed: the network, from the state the filter has
              after what was observed
    "ok"      the network's open-loop rollout from the window (sfmnn.predict.dynamics)
    "goal_unknown"  (Net2 only) as "ok" or "padded", but the goal filter preferred no goal (its
              probabilities are all equal: the history is shorter than the filter's 1 s warm-up):
              `positions` is then the motion model's (Net1's) path, which does not depend on the
              order the goals were given in

The reference time t0 is the latest valid sample over all pedestrians; a pedestrian last seen
earlier (a dropped detection) is rolled out from its own last sample and read at the same absolute
times t0 + step .. t0 + H step as everyone else. Results are finite for every input the checks let
through (but the covariance of an "empty" pedestrian, NaN); bad input raises InputError with one line
naming what was wrong.

Every path comes with a covariance per time (`Prediction.covariance`, m^2): the filter's state
uncertainty carried ahead plus a walker's deviation along and across the path's heading, fitted on
real walkers (sfmnn.predict.uncertainty; how well it covers them: docs/predictor.md).

Networks: Net1 predicts from motion alone (no goals, no walls). Net2 needs candidate goals: it rolls
out once per goal with e_d along the shortest collision-free path through the walls (the navigator
is built once per distinct walls array and cached), and the GPB1 filter of sfmnn.predict.goals, run over
the resampled history (at most `goal_history` s), gives each goal's probability; `positions` is then
the path to the most probable goal (status "goal_unknown" above when there is none).

The histories are prepared by sfmnn.predict.histories; the rollout (sfmnn.predict.dynamics_kernel) and the goal filter
(sfmnn.predict.goals_kernel) are compiled calls in component form (every quantity a vector over
pedestrians, which XLA's CPU backend fuses and vectorises far better than arrays with trailing
axes of 2 or 4). They compile once per shape: the number of pedestrians is padded
up to a power of two (at least 8), so a control loop whose crowd changes size compiles at most
log2(N) times; the horizon (in 0.1 s steps), the number of goals and walls, and the length of the
history (with goals) are the other keys. `Predictor.warmup` compiles a shape ahead of time.
Measured: bench/predict.py, docs/benchmarks.md.
"""

from __future__ import annotations

import functools
import math
import numbers
import os
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from importlib import resources
from os import PathLike
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from sfmnn.errors import InputError
from sfmnn.files import file_kind
from sfmnn.learn.features import WINDOW
from sfmnn.learn.model import Model, load_model
from sfmnn.learn.modes import DT as MODE_DT
from sfmnn.learn.modes import KIND as MODES_KIND
from sfmnn.learn.modes import ModeModel, load_modes
from sfmnn.learn.social import load_social
from sfmnn.predict.dynamics import Interaction
from sfmnn.predict.dynamics_kernel import compiled_rollout_paths
from sfmnn.predict.goals import GoalConfig
from sfmnn.predict.goals_kernel import filter_consts, gpb1
from sfmnn.predict.histories import STATUS, STILL_, PreparedHistories, prepare
from sfmnn.predict.mode_prediction import MODE_OBS, MODE_OBS_DT, predict_modes
from sfmnn.predict.path_prediction import predict_path
from sfmnn.predict.prediction import Prediction
from sfmnn.predict.readout import STATUS_NAMES, path_covariance, positions_at
from sfmnn.predict.site import Destinations, Site
from sfmnn.predict.site_goals import SiteGoalConfig
from sfmnn.predict.site_prediction import predict_site, site_destinations
from sfmnn.predict.state_estimate import TrackingNoise
from sfmnn.predict.stream import PredictionStream
from sfmnn.predict.uncertainty import MotionNoise
from sfmnn.predict.units import length_factor, scaled, time_factor
from sfmnn.world.geometry import check_walls
from sfmnn.world.navigation import Navigator, build_navigator, plan_goal
from sfmnn.world.robot import RobotAvoidance
from sfmnn.world.social import AnisotropicRepulsion

MIN_BUCKET = 8  # smallest padded number of pedestrians
SPLIT = 512  # padded batches at least this big run in two halves side by side (open space; docs/benchmarks.md)
GOAL_UNKNOWN = "goal_unknown"  # the status of a pedestrian whose goal probabilities are all equal
UNINFORMATIVE = 1e-6  # goal probabilities closer together than this carry no information
MAX_HORIZON = 60.0  # s: longer horizons are refused (each distinct one compiles a new loop)
NAV_CACHE = 8  # navigators kept: one per distinct walls array, one per set of nodes goals can use
PRETRAINED = "pretrained"  # package folder of the shipped models: <name>.safetensors
SOCIAL = "social/eth-ucy.safetensors"  # the shipped social branch, in PRETRAINED
ROBOT_RADIUS = 0.3  # m: predict's default robot radius
MAX_JOINT = 512  # pedestrians rolled out jointly at most (every pair interacts: (N, N) arrays per step)
MAX_JOINT_LAG = 0.25  # s: a pedestrian last seen longer before t0 than this is rolled out without the others
MAX_ROBOT_RADIUS = 3.0  # m


def padded_size(n: int) -> int:
    """Padded batch size for n pedestrians: 1 for one (its scalar loop runs in about half the time
    of a batch of 8, docs/benchmarks.md), else the next power of two from MIN_BUCKET (a bucket of 48
    between 32 and 64 saved under 5% of a call: docs/benchmarks.md)."""
    return 1 if n == 1 else max(MIN_BUCKET, 1 << max(0, n - 1).bit_length())


def _fail(message: str):
    raise InputError(message)


# ---------------------------------------------------------------------------------------------


def _check_walls(walls) -> np.ndarray | None:
    w = check_walls(walls)
    return w if len(w) else None


def _check_goals(goals, n: int) -> np.ndarray | None:
    if goals is None:
        return None
    try:
        g = np.asarray(goals, dtype=np.float64)
    except (TypeError, ValueError):
        _fail("goals must be numbers: (K, 2) or (N, K, 2) points in m")
    if g.ndim == 2 and g.shape[1] == 2 and g.shape[0] >= 1:
        g = np.broadcast_to(g, (n, g.shape[0], 2))
    elif not (g.ndim == 3 and g.shape[0] == n and g.shape[2] == 2 and g.shape[1] >= 1):
        _fail(f"goals must have shape (K, 2) or ({n}, K, 2) with K >= 1, in m; got {g.shape}")
    if not np.isfinite(g).all():
        _fail("goals must be finite")
    return g


class Predictor:
    """Predicts pedestrians' next seconds with a trained Net1 or Net2 (see the module docstring).

    model: a sfmnn.learn.model.Model. still_speed: m/s below which a pedestrian counts as standing.
    max_gap: s; a pedestrian last seen longer ago than this before the reference time stands still.
    goal_history: s of resampled history the goal filter runs over (Net2 with goals; longer
    histories are cut, which bounds the cost). goal_config: sfmnn.predict.goals.GoalConfig for the filter
    (None: its defaults at the model's dt). tracking_noise: sfmnn.predict.state_estimate.TrackingNoise,
    the state estimate's noise levels (None: its defaults, 2 cm position noise). motion_model: the
    Net1 Model a Net2 predictor answers with when no goal is preferred (status "goal_unknown"; None:
    the shipped net1, loaded when first needed). motion_noise: sfmnn.predict.uncertainty.MotionNoise,
    a walker's deviation from the path in the covariance (None: the values fitted on ETH/UCY).
    social: sfmnn.world.social.AnisotropicRepulsion, how pedestrians push each other in
    `predict(..., joint=True)` (None: the shipped social branch, fitted on ETH/UCY, `default_social`).
    robot_law: sfmnn.world.robot.RobotAvoidance, how they avoid a robot in `predict(..., robot=)`
    (None: its defaults, from the literature; docs/predictor.md). site_goals:
    sfmnn.predict.site_goals.SiteGoalConfig, how `predict(..., site=)` makes a site's destinations
    into hypotheses (None: its defaults, chosen on ETH/UCY; docs/site.md).
    """

    def __init__(self, model: Model, *, still_speed: float = 0.2, max_gap: float = 2.0,
                 goal_history: float = 3.2, goal_config=None, tracking_noise: TrackingNoise | None = None,
                 motion_model: Model | None = None, motion_noise: MotionNoise | None = None,
                 social: AnisotropicRepulsion | None = None, robot_law: RobotAvoidance | None = None,
                 site_goals: SiteGoalConfig | None = None):
        if not isinstance(model, Model | ModeModel):
            _fail(f"Predictor needs a sfmnn.learn.model.Model or a sfmnn.learn.modes.ModeModel, got {type(model).__name__}")
        for name, value in (("still_speed", still_speed), ("max_gap", max_gap), ("goal_history", goal_history)):
            if not (isinstance(value, numbers.Real) and math.isfinite(value) and value >= 0):
                _fail(f"{name} must be a finite number >= 0, got {value!r}")
        self.model = model
        self.spec = model.spec
        self.dt = MODE_DT if isinstance(model, ModeModel) else float(model.context.get("dt", 0.1))
        self.still_speed = float(still_speed)
        self.max_gap = float(max_gap)
        self.goal_steps = int(round(goal_history / self.dt)) + 1
        self._params = {k: jnp.asarray(v, jnp.float32) for k, v in model.params.items()}
        self._scale = jnp.float32(1.0 if isinstance(model, ModeModel) else model.accel_scale)
        self._dt = jnp.float32(self.dt)
        self.goal_config = GoalConfig(dt=self.dt) if goal_config is None else goal_config
        if site_goals is not None and not isinstance(site_goals, SiteGoalConfig):
            _fail(f"site_goals must be a sfmnn.predict.site_goals.SiteGoalConfig, got {type(site_goals).__name__}")
        self.site_goals = SiteGoalConfig() if site_goals is None else site_goals
        if tracking_noise is not None and not isinstance(tracking_noise, TrackingNoise):
            _fail(f"tracking_noise must be a sfmnn.predict.state_estimate.TrackingNoise, got {type(tracking_noise).__name__}")
        self.tracking_noise = TrackingNoise() if tracking_noise is None else tracking_noise
        if motion_noise is not None and not isinstance(motion_noise, MotionNoise):
            _fail(f"motion_noise must be a sfmnn.predict.uncertainty.MotionNoise, got {type(motion_noise).__name__}")
        self.motion_noise = MotionNoise() if motion_noise is None else motion_noise
        if social is not None and not isinstance(social, AnisotropicRepulsion):
            _fail(f"social must be a sfmnn.world.social.AnisotropicRepulsion, got {type(social).__name__}")
        self._social = social
        if robot_law is not None and not isinstance(robot_law, RobotAvoidance):
            _fail(f"robot_law must be a sfmnn.world.robot.RobotAvoidance, got {type(robot_law).__name__}")
        self.robot_law = RobotAvoidance() if robot_law is None else robot_law
        if motion_model is not None and not (isinstance(motion_model, Model) and motion_model.spec.kind == "net1"):
            _fail("motion_model must be a net1 sfmnn.learn.model.Model (the prediction when no goal is preferred)")
        if motion_model is not None and float(motion_model.context.get("dt", 0.1)) != self.dt:
            _fail(f"motion_model must work at the model's {self.dt} s step, not {motion_model.context.get('dt')} s")
        self.motion_model = motion_model
        self._motion_predictor: Predictor | None = None
        self._navs: OrderedDict = OrderedDict()
        self._consts: dict = {}

    # -- loading --------------------------------------------------------------------------------

    @classmethod
    def from_file(cls, path: str | PathLike, **options) -> Predictor:
        """A predictor for the model file at path: a network or a mode model (DataFileError if it
        cannot be read)."""
        return cls(load_any(path), **options)

    @classmethod
    def from_pretrained(cls, name: str, **options) -> Predictor:
        """A predictor for a model shipped with sfmnn ("net1", "net2", "modes-3", "modes-20"; see
        `pretrained_names`)."""
        return cls.from_file(pretrained_path(name), **options)

    @property
    def _motion(self) -> Predictor:
        """The Net1 predictor of `motion_model` (the shipped net1 if none was given), built once."""
        if self._motion_predictor is None:
            model = self.motion_model or load_model(pretrained_path("net1"), expect="net1")
            self._motion_predictor = Predictor(model, tracking_noise=self.tracking_noise, motion_noise=self.motion_noise)
        return self._motion_predictor

    @property
    def social(self) -> AnisotropicRepulsion:
        """The law between pedestrians of joint predictions (the shipped one, loaded when first needed,
        unless one was given)."""
        return self._social or default_social()

    @property
    def kind(self) -> str:
        """"net1", "net2" or "modes"."""
        return "modes" if isinstance(self.model, ModeModel) else self.spec.kind

    # -- prediction -----------------------------------------------------------------------------

    def predict(self, positions, *, dt: float | None = None, times=None, walls=None, goals=None,
                horizon: float = 4.8, step: float = 0.1, joint: bool = False, robot=None,
                robot_radius: float = ROBOT_RADIUS, length_unit: str = "m", time_unit: str = "s", site=None) -> Prediction:
        """Predict every pedestrian's positions over the horizon.

        positions: (N, T, 2) m, oldest sample first, NaN for a missing sample.
        dt: s between samples (default: the model's 0.1 s), or times: (T,) or (N, T) s time stamps
        (NaN: missing; any order, duplicates allowed: the one given last counts).
        walls: (W, 2, 2) m wall segments (Net2 only). goals: (K, 2) m candidate goals shared by all,
        or (N, K, 2) per pedestrian (Net2 only; required for Net2).
        horizon, step: s; predictions at t0 + step, .., t0 + H step, H = floor(horizon / step).
        joint: roll everyone out together, each pushed by the others' predicted positions (the
        `social` law; net1 only). robot: (H, 2) m, the robot's planned positions at
        the prediction times (before the first, on the line through its first two; after the last,
        standing there), robot_radius m: every pedestrian's path (every goal's, every mode's) avoids
        it by the same law (`robot_law`).
        site: a sfmnn.Site (its destinations, learned from the tracks seen there) or per-pedestrian
        sfmnn.predict.site.Destinations (points (N, K, 2) m, counts (N, K), 0 = none): every
        destination is a goal hypothesis of the GPB1 filter beside "no known goal" (today's path; net1
        only; sfmnn.predict.site_goals, docs/site.md). goal_paths (N, K + 1, H, 2) are then the K
        destinations' paths, the no-goal one last; goal_probs (N, K + 1); positions their
        probability-weighted blend. A site learned on other coordinates than the positions' is refused.
        length_unit ("m", "cm", "mm"), time_unit ("s", "ms", "us", "ns"): the units of every length
        given (positions, walls, goals, robot, robot_radius) and of dt and times; the Prediction is in
        m and s (t0 in s of the same clock; horizon and step are s). Walkers faster than 10 m/s
        (median) and samples closer than 1 ms or further apart than 10 s (median) are refused:
        sfmnn.predict.units.
        Returns a Prediction; see the module docstring for the rules that answer each pedestrian.
        """
        metres, seconds = length_factor(length_unit), time_factor(time_unit)
        if metres != 1.0:
            positions, walls, goals, robot = (scaled(x, metres, what) for x, what in
                                              ((positions, "positions"), (walls, "walls"), (goals, "goals"), (robot, "robot")))
            robot_radius = robot_radius * metres if isinstance(robot_radius, numbers.Real) else robot_radius
        if seconds != 1.0:
            dt, times = scaled(dt, seconds, "dt"), scaled(times, seconds, "times")
        H, steps, every, times_out = self._times(horizon, step)
        times_out = times_out.copy()  # the Prediction's own
        robot_path = self._check_interaction(joint, robot, robot_radius, H)
        extra = {} if robot_path is None else {"robot": robot_path, "robot_radius": float(robot_radius)}
        walls = _check_walls(walls)
        if self.kind in ("net1", "modes") and walls is not None:
            _fail(f"{self.kind} predicts from motion alone and has no wall input: pass walls=None or use a net2 model")
        if self.kind in ("net1", "modes") and goals is not None:
            _fail(f"{self.kind} predicts from motion alone and takes no goals: use a net2 model for per-goal predictions")
        if self.kind == "net2" and goals is None:
            _fail("a net2 model needs candidate goals (goals=(K, 2) points in m); for motion alone use net1")
        if site is not None:
            if self.kind != "net1" or goals is not None or joint:
                _fail("site destinations are goal hypotheses beside a net1 model's path: use a net1 model, without goals or joint")
            if not isinstance(site, Site | Destinations):
                _fail(f"site must be a sfmnn.Site or sfmnn.predict.site.Destinations, got {type(site).__name__}")
            if metres != 1.0 and isinstance(site, Destinations):
                site = site._replace(points=scaled(site.points, metres, "site destinations"))
            if isinstance(site, Site):
                site.check_area(positions)
        # the goal filter's grid at the model's step covers at least its warm-up window; a mode model's
        # filter reads its MODE_OBS samples at MODE_OBS_DT, the site goals' filter its obs_samples at obs_dt
        grid_len, grid_dt = ((max(self.goal_steps, WINDOW), self.dt) if goals is not None
                             else (MODE_OBS, MODE_OBS_DT) if self.kind == "modes"
                             else (self.site_goals.obs_samples, self.site_goals.obs_dt) if site is not None else (0, None))
        hist = self.histories(positions, dt=dt, times=times, grid_len=grid_len, grid_dt=grid_dt)
        n = hist.origin.shape[0]
        g = _check_goals(goals, n)
        dest = None if site is None else site_destinations(site, hist)
        if n == 0:
            k = 0 if g is None else g.shape[1]
            empty = np.zeros((0, H, 2))
            return Prediction(empty, times_out, hist.t0, np.zeros(0, "<U6"),
                              None if g is None else np.zeros((0, k, H, 2)), None if g is None else np.zeros((0, k)),
                              self.motion_noise, lambda: (np.zeros((0, H, 2, 2)), None if g is None else np.zeros((0, k, H, 2, 2)), None),
                              None if self.kind != "modes" else np.zeros((0, self.spec.modes, H, 2)),
                              None if self.kind != "modes" else np.zeros((0, self.spec.modes)), **extra)
        if joint and n > MAX_JOINT:
            _fail(f"joint prediction takes at most {MAX_JOINT} pedestrians, got {n}")
        b = padded_size(n)
        lag_steps = _lag_bucket(hist.lag, hist.status, self.dt, self.max_gap)
        inter = None
        if joint or robot_path is not None:
            inter = self._interaction(hist, b, joint, robot_path, float(robot_radius), times_out, steps + lag_steps)
        if self.kind == "modes":
            return predict_modes(self, hist, b, steps + lag_steps, H, step, every, times_out, inter, extra)
        if g is None and dest is None:  # the one guess: rollout, read-out and covariance in one compiled call
            return predict_path(self, hist, b, steps + lag_steps, H, step, every, times_out, inter, extra, _in_halves)
        scene, goal = (None, None) if g is None else self._frame(hist, g, walls, b)
        launched = self._launch(hist, goal, scene, b, steps + lag_steps, inter)
        mu = None if g is None else self._goal_probabilities(hist, goal, b, scene)
        m = 1 if g is None else g.shape[1]
        flat = positions_at(_result(launched), hist, m, H, step, every, self.dt)  # (H, 2, N * M)
        status = STATUS_NAMES[hist.status]
        noise = self.motion_noise  # as it is now: the covariances are computed when first read
        if dest is not None:
            return predict_site(self, hist, dest, flat, b, steps + lag_steps, H, step, every, times_out, inter, extra)
        probs = np.array(_result(mu), dtype=np.float64).T[:n]
        uniform = (hist.status >= STILL_) | ~np.isfinite(probs).all(axis=1)
        probs[uniform] = 1.0 / m
        probs /= probs.sum(axis=1, keepdims=True)
        best = np.take(flat, np.arange(n) * m + np.argmax(probs, axis=1), axis=2)  # (H, 2, N)
        paths = flat.reshape(H, 2, n, m).transpose(2, 3, 0, 1)  # (N, M, H, 2), a view
        unknown = (hist.status < STILL_) & (np.ptp(probs, axis=1) < UNINFORMATIVE)
        if unknown.any():  # no goal preferred: the motion model's path, not the path of whichever goal came first
            alone = self._motion._launch(hist, None, None, b, steps + lag_steps, inter)
            best[:, :, unknown] = positions_at(_result(alone), hist, 1, H, step, every, self.dt)[:, :, unknown]
            status = status.astype(f"<U{len(GOAL_UNKNOWN)}")
            status[unknown] = GOAL_UNKNOWN
        return Prediction(best.transpose(2, 0, 1), times_out, hist.t0, status, paths, probs, noise,
                          lambda: (path_covariance(best, hist, times_out, noise), path_covariance(flat, hist, times_out, noise, m).reshape(n, m, H, 2, 2),
                                   None), **extra)

    def histories(self, positions, *, dt: float | None = None, times=None, grid_len: int = 0,
                  grid_dt: float | None = None) -> PreparedHistories:
        """The histories as `predict` prepares them (sfmnn.predict.histories.prepare with this
        predictor's rules and tracking noise): the state estimate, window and status of each; grid_len:
        points of the filter's resampled grid (0: none), grid_dt s apart (default: the model's step)."""
        return prepare(positions, dt, times, self.dt, grid_len, self.max_gap, self.still_speed, self.tracking_noise, grid_dt)

    def stream(self, history: float = 3.2, *, max_gap: float | None = None, time_unit: str = "s",
               length_unit: str = "m", site: Site | None = None) -> PredictionStream:
        """A `PredictionStream` for a tracker's frames (`update(stamp, ids, positions)` once per frame,
        then `predict()`): the way to run a robot's loop (sfmnn.predict.stream). history: s of frames
        kept; max_gap: s a track may go unseen before it is forgotten (None: this Predictor's); site: a
        sfmnn.Site fed every track that ends and used by `predict` (its destinations as goal hypotheses)."""
        return PredictionStream(self, history=history, max_gap=max_gap, time_unit=time_unit, length_unit=length_unit, site=site)

    def warmup(self, n: int, *, goals: int = 0, walls=None, horizon: float = 4.8, step: float = 0.1,
               history: int = 10, dt: float | None = None, joint: bool = False, robot: bool = False, site: int = 0) -> None:
        """Compile every shape a loop of n pedestrians meets (with `goals` candidate goals, the given
        walls, the horizon and step, jointly, with a robot), so that no later call compiles: the bucket
        of n with everyone seen at t0 and with someone's last detections dropped (a lag), and with
        goals also with someone seen for less than the goal filter's 1 s warm-up. One pedestrian
        has a bucket of its own (1; 2 to 8 share 8, 9 to 16 ...): a loop whose crowd changes size
        warms up each bucket it can meet (`PredictionStream.warmup` does). history: samples at dt.
        site: with a site of up to this many destinations, every count of them it can give (padded to
        4, 8, 12, ...)."""
        dt = self.dt if dt is None else dt
        n, history = max(int(n), 1), max(int(history), 4)
        if site:  # long enough for the site goals' filter to read its samples
            history = max(history, math.ceil((self.site_goals.obs_samples - 1) * self.site_goals.obs_dt / dt - 1e-6) + 1)
        k = np.arange(history)[None, :, None] * dt
        pos = np.concatenate([k * 1.0, k * 0.5], axis=-1) + np.stack([np.zeros(n), 2.0 * np.arange(n)], -1)[:, None]  # 2 m apart
        variants = [pos]
        if n > 1:  # someone's last two detections missing: the rollout covers its lag
            lagged = pos.copy()
            lagged[0, -2:] = np.nan
            variants.append(lagged)
        if goals:  # someone just appeared: its probabilities are uniform, the motion model answers
            for v in list(variants):
                late = v.copy()
                late[-1, :-2] = np.nan
                variants.append(late)
        gs = None if goals == 0 else np.stack([np.linspace(5, 6, goals), np.full(goals, 5.0)], -1)
        plan = None if not robot else np.zeros((len(self.prediction_times(horizon, step)), 2)) + 100.0
        for v in variants:
            self.predict(v, dt=dt, walls=walls, goals=gs, horizon=horizon, step=step, joint=joint, robot=plan)
        for k in range(4, -(-int(site) // 4) * 4 + 1, 4):  # destinations ahead of everyone, so the filter runs
            ahead = pos[:, -1:] + np.stack([np.full(k, 20.0), np.linspace(-5.0, 5.0, k)], -1)[None]
            dest = Destinations(ahead, np.ones((n, k)), np.ones((n, k)), np.ones((n, k)))
            for v in variants:
                self.predict(v, dt=dt, horizon=horizon, step=step, site=dest)

    def prediction_times(self, horizon: float = 4.8, step: float = 0.1) -> np.ndarray:
        """The times (H,) s after t0 that `predict` answers for horizon and step (a robot's plan is
        given at these; InputError for a horizon or step it would refuse)."""
        return self._times(horizon, step)[3].copy()

    # -- internals ------------------------------------------------------------------------------

    def _times(self, horizon, step) -> tuple[int, int, int, np.ndarray]:
        """(H predicted times, rollout steps, rollout steps per predicted step (0: interpolate),
        the times (H,) s after t0, read-only) for horizon and step in s."""
        for name, value in (("horizon", horizon), ("step", step)):
            if not (isinstance(value, numbers.Real) and math.isfinite(value) and value > 0):
                _fail(f"{name} must be a finite number > 0 s, got {value!r}")
        if horizon > MAX_HORIZON:
            _fail(f"horizon must be at most {MAX_HORIZON} s, got {horizon}")
        if math.floor(horizon / step + 1e-6) < 1:
            _fail(f"step {step} s is longer than the horizon {horizon} s")
        return _time_grid(float(horizon), float(step), self.dt)

    def _scene(self, walls: np.ndarray | None):
        """(origin o of the navigator's frame (2,) float64, Navigator) for walls, cached."""
        if walls is None:
            key = b""
        else:
            key = walls.tobytes() + str(walls.shape).encode()
        if key in self._navs:
            self._navs.move_to_end(key)
            return self._navs[key]
        if walls is None:
            entry = (np.zeros(2), build_navigator(np.zeros((0, 2, 2))))
        else:
            o = (walls.reshape(-1, 2).min(0) + walls.reshape(-1, 2).max(0)) / 2
            entry = (o, build_navigator(walls - o))
        self._navs[key] = entry
        if len(self._navs) > NAV_CACHE:
            self._navs.popitem(last=False)
        return entry

    def _frame(self, hist: PreparedHistories, g: np.ndarray, walls: np.ndarray | None, b: int):
        """(scene, goals (B, K, 2) float32 m) for goals g (N, K, 2) m in the input's frame: in open
        space scene is None and the goals are in each pedestrian's own frame; with walls scene is
        `_plan`'s answer and the goals are in the navigator's frame."""
        if walls is not None:
            scene = self._plan(walls, g, b)
            return scene, scene[2].goal
        goal = np.zeros((b, g.shape[1], 2), np.float32)
        goal[: g.shape[0]] = g - hist.origin[:, None]
        return None, goal

    @staticmethod
    def _padded_window(hist: PreparedHistories, b: int) -> np.ndarray:
        window = np.zeros((b, WINDOW, 2), np.float32)
        window[: hist.origin.shape[0]] = hist.window
        return window

    def _launch(self, hist: PreparedHistories, goal, scene, b: int, steps: int, inter: Interaction | None = None):
        """Dispatch the rollout of the padded batch; returns the (not yet finished) answer (`_result`
        gives it: (steps, 2, B * M) m relative to each pedestrian's last position). goal, scene:
        `_frame`'s answer (None, None: Net1); inter: `_interaction`'s (None: independent)."""
        n = hist.origin.shape[0]
        window = self._padded_window(hist, b)
        if scene is None and inter is not None:
            k = 1 if goal is None else goal.shape[1]
            return compiled_rollout_paths(self.spec, self._params, window, goal, None, None, None, self._scale, self._dt, steps, k, inter)
        if scene is None:  # open space: every pedestrian's columns are independent, halves may run side by side
            k = 1 if goal is None else goal.shape[1]
            return _halves(lambda sl: compiled_rollout_paths(self.spec, self._params, window[sl], None if goal is None else goal[sl],
                                                    None, None, None, self._scale, self._dt, steps, k), b)
        k = goal.shape[1]
        o, nav, plan = scene
        off = np.zeros((b, 2), np.float32)
        off[:n] = hist.origin - o
        return compiled_rollout_paths(self.spec, self._params, window, goal, off, nav, plan, self._scale, self._dt, steps, k, inter)

    def _check_interaction(self, joint, robot, robot_radius, H: int) -> np.ndarray | None:
        """The robot's path (H, 2) float64 m (None: no robot), after checking joint, robot and
        robot_radius (InputError naming what is wrong)."""
        if not isinstance(joint, bool | np.bool_):
            _fail(f"joint must be True or False, got {joint!r}")
        if joint and self.kind == "modes":
            _fail("mode models predict each pedestrian alone: joint prediction takes a net1 model (modes react to a robot only)")
        if joint and self.kind != "net1":
            _fail(f"joint prediction takes a net1 model (one path per pedestrian); {self.kind} reacts to a robot only")
        if not (isinstance(robot_radius, numbers.Real) and math.isfinite(robot_radius) and 0 <= robot_radius <= MAX_ROBOT_RADIUS):
            _fail(f"robot_radius must be a number from 0 to {MAX_ROBOT_RADIUS:g} m, got {robot_radius!r}")
        if robot is None:
            return None
        try:
            path = np.asarray(robot, dtype=np.float64)
        except (TypeError, ValueError):
            _fail("robot must be numbers: the robot's planned positions (H, 2) in m")
        if path.shape != (H, 2):
            _fail(f"robot must be the robot's planned positions at the {H} prediction times, shape ({H}, 2) in m; got {path.shape}")
        if not np.isfinite(path).all():
            _fail("robot positions must be finite")
        return path

    def _interaction(self, hist: PreparedHistories, b: int, joint: bool, robot: np.ndarray | None, robot_radius: float,
                     times: np.ndarray, steps: int) -> Interaction:
        """The rollout's dynamics.Interaction for the padded batch of b: the common frame centred on
        the pedestrians seen (float32 offsets stay precise for coordinates of any size), the standing
        ones fixed, everyone else seen within MAX_JOINT_LAG of t0 a neighbour when joint (pairs meet at
        equal rollout steps), the robot's path read at each pedestrian's steps (its last sample + k dt,
        k = 0 .. steps - 1)."""
        n = hist.origin.shape[0]
        seen = hist.status != STATUS.index("empty")
        centre = hist.origin[seen].mean(axis=0) if seen.any() else np.zeros(2)
        offset = np.zeros((b, 2), np.float32)
        offset[:n] = hist.origin - centre
        moves = np.zeros(b, bool)
        moves[:n] = hist.status < STILL_
        neighbours = None
        if joint:  # every pair: the (B, B) matrix of who pushes whom
            present = np.zeros(b, bool)
            present[:n] = seen & (hist.lag <= MAX_JOINT_LAG)  # the others' rollouts keep another clock
            neighbours = present[None, :] & ~np.eye(b, dtype=bool)
        track = None
        if robot is not None:
            lag = np.zeros(b)
            lag[:n] = hist.lag
            track = _robot_track(robot - centre, times, np.arange(steps)[:, None] * self.dt - lag[None])
        social = self.social.terms() if joint else None
        law = None if robot is None else self.robot_law.terms(np.float32(robot_radius))
        return Interaction(social, offset, moves, neighbours, track, law)

    def _filter_observations(self, hist: PreparedHistories, b: int, scene):
        """What the GPB1 filter runs over: each pedestrian's resampled history (the grid, NaN = not
        observed) as observations (G, 2, B) m in the goals' frame (padding rows: standing at 0), all
        G steps of the goal history (one shape whatever was observed); with the navigator and plan (plan None: open space) and
        which samples are missing (G, N). scene: `_frame`'s answer."""
        n = hist.origin.shape[0]
        grid = hist.grid  # (G, N, 2) relative to origin; G = the goal history's steps, whatever was observed
        missing = np.isnan(grid[..., 0])  # (G, N): steps where nobody is observed change no state
        obs = np.zeros((grid.shape[0], 2, b), np.float32)
        if scene is None:  # each pedestrian's own frame, straight at the goals
            (_, nav), plan = self._scene(None), None
            obs[:, :, :n] = grid.transpose(0, 2, 1)
        else:  # the navigator's frame
            o, nav, plan = scene
            obs[:, :, :n] = (grid + (hist.origin - o)[None]).transpose(0, 2, 1)
        return obs, nav, plan, missing

    def _goal_probabilities(self, hist: PreparedHistories, goal, b: int, scene):
        """Goal probabilities (K, B) (maybe still computing: `_result` gives them) after the GPB1 filter of
        sfmnn.predict.goals, compiled as `gpb1`, has run over `_filter_observations` with Net2 as the
        mode model. goal, scene: `_frame`'s answer (scene None: open space)."""
        k = goal.shape[1]
        cfg = self.goal_config
        if cfg.stop_mode:
            _fail("Predictor does not use the goal filter's stop mode: pass a GoalConfig with stop_mode=False")
        obs, nav, plan, missing = self._filter_observations(hist, b, scene)
        G = obs.shape[0]
        consts = self._consts.get((cfg, k)) or self._consts.setdefault((cfg, k), filter_consts(cfg, k))
        warm_linear = G > WINDOW and not missing[:WINDOW].any()
        if G == WINDOW + 1:  # one step after the warm-up: XLA runs a one-step scan much slower than two
            obs = np.concatenate([obs, np.full((1, 2, b), np.nan, np.float32)])  # NaN: not observed
        filtered = cfg.window == "filtered"
        if scene is None:
            return _halves(lambda sl: gpb1(self.spec, filtered, warm_linear, self._params, self._scale, obs[:, :, sl], goal[sl],
                                           None, None, consts), b)
        return gpb1(self.spec, filtered, warm_linear, self._params, self._scale, obs, None, nav, plan, consts)

    def _plan(self, walls: np.ndarray, g: np.ndarray, b: int):
        """(origin o (2,) float64, Navigator, GoalPlan (B, K)) for walls and goals g (N, K, 2) m in the
        input's frame. The navigator keeps only the nodes from which some goal can be reached: the
        others have no finite path cost to any of them, so dropping them changes no direction, and
        queries over walls are as cheap as the scene's reachable part (cached per set of nodes)."""
        o, nav = self._scene(walls)
        n, k = g.shape[:2]
        goal = np.zeros((b, k, 2), np.float32)
        goal[:n] = g - o
        plan = plan_goal(nav, jnp.asarray(goal))
        if nav.nodes.shape[0] == 0:
            return o, nav, plan
        keep = np.isfinite(np.asarray(plan.via)[:n]).any(axis=(0, 1))
        if keep.all():
            return o, nav, plan
        key = (walls.tobytes() + str(walls.shape).encode(), keep.tobytes())
        if key not in self._navs:
            i = np.flatnonzero(keep)
            self._navs[key] = (o, Navigator(nav.walls, nav.nodes[i], nav.node_dist[i][:, i], nav.node_wall[i], nav.clearance))
            if len(self._navs) > NAV_CACHE:
                self._navs.popitem(last=False)
        self._navs.move_to_end(key)
        return *self._navs[key], plan._replace(via=plan.via[..., keep])


def _robot_track(path: np.ndarray, times: np.ndarray, at: np.ndarray) -> np.ndarray:
    """The robot's x, y (m) and velocity (m/s), (S, 4, B) float32, at times at (S, B) s after t0, from
    its positions path (H, 2) m at times (H,) s: piecewise linear, extended back to (and before) t0
    along its first segment (standing if H = 1), standing at its last position after the last time."""
    first = (path[1] - path[0]) / (times[1] - times[0]) if len(path) > 1 else np.zeros(2)
    knots_t = np.concatenate([[0.0], times])
    knots_p = np.concatenate([path[:1] - first * times[0], path])  # (H + 1, 2): where it is at t0
    slope = np.concatenate([np.diff(knots_p, axis=0) / np.diff(knots_t)[:, None], np.zeros((1, 2))])  # (H + 1, 2)
    seg = np.clip(np.searchsorted(knots_t, at, side="right") - 1, 0, len(times))  # (S, B); the last: after the end
    pos = knots_p[seg] + slope[seg] * (at - knots_t[seg])[..., None]  # (S, B, 2)
    return np.concatenate([pos, slope[seg]], axis=-1).transpose(0, 2, 1).astype(np.float32)


def _halves(compute, b: int):
    """compute(slice) for the whole padded batch of b pedestrians, or, for b >= SPLIT on a machine with
    two cores or more, for its two halves at once on the worker threads (XLA runs each call on one
    core; columns are per pedestrian, the last axis of every answer, so the halves' answers, joined
    along it, are the whole's). compute gives an array or a tuple of arrays. Returns it (maybe still
    computing) or a `_Joined`; `_result` gives the numpy answer."""
    if b < SPLIT or (os.cpu_count() or 1) < 2:
        return compute(slice(None))
    pool = _pool()  # halves, not smaller pieces: quarters of 1024 were slower on 2 cores (docs/benchmarks.md)
    h = b // 2
    return _Joined([pool.submit(lambda sl: _numpy(compute(sl)), sl) for sl in (slice(0, h), slice(h, b))])


@dataclass(frozen=True)
class _Joined:
    """The halves of `_halves`, still computing on the worker threads."""

    parts: list


def _numpy(x):
    """A compiled call's answer (an array or a tuple of arrays) as numpy (waits for it)."""
    return tuple(np.asarray(a) for a in x) if isinstance(x, tuple) else np.asarray(x)


def _result(x):
    """The numpy value of a compiled call's answer (waits for it): an array, a tuple of arrays or a
    `_Joined` of either (its halves joined along the last axis)."""
    if not isinstance(x, _Joined):
        return _numpy(x)
    parts = [f.result() for f in x.parts]
    if isinstance(parts[0], tuple):
        return tuple(np.concatenate(p, axis=-1) for p in zip(*parts))
    return np.concatenate(parts, axis=-1)


def _in_halves(compute, b: int):
    """`_halves`' numpy answer (waits for it)."""
    return _result(_halves(compute, b))


@functools.cache
def _pool() -> ThreadPoolExecutor:
    """The two worker threads of `_halves`, started when first needed (shared by every Predictor)."""
    return ThreadPoolExecutor(max_workers=2, thread_name_prefix="sfmnn-predict")


def load_any(path) -> Model | ModeModel:
    """The model file at path, a network (kind "model") or a mode model (kind "modes")."""
    return load_modes(path) if file_kind(path) == MODES_KIND else load_model(path)


def _lag_bucket(lag: np.ndarray, status: np.ndarray, dt: float, max_gap: float) -> int:
    """Extra rollout steps that cover the largest lag of a predicted pedestrian: 0 when everyone
    predicted was seen at t0, else enough for any lag up to max_gap (longer ones stand: "stale").
    Two shapes, not one per lag: a dropout in a loop meets no new compilation."""
    if not lag.any():  # the common case: everyone seen at t0
        return 0
    live = status < STILL_
    if not live.any() or float(lag[live].max()) <= 1e-9:
        return 0
    return max(1, int(math.ceil(max_gap / dt - 1e-6)))


@functools.lru_cache(maxsize=64)
def _time_grid(horizon: float, step: float, model_dt: float) -> tuple[int, int, int, np.ndarray]:
    """Predictor._times' answer for checked horizon and step (s), at the model's step model_dt."""
    H = int(math.floor(horizon / step + 1e-6))
    steps = int(math.ceil(H * step / model_dt - 1e-6))
    ratio = step / model_dt
    every = int(round(ratio)) if abs(ratio - round(ratio)) < 1e-6 else 0  # 0: interpolate
    times = np.round(step * np.arange(1, H + 1), 9)
    times.flags.writeable = False  # shared by every Prediction of this grid
    return H, steps, every, times


def social_path() -> Path:
    """Where the shipped social branch's file is (it may be absent from an installation)."""
    return Path(str(resources.files("sfmnn") / PRETRAINED / SOCIAL))


@functools.cache
def default_social() -> AnisotropicRepulsion:
    """The shipped social branch's law (sfmnn/pretrained/social/eth-ucy.safetensors: fitted on all five
    ETH/UCY scenes, docs/predictor.md)."""
    path = social_path()
    if not path.is_file():
        _fail(f"this installation ships no social branch ({SOCIAL} in sfmnn's {PRETRAINED} folder): give one "
              "(Predictor(..., social=law), sfmnn predict --social FILE)")
    return load_social(path).law


def pretrained_names() -> list[str]:
    """Names of the models shipped in sfmnn/pretrained (each <name>.safetensors)."""
    try:
        folder = resources.files("sfmnn") / PRETRAINED
        return sorted(p.name[: -len(".safetensors")] for p in folder.iterdir() if p.name.endswith(".safetensors"))
    except (FileNotFoundError, NotADirectoryError, OSError):
        return []


def pretrained_path(name: str) -> Path:
    """The file of the shipped model `name` (InputError naming the shipped ones if there is none)."""
    names = pretrained_names()
    if name not in names:
        shipped = ", ".join(names) if names else "none (this installation ships no models)"
        _fail(f"unknown pretrained model {name!r}; available: {shipped}")
    return Path(str(resources.files("sfmnn") / PRETRAINED / f"{name}.safetensors"))


STATUSES = STATUS + (GOAL_UNKNOWN,)  # every status a Prediction can carry

__all__ = ["GOAL_UNKNOWN", "Prediction", "Predictor", "STATUS", "STATUSES", "default_social", "load_any", "padded_size", "pretrained_names",
           "pretrained_path", "social_path"]
