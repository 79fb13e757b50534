"""Linear solvers for the equality-constrained quadratic problem, one interface, chosen by name."""

from __future__ import annotations

from mcmr.core.errors import ConfigError
from mcmr.linsolve.banded import BandedSolver
from mcmr.linsolve.base import KKTSolver
from mcmr.linsolve.reference import ReferenceSolver
from mcmr.linsolve.schur import SchurSolver

SOLVERS: dict[str, type[KKTSolver]] = {
    "reference": ReferenceSolver,
    "banded": BandedSolver,
    "schur": SchurSolver,
}


def make_solver(kind: str, preconditioner: str = "pairs", coarse: bool = True) -> KKTSolver:
    """A fresh solver of the given kind ('reference', ...); ``preconditioner`` and ``coarse``
    are the schur solver's (:mod:`mcmr.linsolve.preconditioners`, :mod:`mcmr.linsolve.coarse`)."""
    try:
        cls = SOLVERS[kind]
    except KeyError:
        raise ConfigError(
            f"solver.kind must be one of {sorted(SOLVERS) + ['auto']}, got {kind!r}"
        ) from None
    return cls(preconditioner, coarse) if kind == "schur" else cls()


__all__ = ["KKTSolver", "make_solver", "SOLVERS"]
