"""ASF/AMC reading (Acclaim skeleton + motion, CMU's native format).

The reader turns an ASF skeleton and an AMC motion into the same joint tree the BVH path uses
(names, parents first, rest offsets, end sites) plus per-frame *local* rotations and
translations, so forward kinematics, frame range, resampling and joint selection are the BVH
path's own code (:mod:`mcmr.io.motion_file`, :mod:`mcmr.io.bvh`).

Conventions (Acclaim, checked against the cgspeed BVH conversion of CMU 20_11):

* Every ASF bone ``b`` becomes a joint at the bone's *start* (its parent's end), named ``b``;
  the root is the joint ``root``. A bone's vector is ``direction * length`` in the ASF (world
  at rest) frame; it is the OFFSET of each of the bone's children, and of an end site
  ``<b>_End`` for a leaf bone. A joint's position is therefore the end of its parent bone.
* The bone's axis ``axis a1 a2 a3 ORDER`` gives ``C_b``: rotations about the axes of ``ORDER``
  by ``a1, a2, a3`` applied in that order to a vector (``XYZ``: ``C = Rz(a3) Ry(a2) Rx(a1)``).
* The AMC values of a bone give ``M_b`` the same way, in the order of its ``dof`` line
  (``dof rx ry rz``: ``M = Rz Ry Rx``); the local rotation is ``L_b = C_b M_b C_b^-1`` and the
  global one ``G_b = G_parent L_b``; the root uses ``orientation`` with its ``axis`` order and
  the rotation channels of its ``order`` line, its translation is ``position + (TX, TY, TZ)``.
* Translation dofs ``tx ty tz`` (in the bone's axis frame, after ``M_b``) and the length dof
  ``l`` (added to ``length``) of a non-root bone move the bone's end, i.e. its children's
  offsets; CMU files have none.
* Angles: the ASF's ``:units angle`` for the ASF; ``:DEGREES`` / ``:RADIANS`` in the AMC header
  for the AMC (default: the ASF's). Lengths stay in file units: the caller's ``unit`` (metres
  per file unit; CMU ``:units length 0.45``: 0.056444) scales them, as for BVH.
* AMC frames carry no frame rate: :data:`DEFAULT_AMC_FPS` (CMU captured at 120 Hz; some trials,
  e.g. subject 60, at 60 Hz: pass ``LoadOptions.source_fps``).

CMU to the cgspeed (MotionBuilder) names: :data:`CMU_ASF_TO_MB` renames the 30 bones and the
root to the 31 cgspeed joint names; since joints sit at bone starts the match is one to one
(``thorax`` -> ``Spine1``, the point where the thorax bone starts; ``lowerneck`` -> ``Neck``, its
end). The cgspeed files give ``Neck`` and ``Left/RightShoulder`` a zero OFFSET where the ASF has
the thorax vector, so there the thorax has no length and everything above ``Spine1`` is about
0.12-0.13 m too low. The thorax decision: the ASF keeps its true geometry, and the thorax bone is
*not* folded away. Merging its end (``Neck``) into ``Spine1`` would make the ``Spine1 -> Neck1``
and ``Spine1 -> Left/RightArm`` bones change length with the lower-neck and clavicle rotations
(0.5%: not rigid, which the solver needs), and collapsing it as cgspeed does would throw away
the 0.13 m. So ``Neck`` (the thorax bone's end) stays a solver joint and the clavicle starts
``Left/RightShoulder``, which sit at the same point, are merged into it
(:data:`CMU_MB_ATTACH`, ``LoadOptions.attach``): with the cgspeed selection (``cmu_mb``) an
ASF character has the usual 20 joints plus ``Neck`` (21), bones ``Spine1 -> Neck`` (thorax),
``Neck -> Neck1`` and ``Neck -> Left/RightArm`` (clavicles), all rigid; a skeleton config
then needs classes for ``Neck`` (``conf/sequence/high_five_asf.yaml`` adds them).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mcmr.core.checks import is_positive
from mcmr.core.errors import AsfAmcError, ConfigError
from mcmr.core.limits import MAX_ABS_VALUE, Limits, check_load
from mcmr.io.readers import register_reader
from mcmr.io.text import MAX_NAME_CHARS, TextLines, open_text

DEFAULT_AMC_FPS: float = 120.0
"""Frame rate assumed for an AMC file (which stores none): CMU's capture rate."""

