"""Independent groups of characters and sub-scenes (groups of characters, ranges of frames)."""

from __future__ import annotations

import numpy as np

from mcmr.core.motion import Motion
from mcmr.core.scene import Character, Scene, make_scene
from mcmr.model.mesh import InteractionMeshes


def character_groups(scene: Scene, meshes: InteractionMeshes) -> list[np.ndarray]:
    """Characters that no mesh edge of any frame connects, as independent groups.

    The bones, pin, acceleration, contact, slide and floor parts act within one character, so
    each group is an independent problem with the same solution as the joint one. Collisions
    couple characters: the caller does not split a problem that has them.
    """
    C = scene.n_characters
    parent = list(range(C))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    ch = scene.character
    e = np.concatenate(meshes.edges)
    link = np.zeros((C, C), dtype=bool)  # characters joined by an edge in some frame
    link[ch[e[:, 0]], ch[e[:, 1]]] = True
    for a, b in np.argwhere(link):
        ra, rb = find(int(a)), find(int(b))
        if ra != rb:
            parent[ra] = rb
    roots = np.array([find(c) for c in range(C)])
    return [np.flatnonzero(roots == r) for r in np.unique(roots)]


def subproblem(scene: Scene, meshes: InteractionMeshes, group: np.ndarray):
    """The scene, joint indices, bone indices and meshes of one group of characters."""
    if len(group) == scene.n_characters:
        return scene, np.arange(scene.n_joints), np.arange(len(scene.bones)), meshes
    joints = np.flatnonzero(np.isin(scene.character, group))
    bones = np.flatnonzero(np.isin(scene.bone_character, group))
    remap = -np.ones(scene.n_joints, dtype=np.int64)
    remap[joints] = np.arange(len(joints))
    edges = tuple(remap[e[(remap[e[:, 0]] >= 0) & (remap[e[:, 1]] >= 0)]] for e in meshes.edges)
    sub = make_scene([scene.characters[c] for c in group])
    return sub, joints, bones, InteractionMeshes(meshes.kind, edges, len(joints))


def frame_range(scene: Scene, start: int, stop: int) -> Scene:
    """The scene's frames ``start:stop``."""
    chars = [
        Character(c.name, Motion(c.motion.skeleton, c.motion.positions[start:stop], c.motion.fps))
        for c in scene.characters
    ]
    return make_scene(chars)
