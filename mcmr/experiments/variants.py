"""Stress variants of BVH captures: other rigs, units, up axes and frame rates, same motion.

Every transform here works on parsed :class:`~mcmr.io.bvh.BvhData` and keeps the motion exact:
forward kinematics of the result equals the input's at every joint the two share (up to float
round-off, and to the 1e-8 digits :func:`bvh_text` writes). They build test inputs the project
was not built on from the shipped CMU cgspeed clips (31 joints + 7 end sites, 120 fps, CMU units,
+Y up; see ``SOURCES.md`` section 2): an SMPL-like 22-joint rig (:func:`smpl_like`), a 27-joint
lab rig (:func:`lab_like`), metres Z-up (:func:`to_units_and_up`), another frame rate
(:func:`resample`), a body lying on the floor (:func:`lie_down`); :func:`make_variant` chains
them and writes the file.

Lengths are in the data's file units unless a function says otherwise; angles in degrees; the
rotation convention is the reader's (channels applied intrinsically in the listed order, see
:mod:`mcmr.core.conventions`). Names of end sites are always the reader's ``<parent>_End``
(``_End2``... for more), so a result equals what :func:`~mcmr.io.bvh.read_bvh` gives for its
text.
"""

from __future__ import annotations

import dataclasses
import functools
import warnings
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mcmr.body.kinematics import forward_kinematics, resample_transforms
from mcmr.core.conventions import CMU_UNIT_M, UP_AXES, check_choice, to_canonical
from mcmr.core.errors import BvhError, ConfigError
from mcmr.io.atomic import atomic_write_text
from mcmr.io.bvh import BvhData, local_transforms, read_bvh

_ROT = {"Xrotation": "X", "Yrotation": "Y", "Zrotation": "Z"}
_POS = {"Xposition": 0, "Yposition": 1, "Zposition": 2}
_POS_NAMES = ("Xposition", "Yposition", "Zposition")
_ZYX = ("Zrotation", "Yrotation", "Xrotation")

RIGS = ("smpl_like", "lab_like")
"""Rig names :func:`make_variant` accepts."""

SMPL_LIKE_RENAME: dict[str, str] = {
    "Hips": "root",
    "LeftUpLeg": "lhip",
    "LeftLeg": "lknee",
    "LeftFoot": "lankle",
    "LeftToeBase": "ltoe",
    "RightUpLeg": "rhip",
    "RightLeg": "rknee",
    "RightFoot": "rankle",
    "RightToeBase": "rtoe",
    "LowerBack": "lowerback",
    "Spine": "upperback",
    "Spine1": "chest",
    "Neck": "lowerneck",
    "Neck1": "upperneck",
    "LeftShoulder": "lclavicle",
    "LeftArm": "lshoulder",
    "LeftForeArm": "lelbow",
    "LeftHand": "lwrist",
    "RightShoulder": "rclavicle",
    "RightArm": "rshoulder",
    "RightForeArm": "relbow",
    "RightHand": "rwrist",
}
"""cgspeed joint -> :func:`smpl_like` joint."""

SMPL_LIKE_NAMES: tuple[str, ...] = tuple(SMPL_LIKE_RENAME.values())
"""The 22 joints of :func:`smpl_like`, in file order."""

LAB_LIKE_RENAME: dict[str, str] = {
    "LowerBack": "Spine",
    "Spine": "Spine1",
    "Spine1": "Spine2",
    "Neck": "Spine3",
    "Neck1": "Neck",
}
"""cgspeed spine joint -> :func:`lab_like` joint (the other kept joints keep their names)."""

LAB_LIKE_NAMES: tuple[str, ...] = (
    ("Hips",)
    + tuple(f"{s}{j}" for s in ("Left", "Right") for j in ("UpLeg", "Leg", "Foot", "ToeBase"))
    + ("Spine", "Spine1", "Spine2", "Spine3", "Neck", "Head")
    + tuple(
        f"{s}{j}"
        for s in ("Left", "Right")
        for j in ("Shoulder", "Arm", "ForeArm", "Hand", "HandEnd", "HandThumb1")
    )
)
"""The 27 joints of :func:`lab_like`, in file order."""

LAB_HAND_END_M = 0.09
"""Length of the lab rig's ``*HandEnd`` leaf, metres."""

LAB_THUMB_M = 0.03
"""Length of the lab rig's ``*HandThumb1`` leaf, metres."""

LAB_THUMB_ANGLE_DEG = 45.0
"""Angle between ``*HandThumb1`` and ``*HandEnd`` at the hand, degrees."""

LAB_CLAVICLE_FRACTION = 0.2
"""Where the lab rig's ``*Shoulder`` (clavicle) joint sits along the cgspeed clavicle bone (the
``*Arm`` OFFSET), from the chest: a lab clavicle joint is a few cm off the midline."""

_CGSPEED_DROP = ("LeftFingerBase", "LThumb", "RightFingerBase", "RThumb")


