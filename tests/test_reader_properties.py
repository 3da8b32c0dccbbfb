"""Reader fuzzing: random bytes, random text lines and random damage to valid files, fed to every reader.

Each case either gives a valid result (finite numbers where there is data) or raises DataFileError with
one short line naming the file, and a line number inside the file where it gives one; never another
exception. Damage to one line of a valid text file is reported at exactly that line.
"""

import contextlib
import csv
import io as _io
import json

import numpy as np
import pytest
from budget import examples
from common import PRETRAINED
from corrupting import check_message, edit_sfmnn_header, resealed, small_dataset, split_header, text_lines
from hypothesis import given, settings
from hypothesis import strategies as st

from sfmnn import files
from sfmnn.cli import main
from sfmnn.data.eth_ucy import Rows, read_benchmark, read_obsmat
from sfmnn.data.synthetic import Dataset, load_dataset
from sfmnn.errors import DataFileError
from sfmnn.learn.model import Model, load_model, save_model
from sfmnn.predict.predictions_io import TrackHistories, read_csv, read_eth_ucy
from sfmnn.predict.predictor import Predictor

READERS = {
    "benchmark": read_benchmark,
    "obsmat": read_obsmat,
    "csv": lambda p: read_csv(p, history=None),
    "eth_ucy": read_eth_ucy,
    "sfmnn_file": lambda p: files.load(p, "dataset", 1),
    "dataset": load_dataset,
    "model": load_model,
}
TEXT_READERS = ["benchmark", "obsmat", "csv", "eth_ucy"]


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """A folder for the examples' files, and freshly saved good dataset and model files."""
    folder = tmp_path_factory.mktemp("fuzz")
    good = {"dataset": small_dataset().save(folder / "good_dataset.safetensors"),
            "model": save_model(folder / "good_model.safetensors", load_model(PRETRAINED / "net1.safetensors"))}
    return folder, good


def check_result(result) -> None:
    """A reader's result holds only finite numbers where it holds data."""
    if isinstance(result, Rows):
        assert len(result.frame) >= 1 and result.position.shape == (len(result.frame), 2)
        assert np.isfinite(result.position).all() and result.frame.dtype == result.ped.dtype == np.int64
    elif isinstance(result, TrackHistories):
        present = ~np.isnan(result.times)
        assert result.positions.shape == result.times.shape + (2,) and len(result.ids) == len(result.positions)
        assert np.isfinite(result.positions[present]).all() and np.isnan(result.positions[~present]).all()
        assert np.isfinite(result.times[present]).all()
    elif isinstance(result, Dataset):
        inside = np.arange(result.positions.shape[1]) < result.length[:, None]
        for name in ("positions", "velocities", "f_o", "f_w", "a_o", "a_w"):
            assert np.isfinite(getattr(result, name)[inside]).all()
        assert np.isfinite(result.scene.walls).all() and result.dt > 0
        json.dumps(result.summary())
    elif isinstance(result, Model):
        assert all(a.dtype == np.float32 and np.isfinite(a).all() for a in result.params.values())
    else:
        tensors, meta = result
        assert isinstance(meta, dict) and all(isinstance(a, np.ndarray) for a in tensors.values())


def outcome(reader: str, path, data: bytes):
    """Run one reader: its result (checked) or None after a proper DataFileError."""
    try:
        result = READERS[reader](path)
    except DataFileError as exc:
        check_message(exc, path, exc.line)
        assert exc.line is None or 1 <= exc.line <= text_lines(data)
        return None
    check_result(result)
    return result


@settings(max_examples=examples(250))
@given(data=st.binary(max_size=3000), sized=st.booleans(), reader=st.sampled_from(sorted(READERS)))
def test_random_bytes(work, data, sized, reader):
    if sized:  # a plausible safetensors length field, so the JSON parsing is reached
        data = len(data).to_bytes(8, "little") + data
    path = work[0] / "random.bin"
    path.write_bytes(data)
    outcome(reader, path, data)


TOKENS = st.one_of(
    st.sampled_from(["0", "10", "-3.5", "1e308", "1e400", "2e20", "nan", "inf", "-inf", "1_0", "0x10", "abc", "",
                     "id", "t", "x", "y", "frame", '"', "'", "#", "\u0661\u0662", "1.5.2", "9" * 40, "\x00"]),
    st.integers(-10**20, 10**20).map(str),
    st.floats().map(repr),
    st.text(max_size=4),
)
SEPARATORS = [" ", "\t", ",", ";", "", "\x0b", "\x0c", "\xa0", "\x1c", "\x85", "\u2028"]


