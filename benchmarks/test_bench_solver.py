"""Solver benchmarks: every method on every sequence, reference vs banded, and scaling in frames
and characters. Each records its problem size in ``extra_info``; ``peak_mb`` is the peak of
Python/NumPy allocations (tracemalloc) during one solve.

Default run: each executes once (benchmarking disabled). Large scaling cases are marked slow:
``pytest benchmarks -m slow --benchmark-enable``.
"""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from conftest import SEQUENCES, compose_run
from mcmr.experiments.pipeline import solve
from mcmr.model.mesh import build_meshes
from mcmr.model.methods import MESH_METHODS, METHODS
from mcmr.model.repeat import loop_with_reverse, side_by_side


def _solve_measured(run, scene):
    tracemalloc.start()
    try:
        result, lengths = solve(run, scene)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return result, lengths, peak / 2**20


def _record(benchmark, scene, result, peak_mb, **kw):
    benchmark.extra_info.update(
        n_frames=scene.n_frames,
        n_joints=scene.n_joints,
        n_characters=scene.n_characters,
        iterations=result.stats["iterations"],
        t_total_per_frame=result.stats["t_total_per_frame"],
        mean_connections=result.stats["mean_connections"],
        peak_mb=peak_mb,
        **kw,
    )
    assert result.stats["bone_err_max"] <= 1e-6 and np.isfinite(result.positions).all()


@pytest.mark.parametrize("seq", SEQUENCES)
@pytest.mark.parametrize("kind", ["delaunay", "knn"])
def test_bench_mesh(benchmark, real_scenes, seq, kind):
    scene = real_scenes[seq]
    meshes, _ = benchmark(build_meshes, scene.positions, kind, 12)
    benchmark.extra_info.update(
        n_frames=scene.n_frames,
        n_joints=scene.n_joints,
        kind=kind,
        mean_connections=meshes.mean_connections,
    )
    assert len(meshes.edges) == scene.n_frames


@pytest.mark.parametrize("seq", SEQUENCES)
@pytest.mark.parametrize("method", list(METHODS))
def test_bench_method(benchmark, conf_dir, data_dir, real_scenes, seq, method):
    run = compose_run(conf_dir, data_dir, f"method={method}", "target.scales=[2.0,1.0]")
    scene = real_scenes[seq]
    result, _, peak = benchmark.pedantic(_solve_measured, args=(run, scene), rounds=1)
    _record(benchmark, scene, result, peak, method=method, sequence=seq, solver=run.solver.kind)


@pytest.mark.parametrize("solver", ["reference", "banded", "schur"])
def test_bench_db_ws_high_five_solvers(benchmark, conf_dir, data_dir, real_scenes, solver):
    """The paper's headline case: DB-WS, high-five, 2.0x, k = 10 (paper: 0.41 s/frame)."""
    run = compose_run(
        conf_dir, data_dir, "method=db_ws", f"solver={solver}", "target.scales=[2.0,1.0]"
    )
    scene = real_scenes["high_five"]
    result, _, peak = benchmark.pedantic(_solve_measured, args=(run, scene), rounds=1)
    _record(benchmark, scene, result, peak, solver=solver, paper_s_per_frame=0.41)


FRAMES = [
    250,
    pytest.param(1000, marks=pytest.mark.slow),
    pytest.param(4000, marks=pytest.mark.slow),
]
CHARS = [2, 4, pytest.param(8, marks=pytest.mark.slow)]


@pytest.mark.parametrize("n_frames", FRAMES)
def test_bench_scaling_frames(benchmark, conf_dir, data_dir, real_scenes, n_frames):
    run = compose_run(conf_dir, data_dir, "method=db_ws", "target.scales=[2.0,1.0]")
    scene = loop_with_reverse(real_scenes["high_five"], n_frames)
    result, _, peak = benchmark.pedantic(_solve_measured, args=(run, scene), rounds=1)
    _record(benchmark, scene, result, peak, method="db_ws")