@dataclasses.dataclass
class _Node:
    """One joint or end site while a tree is being rebuilt (parent is a node, None: a root)."""

    name: str
    parent: _Node | None
    offset: np.ndarray
    channels: tuple[str, ...]
    is_end: bool
    values: np.ndarray  # (n_frames, len(channels))


def _nodes(data: BvhData) -> list[_Node]:
    out: list[_Node] = []
    for j, name in enumerate(data.names):
        p = int(data.parents[j])
        s, k = int(data.channel_start[j]), len(data.channels[j])
        out.append(
            _Node(
                name=name,
                parent=out[p] if p >= 0 else None,
                offset=np.array(data.offsets[j], dtype=np.float64),
                channels=tuple(data.channels[j]),
                is_end=bool(data.is_end_site[j]),
                values=np.array(data.frames[:, s : s + k], dtype=np.float64),
            )
        )
    return out


def _valid_name(name: object) -> bool:
    """A joint name a BVH line can carry and the reader gives back unchanged."""
    return isinstance(name, str) and name != "" and " ".join(name.split()) == name


def _build(nodes: Sequence[_Node], data: BvhData, frame_time: float | None = None) -> BvhData:
    """BvhData of ``nodes`` in depth-first file order (siblings in list order), with end sites
    named as the reader names them. ``data`` gives the path, frame time and frame count."""
    n = data.n_frames
    kids: dict[int, list[_Node]] = {id(nd): [] for nd in nodes}
    roots: list[_Node] = []
    for nd in nodes:
        if nd.parent is None:
            roots.append(nd)
        elif id(nd.parent) not in kids:
            raise BvhError(data.path, None, f"joint {nd.name!r} has a parent outside the tree")
        else:
            kids[id(nd.parent)].append(nd)
    if not roots:
        raise BvhError(data.path, None, "no joints left")
    order: list[_Node] = []
    stack = list(reversed(roots))
    while stack:
        nd = stack.pop()
        order.append(nd)
        stack.extend(reversed(kids[id(nd)]))
    index = {id(nd): k for k, nd in enumerate(order)}
    names: list[str] = []
    taken: set[str] = set()
    for nd in order:
        if nd.is_end:
            if nd.parent is None or nd.parent.is_end:
                raise BvhError(data.path, None, f"end site {nd.name!r} needs a joint as parent")
            if kids[id(nd)]:
                raise BvhError(data.path, None, f"end site {nd.name!r} has children")
            base = f"{names[index[id(nd.parent)]]}_End"
            name, k = base, 1
            while name in taken:
                k += 1
                name = f"{base}{k}"
        else:
            name = nd.name
            if not _valid_name(name):
                raise BvhError(data.path, None, f"invalid joint name {name!r}")
            if name in taken:
                raise BvhError(data.path, None, f"duplicate joint name {name!r}")
        names.append(name)
        taken.add(name)
    widths = [len(nd.channels) for nd in order]
    for nd in order:
        if nd.values.shape != (n, len(nd.channels)):
            msg = f"joint {nd.name!r}: channel values {nd.values.shape}, expected {n} frames"
            raise BvhError(data.path, None, msg)
    frames = (
        np.concatenate([nd.values for nd in order], axis=1) if sum(widths) else np.zeros((n, 0))
    )
    return BvhData(
        path=data.path,
        names=tuple(names),
        parents=np.array(
            [index[id(nd.parent)] if nd.parent is not None else -1 for nd in order], dtype=np.int64
        ),
        offsets=np.array([nd.offset for nd in order], dtype=np.float64).reshape(-1, 3),
        channels=tuple(nd.channels for nd in order),
        channel_start=np.cumsum([0] + widths[:-1]).astype(np.int64),
        is_end_site=np.array([nd.is_end for nd in order], dtype=bool),
        frame_time=data.frame_time if frame_time is None else float(frame_time),
        frames=frames,
    )


def _find(data: BvhData, name: str, what: str = "joint") -> int:
    try:
        return data.names.index(name)
    except ValueError:
        raise ConfigError(f"{data.path}: no {what} {name!r} in the file") from None


def _need(data: BvhData, names: Iterable[str], rig: str) -> None:
    missing = [n for n in names if n not in data.names]
    if missing:
        raise BvhError(data.path, None, f"{rig} needs the cgspeed CMU joints, missing {missing}")


# --------------------------------------------------------------------------- writing


def _num(v: float) -> str:
    return f"{v:.8f}"


