"""Input and resource limits (config key ``limits``; docs/robustness.md).

Hostile or mistaken input must fail early with a message naming the file and the limit, not
exhaust memory: motion files are checked for size before they are read, their joint and frame
counts while they are parsed, and the full space-time solve is replaced by the windowed solve
when its estimated memory exceeds ``memory_gb``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from mcmr.core.errors import ConfigError

# Peak memory of a full solve per frame and squared joint count (bytes), per linear solver:
# about 1.3x the tracemalloc peaks (banded 546 at 400 and 800 frames x 40 joints; schur, with
# its two-frame preconditioner, 222 on DB-WS and 305 on mcmr's method, and 438 with per-axis
# stiffness, which needs a factor per axis; tests/test_limits.py) and above the RSS growth
# measured over a solve (banded 1.02 MB a frame at 400 frames; 40 joints). reference (SuperLU)
# is counted as banded.
BYTES_PER_FRAME_JOINT2 = {
    "banded": 720.0,
    "schur": 390.0,
    "schur_per_axis": 570.0,
    "reference": 720.0,
}
# Memory of loading a motion per joint and frame (local transforms, quaternions, forward
# kinematics; tracemalloc peak of motion_from_bvh: 168 B), bytes.
LOAD_BYTES_PER_JOINT_FRAME = 200.0
# What a job holds besides the solve (interpreter, libraries, scene), bytes.
BASE_BYTES = 100e6


@dataclass
class Limits:
    """Limits on what one job reads and solves; each one is a config key ``limits.<name>``.

    Attributes:
        max_file_mb: largest motion file (``.bvh``, ``.amc``, ``.asf``) read, MiB.
        max_joints: most joints in one file's hierarchy (end sites included).
        max_frames: most frames in one file, after resampling, and for ``sequence.loop_to``.
        max_fps: highest frame rate, of a file and of ``sequence.fps``.
        memory_gb: memory budget of one solve, GiB: a full solve estimated above it runs
            windowed instead (:func:`fit_window`).
    """

    max_file_mb: float = 64.0
    max_joints: int = 1000
    max_frames: int = 100_000
    max_fps: float = 1000.0
    memory_gb: float = 4.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"limits.{f.name} must be a number > 0, got {v!r}")

    @property
    def max_file_bytes(self) -> int:
        return int(self.max_file_mb * 2**20)


def check_load(limits: Limits, n_frames: int, n_joints: int) -> str | None:
    """A message when loading ``n_frames`` x ``n_joints`` (the file's whole tree) would need
    more than ``limits.memory_gb``, else None. Each limit alone allows a file of 1000 joints
    and 100,000 frames, 17 GB once loaded; this bounds the product."""
    need = LOAD_BYTES_PER_JOINT_FRAME * n_frames * n_joints
    if need <= limits.memory_gb * 2**30:
        return None
    return (
        f"{n_frames} frames x {n_joints} joints need about {need / 2**30:.1f} GiB to load, "
        f"more than limits.memory_gb = {limits.memory_gb:g}"
    )


MAX_ABS_VALUE = 1e9
"""Largest magnitude of a number in a motion file (BVH offsets and channels, ASF lengths and
positions, AMC values), in file units: beyond it forward kinematics could overflow (a capture
in millimetres spans about 1e5)."""


def solve_bytes(n_frames: int, n_joints: int, kind: str = "banded") -> float:
    """Estimated peak memory of a full (unwindowed) solve of ``n_frames`` x ``n_joints`` with
    the linear solver ``kind`` ('schur_per_axis': schur with per-axis stiffness), bytes.

    Both solvers' storage grows with frames x (joints per frame)^2 (null-space blocks, per-frame
    inverses and QR bases); this counts all joints of the scene as one problem, an upper bound
    when characters split into independent groups.
    """
    return BASE_BYTES + BYTES_PER_FRAME_JOINT2[kind] * n_frames * n_joints**2


@dataclass(frozen=True)
class WindowChoice:
    """What :func:`fit_window` decided. ``window``: None when the full solve fits."""

    window: int | None
    estimate_gb: float
    budget_gb: float

    @property
    def message(self) -> str:
        return (
            f"the full solve would need about {self.estimate_gb:.1f} GiB, more than "
            f"limits.memory_gb = {self.budget_gb:g}: solving in windows of {self.window} frames "
            f"(set solver.window to choose, or raise limits.memory_gb)"
        )


def fit_window(
    limits: Limits,
    n_frames: int,
    n_joints: int,
    window: int | None,
    overlap: int,
    kind: str = "banded",
    n_jobs: int = 1,
) -> WindowChoice:
    """The window to solve with: ``window`` if one is set, else None when the full solve's
    estimate fits ``limits.memory_gb``, else the largest window that fits (a
    :class:`ConfigError` when even ``2 * overlap + 3`` frames do not). ``n_jobs`` windows are
    solved at once (each in its own process), so each gets that share of the budget."""
    budget = limits.memory_gb * 2**30
    est = solve_bytes(n_frames, n_joints, kind)
    if window is not None or est <= budget:
        return WindowChoice(window, est / 2**30, limits.memory_gb)
    budget /= max(1, n_jobs)
    fit = int(np.floor((budget - BASE_BYTES) / (BYTES_PER_FRAME_JOINT2[kind] * n_joints**2)))
    smallest = 2 * overlap + 3
    if fit < smallest:
        raise ConfigError(
            f"{n_joints} joints: even a window of {smallest} frames (solver.window_overlap = "
            f"{overlap}) needs more than limits.memory_gb = {limits.memory_gb:g}"
            + (f" shared by solver.n_jobs = {n_jobs}" if n_jobs > 1 else "")
        )
    return WindowChoice(min(fit, n_frames), est / 2**30, limits.memory_gb)
