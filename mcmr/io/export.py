"""Export retargeted motion: BVH (one file per character) and CSV of joint positions.

BVH: joint rotations are recovered from the retargeted positions. Every bone's rotation is the
smallest rotation that turns the source bone onto the retargeted bone, applied on top of the
source's own rotation of that bone, so the source's twist about the bone is kept. A joint with
several children (hips, chest) cannot turn all of its bones with one rotation once the solver
has changed the angles between them; so, as in the CMU files themselves, each of its children
hangs from its own zero-offset joint (named after the file's merged joint, e.g. ``LHipJoint``).
Forward kinematics of the written file gives the solver's positions up to the bone-length
tolerance of the solve.

Conventions: +Y up, channels ``Xposition Yposition Zposition Zrotation Xrotation Yrotation``
(root) and ``Zrotation Xrotation Yrotation`` (joints), intrinsic, degrees; lengths in file units
of ``unit`` metres (default 0.01: centimetres, as MotionBuilder expects).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mcmr.body.kinematics import min_rotation
from mcmr.core.checks import is_positive
from mcmr.core.errors import ValidationError
from mcmr.io.atomic import atomic_write_text
from mcmr.io.motion_file import SourceFrames

EULER = "ZXY"
ROT_CHANNELS = "Zrotation Xrotation Yrotation"
POS_CHANNELS = "Xposition Yposition Zposition"


@dataclass
class _Node:
    name: str
    parent: int  # index into the node list, -1 for the root
    offset: np.ndarray  # (3,) metres
    joint: int  # kept joint it stands for (helpers: the kept parent), for its position
    end_site: bool
    helper: bool = False  # a zero-offset joint of its own for one bone of a branching joint
    glob: np.ndarray | None = None  # (n, 3, 3)
    leaf: np.ndarray | None = None  # (3,) metres: End Site offset of a kept leaf joint


def mean_bone_lengths(positions: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(m,) mean over frames of each joint's distance to its parent (metres; 0 for roots)."""
    d = positions - positions[:, np.maximum(parents, 0)]
    return np.linalg.norm(d, axis=-1).mean(axis=0)


def body_scale(lengths: np.ndarray, offsets: np.ndarray, parents: np.ndarray) -> float:
    """The character's size against its source: the median ratio of its bone ``lengths``
    (m,) to the source's rest ``offsets`` (m, 3), over the joints that have a parent."""
    has = parents >= 0
    src_len = np.linalg.norm(offsets, axis=1)
    return float(np.median(lengths[has] / np.maximum(src_len[has], 1e-12)))


def export_nodes(
    positions: np.ndarray, src: SourceFrames, lengths: np.ndarray | None = None
) -> list[_Node]:
    """The export hierarchy of one character and every node's global rotation per frame.

    Args:
        positions: (n, m, 3) retargeted positions of the character (metres).
        src: the character's source rotations (same joints and frames).
        lengths: (m,) bone length of every joint's bone to its parent (default: the mean over
            frames of the retargeted lengths).
    """
    sk = src.motion.skeleton
    names, parents, off = sk.names, sk.parents, sk.offsets
    n, m, _ = positions.shape
    if src.joint_frames.shape[:2] != (n, m):
        raise ValidationError(
            f"export: {m} joints x {n} frames of positions but the source has "
            f"{src.joint_frames.shape[1]} joints x {src.joint_frames.shape[0]} frames"
        )
    if lengths is None:
        lengths = mean_bone_lengths(positions, parents)
    children: list[list[int]] = [[] for _ in range(m)]
    for j, p in enumerate(parents):
        if p >= 0:
            children[p].append(j)
    taken = set(names)
    src_len = np.linalg.norm(off, axis=1)
    scale = body_scale(lengths, sk.offsets, parents)
    nodes: list[_Node] = []
    node_of = -np.ones(m, dtype=np.int64)  # node index of each kept joint
    owner = -np.ones(m, dtype=np.int64)  # node whose rotation turns the bone to each joint
    for j in range(m):
        p = parents[j]
        parent_node = -1
        if p >= 0:
            parent_node = node_of[p]
            if len(children[p]) > 1:  # a zero-offset joint of its own for this bone
                helper = src.offset_parent[j]
                if helper in taken:
                    helper = f"{names[p]}_{names[j]}"
                nodes.append(_Node(helper, parent_node, np.zeros(3), p, False, helper=True))
                parent_node = len(nodes) - 1
            owner[j] = parent_node
        direction = off[j] / max(src_len[j], 1e-12)
        o = direction * lengths[j] if p >= 0 else np.zeros(3)
        nodes.append(_Node(names[j], parent_node, o, j, bool(src.is_end_site[j])))
        node_of[j] = len(nodes) - 1
    # Global rotations: owners of bones turn the source bone onto the retargeted bone.
    for j in range(m):
        nodes[node_of[j]].glob = src.joint_frames[:, j]
    for j in range(m):
        if parents[j] < 0:
            continue
        B = src.bone_frames[:, j]
        src_dir = B @ off[j]
        new_dir = positions[:, j] - positions[:, parents[j]]
        if (np.linalg.norm(new_dir, axis=-1) < 1e-9).any():
            f = int(np.argmax(np.linalg.norm(new_dir, axis=-1) < 1e-9))
            raise ValidationError(
                f"export: bone {names[parents[j]]}->{names[j]} has zero length at frame {f}"
            )
        nodes[owner[j]].glob = min_rotation(src_dir, new_dir) @ B
    for j, kids in enumerate(children):
        nd = nodes[node_of[j]]
        if nd.end_site:
            nd.glob = None
        elif len(kids) == 0:  # a leaf that is a joint in the file: End Site along its child
            nd.leaf = src.leaf_offsets[j] * scale
    return nodes


