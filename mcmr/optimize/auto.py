"""The ``solver.kind=auto`` policy, in one place.

- **Which solver**: ``auto`` runs the schur solver (the fastest on every method measured,
  docs/performance.md): :func:`resolve_kind`.
- **When schur cannot solve** a linearisation (an energy that does not pin every motion alone,
  dependent rows, conjugate gradients that do not converge), the exact banded solver starts the
  problem again from its initial state: :func:`may_hand_over` (used by
  :func:`mcmr.optimize.optimizer.solve_problem`).
- **Only where banded fits the memory budget**: the pipeline turns the hand-over off where
  banded's own estimate for a (window's) solve exceeds its share of ``limits.memory_gb``:
  :func:`fit_fallback`. The same switch says whether SQP steps (which the exact banded solver
  takes) may run beside schur: :func:`may_take_sqp_steps`.
- **Memory is estimated for** the solver that runs, schur with per-axis stiffness counted
  apart (one energy factor per axis): :func:`memory_kind`.
"""

from __future__ import annotations

import dataclasses

from mcmr.core.limits import solve_bytes
from mcmr.optimize.settings import SolverConfig


def resolve_kind(kind: str) -> str:
    """The linear solver ``solver.kind`` names; 'auto' is 'schur'."""
    return "schur" if kind == "auto" else kind


def may_hand_over(cfg: SolverConfig) -> bool:
    """Whether the banded solver may take over a problem schur cannot solve."""
    return cfg.kind == "auto" and cfg.fallback


def may_take_sqp_steps(cfg: SolverConfig, kind: str) -> bool:
    """Whether SQP steps (the exact banded solver) may run in a solve by ``kind``: with banded
    itself, or where banded fits the memory budget."""
    return cfg.fallback or kind == "banded"


def memory_kind(kind: str, per_axis_stiffness: bool) -> str:
    """The solver a job's memory is estimated for (:data:`mcmr.core.limits.BYTES_PER_FRAME_JOINT2`):
    ``kind`` resolved, and schur with per-axis stiffness weights counted apart."""
    kind = resolve_kind(kind)
    return "schur_per_axis" if kind == "schur" and per_axis_stiffness else kind


def fit_fallback(
    cfg: SolverConfig, n_frames: int, n_joints: int, budget_bytes: float
) -> SolverConfig:
    """``cfg`` with the banded hand-over turned off where banded's estimate for one solve (a
    window's, if ``cfg.window`` is set) exceeds ``budget_bytes``."""
    if not may_hand_over(cfg):
        return cfg
    frames = min(cfg.window or n_frames, n_frames)
    if solve_bytes(frames, n_joints, "banded") > budget_bytes:
        return dataclasses.replace(cfg, fallback=False)
    return cfg
