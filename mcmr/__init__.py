"""mcmr: multi-character motion retargeting with interaction meshes.

The library is usable without Hydra: build a :class:`~mcmr.core.scene.Scene`, pick a method and call
:func:`mcmr.optimize.retarget`. Conventions (units, axes, shapes) live in
:mod:`mcmr.core.conventions`.
"""

from mcmr.core.errors import McmrError

__all__ = ["McmrError", "__version__"]
__version__ = "0.1.0"
