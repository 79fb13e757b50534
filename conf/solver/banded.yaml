# Exact banded null-space solver (linear in frames). Every setting not stated here is the
# schema's: mcmr.optimize.settings.SolverConfig (morph_steps, w_acc, tolerances, ...).
kind: banded
inexact_rtol: null   # direct: every solve exact
