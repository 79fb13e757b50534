"""The motion files the sequences use: where they live, where they come from, how to fetch them.

The data directory is, in order: an explicit path, ``$MCMR_DATA_DIR``, ``./data``. Files are
never part of the repository; ``mcmr data fetch`` fills the directory from the pinned upstream
copies (GitHub ``una-dinosauria/cmu-mocap``) or from a local folder (``--from DIR``).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import urllib.error
import urllib.request
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from mcmr.core.errors import ConfigError, DataError
from mcmr.io.atomic import atomic_write_all

DATA_ENV = "MCMR_DATA_DIR"
DEFAULT_DATA_DIR = "data"
_UPSTREAM = "https://raw.githubusercontent.com/una-dinosauria/cmu-mocap"
_CMU = "http://mocap.cs.cmu.edu/subjects"  # CMU's own site: SS/SS.asf, SS/SS_TT.amc


@dataclass(frozen=True)
class DataFile:
    """One pinned data file.

    Attributes:
        path: path inside the data directory.
        url: pinned upstream URL (a fixed commit).
        size: exact size in bytes.
        sha256: the pinned SHA-256 (shared SHA256SUMS: upstream's where it was verified, else
            the reference copy's); a mismatch is an error and nothing is installed.
        excerpt: for a file cut from a longer upstream one: (the upstream file's size in bytes,
            the lines kept from its start, the frame count written into its ``Frames:`` line);
            the cut file is what ``size`` and ``sha256`` pin.
    """

    path: str
    url: str
    size: int
    sha256: str
    excerpt: tuple[int, int, int] | None = None


MANIFEST: tuple[DataFile, ...] = (
    DataFile(
        "cmu_cgspeed_mb2010/18_01.bvh",
        f"{_UPSTREAM}/09a07f54f3bbb58797325f009282d0b2048a2871/data/018/18_01.bvh",
        233521,
        sha256="08a783b18cb63314cefe5ea1d953377d0f02de718de4148067a8febd756bdabf",
    ),
    DataFile(
        "cmu_cgspeed_mb2010/19_01.bvh",
        f"{_UPSTREAM}/62ac0fb0ec43cff2bf66426928f4fa6682d4bbdc/019/19_01.bvh",
        230982,
        sha256="24770906878edfc86d17417360fa9e22edbf2aa1bc926f19dde1848f0c130304",
    ),
    DataFile(
        "cmu_cgspeed_mb2010/20_11.bvh",
        f"{_UPSTREAM}/e0cd4c298d3288de769bd4859787edc444a2ec31/20/20_11.bvh",
        179480,
        sha256="61f2179bdca4f8114acdb1965f6eca872161734157aa805c81dd95d9edc13d51",
    ),
    DataFile(
        "cmu_cgspeed_mb2010/21_11.bvh",
        f"{_UPSTREAM}/62ac0fb0ec43cff2bf66426928f4fa6682d4bbdc/021/21_11.bvh",
        177897,
        sha256="99afb552558aff124574f4b1193b5e155883b05370b5fde67e5e57a0ccd00c16",
    ),
    DataFile(
        "cmu_cgspeed_mb2010/22_20.bvh",
        f"{_UPSTREAM}/1eb6cbdd0db2ae3f8ae76c8f39c9282b90ebe635/cmuconvert-mb2-20-29/22/22_20.bvh",
        291274,
        sha256="e24e2c1a41e6de5d26b8febe0ab723ed60a923e4b43233df9f290b9691a1bfeb",
    ),
    DataFile(
        "cmu_cgspeed_mb2010/23_20.bvh",
        f"{_UPSTREAM}/62ac0fb0ec43cff2bf66426928f4fa6682d4bbdc/023/23_20.bvh",
        292512,
        sha256="02da200426abaf04243fa052e772476eeabaa3e44341afddb48aac02af50a125",
    ),
    # CMU's original ASF/AMC files (byte-identical to the copies in SOURCES.md): hash enforced.
    DataFile(
        "cmu_asf_amc/20.asf",
        f"{_CMU}/20/20.asf",
        7260,
        sha256="1b85e296d50b0c1bbc87b154486ea5192ec4d99748e7bd9e9fb0419a0be8214b",
    ),
    DataFile(
        "cmu_asf_amc/20_11.amc",
        f"{_CMU}/20/20_11.amc",
        185421,
        sha256="b7aa8cf0f11ccd11f04039e6d522af44cd1f4cb114916d8ad9572bddf71cfc04",
    ),
    DataFile(
        "cmu_asf_amc/60.asf",
        f"{_CMU}/60/60.asf",
        7274,
        sha256="bf20990ec1b9ed0adcb8227f3ebc2f502d0955cbf7499623a07d099d7b104c6c",
    ),
    DataFile(
        "cmu_asf_amc/60_01.amc",
        f"{_CMU}/60/60_01.amc",
        1787621,
        sha256="d06e823aeb985cfa9382ac54c09a0ed4cd716e34e68a90f535065974dfc7201f",
    ),
    # The salsa couple (CMU 60_01 + 61_01): their first 420 motion rows (shared SOURCES.md 7).
    DataFile(
        "cmu_cgspeed_mb2010/60_01_excerpt.bvh",
        f"{_UPSTREAM}/5d98bb6b62b4735d89ff5f53e96899de2b92d8b4/data/060/60_01.bvh",
        321383,
        sha256="4a9418c3f26ee49e46e63aab1d8a8c4e074e975447bd671c6eecde00294151cd",
        excerpt=(1708036, 608, 421),
    ),
    DataFile(
        "cmu_cgspeed_mb2010/61_01_excerpt.bvh",
        f"{_UPSTREAM}/f50fdd380214418ff240056a728a34adaf7bd1b0/61/61_01.bvh",
        321269,
        sha256="e6c28b0593d2baa77fb7ef86266949caf141fc759744504907a3126370c7eecd",
        excerpt=(1708520, 608, 421),
    ),
)


def cut_excerpt(data: bytes, lines: int, frames: int) -> bytes:
    """The first ``lines`` lines of a BVH file, byte for byte (any line endings), with its
    ``Frames:`` line saying ``frames``."""
    kept = data.splitlines(keepends=True)[:lines]
    for i, ln in enumerate(kept):
        if ln.lstrip().startswith(b"Frames:"):
            end = ln[len(ln.rstrip(b"\r\n")) :]
            kept[i] = b"Frames: %d" % frames + end
            break
    return b"".join(kept)


def resolve_data_dir(explicit: str | os.PathLike | None = None) -> Path:
    """The data directory: ``explicit``, else ``$MCMR_DATA_DIR``, else ``./data``."""
    if explicit not in (None, ""):
        return Path(explicit).expanduser()
    return Path(os.environ.get(DATA_ENV) or DEFAULT_DATA_DIR).expanduser()


def locate(relpath: str, data_dir: str | os.PathLike | None = None, key: str = "file") -> Path:
    """Absolute path of a data file; a missing file is a :class:`DataError` saying how to fetch.

    A relative path is looked up in the data directory and may not leave it (no ``..``); an
    absolute path is used as it is: the user typed it (``key`` names the config key in errors).
    """
    if Path(relpath).is_absolute():
        p = Path(relpath)
        if not p.is_file():
            raise DataError(f"{key}: data file {relpath!r} not found (an absolute path)")
        return p
    if ".." in Path(relpath).parts:
        raise ConfigError(
            f"{key}: {relpath!r} leaves the data directory ('..'); give the file relative to "
            f"the data directory, or as an absolute path"
        )
    root = resolve_data_dir(data_dir)
    p = root / relpath
    if not p.is_file():
        raise DataError(
            f"data file {relpath!r} not found in data directory {str(root)!r} "
            f"(set by {'config/argument' if data_dir else DATA_ENV + ' or default'}). "
            f"Fetch it with `mcmr data fetch --data-dir {root}` (needs the network) or copy it "
            f"with `mcmr data fetch --from DIR --data-dir {root}`."
        )
    return p


def inside_data_dir(path: str | os.PathLike, data_dir: str | os.PathLike | None = None) -> bool:
    """Whether ``path``, symbolic links followed, lies inside the data directory (followed too).
    Read errors quote lines only of such files: a link out of the data directory, or an
    absolute path elsewhere, could otherwise echo any readable file into messages and reports."""
    try:
        real = Path(path).resolve(strict=True)
        root = resolve_data_dir(data_dir).resolve(strict=True)
    except (OSError, RuntimeError):  # missing, or a symlink loop
        return False
    return real.is_relative_to(root)


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 16), b""):
            h.update(chunk)
    return h.hexdigest()


def _check(entry: DataFile, path: Path, where: str) -> None:
    """Raise on a size or hash mismatch."""
    size = path.stat().st_size
    if size != entry.size:
        raise DataError(f"{entry.path} from {where}: {size} bytes, expected {entry.size}")
    digest = sha256_of(path)
    if digest != entry.sha256:
        raise DataError(
            f"{entry.path} from {where}: SHA-256 {digest} does not match the pinned {entry.sha256}"
        )


class _NoDowngrade(urllib.request.HTTPRedirectHandler):
    """Follow redirects, but never from https to anything else."""

    def redirect_request(self, req, fp, code, msg, headers, newurl):
        if req.full_url.startswith("https://") and not newurl.startswith("https://"):
            raise DataError(f"download of {req.full_url}: refused redirect to {newurl} (not https)")
        return super().redirect_request(req, fp, code, msg, headers, newurl)


def _download(url: str, dest: Path, timeout: float, size: int) -> None:
    """Stream ``url`` into ``dest``, stopping as soon as it is longer than ``size`` bytes."""
    opener = urllib.request.build_opener(_NoDowngrade)
    try:
        with opener.open(url, timeout=timeout) as r, open(dest, "wb") as f:
            got = 0
            while chunk := r.read(min(1 << 16, size + 1 - got)):
                got += len(chunk)
                if got > size:
                    raise DataError(f"download of {url}: longer than the pinned {size} bytes")
                f.write(chunk)
    except urllib.error.HTTPError as e:
        raise DataError(f"download of {url} failed: HTTP {e.code} {e.reason}") from None
    except (urllib.error.URLError, OSError, TimeoutError) as e:
        reason = getattr(e, "reason", e)
        raise DataError(
            f"download of {url} failed: {reason}. Without a network, copy the files with "
            f"`mcmr data fetch --from DIR`."
        ) from None


def fetch(
    data_dir: str | os.PathLike | None = None,
    source_dir: str | os.PathLike | None = None,
    mirror: str | None = None,
    force: bool = False,
    timeout: float = 60.0,
    log: Callable[[str], None] = print,
) -> list[Path]:
    """Fill the data directory with every file of :data:`MANIFEST`.

    Args:
        source_dir: copy from this folder (same layout) instead of downloading.
        mirror: download from ``mirror/<path>`` instead of the pinned upstream URLs.
        force: replace files that are already present and valid.

    Each file is streamed to a temporary name (a download stops as soon as it is longer than
    the pinned size; a redirect from https to http is refused), checked (size, SHA-256, both
    pinned for every file) and only then renamed, so a failed fetch never leaves a file that
    looks complete.
    """
    root = resolve_data_dir(data_dir)
    if root.exists() and not root.is_dir():
        raise DataError(f"data directory {root} is a file, not a directory")
    out = []
    pending: list[tuple[Path, Callable[[str], None], str]] = []
    for entry in MANIFEST:
        dest = root / entry.path
        if dest.is_dir():
            raise DataError(f"{dest} is a directory, not a file: remove it, then fetch again")
        for q in dest.relative_to(root).parents:
            if (root / q).exists() and not (root / q).is_dir():
                raise DataError(f"{root / q} is a file, not a directory: remove it, then fetch")
        if dest.is_file() and not force:
            try:
                _check(entry, dest, str(dest))
            except DataError as e:
                raise DataError(f"{e}; remove it or pass --force to fetch it again") from None
            log(f"ok       {entry.path} (already present)")
            out.append(dest)
            continue
        if source_dir is not None:
            src = Path(source_dir) / entry.path
            if not src.is_file():
                raise DataError(f"{entry.path} is not in {source_dir}")
            where = str(src)
        else:
            where = f"{mirror.rstrip('/')}/{entry.path}" if mirror else entry.url

        def w(tmp: str, entry=entry, where=where) -> None:
            if source_dir is not None:
                shutil.copyfile(where, tmp)
            elif entry.excerpt is not None and not mirror:
                full, lines, frames = entry.excerpt
                _download(where, Path(tmp), timeout, full)
                Path(tmp).write_bytes(cut_excerpt(Path(tmp).read_bytes(), lines, frames))
            else:
                _download(where, Path(tmp), timeout, entry.size)
            _check(entry, Path(tmp), where)  # raises on a bad file: dest untouched

        pending.append((dest, w, where))
    # every file fetched and checked first; only then all installed (a tampered or truncated
    # one installs nothing, not the files before it)
    atomic_write_all([(dest, w) for dest, w, _ in pending])
    for dest, _, where in pending:
        log(f"fetched  {dest.relative_to(root)} <- {where}")
        out.append(dest)
    return out