CMU_ASF_TO_MB: dict[str, str] = {
    "root": "Hips",
    "lhipjoint": "LHipJoint",
    "lfemur": "LeftUpLeg",
    "ltibia": "LeftLeg",
    "lfoot": "LeftFoot",
    "ltoes": "LeftToeBase",
    "rhipjoint": "RHipJoint",
    "rfemur": "RightUpLeg",
    "rtibia": "RightLeg",
    "rfoot": "RightFoot",
    "rtoes": "RightToeBase",
    "lowerback": "LowerBack",
    "upperback": "Spine",
    "thorax": "Spine1",
    "lowerneck": "Neck",
    "upperneck": "Neck1",
    "head": "Head",
    "lclavicle": "LeftShoulder",
    "lhumerus": "LeftArm",
    "lradius": "LeftForeArm",
    "lwrist": "LeftHand",
    "lhand": "LeftFingerBase",
    "lfingers": "LeftHandIndex1",
    "lthumb": "LThumb",
    "rclavicle": "RightShoulder",
    "rhumerus": "RightArm",
    "rradius": "RightForeArm",
    "rwrist": "RightHand",
    "rhand": "RightFingerBase",
    "rfingers": "RightHandIndex1",
    "rthumb": "RThumb",
}
"""CMU ASF bone names (joint at the bone's start) -> cgspeed BVH joint names."""

CMU_MB_ATTACH: dict[str, str] = {"LeftShoulder": "Neck", "RightShoulder": "Neck"}
"""The clavicle starts (cgspeed names), merged into ``Neck``: all three at the thorax's end."""

_DOFS = ("rx", "ry", "rz", "tx", "ty", "tz", "l")
_ROOT_CH = {"TX": "tx", "TY": "ty", "TZ": "tz", "RX": "rx", "RY": "ry", "RZ": "rz"}
_ORDER = re.compile(r"^[XYZ]{3}$")


@dataclass(frozen=True)
class _Bone:
    name: str
    line: int
    vector: np.ndarray  # direction * length, file units
    direction: np.ndarray
    length: float
    axis: Rotation  # C
    dof: tuple[str, ...]


@dataclass(frozen=True)
class AsfSkeleton:
    """A parsed ASF file.

    Attributes:
        path: where it was read from.
        name: the ``:name`` value.
        length_unit, mass_unit: the ``:units`` values (informative; lengths stay in file units).
        angle_degrees: ``:units angle`` is ``deg``.
        root_order: the root's AMC channels (``tx``..``rz``) in the order of ``order``.
        root_position: (3,) ``position``, file units.
        root_axis: C of the root (from ``orientation`` and ``axis``).
        bones: name -> bone, in file order.
        children: name -> child names, in :hierarchy order ("root" included).
        parent: bone name -> parent name ("root" for the root's children).
    """

    path: str
    name: str
    length_unit: float
    mass_unit: float
    angle_degrees: bool
    root_order: tuple[str, ...]
    root_position: np.ndarray
    root_axis: Rotation
    bones: dict[str, _Bone]
    children: dict[str, list[str]]
    parent: dict[str, str]

    def joint_order(self) -> list[str]:
        """The root and every bone, parents first (depth first in :hierarchy order)."""
        out: list[str] = []
        stack = ["root"]
        while stack:
            b = stack.pop()
            out.append(b)
            stack.extend(reversed(self.children.get(b, [])))
        return out

    def dof(self, bone: str) -> tuple[str, ...]:
        return self.root_order if bone == "root" else self.bones[bone].dof