def bvh_text(data: BvhData) -> str:
    """The BVH file of ``data`` (HIERARCHY and MOTION, tab-indented, LF line endings).

    Offsets and channel values are written with 8 decimals (5e-9 file units / degrees of
    round-off: a round trip through :func:`~mcmr.io.bvh.read_bvh` is exact to 1e-8 m for files in
    metres or CMU units), the frame time with 10 significant digits. Joints without children are
    written without an End Site (the reader accepts that). Raises :class:`BvhError` naming the
    joint for a name a BVH line cannot carry or for inconsistent arrays.
    """
    J = len(data.names)
    if data.frames.ndim != 2 or data.frames.shape[1] != sum(len(c) for c in data.channels):
        raise BvhError(data.path, None, f"frames {data.frames.shape} do not match the channels")
    if not (np.isfinite(data.frames).all() and np.isfinite(data.offsets).all()):
        raise BvhError(data.path, None, "non-finite offset or channel value")
    kids: list[list[int]] = [[] for _ in range(J)]
    roots: list[int] = []
    for j in range(J):
        p = int(data.parents[j])
        if p >= j:
            raise BvhError(data.path, None, f"joint {data.names[j]!r} comes before its parent")
        (roots if p < 0 else kids[p]).append(j)
    order: list[int] = []
    out: list[str] = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        ind = "\t" * depth
        name = data.names[j]
        if data.is_end_site[j]:
            if data.parents[j] < 0 or kids[j] or data.channels[j]:
                raise BvhError(data.path, None, f"end site {name!r} must be a childless leaf")
            out.append(f"{ind}End Site")
        else:
            if not _valid_name(name):
                raise BvhError(data.path, None, f"invalid joint name {name!r}")
            out.append(f"{ind}{'ROOT' if data.parents[j] < 0 else 'JOINT'} {name}")
        out.append(f"{ind}{{")
        o = data.offsets[j]
        out.append(f"{ind}\tOFFSET {_num(o[0])} {_num(o[1])} {_num(o[2])}")
        if not data.is_end_site[j]:
            bad = [c for c in data.channels[j] if c not in _ROT and c not in _POS]
            if bad:
                raise BvhError(data.path, None, f"unknown channel {bad[0]!r} of joint {name!r}")
            chans = " ".join([str(len(data.channels[j])), *data.channels[j]])
            out.append(f"{ind}\tCHANNELS {chans}")
        order.append(j)

    # Iterative depth-first walk: ("open", j, depth) writes the joint, ("close", ...) its '}'.
    stack: list[tuple[str, int, int]] = [("open", r, 0) for r in reversed(roots)]
    while stack:
        kind, j, depth = stack.pop()
        if kind == "close":
            out.append("\t" * depth + "}")
            continue
        emit(j, depth)
        stack.append(("close", j, depth))
        stack.extend(("open", c, depth + 1) for c in reversed(kids[j]))
    # Rows list the channels in the written (depth-first) joint order; read arrays already are.
    cols = [
        np.arange(data.channel_start[j], data.channel_start[j] + len(data.channels[j]))
        for j in order
    ]
    idx = np.concatenate(cols).astype(np.int64) if cols else np.zeros(0, dtype=np.int64)
    if sorted(idx.tolist()) != list(range(data.frames.shape[1])):
        raise BvhError(data.path, None, "channel_start does not match the channels")
    frames = data.frames[:, idx]
    ft = f"{data.frame_time:.10g}"
    if "e" in ft:
        ft = f"{data.frame_time:.12f}"
    out += ["MOTION", f"Frames: {data.n_frames}", f"Frame Time: {ft}"]
    out += [" ".join(_num(v) for v in row) for row in frames.tolist()]
    return "\n".join(out) + "\n"


def write_bvh_data(path: str | Path, data: BvhData) -> Path:
    """Write :func:`bvh_text` of ``data`` to ``path`` atomically; returns the path."""
    p = Path(path)
    atomic_write_text(p, bvh_text(data))
    return p


# --------------------------------------------------------------------------- structure


def rename(data: BvhData, mapping: Mapping[str, str]) -> BvhData:
    """``data`` with joints renamed (all at once: ``{"a": "b", "b": "c"}`` is fine); end sites
    follow their joint. Raises :class:`ConfigError` for an unknown joint, an end site, an invalid
    name or a name given to two joints."""
    for old, new in mapping.items():
        j = _find(data, old)
        if data.is_end_site[j]:
            raise ConfigError(f"{data.path}: cannot rename end site {old!r}: it follows its joint")
        if not _valid_name(new):
            raise ConfigError(f"{data.path}: invalid new name {new!r} for joint {old!r}")
    joints = [mapping.get(n, n) for j, n in enumerate(data.names) if not data.is_end_site[j]]
    dup = sorted({n for n in joints if joints.count(n) > 1})
    if dup:
        raise ConfigError(f"{data.path}: rename gives several joints the name(s) {dup}")
    nodes = _nodes(data)
    for nd in nodes:
        if not nd.is_end:
            nd.name = mapping.get(nd.name, nd.name)
    return _build(nodes, data)


