"""sfmnn files: round trip, and every kind of damage is refused with a message naming the file."""

import json
import os
import struct

import numpy as np
import pytest

from sfmnn import files
from sfmnn.data.simulate import SimConfig, simulate
from sfmnn.data.synthetic import load_dataset
from sfmnn.errors import DataFileError, InputError
from sfmnn.world.scenes import make_scene


@pytest.fixture(scope="module")
def dataset():
    return simulate(make_scene("cross"), SimConfig(sims=12, seed=1))


def test_dataset_round_trip(dataset, tmp_path):
    path = dataset.save(tmp_path / "d.safetensors")
    back = load_dataset(path)
    for name in ("positions", "velocities", "f_o", "f_w", "a_o", "a_w", "m", "tau", "v_d", "goal", "length", "split"):
        np.testing.assert_array_equal(getattr(back, name), getattr(dataset, name))
    np.testing.assert_array_equal(back.scene.walls, dataset.scene.walls)
    assert back.scene.areas == dataset.scene.areas and back.seed == 1 and back.dt == 0.1
    assert back.summary() == dataset.summary()


def _header(blob):
    (n,) = struct.unpack("<Q", blob[:8])
    return n, json.loads(blob[8 : 8 + n])


def _rewrite_header(blob, change):
    n, st = _header(blob)
    meta = json.loads(st["__metadata__"]["sfmnn"])
    change(meta)
    st["__metadata__"]["sfmnn"] = json.dumps(meta)
    text = json.dumps(st).encode()
    text += b" " * ((8 - len(text) % 8) % 8)
    return struct.pack("<Q", len(text)) + text + blob[8 + n :]


def _check_rejected(path, message):
    before = path.read_bytes()
    with pytest.raises(DataFileError, match=message) as exc:
        load_dataset(path)
    assert str(path) in str(exc.value) and "\n" not in str(exc.value)
    assert path.read_bytes() == before  # reading never changes the file


def test_changed_tensor_bytes_are_detected(dataset, tmp_path):
    path = dataset.save(tmp_path / "d.safetensors")
    blob = bytearray(path.read_bytes())
    blob[-5] ^= 0xFF
    path.write_bytes(bytes(blob))
    _check_rejected(path, "checksum")


@pytest.mark.parametrize("cut", [0, 5, 100, -10])
def test_truncated_files_are_refused(dataset, tmp_path, cut):
    path = dataset.save(tmp_path / "d.safetensors")
    blob = path.read_bytes()
    path.write_bytes(blob[:cut] if cut >= 0 else blob[:cut])
    _check_rejected(path, "truncated|not an sfmnn|corrupt")


def test_future_version_wrong_kind_and_missing_metadata(dataset, tmp_path):
    path = dataset.save(tmp_path / "d.safetensors")
    blob = path.read_bytes()
    path.write_bytes(_rewrite_header(blob, lambda m: m.update(version=99)))
    _check_rejected(path, "version 99 is newer")
    path.write_bytes(_rewrite_header(blob, lambda m: m.update(kind="model")))
    _check_rejected(path, "'model' file, not a dataset")
    path.write_bytes(_rewrite_header(blob, lambda m: m.pop("meta")))
    _check_rejected(path, "metadata is missing")


def test_not_a_dataset_at_all(tmp_path):
    path = tmp_path / "junk.safetensors"
    path.write_bytes(os.urandom(3000))
    _check_rejected(path, "not an sfmnn")
    path.write_text("frame\tped\tx\ty\n1\t2\t3\t4\n")
    _check_rejected(path, "not an sfmnn")
    with pytest.raises(DataFileError, match="no such file"):
        load_dataset(tmp_path / "missing.safetensors")


def test_a_valid_safetensors_file_without_our_tensors(tmp_path):
    path = files.save(tmp_path / "x.safetensors", {"positions": np.zeros((2, 3, 2), np.float32)}, "dataset", 1, {})
    _check_rejected(path, "tensor 'velocities' is missing")


def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "out.bin"
    path.write_bytes(b"old contents")

    def broken_fsync(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", broken_fsync)
    with pytest.raises(InputError, match="No space left"):
        files.atomic_write(path, b"new contents")
    assert path.read_bytes() == b"old contents"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.bin"]


def test_unwritable_destinations(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with pytest.raises(InputError, match="is not a folder"):
        files.check_writable(blocker / "sub" / "out.safetensors")
    with pytest.raises(InputError, match="is a folder"):
        files.check_writable(tmp_path)


def test_the_early_check_creates_nothing_and_the_write_creates_the_folder(tmp_path):
    target = tmp_path / "new" / "deeper" / "out.bin"
    assert files.check_writable(target) == target
    assert list(tmp_path.iterdir()) == []  # a command refused after the check leaves no empty folder
    files.atomic_write(target, b"data")
    assert target.read_bytes() == b"data" and sorted(p.name for p in target.parent.iterdir()) == ["out.bin"]


def test_a_write_removes_the_temporaries_of_ended_processes_only(tmp_path):
    import subprocess
    import sys

    ended = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead = int(ended.stdout)  # this process has ended (its PID could be reused, then its file is kept)
    path = tmp_path / "model.safetensors"
    names = [f".{path.name}.tmp-{dead}",  # killed mid-write: removed
             f".{path.name}.tmp-1",  # a running process's write in progress (init): kept
             f".{path.name}.tmp-{os.getpid()}x",  # not a PID: kept
             f".other.safetensors.tmp-{dead}",  # another file's: kept
             "notes.txt"]
    for name in names:
        (tmp_path / name).write_bytes(b"partial")
    files.atomic_write(path, b"data")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([path.name] + names[1:])
    assert path.read_bytes() == b"data"