@pytest.mark.parametrize("n_chars", CHARS)
def test_bench_scaling_characters(benchmark, conf_dir, data_dir, real_scenes, n_chars):
    copies = n_chars // 2
    scales = ",".join(["2.0", "1.0"] * copies)
    run = compose_run(conf_dir, data_dir, "method=db_ws", f"target.scales=[{scales}]")
    scene = side_by_side(real_scenes["high_five"], copies, spacing=4.0)
    result, _, peak = benchmark.pedantic(_solve_measured, args=(run, scene), rounds=1)
    _record(benchmark, scene, result, peak, method="db_ws")


@pytest.mark.parametrize("method", MESH_METHODS)
def test_bench_scaling_frames_all_methods_small(benchmark, conf_dir, data_dir, real_scenes, method):
    run = compose_run(conf_dir, data_dir, f"method={method}", "target.scales=[2.0,1.0]")
    scene = loop_with_reverse(real_scenes["handshake"], 200)
    result, _, peak = benchmark.pedantic(_solve_measured, args=(run, scene), rounds=1)
    _record(benchmark, scene, result, peak, method=method)


@pytest.mark.slow
@pytest.mark.parametrize("n_jobs", [1, 2])
def test_bench_windowed_4000(benchmark, conf_dir, data_dir, real_scenes, n_jobs):
    """4000 frames in windows of 250 (overlap 40); n_jobs=1 so tracemalloc sees all memory."""
    run = compose_run(
        conf_dir,
        data_dir,
        "method=db_ws",
        "target.scales=[2.0,1.0]",
        "solver.window=250",
        "solver.window_overlap=40",
        f"solver.n_jobs={n_jobs}",
    )
    scene = loop_with_reverse(real_scenes["high_five"], 4000)
    result, _, peak = benchmark.pedantic(_solve_measured, args=(run, scene), rounds=1)
    _record(
        benchmark,
        scene,
        result,
        peak,
        method="db_ws",
        windows=result.stats["windows"],
        n_jobs=n_jobs,
        window_projection_shift_max=result.stats["window_projection_shift_max"],
    )


def test_bench_windowed_quality_250(benchmark, conf_dir, data_dir, real_scenes):
    """Quality cost of windowing: windowed vs full solve on 250 frames."""
    scene = loop_with_reverse(real_scenes["high_five"], 250)
    full, _ = solve(
        compose_run(conf_dir, data_dir, "method=db_ws", "target.scales=[2.0,1.0]"), scene
    )
    run = compose_run(
        conf_dir,
        data_dir,
        "method=db_ws",
        "target.scales=[2.0,1.0]",
        "solver.window=100",
        "solver.window_overlap=30",
    )
    result, _, peak = benchmark.pedantic(_solve_measured, args=(run, scene), rounds=1)
    diff = np.abs(result.positions - full.positions)
    _record(
        benchmark,
        scene,
        result,
        peak,
        windows=result.stats["windows"],
        max_diff_to_full_m=float(diff.max()),
        mean_diff_to_full_m=float(diff.mean()),
    )
    assert diff.max() < 0.05


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_bench_banded_cholesky_floor(benchmark, conf_dir, data_dir, real_scenes, precision):
    """The banded Cholesky of one linearisation alone (DB-WS high_five 2.0x, source pose).

    A run needs one factorisation per linearisation (13 here), so ``floor_s_per_frame`` is what
    the factorisations alone cost per frame: the lower bound of this solver's total time.
    """
    import scipy.linalg as sla
    from scipy.linalg import lapack

    from mcmr.energy.operators import linearise_bones
    from mcmr.linsolve.banded import BandedSolver
    from mcmr.model.methods import get_method
    from mcmr.optimize import ProblemInputs

    run = compose_run(conf_dir, data_dir, "method=db_ws", "target.scales=[2.0,1.0]")
    scene = real_scenes["high_five"]
    result, lengths = solve(run, scene)
    method = get_method(run.method.name)
    meshes, _ = build_meshes(scene.positions, method.mesh, run.mesh.n_neighbors)
    S = np.ones((scene.n_joints, 3))
    problem = ProblemInputs(scene, meshes, lengths, S, method, run.solver, 0.0).build()
    solver = BandedSolver()
    solver.prepare(problem.Q, scene.n_frames, scene.n_joints)
    ab = solver.reduce(linearise_bones(scene.positions, scene.bones, lengths)).ab
    if precision == "float32":
        ab32 = ab.astype(np.float32)
        out = benchmark(lapack.spbtrf, ab32, lower=0)
        assert out[1] == 0
    else:
        benchmark(sla.cholesky_banded, ab, lower=False, check_finite=False)
    t = benchmark.stats.stats.mean if benchmark.stats else float("nan")
    iters = result.stats["iterations"]
    benchmark.extra_info.update(
        n=ab.shape[1],
        bandwidth=ab.shape[0] - 1,
        iterations=iters,
        floor_s_per_frame=t * iters / scene.n_frames,
        paper_target_s_per_frame=0.41 / 100,
    )


