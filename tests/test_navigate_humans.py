"""The humans of closed-loop episodes (sfmnn.navigate): navground's people and sfmnn's crowds keep to their
geometry, walk at their preferred speed, avoid a robot they can see (and only then), have an exact
oracle future for a robot they cannot see, and repeat bit for bit from a seed."""

import numpy as np
import pytest

from sfmnn.errors import InputError


@pytest.fixture(scope="module")
def ng():
    pytest.importorskip("navground")
    from sfmnn.navigate.navground_humans import NavgroundHumans

    return NavgroundHumans


def run(humans, seed: int, steps: int, robot=lambda k, ep: (ep.robot_start, np.zeros(2))):
    """(episode, frames): reset(seed) and `steps` steps with the robot at robot(k, episode)."""
    episode, crowd = humans.reset(seed)
    frames = [crowd]
    for k in range(steps):
        frames.append(humans.step(*robot(k, episode)))
    return episode, frames


def min_distance(frames, point) -> float:
    return min(float(np.min(np.linalg.norm(c.positions - point, axis=-1))) for c in frames)


@pytest.mark.parametrize("scenario", ["circle", "circle-stop", "circle-wander", "cross", "corridor"])
@pytest.mark.parametrize("behaviour", ["orca", "hl", "sfm"])
def test_every_scenario_and_behaviour_steps_people_within_its_geometry_below_v_pref(ng, scenario, behaviour):
    episode, frames = run(ng(scenario, behaviour, 6, False, 1.0), seed=1, steps=40)
    p = np.array([c.positions for c in frames])
    assert p.shape == (41, 6, 2) and np.isfinite(p).all()
    assert all(c.stamp == pytest.approx(k * 0.1) for k, c in enumerate(frames))
    if scenario.startswith("circle"):  # starts within +-0.5 m per axis of the 4 m circle, goals inside it
        assert np.linalg.norm(p, axis=-1).max() <= 4.0 + 0.5 * np.sqrt(2) + 0.05
    elif scenario == "cross":
        assert np.abs(p).max() <= 4.0 + 1.5
    else:  # between the corridor's walls, inside its periodic length
        assert p[..., 1].min() >= 0.3 - 0.05 and p[..., 1].max() <= 3.0 - 0.3 + 0.05
        assert p[..., 0].min() >= 0.0 and p[..., 0].max() < 20.0
    for a, b in zip(frames, frames[1:]):  # one person's displacement per step, never above v_pref dt
        same = [i for i in b.ids if i in a.ids]
        pa = np.array([a.positions[a.ids.index(i)] for i in same])
        pb = np.array([b.positions[b.ids.index(i)] for i in same])
        assert np.linalg.norm(pb - pa, axis=-1).max() <= 1.0 * 0.1 + 1e-5
    assert np.linalg.norm(episode.robot_start - p[0], axis=-1).min() >= 1.0


def test_the_circle_is_crowdnavs_and_a_lone_orca_person_walks_to_its_antipode_at_v_pref(ng):
    humans = ng("circle", "orca", 1, False, 1.0)
    episode, frames = run(humans, seed=4, steps=110)
    assert episode.robot_start.tolist() == [0.0, -4.0] and episode.robot_goal.tolist() == [0.0, 4.0] and episode.time_limit == 25.0
    start = frames[0].positions[0]
    p = np.array([c.positions[0] for c in frames])
    speed = np.linalg.norm(np.diff(p, axis=0), axis=-1) / 0.1
    moving = speed > 0.05
    assert np.median(speed[moving]) == pytest.approx(1.0, abs=0.01)
    assert np.linalg.norm(p[-1] + start) <= 0.1 + 1e-6  # at its antipode (within the goal tolerance), standing there
    arrival = np.argmax(~moving & (np.arange(len(speed)) > 0)) * 0.1
    assert arrival == pytest.approx((2 * np.linalg.norm(start) - 0.1) / 1.0, abs=0.25)
    assert speed[-10:].max() == 0.0


def test_circle_starts_are_crowdnavs_distances_apart(ng):
    episode, frames = run(ng("circle", "orca", 10, False, 1.0), seed=2, steps=0)
    p = frames[0].positions
    d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(10) * 9
    assert d.min() >= 0.8 - 1e-6  # bodies 0.6 m + CrowdNav's discomfort distance 0.2 m
    for q in (episode.robot_start, episode.robot_goal):
        assert np.linalg.norm(p - q, axis=-1).min() >= 0.8 - 1e-6


