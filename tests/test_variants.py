"""Stress variants of the cgspeed clips (mcmr.experiments.variants): every transform keeps the
motion exact.

The real-data tests take ``data_dir`` (conftest: skip when MCMR_DATA_DIR is absent, fail on CI).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mcmr.body.joints import JointSelection
from mcmr.body.kinematics import forward_kinematics
from mcmr.core.errors import BvhError, ConfigError
from mcmr.experiments import variants as V
from mcmr.io.bvh import local_transforms, parse_bvh, read_bvh
from mcmr.io.motion_file import LoadOptions, load_motion, source_frames

CMU = 0.056444
ALL = JointSelection(merge_coincident=False)  # every joint, no end sites
TOL = 1e-6  # metres


@pytest.fixture(scope="module", params=["20_11.bvh", "18_01.bvh"])
def clip(request, data_dir) -> Path:
    return data_dir / "cmu_cgspeed_mb2010" / request.param


@pytest.fixture(scope="module")
def orig(clip):
    """The clip's motion as the project loads it: metres, +Y up, T-pose row dropped."""
    return load_motion(clip, LoadOptions(unit=CMU, drop_first_frame=True), ALL)


@pytest.fixture(scope="module")
def orig30(clip):
    return load_motion(clip, LoadOptions(unit=CMU, drop_first_frame=True, fps=30), ALL)


def _write_load(tmp_path: Path, data, options: LoadOptions, name: str = "v.bvh"):
    return load_motion(V.write_bvh_data(tmp_path / name, data), options, ALL)


def _shared_error(variant, original, rename: dict[str, str], skip=()) -> tuple[int, float]:
    """(number of joints compared, max position difference in metres) over the joints of
    ``variant`` that exist in ``original`` under the name ``rename`` maps back to."""
    back = {new: old for old, new in rename.items()}
    names = list(original.skeleton.names)
    assert variant.positions.shape[0] == original.positions.shape[0]
    k, err = 0, 0.0
    for j, n in enumerate(variant.skeleton.names):
        old = back.get(n, n)
        if n in skip or old not in names:
            continue
        d = np.abs(variant.positions[:, j] - original.positions[:, names.index(old)]).max()
        k, err = k + 1, max(err, float(d))
    return k, err


def _pos(motion, name: str) -> np.ndarray:
    return motion.positions[:, list(motion.skeleton.names).index(name)]


# --------------------------------------------------------------------------- real data


def test_round_trip(clip, tmp_path):
    data = read_bvh(clip)
    back = read_bvh(V.write_bvh_data(tmp_path / "rt.bvh", data))
    assert back.names == data.names and back.channels == data.channels
    np.testing.assert_array_equal(back.parents, data.parents)
    np.testing.assert_array_equal(back.is_end_site, data.is_end_site)
    np.testing.assert_allclose(back.offsets, data.offsets, rtol=0, atol=1e-7)
    np.testing.assert_allclose(back.frames, data.frames, rtol=0, atol=1e-7)
    assert back.frame_time == data.frame_time and back.fps == 120.0
    assert V.bvh_text(back) == V.bvh_text(data)


def test_cgspeed_identity_joints(clip):
    # SOURCES.md lists zero OFFSETs; the shoulders' channels are also zero on every row.
    assert V.identity_joints(read_bvh(clip)) == [
        "LHipJoint",
        "RHipJoint",
        "LeftShoulder",
        "RightShoulder",
    ]


def test_smpl_like_exact(clip, orig, tmp_path):
    v = V.smpl_like(V.drop_first_row(read_bvh(clip)))
    assert v.names == V.SMPL_LIKE_NAMES and len(v.names) == 22 and not v.is_end_site.any()
    m = _write_load(tmp_path, v, LoadOptions(unit=CMU), "smpl.bvh")
    assert m.skeleton.names == V.SMPL_LIKE_NAMES
    k, err = _shared_error(m, orig, V.SMPL_LIKE_RENAME)
    assert k == 22 and err <= TOL


