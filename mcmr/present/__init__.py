"""Looking at results: figures (:mod:`~mcmr.present.plots`), the offline 3D page
(:mod:`~mcmr.present.view`), animations (:mod:`~mcmr.present.animate`) and export to BVH/CSV
(:mod:`~mcmr.present.export`). Reads finished jobs through :mod:`mcmr.runs`.
"""
