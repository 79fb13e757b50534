"""Solver settings (values come from ``conf/solver/*.yaml``), checked once at the config gate."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mcmr.core.errors import ConfigError

ACCELERATION_MODES = ("absolute", "relative")
ACCELERATION_UNITS = ("per_frame", "per_second2")
LAPLACIAN_TARGETS = ("source", "previous_step")
DIVERGENCE_ERR = 10.0
"""A relative bone error above this (1000%) during the outer loop counts as divergence."""


SOLVER_KINDS = ("auto", "banded", "reference", "schur")
PRECONDITIONERS = ("pairs", "frame")


@dataclass
class SolverConfig:
    """Solver settings (values come from ``conf/solver/*.yaml``).

    Attributes:
        kind: linear solver: 'banded' (exact, linear in frames), 'schur' (energy factorised
            once, constraints by PCG), 'reference' (full KKT), or 'auto' (the config
            default: schur, with banded taking over where schur cannot solve).
        morph_steps: k, equal steps from source to target bone lengths.
        morph_refinements: where the final step does not converge (or the iteration
            diverges) with k steps, the problem is solved again from its start with 2k steps,
            then 4k, ... at most this many times (0: never). A finer continuation, not more
            iterations: a clip that converges with k steps is solved exactly as with 0.
        w_acc: acceleration weight (paper: 0.2), on per-frame differences in metres by default.
        acceleration: 'absolute' (penalise output acceleration) or 'relative' (penalise deviation
            from the source's acceleration).
        acceleration_units: 'per_frame' (x[i-1]-2x[i]+x[i+1], m) or 'per_second2' (divided by dt^2).
        laplacian_target: 'previous_step' (b re-measured on the previous morph step's result;
            default, see docs/method.md) or 'source' (b from the source frame).
        pin_weight: weight of the soft pull of every root toward its height-scaled source trajectory
            (removes the translation null space).
        tol: relative bone-length tolerance reached at the final step.
        max_iter: linearisations allowed at the final step.
        iters_per_step: linearisations at each intermediate step.
        backtrack: when a linearisation raises the bone error within a step, shorten the step
            from the previous iterate (halving, at most 4 times); see docs/method.md.
        kkt_tol: stationarity test at the final step: the relative KKT residual on the exact
            constraints at the iterate (the energy gradient's part outside the span of the
            active constraints' gradients, over the gradient's scale) must fall below this too.
        split_groups: solve characters that nothing couples as separate problems (exact).
        window, window_overlap, n_jobs: the windowed solve of long sequences.
        inexact_rtol: relative residual at which an iterative linear solver (``schur``) may
            stop in the intermediate morph steps (None: every solve exact); in the final step
            its tolerance follows the bone error (three orders below it, at least 1e-12), and
            the final tests (bone error, KKT residual) are computed exactly.
        fallback: with ``kind='auto'``, whether the banded solver may take over a problem
            schur cannot solve (the pipeline turns it off when banded's memory estimate exceeds
            ``limits.memory_gb``).
        hold_after: in a final step not converged after this many linearisations, the
            inequality rows (floor, lift, collisions) start counting their releases, a row
            released twice is held from then on, and each collision row stays the plane it was
            first handed out at until the pair's capsules overlap by more than 1 mm
            (anti-cycling: an active set that comes and goes every linearisation never
            converges; the stationarity test is then on those rows, and the metrics'
            ``kkt_residual_exact`` on the exact gradients; None: never).
        polish: where a held final step converges on its held rows but is not stationary on
            the exact ones, up to this many more linearisations on the exact rows (collision
            planes re-linearised at the iterate, releases still counted) to make it so; where
            they do not, or the bone error leaves the held solution's neighbourhood (above
            100 ``tol``: :data:`mcmr.optimize.optimizer.POLISH_LEAVE`), the held solution is
            returned (0: never).
        preconditioner: of the ``schur`` solver's conjugate gradients: 'pairs' (additive
            Schwarz over overlapping two-frame windows, exact blocks; default) or 'frame'
            (per-frame blocks with Q's own frame block; cheaper to build, more iterations).
        coarse: the ``schur`` solver's conjugate gradients deflated along held chains (runs of
            frames on which a row holds one coordinate of a joint: a planted foot's height),
            which the preconditioner's frame windows cannot see (:mod:`mcmr.linsolve.coarse`).
            It changes the iterations, not the problem; where an inexact intermediate step
            then tips an inequality row the other way, the final step can end on another
            converged, stationary solution (docs/performance.md, session 14).
    """

    kind: str = "auto"
    morph_steps: int = 10
    morph_refinements: int = 2
    w_acc: float = 0.2
    acceleration: str = "absolute"
    acceleration_units: str = "per_frame"
    laplacian_target: str = "previous_step"
    pin_weight: float = 0.01
    tol: float = 1e-6
    max_iter: int = 100
    iters_per_step: int = 1
    backtrack: bool = True
    kkt_tol: float = 1e-5
    split_groups: bool = True
    window: int | None = None
    window_overlap: int = 20
    n_jobs: int = 1
    inexact_rtol: float | None = 1e-5
    preconditioner: str = "pairs"
    coarse: bool = True
    fallback: bool = True
    hold_after: int | None = 20
    polish: int = 10

    def __post_init__(self) -> None:
        checks = [
            ("kind", self.kind in SOLVER_KINDS, f"one of {SOLVER_KINDS}"),
            ("morph_steps", self.morph_steps >= 1, "an integer >= 1"),
            ("morph_refinements", 0 <= self.morph_refinements <= 6, "an integer in [0, 6]"),
            ("w_acc", np.isfinite(self.w_acc) and self.w_acc >= 0, "a number >= 0"),
            (
                "acceleration",
                self.acceleration in ACCELERATION_MODES,
                f"one of {ACCELERATION_MODES}",
            ),
            (
                "acceleration_units",
                self.acceleration_units in ACCELERATION_UNITS,
                f"one of {ACCELERATION_UNITS}",
            ),
            (
                "laplacian_target",
                self.laplacian_target in LAPLACIAN_TARGETS,
                f"one of {LAPLACIAN_TARGETS}",
            ),
            ("pin_weight", np.isfinite(self.pin_weight) and self.pin_weight > 0, "a number > 0"),
            ("tol", np.isfinite(self.tol) and self.tol > 0, "a number > 0"),
            ("kkt_tol", np.isfinite(self.kkt_tol) and self.kkt_tol > 0, "a number > 0"),
            ("max_iter", self.max_iter >= 1, "an integer >= 1"),
            ("iters_per_step", self.iters_per_step >= 1, "an integer >= 1"),
            (
                "preconditioner",
                self.preconditioner in PRECONDITIONERS,
                f"one of {PRECONDITIONERS}",
            ),
            (
                "hold_after",
                self.hold_after is None or self.hold_after >= 1,
                "null or an integer >= 1",
            ),
            ("polish", self.polish >= 0, "an integer >= 0"),
            ("window", self.window is None or self.window >= 3, "null or an integer >= 3"),
            ("window_overlap", self.window_overlap >= 1, "an integer >= 1"),
            ("n_jobs", self.n_jobs >= 1 or self.n_jobs == -1, "an integer >= 1 (or -1: all)"),
            (
                "inexact_rtol",
                self.inexact_rtol is None or 0 < self.inexact_rtol < 1,
                "null or a number in (0, 1)",
            ),
        ]
        for key, ok, want in checks:
            if not ok:
                raise ConfigError(f"solver.{key} must be {want}, got {getattr(self, key)!r}")
