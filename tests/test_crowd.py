"""Crowds (sfmnn.data.crowd) against phenomena of pedestrian dynamics, and their files."""

import json

import numpy as np
import pytest

from sfmnn.cli import main
from sfmnn.data.crowd import CrowdConfig, load_crowd, simulate_crowd, simulate_walkers
from sfmnn.errors import DataFileError, InputError
from sfmnn.world.crowds import make_layout


def _gaps(crowd):
    """The smallest distance between two bodies' edges (m) at every recorded step."""
    out = []
    for q in crowd.positions:
        here = ~np.isnan(q[:, 0])
        if here.sum() < 2:
            continue
        p, r = q[here], crowd.radius[here]
        d = np.linalg.norm(p[:, None] - p[None], axis=-1) - (r[:, None] + r[None])
        np.fill_diagonal(d, np.inf)
        out.append(d.min())
    return np.array(out)


def _head_on(cfg):
    """Two walkers 12 m apart walking straight at each other, 5 cm off the same line."""
    walkers = {"flow": np.zeros(2, np.int32), "start": np.array([[-6.0, 10.05], [6.0, 9.95]]),
               "goal": np.array([[9.0, 10.05], [-9.0, 9.95]]), "v_d": np.array([1.3, 1.3]), "tau": np.array([0.5, 0.5]),
               "mass": np.array([75.0, 75.0]), "radius": np.array([0.3, 0.3])}
    return simulate_walkers(make_layout("plaza", side=20.0), walkers, cfg)


def test_two_walkers_head_on_pass_each_other_without_contact():
    crowd = _head_on(CrowdConfig(seconds=14.0))
    assert _gaps(crowd).min() > 0.0  # never touch
    assert np.isnan(crowd.positions[-1]).all()  # both reached their goals
    sideways = np.nanmax(np.abs(crowd.positions[:, :, 1] - np.array([10.05, 9.95])), axis=0)
    assert (sideways > 0.2).all()  # each stepped aside
    bodies_only = _head_on(CrowdConfig(seconds=14.0, anisotropic=None))  # only the bodies' short-range push
    assert 0.0 < _gaps(bodies_only).min() < _gaps(crowd).min()  # the anisotropic field makes them keep more room
    ghosts = _head_on(CrowdConfig(seconds=14.0, anisotropic=None, body=None))  # the control: no forces between them
    assert _gaps(ghosts).min() < -0.4  # they walk through each other


def test_mean_speed_falls_with_density():
    """A plaza of 10 m x 10 m with random goals: mean speed over the first 4 s at 0.2 and 1.2 walkers/m^2."""
    speeds = []
    for peds in (20, 120):
        crowd = simulate_crowd(make_layout("plaza", side=10.0), CrowdConfig(peds=peds, seconds=4.0, seed=1))
        speeds.append(float(np.nanmean(np.linalg.norm(crowd.velocities[5:], axis=-1))))
    assert speeds[1] < 0.85 * speeds[0], speeds


def test_same_seed_same_bytes_and_the_file_round_trips(tmp_path):
    cfg = CrowdConfig(peds=30, seconds=3.0, seed=4)
    a, b = (simulate_crowd(make_layout("corridor", length=12.0), cfg) for _ in range(2))
    assert a.positions.tobytes() == b.positions.tobytes()
    path = a.save(tmp_path / "c.safetensors")
    back = load_crowd(path)
    assert back.layout.name == "corridor" and back.layout.size == a.layout.size
    np.testing.assert_array_equal(back.positions, a.positions)
    raw = bytearray(path.read_bytes())
    raw[-5] ^= 0xFF
    (tmp_path / "bad.safetensors").write_bytes(bytes(raw))
    with pytest.raises(DataFileError):
        load_crowd(tmp_path / "bad.safetensors")


def test_bad_requests_are_refused_before_simulating(monkeypatch):
    import sfmnn.data.crowd as crowd_module

    def never(*args, **kwargs):
        raise AssertionError("the simulation started")

    monkeypatch.setattr(crowd_module, "_integrate", never)
    with pytest.raises(InputError, match="do not fit"):
        simulate_crowd(make_layout("bottleneck"), CrowdConfig(peds=5000))
    with pytest.raises(InputError, match="unknown crowd layout"):
        make_layout("stadium")
    with pytest.raises(InputError, match="peds"):
        CrowdConfig(peds=0)


