"""Cost of the quality metrics against the run they describe (issue: < 10% of the run).

One benchmark round is one job's work: the retargeting (``solve``) and then its quality
metrics, each timed on its own, so the ratio compares two times taken on the same machine
under the same load. The ratio is recorded in ``extra_info`` and the issue's bound asserted on
it when benchmarks run (the best round of each: the least disturbed by other processes;
measured 2026-12-17 on this 2-core machine: 0.114 s of 1.58 s, 7.2%). With benchmarks disabled (the
test suite) the job runs once and only the record is made.
"""

import time

import pytest

from mcmr.experiments.compose import compose_run_config
from mcmr.experiments.pipeline import load_scene, quality_metrics, solve

METRICS_SHARE_MAX = 0.10  # the issue: metrics cost < 10% of the run they describe


@pytest.fixture(scope="module")
def giant_run(conf_dir, data_dir):
    run = compose_run_config(f"data_dir={data_dir}", "target.scales=[2.0,1.0]")
    return run, load_scene(run.sequence, run.skeleton, run.data_dir)


def test_bench_quality_metrics_against_the_retarget(benchmark, giant_run):
    run, scene = giant_run
    t_run, t_metrics = [], []

    def job():
        t0 = time.perf_counter()
        result, lengths = solve(run, scene)
        t1 = time.perf_counter()
        q = quality_metrics(run, scene, result, lengths)
        t_run.append(t1 - t0)
        t_metrics.append(time.perf_counter() - t1)
        return result, q

    # Two rounds of about 4 s (one when benchmarks are disabled, as in the test suite).
    result, q = benchmark.pedantic(job, rounds=2, iterations=1, warmup_rounds=0)
    share = min(t_metrics) / min(t_run)
    benchmark.extra_info.update(
        n_frames=scene.n_frames,
        n_joints=scene.n_joints,
        t_run_s=min(t_run),
        t_metrics_s=min(t_metrics),
        metrics_fraction_of_run=share,
        # The job's own figure (metrics.json): t_metrics / (t_pre + t_retarget + t_metrics).
        t_metrics_fraction=q["t_metrics"]
        / (result.stats["t_pre"] + result.stats["t_retarget"] + q["t_metrics"]),
    )
    assert result.stats["converged"] and q["t_metrics"] <= t_metrics[-1]
    if benchmark.enabled:  # a timing bound only where timing is the point (--benchmark-enable)
        assert share < METRICS_SHARE_MAX, (
            f"metrics {min(t_metrics):.3f} s = {share:.1%} of the retarget's {min(t_run):.3f} s"
        )
