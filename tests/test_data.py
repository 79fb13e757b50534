"""`mcmr data fetch`: from a local folder, and over HTTP from a server on loopback."""

import functools
import hashlib
import http.server
import shutil
import threading
from pathlib import Path

import pytest

from mcmr.cli import main
from mcmr.errors import DataError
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
