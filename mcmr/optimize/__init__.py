"""The retargeting solver, in layers.

- :mod:`~mcmr.optimize.settings`: solver settings (``conf/solver``).
- :mod:`~mcmr.energy.terms`: energy terms (Laplacian, acceleration, pin, no-slide) and the
  per-step context.
- :mod:`~mcmr.energy.constraints`: per-frame hard rows (contacts, floor, collisions).
- :mod:`~mcmr.optimize.problem`: a method's terms and constraints in lists, the Hessian built once.
- :mod:`~mcmr.optimize.optimizer`: the morph steps and linearisations, backtracking, active sets
  and the stopping test; the linear solvers are :mod:`mcmr.linsolve`.
- :mod:`~mcmr.optimize.merit`: the merit function that judges steps backtracking would cut hard.
- :mod:`~mcmr.optimize.strategies`: independent groups of characters and temporal windows.
- :mod:`~mcmr.optimize.baseline`: the single-character baseline (SCMR).
- :mod:`~mcmr.optimize.api`: :func:`retarget`, the public entry point.
"""

from mcmr.optimize.api import retarget, scene_extras
from mcmr.optimize.baseline import scmr_retarget
from mcmr.optimize.problem import ProblemInputs, build_problem
from mcmr.optimize.result import RetargetResult
from mcmr.optimize.settings import SolverConfig

__all__ = [
    "ProblemInputs",
    "RetargetResult",
    "SolverConfig",
    "build_problem",
    "retarget",
    "scene_extras",
    "scmr_retarget",
]
