"""Replayed real recordings as the humans of an episode (issue 28, as SocNavBench does): the recorded
people walk as they did and never react to the robot; a collision with one counts.

A recording (an ETH/UCY test file, or any file `sfmnn predict` reads: ETH text, an `id,t,x,y` CSV,
or a TrajNet++ .ndjson) is resampled to 10 Hz, linearly between each track's samples
(`sfmnn.data.tracker_log.recording_log`). ETH/UCY frame numbers count 0.04 s (the benchmark's
convention: 10 frame ids = 0.4 s).

**Episodes** (`choose_episodes`, a deterministic rule): candidate start times every CANDIDATE_EVERY_S
s from the recording's start; for each, the people's velocities over the next WINDOW_S s give the
main flow's axis (the principal axis of sum v v^T), and the robot crosses it: start and goal
CROSS_M apart on the line through the median position of those people, perpendicular to the flow,
shortened in steps of 1 m (to MIN_CROSS_M) until both lie inside the area people walk in (the
recording's bounding box less 0.5 m). A candidate is kept when nobody is within CLEAR_M of the start
or the goal at t0, at least MIN_CROSSERS people cross the robot's straight line during the first
CROSS_M / 1 m/s + 2 s, and the recording lasts the time limit (TIME_LIMIT_FACTOR x the straight
line at 1 m/s). Every other kept episode runs the other way. The ETH/UCY test recordings' episodes
are fixed in `replay_episodes.json` (package data, written by `write_episodes`), so that every
predictor meets the same ones; a user's own file (`replay --data FILE`) gets them by the same rule.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sfmnn.errors import DataFileError, InputError
from sfmnn.navigate.humans import Crowd, Episode

RATE_HZ = 10.0
EPISODES_FILE = Path(__file__).with_name("replay_episodes.json")
SCENES = ("eth", "hotel", "univ", "zara1", "zara2")
CANDIDATE_EVERY_S = 4.0
WINDOW_S = 10.0
CROSS_M = 8.0
MIN_CROSS_M = 4.0
CLEAR_M = 1.0
MIN_CROSSERS = 2
TIME_LIMIT_FACTOR = 3.0  # x the straight line's time at 1 m/s (CrowdNav: 25 s for 8 m)
INSET_M = 0.5
PERSON_RADIUS_M = 0.3


@dataclass(frozen=True)
class Recording:
    """A recording at 10 Hz: name, stamps (F,) s, positions (F, P, 2) m (NaN: absent), ids (P,)."""

    name: str
    stamps: np.ndarray
    positions: np.ndarray
    ids: tuple


def read_recording(path, frame_seconds: float = 0.04) -> Recording:
    """Any file sfmnn reads (module docstring) resampled to 10 Hz. DataFileError if it cannot be read."""
    from sfmnn.data.tracker_log import recording_log

    path = Path(path)
    if not path.is_file():
        raise DataFileError(path, "file not found")
    if path.suffix.lower() == ".ndjson":
        ids, times, xy = _ndjson_rows(path)
    else:
        from sfmnn.predict.predictions_io import read_histories

        h = read_histories(path, history=None, frame_seconds=frame_seconds)
        ok = np.isfinite(h.times) & np.isfinite(h.positions).all(-1)
        rows = np.nonzero(ok)
        ids, times, xy = rows[0], h.times[ok], h.positions[ok]
    if len(times) == 0:
        raise DataFileError(path, "no samples to replay")
    frames = recording_log(ids, times, xy, rate_hz=RATE_HZ, start=float(np.min(times)))
    people = sorted({int(i) for f in frames for i in f.ids})
    col = {p: j for j, p in enumerate(people)}
    positions = np.full((len(frames), len(people), 2), np.nan)
    for k, f in enumerate(frames):
        positions[k, [col[int(i)] for i in f.ids]] = f.positions
    return Recording(path.name, np.array([f.stamp for f in frames]), positions, tuple(people))


def _ndjson_rows(path: Path):
    from sfmnn.data.trajnet import read_ndjson

    rows = {}
    for scene in read_ndjson(path):
        step = np.median(np.diff(scene.frames)) if len(scene.frames) > 1 else 1.0
        seconds = 1.0 / ((scene.fps or 2.5) * step)  # s per frame id: consecutive frames are 1/fps apart
        for j, ped in enumerate(scene.pedestrians):
            for f, p in zip(scene.frames, scene.positions[:, j]):
                if np.isfinite(p).all():
                    rows[(int(ped), int(f))] = (f * seconds, p)
    if not rows:
        raise DataFileError(path, "no tracks to replay")
    keys = sorted(rows)
    return (np.array([k[0] for k in keys]), np.array([rows[k][0] for k in keys]), np.array([rows[k][1] for k in keys]))


def _crossers(rec: Recording, k0: int, k1: int, a: np.ndarray, b: np.ndarray) -> int:
    """How many people cross the segment a-b between frames k0 and k1."""
    p = rec.positions[k0:k1]
    d = b - a
    side = np.sign(d[0] * (p[..., 1] - a[1]) - d[1] * (p[..., 0] - a[0]))  # (F, P)
    along = ((p - a) @ d) / (d @ d)
    ok = np.isfinite(side[1:]) & np.isfinite(side[:-1]) & (side[1:] * side[:-1] < 0) & (along[1:] > 0) & (along[1:] < 1)
    return int(ok.any(0).sum())


def choose_episodes(rec: Recording) -> list[dict]:
    """The episodes of a recording by the rule of the module docstring: [{"file", "t0", "start",
    "goal", "time_limit"}] (s from the recording's first stamp, m)."""
    finite = rec.positions[np.isfinite(rec.positions).all(-1)]
    if not len(finite):
        return []
    lo, hi = finite.min(0) + INSET_M, finite.max(0) - INSET_M
    dt = 1.0 / RATE_HZ
    window = int(round(WINDOW_S / dt))
    out = []
    for k0 in range(0, len(rec.stamps), int(round(CANDIDATE_EVERY_S / dt))):
        p = rec.positions[k0:k0 + window]
        v = np.diff(p, axis=0) / dt
        v = v[np.isfinite(v).all(-1)]
        here = p[np.isfinite(p).all(-1)]
        if len(v) < 10 or not len(here):
            continue
        _, vecs = np.linalg.eigh(v.T @ v)
        across = np.array([-vecs[1, 1], vecs[0, 1]])  # perpendicular to the flow's axis (the top eigenvector)
        centre = np.median(here, axis=0)
        length = CROSS_M
        while length >= MIN_CROSS_M:
            a, b = centre - across * length / 2, centre + across * length / 2
            if ((a >= lo) & (a <= hi) & (b >= lo) & (b <= hi)).all():
                break
            length -= 1.0
        if length < MIN_CROSS_M:
            continue
        limit = TIME_LIMIT_FACTOR * length
        k_end = k0 + int(round(limit / dt))
        if k_end >= len(rec.stamps):
            break
        now = rec.positions[k0][np.isfinite(rec.positions[k0]).all(-1)]
        if len(now) and min(np.hypot(*(now - a).T).min(), np.hypot(*(now - b).T).min()) < CLEAR_M:
            continue
        if _crossers(rec, k0, k0 + int(round((length + 2.0) / dt)), a, b) < MIN_CROSSERS:
            continue
        if len(out) % 2:
            a, b = b, a
        out.append({"file": rec.name, "t0": round(float(rec.stamps[k0] - rec.stamps[0]), 3),
                    "start": [round(float(x), 3) for x in a], "goal": [round(float(x), 3) for x in b],
                    "time_limit": round(limit, 3)})
    return out


def write_episodes(data_dir, path=EPISODES_FILE) -> dict:
    """Choose the episodes of every ETH/UCY test recording and write them (JSON) to path."""
    from sfmnn.data.eth_ucy import scene_files
    from sfmnn.files import atomic_write

    table = {"rule": "sfmnn.navigate.replay.choose_episodes", "rate_hz": RATE_HZ, "frame_seconds": 0.04, "scenes": {}}
    for scene in SCENES:
        table["scenes"][scene] = [e for f in scene_files(data_dir, scene, "test") for e in choose_episodes(read_recording(f))]
    text = json.dumps(table, indent=1) + "\n"
    atomic_write(path, text.encode())
    return table


def fixed_episodes(scene: str) -> list[dict]:
    """The committed episodes of an ETH/UCY scene (replay_episodes.json)."""
    table = json.loads(EPISODES_FILE.read_text())
    if scene not in table["scenes"]:
        raise InputError(f"no replay episodes for scene {scene!r}; expected one of {', '.join(table['scenes'])}")
    return table["scenes"][scene]


class ReplayHumans:
    """Humans replayed from recordings (module docstring). episodes: dicts as `choose_episodes` gives;
    recordings: {file name: Recording}; robot_speed m/s (a slower robot gets proportionally more time).
    reset(seed) plays episode seed mod len(episodes)."""

    robot_visible = False

    def __init__(self, episodes: list[dict], recordings: dict, robot_speed: float = 1.0, name: str = "replay"):
        if not episodes:
            raise InputError(f"{name}: no episode found in the recording (people crossing a line the robot can walk)")
        self.episodes, self.recordings = episodes, recordings
        self.dt = 1.0 / RATE_HZ
        self.robot_speed = robot_speed
        self.name = name
        self._rec: Recording | None = None
        self._k = 0

    @classmethod
    def eth_ucy(cls, data_dir, scene: str, robot_speed: float = 1.0) -> ReplayHumans:
        """The fixed episodes of an ETH/UCY scene's test recordings under data_dir."""
        from sfmnn.data.eth_ucy import scene_files

        episodes = fixed_episodes(scene)
        files = {f.name: f for f in scene_files(data_dir, scene, "test")}
        missing = sorted({e["file"] for e in episodes} - set(files))
        if missing:
            raise DataFileError(Path(data_dir) / scene / "test", f"missing {', '.join(missing)} (sfmnn data download eth-ucy DIR)")
        recordings = {name: read_recording(files[name]) for name in sorted({e["file"] for e in episodes})}
        return cls(episodes, recordings, robot_speed, f"replay-{scene}")

    @classmethod
    def from_file(cls, path, robot_speed: float = 1.0) -> ReplayHumans:
        rec = read_recording(path)
        return cls(choose_episodes(rec), {rec.name: rec}, robot_speed, f"replay {rec.name}")

    def reset(self, seed: int) -> tuple[Episode, Crowd]:
        e = self.episodes[int(seed) % len(self.episodes)]
        self._rec = self.recordings[e["file"]]
        self._k = int(round(e["t0"] * RATE_HZ))
        limit = e["time_limit"] / min(1.0, self.robot_speed)
        last = (len(self._rec.stamps) - 1 - self._k) * self.dt
        episode = Episode(f"{self.name}:{e['file']}@{e['t0']:g}s", np.array(e["start"], float), np.array(e["goal"], float),
                          np.zeros((0, 4)), min(limit, last), person_radius=PERSON_RADIUS_M,
                          t0=float(self._rec.stamps[self._k]))
        return episode, self._frame()

    def _frame(self) -> Crowd:
        rec, k = self._rec, min(self._k, len(self._rec.stamps) - 1)
        p = rec.positions[k]
        here = np.flatnonzero(np.isfinite(p).all(-1))
        prev = rec.positions[k - 1, here] if k > 0 else p[here]
        v = np.where(np.isfinite(prev), (p[here] - prev) / self.dt, 0.0)
        return Crowd(float(rec.stamps[k]), tuple(rec.ids[j] for j in here), p[here].copy(), v,
                     np.full(len(here), PERSON_RADIUS_M))

    def step(self, robot_position, robot_velocity) -> Crowd:
        self._k += 1
        return self._frame()

    def future(self, horizon: float, step: float) -> np.ndarray:
        rec, k = self._rec, min(self._k, len(self._rec.stamps) - 1)
        here = np.flatnonzero(np.isfinite(rec.positions[k]).all(-1))
        stride = int(round(step * RATE_HZ))
        at = k + stride * np.arange(1, int(round(horizon / step)) + 1)
        out = np.full((len(here), len(at), 2), np.nan)
        inside = at < len(rec.stamps)
        out[:, inside] = np.swapaxes(rec.positions[at[inside]][:, here], 0, 1)
        return out


__all__ = ["EPISODES_FILE", "Recording", "ReplayHumans", "choose_episodes", "fixed_episodes", "read_recording", "write_episodes"]
