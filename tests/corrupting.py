"""Helpers for the corrupted-file tests: a small dataset built without simulating, header surgery on
sfmnn (safetensors) files, and the check that a reader refused a file properly."""

import hashlib
import json
import struct
from pathlib import Path

import numpy as np

from sfmnn import files
from sfmnn.data.synthetic import Dataset
from sfmnn.world.scenes import make_scene

CORPUS = Path(__file__).parent / "corpus"
WALL = {"A": 1000.0, "B": 0.08, "r": 0.3, "k1": 0.0, "k2": 0.0}


def sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def small_dataset() -> Dataset:
    """4 runs of at most 6 samples in the cross scene (values made up, finite where the runs are)."""
    S, T = 4, 6
    rng = np.random.default_rng(0)
    length = np.array([6, 4, 5, 2], np.int32)
    after = np.arange(T) >= length[:, None]

    def runs(scale):
        a = (scale * rng.normal(size=(S, T, 2))).astype(np.float32)
        a[after] = np.nan
        return a

    pos = runs(3.0)
    return Dataset(
        scene=make_scene("cross"), positions=pos, velocities=runs(1.0), f_o=runs(50.0), f_w=runs(10.0),
        a_o=runs(1.0), a_w=runs(0.2), m=np.array([60, 70, 80, 90], np.float32),
        tau=np.full(S, 0.7, np.float32), v_d=np.full(S, 1.3, np.float32), start=pos[:, 0].copy(),
        goal=np.array([[0, 9], [9, 0], [0, -9], [-9, 0]], np.float32), goal_area=np.arange(S, dtype=np.int32),
        length=length, reached=np.ones(S, bool), split=np.array([0, 0, 0, 1], np.int8), dt=0.1, seed=0,
        config={"dt": 0.1, "wall": dict(WALL)},
    )


def split_header(blob: bytes) -> tuple[dict, bytes]:
    """(safetensors header as a dict, tensor bytes)."""
    (n,) = struct.unpack("<Q", blob[:8])
    return json.loads(blob[8 : 8 + n]), blob[8 + n :]


def join_header(st: dict | str, body: bytes) -> bytes:
    text = (st if isinstance(st, str) else json.dumps(st, allow_nan=True)).encode()
    text += b" " * ((8 - len(text) % 8) % 8)
    return struct.pack("<Q", len(text)) + text + body


def edit_sfmnn_header(blob: bytes, change) -> bytes:
    """The file with its sfmnn header (kind, version, sha256, meta) changed in place by change(header);
    the tensor bytes and their digest are left as they were."""
    st, body = split_header(blob)
    header = json.loads(st["__metadata__"]["sfmnn"])
    change(header)
    st["__metadata__"]["sfmnn"] = json.dumps(header, allow_nan=True)
    return join_header(st, body)


def edit_tensor_entry(blob: bytes, change) -> bytes:
    """The file with the safetensors entry of its first tensor changed by change(entry, file size)."""
    st, body = split_header(blob)
    first = min((k for k in st if k != "__metadata__"), key=lambda k: st[k]["data_offsets"][0])
    change(st[first], len(body))
    return join_header(st, body)


def resealed(path, kind: str, change_meta=None, change_tensors=None) -> bytes:
    """The file saved again through sfmnn.files with its meta and tensors changed, all digests valid."""
    from sfmnn.learn.model import _meta_digest

    tensors, meta = files.load(path, kind, 1)
    if change_meta:
        change_meta(meta)
    if change_tensors:
        change_tensors(tensors)
    if kind == "model":
        meta["meta_sha256"] = _meta_digest(meta, files.tensors_digest(tensors))
    out = Path(path).with_name(".resealed.tmp")
    files.save(out, tensors, kind, 1, meta)
    blob = out.read_bytes()
    out.unlink()
    return blob


def text_lines(data: bytes) -> int:
    """How many lines an editor shows for data (universal newlines)."""
    text = data.decode("utf-8", errors="replace")
    return len(text.replace("\r\n", "\n").replace("\r", "\n").split("\n"))


def check_message(exc, path, line=None) -> str:
    """The message of a refused file: one short line starting with the path (and line)."""
    message = str(exc)
    assert len(message.splitlines()) == 1 and len(message) < 400, message[:500]
    where = f"{path}:{line}: " if line is not None else f"{path}: "
    assert message.startswith(where), (message, where)
    return message