@dataclass(frozen=True)
class AsfAmcData:
    """An ASF skeleton with an AMC motion, as the joint tree and local transforms FK needs.

    The skeleton attributes mirror :class:`mcmr.io.bvh.BvhData` (``names``, ``parents``,
    ``offsets`` in file units, ``is_end_site``); the motion is per-frame local transforms.

    Attributes:
        path: the AMC file (for messages); ``asf_path``: its skeleton.
        quats: (n, J, 4) local rotation quaternions (scipy order x, y, z, w).
        translations: (n, J, 3) local translations, file units (offset, plus the root's
            position channels and any bone translation dofs).
        fps: the assumed frame rate (AMC stores none).
    """

    path: str
    asf_path: str
    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    is_end_site: np.ndarray
    quats: np.ndarray
    translations: np.ndarray
    fps: float = DEFAULT_AMC_FPS
    has_rotations = True

    @property
    def n_frames(self) -> int:
        return int(self.quats.shape[0])

    def local_transforms(
        self, start: int = 0, stop: int | None = None, unit: float = 1.0
    ) -> tuple[Rotation, np.ndarray]:
        """Local rotations (Rotation of shape (n*J,), frame-major) and translations (n, J, 3)
        in metres (times ``unit``) of frames [start, stop)."""
        q = self.quats[start:stop]
        return Rotation.from_quat(q.reshape(-1, 4)), self.translations[start:stop] * unit


class _Lines:
    """The file's lines, streamed (:class:`mcmr.io.text.TextLines`), comments (``#``) and blank
    lines removed, each split into tokens."""

    def __init__(self, src: TextLines) -> None:
        self.src = src
        self.path = src.path
        self.show = src.show

    def peek(self) -> tuple[int, list[str]] | None:
        item = self.src.peek()
        return None if item is None else (item[0], item[1].split())

    def next(self, what: str) -> tuple[int, list[str]]:
        item = self.src.next()
        if item is None:
            raise self.fail(self.last_line(), f"unexpected end of file, expected {what}")
        return item[0], item[1].split()

    def last_line(self) -> int | None:
        """The last line read (at the end of the file: its last line)."""
        return self.src.last

    def fail(self, line: int | None, msg: str) -> AsfAmcError:
        return AsfAmcError(self.path, line, msg)


def _source(text: str | TextLines, path: str) -> _Lines:
    return _Lines(
        TextLines.from_string(text, path, AsfAmcError, comment="#")
        if isinstance(text, str)
        else text
    )


_FRAME_NUMBER = re.compile(r"-?[0-9]{1,12}")
MAX_BONE_FIELDS = 32
"""Most distinct fields in one ASF bone block (the format has about ten)."""


def _nums(lines: _Lines, line: int, toks: list[str], n: int, what: str) -> np.ndarray:
    if len(toks) != n:
        raise lines.fail(line, f"{what} needs {n} numbers, got {len(toks)}")
    try:
        v = np.array([float(t) for t in toks])
    except ValueError:
        raise lines.fail(line, f"{what} has a non-numeric value in {lines.show(toks)}") from None
    if not np.all(np.isfinite(v)):
        raise lines.fail(line, f"{what} has a non-finite value in {lines.show(toks)}")
    if len(v) and np.abs(v).max() > MAX_ABS_VALUE:  # bounded as BVH values are
        raise lines.fail(
            line, f"{what} has a value beyond +-{MAX_ABS_VALUE:g} in {lines.show(toks)}"
        )
    return v


def _axis_rotation(angles: np.ndarray, order: str, degrees: bool) -> Rotation:
    # Lower-case scipy axes = extrinsic: the first listed rotation is applied first.
    return Rotation.from_euler(order.lower(), angles, degrees=degrees)


def _order(lines: _Lines, line: int, tok: str, what: str) -> str:
    if not _ORDER.match(tok) or len(set(tok)) != 3:
        raise lines.fail(
            line, f"{what}: axis order must be a permutation of XYZ, got {lines.show(tok)}"
        )
    return tok


@dataclass
class _AsfRead:
    """What the sections of an ASF file have said so far (:func:`parse_asf`)."""

    limits: Limits
    sections: dict[str, int] = field(default_factory=dict)
    name: str = ""
    length_unit: float = 1.0
    mass_unit: float = 1.0
    degrees: bool = True
    root_order: tuple[str, ...] | None = None
    root_axis_order: str = "XYZ"
    root_pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    root_orient: np.ndarray = field(default_factory=lambda: np.zeros(3))
    raw_bones: list[tuple[int, dict[str, tuple[int, list[str]]]]] = field(default_factory=list)
    hier: list[tuple[int, list[str]]] = field(default_factory=list)
    named: int = 0


def _entries(lines: _Lines, what: str):
    """The lines of a section, up to the next ':section' keyword."""
    while (p := lines.peek()) is not None and not p[1][0].startswith(":"):
        yield lines.next(what)


