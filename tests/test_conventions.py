"""Another lab's conventions, declared in config: a Z-up, metre-unit BVH pair with non-CMU joint
names (made here from the CMU high-five pair) retargets to the original pair's positions, with
only the body parts inferred from the topology (no hand-written skeleton maps)."""

import re

import numpy as np
import pytest
from helpers import mcmr, without_maps
from scipy.spatial.transform import Rotation

from mcmr.core.conventions import CMU_UNIT_M, to_canonical
from mcmr.experiments.compose import compose_run_config
from mcmr.experiments.pipeline import load_scene, solve

EMPTY = [
    "skeleton.spine=[]", "skeleton.feet=[]",
    "skeleton.end_effectors=[]", "skeleton.knees=[]", "skeleton.elbows=[]",
    "skeleton.foot_contact.joints=[]",
]  # fmt: skip
FINGERS = ("LeftFingerBase", "LThumb", "RightFingerBase", "RThumb")


def _new(name: str) -> str:
    return f"lab_{name.lower()}"


def zup_metres_renamed(text: str) -> str:
    """The BVH ``text`` (CMU units, +Y up, root channels Xp Yp Zp Zr Yr Xr) turned +Z up, in
    metres, with every joint renamed."""
    C = to_canonical("z").T  # +Y up -> +Z up
    out, motion = [], False
    for line in text.splitlines():
        s = line.strip()
        if motion and s and not s.startswith(("Frames", "Frame Time")):
            v = np.array(s.split(), float)
            p = C @ v[:3] * CMU_UNIT_M
            R = C @ Rotation.from_euler("ZYX", v[3:6], degrees=True).as_matrix()
            v[:3], v[3:6] = p, Rotation.from_matrix(R).as_euler("ZYX", degrees=True)
            out.append(" ".join(f"{x:.10f}" for x in v))
            continue
        if s == "MOTION":
            motion = True
        m = re.match(r"(\s*)(ROOT|JOINT)\s+(\S+)", line)
        if m:
            line = f"{m.group(1)}{m.group(2)} {_new(m.group(3))}"
        m = re.match(r"(\s*)OFFSET\s+(.*)", line)
        if m:
            off = np.array(m.group(2).split(), float) * CMU_UNIT_M
            line = f"{m.group(1)}OFFSET " + " ".join(f"{x:.10f}" for x in off)
        out.append(line)
    return "\n".join(out) + "\n"


@pytest.fixture(scope="module")
def pair(data_dir, tmp_path_factory):
    root = tmp_path_factory.mktemp("lab")
    (root / "data" / "lab").mkdir(parents=True)
    for src, dst in (("20_11", "a"), ("21_11", "b")):
        text = (data_dir / "cmu_cgspeed_mb2010" / f"{src}.bvh").read_text()
        (root / "data" / "lab" / f"{dst}.bvh").write_text(zup_metres_renamed(text))
    r = mcmr("sequence", "add", "lab_pair", "lab/a.bvh", "lab/b.bvh", "--unit", "1",
             "--fps", "60", "--drop-first-frame", "--up-axis", "z", "--conf-dir",
             str(root / "conf"))  # fmt: skip
    assert r.returncode == 0, r.stderr
    return root


def _runs(data_dir, pair, *extra):
    orig = compose_run_config(f"data_dir={data_dir}", *extra)
    drop = "[" + ",".join(_new(f) for f in FINGERS) + "]"
    lab = without_maps(compose_run_config(
        f"data_dir={pair / 'data'}", f"hydra.searchpath=[file://{pair / 'conf'}]",
        "sequence=lab_pair", *EMPTY, f"skeleton.drop={drop}",
        f"skeleton.end_sites=[{_new('Head')}]", *extra,
    ))  # fmt: skip
    return orig, lab


def test_zup_metre_renamed_pair_reads_as_the_original(data_dir, pair):
    orig, lab = _runs(data_dir, pair)
    a = load_scene(orig.sequence, orig.skeleton, orig.data_dir)
    b = load_scene(lab.sequence, lab.skeleton, lab.data_dir)
    assert b.joint_names == tuple(_new(n) if not n.endswith("_End") else
                                  _new(n[:-4]) + "_End" for n in a.joint_names)  # fmt: skip
    assert np.abs(a.positions - b.positions).max() < 1e-6  # metres


