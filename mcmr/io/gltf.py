"""Export retargeted motion as one binary glTF 2.0 file (GLB) with a skinned body per character.

What the file holds, per character:
- a node named after the character (the skeleton's root, identity transform) over the joint
  hierarchy of :func:`mcmr.io.export.export_nodes`, the same as the BVH export's: one node per
  kept joint, named as in ``retargeted.npz``, and the BVH's zero-offset helper joints (e.g.
  ``LHipJoint``) where a joint has several children;
- a skin over those joint nodes, its bind pose the source's rest pose (every local rotation
  identity) at the character's size;
- a body mesh weighted to its bones: one capsule per bone, around the bone in the bind pose,
  with the radius the method uses for it (``skeleton.capsule_radius`` of its class) times the
  character's size, every vertex weighted 1 to the joint whose rotation turns the bone;
- a material named ``<character>_body`` with the character's colour (the page's and the
  figures' colours).

One animation, ``retargeted``, has every frame of the clip at its rate: each joint node's
rotation (linear, quaternions kept on one hemisphere from frame to frame) and the root's
translation. Node offsets are the bones' mean retargeted lengths (constant over the clip, as
in a BVH), so each joint's animated world position is ``retargeted.npz``'s up to the solve's
bone-length tolerance. The static transforms of the nodes are frame 0's, so a client that does
not play the animation shows the first frame.

Conventions: glTF's own, which are mcmr's (+Y up, metres, right-handed); floats are float32.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mcmr.body.geometry import capsule_mesh
from mcmr.core.errors import ValidationError
from mcmr.io.atomic import atomic_write
from mcmr.io.export import body_scale, export_nodes, mean_bone_lengths
from mcmr.io.motion_file import SourceFrames

# glTF component types and buffer-view targets (glTF 2.0 spec, 3.6.2 and 3.6.1)
_FLOAT, _UBYTE, _USHORT, _UINT = 5126, 5121, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_TYPES = {1: "SCALAR", 3: "VEC3", 4: "VEC4", 16: "MAT4"}


@dataclass(frozen=True)
class BodyCharacter:
    """One character of a GLB export.

    Attributes:
        name: the character's name (its skeleton root node, skin and mesh are named after it).
        positions: (n, m, 3) retargeted joint positions, metres.
        src: the character's source rotations on the same joints and frames.
        radius: (m,) capsule radius of each joint's bone to its parent at the source's size,
            metres (the root's entry is not used).
        colour: the body's colour, ``#rrggbb`` (sRGB).
    """

    name: str
    positions: np.ndarray
    src: SourceFrames
    radius: np.ndarray
    colour: str


def srgb_to_linear(colour: str) -> list[float]:
    """``#rrggbb`` as linear RGB in [0, 1] (glTF's ``baseColorFactor`` is linear)."""
    c = colour.lstrip("#")
    if len(c) != 6:
        raise ValidationError(f"colour {colour!r} is not #rrggbb")
    try:
        v = np.array([int(c[i : i + 2], 16) for i in (0, 2, 4)]) / 255.0
    except ValueError:
        raise ValidationError(f"colour {colour!r} is not #rrggbb") from None
    lin = np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)
    return [float(x) for x in lin]


