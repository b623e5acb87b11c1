"""Near fields (registry NEAR_FIELDS): where a target node lies on or next to a triangle, the far
field's regular rule is swapped for a better one, and the node velocity is assembled (pass 4 of
kernels/single_layer.py):

  u_i = grad_u . x_i + coef (far_i + sum of the target's corrections),   coef = -1 / (8 pi mu)

(grad_u: the incident flow's velocity gradient, a device parameter of Model.flow).

  seed   the paper's rule (eq. 3.5) on the elements around a node: the split whose diagonal avoids
         the target, the singular triangle by the polar rule (3.6)-(3.7), the other by the 3-point
         rule; the density is the element's constant (seed forces).
  self   the refined rule on the capsule's own triangles (energy forces): the polar rule on every
         triangle with the target at a corner, the 3-point rule on 4^L similar sub-triangles
         (numerics.near_levels) on the triangles of elements within numerics.near_rings rings.
         Lists are topological, built once (grid.near_lists).

Each reads the sources of the forces component (corner, tri_q, tri_S; seed: elem_f, elem_area) and
the far field's `far`, and writes u (n,) vec3, units a k.
"""

from __future__ import annotations

import numpy as np

from .. import grid as gridmod
from ..kernels import single_layer
from ..reference import gauss_legendre, subdivision_barycentrics
from ..registry import Registry
from .base import Component

NEAR_FIELDS = Registry("near field", "near field")


def node_elements(n_nodes, elements):
    """CSR node -> (element * 4 + vertex) of the elements incident to each node."""
    lists = [[] for _ in range(n_nodes)]
    for e, el in enumerate(elements):
        for v, node in enumerate(el):
            if node >= 0:
                lists[node].append(e * 4 + v)
    return gridmod._csr(lists)


class _NearField(Component):
    kind = "near field"

    def __init__(self, model):
        super().__init__(model)
        self.k = single_layer.build(model.scalar)
        gl_s, gl_w = gauss_legendre(model.scene.numerics.polar_points)
        self.gl_s, self.gl_w = model.scalars(gl_s), model.scalars(gl_w)


@NEAR_FIELDS.register
class SeedNearField(_NearField):
    """Tables: node_elem_start (n+1,), node_elem: the elements at each node (element * 4 + vertex);
    gl_s, gl_w the polar rule's Gauss-Legendre points on [0, 1]."""

    name = "seed"
    passes = ("near_correction_seed",)

    def __init__(self, model, forces):
        super().__init__(model)
        self.forces = forces
        start, ne = node_elements(model.n_nodes, model.mesh.elements)
        self.node_elem_start, self.node_elem = model.ints(start), model.ints(ne)

    def evaluate(self, x, far, grad_u, coef, u):
        A, f = self.model.arrays, self.forces.outputs
        single_layer.launch_near_correction_seed(
            self.k, x, A["tris"], f["tri_S"], f["tri_q"], self.forces.elem_tri_start, f["elem_f"], f["elem_area"],
            self.node_elem_start, self.node_elem, self.gl_s, self.gl_w, far, grad_u, coef, u)


@NEAR_FIELDS.register
class SelfNearField(_NearField):
    """Tables: near_start (n+1,), near (entries t * 4 + c: c < 3 the target is corner c of triangle t,
    c = 3 a near triangle), near_target (entries,) its target; sub_l the sub-triangle rule's
    barycentric points. Scratch: contrib (entries,) vec3, each entry's correction (summed per target
    in a fixed order: deterministic)."""

    name = "self"
    passes = ("near_correction",)

    def __init__(self, model, forces):
        super().__init__(model)
        self.forces = forces
        nu = model.scene.numerics
        start, near = model.mesh.near(nu.near_rings)
        self.near_start_host, self.near_host = start, near
        self.near_start, self.near = model.ints(start), model.ints(near)
        self.near_target = model.ints(np.repeat(np.arange(model.n_nodes), np.diff(start)))
        sub_l, _ = subdivision_barycentrics(nu.near_levels)
        self.sub_l = model.vectors(sub_l)
        self.contrib = model.zeros(model.types.vec3, max(1, near.shape[0]))

    def evaluate(self, x, far, grad_u, coef, u):
        A, f = self.model.arrays, self.forces.outputs
        single_layer.launch_near_correction(
            self.k, x, A["tris"], A["tri_weight"], f["tri_S"], f["corner"], f["tri_q"], self.near_start,
            self.near_target, self.near, self.gl_s, self.gl_w, self.sub_l, self.contrib, far, grad_u, coef, u,
            self.model.pool)
