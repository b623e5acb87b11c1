"""The near field between capsules (issue 16; kernels/cross_near.py): after the far field and each
capsule's own near-singular corrections have assembled u, every node gets the subdivided rule for the
triangles of other capsules within one of their element sizes, found by a BVH query on the device
(no host round trip and no neighbour lists to overflow: the query is the list). A scene with one
capsule, or numerics.cross_near = false, builds none of this.

Outputs (per node, at the last evaluation): count, the triangles of other capsules the node
corrected for (how close the capsules are in element sizes); unresolved, those of them closer than
h / 2^max_level, which even the top level does not resolve (zero while the gap check holds:
checks.gap = 0.1 of an edge is above 1/16).
"""

from __future__ import annotations

import numpy as np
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
        mesh = model.mesh
        self.forces = forces
        self.k = cross_near.build(model.scalar)
        self.bvh = model.capsule_meshes  # refitted in `evaluate`
        X = model.X
        t = mesh.triangles
        edges = np.stack([np.linalg.norm(X[t[:, 1]] - X[t[:, 0]], axis=1), np.linalg.norm(X[t[:, 2]] - X[t[:, 1]], axis=1),
                          np.linalg.norm(X[t[:, 0]] - X[t[:, 2]], axis=1)], 1).max(1)
        cap = np.searchsorted(mesh.capsule_tri_start, np.arange(t.shape[0]), side="right") - 1
        hmax = np.array([edges[cap == c].max() for c in range(mesh.n_capsules)])
        # candidates: boxes of half-width 4 h_max. A triangle passing the kernel's test d < h (d the exact
        # distance) has a point within h of the node, so the box holds it while no triangle's longest
        # edge stretches beyond 4 times the capsule's longest rest edge (review finding: 2 h_max with the
        # earlier centroid estimate missed stretched ones)
        self.radius = wp.array((4.0 * hmax).astype(np.float32), dtype=wp.float32, device=model.device)
        self.cap_tri_start = model.ints(mesh.capsule_tri_start)
        self._zeros("count", wp.int32, model.n_nodes)
        self._zeros("unresolved", wp.int32, model.n_nodes)

    def evaluate(self, x, coef, u):
        """u += coef x (refined - regular) for every node near another capsule's triangles."""
        self.bvh.update(x)
        A, o = self.model.arrays, self.forces.outputs
        cross_near.launch_cross_near(self.k, x, A["node_capsule"], self.bvh.ids, self.cap_tri_start, self.radius,
                                     A["tris"], A["tri_weight"], o["corner"], o["tri_q"], self.max_level, coef, self.bvh, u,
                                     self.outputs["count"], self.outputs["unresolved"])