class _Binary:
    """The GLB's one buffer: accessors appended to it, each in its own 4-byte-aligned view."""

    def __init__(self) -> None:
        import pygltflib as g

        self.g = g
        self.blob = bytearray()
        self.views: list = []
        self.accessors: list = []

    def add(self, a: np.ndarray, component: int, target: int | None = None,
            bounds: bool = False) -> int:  # fmt: skip
        """Append ``a`` (count, k) or (count,) as one accessor; returns its index."""
        dtype = {_FLOAT: "<f4", _UBYTE: "u1", _USHORT: "<u2", _UINT: "<u4"}[component]
        a = np.ascontiguousarray(a, dtype=dtype)
        width = 1 if a.ndim == 1 else int(np.prod(a.shape[1:]))
        data = a.tobytes()
        self.blob += b"\0" * (-len(self.blob) % 4)
        self.views.append(
            self.g.BufferView(
                buffer=0, byteOffset=len(self.blob), byteLength=len(data), target=target
            )  # fmt: skip
        )
        self.blob += data
        flat = a.reshape(len(a), width)
        acc = self.g.Accessor(
            bufferView=len(self.views) - 1,
            componentType=component,
            count=len(a),
            type=_TYPES[width],
        )
        if bounds:
            acc.min = [float(x) for x in flat.min(axis=0)]
            acc.max = [float(x) for x in flat.max(axis=0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1


def _continuous(q: np.ndarray) -> np.ndarray:
    """(n, 4) quaternions with each on the hemisphere of the previous (no flip between frames)."""
    q = q.copy()
    for k in range(1, len(q)):
        if np.dot(q[k], q[k - 1]) < 0:
            q[k] = -q[k]
    return q


def write_glb(path: str | Path, characters: list[BodyCharacter], fps: float) -> Path:
    """Write ``characters`` (all on the same frames) as one GLB at ``fps``; returns its path.

    Errors (non-finite positions, a zero-length bone, frames that differ between characters)
    are ValidationErrors naming the file; nothing is written then.
    """
    import pygltflib as g

    out = Path(path)
    if not characters:
        raise ValidationError(f"{out}: no characters to export")
    if not (np.isfinite(fps) and fps > 0):
        raise ValidationError(f"{out}: the frame rate must be a number > 0, got {fps!r}")
    n = characters[0].positions.shape[0]
    if n < 1:
        raise ValidationError(f"{out}: no frames to export")
    for ch in characters:
        if ch.positions.shape[0] != n:
            raise ValidationError(
                f"{out}: character {ch.name!r} has {ch.positions.shape[0]} frames, "
                f"{characters[0].name!r} {n}"
            )
        if not np.isfinite(ch.positions).all():
            raise ValidationError(
                f"{out}: positions of {ch.name!r} are not finite; nothing written"
            )
    buf = _Binary()
    nodes: list = []
    scene_nodes: list[int] = []
    skins, meshes, materials, channels, samplers = [], [], [], [], []
    times = buf.add(np.arange(n) / float(fps), _FLOAT, bounds=True)

    def animate(node: int, path_: str, values: np.ndarray) -> None:
        samplers.append(g.AnimationSampler(input=times, output=buf.add(values, _FLOAT)))
        channels.append(
            g.AnimationChannel(
                sampler=len(samplers) - 1, target=g.AnimationChannelTarget(node=node, path=path_)
            )  # fmt: skip
        )

    for ch in characters:
        try:
            ex = export_nodes(ch.positions, ch.src)
        except ValidationError as e:
            raise ValidationError(f"{out}: character {ch.name!r}: {e}") from None
        parents = ch.src.motion.skeleton.parents
        size = body_scale(mean_bone_lengths(ch.positions, parents), ch.src.motion.skeleton.offsets,
                          parents)  # fmt: skip
        char_node = len(nodes)
        first = char_node + 1
        kids = [[k for k, c in enumerate(ex) if c.parent == i] for i in range(len(ex))]
        roots = [i for i, nd in enumerate(ex) if nd.parent < 0]
        if len(roots) != 1:
            raise ValidationError(
                f"{out}: character {ch.name!r} must have one root joint, got {len(roots)}"
            )
        nodes.append(g.Node(name=ch.name, children=[first + roots[0]]))
        scene_nodes.append(char_node)
        # Rest (bind) pose: identity local rotations, root at the origin.
        rest = np.zeros((len(ex), 3))
        for i, nd in enumerate(ex):  # parents come before their children
            if nd.parent >= 0:
                rest[i] = rest[nd.parent] + nd.offset
        for i, nd in enumerate(ex):
            node = g.Node(name=nd.name, children=[first + k for k in kids[i]] or None)
            if nd.end_site:
                node.translation = [float(x) for x in nd.offset]
            else:
                G = nd.glob
                local = G if nd.parent < 0 else np.swapaxes(ex[nd.parent].glob, 1, 2) @ G
                q = _continuous(Rotation.from_matrix(local).as_quat())  # (x, y, z, w)
                node.rotation = [float(x) for x in q[0]]
                animate(first + i, "rotation", q)
                if nd.parent < 0:
                    t = ch.positions[:, nd.joint]
                    node.translation = [float(x) for x in t[0]]
                    animate(first + i, "translation", t)
                else:
                    node.translation = [float(x) for x in nd.offset]
            nodes.append(node)
        joints = list(range(first, first + len(ex)))
        ibm = np.tile(np.eye(4), (len(ex), 1, 1))
        ibm[:, :3, 3] = -rest
        skins.append(
            g.Skin(
                name=ch.name,
                skeleton=char_node,
                joints=joints,
                inverseBindMatrices=buf.add(np.swapaxes(ibm, 1, 2).reshape(len(ex), 16), _FLOAT),
            )
        )
        # The body: a capsule per bone, weighted to the joint whose rotation turns it.
        verts, norms, tris, owner = [], [], [], []
        for i, nd in enumerate(ex):
            if nd.parent < 0 or nd.helper:
                continue
            r = float(ch.radius[nd.joint]) * size
            v, nrm, t = capsule_mesh(rest[nd.parent], rest[i], r)
            tris.append(t + sum(len(x) for x in verts))
            verts.append(v)
            norms.append(nrm)
            owner.append(np.full(len(v), nd.parent))
        if not verts:
            raise ValidationError(f"{out}: character {ch.name!r} has no bones to give a body")
        V = np.concatenate(verts)
        W = np.zeros((len(V), 4))
        W[:, 0] = 1.0
        J = np.zeros((len(V), 4), dtype=np.int64)
        J[:, 0] = np.concatenate(owner)
        joint_type = _UBYTE if len(ex) < 256 else _USHORT
        T = np.concatenate(tris).reshape(-1)
        attrs = g.Attributes(
            POSITION=buf.add(V, _FLOAT, _ARRAY_BUFFER, bounds=True),
            NORMAL=buf.add(np.concatenate(norms), _FLOAT, _ARRAY_BUFFER),
            JOINTS_0=buf.add(J, joint_type, _ARRAY_BUFFER),
            WEIGHTS_0=buf.add(W, _FLOAT, _ARRAY_BUFFER),
        )
        index_type = _USHORT if len(V) < 65536 else _UINT
        materials.append(
            g.Material(
                name=f"{ch.name}_body",
                pbrMetallicRoughness=g.PbrMetallicRoughness(
                    baseColorFactor=[*srgb_to_linear(ch.colour), 1.0],
                    metallicFactor=0.0,
                    roughnessFactor=0.8,
                ),
            )
        )
        meshes.append(
            g.Mesh(
                name=f"{ch.name}_body",
                primitives=[
                    g.Primitive(
                        attributes=attrs,
                        indices=buf.add(T, index_type, _ELEMENT_ARRAY_BUFFER),
                        material=len(materials) - 1,
                    )
                ],
            )
        )
    for c, ch in enumerate(characters):  # skinned meshes at the scene's root, untransformed
        nodes.append(g.Node(name=f"{ch.name}_body", mesh=c, skin=c))
        scene_nodes.append(len(nodes) - 1)
    gltf = g.GLTF2(
        asset=g.Asset(version="2.0", generator="mcmr"),
        scene=0,
        scenes=[g.Scene(name="retargeted", nodes=scene_nodes)],
        nodes=nodes,
        skins=skins,
        meshes=meshes,
        materials=materials,
        animations=[g.Animation(name="retargeted", channels=channels, samplers=samplers)],
        accessors=buf.accessors,
        bufferViews=buf.views,
        buffers=[g.Buffer(byteLength=len(buf.blob))],
    )
    gltf.set_binary_blob(bytes(buf.blob))

    def write(tmp: str) -> None:
        if not gltf.save_binary(tmp):
            raise ValidationError(f"{out}: the glTF library wrote nothing")

    atomic_write(out, write)
    return out
