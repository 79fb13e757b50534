"""What an energy term declares about its operator, and the check made when it is added.

The linear solvers rely on the structure of the Hessian: ``banded`` and ``schur`` need every
coupling between frames to be at most :data:`MAX_FRAME_OFFSET` frames apart and between the
same unknown (joint and axis) of those frames, and no coupling between the axes of a frame.
Each term states this of itself (:class:`TermStructure`); :func:`check_structure` compares
the statement with the term's operator when the term is added to a problem, and an energy the
solvers cannot take is refused there, naming the term, instead of being found in a solver's
``prepare``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from mcmr.core.errors import ConfigError

MAX_FRAME_OFFSET = 2
"""Frames apart that the linear solvers' band can couple (the acceleration term's reach)."""


@dataclass(frozen=True)
class TermStructure:
    """How a term's operator couples unknowns.

    Attributes:
        frame_offset: most frames apart two unknowns of one operator row may be (0: the term
            acts frame by frame; 1: velocity; 2: acceleration).
        cross_axis: whether a row may mix the x, y, z of positions.
    """

    frame_offset: int = 0
    cross_axis: bool = False


def measured_structure(A: sp.spmatrix, n_joints: int) -> tuple[int, bool, bool]:
    """(frame offset, cross-axis, same unknown across frames) of operator ``A`` (rows x 3mn),
    from its sparsity: the largest frame distance within a row, whether a row touches two axes,
    and whether every row that spans frames touches one (joint, axis) only."""
    A = sp.csr_matrix(A)
    A.eliminate_zeros()
    starts = A.indptr[:-1][np.diff(A.indptr) > 0]
    if len(starts) == 0:
        return 0, False, True
    s = 3 * n_joints
    frame, within = A.indices // s, A.indices % s

    def spread(v: np.ndarray) -> np.ndarray:
        return np.maximum.reduceat(v, starts) - np.minimum.reduceat(v, starts)

    frames = spread(frame)
    cross_axis = bool(spread(within % 3).max() > 0)
    same = bool((spread(within)[frames > 0] == 0).all())
    return int(frames.max()), cross_axis, same


def check_structure(name: str, declared: TermStructure, A: sp.spmatrix, n_joints: int) -> None:
    """Refuse term ``name`` (ConfigError naming it) when its operator ``A`` does not have the
    structure it declares, or has one the linear solvers cannot take."""
    offset, cross_axis, same = measured_structure(A, n_joints)
    if offset > declared.frame_offset or (cross_axis and not declared.cross_axis):
        raise ConfigError(
            f"energy term {name!r} declares {declared} but its operator couples frames "
            f"{offset} apart{' and mixes axes' if cross_axis else ''}: fix its structure"
        )
    why = [
        *(["axes"] if declared.cross_axis else []),
        *([] if same else ["different unknowns of different frames"]),
        *(
            [f"frames {declared.frame_offset} apart"]
            if declared.frame_offset > MAX_FRAME_OFFSET
            else []
        ),
    ]
    if why:
        raise ConfigError(
            f"energy term {name!r} couples {' and '.join(why)}: the linear solvers take "
            f"couplings of at most {MAX_FRAME_OFFSET} frames, between the same joint and axis, "
            "and none between axes"
        )