def drop_subtrees(data: BvhData, names: Iterable[str]) -> BvhData:
    """``data`` without the named joints (or end sites), their subtrees and their channel
    columns. Raises :class:`ConfigError` for an unknown name or when nothing would be left."""
    drop = set(names)
    for n in drop:
        _find(data, n)
    nodes = _nodes(data)
    gone: set[int] = set()
    for nd in nodes:  # parents come first
        if nd.name in drop or (nd.parent is not None and id(nd.parent) in gone):
            gone.add(id(nd))
    kept = [nd for nd in nodes if id(nd) not in gone]
    if not kept:
        raise ConfigError(f"{data.path}: dropping {sorted(drop)} leaves no joints")
    return _build(kept, data)


def drop_end_sites(data: BvhData, under: Iterable[str] | None = None) -> BvhData:
    """``data`` without its end sites (all, or those whose parent joint is in ``under``).
    Raises :class:`ConfigError` for an unknown joint in ``under``."""
    parents = None if under is None else set(under)
    for n in parents or ():
        _find(data, n)
    nodes = _nodes(data)
    kept = [
        nd
        for nd in nodes
        if not (
            nd.is_end and (parents is None or (nd.parent is not None and nd.parent.name in parents))
        )
    ]
    return _build(kept, data)


def _is_identity(nd: _Node) -> bool:
    return not nd.is_end and not nd.offset.any() and not nd.values.any()


def identity_joints(data: BvhData) -> list[str]:
    """Joints whose OFFSET is zero and whose channels (rotations and positions) are exactly zero
    on every frame: their transform is the identity, removing them moves nothing. cgspeed CMU:
    LHipJoint, RHipJoint, LeftShoulder, RightShoulder."""
    return [nd.name for nd in _nodes(data) if _is_identity(nd)]


def remove_identity_joints(data: BvhData, names: Iterable[str] | None = None) -> BvhData:
    """``data`` without its identity joints (see :func:`identity_joints`); their children hang
    from their parent with unchanged offsets (exact). A root is removed only when none of its
    children is an end site (its children become roots).

    Args:
        names: remove only these (default: every identity joint). Raises :class:`BvhError`
            naming a listed joint that is not an identity joint, :class:`ConfigError` for an
            unknown one.
    """
    nodes = _nodes(data)
    by_name = {nd.name: nd for nd in nodes}
    if names is None:
        cand = [nd for nd in nodes if _is_identity(nd)]
    else:
        cand = []
        for n in names:
            _find(data, n)
            nd = by_name[n]
            if not _is_identity(nd):
                why = (
                    "is an end site"
                    if nd.is_end
                    else f"has OFFSET {nd.offset.tolist()}"
                    if nd.offset.any()
                    else f"has non-zero channel values (max |value| {np.abs(nd.values).max():g})"
                )
                raise BvhError(data.path, None, f"joint {n!r} is not an identity joint: it {why}")
            cand.append(nd)
    remove: set[int] = set()
    for nd in cand:
        root_with_end = nd.parent is None and any(c.is_end and c.parent is nd for c in nodes)
        if root_with_end:
            if names is not None:
                msg = f"cannot remove root {nd.name!r}: it has an end site child"
                raise BvhError(data.path, None, msg)
            continue
        remove.add(id(nd))
    for nd in nodes:
        p = nd.parent
        while p is not None and id(p) in remove:
            nd.offset = nd.offset + p.offset  # zero: exact
            p = p.parent
        nd.parent = p
    return _build([nd for nd in nodes if id(nd) not in remove], data)


def _rot_channels_like(nd: _Node | None) -> tuple[str, ...]:
    """Three rotation channels in ``nd``'s order when it has all three, else Z Y X."""
    if nd is not None:
        rot = tuple(c for c in nd.channels if c in _ROT)
        if len(rot) == 3:
            return rot
    return _ZYX


def split_bone(data: BvhData, child: str, new_name: str, fraction: float = 0.5) -> BvhData:
    """Insert joint ``new_name`` between ``child`` and its parent, at ``fraction`` (0..1) along
    ``child``'s OFFSET; it has three rotation channels (the child's order, else Z Y X), zero on
    every frame, and ``child``'s OFFSET becomes the rest ``(1 - fraction)`` of it (exact).
    ``child`` may be an end site. Raises :class:`ConfigError` for an unknown or root ``child``,
    a taken or invalid ``new_name`` or a fraction outside [0, 1]."""
    j = _find(data, child)
    if data.parents[j] < 0:
        raise ConfigError(f"{data.path}: cannot split above root joint {child!r}")
    if not _valid_name(new_name) or new_name in data.names:
        raise ConfigError(f"{data.path}: new joint name {new_name!r} is invalid or taken")
    if not (np.isfinite(fraction) and 0.0 <= fraction <= 1.0):
        raise ConfigError(f"{data.path}: split fraction for {child!r} must be in [0, 1]")
    nodes = _nodes(data)
    c = nodes[j]
    new = _Node(
        name=new_name,
        parent=c.parent,
        offset=fraction * c.offset,
        channels=_rot_channels_like(None if c.is_end else c),
        is_end=False,
        values=np.zeros((data.n_frames, 3)),
    )
    c.offset = c.offset - new.offset
    c.parent = new
    nodes.insert(j, new)  # takes the child's place among its siblings
    return _build(nodes, data)


