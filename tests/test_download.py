"""ETH/UCY downloader against local HTTP servers on 127.0.0.1 (never the internet); the registry (manifest) vs
pooch and the local copy."""

import fnmatch
import hashlib
import http.server
import shutil
import socket
import threading
import time
import tomllib
import urllib.parse
from pathlib import Path

import pooch
import pytest

from sfmnn.data import download as dl
from sfmnn.data import eth_ucy
from sfmnn.errors import InputError, SfmnnError

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "eth_ucy"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"ETH/UCY data not found at {DATA}")

# A few real files, small ones first; two share content (same name in two scene folders).
SERVED = ["eth/val/uni_examples_val.txt", "hotel/val/uni_examples_val.txt", "eth/val/crowds_zara01_val.txt"]


@pytest.fixture(autouse=True)
def no_proxies(monkeypatch):
    """Requests to 127.0.0.1 must not go through a proxy configured in the environment."""
    for name in ("http_proxy", "https_proxy", "all_proxy", "HTTP_PROXY", "HTTPS_PROXY", "ALL_PROXY"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("no_proxy", "*")


class Server:
    """A threaded http.server on 127.0.0.1 (ephemeral port); ``handler(path) -> (status, headers, body)``."""

    def __init__(self, handler, host="127.0.0.1"):
        outer = self
        self.requests: list[str] = []

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self):
                outer.requests.append(self.path)
                status, headers, body = handler(self.path)
                self.send_response(status)
                for key, value in headers.items():
                    self.send_header(key, value)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args):
                pass

        class Quiet(http.server.ThreadingHTTPServer):
            def handle_error(self, request, client_address):
                pass  # e.g. the client hanging up early on purpose

        self.httpd = Quiet((host, 0), Handler)
        self.port = self.httpd.server_address[1]
        self.url = f"http://{host}:{self.port}/"
        self.thread = threading.Thread(target=self.httpd.serve_forever, args=(0.05,), daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.httpd.shutdown()
        self.httpd.server_close()
        self.thread.join(5)


def folder_handler(root: Path, alter: str | None = None):
    """Serve files under root at /<rel path>; ``alter``: a rel path whose bytes get one byte changed."""

    def handler(path):
        rel = urllib.parse.unquote(urllib.parse.urlsplit(path).path).lstrip("/")
        file = root / rel
        if ".." in Path(rel).parts or not file.is_file():
            return 404, {}, b"not found"
        body = file.read_bytes()
        if rel == alter:
            body = body[:100] + (b"9" if body[100:101] != b"9" else b"8") + body[101:]
        return 200, {"Content-Type": "text/plain"}, body

    return handler


def serve_folder(root: Path, alter: str | None = None) -> Server:
    return Server(folder_handler(root, alter))


class StallingServer:
    """A socket on 127.0.0.1 that answers one request with 200, Content-Length ``size`` and only ``sent`` bytes,
    then either keeps the connection open without sending more (``hang_up=False``) or closes it."""

    def __init__(self, size: int, sent: int, hang_up: bool):
        self.listener = socket.socket()
        self.listener.bind(("127.0.0.1", 0))
        self.listener.listen(1)
        self.url = f"http://127.0.0.1:{self.listener.getsockname()[1]}/"
        self.head = f"HTTP/1.1 200 OK\r\nContent-Length: {size}\r\nContent-Type: text/plain\r\n\r\n".encode()
        self.sent, self.hang_up, self.done = sent, hang_up, threading.Event()
        self.thread = threading.Thread(target=self.serve, daemon=True)

    def serve(self):
        try:
            conn, _ = self.listener.accept()
        except OSError:
            return
        with conn:
            conn.recv(65536)
            conn.sendall(self.head + b"0" * self.sent)
            if not self.hang_up:
                self.done.wait(10)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.done.set()
        self.listener.close()
        self.thread.join(5)


@pytest.fixture
def source(tmp_path):
    """A copy of a few real benchmark files in the layout, as a served folder."""
    if not DATA.is_dir():
        pytest.skip(f"ETH/UCY data not found at {DATA}")
    root = tmp_path / "source"
    for rel in SERVED:
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(DATA / rel, root / rel)
    return root


def names(folder: Path) -> list[str]:
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())


