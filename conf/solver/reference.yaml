# The straightforward solver: full KKT system, SuperLU, refactorised at every linearisation.
# Every other setting is the banded solver's (the same problem, solved another way).
defaults:
  - banded
  - _self_

kind: reference