@settings(max_examples=examples(250))
@given(lines=st.lists(st.tuples(st.lists(TOKENS, max_size=9), st.sampled_from(SEPARATORS)), max_size=12),
       header=st.sampled_from(["", "id,t,x,y", "id,frame,x,y", "frame,id,x,y,t"]),
       ending=st.sampled_from(["\n", "\r\n", "\r"]), reader=st.sampled_from(TEXT_READERS))
def test_random_text_lines(work, lines, header, ending, reader):
    text = ending.join(([header] if header else []) + [sep.join(tokens) for tokens, sep in lines])
    data = text.encode("utf-8", errors="surrogatepass")
    path = work[0] / ("random.csv" if reader == "csv" else "random.txt")
    path.write_bytes(data)
    outcome(reader, path, data)


FINITE = st.floats(-1e6, 1e6, allow_nan=False)
WHITESPACE = [" ", "\t", "  ", " \t ", "\x0b", "\x0c", "\x1c", "\x1e", "\x1f", "\x85", "\xa0", "\u2009", "\u2028"]
JUNK = st.sampled_from(["abc", "1,5", "--1", "0x1f", "1e", "nan?", "\u00bd", "1.0.0"])


@settings(max_examples=examples(100))
@given(rows=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 10**4), FINITE, FINITE), min_size=1, max_size=25,
                     unique_by=lambda r: (r[0], r[1])),
       seps=st.lists(st.sampled_from(WHITESPACE), min_size=25, max_size=25),
       blanks=st.lists(st.booleans(), min_size=25, max_size=25),
       ending=st.sampled_from(["\n", "\r\n", "\r"]),
       damage=st.none() | st.tuples(st.integers(0, 24), st.integers(0, 3), JUNK))
def test_benchmark_text_round_trip_and_the_damaged_line_is_named(work, rows, seps, blanks, ending, damage):
    lines, where = [], []
    for i, (frame, ped, x, y) in enumerate(rows):
        if blanks[i]:
            lines.append(seps[i])  # a blank line (whitespace only) still counts
        fields = [str(frame), str(ped), repr(x), repr(y)]
        if damage and damage[0] % len(rows) == i:
            fields[damage[1]] = damage[2]
        lines.append(seps[i].join(fields))
        where.append(len(lines))
    path = work[0] / "table.txt"
    path.write_bytes((ending.join(lines) + ending).encode())
    if damage is None:
        got = read_benchmark(path)
        assert got.frame.tolist() == [r[0] for r in rows] and got.ped.tolist() == [r[1] for r in rows]
        assert got.position.tolist() == [[r[2], r[3]] for r in rows]
        check_result(read_eth_ucy(path, history=None))
    else:
        line = where[damage[0] % len(rows)]
        for read in (read_benchmark, read_eth_ucy):
            with pytest.raises(DataFileError, match="non-numeric") as info:
                read(path)
            check_message(info.value, path, line)


IDS = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\r\n\x00"), min_size=1, max_size=6).filter(
    lambda s: s.strip() and not s.lstrip().startswith("#"))


@settings(max_examples=examples(100))
@given(rows=st.lists(st.tuples(IDS, st.floats(-1e4, 1e4, allow_nan=False), FINITE, FINITE), min_size=1, max_size=20,
                     unique_by=lambda r: (r[0].strip(), r[1])),
       order=st.permutations(["id", "t", "x", "y"]), ending=st.sampled_from(["\n", "\r\n", "\r"]),
       damage=st.none() | st.tuples(st.integers(0, 19), st.sampled_from(["junk", "short", "quote"]), JUNK))
def test_csv_round_trip_and_the_damaged_line_is_named(work, rows, order, ending, damage):
    out = _io.StringIO()
    writer = csv.writer(out, lineterminator=ending)
    writer.writerow(order)
    bad = damage[0] % len(rows) if damage else None
    for i, (pid, t, x, y) in enumerate(rows):
        row = dict(id=pid, t=repr(t), x=repr(x), y=repr(y))
        if i == bad and damage[1] == "junk":
            row["x"] = damage[2]
        fields = [row[c] for c in order]
        if i == bad and damage[1] == "short":
            fields = fields[:3]
        writer.writerow(fields)
    text = out.getvalue()
    if bad is not None and damage[1] == "quote":  # an opening quote that is never closed, at the start of the line
        lines = text.split(ending)
        lines[bad + 1] = '"' + lines[bad + 1].replace('"', "")
        text = ending.join(lines)
    path = work[0] / "table.csv"
    path.write_text(text, encoding="utf-8", newline="")
    if damage is None:
        got = read_csv(path, history=None)
        check_result(got)
        assert sorted(got.ids.tolist()) == sorted({r[0].strip() for r in rows})
        for i, pid in enumerate(got.ids):  # every sample back, exactly (repr round-trips a float)
            mine = sorted((t, x, y) for p, t, x, y in rows if p.strip() == pid)
            kept = ~np.isnan(got.times[i])
            theirs = sorted(zip(got.times[i][kept].tolist(), *got.positions[i][kept].T.tolist()))
            assert theirs == mine, pid
    else:
        with pytest.raises(DataFileError) as info:
            read_csv(path, history=None)
        check_message(info.value, path, bad + 2)  # the header is line 1


