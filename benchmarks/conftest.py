"""Shared fixtures of the benchmarks: real scenes, composed once per session."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir

from mcmr.config import parse_run_config
from mcmr.pipeline import load_scene

SEQUENCES = ("high_five", "handshake")


def compose_run(conf_dir, data_dir, *overrides):
    with initialize_config_dir(config_dir=str(conf_dir), version_base="1.3"):
        cfg = compose("config", overrides=[f"data_dir={data_dir}", *overrides])
    return parse_run_config(cfg)


@pytest.fixture(scope="session")
def real_scenes(conf_dir, data_dir):
    out = {}
    for seq in SEQUENCES:
        run = compose_run(conf_dir, data_dir, f"sequence={seq}")
        out[seq] = load_scene(run.sequence, run.skeleton, run.data_dir)
    return out
