"""`mcmr data fetch`: from a local folder, and over HTTP from a server on loopback."""

import functools
import hashlib
import http.server
import shutil
import threading
from pathlib import Path

import pytest

from mcmr.cli import main
from mcmr.core.errors import DataError
from mcmr.io.data import MANIFEST, fetch, locate


@pytest.fixture()
def served(tmp_path, data_dir):
    """A copy of the data served by http.server on 127.0.0.1; yields (url, folder)."""
    root = tmp_path / "served"
    for e in MANIFEST:
        (root / e.path).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(data_dir / e.path, root / e.path)
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(root))
    handler.log_message = lambda *a, **k: None
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    t = threading.Thread(target=srv.serve_forever, daemon=True)
    t.start()
    try:
        yield f"http://127.0.0.1:{srv.server_address[1]}", root
    finally:
        srv.shutdown()
        srv.server_close()


def _digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_fetch_over_http_checks_and_writes_everything(served, tmp_path):
    url, _ = served
    dest = tmp_path / "data"
    got = fetch(dest, mirror=url, log=lambda s: None)
    assert len(got) == len(MANIFEST)
    for e in MANIFEST:
        p = dest / e.path
        assert p.stat().st_size == e.size
        if e.sha256:
            assert _digest(p) == e.sha256
    assert not list(dest.rglob("*.part"))


def test_fetch_rejects_corrupt_download_and_leaves_nothing(served, tmp_path):
    url, root = served
    victim = next(e for e in MANIFEST if e.sha256)
    raw = bytearray((root / victim.path).read_bytes())
    raw[100] ^= 1  # same size, different content
    (root / victim.path).write_bytes(bytes(raw))
    dest = tmp_path / "data"
    with pytest.raises(DataError, match=f"{victim.path}.*does not match the pinned"):
        fetch(dest, mirror=url, log=lambda s: None)
    assert not (dest / victim.path).exists()
    assert not list(dest.rglob("*.part"))


def test_fetch_http_404_names_the_url(served, tmp_path):
    url, root = served
    (root / MANIFEST[0].path).unlink()
    with pytest.raises(DataError, match="HTTP 404"):
        fetch(tmp_path / "d", mirror=url, log=lambda s: None)


def test_fetch_without_network_says_how_to_copy(tmp_path):
    with pytest.raises(DataError, match="--from DIR"):
        fetch(tmp_path / "d", mirror="http://127.0.0.1:9", timeout=2, log=lambda s: None)


def test_fetch_from_local_folder_via_cli(data_dir, tmp_path, capsys):
    dest = tmp_path / "data"
    assert main(["data", "fetch", "--from", str(data_dir), "--data-dir", str(dest)]) == 0
    for e in MANIFEST:
        assert (dest / e.path).read_bytes() == (data_dir / e.path).read_bytes()
    # A second fetch finds everything present and valid.
    assert main(["data", "fetch", "--from", str(data_dir), "--data-dir", str(dest)]) == 0
    assert "already present" in capsys.readouterr().out


def test_present_but_corrupt_file_is_reported(data_dir, tmp_path, capsys):
    dest = tmp_path / "data"
    fetch(dest, source_dir=data_dir, log=lambda s: None)
    (dest / MANIFEST[0].path).write_bytes(b"HIERARCHY\n")
    assert main(["data", "fetch", "--from", str(data_dir), "--data-dir", str(dest)]) == 1
    assert "bytes, expected" in capsys.readouterr().err
    assert main(["data", "fetch", "--force", "--from", str(data_dir), "--data-dir", str(dest)]) == 0


def test_missing_file_error_names_file_and_fetch(tmp_path, monkeypatch):
    monkeypatch.setenv("MCMR_DATA_DIR", str(tmp_path))
    with pytest.raises(
        DataError, match=r"'cmu_cgspeed_mb2010/20_11.bvh' not found.*mcmr data fetch"
    ):
        locate("cmu_cgspeed_mb2010/20_11.bvh")


@pytest.mark.parametrize("name", ["cmu_cgspeed_mb2010/20_11.bvh", "cmu_cgspeed_mb2010/22_20.bvh"])
def test_tampered_same_size_file_of_a_default_sequence_is_refused(served, tmp_path, name):
    """Every file's hash is enforced, also where upstream published none (the reference copy's,
    shared SHA256SUMS): a same-size tampered 20_11.bvh is an error and nothing is installed."""
    url, root = served
    raw = bytearray((root / name).read_bytes())
    raw[500] ^= 1
    (root / name).write_bytes(bytes(raw))
    dest = tmp_path / "data"
    assert main(["data", "fetch", "--mirror", url, "--data-dir", str(dest)]) == 1
    assert not (dest / name).exists() and not list(dest.rglob("*.part"))


def test_download_stops_at_the_pinned_size(served, tmp_path):
    url, root = served
    victim = MANIFEST[0]
    with open(root / victim.path, "ab") as f:
        f.write(b"\0" * (50 << 20))  # a hostile mirror: 50 MiB more than the pinned size
    with pytest.raises(DataError, match="longer than the pinned"):
        fetch(tmp_path / "d", mirror=url, log=lambda s: None)
    assert not list((tmp_path / "d").rglob("*.part"))
    assert not (tmp_path / "d" / victim.path).exists()


def test_https_to_http_redirect_is_refused():
    import urllib.request

    from mcmr.io.data import _NoDowngrade

    req = urllib.request.Request("https://example.org/a.bvh")
    with pytest.raises(DataError, match="refused redirect"):
        _NoDowngrade().redirect_request(req, None, 302, "Found", {}, "http://example.org/a.bvh")


def test_every_manifest_file_has_the_shared_sha256(data_dir):
    sums = dict(
        reversed(line.split()) for line in (data_dir / "SHA256SUMS").read_text().splitlines()
    )
    for e in MANIFEST:
        assert e.sha256 == sums[e.path], e.path