def test_download_writes_verified_byte_identical_files_and_a_second_run_fetches_nothing(source, tmp_path):
    dest = tmp_path / "dest"
    seen = []
    with serve_folder(source) as server:
        result = dl.download(
            dest, base_url=server.url, files=SERVED, timeout=10, on_file=lambda path, status: seen.append((path, status))
        )
        assert result.downloaded == SERVED and result.skipped == []
        assert result.bytes_downloaded == sum(dl.MANIFEST[p].size for p in SERVED)
        assert seen == [(p, "downloaded") for p in SERVED]
        assert names(dest) == sorted(SERVED)  # no temporary files left
        for rel in SERVED:
            assert (dest / rel).read_bytes() == (source / rel).read_bytes()
        assert dl.verify(dest, files=SERVED) == []
        assert len(eth_ucy.read_benchmark(dest / SERVED[0]).frame) == 481

        before = {rel: (dest / rel).stat().st_mtime_ns for rel in SERVED}
        n_requests = len(server.requests)
        again = dl.download(dest, base_url=server.url.rstrip("/"), files=SERVED, timeout=10)
        assert again.downloaded == [] and again.skipped == SERVED and again.bytes_downloaded == 0
        assert len(server.requests) == n_requests  # not even a request
        assert {rel: (dest / rel).stat().st_mtime_ns for rel in SERVED} == before


def test_download_replaces_a_damaged_file_and_resumes(source, tmp_path):
    dest = tmp_path / "dest"
    (dest / SERVED[0]).parent.mkdir(parents=True)
    (dest / SERVED[0]).write_bytes(b"0\t1\t2.0\t3.0\n")  # wrong content under the final name
    (dest / SERVED[1]).parent.mkdir(parents=True)
    shutil.copyfile(source / SERVED[1], dest / SERVED[1])  # already good
    with serve_folder(source) as server:
        result = dl.download(dest, base_url=server.url, files=SERVED)
    assert result.downloaded == [SERVED[0], SERVED[2]] and result.skipped == [SERVED[1]]
    assert dl.verify(dest, files=SERVED) == []


def test_altered_bytes_raise_a_checksum_error_naming_the_file_and_keep_nothing(source, tmp_path):
    dest = tmp_path / "dest"
    good, bad = SERVED[0], SERVED[2]
    (dest / good).parent.mkdir(parents=True)
    shutil.copyfile(source / good, dest / good)
    good_stat = (dest / good).stat()
    with serve_folder(source, alter=bad) as server:
        with pytest.raises(dl.ChecksumError, match=r"eth/val/crowds_zara01_val\.txt: SHA-256") as info:
            dl.download(dest, base_url=server.url, files=[good, bad])
    assert "\n" not in str(info.value)
    assert isinstance(info.value, SfmnnError)
    assert names(dest) == [good]  # neither the bad file nor its temporary file
    assert (dest / good).stat().st_mtime_ns == good_stat.st_mtime_ns
    assert (dest / good).read_bytes() == (source / good).read_bytes()


def test_a_wrong_size_is_a_checksum_error_and_an_existing_file_is_left_alone(tmp_path):
    rel = SERVED[0]
    dest = tmp_path / "dest"
    (dest / rel).parent.mkdir(parents=True)
    (dest / rel).write_bytes(b"old")
    body = b"0.0\t1.0\t2.0\t3.0\n" * 5
    with Server(lambda path: (200, {}, body)) as server:
        with pytest.raises(dl.ChecksumError, match=rf"{rel}: downloaded {len(body)} bytes, expected"):
            dl.download(dest, base_url=server.url, files=[rel])
    with Server(lambda path: (200, {}, b"x" * (dl.MANIFEST[rel].size + 10))) as server:
        with pytest.raises(dl.ChecksumError, match=r"more than"):
            dl.download(dest, base_url=server.url, files=[rel])
    assert names(dest) == [rel] and (dest / rel).read_bytes() == b"old"


