"""Number checks used at every boundary: NaN fails every comparison, so ``v <= 0`` lets it
through; these test finiteness first."""

from __future__ import annotations

import math


def is_number(v: object) -> bool:
    """True for a finite int or float (not a bool, not NaN, not +-inf)."""
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def is_positive(v: object) -> bool:
    """True for a finite number > 0."""
    return is_number(v) and v > 0
