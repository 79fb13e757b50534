"""The retargeting solver, in layers.

- :mod:`~mcmr.solve.settings`: solver settings (``conf/solver``).
- :mod:`~mcmr.solve.terms`: energy terms (Laplacian, acceleration, pin, no-slide) and the
  per-step context.
- :mod:`~mcmr.solve.constraints`: per-frame hard rows (contacts, floor, collisions).
- :mod:`~mcmr.solve.problem`: a method's terms and constraints in lists, the Hessian built once.
- :mod:`~mcmr.solve.optimizer`: the morph steps and linearisations, backtracking, active sets
  and the stopping test; the linear solvers are :mod:`mcmr.solvers`.
- :mod:`~mcmr.solve.merit`: the merit function that judges steps backtracking would cut hard.
- :mod:`~mcmr.solve.strategies`: independent groups of characters and temporal windows.
- :mod:`~mcmr.solve.baseline`: the single-character baseline (SCMR).
- :mod:`~mcmr.solve.api`: :func:`retarget`, the public entry point.
"""

from mcmr.solve.api import retarget, scene_extras
from mcmr.solve.baseline import scmr_retarget
from mcmr.solve.problem import build_problem
from mcmr.solve.result import RetargetResult
from mcmr.solve.settings import SolverConfig

__all__ = [
    "RetargetResult",
    "SolverConfig",
    "build_problem",
    "retarget",
    "scene_extras",
    "scmr_retarget",
]
