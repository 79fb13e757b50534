"""Shared fixtures of the benchmarks: real scenes, composed once per session."""

from __future__ import annotations

import pytest

from mcmr.experiments.compose import compose_run_config
from mcmr.experiments.pipeline import load_scene

SEQUENCES = ("high_five", "handshake", "threat")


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


BENCH_BLAS_THREADS = 1  # as every job runs (conf/config.yaml blas_threads)


@pytest.fixture(scope="session", autouse=True)
def _fixed_blas_threads():
    """Benchmarks run with the jobs' BLAS thread count, so their ratios are the jobs' ratios."""
    from mcmr.core.threads import fixed_blas_threads

    with fixed_blas_threads(BENCH_BLAS_THREADS):
        yield


def pytest_benchmark_update_machine_info(config, machine_info):
    """Record the BLAS libraries, kernel and thread count in every benchmark JSON."""
    from mcmr.core.threads import fixed_blas_threads

    with fixed_blas_threads(BENCH_BLAS_THREADS) as state:
        machine_info["blas"] = state
