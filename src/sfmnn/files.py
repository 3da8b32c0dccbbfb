"""sfmnn files: safetensors arrays plus a JSON header, written atomically, checked when read. Never pickle.

The safetensors metadata holds one entry, "sfmnn", a JSON object:
    {"kind": "dataset" | "model", "version": int, "sha256": hex digest of the tensors, "meta": {...}}
The digest covers every tensor's name, dtype, shape and bytes, so changed bytes are detected.
"""

import contextlib
import hashlib
import json
import os
import struct
from pathlib import Path

import numpy as np
from safetensors.numpy import load as st_load
from safetensors.numpy import save as st_save

from sfmnn.errors import DataFileError, InputError

HEADER_KEY = "sfmnn"
MAX_HEADER_BYTES = 100_000_000


def tensors_digest(tensors: dict[str, np.ndarray]) -> str:
    """SHA-256 over the tensors' names, dtypes, shapes and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(tensors):
        a = np.ascontiguousarray(tensors[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def atomic_write(path, data: bytes) -> Path:
    """Write bytes to path through a temporary file in the same folder and a rename.

    Either the complete new file is there afterwards or the old state is left untouched. Only a process killed
    outright (SIGKILL, power loss) can leave the hidden temporary `.NAME.tmp-PID` behind, which no loader takes
    for NAME; an exception, Ctrl-C or SIGTERM (see cli.main) removes it, and the next write of NAME removes
    those of processes no longer running (POSIX).
    """
    path = check_writable(path, create=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise InputError(f"cannot write {path}: {exc.strerror}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _remove_stale_temporaries(path)
    return path


def _remove_stale_temporaries(path: Path) -> None:
    """Delete the `.NAME.tmp-PID` files beside path whose process has ended (killed mid-write); best
    effort: what cannot be listed or deleted is left as it is."""
    if os.name != "posix":  # os.kill(pid, 0) only asks on POSIX
        return
    prefix = f".{path.name}.tmp-"
    with contextlib.suppress(OSError):
        for f in [f for f in path.parent.iterdir() if f.name.startswith(prefix)]:
            pid = f.name[len(prefix):]
            if pid.isdigit() and int(pid) != os.getpid() and not _running(int(pid)):
                f.unlink(missing_ok=True)


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):  # another user's process; not a PID: keep its file
        return True
    return True


def check_writable(path, create: bool = False) -> Path:
    """Fail early, before long work, if `path` cannot be written (a parent is a file, or the nearest
    existing folder is not writable). Creates nothing unless `create` (the write itself: atomic_write),
    so a command refused later leaves no empty folder behind."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path} is a folder; give a file name")
    if any(parent.exists() and not parent.is_dir() for parent in path.parents):
        raise InputError(f"cannot write {path}: {next(p for p in path.parents if p.exists() and not p.is_dir())} is not a folder")
    if create:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"cannot create the folder {path.parent}: {exc.strerror}") from None
    folder = next(p for p in (path.parent, *path.parent.parents) if p.exists())
    if not os.access(folder, os.W_OK):
        raise InputError(f"cannot write into {folder}: permission denied")
    return path


def save(path, tensors: dict[str, np.ndarray], kind: str, version: int, meta: dict) -> Path:
    """Write tensors and their JSON metadata to an sfmnn file (atomically)."""
    tensors = {k: np.ascontiguousarray(v) for k, v in tensors.items()}
    header = {"kind": kind, "version": version, "sha256": tensors_digest(tensors), "meta": meta}
    blob = st_save(tensors, metadata={HEADER_KEY: json.dumps(header, sort_keys=True, allow_nan=False)})
    return atomic_write(path, blob)


def _read_header(path: Path, kind: str) -> tuple[bytes, dict]:
    """The file's bytes and its sfmnn header (a dict); DataFileError naming the file (as not a `kind`
    file) if it cannot be read or has none."""
    try:
        blob = path.read_bytes()
    except FileNotFoundError:
        raise DataFileError(path, "no such file") from None
    except OSError as exc:
        raise DataFileError(path, f"cannot read: {exc.strerror}") from None
    if len(blob) < 8:
        raise DataFileError(path, f"not an sfmnn {kind} file (only {len(blob)} bytes)")
    (n,) = struct.unpack("<Q", blob[:8])
    if n > min(len(blob) - 8, MAX_HEADER_BYTES):
        raise DataFileError(path, f"not an sfmnn {kind} file, or truncated ({len(blob)} bytes)")
    try:
        st_header = json.loads(blob[8 : 8 + n])
        header = json.loads(st_header["__metadata__"][HEADER_KEY])
    except (ValueError, KeyError, TypeError, UnicodeDecodeError, RecursionError):  # RecursionError: nested too deep
        raise DataFileError(path, f"not an sfmnn {kind} file (no sfmnn metadata)") from None
    if not isinstance(header, dict):
        raise DataFileError(path, f"is an sfmnn None file, not a {kind}")
    return blob, header


def file_kind(path) -> str | None:
    """The kind written in an sfmnn file's header ("model", "modes", ...), or None if it has none
    (unreadable, not an sfmnn file). Nothing else is checked: `load` does that."""
    try:
        return _read_header(Path(path), "sfmnn")[1].get("kind")
    except DataFileError:
        return None


def load(path, kind: str, version: int) -> tuple[dict[str, np.ndarray], dict]:
    """Read an sfmnn file of `kind`, written at format `version` or earlier. Returns (tensors, meta).

    Raises DataFileError naming the file for anything unexpected: not a safetensors file, truncated,
    another kind, a newer format version, missing metadata, or tensors whose digest does not match.
    """
    path = Path(path)
    blob, header = _read_header(path, kind)
    if header.get("kind") != kind:
        raise DataFileError(path, f"is an sfmnn {header.get('kind')!r} file, not a {kind}")
    got = header.get("version")
    if not isinstance(got, int) or isinstance(got, bool) or got < 1:
        raise DataFileError(path, f"bad format version {got!r}")
    if got > version:
        raise DataFileError(path, f"{kind} format version {got} is newer than this sfmnn reads ({version}); upgrade sfmnn")
    if not isinstance(header.get("meta"), dict):
        raise DataFileError(path, "metadata is missing")
    try:
        tensors = st_load(blob)
    except Exception as exc:  # safetensors raises its own error types for every malformed body
        raise DataFileError(path, f"corrupt or truncated tensor data ({type(exc).__name__})") from None
    if tensors_digest(tensors) != header.get("sha256"):
        raise DataFileError(path, "tensor data does not match its checksum (file changed or damaged)")
    return tensors, header["meta"]


def is_number(value) -> bool:
    """A JSON number (int or float, not a bool) that fits a float64 comfortably (|value| < 1e300)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and abs(value) < 1e300


def require(path, tensors: dict, name: str, shape: tuple, dtype=None) -> np.ndarray:
    """The tensor `name`, checked against `shape` (None: any size on that axis) and dtype kind."""
    if name not in tensors:
        raise DataFileError(path, f"tensor {name!r} is missing")
    a = tensors[name]
    if a.ndim != len(shape) or any(s is not None and s != t for s, t in zip(shape, a.shape)):
        raise DataFileError(path, f"tensor {name!r} has shape {a.shape}, expected {shape}")
    if dtype is not None and a.dtype.kind != np.dtype(dtype).kind:
        raise DataFileError(path, f"tensor {name!r} has dtype {a.dtype}, expected {np.dtype(dtype)}")
    return a
