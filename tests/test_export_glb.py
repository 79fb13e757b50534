"""GLB export with skinned bodies, read back three ways: by a small glTF reader here (the
file's own numbers), by the Khronos glTF-Validator, and by Blender's own glTF and BVH
importers.

Real clients: the validator is an npm package (``npm ci --prefix tests/clients``, part of the
README's test command); Blender is the ``bpy`` module in its own virtual environment
(``.venv-blender``, see the README: bpy 5 pins numpy < 2), and its tests carry the marker
``blender`` (``.ci/run`` runs them as their own step). Where a client is missing they skip,
saying how to install it; under CI (``CI`` set) they fail instead.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from helpers import mcmr
from scipy.spatial.transform import Rotation

from mcmr.core.errors import McmrError
from mcmr.io.gltf import BodyCharacter, srgb_to_linear, write_glb

CLIENTS = Path(__file__).resolve().parent / "clients"
REPO = CLIENTS.parent.parent
VALIDATOR = CLIENTS / "node_modules" / "gltf-validator"
BLENDER_PYTHON = Path(os.environ.get("MCMR_BLENDER_PYTHON", REPO / ".venv-blender/bin/python"))


def _missing(what: str) -> None:
    if os.environ.get("CI"):
        pytest.fail(f"{what} (CI runs every client test)")
    pytest.skip(what)


@pytest.fixture(scope="module")
def run(data_dir, tmp_path_factory):
    """high_five, method=mcmr, A at 2.0x, exported in every format through the command."""
    out = tmp_path_factory.mktemp("glb") / "job"
    r = mcmr("run", "sequence=high_five", "method=mcmr", "target.scales=[2.0,1.0]",
             f"hydra.run.dir={out}", env={"MCMR_DATA_DIR": str(data_dir)})  # fmt: skip
    assert r.returncode == 0, r.stderr
    r = mcmr("export", str(out), "--format", "bvh,glb", env={"MCMR_DATA_DIR": str(data_dir)})
    assert r.returncode == 0, r.stderr
    return out


# -- a small glTF reader: the file's own numbers ---------------------------------------------


def _accessor(g, blob: bytes, i: int) -> np.ndarray:
    acc = g.accessors[i]
    view = g.bufferViews[acc.bufferView]
    dtype = {5126: "<f4", 5121: "u1", 5123: "<u2", 5125: "<u4"}[acc.componentType]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc.type]
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    a = np.frombuffer(blob, dtype=dtype, count=acc.count * width, offset=start)
    return a.reshape(acc.count, width) if width > 1 else a


def _load(path: Path):
    import pygltflib

    g = pygltflib.GLTF2().load_binary(str(path))
    return g, g.binary_blob()


def _world(g, blob: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, every node's world rotation (n, N, 3, 3) and position (n, N, 3): the
    animation's keys applied to the nodes, parents first."""
    anim = g.animations[0]
    n = g.accessors[anim.samplers[0].input].count
    N = len(g.nodes)
    R = np.tile(np.eye(3), (n, N, 1, 1))
    T = np.zeros((n, N, 3))
    for i, nd in enumerate(g.nodes):
        if nd.rotation:
            R[:, i] = Rotation.from_quat(nd.rotation).as_matrix()
        if nd.translation:
            T[:, i] = nd.translation
    for chan in anim.channels:
        vals = _accessor(g, blob, anim.samplers[chan.sampler].output)
        if chan.target.path == "rotation":
            R[:, chan.target.node] = Rotation.from_quat(vals).as_matrix()
        else:
            T[:, chan.target.node] = vals
    parent = {c: i for i, nd in enumerate(g.nodes) for c in nd.children or []}
    WR, WT = R.copy(), T.copy()
    done: set[int] = set()

    def visit(i: int) -> None:
        if i in done:
            return
        p = parent.get(i)
        if p is not None:
            visit(p)
            WR[:, i] = WR[:, p] @ R[:, i]
            WT[:, i] = WT[:, p] + np.einsum("nij,nj->ni", WR[:, p], T[:, i])
        done.add(i)

    for i in range(N):
        visit(i)
    return WR, WT


def _skin_joints(g, c: int) -> dict[str, int]:
    return {g.nodes[j].name: j for j in g.skins[c].joints}