@pytest.mark.parametrize("method", ["db_ws", "mcmr"])
def test_zup_metre_renamed_pair_retargets_to_the_same_positions(data_dir, pair, method):
    # the renamed pair was added without --contact: no declared contact pair on either side
    extra = (
        f"method={method}",
        "target.scales=[2.0,1.0]",
        "sequence.stop=80",
        "sequence.contact=null",
    )
    orig, lab = _runs(data_dir, pair, *extra)
    a = load_scene(orig.sequence, orig.skeleton, orig.data_dir)
    b = load_scene(lab.sequence, lab.skeleton, lab.data_dir)
    ra, _ = solve(orig, a)
    rb, _ = solve(lab, b)
    assert rb.stats["converged"]
    assert np.abs(ra.positions - rb.positions).max() < 1e-5


def test_frame_time_override_for_a_file_that_states_the_wrong_rate(data_dir):
    """``source_fps`` replaces the header's rate (CMU 60_01's cgspeed header says 120 fps for
    a 60 fps capture): the same rows, played at the declared rate, then resampled from it."""
    from mcmr.io.motion_file import LoadOptions, load_motion

    path = data_dir / "cmu_cgspeed_mb2010" / "20_11.bvh"
    base = LoadOptions(unit=CMU_UNIT_M, drop_first_frame=True)
    as_is = load_motion(path, base)
    declared = load_motion(path, LoadOptions(unit=CMU_UNIT_M, drop_first_frame=True,
                                             source_fps=60.0))  # fmt: skip
    assert as_is.fps == 120.0 and declared.fps == 60.0
    np.testing.assert_array_equal(as_is.positions, declared.positions)
    # resampled to 30 fps from the declared 60: every other row (232 rows -> 116)
    half = load_motion(path, LoadOptions(unit=CMU_UNIT_M, drop_first_frame=True,
                                         source_fps=60.0, fps=30.0))  # fmt: skip
    assert half.positions.shape[0] == 116
    np.testing.assert_allclose(half.positions, as_is.positions[::2], atol=1e-9)


def left_handed(text: str) -> str:
    """The same motion written in a left-handed frame (x mirrored): offsets and the root's x
    position negated, and every joint's Z and Y rotation channels (cgspeed order Z Y X)."""
    out, motion = [], False
    for line in text.splitlines():
        s = line.strip()
        if motion and s and not s.startswith(("Frames", "Frame Time")):
            v = np.array(s.split(), float)
            v[0] = -v[0]
            v[3::3], v[4::3] = -v[3::3], -v[4::3]  # each joint: Zrot, Yrot, Xrot
            out.append(" ".join(f"{x:.6f}" for x in v))
            continue
        if s == "MOTION":
            motion = True
        m = re.match(r"(\s*)OFFSET\s+(\S+)\s+(\S+)\s+(\S+)", line)
        if m:
            line = f"{m.group(1)}OFFSET {-float(m.group(2)):.6f} {m.group(3)} {m.group(4)}"
        out.append(line)
    return "\n".join(out) + "\n"


def test_left_handed_file_reads_as_the_right_handed_original(data_dir, tmp_path):
    from mcmr.io.motion_file import LoadOptions, load_motion

    src = data_dir / "cmu_cgspeed_mb2010" / "20_11.bvh"
    mirrored = tmp_path / "left.bvh"
    mirrored.write_text(left_handed(src.read_text()))
    opts = LoadOptions(unit=CMU_UNIT_M, drop_first_frame=True)
    a = load_motion(src, opts)
    b = load_motion(mirrored, LoadOptions(unit=CMU_UNIT_M, drop_first_frame=True,
                                          handedness="left"))  # fmt: skip
    assert np.abs(a.positions - b.positions).max() < 1e-5
    # read as right-handed, the mirrored file is the mirror image, not the motion
    c = load_motion(mirrored, opts)
    assert np.abs(a.positions - c.positions).max() > 0.1
