"""Render an exported GLB in Blender (headless, Cycles on the CPU): the README's picture.

Runs inside Blender's Python (the `bpy` module of `.venv-blender`, or `blender -b --python`):

    .venv-blender/bin/python docs/render_glb.py RUN/export/retargeted.glb \
        docs/images/glb_in_blender.png --frame 64 --fps 60

It imports the file with Blender's own glTF importer, goes to the frame (the file's time
frame / fps), adds a floor, a sun and a camera looking at the characters from the side, and
renders. Nothing of mcmr is imported: what is drawn is what Blender read from the file.
"""

from __future__ import annotations

import argparse
import math
import sys

import bpy
from mathutils import Vector


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="render_glb.py")
    p.add_argument("glb")
    p.add_argument("out")
    p.add_argument("--frame", type=int, default=0)
    p.add_argument("--fps", type=float, default=60.0)
    p.add_argument("--size", type=int, nargs=2, default=(1200, 640))
    p.add_argument("--samples", type=int, default=24)
    ns = p.parse_args(argv)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps = round(ns.fps)
    scene.render.fps_base = round(ns.fps) / ns.fps
    bpy.ops.import_scene.gltf(filepath=ns.glb)
    for ob in list(bpy.data.objects):  # the importer's bone shapes: not part of the scene
        if ob.type == "MESH" and ob.name.startswith("Icosphere"):
            bpy.data.objects.remove(ob)
    scene.frame_set(ns.frame)
    bodies = [o for o in scene.objects if o.type == "MESH"]
    dg = bpy.context.evaluated_depsgraph_get()
    pts = []
    for o in bodies:
        ev = o.evaluated_get(dg)
        mesh = ev.to_mesh()
        pts += [ev.matrix_world @ v.co for v in mesh.vertices]
        ev.to_mesh_clear()
    lo = Vector((min(v.x for v in pts), min(v.y for v in pts), min(v.z for v in pts)))
    hi = Vector((max(v.x for v in pts), max(v.y for v in pts), max(v.z for v in pts)))
    centre, extent = (lo + hi) / 2, hi - lo
    bpy.ops.mesh.primitive_plane_add(size=40, location=(centre.x, centre.y, 0.0))
    floor = bpy.context.object
    mat = bpy.data.materials.new("floor")
    mat.diffuse_color = (0.8, 0.8, 0.78, 1.0)
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (0.75, 0.75, 0.72, 1)
    floor.data.materials.append(mat)
    bpy.ops.object.light_add(type="SUN", rotation=(math.radians(50), 0, math.radians(30)))
    bpy.context.object.data.energy = 3.0
    world = bpy.data.worlds.new("sky")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.9, 0.92, 0.95, 1)
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.8
    scene.world = world
    # Camera: from the side of the line between the characters, a little above, all in view.
    width = max(extent.x, extent.y, 1.0)
    dist = 1.35 * max(width / 1.6, extent.z) / math.tan(math.radians(20))
    side = Vector((0.0, -1.0, 0.0)) if extent.x >= extent.y else Vector((1.0, 0.0, 0.0))
    cam_loc = centre + side * dist + Vector((0, 0, extent.z * 0.25))
    bpy.ops.object.camera_add(location=cam_loc)
    cam = bpy.context.object
    cam.data.angle = math.radians(40)
    direction = (centre + Vector((0, 0, -extent.z * 0.05))) - cam_loc
    cam.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = ns.samples
    scene.render.resolution_x, scene.render.resolution_y = ns.size
    scene.render.filepath = ns.out
    scene.render.image_settings.file_format = "PNG"
    bpy.ops.render.render(write_still=True)
    print(f"rendered {ns.glb} frame {ns.frame} -> {ns.out}")
    return 0


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:]
    sys.exit(main(args))
