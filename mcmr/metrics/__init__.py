"""Quality metrics of a result (:mod:`~mcmr.metrics.quality`): bone errors, mesh deformation,
feet, contacts, penetration, motion naturalness; plain functions of positions.
"""