@pytest.mark.parametrize("behaviour", ["orca", "hl", "sfm"])
def test_people_keep_away_from_a_visible_robot_standing_in_their_path_and_walk_through_an_invisible_one(ng, behaviour):
    centre = np.zeros(2)  # every route of the circle passes within 0.7 m of it
    standing = lambda k, ep: (centre, np.zeros(2))  # noqa: E731
    _, seen = run(ng("circle", behaviour, 5, True, 1.0), seed=0, steps=120, robot=standing)
    _, unseen = run(ng("circle", behaviour, 5, False, 1.0), seed=0, steps=120, robot=standing)
    near_seen, near_unseen = min_distance(seen, centre), min_distance(unseen, centre)
    assert near_unseen < 0.5
    assert near_seen > near_unseen + 0.1 and near_seen >= 0.5


@pytest.mark.parametrize("scenario", ["circle", "circle-stop", "cross", "corridor"])
def test_the_future_of_an_invisible_robots_people_is_what_step_then_produces(ng, scenario):
    humans = ng(scenario, "orca", 8, False, 1.0)
    _, frames = run(humans, seed=5, steps=15)
    now = frames[-1]
    future = humans.future(3.0, 0.2)
    assert future.shape == (8, 15, 2)
    later = [humans.step(np.zeros(2), np.zeros(2)) for _ in range(30)]
    for h in range(15):
        c = later[2 * h + 1]
        for n, i in enumerate(now.ids):
            expected = c.positions[c.ids.index(i)] if i in c.ids else np.full(2, np.nan)
            np.testing.assert_array_equal(future[n, h], expected)
    if scenario == "corridor":  # a person who wrapped around is gone from the oracle
        assert np.isnan(future).any() or all(c.ids == now.ids for c in later)


def test_the_future_of_a_visible_robots_people_assumes_its_velocity_and_is_then_exact_for_a_steady_robot(ng):
    humans = ng("circle", "orca", 5, True, 1.0)
    v = np.array([0.0, 0.8])
    steady = lambda k, ep: (ep.robot_start + v * 0.1 * k, v)  # noqa: E731
    episode, _ = run(humans, seed=3, steps=20, robot=steady)
    now = humans.future(2.0, 0.1)
    later = np.array([humans.step(*steady(k, episode)).positions for k in range(20, 40)])
    np.testing.assert_allclose(now, later.transpose(1, 0, 2), atol=1e-5)
    # the robot matters: people that cannot see it walk elsewhere
    blind = ng("circle", "orca", 5, False, 1.0)
    run(blind, seed=3, steps=20)
    assert np.abs(blind.future(2.0, 0.1) - now).max() > 0.05


def test_the_same_seed_gives_the_same_episode_bit_for_bit(ng):
    for scenario, visible in (("circle-wander", True), ("cross", False), ("corridor", True)):
        a = run(ng(scenario, "hl", 6, visible, 1.0), seed=7, steps=30)[1]
        b = run(ng(scenario, "hl", 6, visible, 1.0), seed=7, steps=30)[1]
        c = run(ng(scenario, "hl", 6, visible, 1.0), seed=8, steps=30)[1]
        for x, y in zip(a, b):
            assert x.ids == y.ids and x.positions.tobytes() == y.positions.tobytes() and x.velocities.tobytes() == y.velocities.tobytes()
        assert a[0].positions.tobytes() != c[0].positions.tobytes()


def test_circle_stop_people_halt_on_the_way_and_wanderers_keep_walking(ng):
    _, stop = run(ng("circle-stop", "orca", 5, False, 1.0), seed=0, steps=150)
    p = np.array([c.positions for c in stop])
    speed = np.linalg.norm(np.diff(p, axis=0), axis=-1) / 0.1
    halted = 0
    for n in range(5):  # standing still for >= 2 s well inside the circle (one whose halt another took may hover near it)
        still = (speed[:, n] < 1e-3) & (np.linalg.norm(p[1:, n], axis=-1) < 3.0)
        halted += max((len(r) for r in "".join("1" if s else "0" for s in still).split("0")), default=0) >= 20
    assert halted >= 4
    _, cross = run(ng("circle", "orca", 5, False, 1.0), seed=0, steps=150)
    q = np.array([c.positions for c in cross])
    moving_inside = (np.linalg.norm(np.diff(q, axis=0), axis=-1) >= 1e-3) | (np.linalg.norm(q[1:], axis=-1) >= 3.0)
    assert moving_inside.all()  # without the motion nobody stands inside the circle
    _, wander = run(ng("circle-wander", "orca", 5, False, 1.0), seed=0, steps=250)
    late = np.linalg.norm(wander[-1].positions - wander[-30].positions, axis=-1)
    assert (late > 0.5).sum() >= 3  # 22-25 s in, still on the move (CrowdNav's people would all be standing)


