"""Security of inputs: no pickle or code execution on any load path, no shell anywhere in the library,
safetensors headers that declare odd dtypes or offsets refused, and the downloader's path and redirect
checks (beyond those in test_download.py). Servers are local (127.0.0.1) only."""

import ast
import shutil
from pathlib import Path

import numpy as np
import pytest
from common import PRETRAINED
from corrupting import check_message, edit_tensor_entry, join_header, resealed, sha256, small_dataset, split_header
from test_download import DATA, SERVED, Server, folder_handler, names, no_proxies  # noqa: F401 (fixture)

from sfmnn.data import download as dl
from sfmnn.data.synthetic import load_dataset
from sfmnn.errors import DataFileError, InputError
from sfmnn.learn.model import load_model, save_model

SRC = Path(__file__).resolve().parents[1] / "src" / "sfmnn"

FORBIDDEN_MODULES = {"pickle", "cPickle", "_pickle", "dill", "cloudpickle", "joblib", "shelve", "marshal", "subprocess",
                     "pty", "torch", "yaml"}
FORBIDDEN_CALLS = {"eval", "exec", "compile", "__import__", "os.system", "os.popen", "os.startfile", "importlib.import_module",
                   "torch.load", "pickle.load", "pickle.loads"}
LOADERS = {"np.load", "numpy.load", "jnp.load"}  # fine only with allow_pickle=False


def _name(node) -> str:
    """'a.b.c' for a Name/Attribute chain, else ''."""
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        base = _name(node.value)
        return f"{base}.{node.attr}" if base else ""
    return ""


def unsafe(source: str, filename: str = "<src>") -> list[str]:
    """Every pickle import, code execution, shell or process call in the source, as 'file:line: what'."""
    found, alias = [], {}  # alias: local name -> what it was imported as ("o" -> "os", "system" -> "os.system")
    tree = ast.parse(source, filename)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            alias |= {a.asname: a.name for a in node.names if a.asname}
        elif isinstance(node, ast.ImportFrom) and node.module:
            alias |= {a.asname or a.name: f"{node.module}.{a.name}" for a in node.names}
    for node in ast.walk(tree):
        where = f"{filename}:{getattr(node, 'lineno', 0)}"
        if isinstance(node, ast.Import):
            found += [f"{where}: import {a.name}" for a in node.names if a.name.split(".")[0] in FORBIDDEN_MODULES]
        elif isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in FORBIDDEN_MODULES:
            found.append(f"{where}: from {node.module} import")
        elif isinstance(node, ast.Call):
            written = _name(node.func)
            head, _, rest = written.partition(".")
            name = ".".join(filter(None, (alias.get(head, head), rest)))  # through `import x as y` / `from x import y`
            keywords = {k.arg: k.value for k in node.keywords}
            if name in FORBIDDEN_CALLS or name.startswith(("os.exec", "os.spawn", "os.posix_spawn")):
                found.append(f"{where}: {name}(...)")
            if {written, name} & LOADERS and not (isinstance(keywords.get("allow_pickle"), ast.Constant)
                                        and keywords["allow_pickle"].value is False):
                found.append(f"{where}: {written} without allow_pickle=False")
            for key in ("shell", "allow_pickle"):
                if isinstance(keywords.get(key), ast.Constant) and keywords[key].value is True:
                    found.append(f"{where}: {key}=True")
    return found


def test_the_scanner_finds_each_unsafe_construct():
    bad = """
import pickle, subprocess as sp
from shelve import open
import numpy as np
eval("1"); exec("x = 1"); __import__("os")
import os
os.system("ls"); os.popen("ls"); os.execv("/bin/sh", []); torch.load("m.pt")
np.load("a.npy"); np.load("a.npy", allow_pickle=True); run("x", shell=True)
import os as o; o.popen("ls")
from os import system; system("ls")
from importlib import import_module; import_module("pickle")
"""
    found = unsafe(bad)
    for what in ("import pickle", "import subprocess", "from shelve", "eval(", "exec(", "__import__(", "os.system(",
                 "os.popen(", "os.execv(", "torch.load(", "np.load without allow_pickle=False", "allow_pickle=True",
                 "shell=True"):
        assert any(what in f for f in found), what
    for line, what in ((9, "os.popen("), (10, "os.system("), (11, "importlib.import_module(")):  # through aliases
        assert f"<src>:{line}: {what}...)" in found, (line, what, found)
    assert unsafe("import numpy as np\nnp.load('a.npy', allow_pickle=False)\nre.compile('x')\nmodel.eval\n") == []


