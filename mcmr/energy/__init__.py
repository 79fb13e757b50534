"""The space-time problem's pieces: sparse operators and bone rows
(:mod:`~mcmr.energy.operators`), the energy terms (:mod:`~mcmr.energy.terms`) and the per-frame
hard constraints (:mod:`~mcmr.energy.constraints`: interaction contacts, floor, collisions).
"""