def _asf_version(lines: _Lines, toks: list[str], r: _AsfRead) -> None:
    pass


def _asf_name(lines: _Lines, toks: list[str], r: _AsfRead) -> None:
    r.name = " ".join(toks[1:])


def _asf_units(lines: _Lines, toks: list[str], r: _AsfRead) -> None:
    for uno, ut in _entries(lines, "a unit"):
        if len(ut) != 2:
            raise lines.fail(uno, f"expected 'mass|length|angle VALUE', got {lines.show(ut)}")
        if ut[0] == "angle":
            if ut[1].lower() not in ("deg", "rad"):
                raise lines.fail(uno, f"angle unit must be deg or rad, got {lines.show(ut[1])}")
            r.degrees = ut[1].lower() == "deg"
        elif ut[0] in ("mass", "length"):
            v = float(_nums(lines, uno, ut[1:], 1, f"{ut[0]} unit")[0])
            if not is_positive(v):
                raise lines.fail(uno, f"{ut[0]} unit must be a finite number > 0, got {v}")
            if ut[0] == "mass":
                r.mass_unit = v
            else:
                r.length_unit = v
        else:
            raise lines.fail(uno, f"unknown unit {lines.show(ut[0])}")


def _asf_documentation(lines: _Lines, toks: list[str], r: _AsfRead) -> None:
    for _ in _entries(lines, "documentation"):
        pass


def _asf_root(lines: _Lines, toks: list[str], r: _AsfRead) -> None:
    for rno, rt in _entries(lines, "a root entry"):
        if rt[0] == "order":
            chans = [c.upper() for c in rt[1:]]
            bad = [c for c in chans if c not in _ROOT_CH]
            if bad or len(set(chans)) != len(chans):
                raise lines.fail(rno, f"bad root order {lines.show(rt[1:])}")
            r.root_order = tuple(_ROOT_CH[c] for c in chans)
        elif rt[0] == "axis":
            if len(rt) != 2:
                raise lines.fail(rno, f"root axis needs one order, got {lines.show(rt[1:])}")
            r.root_axis_order = _order(lines, rno, rt[1].upper(), "root axis")
        elif rt[0] == "position":
            r.root_pos = _nums(lines, rno, rt[1:], 3, "root position")
        elif rt[0] == "orientation":
            r.root_orient = _nums(lines, rno, rt[1:], 3, "root orientation")
        else:
            raise lines.fail(rno, f"unknown root entry {lines.show(rt[0])}")


def _asf_bonedata(lines: _Lines, toks: list[str], r: _AsfRead) -> None:
    for bno, bt in _entries(lines, "'begin'"):
        if len(r.raw_bones) + 1 >= r.limits.max_joints:  # the root is a joint too
            raise lines.fail(
                bno,
                f"more than limits.max_joints = {r.limits.max_joints} joints (the root and "
                f"its bones)",
            )
        if bt != ["begin"]:
            raise lines.fail(bno, f"expected 'begin' in :bonedata, got {lines.show(bt)}")
        r.raw_bones.append((bno, _bone_fields(lines, bno)))


def _bone_fields(lines: _Lines, bno: int) -> dict[str, tuple[int, list[str]]]:
    """The fields of the bone block opened at line ``bno``, up to its 'end'."""
    fields: dict[str, tuple[int, list[str]]] = {}
    while True:
        fno, ft = lines.next(f"'end' of the bone block opened at line {bno}")
        if ft == ["end"]:
            return fields
        if ft[0].startswith(":") or ft == ["begin"]:
            raise lines.fail(fno, f"bone block opened at line {bno} has no 'end'")
        if ft[0] == "limits" or ft[0].startswith("("):
            continue  # limits, possibly over several lines: not used
        if ft[0] in fields:
            raise lines.fail(fno, f"{lines.show(ft[0])} repeated in the bone block")
        if len(fields) >= MAX_BONE_FIELDS:
            raise lines.fail(fno, f"more than {MAX_BONE_FIELDS} fields in a bone block")
        fields[ft[0]] = (fno, ft[1:])