@pytest.mark.parametrize("seq", SEQUENCES)
def test_bench_mcmr_against_db_ws(benchmark, conf_dir, data_dir, real_scenes, seq):
    """mcmr's method against DB-WS on the same case, A at 2.0x, solves interleaved (3 each).

    ``ratio_median``: median over the rounds of mcmr's total time per frame over DB-WS's
    (issue target: at most 2)."""
    import time

    runs = {
        m: compose_run(conf_dir, data_dir, f"method={m}", "target.scales=[2.0,1.0]")
        for m in ("db_ws", "mcmr")
    }
    scene = real_scenes[seq]
    times: dict[str, list[float]] = {"db_ws": [], "mcmr": []}
    iters = {}

    def rounds():
        for m, run in runs.items():
            t0 = time.perf_counter()
            result, _ = solve(run, scene)
            times[m].append((time.perf_counter() - t0) / scene.n_frames)
            iters[m] = result.stats["iterations"]
        return result

    result = benchmark.pedantic(rounds, rounds=3, iterations=1)
    ratios = [a / b for a, b in zip(times["mcmr"], times["db_ws"], strict=True)]
    benchmark.extra_info.update(
        sequence=seq,
        mcmr_s_per_frame=float(np.median(times["mcmr"])),
        db_ws_s_per_frame=float(np.median(times["db_ws"])),
        ratio_median=float(np.median(ratios)),
        ratio_min=float(np.min(ratios)),
        ratio_max=float(np.max(ratios)),
        iterations_mcmr=iters["mcmr"],
        iterations_db_ws=iters["db_ws"],
    )
    assert result.stats["converged"] and result.stats["bone_err_max"] <= 1e-6


@pytest.mark.slow
@pytest.mark.parametrize("seq", SEQUENCES)
def test_bench_mcmr_deflation(benchmark, conf_dir, data_dir, real_scenes, seq):
    """mcmr's method, A at 2.0x, with and without the schur solver's deflation along held
    chains (``solver.coarse``), solves interleaved (3 each). Records the median s/frame of
    each, their ratio, the PCG iterations and the largest position difference (session 14:
    docs/performance.md)."""
    import time

    runs = {
        on: compose_run(
            conf_dir,
            data_dir,
            "method=mcmr",
            "target.scales=[2.0,1.0]",
            f"solver.coarse={str(on).lower()}",
        )  # fmt: skip
        for on in (False, True)
    }
    scene = real_scenes[seq]
    times: dict[bool, list[float]] = {False: [], True: []}
    out = {}

    def rounds():
        for _ in range(3):
            for on, run in runs.items():
                t0 = time.perf_counter()
                out[on], _ = solve(run, scene)
                times[on].append((time.perf_counter() - t0) / scene.n_frames)
        return out[True]

    result = benchmark.pedantic(rounds, rounds=1, iterations=1)
    med = {on: float(np.median(v)) for on, v in times.items()}
    benchmark.extra_info.update(
        sequence=seq,
        n_frames=scene.n_frames,
        without_s_per_frame=med[False],
        with_s_per_frame=med[True],
        with_over_without=med[True] / med[False],
        pcg_without=out[False].stats["linear_iterations"],
        pcg_with=out[True].stats["linear_iterations"],
        max_diff_m=float(np.abs(out[True].positions - out[False].positions).max()),
    )
    assert result.stats["converged"] and out[False].stats["converged"]
    assert out[True].stats["linear_iterations"] < out[False].stats["linear_iterations"]