def test_lie_down_is_the_pose_turned_onto_the_floor(clip, tmp_path):
    """Every frame the source's pose turned a quarter about X through the root, the root's
    horizontal path kept, the lowest point (end sites included) at the source's median lowest
    point; the written file reads back to it (1e-6 m)."""
    d = V.drop_first_row(read_bvh(clip))
    v = V.lie_down(d, (0.6, 0.8))
    src, out = _fk(d, CMU), _fk(v, CMU)
    root = int(np.flatnonzero(d.parents < 0)[0])
    R = V.lying_turn((0.6, 0.8)).as_matrix()
    np.testing.assert_allclose(R @ [0, 1, 0], [0.6, 0, 0.8], atol=1e-12)  # up -> the head's way
    want = (src - src[:, root : root + 1]) @ R.T
    np.testing.assert_allclose(out - out[:, root : root + 1], want, rtol=0, atol=TOL)
    np.testing.assert_allclose(out[:, root, [0, 2]], src[:, root, [0, 2]], rtol=0, atol=TOL)
    low = out[..., 1].min(axis=1)
    np.testing.assert_allclose(low, np.median(src[..., 1].min(axis=1)), rtol=0, atol=TOL)
    # lying: the head is as low as the hips (within a body's depth), not a body's height above
    head = list(d.names).index("Head")
    assert np.abs(out[:, head, 1] - out[:, root, 1]).max() < 0.35
    assert (src[:, head, 1] - src[:, root, 1]).min() > 0.4
    # the body's up (hips to head) points along the head's direction, horizontally
    up = out[:, head] - out[:, root]
    assert (up[:, 0] * 0.6 + up[:, 2] * 0.8).min() > 0.3
    m = _write_load(tmp_path, v, LoadOptions(unit=CMU), "lying.bvh")
    j = [list(v.names).index(n) for n in m.skeleton.names]
    np.testing.assert_allclose(m.positions, out[:, j], rtol=0, atol=TOL)


def test_lab_like_exact(clip, orig, tmp_path):
    data = V.drop_first_row(read_bvh(clip))
    v = V.lab_like(data)
    assert v.names == V.LAB_LIKE_NAMES and len(v.names) == 27 and not v.is_end_site.any()
    m = _write_load(tmp_path, v, LoadOptions(unit=CMU), "lab.bvh")
    new = {f"{s}{j}" for s in ("Left", "Right") for j in ("Shoulder", "HandEnd", "HandThumb1")}
    k, err = _shared_error(m, orig, V.LAB_LIKE_RENAME, skip=new)
    assert k == 21 and err <= TOL
    # Four spine joints between Hips and Neck; Head a leaf.
    p = list(m.skeleton.parents)
    chain, j = [], list(m.skeleton.names).index("Neck")
    while p[j] >= 0:
        j = p[j]
        chain.append(m.skeleton.names[j])
    assert chain == ["Spine3", "Spine2", "Spine1", "Spine", "Hips"]
    assert list(m.skeleton.names).index("Head") not in p
    # The new clavicle joint sits 0.2 along the cgspeed clavicle bone, from the chest.
    opts = LoadOptions(unit=CMU, drop_first_frame=True)
    frames = source_frames(read_bvh(clip), opts, ALL)
    onames = list(frames.motion.skeleton.names)
    for s, thumb in (("Left", "LThumb"), ("Right", "RThumb")):
        chest, arm = _pos(orig, "Spine1"), _pos(orig, f"{s}Arm")
        expect = chest + V.LAB_CLAVICLE_FRACTION * (arm - chest)
        assert np.abs(_pos(m, f"{s}Shoulder") - expect).max() <= TOL
        assert np.linalg.norm(_pos(m, f"{s}Shoulder") - chest, axis=1).min() > 0.02
        # HandEnd / HandThumb1 move rigidly with the hand, 0.09 m / 0.03 m from it, 45 deg apart.
        hand = _pos(m, f"{s}Hand")
        end, th = _pos(m, f"{s}HandEnd") - hand, _pos(m, f"{s}HandThumb1") - hand
        np.testing.assert_allclose(np.linalg.norm(end, axis=1), 0.09, rtol=0, atol=TOL)
        np.testing.assert_allclose(np.linalg.norm(th, axis=1), 0.03, rtol=0, atol=TOL)
        cos = np.einsum("na,na->n", end, th) / (0.09 * 0.03)
        np.testing.assert_allclose(cos, np.cos(np.radians(45.0)), rtol=0, atol=1e-4)
        # ... along the dropped index finger's OFFSET in the hand's frame (the source's FK).
        u = data.offsets[data.names.index(f"{s}HandIndex1")]
        G = frames.joint_frames[:, onames.index(f"{s}Hand")]
        expect = np.einsum("nab,b->na", G, 0.09 * u / np.linalg.norm(u))
        assert np.abs(end - expect).max() <= TOL
        t = data.offsets[data.names.index(f"{thumb}_End")]
        thumb_world = np.einsum("nab,b->na", G, t / np.linalg.norm(t))
        assert (np.einsum("na,na->n", th, thumb_world) / 0.03).min() > 0.999


