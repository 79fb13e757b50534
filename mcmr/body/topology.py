"""A skeleton from its topology: which joints of a file to keep, and the body parts of the kept
skeleton, for rigs that no skeleton config describes.

Nothing here reads joint names: everything comes from the joint tree (parents), the bone
lengths and one pose (metres, +Y up by :mod:`mcmr.core.conventions`).

**Which joints are kept** (:func:`infer_selection`, the *length rule*): end sites are dropped,
except the one at the top of the head; joints with a zero offset are merged into their parent;
and a *leaf* whose bone is shorter than :data:`TINY_LEAF` (2.5%) of the skeleton's span (its
longest joint-to-joint path, about 1.25 standing heights: 5 cm for a 1.7 m person) is dropped,
again and again until none is left, so a finger or thumb chain of short bones goes as a whole
and the hand ends at the wrist (on the CMU files: exactly ``conf/skeleton/cmu_mb.yaml``'s
selection); then, where a joint's kept children are two or more leaves each shorter than the
joint's own bone (a hand's fingers and thumb: CMU's ASF files), those go too.

**Body parts** (:func:`infer_parts`): the *trunk* runs from the root through every joint whose
subtree holds more than one end; the single-ended subtrees that hang from it are the limbs, the
first two (nearest the root) the **legs**, the next two the **arms**; where the trunk ends in
several single-ended branches, the two most alike are the arms and the rest the neck and head.
(A rig whose limbs do not hang like this falls back to heights: the two lowest ends are the
feet, the highest the head.) Then:

- the **spine** is the path from the root to the head; its last two joints (one, where only
  one is above the arms) are ``normal``, the rest ``stiff``; bones up to where the arms leave
  are ``torso``, above it ``neck``, the last ``head``;
- in a limb, the **knee** (elbow) is the joint at the top of the limb's last long bone (a
  last bone shorter than half the one before it is a toe or hand segment), which is
  ``loose``; the others are ``normal``; the leaf of a leg is a **foot** (toe) and the joints
  below the knee's lower bone its planted-contact joints (ankle and toe); the leaf of an arm is a
  **hand**;
- capsule classes follow the knee (elbow): ``pelvis`` / ``shoulder`` above it, ``thigh`` /
  ``upper_arm`` into it, ``shin`` / ``forearm`` out of it, ``foot`` / ``hand`` below.

On the CMU cgspeed skeleton this gives exactly ``conf/skeleton/cmu_mb.yaml``'s maps (tested).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mcmr.core.conventions import UP_AXIS
from mcmr.core.errors import ConfigError

LEG_CLASSES = ("pelvis", "thigh", "shin", "foot")
ARM_CLASSES = ("shoulder", "upper_arm", "forearm", "hand")
EXTRA_CLASS = "hand"
"""Capsule class of a bone on no body chain (a prop, a tail, a spare end)."""

TINY_LEAF = 0.025
"""A leaf bone shorter than this fraction of the skeleton's span is dropped (the length rule)."""

COINCIDENT_M = 1e-6
"""Offsets shorter than this (metres) are zero: the joint is merged into its parent."""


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
    how: str = "structure"

    def describe(self) -> str:
        """One line for the log: what was inferred."""
        loose = [n for n, c in self.stiffness.items() if c == "loose"]
        stiff = [n for n, c in self.stiffness.items() if c == "stiff"]
        return (
            f"feet {self.feet}, hands {self.hands}, knees {self.knees}, elbows {self.elbows}, "
            f"spine {self.spine}, stiff {stiff}, loose {loose}, planted-foot joints "
            f"{self.contact_joints}, capsules {self.bone_class} (from the {self.how})"
        )


@dataclass(frozen=True)
class InferredSelection:
    """Which joints of a file :func:`infer_selection` keeps.

    Attributes:
        drop: joints dropped with their subtrees (tiny leaves: finger ends, thumbs).
        end_sites: joints whose end site is kept (the head's).
        span: the skeleton's span, metres (its longest joint-to-joint path).
    """

    drop: tuple[str, ...]
    end_sites: tuple[str, ...]
    span: float


