"""Predictor.stream: a tracker's frames replayed the way a robot's loop feeds them (absolute stamps,
integer ids, noise, people appearing, leaving and dropping out), compilations counted, the buffers
checked against Predictor.predict on the same samples, and bad frames refused without harm."""

import jax.monitoring
import numpy as np
import pytest

import sfmnn
from sfmnn.data.tracker_log import ROS_EPOCH, Frame, synthetic_log
from sfmnn.errors import InputError
from sfmnn.predict import histories
from sfmnn.predict.histories import resample_frames, resample_grid
from sfmnn.predict.predictions_io import robot_at
from sfmnn.predict.stream import people_buckets

COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"  # jax's event for every XLA compilation


class Compilations:
    """Counts XLA compilations while registered (jax's monitoring events, not time)."""

    def __init__(self):
        self.count = 0
        jax.monitoring.register_event_duration_secs_listener(self._on)

    def _on(self, event, duration, **_):
        if event == COMPILE_EVENT:
            self.count += 1

    def close(self):
        jax.monitoring.unregister_event_duration_listener(self._on)


@pytest.fixture
def compilations():
    counter = Compilations()
    yield counter
    counter.close()


@pytest.fixture(scope="module")
def net1():
    return sfmnn.Predictor.from_pretrained("net1")


def _walk(n_frames, people, rate=10.0, speed=1.3, start=ROS_EPOCH):
    """Frames of `people` walkers along +x, 1 m apart in y, every 1 / rate s."""
    return [Frame(start + k / rate, np.arange(1, people + 1), np.stack([np.full(people, speed * k / rate), np.arange(people, dtype=float)], -1))
            for k in range(n_frames)]


@pytest.mark.parametrize("seed", range(3))
def test_resampling_shared_frames_equals_resampling_each_track(seed):
    """The stream's resampling (frames shared by every track, NaN where a track was not detected)
    gives exactly what the Predictor's resampling of each track's own detections gives: jittered
    stamps near 1.7e9 s, tracks appearing late, leaving early, dropping out, seen once."""
    rng = np.random.default_rng(seed)
    n, length, g = 12, 40, 33
    stamps = ROS_EPOCH + np.cumsum(rng.uniform(0.06, 0.14, length))
    pos = np.cumsum(rng.normal(0.1, 0.05, (n, length, 2)), axis=1)
    seen = rng.uniform(size=(n, length)) > 0.3
    seen[0], seen[1], seen[1, -1], seen[2, :30] = True, False, True, False  # always seen, seen once at the end, appearing late
    seen[3, 25:] = False  # left early
    pos[~seen] = np.nan
    last = np.array([stamps[np.flatnonzero(row)[-1]] for row in seen])
    order = np.argsort(~seen, axis=1, kind="stable")  # each track's detections first, in time order
    sorted_pos = np.take_along_axis(pos, order[..., None], axis=1)
    expected = resample_grid(stamps[order], sorted_pos, seen.sum(1), last, np.zeros((n, 2)), 0.1, g)
    np.testing.assert_array_equal(resample_frames(stamps, pos, last, 0.1, g), expected)
    assert np.isnan(expected[1, :-1]).all() and np.isfinite(expected[0]).all()


def test_people_buckets_are_the_predictors_padded_sizes():
    assert people_buckets(1) == [1]
    assert people_buckets(8) == [1, 8]
    assert people_buckets(9) == [1, 8, 16]
    assert people_buckets(50) == [1, 8, 16, 32, 64]
    assert people_buckets(100) == [1, 8, 16, 32, 64, 128]


@pytest.mark.parametrize("name, goals, robot", [("net1", 0, True), ("modes-3", 0, False), ("net2", 3, False)])
def test_after_warmup_a_replayed_log_compiles_nothing(name, goals, robot, compilations):
    """A 25 s log with up to 10 people who appear, leave, turn, stop and drop out, 3 cm noise, stamps
    near 1.7e9 s: after `warmup(10)` not one compilation inside the loop (the stall of issue 26 was a
    compilation per new dropout length), nor a new map of the state estimate (each costs a Kalman
    filter run: a tail of the loop's latency)."""
    predictor = sfmnn.Predictor.from_pretrained(name)
    log = synthetic_log(25.0, 10, seed=3, dropout_rate_hz=0.2)
    stream = predictor.stream(history=3.2)
    gs = np.array([[10.0, 0.0], [0.0, 10.0], [-10.0, 0.0]]) if goals else None
    stream.warmup(10, goals=goals, robot=robot)
    before, maps = compilations.count, set(histories._MATRICES)
    statuses = set()
    lags = 0
    for k, frame in enumerate(log):
        stream.update(frame.stamp, frame.ids, frame.positions)
        plan = None
        if robot and k % 2:
            plan = (frame.stamp + np.array([0.0, 5.0]), np.array([[0.0, -5.0], [0.0, 5.0]]))
        pred = stream.predict(goals=gs, robot=plan)
        assert np.isfinite(pred.covariance).all()  # read, as a planner does
        statuses.update(pred.status.tolist())
        lags += int((pred.status == "ok").sum() > 0 and len(pred.ids) > len(frame.ids))
    assert compilations.count == before, f"{compilations.count - before} compilations inside the loop"
    assert set(histories._MATRICES) == maps  # and the state estimate's maps were all built in the warm-up
    assert lags > 10  # the log really had people missing from frames while still tracked
    assert "ok" in statuses and statuses & {"padded", "goal_unknown"}  # people who just appeared among them