def test_the_library_never_unpickles_evaluates_or_runs_a_shell():
    files = sorted(SRC.rglob("*.py"))
    assert len(files) > 20 and SRC / "files.py" in files and SRC / "data" / "download.py" in files
    found = [f for path in files for f in unsafe(path.read_text(encoding="utf-8"), str(path.relative_to(SRC)))]
    assert found == []


# ---- safetensors headers with unexpected dtypes or offsets ----------------------------------------------


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    folder = tmp_path_factory.mktemp("good")
    return {"dataset": small_dataset().save(folder / "dataset.safetensors"),
            "model": save_model(folder / "net1.safetensors", load_model(PRETRAINED / "net1.safetensors"))}


LOAD = {"dataset": load_dataset, "model": load_model}


def _refused(kind, path, words):
    before = sha256(path)
    with pytest.raises(DataFileError) as info:
        LOAD[kind](path)
    assert words in check_message(info.value, path)
    assert sha256(path) == before


@pytest.mark.parametrize("kind", ["dataset", "model"])
@pytest.mark.parametrize("dtype", ["O", "object", "<f4", "BF16", "F8_E4M3", "F4"])
def test_a_header_declaring_an_unknown_or_unloadable_dtype_is_refused(good, tmp_path, kind, dtype):
    # the shape is widened so that the declared bytes still match the data: the dtype alone is refused
    itemsize = {"BF16": 2, "F8_E4M3": 1, "F4": 0.5}.get(dtype)

    def retype(entry, size):
        assert entry["dtype"] in ("F32", "I32")  # 4 bytes an item
        if itemsize:
            entry["shape"][-1] = int(entry["shape"][-1] * 4 / itemsize)
        entry["dtype"] = dtype

    path = tmp_path / "odd.safetensors"
    path.write_bytes(edit_tensor_entry(good[kind].read_bytes(), retype))
    _refused(kind, path, "corrupt or truncated tensor data")


@pytest.mark.parametrize("kind, name, dtype, words", [
    ("dataset", "positions", np.complex64, "tensor 'positions' has dtype complex64, expected float32"),
    ("dataset", "positions", np.int64, "tensor 'positions' has dtype int64, expected float32"),
    ("dataset", "positions", np.uint8, "tensor 'positions' has dtype uint8, expected float32"),
    ("dataset", "length", np.uint64, "tensor 'length' has dtype uint64, expected int32"),
    ("dataset", "reached", np.uint8, "tensor 'reached' has dtype uint8, expected bool"),
    ("model", "W_v", np.float16, "tensor 'W_v' has dtype float16, expected float32"),
    ("model", "W_v", np.complex64, "tensor 'W_v' has dtype complex64, expected float32"),
    ("model", "w_Vs", np.bool_, "tensor 'w_Vs' has dtype bool, expected float32"),
])
def test_a_valid_file_with_tensors_of_an_unexpected_dtype_is_refused(good, tmp_path, kind, name, dtype, words):
    def change(tensors):
        tensors[name] = np.zeros(tensors[name].shape, dtype)

    path = tmp_path / "odd.safetensors"
    path.write_bytes(resealed(good[kind], kind, change_tensors=change))  # every digest valid
    _refused(kind, path, words)


def _offsets(change):
    def edit(blob):
        st, body = split_header(blob)
        entries = sorted((v for k, v in st.items() if k != "__metadata__"), key=lambda e: e["data_offsets"][0])
        change(entries, len(body))
        return join_header(st, body)
    return edit


OFFSET_DAMAGE = {
    "end_beyond_file": lambda e, n: e[-1].update(data_offsets=[e[-1]["data_offsets"][0], n + 8]),
    "start_beyond_file": lambda e, n: e[0].update(data_offsets=[n + 8, n + 8 + e[0]["data_offsets"][1]]),
    "start_after_end": lambda e, n: e[0].update(data_offsets=e[0]["data_offsets"][::-1]),
    "overlapping": lambda e, n: e[1].update(data_offsets=[0, e[1]["data_offsets"][1] - e[1]["data_offsets"][0]]),
    "huge": lambda e, n: e[-1].update(data_offsets=[e[-1]["data_offsets"][0], 2**64 - 1]),
    "negative": lambda e, n: e[0].update(data_offsets=[-8, e[0]["data_offsets"][1]]),
}


