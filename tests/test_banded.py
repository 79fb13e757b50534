"""The banded null-space solver reaches the reference solver's solution."""

import numpy as np
import pytest
import scipy.sparse as sp
from helpers import CLASSES, two_sticks

from mcmr.core.errors import SolverError
from mcmr.energy.operators import FrameRows, linearise_bones
from mcmr.experiments.compose import compose_run_config
from mcmr.experiments.pipeline import load_scene, solve
from mcmr.linsolve.banded import BandedSolver
from mcmr.linsolve.reference import ReferenceSolver
from mcmr.model.methods import MESH_METHODS, get_method
from mcmr.model.stiffness import stiffness_weights
from mcmr.model.targets import target_lengths
from mcmr.optimize import SolverConfig, retarget

W = {"stiff": 10.0, "normal": 1.0, "loose": [0.1, 0.15, 0.1]}  # anisotropic on purpose


@pytest.mark.parametrize("name", MESH_METHODS)
@pytest.mark.parametrize("accel", ["absolute", "relative"])
def test_banded_equals_reference_synthetic(name, accel):
    scene = two_sticks(9)
    S = stiffness_weights(scene.joint_names, CLASSES, W)
    lengths = target_lengths(scene, [1.5, 0.8])
    out = {}
    for kind in ("reference", "banded"):
        cfg = SolverConfig(kind=kind, acceleration=accel)
        out[kind] = retarget(scene, lengths, get_method(name), S, cfg, n_neighbors=5)
    assert out["banded"].stats["iterations"] == out["reference"].stats["iterations"]
    np.testing.assert_allclose(
        out["banded"].positions, out["reference"].positions, atol=1e-9, rtol=0
    )


@pytest.fixture(scope="module")
def short_high_five(conf_dir, data_dir):
    base = [f"data_dir={data_dir}", "sequence.stop=60", "target.scales=[2.0,1.0]"]
    runs = {
        (m, s): compose_run_config(*base, f"method={m}", f"solver={s}")
        for m in MESH_METHODS
        for s in ("reference", "banded")
    }
    first = next(iter(runs.values()))
    return runs, load_scene(first.sequence, first.skeleton, first.data_dir)


@pytest.mark.parametrize("name", MESH_METHODS)
def test_banded_equals_reference_real(short_high_five, name):
    runs, scene = short_high_five
    ref, _ = solve(runs[(name, "reference")], scene)
    fast, _ = solve(runs[(name, "banded")], scene)
    assert fast.stats["solver"] == "banded" and ref.stats["solver"] == "reference"
    assert np.abs(fast.positions - ref.positions).max() <= 1e-5
    assert fast.stats["bone_err_max"] <= 1e-6


def test_banded_kkt_residual_and_multipliers():
    scene = two_sticks(6)
    n, m = scene.n_frames, scene.n_joints
    rng = np.random.default_rng(3)
    A = sp.random(3 * m * n, 3 * m * n, density=0.0, random_state=0)
    # A frame-block-diagonal SPD Q without cross-axis terms (like the energy's), one random
    # block per axis, plus acceleration-like diagonal couplings.
    blocks = []
    for _ in range(n):
        blk = np.zeros((3 * m, 3 * m))
        for a in range(3):
            X = rng.normal(size=(m, m))
            blk[a::3, a::3] = X @ X.T + np.eye(m)
        blocks.append(blk)
    Q = sp.block_diag(blocks) + A
    for off in (1, 2):
        d = 0.3 * np.ones(3 * m * (n - off))
        Q = Q + sp.diags([d, d], [off * 3 * m, -off * 3 * m])
    Q = Q.tocsc()
    lin = linearise_bones(scene.positions, scene.bones, 1.3 * scene.source_lengths)
    c = rng.normal(size=3 * m * n)
    s = BandedSolver()
    s.prepare(Q, n, m)
    sol = s.solve(c, lin)
    np.testing.assert_allclose(lin.H @ sol.x, lin.h, atol=1e-10)
    np.testing.assert_allclose(Q @ sol.x + lin.H.T @ sol.lam, c, atol=1e-8)
    # Extra per-frame rows, a different number in each frame (0 in frame 0): the same KKT
    # point as the reference solver's full system, to round-off.
    rows = []
    for f in range(1, n):
        for _ in range(f % 3 + 1):
            a = np.zeros(3 * m)
            a[rng.integers(0, 3 * m, size=3)] = rng.normal(size=3)
            rows.append((f, a, float(rng.normal())))
    extra = FrameRows.from_rows(n, m, rows)
    got = s.solve(c, lin, extra)
    ref = ReferenceSolver()
    ref.prepare(Q)
    want = ref.solve(c, lin, extra)
    He, he = extra.sparse()
    np.testing.assert_allclose(He @ got.x, he, atol=1e-10)
    np.testing.assert_allclose(got.x, want.x, atol=1e-9)
    np.testing.assert_allclose(got.lam_extra, want.lam_extra, atol=1e-8)
    assert not np.allclose(got.x, sol.x, atol=1e-3)  # the rows moved the solution
    np.testing.assert_allclose(
        Q @ got.x + lin.H.T @ got.lam + He.T @ got.lam_extra[extra.mask()], c, atol=1e-8
    )


def test_banded_rejects_other_structure_and_singular():
    scene = two_sticks(6)
    n, m = scene.n_frames, scene.n_joints
    N = 3 * m * n
    far = sp.identity(N) + sp.diags([np.ones(N - 9 * m)] * 2, [9 * m, -9 * m])
    with pytest.raises(SolverError, match="at most two frames"):
        BandedSolver().prepare(far.tocsc(), n, m)
    cross = sp.identity(N) + sp.csr_matrix(([0.1, 0.1], ([0, 1], [1, 0])), shape=(N, N))
    with pytest.raises(SolverError, match="cross-axis"):
        BandedSolver().prepare(cross.tocsc(), n, m)
    s = BandedSolver()
    s.prepare(sp.csc_matrix((N, N)), n, m)
    with pytest.raises(SolverError, match="not positive definite"):
        s.solve(np.zeros(N), linearise_bones(scene.positions, scene.bones, scene.source_lengths))
