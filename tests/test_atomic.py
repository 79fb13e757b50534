"""Atomic writes: flushed to disk before and after the rename, permissions from the umask read
without changing it, and an interrupted write's temporary file removed when the job runs again."""

import os
import stat

from mcmr.experiments.jobs import run_job
from mcmr.io import atomic
from mcmr.io.atomic import atomic_write_text, process_umask


def test_file_and_directory_are_fsynced(tmp_path, monkeypatch):
    synced = []
    real = os.fsync

    def spy(fd):
        synced.append(stat.S_ISDIR(os.fstat(fd).st_mode))
        real(fd)

    monkeypatch.setattr(atomic.os, "fsync", spy)
    atomic_write_text(tmp_path / "a.json", "{}")
    assert synced == [False, True]  # the file, then its directory after the rename
    assert (tmp_path / "a.json").read_text() == "{}"


def test_umask_is_read_not_set(tmp_path, monkeypatch):
    def no(*a):
        raise AssertionError("os.umask called: it changes the process's umask for an instant")

    real = os.umask
    old = real(0o027)
    try:
        monkeypatch.setattr(atomic.os, "umask", no)
        assert process_umask() == 0o027
        atomic_write_text(tmp_path / "b.txt", "x")
        assert stat.S_IMODE((tmp_path / "b.txt").stat().st_mode) == 0o640
    finally:
        monkeypatch.undo()
        real(old)


def test_stale_part_files_are_removed_when_the_job_runs_again(tmp_path):
    out = tmp_path / "job"
    out.mkdir()
    stale = out / ".metrics.json.abc123.part"
    stale.write_text("half a file")
    from mcmr.core.errors import ConfigError

    job = run_job(None, out, ["x=1"], config_error=ConfigError("bad config"))
    assert job.status == "failed" and not stale.exists()
