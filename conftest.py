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
