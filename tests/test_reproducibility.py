"""Results do not depend on the launcher: every job pins its BLAS thread count (mcmr.core.threads).

For each BLAS setting (thread count forced through threadpoolctl by ``blas_threads``, OpenBLAS
kernel unset or forced through ``OPENBLAS_CORETYPE``), the basic and the joblib launcher must give
bit-identical positions and metrics: same machine, same thread count, same kernel. Across thread
counts and kernels the results must agree to round-off (``TOL_M``), not bit for bit.
"""

import json
import os

import numpy as np
import pytest
from helpers import mcmr

from mcmr.report.tables import QUALITY

JOB = ["sequence=high_five", "sequence.stop=40", "solver.morph_steps=3", "method=db_ws"]
SWEEP = ["target.scales=[2.0,1.0],[1.5,1.0]"]
TOL_M = 1e-9  # positions, metres: the stated tolerance between thread counts and kernels
SETTINGS = {
    "1-thread": (1, None),
    "2-threads": (2, None),
    "1-thread-sandybridge": (1, "SandyBridge"),
}


def _env(data_dir, coretype):
    env = {
        k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")
    }
    env["MCMR_DATA_DIR"] = str(data_dir)
    if coretype:
        env["OPENBLAS_CORETYPE"] = coretype
    return env


def _sweep(launcher, threads, coretype, data_dir, out):
    args = ["run", "-m", *SWEEP, *JOB, f"blas_threads={threads}", f"hydra.sweep.dir={out}"]
    if launcher == "joblib":
        args.insert(2, "hydra/launcher=parallel")
    r = mcmr(*args, env=_env(data_dir, coretype))
    assert r.returncode == 0, r.stderr
    jobs = {}
    for d in sorted(p for p in out.iterdir() if p.is_dir() and p.name.isdigit()):
        m = json.loads((d / "metrics.json").read_text())
        jobs[int(d.name)] = (m, np.load(d / "retargeted.npz")["positions"])
    assert len(jobs) == 2
    return jobs


@pytest.fixture(scope="module")
def runs(data_dir, tmp_path_factory):
    """{setting: {launcher: {job: (metrics, positions)}}}, filled by the tests below."""
    return {}


@pytest.mark.parametrize("setting", list(SETTINGS))
def test_launchers_agree_bit_for_bit_at_one_thread_count(setting, runs, data_dir, tmp_path):
    threads, coretype = SETTINGS[setting]
    got = {
        launcher: _sweep(launcher, threads, coretype, data_dir, tmp_path / launcher)
        for launcher in ("basic", "joblib")
    }
    runs[setting] = got
    for job in (0, 1):
        (ma, pa), (mb, pb) = got["basic"][job], got["joblib"][job]
        for m in (ma, mb):  # the job ran with the count it asked for, whatever the launcher
            assert m["blas_threads"] == threads and m["blas_threads_actual"] == threads
        if coretype:
            assert coretype.lower() in ma["blas_kernel"].lower()
        assert ma["blas_kernel"] == mb["blas_kernel"]
        assert np.array_equal(pa, pb)
        assert {k: ma.get(k) for k in QUALITY} == {k: mb.get(k) for k in QUALITY}


def test_thread_counts_and_kernels_agree_to_tolerance(runs):
    if len(runs) < len(SETTINGS):
        pytest.skip("needs every setting of the launcher test (run the module whole)")
    ref = runs["1-thread"]["basic"]
    for setting in SETTINGS:
        for job in (0, 1):
            m, p = runs[setting]["basic"][job]
            m0, p0 = ref[job]
            assert np.max(np.abs(p - p0)) <= TOL_M, setting
            for k in QUALITY:
                a, b = m0.get(k), m.get(k)
                if isinstance(a, float) and isinstance(b, float):
                    assert b == pytest.approx(a, rel=1e-6, abs=1e-9), (setting, k)
                else:
                    assert a == b, (setting, k)


def test_blas_threads_config_is_checked():
    from mcmr.core.errors import ConfigError
    from mcmr.experiments.compose import compose_run_config

    with pytest.raises(ConfigError, match="blas_threads must be >= 1, got 0"):
        compose_run_config("blas_threads=0")


def test_fixed_blas_threads_restores_the_process_count():
    from threadpoolctl import threadpool_limits

    from mcmr.core.threads import blas_state, fixed_blas_threads

    with threadpool_limits(limits=2, user_api="blas"):
        with fixed_blas_threads(1) as inside:
            assert inside["blas_threads_actual"] == 1 == blas_state()["blas_threads_actual"]
        assert blas_state()["blas_threads_actual"] == 2
