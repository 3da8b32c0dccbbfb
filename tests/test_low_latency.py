"""sfmnn.predict.low_latency: the set-up takes effect in a fresh process, keeps the user's own XLA flags,
refuses to run too late, and leaves the Predictor's answers bit-identical (with walls: within float32
rounding)."""

import json
import os
import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest

from sfmnn.errors import InputError
from sfmnn.predict.low_latency import setup

# predicts with both shipped models (open space and walls) and reports the process's state
CHILD = r"""
import json, os, sys
import numpy as np
import sfmnn.predict.low_latency
args = json.loads(sys.argv[1])
if args["setup"]:
    sfmnn.predict.low_latency.setup(core=args["core"])
from sfmnn.predict.predictor import Predictor
from sfmnn.world.scenes import make_scene
rng = np.random.default_rng(3)
pos = np.cumsum(rng.normal(0.1, 0.03, (5, 12, 2)), axis=1)
scene = make_scene("cross")
out = {"net1": Predictor.from_pretrained("net1").predict(pos).positions}
net2 = Predictor.from_pretrained("net2")
for name, walls in (("open", None), ("walls", scene.walls)):
    pred = net2.predict(pos + [-3.0, -1.0], goals=scene.goal_points, walls=walls)
    out[name + "_paths"], out[name + "_probs"] = pred.goal_paths, pred.goal_probs
np.savez(args["out"], **out)
print(json.dumps({"flags": os.environ.get("XLA_FLAGS", ""), "affinity": sorted(os.sched_getaffinity(0))}))
"""


def run_child(tmp_path, name, setup_=True, core=None, env=None):
    out = tmp_path / f"{name}.npz"
    args = json.dumps({"setup": setup_, "core": core, "out": str(out)})
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"} | (env or {})
    done = subprocess.run([sys.executable, "-c", CHILD, args], capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1]), dict(np.load(out))


def test_setup_takes_effect_and_predictions_stay_bit_identical(tmp_path):
    core = max(os.sched_getaffinity(0))
    plain, want = run_child(tmp_path, "plain", setup_=False)
    state, got = run_child(tmp_path, "tuned", core=core)
    assert "xla_cpu_small_while_loop_byte_threshold=1000000000" in state["flags"]
    assert state["affinity"] == [core] and plain["affinity"] == sorted(os.sched_getaffinity(0))
    assert set(got) == set(want)
    for key in want:  # with walls, the loop compiled as one function rounds a few float32 ulps apart
        tol = 1e-5 if key == "walls_paths" else 0.0
        np.testing.assert_allclose(got[key], want[key], rtol=0, atol=tol, err_msg=key)


def test_the_user_s_own_backend_options_are_kept(tmp_path):
    mine = "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=2048"
    state, _ = run_child(tmp_path, "mine", env={"XLA_FLAGS": mine})
    assert state["flags"] == mine


def test_too_late_or_a_foreign_core_is_refused():
    jnp.zeros(1).block_until_ready()  # this process's backend has started
    before = os.environ.get("XLA_FLAGS")
    with pytest.raises(InputError, match="before the process's first jax computation"):
        setup()
    with pytest.raises(InputError, match="not one this process may run on"):
        setup(core=max(os.sched_getaffinity(0)) + 1000)
    for bad in (True, 1.0, "1"):
        with pytest.raises(InputError, match="core must be a CPU index"):
            setup(core=bad)
    assert os.environ.get("XLA_FLAGS") == before
