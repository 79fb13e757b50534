"""A worked example of a plug-in inequality (docs/method.md, "Adding a constraint"): a ceiling.

    y_j <= h   for every joint j and frame,

with h ``method.constraints.ceiling`` (metres above y = 0), e.g. two characters in a room with
a low roof: ``mcmr run method=mcmr +method.constraints.ceiling=2.6``. The active set (which
rows hold, their release by the multipliers) is :class:`mcmr.energy.constraints.Inequality`'s;
this file is all the code it needs.
"""

from __future__ import annotations

import numpy as np

from mcmr.core.conventions import UP_AXIS
from mcmr.core.scene import Scene
from mcmr.energy.constraints import Inequality, RowBlock, register_constraint, unit_rows


@register_constraint("ceiling")
class CeilingConstraint(Inequality):
    name = "ceiling"
    sign = -1.0  # rows y <= h: released where the multiplier says the energy pulls down

    def __init__(self, scene: Scene, height: float) -> None:
        self.shape = (scene.n_frames, scene.n_joints)  # candidates: every (frame, joint)
        self.height, self.m = float(height), scene.n_joints

    def rows(self, x, ctx, state):
        state.on |= x[..., UP_AXIS] > self.height + 1e-9
        f, j = np.nonzero(state.on)
        block = RowBlock(f, unit_rows(self.m, j, UP_AXIS), np.full(len(f), self.height))
        return self.hand_out(state, (f, j), block)

    def violation(self, x, ctx):
        return float(max(0.0, (x[..., UP_AXIS] - self.height).max()))

    def frame_violation(self, x, ctx):
        return np.maximum(0.0, (x[..., UP_AXIS] - self.height).max(axis=1))

    def describe(self, frame, scene, ctx, state):
        n = int(state.on[frame].sum())
        return [f"{n} joint(s) held under the ceiling at {self.height:.2f} m"] if n else []
