"""Benchmarks of the core pipeline on the real high-five (run with --benchmark-enable).

In the default test run pytest-benchmark is disabled, so each benchmark executes once as a
correctness check.
"""

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from mcmr.config import parse_run_config
from mcmr.mesh import build_meshes
from mcmr.pipeline import load_scene, solve


@pytest.fixture(scope="module")
def run_and_scene(conf_dir, data_dir):
    with initialize_config_dir(config_dir=str(conf_dir), version_base="1.3"):
        cfg = compose("config", overrides=[f"data_dir={data_dir}", "target.scales=[2.0,1.0]"])
    run = parse_run_config(cfg)
    return run, load_scene(run.sequence, run.skeleton, run.data_dir)


@pytest.mark.parametrize("kind", ["delaunay", "knn"])
def test_bench_mesh_building(benchmark, run_and_scene, kind):
    _, scene = run_and_scene
    benchmark.extra_info.update(n_frames=scene.n_frames, n_joints=scene.n_joints, kind=kind)
    meshes, _ = benchmark(build_meshes, scene.positions, kind, 12)
    assert len(meshes.edges) == scene.n_frames


def test_bench_solve_db_ws_reference(benchmark, run_and_scene):
    run, scene = run_and_scene
    benchmark.extra_info.update(n_frames=scene.n_frames, n_joints=scene.n_joints, method="db_ws")
    result, _ = benchmark.pedantic(solve, args=(run, scene), rounds=1, iterations=1)
    assert result.stats["bone_err_max"] <= 1e-6 and np.isfinite(result.positions).all()