def _children(parents: np.ndarray) -> list[list[int]]:
    kids: list[list[int]] = [[] for _ in range(len(parents))]
    for j, p in enumerate(parents):
        if p >= 0:
            kids[int(p)].append(j)
    return kids


def tree_span(parents: np.ndarray, lengths: np.ndarray, keep: np.ndarray | None = None) -> float:
    """Longest path between two joints of the tree (metres), bone ``j`` (joint j to its parent)
    of length ``lengths[j]``; only joints with ``keep`` (parents precede children)."""
    m = len(parents)
    keep = np.ones(m, bool) if keep is None else keep
    down = np.zeros(m)  # longest path from j down into its subtree
    best = 0.0
    for j in range(m - 1, -1, -1):
        if not keep[j]:
            continue
        kids = [k for k in range(m) if parents[k] == j and keep[k]]
        reach = sorted((down[k] + lengths[k] for k in kids), reverse=True)
        down[j] = reach[0] if reach else 0.0
        best = max(best, sum(reach[:2]))
    return float(best)


def infer_selection(
    names, parents: np.ndarray, offsets: np.ndarray, is_end_site: np.ndarray
) -> InferredSelection:
    """The joints of a file skeleton to keep, by the length rule (module docstring).

    Args:
        names, parents (J,), offsets (J, 3) metres, is_end_site (J,): the file's tree, parents
            first.
    """
    parents = np.asarray(parents, dtype=np.int64)
    end = np.asarray(is_end_site, bool)
    length = np.linalg.norm(np.asarray(offsets, float), axis=1)
    length[parents < 0] = 0.0
    keep = ~end
    span = tree_span(parents, length, keep)
    limit = TINY_LEAF * span
    dropped: list[int] = []
    while True:
        has_kept_child = np.zeros(len(names), bool)
        has_kept_child[parents[(parents >= 0) & keep]] = True
        leaf = keep & ~has_kept_child & (parents >= 0)
        tiny = np.flatnonzero(leaf & (length < limit))
        if not len(tiny):
            # then digits: a joint whose kept children are two or more leaves, each shorter
            # than the joint's own bone, is a hand (fingers and thumb) or a foot: they go
            for j in np.unique(parents[leaf]):
                kids = np.flatnonzero((parents == j) & keep)
                if len(kids) >= 2 and leaf[kids].all() and (length[kids] < length[j]).all():
                    tiny = np.union1d(tiny, kids)
        if not len(tiny):
            break
        keep[tiny] = False
        dropped += [int(j) for j in tiny]
    # Joints dropped with their subtree: the topmost dropped ones (not under another dropped one).
    gone = set(dropped)
    drop = tuple(names[j] for j in sorted(gone) if int(parents[j]) not in gone)
    # The head's end site: the end site of the kept leaf highest in the tree's trunk. Decided
    # on the kept tree by infer_parts' rule, without a pose: the leaf farthest from the root
    # along the trunk is not known yet, so every kept leaf's end site is a candidate and the
    # caller keeps the head's (:func:`head_end_site`).
    return InferredSelection(drop, (), span)


def head_end_site(
    names, parents: np.ndarray, offsets: np.ndarray, is_end_site: np.ndarray, head: str, span: float
) -> tuple[str, ...]:
    """``(head,)`` if the head joint has an end site that the length rule keeps, else ``()``."""
    parents = np.asarray(parents)
    for j, n in enumerate(names):
        if n != head:
            continue
        for k in np.flatnonzero(parents == j):
            if is_end_site[k] and np.linalg.norm(offsets[k]) >= TINY_LEAF * span:
                return (head,)
    return ()