@pytest.mark.parametrize("kind", ["dataset", "model"])
@pytest.mark.parametrize("damage", sorted(OFFSET_DAMAGE))
def test_a_header_with_offsets_outside_the_data_is_refused(good, tmp_path, kind, damage):
    path = tmp_path / "offsets.safetensors"
    path.write_bytes(_offsets(OFFSET_DAMAGE[damage])(good[kind].read_bytes()))
    _refused(kind, path, "corrupt or truncated tensor data")


# ---- the downloader: names from outside never leave the data folder, redirects never leave the origin ---


def test_manifest_paths_stay_inside_the_data_folder(tmp_path):
    root = tmp_path.resolve()
    for path in dl.MANIFEST:
        assert not Path(path).is_absolute() and ".." not in Path(path).parts and "\\" not in path
        assert (root / path).resolve().is_relative_to(root)


@pytest.mark.parametrize("name", ["/etc/passwd", "/eth/test/biwi_eth.txt", "eth/test/../../../etc/passwd",
                                  "eth\\test\\..\\..\\x.txt", "./eth/test/biwi_eth.txt", "eth//test/biwi_eth.txt",
                                  "~/eth/test/biwi_eth.txt", "eth/test/biwi_eth.txt\x00.sh"])
def test_absolute_or_escaping_file_names_are_refused_before_any_request(tmp_path, name):
    requests = []
    with Server(lambda path: (requests.append(path), (404, {}, b""))[1]) as server:
        with pytest.raises(InputError, match="is not a file of the ETH/UCY benchmark manifest") as info:
            dl.download(tmp_path / "dest", base_url=server.url, files=[name])
    assert "\n" not in str(info.value) and requests == []
    assert not (tmp_path / "dest").exists() or names(tmp_path / "dest") == []
    with pytest.raises(InputError, match="not a file of the ETH/UCY benchmark manifest"):
        dl.verify(tmp_path, files=[name])


@pytest.mark.parametrize("location", ["file:///etc/passwd", "ftp://127.0.0.1/eth/test/biwi_eth.txt",
                                      "data:text/plain,0%201%202%203", "http://127.0.0.1:99999/x"])
def test_a_redirect_to_another_scheme_is_refused(tmp_path, location):
    """Refused by the origin check (RedirectRefused) on the redirect response, before requests follows it."""
    with Server(lambda path: (302, {"Location": location}, b"")) as server:
        with pytest.raises(dl.RedirectRefused, match=r"refused HTTP 302 redirect from .* to another host") as info:
            dl.download(tmp_path / "dest", base_url=server.url, files=SERVED[:1])
        assert len(server.requests) == 1
    assert "\n" not in str(info.value)
    assert names(tmp_path / "dest") == []


def test_a_redirect_loop_ends_with_a_download_error_and_no_file(tmp_path):
    with Server(lambda path: (302, {"Location": path}, b"")) as server:
        with pytest.raises(dl.DownloadError, match="cannot download .*redirect") as info:
            dl.download(tmp_path / "dest", base_url=server.url, files=SERVED[:1], timeout=10)
        assert 1 < len(server.requests) <= 11
    assert "\n" not in str(info.value) and names(tmp_path / "dest") == []


@pytest.mark.skipif(not DATA.is_dir(), reason=f"ETH/UCY data not found at {DATA}")
def test_a_symlink_at_a_target_is_replaced_not_written_through(tmp_path):
    """A link planted where a benchmark file goes: the download replaces the link, the file it points to
    is left alone, and a wrong checksum leaves the link alone too."""
    source, dest, outside = tmp_path / "source", tmp_path / "dest", tmp_path / "outside.txt"
    rel = SERVED[0]
    (source / rel).parent.mkdir(parents=True)
    shutil.copyfile(DATA / rel, source / rel)
    outside.write_bytes(b"precious\n")
    (dest / rel).parent.mkdir(parents=True)
    (dest / rel).symlink_to(outside)
    with Server(folder_handler(source, alter=rel)) as server:
        with pytest.raises(dl.ChecksumError):
            dl.download(dest, base_url=server.url, files=[rel])
    assert (dest / rel).is_symlink() and outside.read_bytes() == b"precious\n"
    with Server(folder_handler(source)) as server:
        assert dl.download(dest, base_url=server.url, files=[rel]).downloaded == [rel]
    assert not (dest / rel).is_symlink() and (dest / rel).read_bytes() == (source / rel).read_bytes()
    assert outside.read_bytes() == b"precious\n" and names(dest) == [rel]