def add_leaf(data: BvhData, parent: str, name: str, offset: Sequence[float]) -> BvhData:
    """Add joint ``name`` as the last child of ``parent``, rigidly attached at ``offset`` (file
    units, in ``parent``'s frame): three rotation channels (the parent's order, else Z Y X), zero
    on every frame, and no End Site. Raises :class:`ConfigError` for an unknown parent, an end
    site as parent, a taken or invalid name or a non-finite offset."""
    j = _find(data, parent)
    if data.is_end_site[j]:
        raise ConfigError(f"{data.path}: cannot add {name!r} under end site {parent!r}")
    if not _valid_name(name) or name in data.names:
        raise ConfigError(f"{data.path}: new joint name {name!r} is invalid or taken")
    off = np.asarray(offset, dtype=np.float64)
    if off.shape != (3,) or not np.isfinite(off).all():
        raise ConfigError(f"{data.path}: offset of leaf {name!r} must be 3 finite numbers")
    nodes = _nodes(data)
    p = nodes[j]
    nodes.append(
        _Node(name, p, off.copy(), _rot_channels_like(p), False, np.zeros((data.n_frames, 3)))
    )
    return _build(nodes, data)


# --------------------------------------------------------------------------- motion re-encoding


def _euler(rot: Rotation, channels: Sequence[str]) -> np.ndarray:
    """(n, 3) angles in degrees of ``rot`` in the intrinsic order of three rotation channels,
    unwrapped over frames (a multiple of 360 added where that removes a jump): continuous
    curves like the source's, the same rotations."""
    axes = "".join(_ROT[c] for c in channels)
    with warnings.catch_warnings():  # at gimbal lock the angles still give the same rotation
        warnings.simplefilter("ignore", UserWarning)
        ang = rot.as_euler(axes, degrees=True)
    return np.unwrap(ang.reshape(-1, 3), period=360.0, axis=0)


def _encode(nd: _Node, rot: Rotation | None, trans: np.ndarray | None) -> None:
    """Set ``nd``'s channel values so that its local rotation is ``rot`` (n frames) and its
    translation (OFFSET plus position channels) is ``trans`` (n, 3); None: keep that part.

    The channel layout is kept when it can carry the result; otherwise (fewer than three rotation
    channels for a rotation, a position axis without a channel for a translation that moves along
    it) the joint gets ``Xposition Yposition Zposition`` (if it needs them) and three rotation
    channels: its own axes first, then the missing ones.
    """
    n = nd.values.shape[0]
    chans = list(nd.channels)
    vals = {c: nd.values[:, k] for k, c in enumerate(chans)}
    rot_ch = [c for c in chans if c in _ROT]
    pos_ch = [c for c in chans if c in _POS]
    if rot is not None and len(rot_ch) != 3:
        rot_ch = rot_ch + [c for c in _ZYX if c not in rot_ch]
    if trans is not None:
        need = [
            a
            for a in range(3)
            if _POS_NAMES[a] not in pos_ch
            and np.abs(trans[:, a] - nd.offset[a]).max(initial=0.0)
            > 1e-12 * max(1.0, abs(nd.offset[a]))
        ]
        if need:
            pos_ch = list(_POS_NAMES)
        for c in pos_ch:
            a = _POS[c]
            vals[c] = trans[:, a] - nd.offset[a]
    if rot is not None:
        ang = _euler(rot, rot_ch)
        for k, c in enumerate(rot_ch):
            vals[c] = ang[:, k]
    if set(rot_ch) | set(pos_ch) != set(chans):  # the layout grew: positions, then rotations
        chans = pos_ch + rot_ch
    nd.channels = tuple(chans)
    nd.values = (
        np.stack([np.broadcast_to(vals.get(c, 0.0), (n,)) for c in chans], axis=1)
        if chans
        else np.zeros((n, 0))
    )