def test_glb_holds_a_skin_an_animation_and_a_body_per_character(run):
    z = np.load(run / "retargeted.npz")
    g, blob = _load(run / "export" / "retargeted.glb")
    names = [str(n) for n in z["character_names"]]
    assert [s.name for s in g.skins] == names
    # The skeleton's root node is named after the character, above the joints.
    assert [g.nodes[s.skeleton].name for s in g.skins] == names
    for c, s in enumerate(g.skins):
        kept = {str(n) for n in z["joint_names"][z["character"] == c]}
        assert kept <= set(_skin_joints(g, c))  # every joint of retargeted.npz, by its name
        assert g.nodes[s.skeleton].children and g.nodes[s.skeleton].children[0] in s.joints
    # One animation: every frame at the clip's rate.
    (anim,) = g.animations
    times = _accessor(g, blob, anim.samplers[0].input)
    n, fps = z["positions"].shape[0], float(z["fps"])
    assert len(times) == n and times[-1] == pytest.approx((n - 1) / fps, rel=1e-6)
    # A body per character: a skinned mesh of capsules, in the character's colour.
    bodies = [nd for nd in g.nodes if nd.mesh is not None]
    assert [nd.skin for nd in bodies] == [0, 1]
    tris = [g.accessors[m.primitives[0].indices].count // 3 for m in g.meshes]
    assert min(tris) > 1000  # 19 bones x 192 triangles each
    colours = [m.pbrMetallicRoughness.baseColorFactor[:3] for m in g.materials]
    assert colours[0] == pytest.approx(srgb_to_linear("#2ca02c"))  # A green, as in the figures
    assert colours[1] == pytest.approx(srgb_to_linear("#1f77b4"))


def test_glb_joints_follow_the_retargeted_positions_at_every_frame(run):
    """The animated world position of each joint node is retargeted.npz's (float32 and the
    solve's bone-length tolerance: measured 1.2e-6 m on this run)."""
    z = np.load(run / "retargeted.npz")
    g, blob = _load(run / "export" / "retargeted.glb")
    _, WT = _world(g, blob)
    worst = 0.0
    for c in range(len(g.skins)):
        joints = _skin_joints(g, c)
        for j in np.flatnonzero(z["character"] == c):
            node = joints[str(z["joint_names"][j])]
            d = np.linalg.norm(WT[:, node] - z["positions"][:, j], axis=1)
            worst = max(worst, float(d.max()))
    assert worst < 1e-4


def _point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(k,) distances of points p (k, 3) from segment [a, b]."""
    t = np.clip((p - a) @ (b - a) / max(float((b - a) @ (b - a)), 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * (b - a)), axis=1)


def test_glb_bodies_are_capsules_around_the_retargeted_bones(run):
    """Skinning the body's vertices with the file's bind matrices, weights and animation puts
    every vertex of a bone's capsule at the radius the method uses for that bone
    (``skeleton.capsule_radius`` of its class) times the character's size (A 2.0, B 1.0) from
    the retargeted bone, at the first, middle and last frame: a wrong bind pose, weight or
    radius moves them off."""
    from mcmr.present.export import load_run

    cfg, _ = load_run(run)
    radius = {j: cfg.skeleton.capsule_radius[c] for j, c in cfg.skeleton.bone_class.items()}
    g, blob = _load(run / "export" / "retargeted.glb")
    WR, WT = _world(g, blob)
    n = WT.shape[0]
    checked = 0
    for nd in (nd for nd in g.nodes if nd.mesh is not None):
        size = 2.0 if nd.skin == 0 else 1.0
        prim = g.meshes[nd.mesh].primitives[0]
        V = _accessor(g, blob, prim.attributes.POSITION).astype(float)
        J = _accessor(g, blob, prim.attributes.JOINTS_0)[:, 0]
        W = _accessor(g, blob, prim.attributes.WEIGHTS_0)
        assert np.allclose(W.sum(axis=1), 1.0)
        skin = g.skins[nd.skin]
        ibm = _accessor(g, blob, skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
        joints = np.asarray(skin.joints)
        for f in (0, n // 2, n - 1):
            M = np.tile(np.eye(4), (len(joints), 1, 1))
            M[:, :3, :3] = WR[f, joints]
            M[:, :3, 3] = WT[f, joints]
            P = np.einsum("vij,vj->vi", (M @ ibm)[J], np.c_[V, np.ones(len(V))])[:, :3]
            for k, o in enumerate(joints):
                mine = J == k
                if not mine.any():
                    continue
                (bone,) = g.nodes[o].children  # each weighted joint turns one bone
                d = _point_segment(P[mine], WT[f, o], WT[f, bone])
                want = radius[g.nodes[bone].name] * size
                assert np.abs(d - want).max() < 1e-4 * size, g.nodes[bone].name
                checked += int(mine.sum())
    assert checked > 3 * 2 * 19 * 90  # 3 frames, 2 characters, 19 bones of 98 vertices


def test_glb_refuses_non_finite_positions_and_writes_nothing(run, tmp_path, data_dir):
    from mcmr.present.export import character_sources, load_run

    cfg, z = load_run(run, str(data_dir))
    src = character_sources(cfg, z)[0]
    pos = z["positions"][:, z["character"] == 0].copy()
    pos[7, 3] = np.nan
    target = tmp_path / "bad.glb"
    ch = BodyCharacter("A", pos, src, np.full(pos.shape[1], 0.05), "#2ca02c")
    with pytest.raises(McmrError, match=r"bad\.glb: positions of 'A' are not finite"):
        write_glb(target, [ch], 60.0)
    assert not target.exists() and not list(tmp_path.iterdir())


def test_export_writes_the_formats_asked_for_and_nothing_else(run, tmp_path, data_dir):
    r = mcmr("export", str(run), "--format", "glb", "--out", str(tmp_path / "only"),
             env={"MCMR_DATA_DIR": str(data_dir)})  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (tmp_path / "only").iterdir()) == ["retargeted.glb"]
    assert r.stdout.split() == [str(tmp_path / "only" / "retargeted.glb")]


def test_a_failing_format_leaves_no_file_of_the_export(run, tmp_path, data_dir, monkeypatch):
    """All files or none: a GLB that cannot be written leaves no BVH or CSV either."""
    import mcmr.present.export as ex

    def broken(*a, **k):
        raise McmrError("no GLB today")

    monkeypatch.setattr(ex, "write_glb", broken)
    with pytest.raises(McmrError, match="no GLB today"):
        ex.export_run(run, tmp_path / "none", data_dir=str(data_dir))
    assert not (tmp_path / "none").exists() or not list((tmp_path / "none").iterdir())


def test_export_rejects_an_unknown_format(run):
    r = mcmr("export", str(run), "--format", "glb,fbx")
    assert r.returncode != 0
    assert "unknown format(s) ['fbx']" in r.stderr and "Traceback" not in r.stderr


# -- the Khronos glTF-Validator ---------------------------------------------------------------


def test_khronos_validator_finds_no_errors_or_warnings(run):
    node = shutil.which("node")
    if node is None or not VALIDATOR.is_dir():
        _missing("the glTF-Validator is not installed: npm ci --prefix tests/clients")
    glb = run / "export" / "retargeted.glb"
    r = subprocess.run([node, str(CLIENTS / "validate_gltf.mjs"), str(glb)],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    issues = report["issues"]
    assert (issues["numErrors"], issues["numWarnings"]) == (0, 0), issues["messages"][:5]
    info = report["info"]
    assert info["hasSkins"] and info["animationCount"] == 1 and info["totalTriangleCount"] > 0


# -- Blender's own importers -----------------------------------------------------------------


def _blender_read(out: Path, fps: float, files: list[Path]) -> dict[str, np.ndarray]:
    if not BLENDER_PYTHON.is_file():
        _missing(
            f"no Blender Python at {BLENDER_PYTHON}: python3 -m venv .venv-blender && "
            ".venv-blender/bin/pip install -r tests/clients/requirements-blender.txt "
            "(or set MCMR_BLENDER_PYTHON)"
        )
    r = subprocess.run(
        [str(BLENDER_PYTHON), str(CLIENTS / "blender_read.py"), str(out), "--fps", str(fps),
         *map(str, files)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    with np.load(out) as b:
        return {k: b[k] for k in b.files}


def _from_blender(b: np.ndarray) -> np.ndarray:
    """Blender's +Z-up world (both importers turn +Y up into +Z up) into mcmr's +Y up."""
    return np.stack([b[..., 0], b[..., 2], -b[..., 1]], axis=-1)


def _worst_joint_error(z, bones: dict[str, np.ndarray]) -> tuple[float, int]:
    """Largest distance (m) of any joint at any frame from retargeted.npz, and frames read.
    A joint is its bone's head; a kept end site (``Head_End``) is its parent bone's tail."""
    names, parents = z["joint_names"], z["parents"]
    n = z["positions"].shape[0]
    assert len(bones["frames"]) == n
    worst = 0.0
    for j, nm in enumerate(names):
        arm = str(z["character_names"][z["character"][j]])
        key = f"{arm}/{nm}/head"
        if key not in bones:
            key = f"{arm}/{names[parents[j]]}/tail"
        got = _from_blender(bones[key])
        worst = max(worst, float(np.linalg.norm(got - z["positions"][:, j], axis=1).max()))
    return worst, n


@pytest.mark.blender
def test_blender_imports_the_glb_with_every_joint_within_a_millimetre(run, tmp_path):
    z = np.load(run / "retargeted.npz")
    glb = run / "export" / "retargeted.glb"
    bones = _blender_read(tmp_path / "glb.npz", float(z["fps"]), [glb])
    arms = {k.split("/")[0] for k in bones if "/" in k}
    assert arms == {str(n) for n in z["character_names"]}  # one armature per character, by name
    worst, n = _worst_joint_error(z, bones)
    assert n == 116 and worst < 1e-3


@pytest.mark.blender
def test_blender_imports_the_bvh_with_every_joint_within_a_millimetre(run, tmp_path):
    z = np.load(run / "retargeted.npz")
    files = [run / "export" / f"{c}.bvh" for c in z["character_names"]]
    bones = _blender_read(tmp_path / "bvh.npz", float(z["fps"]), files)
    worst, n = _worst_joint_error(z, bones)
    assert n == 116 and worst < 1e-3
