"""Import files with Blender's own importers and dump every bone's world positions per frame.

Runs inside Blender's Python, never mcmr's (Blender 5's `bpy` module pins numpy < 2):

    .venv-blender/bin/python tests/clients/blender_read.py OUT.npz --fps 60 A.bvh B.bvh
    blender -b --python tests/clients/blender_read.py -- OUT.npz --fps 60 run.glb

`.glb`/`.gltf` files go through `bpy.ops.import_scene.gltf`, `.bvh` files through
`bpy.ops.import_anim.bvh` (lengths times `--bvh-scale`, default 0.01: centimetres; its Y-up
axes, as the file says). The scene runs at `--fps`. glTF's time t is Blender's frame t * fps;
the BVH importer starts a clip at frame 1 at the earliest (it clamps `frame_start` to 1), so
its file frame k is Blender's k + 1. Frames are numbered as in the files, from 0. `OUT.npz`
holds, per armature object and bone, `<armature>/<bone>/head` and `.../tail`: (frames, 3) world
positions in Blender's frame (+Z up, metres), and `frames`: the frame numbers read.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import bpy
import numpy as np


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="blender_read.py")
    p.add_argument("out", type=Path)
    p.add_argument("files", nargs="+", type=Path)
    p.add_argument("--fps", type=float, required=True)
    p.add_argument("--bvh-scale", type=float, default=0.01)
    p.add_argument("--frames", type=int, help="read frames 0..N-1 (default: the clip's)")
    ns = p.parse_args(argv)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps = round(ns.fps)
    scene.render.fps_base = round(ns.fps) / ns.fps
    kinds = {f.suffix.lower() == ".bvh" for f in ns.files}
    if len(kinds) > 1:
        raise SystemExit("give either glTF files or BVH files, not both (their frames differ)")
    first = 1 if kinds.pop() else 0  # Blender's frame of the files' frame 0
    for f in ns.files:
        if f.suffix.lower() in (".glb", ".gltf"):
            bpy.ops.import_scene.gltf(filepath=str(f))
        elif f.suffix.lower() == ".bvh":
            bpy.ops.import_anim.bvh(
                filepath=str(f), global_scale=ns.bvh_scale, frame_start=first,
                use_fps_scale=False, rotate_mode="NATIVE",
            )  # fmt: skip
        else:
            raise SystemExit(f"{f}: not a .glb, .gltf or .bvh file")
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    if not arms:
        raise SystemExit("no armature was imported")
    last = max(int(round(a.frame_range[1])) for a in bpy.data.actions) if bpy.data.actions else 0
    frames = range(ns.frames if ns.frames is not None else last + 1 - first)
    out: dict[str, list] = {}
    for k in frames:
        scene.frame_set(k + first)
        for arm in arms:
            mw = arm.matrix_world
            for b in arm.pose.bones:
                out.setdefault(f"{arm.name}/{b.name}/head", []).append(tuple(mw @ b.head))
                out.setdefault(f"{arm.name}/{b.name}/tail", []).append(tuple(mw @ b.tail))
    arrays = {k: np.asarray(v) for k, v in out.items()}
    np.savez(ns.out, frames=np.asarray(list(frames)), **arrays)
    return 0


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:]
    sys.exit(main(args))
