# The default: solver.kind=auto picks the linear solver per problem. The paper's problems (bone
# rows only) go to `schur` (the energy factorised once, PCG on the constraints, intermediate
# morph steps to 1e-5); problems with contact, floor or collision rows (method=mcmr) to the
# exact `banded` solver, where PCG needs too many iterations (docs/performance.md).
defaults:
  - schur
  - _self_

kind: auto
