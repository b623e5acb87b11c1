"""Gaps between capsules (issue 16): per capsule, the smallest distance from its nodes to another
capsule's surface (kernels/contact.py, BVH point queries on the device), in /diagnostics as `gap`
every frame, and the health check that stops a run when a gap falls below what the single-layer
quadrature resolves (checks.gap, in units of the nearer capsule's mean edge length). A scene with
one capsule builds none of this.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .diagnostics import node_areas
from .kernels import contact


class CapsuleMeshes:
    """A Warp BVH mesh (wp.Mesh) of every capsule's quadrature triangles over one shared fp32 copy of
    the node positions (one per model: `Model.capsule_meshes`), for the point queries of the gap check
    and the repulsion; `update(x)` copies x and refits them. `ids` (nc,) uint64 for the kernels;
    capsule c's face f is the quadrature triangle capsule_tri_start[c] + f.

    For the near field between capsules, which runs every evaluation, one grouped BVH (wp.Bvh) of the
    same triangles, a group per capsule (`tri_bvh`, its id `tri_bvh_id`; an item is the global triangle
    index): `update_near(x)` computes the triangles' outward-rounded fp32 boxes and each capsule's
    longest current edge (`hmax`, nc) in one launch and refits it once, however many capsules (a refit
    per capsule mesh cost about 0.15 ms each on an H100, 10 ms for 64 capsules; issue 16).

    In a periodic box (issue 17) the kernels also meet every capsule's images (kernels/contact.py):
    the attributes n_img (27; 1 unbounded), A, A_inv (the sheared lattice, `set_strain`), cen, rad
    (nc,) (each capsule's node centroid and radius, computed in `update`)."""

    def __init__(self, model):
        mesh = model.mesh
        self.model = model
        self.k = contact.build(model.scalar)
        T, nc = model.types, mesh.n_capsules
        self.periodic = model.scene.domain.type == "periodic"
        self.n_img = 27 if self.periodic else 1
        self.cen, self.rad = model.zeros(T.vec3, nc), model.zeros(model.scalar, nc)
        self._acc = model.zeros(T.vec3, nc)
        self._count = model.scalars(np.bincount(mesh.node_capsule, minlength=nc).astype(np.float64))
        self.set_strain(0.0)
        self.points = wp.array(model.X.astype(np.float32), dtype=wp.vec3f, device=model.device)
        self.meshes = []
        for c in range(mesh.n_capsules):
            tris = mesh.triangles[mesh.capsule_tri_start[c]:mesh.capsule_tri_start[c + 1]]
            self.meshes.append(wp.Mesh(points=self.points, indices=wp.array(tris.ravel().astype(np.int32),
                                                                             dtype=wp.int32, device=model.device)))
        self.ids = wp.array(np.array([m.id for m in self.meshes], dtype=np.uint64), dtype=wp.uint64,
                            device=model.device)
        nt = mesh.triangles.shape[0]
        self.tri_lo = wp.zeros(nt, dtype=wp.vec3f, device=model.device)
        self.tri_hi = wp.zeros(nt, dtype=wp.vec3f, device=model.device)
        self.hmax = wp.zeros(nc, dtype=wp.float32, device=model.device)
        self._groups = wp.array(model.tri_capsule.astype(np.int32), dtype=wp.int32, device=model.device)
        self._tri_bounds(model.vectors(model.X))
        self.tri_bvh = wp.Bvh(self.tri_lo, self.tri_hi, groups=self._groups)
        self.tri_bvh_id = self.tri_bvh.id

    def set_strain(self, strain: float):
        T = self.model.types
        if self.periodic:
            from .ewald import Lattice

            lat = Lattice.at_strain(self.model.scene.domain.box, strain)
            A, A_inv = lat.A, lat.A_inv
        else:
            A = A_inv = np.eye(3)
        self.A, self.A_inv = T.mat33(*A.ravel()), T.mat33(*A_inv.ravel())

    def update(self, x):
        """The per-capsule meshes (and the capsules' bounding spheres) at x."""
        contact.launch_to_points(self.k, x, self.points)
        for m in self.meshes:
            m.refit()
        self._bounds(x)

    def update_near(self, x):
        """The grouped BVH, hmax and the capsules' bounding spheres at x (no host round trip)."""
        self._tri_bounds(x)
        self.tri_bvh.refit()
        self._bounds(x)

    def _tri_bounds(self, x):
        A = self.model.arrays
        contact.launch_tri_bounds(self.k, x, A["tris"], A["tri_capsule"], self.tri_lo, self.tri_hi, self.hmax)

    def _bounds(self, x):
        contact.launch_bounds(self.k, x, self.model.arrays["node_capsule"], self._acc, self._count, self.cen, self.rad)


class Gaps:
    """`measure(x)` -> {"gap", "gap_partner", "gap_edges", "gap_edges_partner"} (nc,) each: per capsule
    its smallest node-to-surface distance to any other capsule (units a; `max_dist` when none is
    nearer) and that capsule (-1), and the smallest in the other capsule's mean edges (what the
    health check compares with checks.gap: with meshes of different sizes the nearest capsule need
    not be the least resolved one) and that capsule.
    `edge` (nc,): each capsule's mean edge length at rest, the length the threshold is counted in."""

    max_dist = 1e3

    @classmethod
    def needs(cls, scene) -> bool:
        return len(scene.capsules) > 1 or scene.domain.type == "periodic"  # periodic: a capsule's own images too

    def __init__(self, model):
        self.model = model
        mesh = model.mesh
        self.k = contact.build(model.scalar)
        self.bvh = model.capsule_meshes
        self.gap = model.zeros(model.scalar, model.n_nodes)
        self.partner = model.zeros(wp.int32, model.n_nodes)
        X = model.X
        e = mesh.edges
        L = np.linalg.norm(X[e[:, 0]] - X[e[:, 1]], axis=1)
        ec = mesh.node_capsule[e[:, 0]]
        self.edge = np.bincount(ec, L, mesh.n_capsules) / np.bincount(ec, minlength=mesh.n_capsules)
        self.edge_dev = wp.array(self.edge.astype(np.float32), dtype=wp.float32, device=model.device)
        self.ratio = model.zeros(model.scalar, model.n_nodes)
        self.ratio_partner = model.zeros(wp.int32, model.n_nodes)
        self.node_capsule = mesh.node_capsule

    def measure(self, x, t: float | None = None) -> dict:
        """t: the time of x (a periodic box's lattice moves with the strain); None keeps the last lattice."""
        if t is not None and self.bvh.periodic:
            self.bvh.set_strain(self.model.flow.strain(t))
        self.bvh.update(x)
        contact.launch_node_gaps(self.k, x, self.model.arrays["node_capsule"], self.bvh.ids, self.edge_dev,
                                 self.max_dist, self.bvh, self.gap, self.partner, self.ratio, self.ratio_partner)
        g, r = self.gap.numpy().astype(np.float64), self.ratio.numpy().astype(np.float64)
        p, pr = self.partner.numpy(), self.ratio_partner.numpy()
        nc = self.model.n_capsules
        out = {"gap": np.full(nc, self.max_dist), "gap_partner": np.full(nc, -1),
               "gap_edges": np.full(nc, self.max_dist), "gap_edges_partner": np.full(nc, -1)}
        for c in range(nc):
            sel = self.node_capsule == c
            i = int(np.argmin(np.where(sel, g, np.inf)))
            out["gap"][c], out["gap_partner"][c] = g[i], p[i]
            j = int(np.argmin(np.where(sel, r, np.inf)))
            out["gap_edges"][c], out["gap_edges_partner"][c] = r[j], pr[j]
        return out


class Repulsion:
    """The optional short-range repulsion between capsules (numerics.repulsion = epsilon > 0, range
    numerics.repulsion_range = delta, units a; off by default): every node within delta of another
    capsule's surface gets the force epsilon Eh A_i (delta - d) / delta^2 along the unit vector from
    the closest point of that surface (Eh = 1 / G of the node's capsule, A_i its rest area), added to
    the membrane forces before the load density. It is a numerical device for passing through
    approaches closer than the quadrature resolves, not physics of the seed: the pair of forces is
    equal and opposite only as far as the two surfaces' closest points are (a net force O(h) of
    the repulsion appears). `add(x, F)` adds it."""

    @classmethod
    def needs(cls, scene) -> bool:
        return (len(scene.capsules) > 1 or scene.domain.type == "periodic") and scene.numerics.repulsion > 0

    def __init__(self, model):
        self.model = model
        mesh, sc = model.mesh, model.scene
        self.k = contact.build(model.scalar)
        self.bvh = model.capsule_meshes
        self.area = model.scalars(node_areas(mesh.X * model.rest_scale, mesh.triangles, mesh.tri_weight))
        self.strength = model.scalars([sc.numerics.repulsion / m.G for m in sc.membranes()])
        self.delta = model.scalar(sc.numerics.repulsion_range)

    def add(self, x, F):
        self.bvh.update(x)
        contact.launch_repulsion(self.k, x, self.model.arrays["node_capsule"], self.bvh.ids, self.area, self.strength,
                                 self.delta, self.bvh, F)
