"""Interrupted work: `sfmnn train` and `sfmnn simulate` really killed in a subprocess (SIGKILL, SIGTERM, SIGINT).

After every kill the output folder holds only complete files (each loads and passes its checksums), the
checkpoint of the last finished epoch, and, after SIGKILL only, the temporary file of the write that was cut
off: `.NAME.tmp-PID`, hidden and never taken for NAME (the loaders reject it). `sfmnn train --resume` then
ends with the very weights, history and metrics of an uninterrupted run.

The kills are made deterministic without trusting timing: the child runs sfmnn.cli.main through DRIVER, which
can stop halfway through writing a chosen file (after half its bytes reached the disk) or right after the
rename that completes it, and then waits there to be killed; or it sleeps after every checkpoint so that a
kill after a seeded random delay lands at an unknown point of a later epoch while the run is still going.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sfmnn import files
from sfmnn.cli import main
from sfmnn.data.synthetic import load_dataset
from sfmnn.errors import DataFileError
from sfmnn.learn.model import load_model
from sfmnn.learn.train import CHECKPOINT_KIND, CHECKPOINT_VERSION, EpochReport, TrainConfig, train

EPOCHS = 20
# The children share a persistent XLA compilation cache (set up by the fixture below): a child then starts in
# about 2 s instead of 5; a cached executable is the same code, and the weights are compared bit for bit anyway.
CHILD_ENV: dict[str, str] = {}
TRAIN = ["train", "net1", "--epochs", str(EPOCHS), "--batch", "64", "--seed", "4", "--quiet"]
TIMEOUT = 300  # s for a child to reach its stop, or to end once killed: a guard against hangs only (a loaded 2-core host took over 60 s to reach epoch 2)

# Runs sfmnn.cli.main with the fault in $SFMNN_TEST_FAULT (JSON): {"write": NAME, "nth": k} stops in the middle
# of the k-th write of NAME (into its temporary, or into NAME were it written in place), {"replaced": NAME}
# just after the rename onto NAME; either touches "marker" and sleeps there. {"slow": s} sleeps s after
# every checkpoint. {"started": PATH} touches PATH once the imports are done, right before main().
DRIVER = r"""
import builtins, faulthandler, json, os, signal, sys, time
from pathlib import Path
import sfmnn.files, sfmnn.learn.train
from sfmnn.cli import main

faulthandler.register(signal.SIGUSR1, all_threads=True)  # a child that hangs tells the test where (kill() below)

# Ctrl-C as at a terminal: a test run started as a background job (CI scripts, `cmd &`) passes SIGINT on
# ignored, and a child that ignores it would sleep through the test's SIGINT
signal.signal(signal.SIGINT, signal.default_int_handler)
fault = json.loads(os.environ["SFMNN_TEST_FAULT"])

def stop():
    Path(fault["marker"]).touch()
    time.sleep(600)

