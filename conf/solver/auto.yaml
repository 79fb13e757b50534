# The default: solver.kind=auto solves with `schur` (the energy factorised once, PCG on the
# constraints with exact two-frame windows as preconditioner, deflated along held chains such
# as a planted foot's height, intermediate morph steps to 1e-5), the fastest on every method
# measured (docs/performance.md); the exact `banded` solver takes over where schur cannot solve
# (an energy that does not pin every motion alone, or PCG that does not converge), and the
# job's metrics name the solver used.
# Every setting is the schema's (mcmr.optimize.settings.SolverConfig: kind auto).
{}
