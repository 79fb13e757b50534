"""The project's own error types. Every user-facing failure is one of these."""

from __future__ import annotations


class McmrError(Exception):
    """Base class of every error mcmr raises on purpose (bad input, bad config, failed solve)."""


class FileFormatError(McmrError):
    """A motion file cannot be read. The message names the file and line (``path:line: ...``)."""

    def __init__(self, path: str, line: int | None, message: str) -> None:
        where = f"{path}:{line}" if line is not None else str(path)
        super().__init__(f"{where}: {message}")
        self.path = path
        self.line = line


class BvhError(FileFormatError):
    """A BVH file cannot be read."""


class AsfAmcError(FileFormatError):
    """An ASF skeleton or AMC motion file cannot be read."""


class DataError(McmrError):
    """A data file is missing, corrupt, or a fetch failed."""


class ConfigError(McmrError):
    """A configuration value is invalid. The message names the config key."""


class ValidationError(McmrError):
    """Input arrays fail the scene's validation gate (shapes, NaNs, frame counts, bones)."""


class SolverError(McmrError):
    """The linear system is singular or the iteration diverged."""


class LinearSolveError(SolverError):
    """A linear solver cannot solve a linearisation (singular rows, an energy it cannot
    factorise, an iteration that does not converge); another solver may."""


class DependentRowsError(LinearSolveError):
    """A frame's constraint rows are (nearly) linearly dependent: the optimiser drops the
    dependent ones (:func:`mcmr.linsolve.frames.independent_rows`) and solves again."""


class ConvergenceError(SolverError):
    """The outer iteration did not reach the bone-length tolerance; carries the diagnostics."""

    def __init__(self, message: str, stats: dict | None = None) -> None:
        super().__init__(message)
        self.stats = stats or {}
