# The energy factorised once per run; each linearisation solves only the constraints (Schur
# complement, preconditioned conjugate gradients; mcmr/linsolve/schur.py), intermediate morph
# steps to solver.inexact_rtol, two-frame-window preconditioner (solver.preconditioner). Every
# setting not stated here is the schema's (mcmr.optimize.settings.SolverConfig).
kind: schur