def _path_to_root(j: int, parents: np.ndarray) -> list[int]:
    out = [j]
    while parents[out[-1]] >= 0:
        out.append(int(parents[out[-1]]))
    return out[::-1]


def _chain(start: int, kids: list[list[int]]) -> list[int]:
    """The path from ``start`` down to the leaf of its single-ended subtree."""
    out = [start]
    while kids[out[-1]]:
        out.append(kids[out[-1]][0])
    return out


def _alike(a: list[int], b: list[int], length: np.ndarray) -> float:
    """How unlike two chains are (0: mirror images): joint count and bone lengths."""
    if len(a) != len(b):
        return float("inf")
    la, lb = length[a], length[b]
    return float(np.abs(la - lb).sum() / max(la.sum() + lb.sum(), 1e-12))


def _most_alike_pair(chains: list[list[int]], length: np.ndarray) -> tuple[int, int] | None:
    best, pair = float("inf"), None
    for i in range(len(chains)):
        for k in range(i + 1, len(chains)):
            d = _alike(chains[i], chains[k], length)
            if d < best:
                best, pair = d, (i, k)
    return pair


def _structure(root, kids, nleaf, length, height):
    """(legs, arms, head chain end, arm branch joint) from the trunk's shape, or None."""
    limbs: list[list[int]] = []
    j = root
    branch_of_arms = None
    while True:
        singles = [k for k in kids[j] if nleaf[k] == 1]
        multis = [k for k in kids[j] if nleaf[k] >= 2]
        if len(multis) == 1:
            if len(limbs) == 2 and len(singles) >= 2:
                branch_of_arms = j
            limbs += [_chain(k, kids) for k in singles]
            j = multis[0]
            continue
        if multis:
            return None  # two multi-ended branches: not a body we know
        top = [_chain(k, kids) for k in singles]
        break
    if len(limbs) >= 4:
        legs, arms = limbs[:2], limbs[2:4]
    elif len(limbs) == 2 and len(top) >= 3:
        pair = _most_alike_pair(top, length)
        if pair is None:
            return None
        arms = [top[pair[0]], top[pair[1]]]
        top = [c for i, c in enumerate(top) if i not in pair]
        legs, branch_of_arms = limbs, j
    elif not limbs and len(top) >= 5:  # every limb at one joint: the two lowest ends are feet
        order = sorted(range(len(top)), key=lambda i: height[top[i][-1]])
        legs = [top[i] for i in order[:2]]
        rest = [top[i] for i in order[2:]]
        pair = _most_alike_pair(rest, length)
        if pair is None:
            return None
        arms = [rest[pair[0]], rest[pair[1]]]
        top = [c for i, c in enumerate(rest) if i not in pair]
        branch_of_arms = j
    else:
        return None
    if not top:
        return None
    # The head: the highest of what is left at the trunk's top (a mirror pair there is eyes).
    if len(top) >= 3:
        pair = _most_alike_pair(top, length)
        if pair is not None:
            top = [c for i, c in enumerate(top) if i not in pair] or top
    head = max(top, key=lambda c: height[c[-1]])[-1]
    return legs, arms, head, branch_of_arms if branch_of_arms is not None else j


def _by_heights(root, parents, leaves, height):
    """The fallback: head the highest leaf, limbs leaving at the root legs (else the two
    lowest ends)."""
    head = max(leaves, key=lambda j: height[j])
    on_spine = set(_path_to_root(head, parents))
    limbs = [[j for j in _path_to_root(leaf, parents) if j not in on_spine]
             for leaf in leaves if leaf != head]  # fmt: skip
    at_root = [int(parents[c[0]]) == root for c in limbs]
    if all(at_root) or not any(at_root):
        lowest = sorted(range(len(limbs)), key=lambda i: height[limbs[i][-1]])[:2]
        at_root = [i in lowest for i in range(len(limbs))]
    legs = [c for c, leg in zip(limbs, at_root, strict=True) if leg]
    arms = [c for c, leg in zip(limbs, at_root, strict=True) if not leg]
    branches = [int(parents[c[0]]) for c in arms]
    branch = max(branches, key=lambda j: height[j]) if branches else root
    return legs, arms, head, branch