def _asf_hierarchy(lines: _Lines, toks: list[str], r: _AsfRead) -> None:
    hno, ht = lines.next("'begin'")
    if ht != ["begin"]:
        raise lines.fail(hno, f"expected 'begin' in :hierarchy, got {lines.show(ht)}")
    while True:
        hno, ht = lines.next("'end' of :hierarchy")
        if ht == ["end"]:
            return
        if ht[0].startswith(":"):
            raise lines.fail(hno, ":hierarchy has no 'end'")
        r.named += len(ht)
        if r.named > 2 * r.limits.max_joints:  # each bone named as a child and a parent
            raise lines.fail(hno, "the :hierarchy names more bones than limits.max_joints allows")
        r.hier.append((hno, ht))


_ASF_SECTIONS = {
    ":version": _asf_version,
    ":name": _asf_name,
    ":units": _asf_units,
    ":documentation": _asf_documentation,
    ":root": _asf_root,
    ":bonedata": _asf_bonedata,
    ":hierarchy": _asf_hierarchy,
}
"""Each ASF section's reader: it takes the section's keyword line and reads its entries."""


def parse_asf(
    text: str | TextLines, path: str = "<string>", limits: Limits | None = None
) -> AsfSkeleton:
    """Parse ASF text (a string, or a file's lines streamed by :func:`read_asf`). Raises
    :class:`AsfAmcError` naming the file and line (also for more bones than
    ``limits.max_joints``)."""
    lines = _source(text, path)
    r = _AsfRead(limits or Limits())
    while lines.peek() is not None:
        no, toks = lines.next("a section")
        key = toks[0]
        if not key.startswith(":"):
            raise lines.fail(no, f"expected a ':section' keyword, got {lines.show(toks)}")
        if key in r.sections and key != ":documentation":
            raise lines.fail(
                no, f"section {lines.show(key)} repeated (first at line {r.sections[key]})"
            )
        r.sections[key] = no
        read = _ASF_SECTIONS.get(key)
        if read is None:
            raise lines.fail(no, f"unknown section {lines.show(key)}")
        read(lines, toks, r)

    for req in (":root", ":bonedata", ":hierarchy"):
        if req not in r.sections:
            raise lines.fail(None, f"missing {req} section")
    if r.root_order is None:
        raise lines.fail(r.sections[":root"], "root has no 'order' line")

    bones = _bone_blocks(lines, r.raw_bones, r.degrees)
    children, parent_of = _bone_tree(lines, r.hier, bones, r.sections[":hierarchy"])

    return AsfSkeleton(
        path=path,
        name=r.name,
        length_unit=r.length_unit,
        mass_unit=r.mass_unit,
        angle_degrees=r.degrees,
        root_order=r.root_order,
        root_position=r.root_pos,
        root_axis=_axis_rotation(r.root_orient, r.root_axis_order, r.degrees),
        bones=bones,
        children=children,
        parent={b: p for b, (p, _) in parent_of.items()},
    )


def _bone_blocks(
    lines: _Lines, raw_bones: list[tuple[int, dict[str, tuple[int, list[str]]]]], degrees: bool
) -> dict[str, _Bone]:
    """The :bonedata blocks as bones: name, direction x length, axis, dof (checked)."""
    bones: dict[str, _Bone] = {}
    for bno, fields in raw_bones:
        if "name" not in fields or len(fields["name"][1]) != 1:
            raise lines.fail(bno, "bone block needs 'name NAME'")
        bname = fields["name"][1][0]
        if len(bname) > MAX_NAME_CHARS:
            raise lines.fail(
                fields["name"][0], f"bone name longer than {MAX_NAME_CHARS} characters"
            )
        if bname == "root" or bname in bones:
            raise lines.fail(fields["name"][0], f"duplicate bone name {bname!r}")
        for req in ("direction", "length"):
            if req not in fields:
                raise lines.fail(bno, f"bone {bname!r} has no {req!r}")
        dno, dt = fields["direction"]
        direction = _nums(lines, dno, dt, 3, f"direction of {bname!r}")
        lno, lt = fields["length"]
        length = float(_nums(lines, lno, lt, 1, f"length of {bname!r}")[0])
        if "axis" in fields:
            ano, at = fields["axis"]
            if len(at) != 4:
                raise lines.fail(
                    ano,
                    f"axis of {bname!r} needs 3 angles and an order, got {lines.show(at)}",
                )
            order = _order(lines, ano, at[3].upper(), f"axis of {bname!r}")
            axis = _axis_rotation(
                _nums(lines, ano, at[:3], 3, f"axis of {bname!r}"), order, degrees
            )
        else:
            axis = Rotation.identity()
        dof: tuple[str, ...] = ()
        if "dof" in fields:
            fno, dft = fields["dof"]
            dof = tuple(d.lower() for d in dft)
            bad = [d for d in dof if d not in _DOFS]
            if bad or len(set(dof)) != len(dof):
                raise lines.fail(fno, f"bad dof list {lines.show(dft)} for bone {bname!r}")
        bones[bname] = _Bone(bname, bno, direction * length, direction, length, axis, dof)

    return bones


