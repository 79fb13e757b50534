"""A worked example of a plug-in energy term (docs/method.md, "Adding an energy term"): the
output's velocities held near the source's, scaled with each character's size.

    E = w/2 sum_i sum_j | (x[i+1, j] - x[i, j]) - s_c(j) (p[i+1, j] - p[i, j]) |^2

with p the source, s_c the size factor of joint j's character at the morph step and w
``method.terms.velocity``. Switched on by that one config key, e.g.
``mcmr run method=db_ws +method.terms.velocity=0.5``; this file is all the code it needs.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mcmr.core.scene import Scene
from mcmr.energy.operators import QuadraticTerm
from mcmr.energy.structure import TermStructure
from mcmr.energy.terms import StepContext, Term, register_term


@register_term("velocity")
class VelocityTerm(Term):
    name = "velocity"
    structure = TermStructure(frame_offset=1)  # rows x[i+1] - x[i]: neighbouring frames

    def __init__(self, scene: Scene, weight: float) -> None:
        n, m = scene.n_frames, scene.n_joints
        d1 = sp.diags([-1.0, 1.0], [0, 1], shape=(max(n - 1, 0), n))
        A = sp.kron(d1, sp.identity(3 * m), format="csr")
        self._source = (A @ scene.positions.reshape(-1)).reshape(max(n - 1, 0), m, 3)
        self._char = scene.character
        self.quad = QuadraticTerm("velocity", A, np.full(A.shape[0], weight), np.zeros(A.shape[0]))

    def target(self, ctx: StepContext, x: np.ndarray) -> np.ndarray:
        return (self._source * ctx.scale[self._char][None, :, None]).reshape(-1)
