"""Getting the ETH/UCY benchmark files: a checksummed registry, a verifying download (pooch), and the data folder.

The 74 benchmark files (layout ``<scene>/<split>/<file>.txt``, the Social-LSTM / Social-GAN leave-one-out
split) are fetched from the Trajectron++ repository at a pinned commit, one raw file URL each:
``<base_url><scene>/<split>/<file>.txt``. Their sizes (bytes) and SHA-256 are in the package file
``eth_ucy_registry.txt``, in pooch's registry format. pooch fetches each missing or damaged file into a
temporary file beside it, checks its SHA-256 and only then moves it into place, so a file with the final
name is always complete and correct; a file already present with the right SHA-256 is not fetched again.

pooch is given our own downloader (requests), because pooch's own follows any redirect: ours refuses a
redirect to another scheme, host or port, stops reading past the registry size, and times out. Only
registry names are fetched, so nothing is written outside the data folder; paths never reach a shell.

The raw BIWI annotations (``raw_obsmat/``) are not in the registry and not downloaded: they come
from another repository (OpenTraj) and the benchmark does not need them.
"""

from __future__ import annotations

import functools
import hashlib
import os
import urllib.parse
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from sfmnn.errors import InputError, SfmnnError, clip
from sfmnn.version import __version__

SOURCE_REPO = "StanfordASL/Trajectron-plus-plus"
SOURCE_COMMIT = "1031c7bd1a444273af378c1ec1dcca907ba59830"  # default-branch HEAD, 2023-03-11
DEFAULT_BASE_URL = f"https://raw.githubusercontent.com/{SOURCE_REPO}/{SOURCE_COMMIT}/experiments/pedestrians/raw/"
ENV_VAR = "SFMNN_DATA_DIR"
OFFLINE_HINT = (
    "copy the ETH/UCY benchmark folder (layout <scene>/<split>/*.txt) and pass --data-dir DIR "
    f"or set {ENV_VAR}"
)
DEFAULT_TIMEOUT_S = 30.0  # per connection attempt and per read
CHUNK_BYTES = 1 << 16
MAX_REDIRECTS = 10


class DownloadError(SfmnnError):
    """A file could not be fetched (network failure, HTTP error, refused redirect)."""


class RedirectRefused(DownloadError):
    """The server redirected to another scheme, host or port."""


class ChecksumError(DownloadError):
    """A downloaded file does not have the size or SHA-256 of the manifest."""


@dataclass(frozen=True)
class Entry:
    """One benchmark file: path relative to the data folder (``<scene>/<split>/<file>.txt``), bytes, SHA-256."""

    path: str
    size: int
    sha256: str


REGISTRY_FILE = "eth_ucy_registry.txt"  # package data of sfmnn.data


def _read_registry(text: str) -> dict[str, Entry]:
    """The entries of the registry: ``<path> sha256:<hex>`` lines, each under its ``# <n> bytes`` comment line."""
    entries: dict[str, Entry] = {}
    size = None
    for number, line in enumerate(text.splitlines(), 1):
        words = line.split()
        if line.lstrip().startswith("#"):
            size = int(words[1]) if len(words) == 3 and words[1].isdigit() and words[2] == "bytes" else None
        elif words:
            if len(words) != 2 or not words[1].startswith("sha256:") or size is None:
                raise RuntimeError(f"{REGISTRY_FILE}:{number}: expected '<path> sha256:<hex>' under '# <n> bytes'")
            entries[words[0]] = Entry(words[0], size, words[1].removeprefix("sha256:"))
            size = None
    return entries


MANIFEST: dict[str, Entry] = _read_registry(resources.files(__package__).joinpath(REGISTRY_FILE).read_text("utf-8"))
TOTAL_BYTES = sum(e.size for e in MANIFEST.values())


@dataclass
class DownloadResult:
    """What ``download`` did, as manifest paths."""

    folder: Path
    downloaded: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)  # already present with the right checksum
    bytes_downloaded: int = 0


def resolve_data_dir(explicit: str | os.PathLike | None, *, must_exist: bool = True) -> Path:
    """The data folder: ``explicit`` (from --data-dir) if given, else $SFMNN_DATA_DIR, else InputError.

    must_exist: also raise InputError, naming where the folder came from, if it is not an existing folder.
    """
    if explicit is not None and str(explicit) != "":
        folder, origin = Path(explicit).expanduser(), "--data-dir"
    elif os.environ.get(ENV_VAR):
        folder, origin = Path(os.environ[ENV_VAR]).expanduser(), f"${ENV_VAR}"
    else:
        raise InputError(
            f"no ETH/UCY data folder given: pass --data-dir DIR or set {ENV_VAR} "
            "(to fetch the files: sfmnn data download eth-ucy DIR)"
        )
    if must_exist and not folder.is_dir():
        what = "is not a folder" if folder.exists() else "not found"
        raise InputError(
            f"ETH/UCY data folder {folder} (from {origin}) {what}; "
            "fetch it with sfmnn data download eth-ucy DIR, or " + OFFLINE_HINT
        )
    return folder