def test_z_up_metres(clip, orig, tmp_path):
    v = V.to_units_and_up(V.drop_first_row(read_bvh(clip)), CMU, "z")
    assert v.channels[0] == ("Xposition", "Yposition", "Zposition") + V._ZYX
    shin = np.linalg.norm(v.offsets[v.names.index("LeftLeg")])
    assert 0.3 < shin < 0.6  # metres now
    path = V.write_bvh_data(tmp_path / "z.bvh", v)
    m = load_motion(path, LoadOptions(unit=1, up_axis="z"), ALL)
    k, err = _shared_error(m, orig, {})
    assert k == 31 and err <= TOL
    # The file really is Z-up: its z is the height; read as Y-up it is a different motion.
    raw = load_motion(path, LoadOptions(unit=1), ALL)
    np.testing.assert_allclose(raw.positions[..., 2], orig.positions[..., 1], rtol=0, atol=TOL)
    assert np.abs(raw.positions[..., 1] - orig.positions[..., 1]).max() > 0.5


@pytest.mark.parametrize("fps", [30.0, 50.0])
def test_resample(clip, tmp_path, fps):
    v = V.resample(V.drop_first_row(read_bvh(clip)), fps)
    assert v.fps == fps
    m = _write_load(tmp_path, v, LoadOptions(unit=CMU), "r.bvh")
    ref = load_motion(clip, LoadOptions(unit=CMU, drop_first_frame=True, fps=fps), ALL)
    assert m.fps == fps and m.n_frames == ref.n_frames
    k, err = _shared_error(m, ref, {})
    assert k == 31 and err <= TOL
    if fps == 50.0:  # slerp, not the nearest source frame: the interpolated frames differ
        near = load_motion(clip, LoadOptions(unit=CMU, drop_first_frame=True), ALL)
        idx = np.rint(np.arange(m.n_frames) * 120.0 / fps).astype(int)
        assert np.abs(m.positions - near.positions[idx]).max() > 1e-3


@pytest.mark.parametrize("rig", ["smpl_like", "lab_like"])
def test_make_variant_all_options(clip, orig30, tmp_path, rig):
    out = V.make_variant(clip, tmp_path / f"{rig}.bvh", rig=rig, fps=30, z_up_metres=True)
    assert out == tmp_path / f"{rig}.bvh"
    m = load_motion(out, LoadOptions(unit=1, up_axis="z"), ALL)
    assert m.fps == 30.0 and m.n_frames == orig30.n_frames
    rename = V.SMPL_LIKE_RENAME if rig == "smpl_like" else V.LAB_LIKE_RENAME
    skip = {"LeftShoulder", "RightShoulder"} if rig == "lab_like" else set()
    k, err = _shared_error(m, orig30, rename, skip)
    assert k == (22 if rig == "smpl_like" else 21) and err <= TOL


def test_order_does_not_matter(clip):
    d = V.drop_first_row(read_bvh(clip))
    a = V.resample(V.to_units_and_up(V.smpl_like(d), CMU), 50)
    b = V.smpl_like(V.to_units_and_up(V.resample(d, 50), CMU))
    assert a.names == b.names
    assert np.abs(_fk(a) - _fk(b)).max() <= 1e-9


# --------------------------------------------------------------------------- synthetic


SMALL = """HIERARCHY
ROOT Root
{
  OFFSET 1 2 3
  CHANNELS 4 Yposition Xrotation Zrotation Yrotation
  JOINT Ref
  {
    OFFSET 0 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT A
    {
      OFFSET 0 1 0
      CHANNELS 3 Xrotation Yrotation Zrotation
      JOINT B
      {
        OFFSET 0.5 1 0
        CHANNELS 1 Zrotation
        End Site
        {
          OFFSET 0 0.5 0
        }
      }
    }
    JOINT C
    {
      OFFSET 1 0 0
      CHANNELS 2 Xposition Zrotation
      End Site
      {
        OFFSET 1 0 0
      }
    }
  }
}
MOTION
Frames: 5
Frame Time: 0.1
0.5 10 20 30  0 0 0  5 -40 170  10  0.1 -20
0.6 15 25 35  0 0 0  10 -50 175  20  0.2 -30
0.7 20 30 40  0 0 0  15 -60 -179  30  0.3 -40
0.8 25 35 45  0 0 0  20 -70 -170  40  0.4 -50
0.9 30 40 50  0 0 0  25 -80 -160  50  0.5 -60
"""


def _fk(data, unit: float = 1.0) -> np.ndarray:
    rot, trans = local_transforms(data, unit)
    return forward_kinematics(data.parents, rot, trans)[0]


def _fk_named(data, unit: float = 1.0) -> dict[str, np.ndarray]:
    return dict(zip(data.names, np.moveaxis(_fk(data, unit), 1, 0), strict=True))