def _local_euler(nodes: list[_Node]) -> list[np.ndarray]:
    out = []
    for nd in nodes:
        if nd.end_site:
            out.append(np.zeros((0, 3)))
            continue
        G = nd.glob
        local = G if nd.parent < 0 else np.swapaxes(nodes[nd.parent].glob, 1, 2) @ G
        out.append(Rotation.from_matrix(local).as_euler(EULER, degrees=True))
    return out


def _fmt(v) -> str:
    return " ".join(f"{x:.10f}" for x in v)


def write_bvh(
    path: str | Path,
    positions: np.ndarray,
    src: SourceFrames,
    fps: float,
    unit: float = 0.01,
) -> Path:
    """Write one character's retargeted ``positions`` (n, m, 3, metres) as a BVH file."""
    if not is_positive(unit):
        raise ValidationError(
            f"export unit must be a finite number > 0 metres per file unit, got {unit}"
        )
    if not np.isfinite(positions).all():
        raise ValidationError(f"{path}: positions are not finite; nothing written")
    nodes = export_nodes(positions, src)
    euler = _local_euler(nodes)
    kids = [[k for k, c in enumerate(nodes) if c.parent == i] for i in range(len(nodes))]
    lines = ["HIERARCHY"]

    def emit(i: int, depth: int) -> None:
        nd, pad = nodes[i], "  " * depth
        if nd.end_site:
            lines.extend([f"{pad}End Site", f"{pad}{{", f"{pad}  OFFSET {_fmt(nd.offset / unit)}"])
            lines.append(f"{pad}}}")
            return
        kind = "ROOT" if nd.parent < 0 else "JOINT"
        lines.extend(
            [f"{pad}{kind} {nd.name}", f"{pad}{{", f"{pad}  OFFSET {_fmt(nd.offset / unit)}"]
        )
        chans = f"6 {POS_CHANNELS} {ROT_CHANNELS}" if nd.parent < 0 else f"3 {ROT_CHANNELS}"
        lines.append(f"{pad}  CHANNELS {chans}")
        for k in kids[i]:
            emit(k, depth + 1)
        if not kids[i]:
            leaf = nd.leaf if nd.leaf is not None else np.zeros(3)
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET {_fmt(leaf / unit)}"])
            lines.append(f"{pad}  }}")
        lines.append(f"{pad}}}")

    roots = [i for i, nd in enumerate(nodes) if nd.parent < 0]
    if len(roots) != 1:
        raise ValidationError(f"{path}: a character must have one root joint, got {len(roots)}")
    emit(roots[0], 0)
    n = positions.shape[0]
    lines += ["MOTION", f"Frames: {n}", f"Frame Time: {1.0 / fps:.10f}"]
    root_joint = nodes[roots[0]].joint
    cols = [positions[:, root_joint] / unit]
    order = []

    def walk(i: int) -> None:
        if not nodes[i].end_site:
            order.append(i)
            for k in kids[i]:
                walk(k)

    walk(roots[0])
    cols += [euler[i] for i in order]
    table = np.concatenate(cols, axis=1)
    body = "\n".join(" ".join(f"{x:.10f}" for x in row) for row in table)
    out = Path(path)
    atomic_write_text(out, "\n".join(lines) + "\n" + body + "\n")
    return out


def write_positions_csv(
    path: str | Path,
    positions: np.ndarray,
    joint_names,
    character,
    character_names,
    fps: float,
    parents=None,
) -> Path:
    """Long-format CSV: frame, time (s), character, joint, parent (its name, empty for a
    root; with ``parents``), x, y, z (metres, +Y up). One character's rows are a positions
    file :mod:`mcmr.io.positions` reads."""
    import pandas as pd

    n, m, _ = positions.shape
    names = np.asarray([str(v) for v in joint_names])
    cols = {
        "frame": np.repeat(np.arange(n), m),
        "time_s": np.repeat(np.arange(n) / fps, m),
        "character": np.tile(np.asarray(character_names)[np.asarray(character)], n),
        "joint": np.tile(names, n),
    }
    if parents is not None:
        par = np.asarray(parents)
        cols["parent"] = np.tile(np.where(par >= 0, names[np.maximum(par, 0)], ""), n)
    cols.update(x=positions[..., 0].ravel(), y=positions[..., 1].ravel(),
                z=positions[..., 2].ravel())  # fmt: skip
    out = Path(path)
    atomic_write_text(out, pd.DataFrame(cols).to_csv(index=False, float_format="%.9f"))
    return out