def _hinge(chain: list[int], length: np.ndarray) -> int:
    """Index in ``chain`` of its knee (elbow). Walking back from the end, a bone shorter than
    half the one before it is a hand or foot segment (toe, hand end), skipped; the knee is the
    joint at the top of the last long bone (bone of joint j: from its parent to j)."""
    i = len(chain) - 1
    while i >= 2 and length[chain[i]] < 0.5 * length[chain[i - 1]]:
        i -= 1
    return max(i - 1, 0)


def infer_parts(names, parents: np.ndarray, pose: np.ndarray, source: str = "") -> BodyParts:
    """Body parts of one character: ``names`` (m,), ``parents`` (m,), ``pose`` (m, 3) metres."""
    parents = np.asarray(parents)
    pose = np.asarray(pose, float)
    m = len(names)
    roots = np.flatnonzero(parents < 0)
    if len(roots) != 1:
        raise ConfigError(f"{source}: a character needs exactly one root, got {len(roots)}")
    root = int(roots[0])
    kids = _children(parents)
    leaves = [j for j in range(m) if not kids[j]]
    if len(leaves) < 5:
        raise ConfigError(
            f"{source}: cannot infer the body parts of a skeleton with {len(leaves)} ends "
            f"(a head, two hands and two feet needed); name them in the skeleton config"
        )
    length = np.zeros(m)
    has = parents >= 0
    length[has] = np.linalg.norm(pose[has] - pose[parents[has]], axis=1)
    nleaf = np.zeros(m, dtype=np.int64)
    for j in range(m - 1, -1, -1):
        nleaf[j] = 1 if not kids[j] else sum(nleaf[k] for k in kids[j])
    height = pose[:, UP_AXIS] - pose[root, UP_AXIS]
    parts = BodyParts()
    found = _structure(root, kids, nleaf, length, height)
    if found is None:
        found = _by_heights(root, parents, leaves, height)
        parts.how = "heights of one pose (the trunk's shape is not a body's)"
    else:
        parts.how = "trunk's shape"
    legs, arms, head, arm_branch = found
    spine = _path_to_root(head, parents)
    parts.spine = [names[j] for j in spine[:-1]]
    n_sp = len(spine)
    above = spine.index(arm_branch) if arm_branch in spine else n_sp - 3
    n_head = min(2, n_sp - 1 - above)  # the head's joints: at most two, above the arms
    for k, j in enumerate(spine):
        parts.stiffness[names[j]] = "normal" if 0 < k and k >= n_sp - n_head else "stiff"
        if k:
            parts.bone_class[names[j]] = (
                "head" if k == n_sp - 1 else "neck" if k > above else "torso"
            )
    for chain, leg in [(c, True) for c in legs] + [(c, False) for c in arms]:
        classes = LEG_CLASSES if leg else ARM_CLASSES
        h = _hinge(chain, length)
        for k, j in enumerate(chain):
            parts.stiffness[names[j]] = "loose" if k == h and len(chain) > 1 else "normal"
            parts.bone_class[names[j]] = classes[min(max(k - h + 1, 0), 3)]
        if len(chain) >= 2:
            (parts.knees if leg else parts.elbows).append(names[chain[h]])
        if leg:
            parts.feet.append(names[chain[-1]])
            below = chain[h + 1 :] if len(chain) > 1 else chain
            parts.contact_joints += [names[j] for j in below]
        else:
            parts.hands.append(names[chain[-1]])
    for j in range(m):  # joints on no body chain: a prop, a tail, a spare end
        parts.stiffness.setdefault(names[j], "normal")
        if parents[j] >= 0:
            parts.bone_class.setdefault(names[j], EXTRA_CLASS)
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