@pytest.mark.parametrize("args, words", [
    (("square", "orca", 5, False, 1.0), "unknown navground scenario"),
    (("circle", "rvo", 5, False, 1.0), "unknown navground behaviour"),
    (("circle", "orca", 0, False, 1.0), "people must be a whole number >= 1"),
    (("circle", "orca", -2, False, 1.0), "people must be a whole number >= 1"),
    (("circle", "orca", 2.5, False, 1.0), "people must be a whole number >= 1"),
    (("circle", "orca", 5, False, 0.0), "robot_speed"),
    (("cross", "orca", 5, False, 1.0, 0.1, "stop"), "motion 'stop' is for the circle"),
])
def test_bad_arguments_are_one_line_input_errors(ng, args, words):
    motion = args[6:]
    with pytest.raises(InputError, match=words) as info:
        ng(*args[:6], **({"motion": motion[0]} if motion else {}))
    assert "\n" not in str(info.value)


def test_too_many_people_for_the_circle_and_a_bad_future_are_one_line_input_errors(ng):
    with pytest.raises(InputError, match="do not fit") as info:
        ng("circle", "orca", 60, False, 1.0).reset(0)
    assert "\n" not in str(info.value)
    humans = ng("circle", "orca", 2, False, 1.0)
    humans.reset(0)
    with pytest.raises(InputError, match="whole number of dt"):
        humans.future(2.0, 0.15)
    with pytest.raises(InputError, match="seed"):
        humans.reset(-1)


# --- sfmnn's own crowds (one layout and size throughout: one compiled step) --------------------------


def crowd(visible: bool):
    from sfmnn.navigate.crowd_humans import CrowdHumans

    return CrowdHumans("corridor", 12, visible)


def test_crowd_walkers_keep_between_the_corridor_walls_and_leave_at_their_goals():
    episode, frames = run(crowd(False), seed=0, steps=100)
    assert episode.robot_start.tolist() == [1.0, 2.0] and episode.robot_goal.tolist() == [19.0, 2.0] and episode.walls.shape == (2, 4)
    for c in frames:
        assert np.isfinite(c.positions).all() and c.radii.shape == (len(c.ids),) and ((c.radii >= 0.25) & (c.radii <= 0.35)).all()
        assert (c.positions[:, 1] - c.radii >= -0.05).all() and (c.positions[:, 1] + c.radii <= 4.05).all()
        assert (c.positions[:, 0] >= -3.0).all() and (c.positions[:, 0] <= 23.0).all()
    assert len(frames[0].ids) == 12 and len(frames[-1].ids) < 12  # some reached the ends and left
    for a, b in zip(frames, frames[1:]):
        assert set(b.ids) <= set(a.ids)  # nobody comes back
        speed = np.linalg.norm(b.positions - a.positions[[a.ids.index(i) for i in b.ids]], axis=-1) / 0.1
        assert speed.max() <= 1.6 * 1.3  # v_d at most 1.6 m/s


def test_the_crowd_with_an_unseen_robot_is_the_simulators_own_recording_bit_for_bit():
    from sfmnn.data.crowd import CrowdConfig, simulate_walkers

    humans = crowd(False)
    _, frames = run(humans, seed=0, steps=30)
    recorded = simulate_walkers(humans.layout, humans._draw(0), CrowdConfig(peds=12, seconds=3.0)).positions
    for c, p in zip(frames, recorded, strict=True):
        present = tuple(int(i) for i in np.flatnonzero(np.isfinite(p[:, 0])))
        assert c.ids == present and c.positions.tobytes() == p[list(present)].astype(np.float64).tobytes()


def test_an_invisible_robot_changes_nothing_and_the_crowds_future_is_what_step_then_produces():
    humans = crowd(False)
    _, frames = run(humans, seed=1, steps=10)
    future = humans.future(3.0, 0.2)
    now = frames[-1]
    later = [humans.step(np.array([10.0, 2.0]), np.array([-1.0, 0.0])) for _ in range(30)]
    assert future.shape == (len(now.ids), 15, 2)
    for h in range(15):
        c = later[2 * h + 1]
        for n, i in enumerate(now.ids):
            np.testing.assert_array_equal(future[n, h], c.positions[c.ids.index(i)] if i in c.ids else np.full(2, np.nan))
    _, elsewhere = run(crowd(False), seed=1, steps=40, robot=lambda k, ep: (np.array([10.0, 2.0]), np.zeros(2)))
    for a, b in zip(frames + later, elsewhere):
        assert a.ids == b.ids and a.positions.tobytes() == b.positions.tobytes()