def test_a_site_learning_inside_the_loop_compiles_nothing_after_warmup(net1, compilations):
    """With a site (sfmnn.Site), the stream teaches it every track that ends and predicts with its
    destinations, whose number grows as it learns (padded to 4, 8, 12): `warmup` compiles each."""
    site = sfmnn.Site(min_count=1, radius=1.0)
    stream = net1.stream(history=3.2, max_gap=1.0, site=site)
    log = synthetic_log(40.0, 10, seed=5, dropout_rate_hz=0.2)
    stream.warmup(10)
    before, counts, maps = compilations.count, set(), set(histories._MATRICES)
    for frame in log:
        stream.update(frame.stamp, frame.ids, frame.positions)
        pred = stream.predict()
        assert np.isfinite(pred.covariance).all()
        counts.add(0 if pred.goal_probs is None else pred.goal_probs.shape[1] - 1)
    assert compilations.count == before, f"{compilations.count - before} compilations inside the loop"
    assert set(histories._MATRICES) == maps
    assert 0 in counts and max(counts) > 4  # the site learned destinations, past the first padding


def test_the_stream_is_predict_on_the_same_samples(net1):
    """10 Hz frames at exact 0.1 s stamps, nobody missing: the stream's histories are the frames
    themselves, so its prediction is Predictor.predict on the buffer (to rounding)."""
    frames = _walk(40, 3)
    stream = net1.stream(history=3.2)
    for f in frames:
        stream.update(f.stamp, f.ids, f.positions)
    pred = stream.predict()
    kept = np.stack([f.positions for f in frames[-33:]], axis=1)  # (3, 33, 2): the last 3.2 s
    times = np.array([f.stamp for f in frames[-33:]])
    direct = net1.predict(kept, times=times)
    assert pred.ids == (1, 2, 3)
    assert pred.t0 == frames[-1].stamp
    np.testing.assert_allclose(pred.positions, direct.positions, atol=1e-6)
    np.testing.assert_allclose(pred.covariance, direct.covariance, rtol=1e-5, atol=1e-9)  # computed in float32


def test_rows_follow_first_appearance_and_forgotten_tracks_leave(net1):
    stream = net1.stream(history=2.0, max_gap=1.0)
    t = ROS_EPOCH
    for k in range(10):  # "a" from the start, 7 later
        ids = ["a"] if k < 5 else [np.int64(7), "a"]
        xy = np.array([[0.13 * k, 0.0]]) if k < 5 else np.array([[5.0, 1.0], [0.13 * k, 0.0]])  # 7 stands
        stream.update(t + 0.1 * k, ids, xy)
    assert stream.ids == ("a", 7)
    assert type(stream.ids[1]) is int  # numpy ids come back as Python numbers
    for k in range(10, 22):  # "a" keeps walking, 7 is never seen again
        stream.update(t + 0.1 * k, ["a"], [[0.13 * k, 0.0]])
        if k == 19:  # 7 last seen at 0.9 s: still kept at 1.9 s (1.0 s unseen), then forgotten
            assert stream.ids == ("a", 7)
            pred = stream.predict()
            assert pred.ids == ("a", 7) and pred.status[1] == "still"
    assert stream.ids == ("a",)
    assert stream.predict().positions.shape == (1, 48, 2)


def test_a_dropped_out_walker_is_predicted_from_its_last_detection_on_the_common_clock(net1):
    """Walker 2 is missed for the last 0.5 s: it is still predicted, from its own last detection,
    and read at the same absolute times as walker 1 (so it is 0.5 s further along its path)."""
    frames = _walk(30, 2)
    stream = net1.stream()
    for k, f in enumerate(frames):
        ids, xy = (f.ids, f.positions) if k < 25 else (f.ids[:1], f.positions[:1])
        stream.update(f.stamp, ids, xy)
    pred = stream.predict()
    assert pred.ids == (1, 2) and list(pred.status) == ["ok", "ok"]
    # both walk at 1.3 m/s along +x on parallel lines: at every predicted time they are side by side
    np.testing.assert_allclose(pred.positions[1, :, 0], pred.positions[0, :, 0], atol=0.02)
    np.testing.assert_allclose(pred.positions[1, :, 1] - pred.positions[0, :, 1], 1.0, atol=0.02)


def test_the_order_of_ids_in_a_frame_changes_nothing(net1):
    frames = _walk(20, 4)
    a, b = net1.stream(), net1.stream()
    rng = np.random.default_rng(0)
    for f in frames:
        a.update(f.stamp, f.ids, f.positions)
        p = rng.permutation(len(f.ids))
        b.update(f.stamp, f.ids[p], f.positions[p])
    pa, pb = a.predict(), b.predict()
    order = [pb.ids.index(i) for i in pa.ids]
    np.testing.assert_allclose(pb.positions[order], pa.positions, atol=1e-12)


