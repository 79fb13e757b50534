"""What a retargeting method is made of, built from a scene: interaction meshes
(:mod:`~mcmr.model.mesh`), stiffness weights, planted feet (:mod:`~mcmr.model.footplants`),
target bone lengths, the method definitions (:mod:`~mcmr.model.methods`), and scenes repeated in
time or space (:mod:`~mcmr.model.repeat`: loops, side-by-side copies).
"""
