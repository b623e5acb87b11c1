"""Far fields (registry FAR_FIELDS, scene key `numerics.far_field`): the regular rule of the single
layer summed over every pair of target node and point source (seed eqs. 2.1, 3.1-3.5; passes 2-3 of
kernels/single_layer.py).

  direct   one thread per target, a loop over the sources (kernels/far_field.py `all_pairs`); on the
           CPU the targets are split over numerics.threads cores (warpcapsule/threads.py)
  tiled    shared-memory tiles of sources, the sources split over thread groups when targets are
           few, partial sums added in a fixed order (`build_tiled`): the GPU's
  ewald    domain.type = "periodic": the periodic Stokeslet on the sheared lattice by Ewald's method
           (warpcapsule/ewald.py: real space by HashGrid on the device, Fourier space by FINUFFT on the
           host or spectral Ewald gridding on the device, domain.ewald_fourier)
  ("auto": ewald in a periodic box; else tiled on a GPU, direct on the CPU.)

Both first gather one source per unique edge of the quadrature triangles (`edge_sources`: position
at the midpoint, strength the sum of the triangle sides' tri_q). Outputs (ns edges, n nodes):
  src_x (ns,) vec3   source positions, units a        src_q (ns,) vec3   strengths, units mu k a^2
  far (n,) vec3      sum_s G(x_s - x_i) . q_s at every node, units mu k a
(tiled pads src_x, src_q to a multiple of the tile with zero strengths far away; only the first ns
entries are sources.) With --precision mixed, direct and tiled round targets and sources to fp32,
evaluate each pair in fp32 and add in fp64 (direct: every pair; tiled: the splits' fp32 partial sums);
ewald stays fp64.
"""

from __future__ import annotations

import warp as wp

from ..kernels import far_field as kff
from ..kernels import single_layer
from ..registry import Registry
from .base import Component

FAR_FIELDS = Registry("far field", "numerics.far_field")


def far_field_name(scene, device: str) -> str:
    """The far field a scene runs on a device (numerics.far_field, with "auto" resolved)."""
    name = scene.numerics.far_field
    if name == "auto":
        if scene.domain.type == "periodic":
            return "ewald"
        return "tiled" if wp.get_device(device).is_cuda else "direct"
    return name


class _FarField(Component):
    kind = "far field"

    def __init__(self, model, n_alloc: int | None = None):
        super().__init__(model)
        T = model.types
        self.n_src = model.mesh.edges.shape[0]
        n_alloc = self.n_src if n_alloc is None else n_alloc
        self.k_sl = single_layer.build(model.scalar)
        self.k_ff = kff.build(model.scalar)
        self._zeros("src_x", T.vec3, n_alloc)
        self._zeros("src_q", T.vec3, n_alloc)
        self._zeros("far", T.vec3, model.n_nodes)
        self.mixed = model.precision == "mixed"
        if self.mixed:  # fp32 copies of the targets and sources: the pairs in fp32, the sums in fp64
            self.k_mx = kff.build_mixed()
            self.t32 = model.zeros(wp.vec3f, model.n_nodes)
            self.x32 = model.zeros(wp.vec3f, n_alloc)
            self.q32 = model.zeros(wp.vec3f, n_alloc)

    def to32(self, targets, src_x, src_q):
        kff.launch_to32(self.k_mx, targets, self.t32)
        kff.launch_to32(self.k_mx, src_x, self.x32)
        kff.launch_to32(self.k_mx, src_q, self.q32)

    def evaluate(self, x, tri_q):
        A, o = self.model.arrays, self.outputs
        single_layer.launch_edge_sources(self.k_sl, x, A["edges"], A["edge_tri_start"], A["edge_tri"], tri_q,
                                         o["src_x"], o["src_q"])
        self.sum(x, o["src_x"], o["src_q"], o["far"])


@FAR_FIELDS.register
class DirectFarField(_FarField):
    name = "direct"
    passes = ("edge_sources", "all_pairs")

    def sum(self, targets, src_x, src_q, far):
        if self.mixed:
            self.to32(targets, src_x, src_q)
            kff.launch_all_pairs_mixed(self.k_mx, self.t32, self.x32, self.q32, far, self.model.pool)
        else:
            kff.launch_all_pairs(self.k_ff, targets, src_x, src_q, far, self.model.pool)


@FAR_FIELDS.register
class TiledFarField(_FarField):
    """`plan`: the launch plan (kernels/far_field.py TiledAllPairs: splits, tiles per split)."""

    name = "tiled"
    passes = ("edge_sources", "all_pairs_tiled")

    def __init__(self, model):
        ns = model.mesh.edges.shape[0]
        super().__init__(model, kff.padded(ns))
        kff.launch_pad_sources(self.k_ff, self.outputs["src_x"], self.outputs["src_q"], ns)
        self.plan = kff.TiledAllPairs(wp.float32 if self.mixed else model.scalar, model.n_nodes, kff.padded(ns),
                                      model.device)

    def sum(self, targets, src_x, src_q, far):
        if self.mixed:  # the padded sources convert with the rest (far away, zero strength)
            self.to32(targets, src_x, src_q)
            self.plan(self.t32, self.x32, self.q32, far, reduce=self.k_mx.reduce_partial_mixed)
        else:
            self.plan(targets, src_x, src_q, far)


@FAR_FIELDS.register
class EwaldFarField(_FarField):
    """The periodic far field (issue 17): far = sum_s S_per(x_i - x_s) . q_s on the lattice of the box at
    the accumulated strain (Flow.strain at the time `set_time` gives: the stepper sets each stage's).
    `ewald`: the warpcapsule.ewald.Ewald sum (its `count`: real-space pairs per node)."""

    name = "ewald"
    passes = ("edge_sources", "wrap", "real_space", "nufft")

    def __init__(self, model):
        super().__init__(model)
        from ..ewald import Ewald

        d = model.scene.domain
        if d.type != "periodic":
            raise ValueError('the ewald far field is the periodic box\'s: domain.type = "periodic"')
        rc = None if d.ewald_rc == "auto" else float(d.ewald_rc)
        self.ewald = Ewald(model.device, model.scalar, model.n_nodes, self.n_src, d.box, tol=d.ewald_tol, rc=rc,
                           pool=model.pool, fourier=d.ewald_fourier)
        self.strain = 0.0

    def set_time(self, t: float):
        s = self.model.flow.strain(t)
        if s != self.strain:
            self.ewald.set_strain(s)
            self.strain = s

    def sum(self, targets, src_x, src_q, far):
        self.ewald.evaluate(targets, src_x, src_q, far)