@pytest.mark.parametrize("host", ["localhost", "127.0.0.1"])
def test_a_redirect_to_another_host_or_port_is_refused(source, tmp_path, host):
    dest = tmp_path / "dest"
    with serve_folder(source) as other:
        elsewhere = f"http://{host}:{other.port}"  # same machine, but another origin (host name and/or port)
        with Server(lambda path: (302, {"Location": elsewhere + path}, b"")) as server:
            with pytest.raises(dl.RedirectRefused, match="refused HTTP 302 redirect .* to another host") as info:
                dl.download(dest, base_url=server.url, files=SERVED[:1])
        assert other.requests == []  # the redirect target was never contacted
    assert isinstance(info.value, SfmnnError)
    assert "\n" not in str(info.value) and "--data-dir" in str(info.value)
    assert names(dest) == []


def test_a_redirect_to_https_on_the_same_host_is_refused(tmp_path):
    with Server(lambda path: (301, {"Location": "https://127.0.0.1" + path}, b"")) as server:
        with pytest.raises(dl.RedirectRefused):
            dl.download(tmp_path, base_url=server.url, files=SERVED[:1])


def test_a_redirect_within_the_same_origin_is_followed(source, tmp_path):
    files = folder_handler(source)

    def handler(path):
        if path.startswith("/old/"):
            return 307, {"Location": "/" + path[len("/old/"):]}, b""  # relative: same origin
        return files(path)

    with Server(handler) as server:
        result = dl.download(tmp_path, base_url=server.url + "old/", files=SERVED[:1])
        assert server.requests == [f"/old/{SERVED[0]}", f"/{SERVED[0]}"]
    assert result.downloaded == SERVED[:1] and dl.verify(tmp_path, files=SERVED[:1]) == []


