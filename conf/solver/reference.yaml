# The straightforward solver: full KKT system, SuperLU, refactorised at every linearisation.
# Every setting not stated here is the schema's (mcmr.optimize.settings.SolverConfig).
kind: reference
inexact_rtol: null   # direct: every solve exact