class HalfThenStop:
    def __init__(self, f):
        self.f = f
    def __enter__(self):
        return self
    def __exit__(self, *exc):
        return self.f.__exit__(*exc)
    def __getattr__(self, name):
        return getattr(self.f, name)
    def write(self, data):
        self.f.write(data[: len(data) // 2])
        self.f.flush()
        os.fsync(self.f.fileno())
        stop()
        return self.f.write(data[len(data) // 2 :])

writes = 0
def fault_open(path, mode="r", *args, **kwargs):
    global writes
    f = builtins.open(path, mode, *args, **kwargs)
    name = Path(path).name  # the file itself, were it written in place, or its temporary
    if "write" in fault and "w" in mode and (name == fault["write"] or name.startswith(f".{fault['write']}.tmp-")):
        writes += 1
        if writes == fault["nth"]:
            return HalfThenStop(f)
    return f
sfmnn.files.open = fault_open

real_replace = os.replace
def fault_replace(src, dst):
    real_replace(src, dst)
    if Path(dst).name == fault.get("replaced"):
        stop()
os.replace = fault_replace

real_save = sfmnn.learn.train._save_checkpoint
def slow_save(*args):
    real_save(*args)
    time.sleep(fault.get("slow", 0))
sfmnn.learn.train._save_checkpoint = slow_save

if "started" in fault:
    Path(fault["started"]).touch()
sys.exit(main(sys.argv[1:]))
"""


@pytest.fixture(scope="module", autouse=True)
def compile_cache(tmp_path_factory):
    CHILD_ENV.update(JAX_COMPILATION_CACHE_DIR=str(tmp_path_factory.mktemp("xla-cache")),
                     JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0", JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0")
    yield
    CHILD_ENV.clear()


def cli(*argv) -> list[str]:
    return [sys.executable, "-m", "sfmnn.cli", *argv]


def start(argv, fault: dict) -> subprocess.Popen:
    env = os.environ | CHILD_ENV | {"SFMNN_TEST_FAULT": json.dumps(fault)}
    return subprocess.Popen([sys.executable, "-c", DRIVER, *argv], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def wait_for(proc: subprocess.Popen, ready, what: str) -> None:
    """Poll until ready() holds; the child must still be running then."""
    deadline = time.monotonic() + TIMEOUT
    while not ready():
        if proc.poll() is not None:
            pytest.fail(f"the child ended (code {proc.returncode}) before {what}: {proc.communicate()[1]}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"the child did not reach {what} in {TIMEOUT} s")
        time.sleep(0.005)


def kill(proc: subprocess.Popen, sig) -> tuple[int, str]:
    """Send sig to the (still running) child; its exit code and stderr."""
    assert proc.poll() is None, "the child ended before it could be killed"
    proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=TIMEOUT)
    except subprocess.TimeoutExpired:  # say where it hangs: the driver dumps every thread's stack on SIGUSR1
        proc.send_signal(signal.SIGUSR1)
        time.sleep(2)
        proc.kill()
        _, err = proc.communicate()
        pytest.fail(f"the child did not end within {TIMEOUT} s of {signal.Signals(sig).name}; its threads:\n{err}")
    return proc.returncode, err


def stop_and_kill(argv, fault: dict, sig, marker: Path) -> tuple[int, str]:
    """Run the child until it stops at its fault, then kill it with sig."""
    marker.unlink(missing_ok=True)
    proc = start(argv, fault | {"marker": str(marker)})
    wait_for(proc, marker.exists, f"its stop {fault}")
    return kill(proc, sig)


def saved_epochs(path: Path) -> int:
    """Epochs in the checkpoint at path, 0 while there is none (it is replaced atomically, so never half there)."""
    return load_checkpoint(path)[1]["epoch"] if path.exists() else 0


def check_folder(folder: Path, complete: dict, temporaries_allowed: bool, cut_off: bool = False) -> list[Path]:
    """Every file in folder is one of `complete` (name -> loader) and loads completely, or is a hidden
    temporary `.NAME.tmp-PID` of one of them; returns the temporaries. cut_off: the kill came halfway
    through a write, so every temporary must be rejected by its loader (a kill at a random moment may
    also leave one written to the end, just not yet renamed: harmless, its name is not NAME)."""
    temporaries = []
    for f in sorted(folder.iterdir()):
        if f.name in complete:
            complete[f.name](f)
            continue
        owner = next((name for name in complete if f.name.startswith(f".{name}.tmp-")), None)
        assert owner is not None, f"stray file {f.name} in {sorted(p.name for p in folder.iterdir())}"
        assert temporaries_allowed, f"temporary {f.name} left behind by a kill that could clean up"
        assert f.name.split(".tmp-")[1].isdigit()
        if cut_off:
            with pytest.raises(DataFileError):
                complete[owner](f)  # a cut-off temporary can never pass for the file
        temporaries.append(f)
    return temporaries


def load_checkpoint(path: Path):
    return files.load(path, CHECKPOINT_KIND, CHECKPOINT_VERSION)


def assert_same_model(path: Path, reference: Path) -> None:
    got, want = load_model(path), load_model(reference)
    assert set(got.params) == set(want.params)
    for k in want.params:
        assert np.array_equal(got.params[k], want.params[k]), k
    np.testing.assert_array_equal(got.history.train_mse, want.history.train_mse)
    np.testing.assert_array_equal(got.history.val_mse, want.history.val_mse)
    assert got.metrics == want.metrics and got.config == want.config and got.context == want.context


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("data") / "open.safetensors"
    assert main(["simulate", "open", "--sims", "12", "--seed", "5", "--out", str(path), "--quiet"]) == 0
    return path


@pytest.fixture
def reference(data, tmp_path_factory):
    """An uninterrupted `sfmnn train` of the same run, started at once and left running beside the kills:
    (the process, its output path)."""
    out = tmp_path_factory.mktemp("reference") / "m.safetensors"
    proc = subprocess.Popen(cli(*TRAIN, "--data", str(data), "--out", str(out)), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env=os.environ | CHILD_ENV)
    yield proc, out
    if proc.poll() is None:
        proc.kill()
    proc.communicate()


def test_train_killed_again_and_again_resumes_to_the_weights_of_an_uninterrupted_run(data, reference, tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    out, ckpt, marker = folder / "m.safetensors", folder / "m.safetensors.checkpoint", tmp_path / "stopped"
    argv = [*TRAIN, "--data", str(data), "--out", str(out)]
    resume = [*argv, "--resume"]
    loaders = {out.name: load_model, ckpt.name: load_checkpoint}
    rng = np.random.default_rng(7)

    # 1. SIGKILL twice at a seeded random moment (0-0.25 s) after 2 more epochs are done; the child sleeps
    #    0.1 s after each checkpoint, so the kill lands somewhere in one of the next epochs, the run still going
    killed_at = 0
    for run in (argv, resume):
        proc = start(run, {"slow": 0.1})
        wait_for(proc, lambda: saved_epochs(ckpt) >= killed_at + 2, f"epoch {killed_at + 2}")
        time.sleep(rng.uniform(0.0, 0.25))
        code, _ = kill(proc, signal.SIGKILL)
        assert code == -signal.SIGKILL
        for f in check_folder(folder, loaders, temporaries_allowed=True):
            f.unlink()  # a kill inside a checkpoint write leaves its temporary; later steps count them afresh
        assert not out.exists()
        assert killed_at + 2 <= saved_epochs(ckpt) < EPOCHS
        killed_at = saved_epochs(ckpt)

    # 2.-4. SIGTERM, SIGINT, SIGKILL halfway through writing the next checkpoint: the last one stays
    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGKILL):
        code, err = stop_and_kill(resume, {"write": ckpt.name, "nth": 1}, sig, marker)
        if sig == signal.SIGKILL:
            assert code == -signal.SIGKILL
        else:
            assert code == 130 and err == "sfmnn train: interrupted\n", (sig, code, err)
        left = check_folder(folder, loaders, temporaries_allowed=sig == signal.SIGKILL, cut_off=True)
        assert len(left) == (sig == signal.SIGKILL)
        assert saved_epochs(ckpt) == killed_at and not out.exists()
        for f in left:
            f.unlink()

    # 5. SIGKILL halfway through writing the model, after the last epoch: the checkpoint holds all epochs
    code, _ = stop_and_kill(resume, {"write": out.name, "nth": 1}, signal.SIGKILL, marker)
    assert code == -signal.SIGKILL
    assert len(check_folder(folder, loaders, temporaries_allowed=True, cut_off=True)) == 1
    assert not out.exists() and saved_epochs(ckpt) == EPOCHS

    # 6. SIGKILL right after the model is complete, before the checkpoint is removed
    code, _ = stop_and_kill(resume, {"replaced": out.name}, signal.SIGKILL, marker)
    assert code == -signal.SIGKILL
    check_folder(folder, loaders, temporaries_allowed=True)
    assert out.exists() and saved_epochs(ckpt) == EPOCHS

    # 7. without --resume the checkpoint is not overwritten; with it the run ends and tidies up
    blob = ckpt.read_bytes()
    assert main(argv) == 1 and ckpt.read_bytes() == blob
    done = subprocess.run(cli(*resume), capture_output=True, text=True, timeout=TIMEOUT, env=os.environ | CHILD_ENV)
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in folder.iterdir()) == [out.name]  # killed runs' temporaries removed too

    proc, uninterrupted = reference
    assert proc.wait(timeout=TIMEOUT) == 0, proc.stderr.read()
    assert sorted(p.name for p in uninterrupted.parent.iterdir()) == [uninterrupted.name]
    assert_same_model(out, uninterrupted)


@pytest.fixture
def interrupted(data, tmp_path):
    """A checkpoint of 2 of 5 epochs, from a run stopped in-process after epoch 2: (out, checkpoint, argv)."""
    folder = tmp_path / "interrupted"
    folder.mkdir()
    out, ckpt = folder / "m.safetensors", folder / "m.safetensors.checkpoint"
    cfg = TrainConfig(net="net1", epochs=5, batch=64, seed=4)

    def stop_after_two(report: EpochReport):
        if report.epoch == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(data, cfg, checkpoint=ckpt, progress=stop_after_two)
    return out, ckpt, ["train", "net1", "--data", str(data), "--out", str(out), "--epochs", "5", "--batch", "64",
                       "--seed", "4", "--resume"]


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_resume_from_a_truncated_checkpoint_is_refused_and_leaves_it(interrupted, tmp_path, capsys):
    _, ckpt, argv = interrupted
    blob = ckpt.read_bytes()
    for cut in (len(blob) // 2, len(blob) - 1, 0):
        damaged = tmp_path / "damaged.checkpoint"
        damaged.write_bytes(blob[:cut])
        out = tmp_path / "m.safetensors"
        code, _, err = run(capsys, *argv, "--out", str(out), "--checkpoint", str(damaged))
        assert code == 1 and err.count("\n") == 1 and f"error: {damaged}: " in err, err
        assert damaged.read_bytes() == blob[:cut] and not out.exists()
    assert ckpt.read_bytes() == blob


@pytest.mark.parametrize("change, message", [
    (["--seed", "5"], "another training config (seed 4 there, 5 here)"),
    (["--batch", "32"], "another training config (batch 64 there, 32 here)"),
    (["--data", "OTHER"], "was trained on other data"),
])
def test_resume_with_another_config_or_dataset_is_refused(interrupted, tmp_path, capsys, change, message):
    out, ckpt, argv = interrupted
    blob = ckpt.read_bytes()
    if "OTHER" in change:
        other = tmp_path / "other.safetensors"
        assert main(["simulate", "open", "--sims", "12", "--seed", "6", "--out", str(other), "--quiet"]) == 0
        change = ["--data", str(other)]
    code, _, err = run(capsys, *argv, *change)
    assert code == 1 and err.count("\n") == 1 and message in err and str(ckpt) in err, err
    assert ckpt.read_bytes() == blob and not out.exists()


def test_the_checkpoint_can_be_neither_the_data_nor_the_output(data, tmp_path, capsys):
    blob = data.read_bytes()
    out = tmp_path / "m.safetensors"
    for checkpoint in (out, data):  # the first would be deleted once the model is written (in it)
        code, _, err = run(capsys, "train", "net1", "--data", str(data), "--out", str(out), "--epochs", "1",
                           "--checkpoint", str(checkpoint))
        assert code == 1 and "three different files" in err and err.count("\n") == 1, err
    code, _, err = run(capsys, "train", "net1", "--data", str(data), "--out", str(data), "--epochs", "1")
    assert code == 1 and "three different files" in err
    assert data.read_bytes() == blob and not out.exists()


def test_the_progress_bar_of_a_resumed_run_starts_at_its_checkpoint(interrupted, capsys, monkeypatch):
    out, ckpt, argv = interrupted
    monkeypatch.setattr(sys.stdout, "isatty", lambda: True)
    code, _, err = run(capsys, *argv)
    assert code == 0, err
    first = err.split("\r")[1]  # the bar as first drawn
    assert " 2/5 " in first, repr(err)
    assert load_model(out).history.train_mse.shape == (5,) and not ckpt.exists()


def test_simulate_killed_leaves_no_partial_dataset(tmp_path):
    folder = tmp_path / "sim"
    folder.mkdir()
    out, marker = folder / "d.safetensors", tmp_path / "stopped"
    argv = ["simulate", "open", "--sims", "40", "--seed", "3", "--out", str(out), "--quiet"]
    loaders = {out.name: load_dataset}
    # halfway through writing the file: SIGKILL leaves only the hidden temporary, SIGTERM not even that
    for sig in (signal.SIGKILL, signal.SIGTERM):
        code, err = stop_and_kill(argv, {"write": out.name, "nth": 1}, sig, marker)
        if sig == signal.SIGKILL:
            assert code == -signal.SIGKILL
        else:
            assert code == 130 and err == "sfmnn simulate: interrupted\n", (code, err)
        left = check_folder(folder, loaders, temporaries_allowed=sig == signal.SIGKILL, cut_off=True)
        assert not out.exists() and len(left) == (sig == signal.SIGKILL)
        for f in left:
            f.unlink()
    # SIGKILL at a seeded random moment after the child's imports (compiling, simulating or writing): the
    # dataset is whole or absent
    started = tmp_path / "started"
    proc = start(argv, {"started": str(started)})
    wait_for(proc, started.exists, "the end of its imports")
    time.sleep(np.random.default_rng(8).uniform(0.0, 0.5))
    if proc.poll() is None:
        proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=TIMEOUT)
    check_folder(folder, loaders, temporaries_allowed=True)