def _bone_tree(
    lines: _Lines, hier: list[tuple[int, list[str]]], bones: dict[str, _Bone], hierarchy_line: int
) -> tuple[dict[str, list[str]], dict[str, tuple[str, int]]]:
    """The :hierarchy lines as children per bone and (parent, line) per bone; every bone must
    reach the root, without a cycle."""
    children: dict[str, list[str]] = {"root": []}
    parent_of: dict[str, tuple[str, int]] = {}
    for hno, ht in hier:
        par = ht[0]
        if par != "root" and par not in bones:
            raise lines.fail(hno, f"hierarchy names undefined bone {lines.show(par)}")
        if len(ht) < 2:
            raise lines.fail(hno, f"hierarchy line for {par!r} lists no children")
        for ch in ht[1:]:
            if ch not in bones:
                raise lines.fail(hno, f"hierarchy names undefined bone {lines.show(ch)}")
            if ch in parent_of:
                raise lines.fail(
                    hno,
                    f"bone {ch!r} has two parents ({parent_of[ch][0]!r} at line "
                    f"{parent_of[ch][1]} and {par!r})",
                )
            parent_of[ch] = (par, hno)
            children.setdefault(par, []).append(ch)
    # Every bone must reach the root: walk up iteratively; a revisit inside one walk is a cycle.
    state: dict[str, int] = {"root": 2}  # 1: on the current walk, 2: reaches the root
    for b in bones:
        walk: list[str] = []
        cur = b
        while state.get(cur) != 2:
            if state.get(cur) == 1:
                cyc = walk[walk.index(cur) :]
                raise lines.fail(
                    parent_of[cur][1], f"cycle in :hierarchy: {' -> '.join([*cyc, cur])}"
                )
            if cur not in parent_of:
                raise lines.fail(hierarchy_line, f"bone {cur!r} is not in the :hierarchy")
            state[cur] = 1
            walk.append(cur)
            cur = parent_of[cur][0]
        for w in walk:
            state[w] = 2

    return children, parent_of


