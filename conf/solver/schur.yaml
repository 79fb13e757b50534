# The energy factorised once per run; each linearisation solves only the constraints (Schur
# complement, preconditioned conjugate gradients; mcmr/linsolve/schur.py). Every other setting
# is the banded solver's (the same problem, solved another way).
defaults:
  - banded
  - _self_

kind: schur
inexact_rtol: 1.0e-5      # intermediate steps to 1e-5; the final step follows the bone error
preconditioner: pairs     # pairs (overlapping two-frame windows, exact blocks) | frame
