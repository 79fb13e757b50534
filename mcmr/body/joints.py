"""Joint selection: which joints of a file skeleton become solver joints.

Applied after forward kinematics of the full file skeleton, so dropped or merged joints still
contribute their rotations to their descendants.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mcmr.core.errors import ConfigError
from mcmr.core.skeleton import Skeleton


@dataclass(frozen=True)
class JointSelection:
    """Rules for reducing a file skeleton.

    Attributes:
        drop: joints removed together with their whole subtree (e.g. CMU fingers and thumbs).
        end_sites: joints whose End Site is kept (as ``<joint>_End``); other end sites are dropped.
        merge_coincident: merge joints whose rest offset is (near) zero into their parent.
        coincident_tol: offset norm (metres) below which a joint counts as coincident.
    """

    drop: Sequence[str] = ()
    end_sites: Sequence[str] = ()
    merge_coincident: bool = True
    coincident_tol: float = 1e-6
    source: str = field(default="skeleton config", compare=False)


def select_joints(
    names: Sequence[str],
    parents: np.ndarray,
    offsets: np.ndarray,
    is_end_site: np.ndarray,
    positions: np.ndarray,
    selection: JointSelection,
) -> tuple[Skeleton, np.ndarray]:
    """Reduce a full skeleton and its FK positions according to ``selection``.

    Args:
        names, parents, offsets (metres), is_end_site: the full skeleton, parents first.
        positions: (n_frames, J_full, 3) FK positions, metres.

    Returns:
        The reduced skeleton (offsets recomputed from the rest pose) and (n_frames, J, 3) positions.
    """
    idx, kept_parent, new_parents, new_offsets = selection_indices(
        names, parents, offsets, is_end_site, selection
    )
    skel = Skeleton(tuple(names[j] for j in idx), new_parents, new_offsets.reshape(-1, 3))
    return skel, np.ascontiguousarray(positions[:, idx])


def selection_indices(
    names: Sequence[str],
    parents: np.ndarray,
    offsets: np.ndarray,
    is_end_site: np.ndarray,
    selection: JointSelection,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Which joints of the full skeleton ``selection`` keeps.

    Returns:
        idx (J,): full-skeleton index of every kept joint; kept_parent (J_full,): nearest kept
        ancestor of every full joint (-1: none); the kept skeleton's parents and rest offsets.
    """
    names = list(names)
    J = len(names)
    known = set(names)
    for key, lst in (("drop", selection.drop), ("end_sites", selection.end_sites)):
        unknown = [x for x in lst if x not in known]
        if unknown:
            raise ConfigError(f"{selection.source}: {key} names joints not in the file: {unknown}")
    keep = np.ones(J, dtype=bool)
    dropped, end_sites = set(selection.drop), set(selection.end_sites)
    for j in range(J):
        p = parents[j]
        if names[j] in dropped or (p >= 0 and not keep[p] and names[p] in dropped):
            keep[j] = False
            dropped.add(names[j])
        elif is_end_site[j] and names[p] not in end_sites:
            keep[j] = False
    merged = np.zeros(J, dtype=bool)
    if selection.merge_coincident:
        norm = np.linalg.norm(offsets, axis=1)
        merged = (parents >= 0) & (norm < selection.coincident_tol) & keep
        keep &= ~merged
    # Nearest kept ancestor of every joint (a merged joint stands in for its parent).
    new_index = -np.ones(J, dtype=np.int64)
    new_index[keep] = np.arange(int(keep.sum()))
    kept_parent = -np.ones(J, dtype=np.int64)
    for j in range(J):
        p = parents[j]
        while p >= 0 and not keep[p]:
            if not merged[p]:
                if keep[j]:
                    raise ConfigError(
                        f"{selection.source}: joint {names[j]!r} is kept but its ancestor "
                        f"{names[p]!r} is dropped without being coincident with its parent"
                    )
                break
            p = parents[p]
        kept_parent[j] = p
    rest = np.zeros((J, 3))
    for j in range(J):
        rest[j] = offsets[j] + (rest[parents[j]] if parents[j] >= 0 else 0.0)
    idx = np.flatnonzero(keep)
    new_parents = np.array([new_index[kept_parent[j]] if kept_parent[j] >= 0 else -1 for j in idx])
    new_offsets = np.array(
        [rest[j] - rest[kept_parent[j]] if kept_parent[j] >= 0 else rest[j] for j in idx]
    )
    return idx, kept_parent, new_parents, new_offsets


def selection_fits(selection: JointSelection, names: Sequence[str]) -> list[str]:
    """The joints ``selection`` names (drop, end_sites) that are not in ``names``."""
    known = set(names)
    return [x for x in (*selection.drop, *selection.end_sites) if x not in known]


def infer_joint_selection(
    names: Sequence[str],
    parents: np.ndarray,
    offsets: np.ndarray,
    is_end_site: np.ndarray,
    source: str = "the file",
) -> JointSelection:
    """The joints to keep of a file skeleton no config describes (:mod:`mcmr.body.topology`'s
    length rule): tiny leaves dropped, zero offsets merged, the head's end site kept.

    Args:
        names, parents (J,), offsets (J, 3) metres (any up axis), is_end_site (J,).
    """
    from mcmr.body.topology import head_end_site, infer_parts, infer_selection

    inferred = infer_selection(names, parents, offsets, is_end_site)
    first = JointSelection(drop=inferred.drop, source=f"inferred skeleton of {source}")
    idx, _, new_parents, new_offsets = selection_indices(
        names, parents, offsets, is_end_site, first
    )
    rest = np.zeros((len(idx), 3))
    for k, p in enumerate(new_parents):
        rest[k] = new_offsets[k] + (rest[p] if p >= 0 else 0.0)
    kept = [names[j] for j in idx]
    parts = infer_parts(kept, new_parents, rest, source)
    head = parts.end_effectors[-1]
    ends = head_end_site(names, parents, offsets, is_end_site, head, inferred.span)
    return JointSelection(
        drop=inferred.drop,
        end_sites=ends,
        merge_coincident=True,
        source=f"inferred skeleton of {source}",
    )