def parse_amc(
    text: str | TextLines,
    skel: AsfSkeleton,
    path: str = "<string>",
    fps: float = DEFAULT_AMC_FPS,
    limits: Limits | None = None,
) -> AsfAmcData:
    """Parse AMC text against ``skel``. Raises :class:`AsfAmcError` naming the file and line
    (also for more frames than ``limits.max_frames`` or a rate above ``limits.max_fps``)."""
    limits = limits or Limits()
    if not 0 < fps <= limits.max_fps:
        raise AsfAmcError(path, None, f"{fps:g} frames/s is not in (0, limits.max_fps = "
                          f"{limits.max_fps:g}]")  # fmt: skip
    lines = _source(text, path)
    order = skel.joint_order()
    col = {b: k for k, b in enumerate(order)}
    needed = {b for b in order if skel.dof(b)}
    degrees = skel.angle_degrees
    while (p := lines.peek()) is not None and p[1][0].startswith(":"):
        no, toks = lines.next("header")
        key = toks[0].upper()
        if key == ":DEGREES":
            degrees = True
        elif key == ":RADIANS":
            degrees = False
        elif key != ":FULLY-SPECIFIED":
            raise lines.fail(no, f"unknown AMC header {lines.show(toks[0])}")

    values: list[dict[str, np.ndarray]] = []
    frame_line: list[int] = []
    cur: dict[str, np.ndarray] | None = None

    def close(at: int | None) -> None:
        if cur is not None and len(cur) < len(needed):
            missing = sorted(needed - cur.keys(), key=col.__getitem__)
            raise lines.fail(
                at,
                f"frame {len(values) - 1 + first} (line {frame_line[-1]}) is missing "
                f"bone(s) {missing}",
            )

    first = 1
    while lines.peek() is not None:
        no, toks = lines.next("a frame")
        if len(toks) == 1 and _FRAME_NUMBER.fullmatch(toks[0]):
            k = int(toks[0])
            close(no)
            if cur is None:
                first = k
            elif k != first + len(values):
                raise lines.fail(
                    no,
                    f"frame {k} follows frame {first + len(values) - 1}: frames must be "
                    f"numbered consecutively",
                )
            if len(values) >= limits.max_frames:
                raise lines.fail(no, f"more than limits.max_frames = {limits.max_frames} frames")
            if (msg := check_load(limits, len(values) + 1, 2 * len(order))) is not None:
                raise lines.fail(no, msg)  # bones and their end points
            cur = {}
            values.append(cur)
            frame_line.append(no)
            continue
        bone = toks[0]
        if cur is None:
            raise lines.fail(no, f"expected a frame number, got {lines.show(toks)}")
        if bone not in col:
            raise lines.fail(no, f"unknown bone {lines.show(bone)} (not in {skel.path})")
        if bone in cur:
            raise lines.fail(no, f"bone {bone!r} listed twice in frame {first + len(values) - 1}")
        dof = skel.dof(bone)
        if len(toks) - 1 != len(dof):
            raise lines.fail(
                no,
                f"bone {bone!r} has {len(dof)} dof ({' '.join(dof) or 'none'}) but the line "
                f"has {len(toks) - 1} values: expected {len(dof)}, got {len(toks) - 1}",
            )
        cur[bone] = _nums(lines, no, toks[1:], len(dof), f"bone {bone!r}")
    if cur is None:
        raise lines.fail(lines.last_line(), "no frames")
    close(lines.last_line())

    names, parents, offsets, end_site, index, end_index = _amc_joints(skel, order)
    off, quats, trans = _amc_transforms(skel, order, values, index, end_index, offsets, degrees)
    return AsfAmcData(
        path=path,
        asf_path=skel.path,
        names=tuple(names),
        parents=np.asarray(parents, dtype=np.int64),
        offsets=off,
        is_end_site=np.asarray(end_site, dtype=bool),
        quats=quats,
        translations=trans,
        fps=float(fps),
    )


def _amc_joints(skel: AsfSkeleton, order: list[str]):
    """The joint tree of an AMC's motion: one joint per bone at the bone's start (``order``,
    parents first), end sites at the ends of leaf bones. Returns names, parents, offsets,
    end-site flags, and the joint index of each bone and of each leaf bone's end site."""
    names: list[str] = []
    parents: list[int] = []
    offsets: list[np.ndarray] = []
    end_site: list[bool] = []
    vec_of: dict[str, np.ndarray] = {"root": np.zeros(3)}
    vec_of.update({b: bn.vector for b, bn in skel.bones.items()})
    index: dict[str, int] = {}
    for b in order:
        par = -1 if b == "root" else index[skel.parent[b]]
        index[b] = len(names)
        names.append(b)
        parents.append(par)
        offsets.append(np.zeros(3) if par < 0 else vec_of[names[par]])
        end_site.append(False)
    end_index: dict[str, int] = {}
    for b in order:
        if b != "root" and not skel.children.get(b):
            end_index[b] = len(names)
            names.append(f"{b}_End")
            parents.append(index[b])
            offsets.append(vec_of[b])
            end_site.append(True)
    return names, parents, offsets, end_site, index, end_index


