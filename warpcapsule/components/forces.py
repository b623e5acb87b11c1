"""Membrane forces (registry FORCES, scene key `membrane.forces`): from node positions to the load the
single layer integrates, as corner densities and edge-midpoint source strengths on the quadrature
triangles (kernels/single_layer.py, pass 1).

  seed     the paper's scheme (seed §2-3): central-difference tensions per node (2.5-2.10, poles
           extrapolated), element traction averages by contour integrals (3.3), a constant density
           per element (3.1-3.4). Near field "seed" (eq. 3.5).
  energy   energy-consistent forces (kernels/membrane.py): F = -dE/dx of a discrete energy summed over
           constant-strain triangles (of a grid refined by four-point interpolation when
           numerics.membrane_refine = 1), then the load density Delta f from F, lumped (F/A) or
           consistent (M^-1 F) (kernels/traction.py), linear on each triangle. Near field "self".

Every forces component: `loads(x)` (the membrane passes), `sources(x)` (pass 1), `evaluate(x)` =
both; outputs (n nodes, nt triangles, ne elements; tensions in mu k a, lengths in a):
  corner (3 nt,) vec3   density at corner k of triangle t (index 3 t + k), units mu k
  tri_q (3 nt,) vec3    strength of the edge-midpoint rule on side k, w_t S_t / 3 f(mid), units mu k a^2
  tri_S (nt,) scalar    current triangle areas, units a^2
and the scheme's own outputs, listed in each class.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from .. import grid as gridmod
from ..kernels import membrane, single_layer, traction
from ..registry import Registry
from .base import Component

FORCES = Registry("membrane forces", "membrane.forces")


def largest_bending(capsules, sections) -> float:
    """The largest membrane.bending of a scene being validated: [membrane]'s or a capsule's own."""
    return max([sections["membrane"].bending] + [c.membrane.get("bending", 0.0) for c in capsules])


def seed_node_reference(X, mesh):
    """[X_xi X_eta N]^-1 per ring node (identity at the poles, unused there), by central differences."""
    n = X.shape[0]
    minv = np.tile(np.eye(3), (n, 1, 1))
    ring = mesh.xi_plus >= 0
    X_xi = 0.5 * (X[mesh.xi_plus[ring]] - X[mesh.xi_minus[ring]])
    X_eta = 0.5 * (X[mesh.eta_plus[ring]] - X[mesh.eta_minus[ring]])
    N0 = np.cross(X_eta, X_xi)
    N0 /= np.linalg.norm(N0, axis=1)[:, None]
    minv[ring] = np.linalg.inv(np.stack([X_xi, X_eta, N0], axis=2))  # columns
    return minv


def triangle_reference(X, tris, weight):
    """Per triangle (G0inv_11, G0inv_12, G0inv_22, w S0) and det G0 of the reference edges."""
    E1 = X[tris[:, 1]] - X[tris[:, 0]]
    E2 = X[tris[:, 2]] - X[tris[:, 0]]
    g11 = np.sum(E1 * E1, 1)
    g12 = np.sum(E1 * E2, 1)
    g22 = np.sum(E2 * E2, 1)
    det = g11 * g22 - g12 * g12
    S0 = 0.5 * np.sqrt(det)
    return np.stack([g22 / det, -g12 / det, g11 / det, weight * S0], axis=1), det


def refined_membrane(mesh, rest_scale: float = 1.0):
    """Tables of the refined membrane of every capsule (its mesh family's `refine`: the four-point rule
    on the latlong grid, the butterfly scheme on the geodesic mesh): fine triangles and weights, the
    map x_fine = S x (CSR S_*) and its transpose (ST_*), fine node -> triangles, the fine reference
    (triangle_reference) and the fine node of every coarse node. rest_scale: the unstressed shape is
    the mesh scaled by it (membrane.prestress)."""
    from ..mesh import MESHES

    tris, w, cap, starts, idxs, ws, c2f, Xf = [], [], [], [np.zeros(1, np.int64)], [], [], [], []
    fine_off, nnz = 0, 0
    for c, g in enumerate(mesh.grids):
        r = MESHES.get(g.family).refine(g)
        gf, st, idx, wt, parent = r.grid, r.start, r.idx, r.w, r.parent  # parent: coarse element of each fine triangle
        on = mesh.capsule_node_start[c]
        Xc = rest_scale * mesh.X[on:on + g.n_nodes]
        Xf_c = np.zeros((gf.n_nodes, 3))
        np.add.at(Xf_c, np.repeat(np.arange(gf.n_nodes), np.diff(st)), wt[:, None] * Xc[idx])
        # weight the fine triangles so that each coarse element keeps its own reference area: the
        # refinement then redistributes strain within an element but the area measure (and so the
        # force of an isotropic tension) stays that of the coarse triangles the single layer uses
        ft = gf.triangles
        af = gf.tri_weight * 0.5 * np.linalg.norm(np.cross(Xf_c[ft[:, 1]] - Xf_c[ft[:, 0]], Xf_c[ft[:, 2]] - Xf_c[ft[:, 0]]),
                                                  axis=1)
        ac = g.tri_weight * 0.5 * np.linalg.norm(np.cross(Xc[g.triangles[:, 1]] - Xc[g.triangles[:, 0]],
                                                          Xc[g.triangles[:, 2]] - Xc[g.triangles[:, 0]]), axis=1)
        area_c = np.bincount(g.tri_element, ac, g.n_elements)
        area_f = np.bincount(parent, af, g.n_elements)
        tris.append(ft + fine_off)
        w.append(gf.tri_weight * (area_c / area_f)[parent])
        cap.append(np.full(ft.shape[0], c, np.int64))
        starts.append(st[1:] + nnz)
        nnz += int(st[-1])
        idxs.append(idx + on)
        ws.append(wt)
        Xf.append(Xf_c)
        c2f.append(r.coarse_to_fine + fine_off)
        fine_off += gf.n_nodes
    tris, w, Xf = np.concatenate(tris), np.concatenate(w), np.concatenate(Xf)
    start, idx, wt = np.concatenate(starts), np.concatenate(idxs), np.concatenate(ws)
    t_start, t_idx, t_w = gridmod.csr_transpose(start, idx, wt, mesh.n_nodes)
    nt_start, nt = gridmod.node_triangles(Xf.shape[0], tris)
    ref, det0 = triangle_reference(Xf, tris, w)
    return dict(X=Xf, triangles=tris, tri_weight=w, tri_capsule=np.concatenate(cap), coarse_to_fine=np.concatenate(c2f),
                S_start=start, S_idx=idx, S_w=wt, ST_start=t_start, ST_idx=t_idx, ST_w=t_w, node_tri_start=nt_start,
                node_tri=nt, tri_ref=ref, tri_det0=det0)


class SeedTensions(Component):
    """Central-difference deformation gradients and tensions per node (seed eqs. 2.5-2.10), the pole
    values extrapolated from the ring means (kernels/membrane.py). Owns the reference inverse frames
    minv (n,) mat33 and the pole tables. Outputs: node_T (n,) mat33 (mu k a), node_n (n,) vec3 (unit
    normals), node_stretch (n,) vec2 (principal stretches l1 >= l2). Used by the seed forces and by the
    membrane-fields analysis of either scheme."""

    kind = "membrane tensions"
    name = "seed"
    passes = ("node_tensions_seed", "pole_tensions_seed")

    def __init__(self, model):
        super().__init__(model)
        mesh, m, T = model.mesh, model, model.types
        self.k = membrane.build(model.scalar)
        pole, ring1, ring2, ring_n, sign = [], [], [], [], []
        for c, g in enumerate(mesh.grids):
            rings = mesh.rings[c]
            ends = ((mesh.pole_nodes[c, 0], rings[0, 0], rings[1, 0] if len(rings) > 1 else -1),
                    (mesh.pole_nodes[c, 1], rings[-1, 0], rings[-2, 0] if len(rings) > 1 else -1))
            for k, (p, r1, r2) in enumerate(ends):
                pole.append(p), ring1.append(r1), ring2.append(r2), ring_n.append(g.N), sign.append(1 - 2 * k)
        self.tables = dict(minv=m.vectors(seed_node_reference(model.X_rest, mesh), T.mat33), pole=m.ints(pole),
                           ring1=m.ints(ring1), ring2=m.ints(ring2), ring_n=m.ints(ring_n), sign=m.ints(sign))
        n = model.n_nodes
        self._zeros("node_T", T.mat33, n)
        self._zeros("node_n", T.vec3, n)
        self._zeros("node_stretch", T.vec2, n)

    def evaluate(self, x):
        A, t, o = self.model.arrays, self.tables, self.outputs
        membrane.launch_node_tensions_seed(self.k, x, t["minv"], A["xi_p"], A["xi_m"], A["eta_p"], A["eta_m"],
                                           A["node_capsule"], A["cap_law"], A["cap_p"], o["node_T"], o["node_n"],
                                           o["node_stretch"])
        membrane.launch_pole_tensions_seed(self.k, x, t["pole"], t["ring1"], t["ring2"], t["ring_n"], t["sign"],
                                           o["node_T"], o["node_n"], o["node_stretch"])


class _Sources(Component):
    """Shared by both schemes: the source outputs corner, tri_q, tri_S (module docstring)."""

    def __init__(self, model):
        super().__init__(model)
        nt = model.mesh.triangles.shape[0]
        T = model.types
        self.k_sl = single_layer.build(model.scalar)
        self.k_tr = traction.build(model.scalar)
        self._zeros("corner", T.vec3, 3 * nt)
        self._zeros("tri_q", T.vec3, 3 * nt)
        self._zeros("tri_S", model.scalar, nt)

    def evaluate(self, x):
        self.loads(x)
        self.sources(x)


@FORCES.register
class SeedForces(_Sources):
    """The seed's scheme. Outputs, besides the sources: node_T, node_n, node_stretch (SeedTensions);
    elem_f (ne,) vec3 the element traction averages <Delta f>_e (3.3), units mu k; elem_area (ne,)
    scalar the element areas S_e (3.4), units a^2. Table: elem_tri_start (ne+1,) element -> triangles."""

    kind = "membrane forces"
    name = "seed"
    near_field = "seed"
    volume_constraint = False  # numerics.volume_correction = "auto": the paper has none
    # spectral radius constant of the explicit step limit per mesh (stepper.dt_limit): measured max |sigma G| h_min
    # at rest (seed's law) 0.136, 0.161, 0.180, 0.190, 0.190, 0.184 on 8x4, 16x8, 24x12, 32x16, 48x24, 64x32
    # (0.18, from the three coarsest, was 1.054 times the limit on 32x16 and 48x24)
    c_rho = {"latlong": 0.20}
    # sheared shapes (stepper.dt_limit: rho h_min = max(c_rho s / G, s (c_rest / G + c_shear))): c_rest the
    # measured peak; c_shear for 24x12 at G = 2 (kt 3: rho G h_min 0.240) and 32x16 at G = 1 (0.217), margin <= 0.95
    # (0.038 needed); 32x16 at G = 2 reads 0.982 at kt 2 (0.055 for 0.95) and grows a mode (Re sigma > 0) by
    # kt 3 that no step holds
    c_rest, c_shear = {"latlong": 0.19}, {"latlong": 0.05}

    @staticmethod
    def check_scene(capsules, sections):
        """Error text if this scheme cannot run the scene (before any work), else None."""
        from ..mesh import MESHES

        beta = largest_bending(capsules, sections)
        if beta > 0:
            return (f'membrane.bending = {beta!r}: bending needs membrane.forces = "energy" '
                    '(the seed\'s scheme has no bending); set membrane.bending = 0 or use "energy"')
        if len(capsules) > 1:
            return 'membrane.forces = "seed": one capsule only; use "energy" for several'
        if not MESHES.get(capsules[0].mesh).grid_lines:
            return (f'membrane.forces = "seed": needs the grid lines of capsule.mesh = "latlong" (central differences), '
                    f'not {capsules[0].mesh!r}; use "energy"')
        return None
    passes = SeedTensions.passes + ("element_tractions_seed", "triangle_sources_seed")

    def __init__(self, model):
        super().__init__(model)
        mesh, T = model.mesh, model.types
        self.tensions = SeedTensions(model)
        self.outputs.update(self.tensions.outputs)
        ne = mesh.elements.shape[0]
        start = np.zeros(ne + 1, np.int64)
        np.add.at(start, mesh.tri_element + 1, 1)
        self.elem_tri_start = model.ints(np.cumsum(start))
        self._zeros("elem_f", T.vec3, ne)
        self._zeros("elem_area", model.scalar, ne)

    def loads(self, x):
        self.tensions.evaluate(x)
        self._tractions(x)

    def _tractions(self, x):
        o = self.outputs
        traction.launch_element_tractions_seed(self.k_tr, x, self.model.arrays["elements"], o["node_T"], o["node_n"],
                                               o["elem_f"], o["elem_area"])

    def sources(self, x):
        A, o = self.model.arrays, self.outputs
        single_layer.launch_triangle_sources_seed(self.k_sl, x, A["tris"], A["tri_weight"], A["tri_element"],
                                                  self.elem_tri_start, o["elem_f"], o["elem_area"], o["corner"],
                                                  o["tri_q"], o["tri_S"])

    def set_density(self, x, density: np.ndarray):
        """Sources for a given per-element density (tests, benchmarks): element areas at x (the traction
        kernel on zero tensions), then pass 1."""
        o = self.outputs
        o["node_T"].zero_()
        o["node_n"].fill_(self.model.types.vec3(0.0, 0.0, 1.0))
        self._tractions(x)
        o["elem_f"].assign(np.asarray(density, dtype=np.float64))
        self.sources(x)


@FORCES.register
class EnergyForces(_Sources):
    """Energy-consistent forces. Outputs, besides the sources: F (n,) vec3 nodal forces -dE/dx (mu k a^2);
    f (n,) vec3 load density Delta f (mu k); node_area (n,) scalar lumped areas A_i (a^2); tri_energy
    (ntf,) scalar energy of each energy triangle (mu k a^3); tri_force (3 ntf,) vec3; with the refined
    membrane also x_fine, F_fine (nf,) vec3, the refined nodes and their forces; with membrane.bending > 0,
    F_b (n,) vec3 the bending part of F (components/bending.py, `self.bending`).

    `energy` describes the triangles the energy is summed over (the refined grid's, or the grid's own):
    device tris, tri_ref, tri_det0, tri_capsule; host tris_host, tri_weight, tri_capsule_host, n_nodes,
    coarse_to_fine (the fine node of every node) and X_host (the unstressed positions of its nodes)."""

    kind = "membrane forces"
    name = "energy"
    near_field = "self"
    volume_constraint = True
    # measured max |sigma G| h_min at rest (neo-Hookean; stability.spectral_radius, scripts/lambda_stability.py
    # --radius arpack): latlong 0.27, 0.367, 0.393, 0.407, 0.415, 0.419, 0.420, 0.417, 0.374, 0.312 (8x4, 16x8,
    # 24x12, 32x16, 40x20, 48x24, 56x28, 64x32, 96x48, 128x64: largest at 56x28, so 0.43; 0.40, from the three
    # coarsest, let a fixed step on 48x24 grow a grid-scale mode); geodesic 0.369, 0.422, 0.437, 0.444, 0.452
    # (s = 1-5: rising 0.008 a level, so 0.60 covers every s a GPU runs)
    c_rho = {"latlong": 0.43, "geodesic": 0.60}
    # sheared shapes (stepper.dt_limit: rho h_min = max(c_rho s / G, s (c_rest / G + c_shear))): c_rest the
    # measured peak at rest; c_shear the largest excess over the transient, G = 0.1-5, kt 0.25 to where the runs lose
    # resolution (scripts/sheared_stiffness.py): for a margin <= 0.95 it needed 0.49 on geodesic s = 4 at G = 0.5,
    # kt 0.5, and at G = 1, kt 1 0.41, 0.47, 0.51 on s = 3, 4, 5; latlong 0.093 on 32x16 at G = 5, kt 3, 0.066 on
    # 48x24 at kt 2. Skalak's law has its own (stepper.SHEARED_C)
    c_rest, c_shear = {"latlong": 0.42, "geodesic": 0.46}, {"latlong": 0.10, "geodesic": 0.55}

    @staticmethod
    def check_scene(capsules, sections):
        nm = sections["numerics"]
        if largest_bending(capsules, sections) > 0 and nm.load == "consistent" and nm.bending_step == "stabilized":
            return ('membrane.bending with numerics.load = "consistent": the stabilized bending step assumes the lumped '
                    'load (its damping is derived for F / A; the consistent load makes the grid-scale modes more '
                    'mobile and they grow); use numerics.load = "lumped" or numerics.bending_step = "explicit"')
        if sections["numerics"].membrane_refine:
            for i, c in enumerate(capsules):
                if c.grid[0] % 2:
                    tag = "capsule" if len(capsules) == 1 else f"capsule.{i}"
                    return (f"{tag}.grid = {list(c.grid)!r}: N must be even with numerics.membrane_refine = 1 "
                            "(the refinement crosses the poles onto the opposite meridian); or set it to 0")
        return None

    def __init__(self, model):
        super().__init__(model)
        m, mesh, T, sc = model, model.mesh, model.types, model.scene
        self.k = membrane.build(model.scalar)
        n = model.n_nodes
        A = model.arrays
        self.refined = bool(sc.numerics.membrane_refine)
        if self.refined:
            f = refined_membrane(mesh, model.rest_scale)
            nf = f["X"].shape[0]
            self.tables = dict(tris=m.ints(f["triangles"]), tri_ref=m.vectors(f["tri_ref"], T.vec4),
                               tri_det0=m.scalars(f["tri_det0"]), tri_capsule=m.ints(f["tri_capsule"]),
                               node_tri_start=m.ints(f["node_tri_start"]), node_tri=m.ints(f["node_tri"]),
                               S_start=m.ints(f["S_start"]), S_idx=m.ints(f["S_idx"]), S_w=m.scalars(f["S_w"]),
                               ST_start=m.ints(f["ST_start"]), ST_idx=m.ints(f["ST_idx"]), ST_w=m.scalars(f["ST_w"]))
            host = dict(tris_host=f["triangles"], tri_weight=f["tri_weight"], tri_capsule_host=f["tri_capsule"],
                        n_nodes=nf, coarse_to_fine=f["coarse_to_fine"], X_host=f["X"])
            self._zeros("x_fine", T.vec3, nf)
            self._zeros("F_fine", T.vec3, nf)
            self.passes = ("refine_nodes", "triangle_forces", "gather_node_forces", "restrict_forces")
        else:
            ref, det0 = triangle_reference(model.X_rest, mesh.triangles, mesh.tri_weight)
            self.tables = dict(tris=A["tris"], tri_ref=m.vectors(ref, T.vec4), tri_det0=m.scalars(det0),
                               tri_capsule=A["tri_capsule"], node_tri_start=A["node_tri_start"], node_tri=A["node_tri"])
            host = dict(tris_host=mesh.triangles, tri_weight=mesh.tri_weight, tri_capsule_host=model.tri_capsule,
                        n_nodes=n, coarse_to_fine=np.arange(n), X_host=model.X_rest)
            self.passes = ("triangle_forces", "gather_node_forces")
        t = self.tables
        self.energy = SimpleNamespace(tris=t["tris"], tri_ref=t["tri_ref"], tri_det0=t["tri_det0"],
                                      tri_capsule=t["tri_capsule"], **host)
        ntf = t["tris"].shape[0]
        self._zeros("tri_force", T.vec3, 3 * ntf)
        self._zeros("tri_energy", model.scalar, ntf)
        self._zeros("F", T.vec3, n)
        self._zeros("f", T.vec3, n)
        self._zeros("node_area", model.scalar, n)
        from .bending import Bending

        self.bending = Bending(model) if Bending.needs(sc) else None  # membrane.bending > 0 only
        if self.bending is not None:
            self.passes += tuple(f"bending_{p}" for p in Bending.passes) + ("add_bending",)
            self.outputs["F_b"] = self.bending.outputs["F_b"]
        from ..contact import Repulsion

        self.repulsion = Repulsion(model) if Repulsion.needs(sc) else None  # numerics.repulsion > 0 only
        if self.repulsion is not None:
            self.passes += ("repulsion_refit", "repulsion_forces")
        self.passes += ("nodal_density",)
        self.consistent = sc.numerics.load == "consistent"
        if self.consistent:
            s = model.scalar
            self.coeffs = [(s(a), s(c)) for a, c in traction.chebyshev_coefficients(sc.numerics.mass_iterations)]
            self.mass_r = model.zeros(T.vec3, n)
            self.mass_d = model.zeros(T.vec3, n)
            self.passes += ("consistent_load",)
        self.passes += ("triangle_sources_fem",)

    def positions(self, x):
        """The nodes the energy is summed over at positions x: the refined nodes (after `loads`), or x."""
        return self.outputs["x_fine"] if self.refined else x

    def loads(self, x):
        A, t, o = self.model.arrays, self.tables, self.outputs
        if self.refined:
            membrane.launch_sparse_apply(self.k, x, t["S_start"], t["S_idx"], t["S_w"], o["x_fine"])
        xe = self.positions(x)
        membrane.launch_triangle_forces(self.k, xe, t["tris"], t["tri_ref"], t["tri_det0"], t["tri_capsule"],
                                        A["cap_law"], A["cap_p"], o["tri_force"], o["tri_energy"])
        if self.refined:
            membrane.launch_gather_node_forces(self.k, o["tri_force"], t["node_tri_start"], t["node_tri"], o["F_fine"])
            membrane.launch_sparse_apply(self.k, o["F_fine"], t["ST_start"], t["ST_idx"], t["ST_w"], o["F"])
        else:
            membrane.launch_gather_node_forces(self.k, o["tri_force"], t["node_tri_start"], t["node_tri"], o["F"])
        if self.bending is not None:
            self.bending.add_forces(x, o["F"])
        if self.repulsion is not None:
            self.repulsion.add(x, o["F"])
        traction.launch_nodal_density(self.k_tr, x, A["tris"], A["tri_weight"], A["tri_pole_corner"],
                                      A["node_tri_start"], A["node_tri"], o["F"], o["f"], o["node_area"])
        if self.consistent:
            traction.launch_consistent_load(self.k_tr, x, A["tris"], A["tri_weight"], A["tri_pole_corner"],
                                            A["node_tri_start"], A["node_tri"], o["F"], o["node_area"], self.coeffs,
                                            self.mass_r, self.mass_d, o["f"])

    def sources(self, x):
        A, o = self.model.arrays, self.outputs
        single_layer.launch_triangle_sources_fem(self.k_sl, x, A["tris"], A["tri_weight"], A["tri_pole_corner"],
                                                 o["f"], o["corner"], o["tri_q"], o["tri_S"])

    def set_density(self, x, density: np.ndarray):
        """Sources for a given nodal density (tests, benchmarks)."""
        self.outputs["f"].assign(np.asarray(density, dtype=np.float64))
        self.sources(x)

