"""Skeleton structure and kinematics over the core data model: forward kinematics and
resampling (:mod:`~mcmr.body.kinematics`), joint selection (:mod:`~mcmr.body.joints`), the
inference of body parts on an unknown rig (:mod:`~mcmr.body.topology`) and bone capsule
geometry (:mod:`~mcmr.body.geometry`).
"""
