"""The data model and what everything else agrees on: errors, number checks, conventions (units,
axes, rotation order), input limits, BLAS threads, the skeleton (names + parents + offsets),
motion, and the scene with its validation gate (:func:`mcmr.core.scene.make_scene`).

The lowest layer: it imports nothing else of mcmr.
"""
