"""Shared fixtures. Tests that need the CMU files take ``data_dir``: they skip when the data
is absent on a developer machine, and fail under CI (``CI`` set), where it must be present."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REAL_FILES = (
    "cmu_cgspeed_mb2010/18_01.bvh",
    "cmu_cgspeed_mb2010/19_01.bvh",
    "cmu_cgspeed_mb2010/20_11.bvh",
    "cmu_cgspeed_mb2010/21_11.bvh",
    "cmu_cgspeed_mb2010/22_20.bvh",
    "cmu_cgspeed_mb2010/23_20.bvh",
)
REPO = Path(__file__).resolve().parent


@pytest.fixture(scope="session")
def data_dir() -> Path:
    d = os.environ.get("MCMR_DATA_DIR")
    missing = [f for f in REAL_FILES if not d or not (Path(d) / f).is_file()]
    if missing:
        msg = (
            f"real motion data missing ({missing[0]} in MCMR_DATA_DIR={d!r}); "
            f"run `mcmr data fetch` and set MCMR_DATA_DIR"
        )
        if os.environ.get("CI"):
            pytest.fail(msg)
        pytest.skip(msg)
    return Path(d)


@pytest.fixture(scope="session")
def conf_dir() -> Path:
    return REPO / "conf"


JUNK_BYTES = 64_000_000  # the review's 48-63 MB junk files took 2.8-3.75 GB and 6-14 s
JUNK_KINDS = ("junk lines", "blank lines", "one long line", "junk after the frames")


@pytest.fixture
def junk_bvh(tmp_path):
    """``junk_bvh(kind)``: a 64 MB ``junk.bvh`` of one of :data:`JUNK_KINDS` (tests of the
    streamed parse, and its benchmark)."""

    def make(kind: str) -> Path:
        header = (
            b"HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\n"
            b"}\nMOTION\nFrames: 1000\nFrame Time: 0.01\n" + b"1 2 3\n" * 1000
        )
        body = {
            "junk lines": b"junk line of text\n" * (JUNK_BYTES // 18),
            "blank lines": b"\r\n" * (JUNK_BYTES // 2),
            "one long line": b"x" * JUNK_BYTES,
            "junk after the frames": header + b"1 2\n" * ((JUNK_BYTES - len(header)) // 4),
        }[kind]
        path = tmp_path / "junk.bvh"
        path.write_bytes(body)
        return path

    return make