@pytest.mark.slow
@pytest.mark.parametrize(
    "method, seq", [("db_ws", "high_five"), ("mcmr", "high_five"), ("mcmr", "threat")]
)
def test_bench_linear_solvers_one_run(benchmark, conf_dir, data_dir, real_scenes, method, seq):
    """reference, banded and schur on one case, A at 2.0x, in one run (banded and schur
    interleaved, 3 solves each; reference once). Records the median total s/frame of each,
    the ratios, and the largest position difference to the reference (issue 14: schur at
    most 4.1 ms/frame on DB-WS, 8 ms/frame on mcmr; >= 10x below the reference; 1e-6 m)."""
    import time

    runs = {
        k: compose_run(
            conf_dir, data_dir, f"method={method}", f"solver={k}", "target.scales=[2.0,1.0]"
        )  # fmt: skip
        for k in ("reference", "banded", "schur")
    }
    scene = real_scenes[seq]
    times: dict[str, list[float]] = {k: [] for k in runs}
    out = {}

    def once(k):
        t0 = time.perf_counter()
        out[k], _ = solve(runs[k], scene)
        times[k].append((time.perf_counter() - t0) / scene.n_frames)

    def rounds():
        once("reference")
        for _ in range(3):
            once("banded")
            once("schur")
        return out["schur"]

    result = benchmark.pedantic(rounds, rounds=1, iterations=1)
    med = {k: float(np.median(v)) for k, v in times.items()}
    diff = {k: float(np.abs(out[k].positions - out["reference"].positions).max()) for k in out}
    benchmark.extra_info.update(
        method=method,
        sequence=seq,
        n_frames=scene.n_frames,
        **{f"{k}_s_per_frame": v for k, v in med.items()},
        reference_over_schur=med["reference"] / med["schur"],
        banded_over_schur=med["banded"] / med["schur"],
        paper_over_schur=0.41 / med["schur"],
        **{f"{k}_max_diff_to_reference_m": v for k, v in diff.items()},
        **{f"{k}_iterations": out[k].stats["iterations"] for k in out},
    )
    assert result.stats["converged"] and result.stats["bone_err_max"] <= 1e-6


@pytest.mark.slow
def test_bench_long_clip_one_run(benchmark, conf_dir, data_dir, real_scenes):
    """4000 frames without windows against 250 frames, DB-WS at 2.0x with the default solver
    (high_five looped with its reverse), in one run: per-frame time of each, their ratio (issue
    14: at most 1.5), the 4000-frame solve's tracemalloc peak (under 2 GB) and the
    conjugate-gradient iterations per linearisation of each."""
    import time

    run = compose_run(conf_dir, data_dir, "method=db_ws", "target.scales=[2.0,1.0]")
    out = {}

    def once():
        for n in (250, 4000):
            scene = loop_with_reverse(real_scenes["high_five"], n)
            t0 = time.perf_counter()
            result, _, peak = _solve_measured(run, scene)
            out[n] = ((time.perf_counter() - t0) / n, peak, result)
        return out[4000][2]

    result = benchmark.pedantic(once, rounds=1, iterations=1)
    ratio = out[4000][0] / out[250][0]
    benchmark.extra_info.update(
        s_per_frame_250=out[250][0],
        s_per_frame_4000=out[4000][0],
        ratio_4000_over_250=ratio,
        peak_mb_4000=out[4000][1],
        solver=result.stats["solver"],
        **{
            f"cg_per_linearisation_{n}": r.stats["linear_iterations"] / r.stats["iterations"]
            for n, (_, _, r) in out.items()
        },
    )
    assert result.stats["converged"] and result.stats["bone_err_max"] <= 1e-6
    if benchmark.enabled:  # the targets only where timing is the point (--benchmark-enable)
        assert out[4000][1] < 2048 and ratio <= 1.5, (out[4000][1], ratio)
