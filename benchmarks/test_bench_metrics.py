"""Cost of the quality metrics against the run they describe (issue: < 10% of the run)."""

import time

import pytest

from mcmr.compose import compose_run_config
from mcmr.pipeline import load_scene, quality_metrics, solve


@pytest.fixture(scope="module")
def solved(conf_dir, data_dir):
    run = compose_run_config(f"data_dir={data_dir}", "target.scales=[2.0,1.0]")
    scene = load_scene(run.sequence, run.skeleton, run.data_dir)
    t0 = time.perf_counter()
    result, lengths = solve(run, scene)
    return run, scene, result, lengths, time.perf_counter() - t0


def test_bench_quality_metrics(benchmark, solved):
    run, scene, result, lengths, t_run = solved
    q = benchmark(quality_metrics, run, scene, result, lengths)
    benchmark.extra_info.update(
        n_frames=scene.n_frames,
        n_joints=scene.n_joints,
        t_run_s=t_run,
        t_metrics_s=q["t_metrics"],
        metrics_fraction_of_run=q["t_metrics"] / t_run,
    )
    assert q["contact_kept"] is not None
