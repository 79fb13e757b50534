"""ASF/AMC reader: known-answer FK, the CMU files against their cgspeed BVH conversion, errors."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from mcmr.body.joints import JointSelection
from mcmr.core.errors import AsfAmcError, ConfigError
from mcmr.io.asf import CMU_ASF_TO_MB, CMU_MB_ATTACH, parse_amc, parse_asf, read_asf_amc
from mcmr.io.motion_file import LoadOptions, load_motion, motion_from_bvh

CMU = 0.056444

# Two bones along +X: a (length 2, no axis), b (length 1, axis Rx(90), dof rz only).
ASF = """# test skeleton
:version 1.10
:name test
:units
  mass 1.0
  length 1.0
  angle deg
:documentation
   free text, skipped
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name a
     direction 1 0 0
     length 2
     axis 0 0 0 XYZ
    dof rx ry rz
    limits (-180.0 180.0)
           (-180.0 180.0)
           (-180.0 180.0)
  end
  begin
     id 2
     name b
     direction 1 0 0
     length 1
     axis 90 0 0 XYZ
    dof rz
    limits (-180.0 180.0)
  end
:hierarchy
  begin
    root a
    a b
  end
"""

AMC = """#!OML:ASF test.asf
:FULLY-SPECIFIED
:DEGREES
1
root 1 0 0 0 0 0
a 0 0 90
b 0
2
root 0 0 0 0 0 0
a 0 0 0
b 90
3
root 0 0 0 0 0 90
a 0 0 0
b 0
"""
# Joints root, a (at a's start), b (at a's end), b_End (b's end).
EXPECTED = np.array(
    [
        # a: Rz(90) turns its vector (2,0,0) to (0,2,0), b follows: (1,0,0) -> (0,1,0)
        [[1, 0, 0], [1, 0, 0], [1, 2, 0], [1, 3, 0]],
        # b: C Rz(90) C^-1 with C = Rx(90) is a 90 deg turn about -Y: (1,0,0) -> (0,0,1)
        [[0, 0, 0], [0, 0, 0], [2, 0, 0], [2, 0, 1]],
        # root Rz(90) turns everything: x -> y
        [[0, 0, 0], [0, 0, 0], [0, 2, 0], [0, 3, 0]],
    ],
    dtype=float,
)
ALL = JointSelection(end_sites=("b",), merge_coincident=False)


def _motion(asf: str = ASF, amc: str = AMC):
    data = parse_amc(amc, parse_asf(asf, "t.asf"), "t.amc")
    return data, motion_from_bvh(data, LoadOptions(), ALL)


def test_known_answer_fk():
    data, m = _motion()
    assert data.names == ("root", "a", "b", "b_End")
    assert list(data.parents) == [-1, 0, 1, 2]
    assert m.fps == 120.0
    np.testing.assert_allclose(m.positions, EXPECTED, atol=1e-12)


def test_crlf_equals_lf():
    lf, _ = _motion()
    crlf, _ = _motion(ASF.replace("\n", "\r\n"), AMC.replace("\n", "\r\n"))
    assert crlf.names == lf.names
    np.testing.assert_array_equal(crlf.quats, lf.quats)
    np.testing.assert_array_equal(crlf.translations, lf.translations)


def test_radians_equal_degrees():
    def to_rad(line: str) -> str:
        toks = line.split()
        if len(toks) < 2 or line.startswith("#"):
            return line
        vals = [float(t) for t in toks[1:]]
        if toks[0] == "root":
            vals[3:] = np.deg2rad(vals[3:])
        else:
            vals = np.deg2rad(vals)
        return " ".join([toks[0], *(repr(float(v)) for v in vals)])

    rad = "\n".join(to_rad(ln) for ln in AMC.replace(":DEGREES", ":RADIANS").splitlines())
    _, m = _motion(amc=rad)
    np.testing.assert_allclose(m.positions, EXPECTED, atol=1e-12)
    # the ASF's own angles in radians too
    asf_rad = ASF.replace("angle deg", "angle rad")
    asf_rad = asf_rad.replace("axis 90 0 0", f"axis {np.pi / 2!r} 0 0")
    _, m = _motion(asf=asf_rad, amc=rad.replace(":RADIANS\n", ""))
    np.testing.assert_allclose(m.positions, EXPECTED, atol=1e-12)


def test_load_motion_finds_skeleton(tmp_path):
    (tmp_path / "07.asf").write_text(ASF)
    (tmp_path / "07_03.amc").write_text(AMC)
    m = load_motion(tmp_path / "07_03.amc", LoadOptions(drop_first_frame=True), ALL)
    np.testing.assert_allclose(m.positions, EXPECTED[1:], atol=1e-12)
    # the single .asf of a directory when the subject name does not match
    (tmp_path / "07.asf").rename(tmp_path / "other.asf")
    m = load_motion(tmp_path / "07_03.amc", LoadOptions(source_fps=60.0, fps=30.0), ALL)
    assert m.fps == 30.0 and m.n_frames == 2
    (tmp_path / "more.asf").write_text(ASF)
    with pytest.raises(ConfigError, match=r"07_03\.amc.*07\.asf"):
        load_motion(tmp_path / "07_03.amc", LoadOptions())
    (tmp_path / "x.c3d").write_text("")
    with pytest.raises(ConfigError, match=r"x\.c3d"):
        load_motion(tmp_path / "x.c3d", LoadOptions())


# --- errors: each names the file and the line --------------------------------------------------


def _line_of(text: str, needle: str, nth: int = 0) -> int:
    hits = [i + 1 for i, ln in enumerate(text.splitlines()) if ln.strip() == needle]
    return hits[nth]


def _amc_error(amc: str) -> str:
    with pytest.raises(AsfAmcError) as e:
        parse_amc(amc, parse_asf(ASF, "t.asf"), "t.amc")
    return str(e.value)


def _asf_error(asf: str) -> str:
    with pytest.raises(AsfAmcError) as e:
        parse_asf(asf, "t.asf")
    return str(e.value)


def test_error_unknown_bone():
    amc = AMC.replace("b 90\n", "b 90\nzz 1 2 3\n")
    msg = _amc_error(amc)
    assert f"t.amc:{_line_of(amc, 'zz 1 2 3')}:" in msg and "'zz'" in msg


def test_error_wrong_dof_count():
    amc = AMC.replace("b 90\n", "b 90 1\n")
    msg = _amc_error(amc)
    assert f"t.amc:{_line_of(amc, 'b 90 1')}:" in msg
    assert "'b'" in msg and "expected 1, got 2" in msg


def test_error_missing_frame():
    amc = AMC + "5\nroot 0 0 0 0 0 0\na 0 0 0\nb 0\n"
    msg = _amc_error(amc)
    assert f"t.amc:{_line_of(amc, '5')}:" in msg and "frame 5 follows frame 3" in msg


def test_error_non_numeric():
    amc = AMC.replace("a 0 0 90", "a 0 x 90")
    msg = _amc_error(amc)
    assert f"t.amc:{_line_of(amc, 'a 0 x 90')}:" in msg and "non-numeric" in msg and "'a'" in msg


def test_error_bone_missing_in_frame():
    amc = AMC.replace("b 90\n", "")
    msg = _amc_error(amc)
    assert f"t.amc:{_line_of(amc, '3')}:" in msg and "frame 2" in msg and "'b'" in msg


def test_error_truncated():
    # AMC cut inside the last frame
    amc = AMC[: AMC.rindex("b 0")]
    msg = _amc_error(amc)
    assert "t.amc:" in msg and "frame 3" in msg and "'b'" in msg
    amc = AMC[: AMC.rindex("b 0") + 1]  # "b" without its value
    msg = _amc_error(amc)
    assert f"t.amc:{len(amc.splitlines())}:" in msg and "expected 1, got 0" in msg
    # ASF cut inside a bone block
    asf = ASF[: ASF.index("     length 1")]
    msg = _asf_error(asf)
    assert f"t.asf:{len(asf.splitlines())}:" in msg and "unexpected end of file" in msg
    with pytest.raises(AsfAmcError, match="no frames"):
        parse_amc(":FULLY-SPECIFIED\n", parse_asf(ASF, "t.asf"), "t.amc")


def test_error_hierarchy_cycle():
    extra = "  begin\n     name c\n     direction 0 1 0\n     length 1\n  end\n:hierarchy"
    asf = ASF.replace(":hierarchy", extra, 1).replace("    a b\n", "    b c\n    c b\n")
    msg = _asf_error(asf)
    assert f"t.asf:{_line_of(asf, 'c b')}:" in msg or f"t.asf:{_line_of(asf, 'b c')}:" in msg
    assert "cycle" in msg
    assert "b -> c -> b" in msg or "c -> b -> c" in msg


def test_error_hierarchy_undefined_bone():
    asf = ASF.replace("    a b\n", "    a q\n")
    msg = _asf_error(asf)
    assert f"t.asf:{_line_of(asf, 'a q')}:" in msg and "'q'" in msg
    asf = ASF.replace("    a b\n", "    a b\n    zz a\n")
    msg = _asf_error(asf)
    assert f"t.asf:{_line_of(asf, 'zz a')}:" in msg and "'zz'" in msg


def test_error_missing_file(tmp_path):
    with pytest.raises(AsfAmcError, match="file not found"):
        read_asf_amc(tmp_path / "01_01.amc")


# --- the CMU files ------------------------------------------------------------------------------

LEGS_SPINE = (
    "Hips",
    "LHipJoint",
    "LeftUpLeg",
    "LeftLeg",
    "LeftFoot",
    "LeftToeBase",
    "LeftToeBase_End",
    "RHipJoint",
    "RightUpLeg",
    "RightLeg",
    "RightFoot",
    "RightToeBase",
    "RightToeBase_End",
    "LowerBack",
    "Spine",
    "Spine1",
)
ABOVE = ("Neck1", "Head", "Head_End", "LeftArm", "LeftForeArm", "LeftHand", "RightArm", "RightHand")


def test_20_11_matches_cgspeed_bvh(data_dir: Path, record_property):
    ends = ("LeftToeBase", "RightToeBase", "Head", "LeftHandIndex1", "RightHandIndex1")
    sel = JointSelection(end_sites=ends, merge_coincident=False)
    bvh = load_motion(
        data_dir / "cmu_cgspeed_mb2010/20_11.bvh", LoadOptions(unit=CMU, drop_first_frame=True), sel
    )
    amc = load_motion(
        data_dir / "cmu_asf_amc/20_11.amc", LoadOptions(unit=CMU, rename=CMU_ASF_TO_MB), sel
    )
    assert bvh.fps == amc.fps == 120.0
    assert amc.positions.shape == bvh.positions.shape == (232, 36, 3)
    a = {n: amc.positions[:, k] for k, n in enumerate(amc.skeleton.names)}
    b = {n: bvh.positions[:, k] for k, n in enumerate(bvh.skeleton.names)}
    assert set(a) == set(b)
    diff = max(float(np.linalg.norm(a[n] - b[n], axis=-1).max()) for n in LEGS_SPINE)
    # The BVH stores 4 decimals: its root position is off the AMC's by up to 5e-5 units
    # (2.8e-6 m per axis) and its angles by 5e-5 deg; measured 4.7e-6 m.
    record_property("legs_spine_max_diff_m", diff)
    assert diff < 1e-5
    rel = max(
        float(np.linalg.norm((a[n] - a["Hips"]) - (b[n] - b["Hips"]), axis=-1).max())
        for n in LEGS_SPINE
    )
    assert rel < 5e-6
    # Above Spine1 the BVH lacks the thorax bone: the rest is shifted (rigidly, ~0.128 m).
    shift = np.stack([np.linalg.norm(a[n] - b[n], axis=-1) for n in ABOVE])
    lo, hi = float(shift.min()), float(shift.max())
    record_property("thorax_shift_m", (lo, hi))
    print(f"legs/spine max diff {diff:.2e} m; thorax shift above Spine1 {lo:.4f}-{hi:.4f} m")
    assert 0.05 < lo <= hi < 0.2


def test_20_11_cmu_mb_selection(data_dir: Path, conf_dir: Path):
    """With the cgspeed selection the ASF character has the cgspeed joints plus Neck, and rigid
    bones; the high_five_asf sequence config spells out the same rename and attach maps."""
    skel = yaml.safe_load((conf_dir / "skeleton/cmu_mb.yaml").read_text())
    sel = JointSelection(drop=skel["drop"], end_sites=skel["end_sites"])
    bvh = load_motion(
        data_dir / "cmu_cgspeed_mb2010/20_11.bvh", LoadOptions(unit=CMU, drop_first_frame=True), sel
    )
    opts = LoadOptions(unit=CMU, rename=CMU_ASF_TO_MB, attach=CMU_MB_ATTACH)
    amc = load_motion(data_dir / "cmu_asf_amc/20_11.amc", opts, sel)
    names = amc.skeleton.names
    assert set(names) == set(bvh.skeleton.names) | {"Neck"}
    parent = {n: names[p] for n, p in zip(names, amc.skeleton.parents, strict=True) if p >= 0}
    assert parent["Neck"] == "Spine1" and parent["Neck1"] == "Neck" and parent["LeftArm"] == "Neck"
    bones = amc.skeleton.bones
    lengths = np.linalg.norm(amc.positions[:, bones[:, 0]] - amc.positions[:, bones[:, 1]], axis=-1)
    assert np.ptp(lengths, axis=0).max() < 1e-9
    seq = yaml.safe_load((conf_dir / "sequence/high_five_asf.yaml").read_text())
    a = seq["sequence"]["characters"][0]
    assert a["file"] == "cmu_asf_amc/20_11.amc" and a["drop_first_frame"] is False
    assert a["rename"] == CMU_ASF_TO_MB and a["attach"] == CMU_MB_ATTACH


def test_60_01_fk_and_floor(data_dir: Path, record_property):
    amc = data_dir / "cmu_asf_amc/60_01.amc"
    if not amc.is_file():
        pytest.skip("60_01.amc absent")
    sel = JointSelection(end_sites=("ltoes", "rtoes"), merge_coincident=False)
    m = load_motion(amc, LoadOptions(unit=CMU, source_fps=60.0), sel)
    assert m.n_frames == 2242 and m.fps == 60.0
    assert np.isfinite(m.positions).all()
    low = m.positions[..., 1].min(axis=1)
    within5 = float(np.mean(np.abs(low) < 0.05))
    within7 = float(np.mean(np.abs(low) < 0.07))
    record_property("floor_within_5cm", within5)
    print(
        f"60_01 lowest joint: median {np.median(low):.3f} m, within 5 cm {within5:.1%}, "
        f"within 7 cm {within7:.1%}"
    )
    # The dancer's lowest joint centre (toe) sits 3-6 cm above y = 0 (median 4.7 cm): only 65%
    # of frames are within 5 cm, 96% within 7 cm.
    assert abs(float(np.median(low))) < 0.05
    assert within7 >= 0.8
