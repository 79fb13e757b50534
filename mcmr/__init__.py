"""mcmr: multi-character motion retargeting with interaction meshes.

The library is usable without Hydra: build a :class:`~mcmr.scene.Scene`, pick a method and call
:func:`mcmr.solve.retarget`. Conventions (units, axes, shapes) live in :mod:`mcmr.conventions`.
"""

from mcmr.errors import McmrError

__all__ = ["McmrError", "__version__"]
__version__ = "0.1.0"