def test_crowd_walkers_keep_away_from_a_visible_robot_standing_in_their_path():
    """The robot stands where a walker passes 4-8 s in when nobody sees it (of the places in the
    corridor's middle half more than 1 m from every walker's start, the one nearest its centre line):
    walkers who see it keep their bodies off it."""
    _, unseen = run(crowd(False), seed=1, steps=100)  # an invisible robot changes nothing, wherever it is
    starts = unseen[0].positions
    middle = [p for c in unseen[40:81] for p in c.positions if 5.0 < p[0] < 15.0 and np.linalg.norm(starts - p, axis=-1).min() > 1.0]
    assert middle, "nobody in the corridor's middle half at 4-8 s, away from the starts"
    centre = min(middle, key=lambda p: abs(p[1] - 2.0))
    standing = lambda k, ep: (centre, np.zeros(2))  # noqa: E731
    _, seen = run(crowd(True), seed=1, steps=100, robot=standing)
    assert min_distance(unseen, centre) == 0.0
    assert min_distance(seen, centre) >= 0.55  # bodies (0.3 m + at least 0.25 m) never overlap


def test_the_crowds_future_with_a_visible_robot_assumes_its_velocity_and_the_same_seed_repeats():
    humans = crowd(True)
    v = np.array([0.8, 0.0])
    steady = lambda k, ep: (ep.robot_start + v * 0.1 * k, v)  # noqa: E731
    episode, frames = run(humans, seed=3, steps=10, robot=steady)
    future = humans.future(2.0, 0.1)
    now = frames[-1]
    later = [humans.step(*steady(k, episode)) for k in range(10, 30)]
    for h, c in enumerate(later):
        for n, i in enumerate(now.ids):
            np.testing.assert_allclose(future[n, h], c.positions[c.ids.index(i)] if i in c.ids else np.full(2, np.nan), atol=1e-4)
    again = run(crowd(True), seed=3, steps=10, robot=steady)[1]
    other = run(crowd(True), seed=4, steps=0, robot=steady)[1]
    for a, b in zip(frames, again):
        assert a.ids == b.ids and a.positions.tobytes() == b.positions.tobytes() and a.velocities.tobytes() == b.velocities.tobytes()
    assert other[0].positions.tobytes() != frames[0].positions.tobytes()


@pytest.mark.parametrize("args, words", [
    (("mall", 5, False), "unknown crowd layout"),
    (("plaza", 0, False), "people must be a whole number >= 1"),
    (("plaza", 5, False, -0.1), "dt"),
])
def test_bad_crowd_arguments_are_one_line_input_errors(args, words):
    from sfmnn.navigate.crowd_humans import CrowdHumans

    with pytest.raises(InputError, match=words) as info:
        CrowdHumans(*args)
    assert "\n" not in str(info.value)
    with pytest.raises(InputError, match="seed must be a whole number"):
        CrowdHumans("plaza", 5, False).reset(1.5)


def test_twenty_people_fit_the_circle_their_starts_apart(ng):
    p = run(ng("circle", "orca", 20, False, 1.0), seed=0, steps=0)[1][0].positions
    assert len(p) == 20 and (np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(20) * 9).min() >= 0.8 - 1e-6


def test_without_navground_the_navground_humans_are_refused_in_one_line_naming_the_extra(monkeypatch):
    import sys

    from sfmnn.navigate.navground_humans import NavgroundHumans

    monkeypatch.setitem(sys.modules, "navground", None)  # as if not installed
    with pytest.raises(InputError, match=r"navground is not installed: pip install -e \.\[navigate\]") as info:
        NavgroundHumans("circle", "orca", 5, False, 1.0)
    assert "\n" not in str(info.value)


def test_every_seed_resets_navgrounds_own_scenarios(ng):
    for scenario in ("cross", "corridor"):
        humans = ng(scenario, "orca", 10, False, 1.0)
        for seed in range(20):  # navground's scenarios take a C int seed: the draws must stay below 2^31
            assert len(humans.reset(seed)[1].ids) == 10