def to_units_and_up(data: BvhData, unit: float, up: str = "z") -> BvhData:
    """``data`` in metres and with ``up`` as its up axis.

    Offsets and position channels of every joint are multiplied by ``unit`` (metres per file
    unit); then the capture, +Y up, is turned by the fixed rotation M that maps +Y to +``up``
    (for 'z': (x, y, z) -> (x, -z, y), right-handed, the inverse of
    :func:`mcmr.core.conventions.to_canonical`): each root's translation t becomes M t and its
    rotation M R, re-encoded as Euler angles in the root's own channel order (a root lacking
    channels for that gets the full six). Other joints' offsets are in their parent's frame and
    stay. Reading the result with ``LoadOptions(unit=1, up_axis=up)`` gives the motion that
    ``LoadOptions(unit=unit)`` gives for ``data``. Raises :class:`ConfigError` for a bad unit or
    up axis.
    """
    if not (np.isfinite(unit) and unit > 0):
        raise ConfigError(f"{data.path}: unit must be a positive number of metres, got {unit}")
    check_choice(up, UP_AXES, f"{data.path}: up")
    M = np.asarray(to_canonical(up)).T
    nodes = _nodes(data)
    for nd in nodes:
        nd.offset = nd.offset * unit
        for k, c in enumerate(nd.channels):
            if c in _POS:
                nd.values[:, k] = nd.values[:, k] * unit
    if up == "y":
        return _build(nodes, data)
    scaled = _build(nodes, data)
    rot, trans = local_transforms(scaled)
    n, J = scaled.n_frames, len(scaled.names)
    mats = rot.as_matrix().reshape(n, J, 3, 3)
    nodes = _nodes(scaled)
    for j in np.flatnonzero(scaled.parents < 0):
        nd = nodes[j]
        nd.offset = M @ nd.offset
        _encode(nd, Rotation.from_matrix(M @ mats[:, j]), trans[:, j] @ M.T)
    return _build(nodes, scaled)


def resample(data: BvhData, fps: float) -> BvhData:
    """``data`` at ``fps`` frames per second: local rotations slerped and translations
    interpolated linearly (:func:`mcmr.body.kinematics.resample_transforms`, output frame t at time
    t / fps, from the file's rate :attr:`BvhData.fps`), each joint's angles re-encoded in its own
    channel order (a joint with one or two rotation channels gets all three); frame time 1 / fps.
    As :class:`~mcmr.io.motion_file.LoadOptions` ``fps`` does, nothing is interpolated when
    ``fps`` is the file's rate (to 1e-6). Raises :class:`ConfigError` for a bad rate,
    :class:`BvhError` for a file without frames."""
    if not (np.isfinite(fps) and fps > 0):
        raise ConfigError(f"{data.path}: fps must be positive, got {fps}")
    if data.n_frames == 0:
        raise BvhError(data.path, None, "no frames to resample")
    if np.isclose(fps, data.fps, rtol=1e-6):
        return dataclasses.replace(data, frame_time=1.0 / fps)
    rot, trans = local_transforms(data)
    rot, trans = resample_transforms(rot, trans, data.fps, fps)
    n, J = trans.shape[:2]
    q = rot.as_quat().reshape(n, J, 4)
    nodes = _nodes(data)
    for j, nd in enumerate(nodes):
        nd.values = np.zeros((n, len(nd.channels)))
        if nd.is_end or not nd.channels:
            continue
        r = Rotation.from_quat(q[:, j]) if any(c in _ROT for c in nd.channels) else None
        _encode(nd, r, trans[:, j] if any(c in _POS for c in nd.channels) else None)
    return _build(nodes, dataclasses.replace(data, frames=np.zeros((n, 0))), 1.0 / fps)


def lying_turn(head: Sequence[float] = (0.0, -1.0)) -> Rotation:
    """The quarter turn of :func:`lie_down`: about the horizontal axis that takes +Y (the body's
    up) to the horizontal direction ``head`` = (x, z) (normalised)."""
    d = np.array([head[0], 0.0, head[1]], dtype=np.float64)
    norm = np.linalg.norm(d)
    if not (np.isfinite(norm) and norm > 1e-9):
        raise ConfigError(f"lying: the head direction must be a horizontal vector, got {head!r}")
    axis = np.cross([0.0, 1.0, 0.0], d / norm)
    return Rotation.from_rotvec(0.5 * np.pi * axis)


def lie_down(data: BvhData, head: Sequence[float] = (0.0, -1.0)) -> BvhData:
    """``data`` lying on the floor: on every frame the body is turned by :func:`lying_turn`
    about its root, its up pointing along the horizontal direction ``head`` = (x, z), and moved
    vertically so that its lowest joint or end site is at the source's usual floor contact (the
    median over frames of its lowest point, file units; toe ends in a standing capture); the
    root's horizontal path is kept. Rigid on every frame (bones and the pose are the source's),
    the motion of the limbs kept relative to the root; a standing capture becomes one of a body
    on its back or front (or side, by its heading) on the floor, as in floor exercises,
    stretches and crawling. For a +Y up file (before :func:`to_units_and_up`)."""
    R = lying_turn(head)
    rot, trans = local_transforms(data)
    n, J = data.n_frames, len(data.names)
    pos, _ = forward_kinematics(data.parents, rot, trans)
    level = float(np.median(pos[..., 1].min(axis=1)))
    mats = rot.as_matrix().reshape(n, J, 3, 3)
    nodes = _nodes(data)
    for j in np.flatnonzero(data.parents < 0):
        tree = _subtree(data, int(j))
        rel = (pos[:, tree] - trans[:, j, None]) @ R.as_matrix().T  # (n, k, 3)
        t = trans[:, j].copy()
        t[:, 1] = level - rel[..., 1].min(axis=1)
        _encode(nodes[j], R * Rotation.from_matrix(mats[:, j]), t)
    return _build(nodes, data)


