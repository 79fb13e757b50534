"""Conventions used everywhere in mcmr, written down once.

Units
    Lengths are metres, time is seconds, angles in BVH files are degrees. A reader converts file
    units to metres at the boundary (``unit`` factor, e.g. CMU: 0.056444 m per unit); nothing
    inside the library sees file units.

Axes
    Right-handed world frame, +Y up (``UP_AXIS = 1``), the floor is the plane y = ``floor_height``
    (0 by default), the ground plane is X-Z.

Arrays
    A motion is ``positions`` of shape ``(n_frames, n_joints, 3)``, float64, metres, with ``fps``.
    A scene stacks its characters' joints along axis 1 in character order; ``character[j]`` is the
    character index of joint ``j`` and ``parents[j]`` the index of its parent in the same stacked
    list (-1 for a root). A bone is named by its child joint and is the segment child-parent.

Solver unknowns
    Frame-major, then joint, then axis: the flat index of (frame i, joint j, axis a) is
    ``(i * n_joints + j) * 3 + a``.

Rotations (BVH)
    Channels are applied in the order they are listed, intrinsically: ``Zrotation Yrotation
    Xrotation`` means ``R = Rz @ Ry @ Rx`` acting on column vectors; a child's global position is
    ``p_parent + R_parent @ (offset + translation_channels)``.

Acceleration
    Second differences are per frame (``x[i-1] - 2 x[i] + x[i+1]``, metres) unless the solver's
    ``acceleration_units`` is ``per_second2``, which divides them by ``dt**2``.
"""

from __future__ import annotations

UP_AXIS: int = 1
"""Index of the vertical axis (+Y up)."""

GROUND_AXES: tuple[int, int] = (0, 2)
"""Indices of the two horizontal axes."""

FLOOR_HEIGHT: float = 0.0
"""Default floor height in metres along ``UP_AXIS``."""

CMU_UNIT_M: float = 0.056444
"""Metres per CMU unit (1/0.45 inch)."""

MIN_DISTANCE_M: float = 1e-6
"""Distances below this are clamped when forming inverse-distance Laplacian weights."""

POSITION_DTYPE = "float64"