def _mutate(blob: bytes, ops) -> bytes:
    b = bytearray(blob)
    for op, at, chunk in ops:
        at = at % max(len(b), 1)
        if op == "flip" and b:
            b[at] ^= chunk[0] or 1
        elif op == "insert":
            b[at:at] = chunk
        elif op == "delete":
            del b[at : at + len(chunk)]
        elif op == "cut":
            del b[at:]
    return bytes(b)


@settings(max_examples=examples(150))
@given(kind=st.sampled_from(["dataset", "model"]), in_header=st.booleans(),
       ops=st.lists(st.tuples(st.sampled_from(["flip", "insert", "delete", "cut"]), st.integers(0, 10**6),
                              st.binary(min_size=1, max_size=8)), min_size=1, max_size=3))
def test_damaged_sfmnn_files(work, kind, in_header, ops):
    blob = work[1][kind].read_bytes()
    if in_header:  # most bytes are tensors; aim at the 8-byte length and the JSON header as often
        end = 8 + int.from_bytes(blob[:8], "little")
        ops = [(op, at % end, chunk) for op, at, chunk in ops]
    data = _mutate(blob, ops)
    path = work[0] / f"damaged_{kind}.safetensors"
    path.write_bytes(data)
    result = outcome(kind, path, data)
    if result is not None:  # the tensors carry a checksum: whatever loads holds the very same tensors
        good = READERS[kind](work[1][kind])
        if kind == "model":
            assert all(np.array_equal(result.params[k], good.params[k]) for k in good.params)
        else:
            assert all(np.array_equal(getattr(result, k), getattr(good, k), equal_nan=True)
                       for k in ("positions", "velocities", "f_o", "f_w", "a_o", "a_w", "m", "tau", "v_d", "length"))


def _paths(tree, prefix=()):
    """Every key path into a JSON tree (at most the first 2 items of a list)."""
    out = [prefix] if prefix else []
    if isinstance(tree, dict):
        for k, v in tree.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(tree, list):
        for i, v in enumerate(tree[:2]):
            out += _paths(v, prefix + (i,))
    return out


def _replace(tree, path, value, delete):
    *parents, last = path
    for key in parents:
        tree = tree[key]
    if delete and isinstance(tree, dict):
        del tree[last]
    else:
        tree[last] = value


JSON = st.recursive(st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats(allow_nan=False, allow_infinity=False)
                    | st.text(max_size=6),
                    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
                    max_leaves=5)


def _inspect(path) -> tuple[int, str, str]:
    out, err = _io.StringIO(), _io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["inspect", str(path)])
    return code, out.getvalue(), err.getvalue()


@settings(max_examples=examples(150))
@given(kind=st.sampled_from(["dataset", "model"]), data=st.data(), delete=st.booleans())
def test_edited_metadata(work, kind, data, delete):
    """Any one value of the metadata replaced (for a model, with its checksums made valid again: so no
    NaN or inf, which a model's checksum cannot hold)."""
    good = work[1][kind]
    _, meta = files.load(good, kind, 1)
    # (not the model's own checksum: resealing would overwrite that edit and test nothing)
    path_in_meta = data.draw(st.sampled_from([p for p in _paths(meta) if p[0] != "meta_sha256"]), label="path")
    value = data.draw(JSON if kind == "model" else JSON | st.sampled_from([np.nan, np.inf, -np.inf]), label="value")
    change = lambda m: _replace(m, path_in_meta, value, delete)  # noqa: E731
    if kind == "dataset":
        blob = edit_sfmnn_header(good.read_bytes(), lambda h: change(h["meta"]))
    else:
        blob = resealed(good, "model", change_meta=change)
    path = work[0] / f"edited_{kind}.safetensors"
    path.write_bytes(blob)
    result = outcome(kind, path, blob)
    if kind == "model":  # what a loaded model is used for must work; a refused one is refused by the CLI too
        code, out, err = _inspect(path)
        if result is None:
            assert code == 1 and out == "" and err.startswith(f"sfmnn inspect: error: {path}: ") and err.count("\n") == 1
        else:
            assert code == 0 and err == "" and "parameters" in out
            assert Predictor.from_file(path).dt > 0
    assert split_header(path.read_bytes())[1] == split_header(good.read_bytes())[1]  # only the header changed