def select(files: Iterable[str] | None = None) -> list[Entry]:
    """Manifest entries for ``files`` (manifest paths such as ``eth/test/biwi_eth.txt``); all if None."""
    if files is None:
        return list(MANIFEST.values())
    if isinstance(files, str):
        files = [files]
    chosen: dict[str, Entry] = {}
    for name in files:
        key = str(name).replace("\\", "/")
        if key not in MANIFEST:
            raise InputError(f"{name!r} is not a file of the ETH/UCY benchmark manifest (<scene>/<split>/<file>.txt)")
        chosen[key] = MANIFEST[key]
    return list(chosen.values())


def file_digest(path: Path) -> tuple[int, str]:
    """(size in bytes, SHA-256 hex) of a file, read in chunks."""
    h, size = hashlib.sha256(), 0
    with open(path, "rb") as f:
        while chunk := f.read(CHUNK_BYTES):
            h.update(chunk)
            size += len(chunk)
    return size, h.hexdigest()


def _problem(folder: Path, entry: Entry) -> str | None:
    path = folder / entry.path
    if not path.exists():
        return f"{entry.path}: missing"
    if not path.is_file():
        return f"{entry.path}: not a regular file"
    try:
        size, sha = file_digest(path)
    except OSError as exc:
        return f"{entry.path}: cannot read ({exc.strerror})"
    if size != entry.size:
        return f"{entry.path}: {size} bytes, expected {entry.size}"
    if sha != entry.sha256:
        return f"{entry.path}: SHA-256 {sha[:16]}... does not match the manifest ({entry.sha256[:16]}...)"
    return None


def verify(folder: str | os.PathLike, files: Iterable[str] | None = None) -> list[str]:
    """Check a data folder against the manifest; returns one line per problem (empty: all good).

    Reports missing, unreadable, wrong-size and wrong-checksum files. When checking the whole manifest
    (``files`` None) it also reports extra ``*.txt`` files in the ``<scene>/<split>/`` folders, because
    the reader pools every ``*.txt`` there. Other files (``raw_obsmat/``, ``SOURCE.md``) are ignored.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return [f"{folder}: folder not found"]
    problems = [p for entry in select(files) if (p := _problem(folder, entry)) is not None]
    if files is None:
        split_dirs = sorted({str(Path(e.path).parent.as_posix()) for e in MANIFEST.values()})
        for rel in split_dirs:
            for extra in sorted((folder / rel).glob("*.txt")):
                key = f"{rel}/{extra.name}"
                if key not in MANIFEST:
                    problems.append(f"{key}: not in the manifest (the reader would pool it with the benchmark files)")
    return problems


def _origin(url: str) -> tuple[str, str, int]:
    parts = urllib.parse.urlsplit(url)
    scheme = parts.scheme.lower()
    try:
        port = parts.port
    except ValueError:
        port = -1
    if port is None:
        port = {"http": 80, "https": 443}.get(scheme, -1)
    return scheme, (parts.hostname or "").lower(), port


def _check_base_url(base_url: str) -> str:
    scheme, host, port = _origin(base_url)
    if scheme not in ("http", "https") or not host or port <= 0:
        raise InputError(f"base URL must be an http:// or https:// URL with a host and valid port, got {base_url!r}")
    parts = urllib.parse.urlsplit(base_url)
    if parts.query or parts.fragment:
        raise InputError(f"base URL must not have a query or fragment, got {base_url!r}")
    return base_url if base_url.endswith("/") else base_url + "/"


def _why(exc: BaseException) -> str:
    """A requests failure in a few words: the innermost OS error, 'timed out', or the error's own text."""
    import requests
    import urllib3

    if isinstance(exc, requests.TooManyRedirects):
        return f"more than {MAX_REDIRECTS} redirects"
    chain, todo = [], [exc]  # the exception, its causes and the exceptions it wraps (urllib3's)
    while todo and len(chain) < 20:
        e = todo.pop(0)
        if isinstance(e, BaseException) and all(e is not c for c in chain):
            chain.append(e)
            todo += [e.__cause__, e.__context__, getattr(e, "reason", None), *e.args[:1]]
    for e in reversed(chain):
        if isinstance(e, OSError) and isinstance(e.strerror, str) and e.strerror:
            return e.strerror  # "Connection refused", "Name or service not known", ...
    if any(isinstance(e, (TimeoutError, requests.Timeout, urllib3.exceptions.ReadTimeoutError)) for e in chain):
        return "timed out"
    if isinstance(exc, requests.exceptions.ChunkedEncodingError):
        return "the connection closed before the end of the file"
    return clip(" ".join(str(exc).split()), 120)


def _cannot(url: str, what: str) -> DownloadError:
    return DownloadError(f"cannot download {url} ({what}); if offline, " + OFFLINE_HINT)


