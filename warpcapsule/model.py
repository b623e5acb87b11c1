"""Model (static, uploaded once), State (what moves) and the velocity pipeline composed from a scene.

    Model.from_scene(scene, device, precision)   grids built with numpy on the host, uploaded once
    State: node positions x                        device arrays
    Velocity(model)(x, t, u)                       u = interface velocity (2.1) at the nodes

The velocity pipeline is a list of named passes chosen once from the scene, so a scene runs only
what it needs: `Velocity(model).passes` names them (the seed scheme's or the energy-consistent
scheme's; no double layer at lambda = 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import warp as wp

from . import grid as gridmod
from . import laws, shapes
from .kernels import advect, common, membrane, single_layer, traction
from .reference import gauss_legendre, subdivision_barycentrics
from .scene import SceneError

PRECISIONS = {"fp64": wp.float64, "fp32": wp.float32}


def _check_device(device: str):
    wp.init()
    names = [d.alias for d in wp.get_devices()]
    if device not in names:
        raise SceneError(f"--device {device!r}: allowed devices on this machine are {', '.join(names)}")


def capsule_profile(spec) -> shapes.Profile:
    if spec.shape == "sphere":
        return shapes.sphere_profile()
    if spec.shape == "spheroid":
        return shapes.spheroid_profile(spec.aspect)
    prof = spec.profile
    if isinstance(prof, str) and prof == "evans-fung":
        return shapes.evans_fung_profile()
    if isinstance(prof, str):
        p = Path(prof)
        if not p.exists():
            raise SceneError(f"capsule.profile = {prof!r}: no such file (expected CSV rows r,z)")
        data = np.loadtxt(p, delimiter=",", comments="#")
        return shapes.table_profile(data[:, 0], data[:, 1])
    d = dict(prof)
    if set(d) != {"r", "z"}:
        raise SceneError("capsule.profile: an inline profile needs exactly the keys r and z")
    try:
        return shapes.table_profile(d["r"], d["z"])
    except ValueError as e:
        raise SceneError(str(e)) from None


def capsule_frame(spec):
    e_a, e_b, e_c = shapes.frame(spec.axis, spec.theta0, spec.aspect)
    if spec.axis == "in-plane" and spec.shape == "spheroid" and spec.aspect < 1.0:
        # prolate: the major axis of the trace is the symmetry axis itself
        e_a, e_b = e_b, -e_a
    return e_a, e_b, e_c


def equivalent_radius_scale(g, X) -> float:
    """Factor that gives the discrete (polyhedral) unstressed capsule the volume 4 pi / 3.

    The equivalent radius a = (3 V / 4 pi)^(1/3) defines G (seed §5); applying it to the discrete
    shape removes the O(h^2) bias of an inscribed polyhedron (whose volume is too small by 2 % on 16 x 8),
    which would otherwise act as a smaller effective G.
    """
    a, b, c = X[g.triangles[:, 0]], X[g.triangles[:, 1]], X[g.triangles[:, 2]]
    V = np.sum(g.tri_weight * np.einsum("ij,ij->i", a, np.cross(b, c))) / 6.0
    return float((4.0 * math.pi / 3.0 / V) ** (1.0 / 3.0))


def seed_node_reference(X, mesh):
    """[X_xi X_eta N]^-1 per ring node (identity at the poles, unused there), by central differences."""
    n = X.shape[0]
    minv = np.tile(np.eye(3), (n, 1, 1))
    ring = mesh.xi_plus >= 0
    X_xi = 0.5 * (X[mesh.xi_plus[ring]] - X[mesh.xi_minus[ring]])
    X_eta = 0.5 * (X[mesh.eta_plus[ring]] - X[mesh.eta_minus[ring]])
    N0 = np.cross(X_eta, X_xi)
    N0 /= np.linalg.norm(N0, axis=1)[:, None]
    Mref = np.stack([X_xi, X_eta, N0], axis=2)  # columns
    minv[ring] = np.linalg.inv(Mref)
    return minv


def triangle_reference(X, tris, weight):
    """Per triangle (G0inv_11, G0inv_12, G0inv_22, w S0) and det G0."""
    E1 = X[tris[:, 1]] - X[tris[:, 0]]
    E2 = X[tris[:, 2]] - X[tris[:, 0]]
    g11 = np.sum(E1 * E1, 1)
    g12 = np.sum(E1 * E2, 1)
    g22 = np.sum(E2 * E2, 1)
    det = g11 * g22 - g12 * g12
    S0 = 0.5 * np.sqrt(det)
    ref = np.stack([g22 / det, -g12 / det, g11 / det, weight * S0], axis=1)
    return ref, det


def refined_membrane(mesh):
    """Tables of the refined membrane grid of every capsule (see grid.refinement)."""
    tris, w, cap, starts, idxs, ws, c2f = [], [], [], [np.zeros(1, np.int64)], [], [], []
    fine_off, nnz = 0, 0
    Xf = []
    for c, g in enumerate(mesh.grids):
        gf, st, idx, wt, parent = gridmod.refinement(g.N, g.M)
        on = mesh.capsule_node_start[c]
        tris.append(gf.triangles + fine_off)
        # weight the fine triangles so that each coarse element keeps its own reference area: the
        # refinement then redistributes strain within an element but the area measure (and so the
        # force of an isotropic tension) stays that of the coarse triangles the single layer uses
        S_rows_ = np.repeat(np.arange(gf.n_nodes), np.diff(st))
        Xc_ = mesh.X[on:on + g.n_nodes]
        Xf_ = np.zeros((gf.n_nodes, 3))
        np.add.at(Xf_, S_rows_, wt[:, None] * Xc_[idx])
        af = gf.tri_weight * 0.5 * np.linalg.norm(np.cross(Xf_[gf.triangles[:, 1]] - Xf_[gf.triangles[:, 0]],
                                                           Xf_[gf.triangles[:, 2]] - Xf_[gf.triangles[:, 0]]), axis=1)
        ac = g.tri_weight * 0.5 * np.linalg.norm(np.cross(Xc_[g.triangles[:, 1]] - Xc_[g.triangles[:, 0]],
                                                          Xc_[g.triangles[:, 2]] - Xc_[g.triangles[:, 0]]), axis=1)
        area_c = np.bincount(g.tri_element, ac, g.n_elements)
        area_f = np.bincount(parent[gf.tri_element], af, g.n_elements)
        w.append(gf.tri_weight * (area_c / area_f)[parent[gf.tri_element]])
        cap.append(np.full(gf.n_triangles, c, np.int64))
        starts.append(st[1:] + nnz)
        nnz += int(st[-1])
        idxs.append(idx + on)
        ws.append(wt)
        S_rows = np.repeat(np.arange(gf.n_nodes), np.diff(st))
        Xc = mesh.X[on:on + g.n_nodes]
        Xf_c = np.zeros((gf.n_nodes, 3))
        np.add.at(Xf_c, S_rows, wt[:, None] * Xc[idx])
        Xf.append(Xf_c)
        c2f.append(np.array([gridmod.node_index(2 * g.N, 2 * g.M, 2 * i, 2 * j) for i, j in
                             [(0, 0)] + [(i, j) for i in range(1, g.M) for j in range(g.N)] + [(g.M, 0)]]) + fine_off)
        fine_off += gf.n_nodes
    tris = np.concatenate(tris)
    w = np.concatenate(w)
    start = np.concatenate(starts)
    idx = np.concatenate(idxs)
    wt = np.concatenate(ws)
    Xf = np.concatenate(Xf)
    t_start, t_idx, t_w = gridmod.csr_transpose(start, idx, wt, mesh.n_nodes)
    nt_start, nt = gridmod.node_triangles(Xf.shape[0], tris)
    ref, det0 = triangle_reference(Xf, tris, w)
    return dict(X=Xf, triangles=tris, tri_weight=w, tri_capsule=np.concatenate(cap), coarse_to_fine=np.concatenate(c2f),
                S_start=start, S_idx=idx,
                S_w=wt, ST_start=t_start, ST_idx=t_idx, ST_w=t_w, node_tri_start=nt_start, node_tri=nt,
                tri_ref=ref, tri_det0=det0)


def node_elements(n_nodes, elements):
    lists = [[] for _ in range(n_nodes)]
    for e, el in enumerate(elements):
        for v, node in enumerate(el):
            if node >= 0:
                lists[node].append(e * 4 + v)
    return gridmod._csr(lists)


@dataclass
class Model:
    scene: object
    device: str
    precision: str
    mesh: gridmod.Mesh
    arrays: dict  # device arrays (static)
    host: dict  # host copies of static tables
    cap_law: list
    cap_params: list

    @property
    def scalar(self):
        return PRECISIONS[self.precision]

    @property
    def types(self):
        return common.types(self.scalar)

    @property
    def n_nodes(self):
        return self.mesh.n_nodes

    @classmethod
    def from_scene(cls, scene, device: str = "cpu", precision: str = "fp64") -> "Model":
        if precision not in PRECISIONS:
            raise SceneError(f"--precision {precision!r}: allowed values are {', '.join(PRECISIONS)}")
        _check_device(device)
        grids, positions = [], []
        for spec in scene.capsules:
            N, M = spec.grid
            g = gridmod.build_grid(N, M)
            X = gridmod.reference_positions(g, capsule_profile(spec), capsule_frame(spec))
            X = X * equivalent_radius_scale(g, X)
            grids.append(g)
            positions.append(X + np.asarray(spec.center, dtype=np.float64))
        mesh = gridmod.concatenate(grids, positions)
        law = laws.get(scene.membrane.law)
        cap_law = [law.id] * mesh.n_capsules
        cap_params = [law.params(scene.membrane.G, scene.membrane.C)] * mesh.n_capsules
        host = cls._tables(mesh, scene)
        m = cls(scene=scene, device=device, precision=precision, mesh=mesh, arrays={}, host=host,
                cap_law=cap_law, cap_params=cap_params)
        m._upload()
        return m

    @staticmethod
    def _tables(mesh, scene):
        X = mesh.X
        elem_tri_start = np.zeros(mesh.elements.shape[0] + 1, np.int64)
        np.add.at(elem_tri_start, mesh.tri_element + 1, 1)
        elem_tri_start = np.cumsum(elem_tri_start)
        tri_capsule = np.searchsorted(mesh.capsule_tri_start, np.arange(mesh.triangles.shape[0]), side="right") - 1
        ref, det0 = triangle_reference(X, mesh.triangles, mesh.tri_weight)
        ne_start, ne = node_elements(mesh.n_nodes, mesh.elements)
        near_start, near = mesh.near(scene.numerics.near_rings)
        near_target = np.repeat(np.arange(mesh.n_nodes), np.diff(near_start))
        gl_s, gl_w = gauss_legendre(scene.numerics.polar_points)
        sub_l, _ = subdivision_barycentrics(scene.numerics.near_levels)
        # pole bookkeeping for the seed's extrapolated pole tensions
        pole, ring1, ring2, ring_n, sign = [], [], [], [], []
        for c, g in enumerate(mesh.grids):
            rings = mesh.rings[c]
            for k, (p, r1, r2) in enumerate(((mesh.pole_nodes[c, 0], rings[0, 0], rings[1, 0] if len(rings) > 1 else -1),
                                             (mesh.pole_nodes[c, 1], rings[-1, 0], rings[-2, 0] if len(rings) > 1 else -1))):
                pole.append(p), ring1.append(r1), ring2.append(r2), ring_n.append(g.N), sign.append(1 - 2 * k)
        fine = None
        if scene.membrane.forces == "energy" and scene.numerics.membrane_refine:
            fine = refined_membrane(mesh)
        return dict(
            fine=fine,
            X=X,
            minv=seed_node_reference(X, mesh),
            tri_ref=ref,
            tri_det0=det0,
            tri_capsule=tri_capsule,
            elem_tri_start=elem_tri_start,
            node_elem_start=ne_start,
            node_elem=ne,
            near_start=near_start,
            near=near,
            near_target=near_target,
            gl_s=gl_s,
            gl_w=gl_w,
            sub_l=sub_l,
            pole=np.array(pole),
            ring1=np.array(ring1),
            ring2=np.array(ring2),
            ring_n=np.array(ring_n),
            pole_sign=np.array(sign),
        )

    def _upload(self):
        T = self.types
        d = self.device
        mesh, h = self.mesh, self.host
        ints = lambda a: wp.array(np.ascontiguousarray(a, dtype=np.int32), dtype=wp.int32, device=d)  # noqa: E731
        sc = lambda a: wp.array(np.ascontiguousarray(a, dtype=np.float64), dtype=self.scalar, device=d)  # noqa: E731
        self.arrays = dict(
            X=wp.array(h["X"], dtype=T.vec3, device=d),
            minv=wp.array(h["minv"], dtype=T.mat33, device=d),
            xi_p=ints(mesh.xi_plus),
            xi_m=ints(mesh.xi_minus),
            eta_p=ints(mesh.eta_plus),
            eta_m=ints(mesh.eta_minus),
            node_capsule=ints(mesh.node_capsule),
            cap_law=ints(self.cap_law),
            cap_p=wp.array(np.array(self.cap_params, np.float64), dtype=T.vec4, device=d),
            elements=wp.array(np.ascontiguousarray(mesh.elements, dtype=np.int32), dtype=wp.int32, device=d),
            tris=wp.array(np.ascontiguousarray(mesh.triangles, dtype=np.int32), dtype=wp.int32, device=d),
            tri_weight=sc(mesh.tri_weight),
            tri_element=ints(mesh.tri_element),
            tri_pole_corner=ints(mesh.tri_pole_corner),
            tri_ref=wp.array(h["tri_ref"], dtype=T.vec4, device=d),
            tri_det0=sc(h["tri_det0"]),
            tri_capsule=ints(h["tri_capsule"]),
            elem_tri_start=ints(h["elem_tri_start"]),
            edges=wp.array(np.ascontiguousarray(mesh.edges, dtype=np.int32), dtype=wp.int32, device=d),
            edge_tri_start=ints(mesh.edge_tri_start),
            edge_tri=ints(mesh.edge_tri),
            node_tri_start=ints(mesh.node_tri_start),
            node_tri=ints(mesh.node_tri),
            node_elem_start=ints(h["node_elem_start"]),
            node_elem=ints(h["node_elem"]),
            near_start=ints(h["near_start"]),
            near=ints(h["near"]),
            near_target=ints(h["near_target"]),
            gl_s=sc(h["gl_s"]),
            gl_w=sc(h["gl_w"]),
            sub_l=wp.array(h["sub_l"], dtype=T.vec3, device=d),
            pole=ints(h["pole"]),
            ring1=ints(h["ring1"]),
            ring2=ints(h["ring2"]),
            ring_n=ints(h["ring_n"]),
            pole_sign=ints(h["pole_sign"]),
        )
        if h["fine"] is not None:
            f = h["fine"]
            self.arrays.update(
                fine_tris=wp.array(np.ascontiguousarray(f["triangles"], dtype=np.int32), dtype=wp.int32, device=d),
                fine_tri_ref=wp.array(f["tri_ref"], dtype=T.vec4, device=d),
                fine_tri_det0=sc(f["tri_det0"]),
                fine_tri_capsule=ints(f["tri_capsule"]),
                fine_node_tri_start=ints(f["node_tri_start"]),
                fine_node_tri=ints(f["node_tri"]),
                S_start=ints(f["S_start"]), S_idx=ints(f["S_idx"]), S_w=sc(f["S_w"]),
                ST_start=ints(f["ST_start"]), ST_idx=ints(f["ST_idx"]), ST_w=sc(f["ST_w"]),
            )

    # -- flow ---------------------------------------------------------------------------------
    def shear_rate(self, t: float) -> float:
        """k(t)/k from the piecewise-constant schedule."""
        rate = 0.0
        for t0, r in self.scene.flow.schedule:
            if t + 1e-12 >= t0:
                rate = r
        return rate

    def grad_u(self, t: float):
        """Velocity gradient of the incident flow, u_inf = grad_u . x (simple shear: u = k(t) (y, 0, 0))."""
        k = self.shear_rate(t)
        s = self.scalar
        z = s(0.0)
        return self.types.mat33(z, s(k), z, z, z, z, z, z, z)

    def breakpoints(self):
        return [t0 for t0, _ in self.scene.flow.schedule if t0 > 0]

    # -- state --------------------------------------------------------------------------------
    def state(self) -> "State":
        x = wp.clone(self.arrays["X"])
        return State(x=x)

    def velocity(self) -> "Velocity":
        return Velocity(self)


@dataclass
class State:
    x: wp.array


class Velocity:
    """u = u_inf + coef sum_t int G . f dS at the nodes, from the scene's passes."""

    def __init__(self, model: Model, tiled: bool | None = None):
        """tiled: the far field by the tiled, source-split kernel (default: on a GPU only)."""
        self.model = model
        s = model.scalar
        T = model.types
        A = model.arrays
        d = model.device
        n, ne, nt = model.n_nodes, model.mesh.elements.shape[0], model.mesh.triangles.shape[0]
        ns = model.mesh.edges.shape[0]
        self.n_src = ns
        self.tiled = wp.get_device(d).is_cuda if tiled is None else tiled
        ns_alloc = single_layer.padded(ns) if self.tiled else ns
        self.k_mem = membrane.build(s)
        self.k_tr = traction.build(s)
        self.k_sl = single_layer.build(s)
        self.k_adv = advect.build(s)
        lam = model.scene.flow.viscosity_ratio
        self.coef = s(-1.0 / (4.0 * math.pi * (1.0 + lam)))
        self.forces = model.scene.membrane.forces
        z = lambda dtype, size: wp.zeros(size, dtype=dtype, device=d)  # noqa: E731
        self.buf = dict(
            corner=z(T.vec3, 3 * nt),
            tri_q=z(T.vec3, 3 * nt),
            tri_S=z(s, nt),
            src_x=z(T.vec3, ns_alloc),
            src_q=z(T.vec3, ns_alloc),
            far=z(T.vec3, n),
            near_contrib=z(T.vec3, max(1, model.host["near"].shape[0])),
        )
        b = self.buf
        if self.forces == "seed":
            b.update(node_T=z(T.mat33, n), node_n=z(T.vec3, n), node_stretch=z(T.vec2, n),
                     elem_f=z(T.vec3, ne), elem_area=z(s, ne))
            self.passes = [
                ("node_tensions_seed", lambda x: membrane.launch_node_tensions_seed(
                    self.k_mem, x, A["minv"], A["xi_p"], A["xi_m"], A["eta_p"], A["eta_m"], A["node_capsule"],
                    A["cap_law"], A["cap_p"], b["node_T"], b["node_n"], b["node_stretch"])),
                ("pole_tensions_seed", lambda x: membrane.launch_pole_tensions_seed(
                    self.k_mem, x, A["pole"], A["ring1"], A["ring2"], A["ring_n"], A["pole_sign"], b["node_T"],
                    b["node_n"], b["node_stretch"])),
                ("element_tractions_seed", lambda x: traction.launch_element_tractions_seed(
                    self.k_tr, x, A["elements"], b["node_T"], b["node_n"], b["elem_f"], b["elem_area"])),
                ("triangle_sources_seed", lambda x: single_layer.launch_triangle_sources_seed(
                    self.k_sl, x, A["tris"], A["tri_weight"], A["tri_element"], A["elem_tri_start"], b["elem_f"],
                    b["elem_area"], b["corner"], b["tri_q"], b["tri_S"])),
            ]
        else:
            b.update(F=z(T.vec3, n), f=z(T.vec3, n), node_area=z(s, n))
            if "fine_tris" in A:
                ntf = A["fine_tris"].shape[0]
                nf = A["fine_node_tri_start"].shape[0] - 1
                b.update(x_fine=z(T.vec3, nf), F_fine=z(T.vec3, nf), tri_force=z(T.vec3, 3 * ntf), tri_energy=z(s, ntf))
                self.passes = [
                    ("refine_nodes", lambda x: membrane.launch_sparse_apply(
                        self.k_mem, x, A["S_start"], A["S_idx"], A["S_w"], b["x_fine"])),
                    ("triangle_forces", lambda x: membrane.launch_triangle_forces(
                        self.k_mem, b["x_fine"], A["fine_tris"], A["fine_tri_ref"], A["fine_tri_det0"],
                        A["fine_tri_capsule"], A["cap_law"], A["cap_p"], b["tri_force"], b["tri_energy"])),
                    ("gather_node_forces", lambda x: membrane.launch_gather_node_forces(
                        self.k_mem, b["tri_force"], A["fine_node_tri_start"], A["fine_node_tri"], b["F_fine"])),
                    ("restrict_forces", lambda x: membrane.launch_sparse_apply(
                        self.k_mem, b["F_fine"], A["ST_start"], A["ST_idx"], A["ST_w"], b["F"])),
                ]
            else:
                b.update(tri_force=z(T.vec3, 3 * nt), tri_energy=z(s, nt))
                self.passes = [
                    ("triangle_forces", lambda x: membrane.launch_triangle_forces(
                        self.k_mem, x, A["tris"], A["tri_ref"], A["tri_det0"], A["tri_capsule"], A["cap_law"],
                        A["cap_p"], b["tri_force"], b["tri_energy"])),
                    ("gather_node_forces", lambda x: membrane.launch_gather_node_forces(
                        self.k_mem, b["tri_force"], A["node_tri_start"], A["node_tri"], b["F"])),
                ]
            self.passes += [
                ("nodal_density", lambda x: traction.launch_nodal_density(
                    self.k_tr, x, A["tris"], A["tri_weight"], A["tri_pole_corner"], A["node_tri_start"],
                    A["node_tri"], b["F"], b["f"], b["node_area"])),
            ]
            if model.scene.numerics.load == "consistent":
                s_ = model.scalar
                coeffs = [(s_(a), s_(c)) for a, c in traction.chebyshev_coefficients(model.scene.numerics.mass_iterations)]
                b.update(mass_r=z(T.vec3, n), mass_d=z(T.vec3, n))
                self.passes.append(("consistent_load", lambda x: traction.launch_consistent_load(
                    self.k_tr, x, A["tris"], A["tri_weight"], A["tri_pole_corner"], A["node_tri_start"],
                    A["node_tri"], b["F"], b["node_area"], coeffs, b["mass_r"], b["mass_d"], b["f"])))
            self.passes += [
                ("triangle_sources_fem", lambda x: single_layer.launch_triangle_sources_fem(
                    self.k_sl, x, A["tris"], A["tri_weight"], A["tri_pole_corner"], b["f"], b["corner"],
                    b["tri_q"], b["tri_S"])),
            ]
        if self.tiled:
            single_layer.launch_pad_sources(self.k_sl, b["src_x"], b["src_q"], ns)
            self.far_field = single_layer.TiledAllPairs(s, n, ns_alloc, d)
        else:
            self.far_field = lambda x, sx, sq, far: single_layer.launch_all_pairs(self.k_sl, x, sx, sq, far)
        self.passes += [
            ("edge_sources", lambda x: single_layer.launch_edge_sources(
                self.k_sl, x, A["edges"], A["edge_tri_start"], A["edge_tri"], b["tri_q"], b["src_x"], b["src_q"])),
            ("all_pairs", lambda x: self.far_field(x, b["src_x"], b["src_q"], b["far"])),
        ]
        vc = model.scene.numerics.volume_correction
        self.volume_correction = vc == "on" or (vc == "auto" and self.forces == "energy")
        if self.volume_correction:
            nc = model.mesh.n_capsules
            b.update(vol_g=z(T.vec3, n), vol_sums=wp.zeros((nc, 2), dtype=s, device=d), vol=z(s, nc),
                     vol_g2=z(T.vec3, n), vol_sums2=wp.zeros((nc, 2), dtype=s, device=d), vol0=z(s, nc))
            wp.launch(self.k_adv.capsule_volume, dim=nt, device=d,
                      inputs=[A["X"], A["tris"], A["tri_weight"], A["tri_capsule"]], outputs=[b["vol0"]])

    @property
    def pass_names(self):
        return [p for p, _ in self.passes] + [self._final_name] + (["volume_correction"] if self.volume_correction else [])

    def after_step(self, x):
        """Post-step constraint: restore each capsule's volume (removes the integrator's O(dt^3) drift)."""
        if self.volume_correction:
            A, b = self.model.arrays, self.buf
            advect.launch_volume_restore(self.k_adv, x, A["tris"], A["tri_weight"], A["tri_capsule"],
                                         A["node_tri_start"], A["node_tri"], A["node_capsule"], b["vol_g2"],
                                         b["vol_sums2"], b["vol"], b["vol0"])

    def volume_flux(self) -> np.ndarray:
        """Per capsule, dV/dt of the velocity before the volume correction (last evaluation)."""
        if not self.volume_correction:
            return np.zeros(self.model.mesh.n_capsules)
        return self.buf["vol_sums"].numpy()[:, 0].astype(np.float64)

    @property
    def _final_name(self):
        return "near_correction_seed" if self.forces == "seed" else "near_correction"

    def single_layer(self, x, density: np.ndarray, per_element: bool = False) -> np.ndarray:
        """sum_t int_t G(x - x_m) . f dS at the nodes for a given density (no u_inf, no -1/8 pi mu).

        density: nodal values (energy scheme, linear on each triangle) or, with per_element, one
        value per element (seed scheme, eqs. 3.1-3.5). For tests and benchmarks."""
        m, A, b = self.model, self.model.arrays, self.buf
        T = m.types
        zero = T.mat33()
        u = wp.zeros(m.n_nodes, dtype=T.vec3, device=m.device)
        one = m.scalar(1.0)
        if per_element:
            if self.forces != "seed":
                raise ValueError("per-element densities need membrane.forces = \"seed\"")
            self._element_areas(x)
            b["elem_f"].assign(np.asarray(density, dtype=np.float64))
            single_layer.launch_triangle_sources_seed(self.k_sl, x, A["tris"], A["tri_weight"], A["tri_element"],
                                                      A["elem_tri_start"], b["elem_f"], b["elem_area"], b["corner"],
                                                      b["tri_q"], b["tri_S"])
        else:
            if self.forces != "energy":
                raise ValueError("nodal densities need membrane.forces = \"energy\"")
            b["f"].assign(np.asarray(density, dtype=np.float64))
            single_layer.launch_triangle_sources_fem(self.k_sl, x, A["tris"], A["tri_weight"], A["tri_pole_corner"],
                                                     b["f"], b["corner"], b["tri_q"], b["tri_S"])
        single_layer.launch_edge_sources(self.k_sl, x, A["edges"], A["edge_tri_start"], A["edge_tri"], b["tri_q"],
                                         b["src_x"], b["src_q"])
        self.far_field(x, b["src_x"], b["src_q"], b["far"])
        if per_element:
            single_layer.launch_near_correction_seed(
                self.k_sl, x, A["tris"], b["tri_S"], b["tri_q"], A["elem_tri_start"], b["elem_f"], b["elem_area"],
                A["node_elem_start"], A["node_elem"], A["gl_s"], A["gl_w"], b["far"], zero, one, u)
        else:
            single_layer.launch_near_correction(
                self.k_sl, x, A["tris"], A["tri_weight"], b["tri_S"], b["corner"], b["tri_q"], A["near_start"],
                A["near_target"], A["near"], A["gl_s"], A["gl_w"], A["sub_l"], b["near_contrib"], b["far"], zero, one, u)
        return u.numpy().astype(np.float64)

    def _element_areas(self, x):
        """Element areas S_e (3.4) at x, by running the seed traction kernel on zero tensions."""
        b, A = self.buf, self.model.arrays
        b["node_T"].zero_()
        b["node_n"].fill_(self.model.types.vec3(0.0, 0.0, 1.0))
        traction.launch_element_tractions_seed(self.k_tr, x, A["elements"], b["node_T"], b["node_n"], b["elem_f"],
                                               b["elem_area"])

    def loads(self, x):
        """Run the membrane passes only (tensions / forces / load density) at positions x."""
        for name, p in self.passes:
            if name in ("edge_sources", "all_pairs") or name.startswith("triangle_sources"):
                continue
            p(x)

    def __call__(self, x, t: float, u, grad_u=None):
        A, b = self.model.arrays, self.buf
        for _, p in self.passes:
            p(x)
        g = self.model.grad_u(t) if grad_u is None else grad_u
        if self.forces == "seed":
            single_layer.launch_near_correction_seed(
                self.k_sl, x, A["tris"], b["tri_S"], b["tri_q"], A["elem_tri_start"], b["elem_f"], b["elem_area"],
                A["node_elem_start"], A["node_elem"], A["gl_s"], A["gl_w"], b["far"], g, self.coef, u)
        else:
            single_layer.launch_near_correction(
                self.k_sl, x, A["tris"], A["tri_weight"], b["tri_S"], b["corner"], b["tri_q"], A["near_start"],
                A["near_target"], A["near"], A["gl_s"], A["gl_w"], A["sub_l"], b["near_contrib"], b["far"], g, self.coef,
                u)
        if self.volume_correction:
            advect.launch_volume_correction(self.k_adv, x, u, A["tris"], A["tri_weight"], A["node_tri_start"],
                                            A["node_tri"], A["node_capsule"], b["vol_g"], b["vol_sums"])
        return u