def mean_root_path(path: str | Path) -> np.ndarray:
    """(2,) the mean horizontal (x, z) position of the first root of the BVH file ``path`` over
    its frames, file units (where :func:`lie_down` should not lay a body: its partner). Read
    once per file version in a process (every job of a lying variant asks for every file)."""
    st = Path(path).stat()
    return _mean_root_path(str(Path(path).resolve()), st.st_mtime_ns, st.st_size).copy()


@functools.lru_cache(maxsize=64)
def _mean_root_path(path: str, mtime_ns: int, size: int) -> np.ndarray:
    del mtime_ns, size  # the cache key: a rewritten file is read again
    data = read_bvh(path)
    _, trans = local_transforms(data)
    root = int(np.flatnonzero(data.parents < 0)[0])
    return trans[:, root][:, [0, 2]].mean(axis=0)


def _subtree(data: BvhData, root: int) -> np.ndarray:
    """Indices of ``root`` and every node below it (parents precede children)."""
    inside = np.zeros(len(data.names), dtype=bool)
    inside[root] = True
    for j, p in enumerate(data.parents):
        if p >= 0 and inside[p]:
            inside[j] = True
    return np.flatnonzero(inside)


def drop_first_row(data: BvhData) -> BvhData:
    """``data`` without frame 0 (the T-pose the cgspeed converter adds). Raises
    :class:`BvhError` when no frame would be left."""
    if data.n_frames < 2:
        raise BvhError(data.path, None, f"{data.n_frames} frame(s): none left after row 0")
    return dataclasses.replace(data, frames=data.frames[1:].copy())


# --------------------------------------------------------------------------- rigs


def _hip_joints(data: BvhData, keep_as: Mapping[str, str]) -> tuple[BvhData, dict[str, str]]:
    """Remove LHipJoint/RHipJoint when they are identity joints; otherwise they stay, and the
    returned rename maps them to ``keep_as``."""
    ident = set(identity_joints(data))
    gone = [n for n in ("LHipJoint", "RHipJoint") if n in ident]
    kept = {n: keep_as[n] for n in ("LHipJoint", "RHipJoint") if n not in ident}
    return (remove_identity_joints(data, gone) if gone else data), kept


def smpl_like(data: BvhData) -> BvhData:
    """A cgspeed CMU capture as a 22-joint SMPL-like rig (:data:`SMPL_LIKE_NAMES`): root, lhip,
    lknee, lankle, ltoe, rhip, rknee, rankle, rtoe, lowerback, upperback, chest, lowerneck,
    upperneck, lclavicle, lshoulder, lelbow, lwrist, rclavicle, rshoulder, relbow, rwrist
    (:data:`SMPL_LIKE_RENAME`).

    The finger and thumb subtrees, Head (upperneck = Neck1 is the top leaf) and every end site
    are dropped; LHipJoint and RHipJoint, identity joints in every shipped file, are removed
    (exact). In a file where they are not identity joints they are kept as ``lhipjoint`` /
    ``rhipjoint`` (24 joints). Zero-offset joints that remain, as in cgspeed: lowerback (at
    root), lowerneck and l/rclavicle (at chest). Units and frames are the input's. Raises
    :class:`BvhError` when a cgspeed joint is missing.
    """
    _need(data, [*SMPL_LIKE_RENAME, *_CGSPEED_DROP, "Head", "LHipJoint", "RHipJoint"], "smpl_like")
    d = drop_end_sites(drop_subtrees(data, [*_CGSPEED_DROP, "Head"]))
    d, kept = _hip_joints(d, {"LHipJoint": "lhipjoint", "RHipJoint": "rhipjoint"})
    return rename(d, {**SMPL_LIKE_RENAME, **kept})


def _unit(v: np.ndarray, what: str, path: str) -> np.ndarray:
    norm = float(np.linalg.norm(v))
    if not norm > 0:
        raise BvhError(path, None, f"{what} has a zero OFFSET: no direction")
    return v / norm