def test_units_stated_give_the_same_prediction(net1):
    frames = _walk(20, 2)
    si, mm = net1.stream(), net1.stream(time_unit="ms", length_unit="mm")
    for f in frames:
        si.update(f.stamp, f.ids, f.positions)
        mm.update(f.stamp * 1000.0, f.ids, f.positions * 1000.0)
    a, b = si.predict(), mm.predict()
    np.testing.assert_allclose(b.positions, a.positions, atol=1e-4)  # in metres; the float32 rollout carries the stamps' rounding
    assert b.t0 == pytest.approx(a.t0, abs=1e-6)


def test_units_not_stated_are_refused_before_predicting(net1):
    frames = _walk(20, 2)
    mm, ms = net1.stream(), net1.stream()
    for f in frames:
        mm.update(f.stamp, f.ids, f.positions * 1000.0)
        ms.update(f.stamp * 1000.0, f.ids, f.positions)
    with pytest.raises(InputError, match="1300 m/s.*metres"):
        mm.predict()
    with pytest.raises(InputError, match="seconds"):
        ms.predict()


def test_bad_frames_are_refused_in_one_line_and_change_nothing(net1):
    stream = net1.stream()
    for f in _walk(5, 2):
        stream.update(f.stamp, f.ids, f.positions)
    before = stream.predict()
    last = stream.stamp
    bad = [
        ((last - 1.0, [1, 2], [[0, 0], [1, 1]]), "time order"),
        ((last + 0.1, [1, 1], [[0, 0], [1, 1]]), "given twice"),
        ((last + 0.1, [1, 2], [[0, 0]]), r"\(n, 2\)"),
        ((last + 0.1, [1, 2], [[0, np.inf], [1, 1]]), "inf"),
        ((float("nan"), [1], [[0, 0]]), "stamp"),
        ((last + 0.1, [[1]], [[0, 0]]), "hashable"),
    ]
    for args, message in bad:
        with pytest.raises(InputError, match=message) as e:
            stream.update(*args)
        assert "\n" not in str(e.value)
    assert stream.stamp == last and stream.ids == (1, 2)
    np.testing.assert_array_equal(stream.predict().positions, before.positions)


def test_a_frame_with_the_previous_stamp_amends_it(net1):
    a, b = net1.stream(), net1.stream()
    frames = _walk(12, 2)
    for f in frames:
        a.update(f.stamp, f.ids, f.positions)
        b.update(f.stamp, f.ids[:1], f.positions[:1])  # the second detection arrives separately
        b.update(f.stamp, f.ids[1:], f.positions[1:])
    np.testing.assert_array_equal(a.predict().positions, b.predict().positions)


def test_a_robot_plan_on_the_trackers_clock(net1):
    stream = net1.stream()
    for f in _walk(20, 1):
        stream.update(f.stamp, f.ids, f.positions)
    t0 = stream.stamp
    plan = (t0 + np.array([0.0, 4.8]), np.array([[6.0, -3.0], [6.0, 3.0]]))
    pred = stream.predict(robot=plan, robot_radius=0.4)
    at = net1.prediction_times()
    np.testing.assert_allclose(pred.robot[:, 1], -3.0 + 6.0 * at / 4.8, atol=1e-6)  # stamps near 1.7e9 s: float64 holds 0.2 us
    with pytest.raises(InputError, match="do not overlap the prediction"):  # relative stamps against absolute ones
        stream.predict(robot=(np.array([0.0, 4.8]), plan[1]))


def test_robot_at_holds_its_ends():
    at = np.array([0.5, 1.0, 3.0])
    out = robot_at(np.array([1.0, 2.0]), np.array([[0.0, 0.0], [2.0, 0.0]]), at, 0.0)
    np.testing.assert_allclose(out[:, 0], [0.0, 0.0, 2.0])


def test_old_frames_leave_the_buffer(net1):
    stream = net1.stream(history=1.0)
    for f in _walk(40, 1):
        stream.update(f.stamp, f.ids, f.positions)
    assert len(stream._stamps) == 11  # 1.0 s at 10 Hz, both ends kept


def test_an_empty_stream_and_undetected_ids_predict_nobody(net1):
    stream = net1.stream()
    assert stream.predict().positions.shape == (0, 48, 2) and stream.stamp is None
    stream.update(ROS_EPOCH, [], np.zeros((0, 2)))
    stream.update(ROS_EPOCH + 0.1, [5], [[np.nan, np.nan]])  # listed but not detected: not a track yet
    assert stream.predict().ids == ()
    stream.update(ROS_EPOCH + 0.2, [5], [[1.0, 2.0]])
    pred = stream.predict()
    assert pred.ids == (5,) and list(pred.status) == ["short"]
    np.testing.assert_allclose(pred.positions[0], np.broadcast_to([1.0, 2.0], (48, 2)))
