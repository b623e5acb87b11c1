"""The near field between capsules (issue 16; kernels/cross_near.py): after the far field and each
capsule's own near-singular corrections have assembled u, every node gets the subdivided rule for the
triangles of other capsules within one of their element sizes, found by a query of one grouped BVH
on the device (contact.CapsuleMeshes.update_near: one refit for all capsules; no host round trip and no
neighbour lists to overflow: the query is the list). A scene with one
capsule, or numerics.cross_near = false, builds none of this.

Outputs (per node, at the last evaluation): count, the triangles of other capsules the node
corrected for (how close the capsules are in element sizes); unresolved, those of them closer than
h / 2^max_level, which even the top level does not resolve (zero while the gap check holds:
checks.gap = 0.1 of an edge is above 1/16).
"""

from __future__ import annotations

import warp as wp

from ..kernels import cross_near
from .base import Component


class CrossNear(Component):
    kind = "near field between capsules"
    name = "cross"
    passes = ("to_points", "refit", "cross_near")
    max_level = 4  # up to 4^4 sub-triangles: a triangle d away is resolved down to d ~ h / 16

    @classmethod
    def needs(cls, scene) -> bool:
        # a periodic box: also a capsule and its own images (cheap when they are far: a bound test per image)
        return (len(scene.capsules) > 1 or scene.domain.type == "periodic") and scene.numerics.cross_near

    def __init__(self, model, forces):
        super().__init__(model)
        self.forces = forces
        self.k = cross_near.build(model.scalar)
        self.bvh = model.capsule_meshes  # its grouped BVH refitted in `evaluate`
        # the query box of capsule b: half-width hmax[b], its longest edge now (a triangle passing the kernel's
        # test d < h has a point within h <= hmax of the node, so the box holds it)
        self.radius = self.bvh.hmax
        self._zeros("count", wp.int32, model.n_nodes)
        self._zeros("unresolved", wp.int32, model.n_nodes)

    def evaluate(self, x, coef, u):
        """u += coef x (refined - regular) for every node near another capsule's triangles."""
        self.bvh.update_near(x)
        A, o = self.model.arrays, self.forces.outputs
        cross_near.launch_cross_near(self.k, x, A["node_capsule"], self.bvh.tri_bvh_id, self.model.n_capsules,
                                     self.radius, A["tris"], A["tri_weight"], o["corner"], o["tri_q"], self.max_level,
                                     coef, self.bvh, u, self.outputs["count"], self.outputs["unresolved"])