def lab_like(data: BvhData, unit: float = CMU_UNIT_M) -> BvhData:
    """A cgspeed CMU capture as a 27-joint lab rig (:data:`LAB_LIKE_NAMES`): Hips, Spine,
    Spine1, Spine2, Spine3, Neck, Head, {Left,Right}{Shoulder, Arm, ForeArm, Hand, HandEnd,
    HandThumb1, UpLeg, Leg, Foot, ToeBase}.

    Construction (exact): the finger and thumb subtrees and every end site are dropped (Head is
    a leaf); LHipJoint/RHipJoint, identity joints, are removed; the spine is renamed
    (:data:`LAB_LIKE_RENAME`: LowerBack, Spine, Spine1, Neck, Neck1 -> Spine, Spine1, Spine2,
    Spine3, Neck); the cgspeed *Shoulder, identity joints at the chest, are removed and a new
    *Shoulder inserted at :data:`LAB_CLAVICLE_FRACTION` along the clavicle bone
    (:func:`split_bone` of *Arm); each *Hand gets two rigid leaves (:func:`add_leaf`):
    *HandEnd, :data:`LAB_HAND_END_M` along the dropped *HandIndex1 OFFSET, and *HandThumb1,
    :data:`LAB_THUMB_M` at :data:`LAB_THUMB_ANGLE_DEG` to it, turned towards the dropped thumb's
    end site (the hand's rest frame), both converted to file units with ``unit`` (metres per file
    unit).

    Zero-offset joints that remain: Spine (cgspeed LowerBack, at Hips) and Spine3 (cgspeed Neck,
    at Spine2); both rotate. In a file where LHipJoint/RHipJoint or *Shoulder are not identity
    joints, the hip joints are kept (29 joints) and the cgspeed *Shoulder stays as it is (zero
    offset at Spine2). Raises :class:`BvhError` when a cgspeed joint is missing.
    """
    if not (np.isfinite(unit) and unit > 0):
        raise ConfigError(f"{data.path}: unit must be a positive number of metres, got {unit}")
    need = [*LAB_LIKE_RENAME, "Hips", "Head", "LHipJoint", "RHipJoint", *_CGSPEED_DROP]
    for s in ("Left", "Right"):
        need += [f"{s}{j}" for j in ("Shoulder", "Arm", "ForeArm", "Hand", "HandIndex1")]
    need += ["LThumb_End", "RThumb_End"]
    _need(data, need, "lab_like")
    leaves: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for s, thumb in (("Left", "LThumb"), ("Right", "RThumb")):
        u = _unit(data.offsets[data.names.index(f"{s}HandIndex1")], f"{s}HandIndex1", data.path)
        t = _unit(data.offsets[data.names.index(f"{thumb}_End")], f"{thumb}_End", data.path)
        w = t - (t @ u) * u
        if not np.linalg.norm(w) > 1e-6:
            raise BvhError(data.path, None, f"{thumb}_End is parallel to {s}HandIndex1")
        w /= np.linalg.norm(w)
        a = np.radians(LAB_THUMB_ANGLE_DEG)
        d = np.cos(a) * u + np.sin(a) * w
        leaves[s] = (u * (LAB_HAND_END_M / unit), d * (LAB_THUMB_M / unit))
    out = drop_end_sites(drop_subtrees(data, _CGSPEED_DROP))
    out, _ = _hip_joints(out, {"LHipJoint": "LHipJoint", "RHipJoint": "RHipJoint"})
    ident = set(identity_joints(out))
    for s in ("Left", "Right"):
        if f"{s}Shoulder" in ident:
            out = remove_identity_joints(out, [f"{s}Shoulder"])
            out = split_bone(out, f"{s}Arm", f"{s}Shoulder", LAB_CLAVICLE_FRACTION)
        end, thumb1 = leaves[s]
        out = add_leaf(out, f"{s}Hand", f"{s}HandEnd", end)
        out = add_leaf(out, f"{s}Hand", f"{s}HandThumb1", thumb1)
    return rename(out, LAB_LIKE_RENAME)


def make_variant(
    src: str | Path,
    out: str | Path,
    rig: str | None = None,
    fps: float | None = None,
    z_up_metres: bool = False,
    unit: float = CMU_UNIT_M,
    drop_t_pose: bool = True,
    lying: Sequence[float] | None = None,
) -> Path:
    """Write a stress variant of the BVH file ``src`` to ``out``; returns ``out``.

    Steps, each exact (their order does not change the motion): drop row 0 (``drop_t_pose``,
    the cgspeed T-pose), the rig (``'smpl_like'``, ``'lab_like'`` or None), lying on the
    floor (``lying``: the horizontal direction (x, z) its head points to, :func:`lie_down`;
    None: standing), metres Z-up
    (``z_up_metres``, ``unit`` metres per file unit: read it back with ``LoadOptions(unit=1,
    up_axis='z')``), resampling to ``fps`` (None: keep the file's rate). Raises
    :class:`ConfigError` for an unknown rig, :class:`BvhError` for a file that cannot be read or
    transformed.
    """
    if rig is not None and rig not in RIGS:
        raise ConfigError(f"{src}: rig must be one of {RIGS} or None, got {rig!r}")
    data = read_bvh(src)
    if drop_t_pose:
        data = drop_first_row(data)
    if rig == "smpl_like":
        data = smpl_like(data)
    elif rig == "lab_like":
        data = lab_like(data, unit=unit)
    if lying is not None:
        data = lie_down(data, lying)
    if z_up_metres:
        data = to_units_and_up(data, unit, "z")
    if fps is not None:
        data = resample(data, fps)
    return write_bvh_data(out, data)
