"""Shared fixtures of the benchmarks: real scenes, composed once per session."""

from __future__ import annotations

import pytest

from mcmr.cli import compose_run_config
from mcmr.pipeline import load_scene

SEQUENCES = ("high_five", "handshake")


def compose_run(conf_dir, data_dir, *overrides):
    """The run config for the real data (``conf_dir`` is the repository's, as the CLI finds)."""
    return compose_run_config(f"data_dir={data_dir}", *overrides)


@pytest.fixture(scope="session")
def real_scenes(conf_dir, data_dir):
    out = {}
    for seq in SEQUENCES:
        run = compose_run(conf_dir, data_dir, f"sequence={seq}")
        out[seq] = load_scene(run.sequence, run.skeleton, run.data_dir)
    return out
