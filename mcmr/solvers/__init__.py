"""Linear solvers for the equality-constrained quadratic problem, one interface, chosen by name."""

from __future__ import annotations

from mcmr.errors import ConfigError
from mcmr.solvers.banded import BandedSolver
from mcmr.solvers.base import KKTSolver
from mcmr.solvers.reference import ReferenceSolver
from mcmr.solvers.schur import SchurSolver

SOLVERS: dict[str, type[KKTSolver]] = {
    "reference": ReferenceSolver,
    "banded": BandedSolver,
    "schur": SchurSolver,
}


def make_solver(kind: str) -> KKTSolver:
    """A fresh solver of the given kind ('reference', ...)."""
    try:
        return SOLVERS[kind]()
    except KeyError:
        raise ConfigError(
            f"solver.kind must be one of {sorted(SOLVERS) + ['auto']}, got {kind!r}"
        ) from None


__all__ = ["KKTSolver", "make_solver", "SOLVERS"]
