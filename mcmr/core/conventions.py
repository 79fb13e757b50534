"""Conventions used everywhere in mcmr, written down once.

Units
    Lengths are metres, time is seconds, angles in BVH files are degrees. A reader converts file
    units to metres at the boundary (``unit`` factor, e.g. CMU: 0.056444 m per unit); nothing
    inside the library sees file units.

Axes
    Right-handed world frame, +Y up (``UP_AXIS = 1``), the floor is the plane y = ``floor_height``
    (0 by default), the ground plane is X-Z. A file captured with another up axis declares it
    (``sequence.up_axis`` / ``characters[i].up_axis``: ``y`` or ``z``), and a left-handed one its
    ``handedness``; the reader turns it into this frame at the boundary (mirror in x, then
    :func:`to_canonical`), so everything downstream (floor, metrics, plots, export) sees a
    right-handed +Y-up frame. Exports are written in this frame.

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

UP_AXES = ("y", "z")
"""Up axes a capture may declare; the first, mcmr's own, is the default of every file."""

HANDEDNESS = ("right", "left")
"""Handedness a capture may declare, the first the default; a left-handed one is mirrored in x
at the boundary."""

DEFAULT_UP_AXIS = UP_AXES[0]
DEFAULT_HANDEDNESS = HANDEDNESS[0]


def check_choice(value: object, choices: tuple[str, ...], key: str) -> None:
    """ConfigError naming ``key`` unless ``value`` is one of ``choices`` (the one check of
    up axes and handedness, wherever they are given)."""
    if value not in choices:
        from mcmr.core.errors import ConfigError

        raise ConfigError(f"{key} must be one of {choices}, got {value!r}")


MIRROR_X = ((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
"""The mirror that turns a left-handed frame into a right-handed one (x -> -x)."""


def to_canonical(up_axis: str):
    """(3, 3) rotation from a right-handed frame with ``up_axis`` up to mcmr's (+Y up):
    'z' maps (x, y, z) to (x, z, -y)."""
    import numpy as np

    if up_axis == "y":
        return np.eye(3)
    if up_axis == "z":
        return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    check_choice(up_axis, UP_AXES, "up_axis")
    raise AssertionError("unreachable")