def test_an_unreachable_server_gives_the_offline_message(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again when the block ends: nothing listens there
    with pytest.raises(dl.DownloadError) as info:
        dl.download(tmp_path / "dest", base_url=f"http://127.0.0.1:{port}/", files=SERVED[:1], timeout=5)
    message = str(info.value)
    assert "\n" not in message
    assert f"cannot download http://127.0.0.1:{port}/{SERVED[0]}" in message
    assert "timed out" not in message and "object at 0x" not in message  # the OS's reason, not urllib3's wrappers
    assert "copy the ETH/UCY benchmark folder (layout <scene>/<split>/*.txt)" in message
    assert "--data-dir DIR" in message and "SFMNN_DATA_DIR" in message
    assert names(tmp_path / "dest") == []


def test_http_errors_and_timeouts_give_the_offline_message(tmp_path):
    with Server(lambda path: (404, {}, b"no")) as server:
        with pytest.raises(dl.DownloadError, match=r"HTTP 404 .*--data-dir DIR"):
            dl.download(tmp_path / "dest", base_url=server.url, files=SERVED[:1])
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(1)  # accepts connections but never answers
    try:
        port = listener.getsockname()[1]
        with pytest.raises(dl.DownloadError, match=r"timed out.*SFMNN_DATA_DIR"):
            dl.download(tmp_path / "dest", base_url=f"http://127.0.0.1:{port}/", files=SERVED[:1], timeout=0.5)
    finally:
        listener.close()
    assert names(tmp_path / "dest") == []


@pytest.mark.parametrize("hang_up", [False, True], ids=["stalls", "hangs_up"])
def test_a_server_that_stalls_or_hangs_up_mid_file_gives_a_one_line_error_and_keeps_nothing(tmp_path, hang_up):
    rel = SERVED[2]
    dest = tmp_path / "dest"
    with StallingServer(dl.MANIFEST[rel].size, 1000, hang_up) as server:
        start = time.monotonic()
        with pytest.raises(dl.DownloadError, match=rf"cannot download {server.url}{rel} \(.+\); if offline") as info:
            dl.download(dest, base_url=server.url, files=[rel], timeout=0.5)
    assert time.monotonic() - start < 5
    assert ("timed out" in str(info.value)) != hang_up
    assert "\n" not in str(info.value) and "urllib3" not in str(info.value) and "object at 0x" not in str(info.value)
    assert names(dest) == []  # not even the temporary file


def test_something_other_than_a_file_at_a_target_is_refused_and_left_alone(tmp_path):
    rel = SERVED[0]
    (tmp_path / rel).mkdir(parents=True)
    (tmp_path / rel / "mine").write_text("keep")
    requests = []
    with Server(lambda path: (requests.append(path), (404, {}, b""))[1]) as server:
        with pytest.raises(InputError, match=rf"cannot write .*{rel}: not a regular file") as info:
            dl.download(tmp_path, base_url=server.url, files=[rel])
    assert "\n" not in str(info.value) and requests == []
    assert names(tmp_path) == [f"{rel}/mine"] and (tmp_path / rel / "mine").read_text() == "keep"


def test_pooch_prints_nothing_and_its_log_level_is_restored(source, tmp_path, capfd):
    level = pooch.get_logger().level
    with serve_folder(source) as server:
        dl.download(tmp_path / "dest", base_url=server.url, files=SERVED)
        dl.download(tmp_path / "dest", base_url=server.url, files=SERVED)
    assert capfd.readouterr() == ("", "")
    assert pooch.get_logger().level == level


BAD_BASE_URLS = ["file:///etc/", "ftp://127.0.0.1/", "127.0.0.1:8000/", "http:///x/", "http://h/?q=1", "http://h:port/"]


@pytest.mark.parametrize("base_url", BAD_BASE_URLS)
def test_bad_base_urls_are_refused(tmp_path, base_url):
    with pytest.raises(InputError, match="base URL"):
        dl.download(tmp_path, base_url=base_url, files=SERVED[:1])


def test_only_manifest_files_can_be_requested(tmp_path):
    for bad in ["../../etc/passwd", "eth/test/other.txt", "raw_obsmat/seq_eth/obsmat.txt"]:
        with pytest.raises(InputError, match="not a file of the ETH/UCY benchmark manifest"):
            dl.download(tmp_path, base_url="http://127.0.0.1:9/", files=[bad])
    file = tmp_path / "file"
    file.write_text("x")
    with pytest.raises(InputError, match="not a folder"):
        dl.download(file, base_url="http://127.0.0.1:9/", files=SERVED[:1])


def test_resolve_data_dir_prefers_the_explicit_folder_then_the_environment(tmp_path, monkeypatch):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    monkeypatch.setenv("SFMNN_DATA_DIR", str(b))
    assert dl.resolve_data_dir(str(a)) == a
    assert dl.resolve_data_dir(None) == b
    monkeypatch.setenv("SFMNN_DATA_DIR", str(tmp_path / "missing"))
    with pytest.raises(InputError, match=r"missing \(from \$SFMNN_DATA_DIR\) not found"):
        dl.resolve_data_dir(None)
    assert dl.resolve_data_dir(None, must_exist=False) == tmp_path / "missing"
    monkeypatch.delenv("SFMNN_DATA_DIR")
    with pytest.raises(InputError, match=r"pass --data-dir DIR or set SFMNN_DATA_DIR") as info:
        dl.resolve_data_dir(None)
    assert "\n" not in str(info.value)
    monkeypatch.setenv("SFMNN_DATA_DIR", "")
    with pytest.raises(InputError, match="--data-dir DIR or set SFMNN_DATA_DIR"):
        dl.resolve_data_dir("")


def test_verify_reports_missing_changed_and_extra_files(tmp_path):
    problems = dl.verify(tmp_path / "nope")
    assert problems == [f"{tmp_path / 'nope'}: folder not found"]
    problems = dl.verify(tmp_path)
    assert len(problems) == len(dl.MANIFEST) and all(p.endswith(": missing") for p in problems)
    rel = SERVED[0]
    (tmp_path / rel).parent.mkdir(parents=True)
    (tmp_path / rel).write_bytes(b"x" * dl.MANIFEST[rel].size)
    (tmp_path / "eth" / "val" / "mine.txt").write_text("0 1 2 3\n")
    problems = dl.verify(tmp_path)
    assert f"{rel}: SHA-256" in "\n".join(problems)
    assert any(p.startswith("eth/val/mine.txt: not in the manifest") for p in problems)
    assert dl.verify(tmp_path, files=[SERVED[1]]) == [f"{SERVED[1]}: missing"]


def test_manifest_covers_the_benchmark_layout():
    assert len(dl.MANIFEST) == 74 and dl.TOTAL_BYTES == 13_955_485
    for path, entry in dl.MANIFEST.items():
        scene, split, name = path.split("/")
        assert scene in eth_ucy.SCENES and split in eth_ucy.SPLITS and name.endswith(".txt")
        assert entry.path == path and entry.size > 0 and len(entry.sha256) == 64
        assert int(entry.sha256, 16) >= 0
    tests = sorted(p for p in dl.MANIFEST if "/test/" in p)
    assert tests == [
        "eth/test/biwi_eth.txt", "hotel/test/biwi_hotel.txt", "univ/test/students001.txt",
        "univ/test/students003.txt", "zara1/test/crowds_zara01.txt", "zara2/test/crowds_zara02.txt",
    ]
    assert dl.DEFAULT_BASE_URL == (
        f"https://raw.githubusercontent.com/StanfordASL/Trajectron-plus-plus/{dl.SOURCE_COMMIT}/experiments/pedestrians/raw/"
    )


def test_the_registry_file_is_pooch_format_and_is_the_manifest(tmp_path):
    registry = pooch.create(path=tmp_path, base_url="http://127.0.0.1:9/")
    with (Path(dl.__file__).parent / dl.REGISTRY_FILE).open(encoding="utf-8") as f:
        registry.load_registry(f)
    assert registry.registry == {path: f"sha256:{e.sha256}" for path, e in dl.MANIFEST.items()}
    assert registry.urls == {}  # every file from the base URL
    assert list(tmp_path.iterdir()) == []


def test_the_registry_file_is_shipped_as_package_data():
    pyproject = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text(encoding="utf-8"))
    patterns = pyproject["tool"]["setuptools"]["package-data"]["sfmnn"]
    assert any(fnmatch.fnmatch(f"data/{dl.REGISTRY_FILE}", pattern) for pattern in patterns)


@pytest.mark.parametrize("text", ["eth/test/a.txt sha256:00\n", "# 12 bytes\neth/test/a.txt 00\n",
                                  "# 12 bytes\n\n# comment\neth/test/a.txt sha256:00\n",
                                  "# 12 bytes\neth/test/a.txt sha256:00 http://elsewhere/\n"])
def test_a_registry_entry_without_its_size_or_sha256_is_a_packaging_error(text):
    with pytest.raises(RuntimeError, match=rf"{dl.REGISTRY_FILE}:\d+: expected"):
        dl._read_registry(text)
    assert dl._read_registry("# 12 bytes\neth/test/a.txt sha256:00\n\n") == {"eth/test/a.txt": dl.Entry("eth/test/a.txt", 12, "00")}


@needs_data
def test_manifest_matches_the_local_copy():
    local = sorted(p.relative_to(DATA).as_posix() for p in DATA.glob("*/*/*.txt") if p.parts[-3] != "raw_obsmat")
    assert local == sorted(dl.MANIFEST)
    for path, entry in dl.MANIFEST.items():
        body = (DATA / path).read_bytes()
        assert len(body) == entry.size, path
        assert hashlib.sha256(body).hexdigest() == entry.sha256, path
    assert dl.verify(DATA) == []