def _amc_transforms(skel, order, values, index, end_index, offsets, degrees):
    """(J, 3) offsets, (n, J, 4) local quaternions and (n, J, 3) translations of every frame's
    bone values (rotations about each bone's axis, translations and length changes)."""
    n, J = len(values), len(offsets)
    off = np.asarray(offsets, dtype=np.float64).reshape(J, 3)
    quats = np.zeros((n, J, 4))
    quats[..., 3] = 1.0
    trans = np.broadcast_to(off, (n, J, 3)).copy()
    for b in order:
        dof = skel.dof(b)
        if not dof:
            continue
        j = index[b]
        vals = np.stack([values[i][b] for i in range(n)])  # (n, len(dof))
        rot = [k for k, d in enumerate(dof) if d[0] == "r"]
        C = skel.root_axis if b == "root" else skel.bones[b].axis
        if rot:
            axes = "".join(dof[k][1] for k in rot)
            M = Rotation.from_euler(axes, vals[:, rot], degrees=degrees)
            quats[:, j] = (C * M * C.inv()).as_quat()
        t = np.zeros((n, 3))
        for k, d in enumerate(dof):
            if d[0] == "t":
                t[:, "xyz".index(d[1])] = vals[:, k]
        if b == "root":
            trans[:, j] = skel.root_position + t
            continue
        bone = skel.bones[b]
        extra = np.zeros((n, 3))
        if "l" in dof:
            extra += vals[:, [dof.index("l")]] * bone.direction
        if any(d[0] == "t" for d in dof):
            extra += (C * M).apply(t) if rot else C.apply(t)
        if np.any(extra):
            kids = [index[c] for c in skel.children.get(b, [])] or [end_index[b]]
            trans[:, kids] += extra[:, None, :]
    return off, quats, trans


def find_asf(amc_path: str | Path) -> Path:
    """The skeleton of ``SS_TT.amc``: ``SS.asf`` beside it, else the only ``.asf`` there
    unless that one is named for another subject (``20.asf`` beside ``60_01.amc``)."""
    amc = Path(amc_path)
    subject = amc.stem.split("_", 1)[0]
    cand = amc.with_name(f"{subject}.asf")
    if cand.is_file():
        return cand
    others = sorted(p for p in amc.parent.glob("*") if p.suffix.lower() == ".asf" and p.is_file())
    if len(others) == 1:
        other = others[0].stem
        if other != subject and (other.isdigit() or other.split("_", 1)[0].isdigit()):
            # another subject's skeleton: its bone lengths would be silently wrong
            raise ConfigError(
                f"{amc}: no skeleton file {cand.name}; the only one beside it, {others[0].name}, "
                f"is subject {other}'s, not {subject}'s (give the skeleton file explicitly)"
            )
        return others[0]
    raise ConfigError(
        f"{amc}: no skeleton file: expected {cand} "
        + (
            f"(the directory has several .asf files: {[p.name for p in others]})"
            if others
            else "(and there is no other .asf file in that directory)"
        )
    )


def _open(path: Path, limits: Limits, quote: bool):
    return open_text(path, limits.max_file_bytes, AsfAmcError, comment="#", quote=quote)


def read_asf(path: str | Path, limits: Limits | None = None, quote: bool = True) -> AsfSkeleton:
    """Read an ASF skeleton, streamed; ``quote``: whether errors may quote its lines."""
    p, limits = Path(path), limits or Limits()
    with _open(p, limits, quote) as src:
        return parse_asf(src, str(p), limits)


@register_reader(".amc")
def read_amc_motion(
    path: Path, limits: Limits, quote: bool, source_fps: float | None
) -> AsfAmcData:
    """The AMC reader (:mod:`mcmr.io.readers`): :func:`read_asf_amc` with the skeleton found
    beside it, at ``source_fps`` (AMC files store no rate; default :data:`DEFAULT_AMC_FPS`)."""
    return read_asf_amc(path, fps=source_fps, limits=limits, quote=quote)


def read_asf_amc(
    amc_path: str | Path,
    asf_path: str | Path | None = None,
    fps: float | None = None,
    limits: Limits | None = None,
    quote: bool = True,
) -> AsfAmcData:
    """Read an AMC motion and its ASF skeleton (found by :func:`find_asf` unless given), both
    streamed.

    ``fps``: the file's frame rate (default :data:`DEFAULT_AMC_FPS`). ``limits``: file size,
    bone and frame counts (default :class:`~mcmr.core.limits.Limits`). ``quote``: whether errors may
    quote the files' lines.
    """
    amc, limits = Path(amc_path), limits or Limits()
    with _open(amc, limits, quote) as src:  # a missing or oversized AMC is named first
        if asf_path is None:
            asf = find_asf(amc)
            # quoted only where the AMC is, links followed (a link out of it is not echoed)
            quote = quote and asf.resolve().is_relative_to(amc.resolve().parent)
        else:
            asf = Path(asf_path)
        skel = read_asf(asf, limits, quote)
        return parse_amc(src, skel, str(amc), DEFAULT_AMC_FPS if fps is None else fps, limits)
