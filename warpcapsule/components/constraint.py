"""The volume constraint (numerics.volume_correction; kernels/advect.py): the discrete single layer
is not exactly solenoidal, so the node velocity is projected onto dV/dt = 0 per capsule after every
velocity evaluation (`project`), and after every accepted step the nodes are moved back onto the
unstressed volume along the volume gradient (`restore`, one Newton step removing the integrator's
O(dt^3) drift). "auto": on for the energy forces, off for the seed's (whose paper has none).

Owns: vol0 (nc,) unstressed volumes (a^3); g (n,) vec3 the volume gradient dV/dx_i (a^2); sums (nc, 2)
(sum g.u before the projection, sum g.g) of the last projection, so `flux()` gives each capsule's
dV/dt of the unprojected velocity (a^3 k).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..kernels import advect
from .base import Component


class VolumeConstraint(Component):
    kind = "constraint"
    name = "volume"
    passes = ("volume_correction",)

    @classmethod
    def needs(cls, scene) -> bool:
        vc = scene.numerics.volume_correction
        from .forces import FORCES

        return vc == "on" or (vc == "auto" and FORCES.get(scene.membrane.forces).volume_constraint)

    def __init__(self, model):
        super().__init__(model)
        m, T, s = model, model.types, model.scalar
        nc, n = model.n_capsules, model.n_nodes
        self.k = advect.build(s)
        self.g = m.zeros(T.vec3, n)
        self.sums = m.zeros(s, (nc, 2))
        self.g_restore = m.zeros(T.vec3, n)
        self.sums_restore = m.zeros(s, (nc, 2))
        self.vol = m.zeros(s, nc)
        self.vol0 = m.zeros(s, nc)
        A = m.arrays
        wp.launch(self.k.capsule_volume, dim=A["tris"].shape[0], device=m.device,
                  inputs=[A["X"], A["tris"], A["tri_weight"], A["tri_capsule"]], outputs=[self.vol0])

    def project(self, x, u):
        A = self.model.arrays
        advect.launch_volume_correction(self.k, x, u, A["tris"], A["tri_weight"], A["node_tri_start"], A["node_tri"],
                                        A["node_capsule"], self.g, self.sums)

    def restore(self, x):
        A = self.model.arrays
        advect.launch_volume_restore(self.k, x, A["tris"], A["tri_weight"], A["tri_capsule"], A["node_tri_start"],
                                     A["node_tri"], A["node_capsule"], self.g_restore, self.sums_restore, self.vol,
                                     self.vol0)

    def flux(self) -> np.ndarray:
        """Per capsule, dV/dt of the velocity before the projection (last evaluation)."""
        return self.sums.numpy()[:, 0].astype(np.float64)
