"""Body parts from a skeleton's topology, for skeleton configs that name none.

From the joint tree (names, parents) and one pose (positions, metres, +Y up by
:mod:`mcmr.conventions`):

- the **head** is the leaf highest above the root; the **spine** is the path from the root to
  it; its last two joints (the head joint and its end) are ``normal``, the rest (always the
  root) ``stiff``;
- every other leaf ends a **limb**: the path from where it leaves the spine (or root) to the
  leaf. A limb that leaves at the root is a **leg**, one that leaves higher up the spine an
  **arm** (a skeleton whose limbs all leave at one joint: the two lowest ends are the feet);
- in each limb the second joint (knee, elbow) is ``loose``, the others ``normal``; the leaf of a
  leg is a **foot** (toe), its parent the ankle; the leaf of an arm is a **hand**;
- capsule classes follow the position along the chain (leg: pelvis, thigh, shin, foot; arm:
  shoulder, upper_arm, forearm; spine: torso, then neck for the two bones below the head's end,
  and head).

On the CMU cgspeed skeleton this gives exactly ``conf/skeleton/cmu_mb.yaml``'s explicit maps
(tested).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mcmr.conventions import UP_AXIS
from mcmr.errors import ConfigError

LEG_CLASSES = ("pelvis", "thigh", "shin", "foot")
ARM_CLASSES = ("shoulder", "upper_arm", "forearm")


@dataclass
class BodyParts:
    """What the skeleton config says about a skeleton, inferred (joint names)."""

    stiffness: dict[str, str] = field(default_factory=dict)
    spine: list[str] = field(default_factory=list)
    feet: list[str] = field(default_factory=list)
    hands: list[str] = field(default_factory=list)
    end_effectors: list[str] = field(default_factory=list)
    knees: list[str] = field(default_factory=list)
    elbows: list[str] = field(default_factory=list)
    contact_joints: list[str] = field(default_factory=list)
    bone_class: dict[str, str] = field(default_factory=dict)


def _path_to_root(j: int, parents: np.ndarray) -> list[int]:
    out = [j]
    while parents[out[-1]] >= 0:
        out.append(int(parents[out[-1]]))
    return out[::-1]


def infer_parts(names, parents: np.ndarray, pose: np.ndarray, source: str = "") -> BodyParts:
    """Body parts of one character: ``names`` (m,), ``parents`` (m,), ``pose`` (m, 3)."""
    parents = np.asarray(parents)
    m = len(names)
    roots = np.flatnonzero(parents < 0)
    if len(roots) != 1:
        raise ConfigError(f"{source}: a character needs exactly one root, got {len(roots)}")
    root = int(roots[0])
    has_child = np.zeros(m, bool)
    has_child[parents[parents >= 0]] = True
    leaves = [j for j in range(m) if not has_child[j]]
    if len(leaves) < 5:
        raise ConfigError(
            f"{source}: cannot infer the body parts of a skeleton with {len(leaves)} ends "
            f"(a head, two hands and two feet needed); name them in the skeleton config"
        )
    height = pose[:, UP_AXIS] - pose[root, UP_AXIS]
    head = max(leaves, key=lambda j: height[j])
    spine = _path_to_root(head, parents)
    on_spine = set(spine)
    parts = BodyParts()
    parts.spine = [names[j] for j in spine[:-1]]
    for k, j in enumerate(spine):
        parts.stiffness[names[j]] = "normal" if 0 < k and k >= len(spine) - 2 else "stiff"
    n_sp = len(spine)
    for k, j in enumerate(spine[1:], start=1):
        parts.bone_class[names[j]] = (
            "head" if k == n_sp - 1 else "neck" if k >= n_sp - 3 else "torso"
        )
    limbs = []
    for leaf in leaves:
        if leaf == head:
            continue
        path = _path_to_root(leaf, parents)
        limbs.append([j for j in path if j not in on_spine])
    at_root = [int(parents[c[0]]) == root for c in limbs]
    if all(at_root) or not any(at_root):  # no spine branching to tell legs from arms
        lowest = sorted(range(len(limbs)), key=lambda i: height[limbs[i][-1]])[:2]
        at_root = [i in lowest for i in range(len(limbs))]
    for chain, leg in zip(limbs, at_root, strict=True):
        classes = LEG_CLASSES if leg else ARM_CLASSES
        for k, j in enumerate(chain):
            parts.stiffness[names[j]] = "loose" if k == 1 else "normal"
            parts.bone_class[names[j]] = classes[min(k, len(classes) - 1)]
        if len(chain) >= 2:
            (parts.knees if leg else parts.elbows).append(names[chain[1]])
        if leg:
            parts.feet.append(names[chain[-1]])
            parts.contact_joints += [names[j] for j in chain[-2:]]
        else:
            parts.hands.append(names[chain[-1]])
    missing = [j for j in range(m) if names[j] not in parts.stiffness]
    for j in missing:  # joints off every path (cannot happen in a tree; kept for safety)
        parts.stiffness[names[j]] = "normal"
    parts.end_effectors = [*parts.hands, *parts.feet, names[head]]
    return parts


def merge_parts(per_character: list[BodyParts]) -> BodyParts:
    """The parts of several characters by joint name (first wins on a conflict)."""
    out = BodyParts()
    for p in per_character:
        for k, v in p.stiffness.items():
            out.stiffness.setdefault(k, v)
        for k, v in p.bone_class.items():
            out.bone_class.setdefault(k, v)
        for key in ("spine", "feet", "hands", "end_effectors", "knees", "elbows"):
            have = getattr(out, key)
            have += [n for n in getattr(p, key) if n not in have]
        out.contact_joints += [n for n in p.contact_joints if n not in out.contact_joints]
    return out