def test_simulate_crowd_command(tmp_path, capsys):
    out = tmp_path / "crowd.safetensors"
    assert main(["simulate", "crowd", "--layout", "bottleneck", "--peds", "40", "--seconds", "3", "--seed", "2", "--out", str(out),
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["peds"] == 40 and summary["layout"] == "bottleneck" and summary["samples"] == 31
    crowd = load_crowd(out)
    assert crowd.positions.shape == (31, 40, 2) and crowd.config["seed"] == 2
    assert main(["simulate", "crowd", "--peds", "4", "--out", str(tmp_path / "x.safetensors")]) == 1
    assert "needs --layout" in capsys.readouterr().err
    assert main(["simulate", "open", "--peds", "4", "--out", str(tmp_path / "x.safetensors")]) == 1
    assert "--peds belong to 'sfmnn simulate crowd'" in capsys.readouterr().err
    assert not (tmp_path / "x.safetensors").exists()


def _door_flow(door: float, seed: int) -> float:
    """Walkers through the bottleneck's door per second between 2 s and 12 s (60 walkers in the room)."""
    crowd = simulate_crowd(make_layout("bottleneck", door=door), CrowdConfig(peds=60, seconds=12.0, seed=seed))
    x = np.nan_to_num(crowd.positions[:, :, 0], nan=np.inf)  # gone: through, past the goal
    through = np.argmax(x > 0.2, axis=0).astype(float) * crowd.dt  # first recorded step past the door
    through[~(x > 0.2).any(axis=0)] = np.inf
    return float(np.sum((through >= 2.0) & (through < 12.0)) / 10.0)


def test_the_flow_through_a_bottleneck_grows_with_its_width():
    """Seyfried et al. (2009) measured about 1.9 walkers/s per m of width for doors of 0.8-1.2 m; the model
    gives less through the narrow doors (docs/simulator.md), but the flow must grow with the width."""
    flows = [np.mean([_door_flow(door, seed) for seed in (0, 1)]) for door in (0.8, 1.2, 1.6, 2.4)]
    assert all(b > a for a, b in zip(flows, flows[1:])), flows
    assert flows[-1] > 3 * flows[0] > 0, flows


def test_too_little_room_in_the_neighbour_runs_is_grown_not_cut():
    """Runs of one slot overflow at once; the first chunk is redone with more room (here the only
    growth): the crowd moves as one simulated with that room from the start, bit for bit, and as one
    with ample room up to rounding (sums over longer runs round differently; a crowd amplifies that
    with time)."""
    layout = make_layout("plaza", side=6.0)
    tight = simulate_crowd(layout, CrowdConfig(peds=30, seconds=6.0, seed=3, run_length=1))
    room = tight.config["run_length_used"]
    assert room > 1
    same = simulate_crowd(layout, CrowdConfig(peds=30, seconds=6.0, seed=3, run_length=room))
    np.testing.assert_array_equal(tight.positions, same.positions)
    ample = simulate_crowd(layout, CrowdConfig(peds=30, seconds=6.0, seed=3, run_length=64))
    np.testing.assert_allclose(tight.positions[:41], ample.positions[:41], atol=1e-4)  # the first 4 s


def test_the_room_grows_past_the_longest_run_and_a_crowd_too_wide_is_refused():
    from sfmnn.data.crowd import room_for
    from sfmnn.errors import InputError
    from sfmnn.world.neighbours import TOO_WIDE

    assert room_for(32, 32, 1000, 2.0) == 32  # fits: unchanged
    assert room_for(33, 32, 1000, 2.0) == 48  # 1.25 x 33 = 41.25, up to a multiple of 8
    assert room_for(33, 32, 40, 2.0) == 40  # never more than everyone
    with pytest.raises(InputError, match="33 km"):
        room_for(TOO_WIDE, 32, 1000, 2.0)