class _Downloader:
    """A pooch downloader: GET with requests, redirects only within the base URL's origin, at most the registry size."""

    def __init__(self, base_url: str, timeout: float):
        import requests

        self.origin, self.timeout = _origin(base_url), timeout
        self.session = requests.Session()  # proxies from the environment, as before
        self.session.max_redirects = MAX_REDIRECTS
        self.session.headers.update({"User-Agent": f"sfmnn/{__version__}", "Accept-Encoding": "identity"})
        self.session.hooks["response"].append(self._refuse_other_origins)

    def _refuse_other_origins(self, response, **kwargs):
        # called on every response, redirects included, before requests follows the redirect
        if response.is_redirect:
            target = urllib.parse.urljoin(response.url, response.headers["location"])
            if _origin(target) != self.origin:
                response.close()
                scheme, host, port = self.origin
                raise RedirectRefused(
                    f"refused HTTP {response.status_code} redirect from {response.url} to another host ({target}; "
                    f"only {scheme}://{host}:{port} is allowed); " + OFFLINE_HINT
                )
        return response

    def __call__(self, entry: Entry, url: str, output_file: str, pooch_instance=None) -> None:
        """Stream ``url`` into ``output_file`` (pooch's temporary file); its SHA-256 is pooch's to check."""
        import requests

        size = 0
        try:
            with self.session.get(url, stream=True, timeout=self.timeout) as response:
                if response.status_code != 200:
                    raise _cannot(url, f"HTTP {response.status_code} {response.reason}")
                with open(output_file, "wb") as out:
                    for chunk in response.iter_content(CHUNK_BYTES):
                        size += len(chunk)
                        if size > entry.size:
                            break  # more bytes than the registry says: stop reading, reported below
                        out.write(chunk)
                    out.flush()
                    os.fsync(out.fileno())
        except requests.RequestException as exc:
            raise _cannot(url, _why(exc)) from None
        if size != entry.size:
            got = f"more than {entry.size}" if size > entry.size else f"{size}"
            raise ChecksumError(f"{entry.path}: downloaded {got} bytes, expected {entry.size} (from {url}); nothing was kept")


def _action(path: str, action: str, pooch_instance) -> str:
    """pooch processor: what fetch did ('download', 'update': fetched; 'fetch': already there and verified)."""
    return action


def download(
    folder: str | os.PathLike,
    base_url: str = DEFAULT_BASE_URL,
    files: Iterable[str] | None = None,
    timeout: float = DEFAULT_TIMEOUT_S,
    on_file: Callable[[str, str], None] | None = None,
) -> DownloadResult:
    """Fetch the benchmark files into ``folder`` (``<folder>/<scene>/<split>/<file>.txt``), verified.

    base_url: where ``<scene>/<split>/<file>.txt`` are served (default: Trajectron++ at the pinned commit).
    files: manifest paths to fetch (default: all 74). Files already present with the right SHA-256 are
    skipped, so a second run fetches nothing and an interrupted run resumes. pooch streams each file into
    a temporary file beside it, checks it, then moves it into place; a file that fails the check is deleted
    (only the temporary file; an existing file of that name is left alone).
    timeout: seconds per connection attempt and per read. on_file(path, "skipped" | "downloaded"): progress.
    Raises DownloadError (network, HTTP, RedirectRefused, ChecksumError) or InputError (bad arguments,
    folder not writable, something other than a file in the way), each with a one-line message.
    """
    base_url = _check_base_url(base_url)
    if not (isinstance(timeout, (int, float)) and timeout > 0):
        raise InputError(f"timeout must be a positive number of seconds, got {timeout!r}")
    entries = select(files)
    folder = Path(folder).expanduser()
    if folder.exists() and not folder.is_dir():
        raise InputError(f"cannot download into {folder}: it is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the folder {folder}: {exc.strerror}") from None
    if not os.access(folder, os.W_OK):
        raise InputError(f"cannot write into {folder}: permission denied")

    import pooch

    pup = pooch.create(path=folder, base_url=base_url)  # retry_if_failed=0: a failure is reported at once
    with resources.files(__package__).joinpath(REGISTRY_FILE).open("r", encoding="utf-8") as f:
        pup.load_registry(f)
    get = _Downloader(base_url, timeout)
    result = DownloadResult(folder=folder)
    logger = pooch.get_logger()
    level = logger.level
    logger.setLevel("WARNING")  # pooch logs every file to stderr at INFO; on_file reports progress instead
    try:
        for entry in entries:
            target = folder / entry.path
            if target.exists() and not target.is_file():  # pooch would hash it (a FIFO blocks) or move into it
                raise InputError(f"cannot write {target}: not a regular file")
            url = pup.get_url(entry.path)
            try:
                action = pup.fetch(entry.path, processor=_action, downloader=functools.partial(get, entry))
            except ValueError:  # pooch: the SHA-256 of the download is not the registry's (the file is deleted)
                raise ChecksumError(
                    f"{entry.path}: SHA-256 of the download does not match the manifest ({entry.sha256[:16]}...) "
                    f"(from {url}); nothing was kept"
                ) from None
            except OSError as exc:
                raise InputError(f"cannot write {target}: {exc.strerror or exc}") from None
            if action == "fetch":
                result.skipped.append(entry.path)
            else:
                result.downloaded.append(entry.path)
                result.bytes_downloaded += entry.size
            if on_file:
                on_file(entry.path, "skipped" if action == "fetch" else "downloaded")
    finally:
        get.session.close()
        logger.setLevel(level)
    return result