def _same_fk(a, b, rename=None, atol=1e-9) -> int:
    fa, fb = _fk_named(a), _fk_named(b)
    back = {v: k for k, v in (rename or {}).items()}
    shared = [n for n in fb if back.get(n, n) in fa]
    for n in shared:
        np.testing.assert_allclose(fb[n], fa[back.get(n, n)], rtol=0, atol=atol, err_msg=n)
    return len(shared)


@pytest.fixture
def small():
    return parse_bvh(SMALL, "small.bvh")


def test_small_round_trip_and_structure_ops(small):
    back = parse_bvh(V.bvh_text(small))
    assert back.names == small.names
    np.testing.assert_allclose(back.frames, small.frames, atol=1e-7)
    assert V.identity_joints(small) == ["Ref"]
    r = V.remove_identity_joints(small)
    assert r.names == ("Root", "A", "B", "B_End", "C", "C_End") and _same_fk(small, r) == 6
    s = V.split_bone(small, "B", "AB", 0.25)
    assert s.names[s.names.index("B") - 1] == "AB" and _same_fk(small, s) == 7
    f0 = _fk_named(small)
    np.testing.assert_allclose(_fk_named(s)["AB"], 0.75 * f0["A"] + 0.25 * f0["B"], atol=1e-12)
    e = V.split_bone(small, "B_End", "Tip", 0.5)  # an end site's bone too
    assert "Tip_End" in e.names and "B_End" not in e.names and _same_fk(small, e) == 6
    leaf = V.add_leaf(small, "A", "Extra", [0.0, 0.0, 2.0])
    assert leaf.names[-1] == "C_End" and leaf.names[leaf.names.index("B_End") + 1] == "Extra"
    dist = np.linalg.norm(_fk_named(leaf)["Extra"] - _fk_named(leaf)["A"], axis=1)
    np.testing.assert_allclose(dist, 2.0, atol=1e-12)
    assert V.drop_end_sites(small, {"B"}).names == ("Root", "Ref", "A", "B", "C", "C_End")
    d = V.drop_subtrees(small, ["A"])
    assert d.names == ("Root", "Ref", "C", "C_End") and d.frames.shape == (5, 9)
    n = V.rename(small, {"A": "B", "B": "A"})  # simultaneous
    assert n.names == ("Root", "Ref", "B", "A", "A_End", "C", "C_End")
    assert parse_bvh(V.bvh_text(n)).names == n.names


def test_small_units_up_and_resample(small):
    z = V.to_units_and_up(small, 0.01, "z")
    # The root had only a Yposition channel: it gets all three positions and three rotations.
    pos = ("Xposition", "Yposition", "Zposition")
    assert z.channels[0] == (*pos, "Xrotation", "Zrotation", "Yrotation")
    C = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])  # to_canonical('z')
    back = parse_bvh(V.bvh_text(z))
    np.testing.assert_allclose(_fk(back) @ C.T, _fk(small, 0.01), atol=1e-9)
    r = V.resample(small, 25.0)
    assert r.n_frames == 11 and r.fps == 25.0 and r.channels[3] == V._ZYX  # B: 1 -> 3 channels
    assert r.channels[5] == ("Xposition", "Zrotation", "Yrotation", "Xrotation")  # C
    # Nodes of the 10 fps input (every 2.5th output frame) come back exactly.
    np.testing.assert_allclose(_fk(r)[::5], _fk(small)[::2], atol=1e-9)
    xpos = r.frames[:, r.channel_start[5]]  # interpolated linearly
    np.testing.assert_allclose(xpos, np.linspace(0.1, 0.5, 11), atol=1e-12)


def test_errors_name_the_joint(small):
    with pytest.raises(BvhError, match="'A'.*not an identity joint"):
        V.remove_identity_joints(small, ["A"])
    with pytest.raises(ConfigError, match="'Nope'"):
        V.rename(small, {"Nope": "x"})
    with pytest.raises(ConfigError, match="several joints"):
        V.rename(small, {"A": "C"})
    with pytest.raises(ConfigError, match="end site 'B_End'"):
        V.rename(small, {"B_End": "x"})
    with pytest.raises(ConfigError, match="'Root'"):
        V.split_bone(small, "Root", "x")
    with pytest.raises(ConfigError, match="'A'"):
        V.add_leaf(small, "Root", "A", [0, 0, 0])
    with pytest.raises(ConfigError, match="invalid"):
        V.rename(small, {"A": "two  spaces"})
    with pytest.raises(BvhError, match="smpl_like needs the cgspeed CMU joints"):
        V.smpl_like(small)
    with pytest.raises(ConfigError, match="rig must be one of"):
        V.make_variant(Path("x.bvh"), Path("y.bvh"), rig="smpl")
    one = small
    for _ in range(4):
        one = V.drop_first_row(one)
    with pytest.raises(BvhError, match="none left"):
        V.drop_first_row(one)
