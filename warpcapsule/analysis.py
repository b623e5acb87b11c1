"""Frame analyses a scene can ask for (seed §4.4-§4.7): membrane fields, particle stress, tank-treading.

Each analysis is built only when the scene's [output] section asks for it (`analyses_for(scene)`),
computes at frames only, and returns scalars for /diagnostics and arrays for /frames.

Membrane fields (output.fields): per node the tension tensor T of the scheme that moves the capsule:
the seed's central differences (eqs. 2.5-2.10) for forces = "seed"; for the energy scheme the
constant-strain tensions (2.10) of the triangles its energy is summed over, averaged (by area) over
the triangles around the node. (Central differences applied to the energy scheme's nodes measure a
different strain: at G = 0.002 they put the isotropic tension 1.2 low on the trace, while the
triangles' own tensions, which balance the load, match the rigid limit.) Principal tensions T_max >= T_min
and the direction of T_max, principal stretches, reduced thickness h'/h = 1/(l1 l2), areal stretch
l1 l2; along the trace of the capsule in its mid-plane z = z_c (Fig. 9, 16), as functions of the
meridional angle of the trace point about the trace centroid: the tangential velocity u_t, h'/h,
T1 = t.T.t (along the trace) and T2 = e_z.T.e_z (normal to the xy-plane).

Particle stress (output.stresslet), eq. (2.15) at lambda = 1: Sigma = int Delta f x dS, computed two
ways: (A) from the load as the single layer sees it (energy scheme: the first moments of the
edge-midpoint Stokeslet strengths, exact for the linear density; seed scheme: sum_e S_e <Delta f>_e x_e),
(B) as the area integral of the tension tensor, int T dS: the divergence theorem for the tangential
tensor T on a closed surface gives int (div_s T)_i x_j dS = -int T_ij dS, so with Delta f = -div_s T,
Sigma_ij = int T_ij dS (symmetric). B is the sum over the energy's triangles of S_t T_t (energy
scheme; it equals the nodal virial -sum F_i x_i exactly), or sum_i A_i T_i (seed scheme). Reported:
the trace-free symmetric part of A, reduced by the rigid-sphere value Sigma^S_xy = (10/3) pi mu a^3 k
(k = 1), N1 = Sigma_xx - Sigma_yy, N2 = Sigma_yy - Sigma_zz (same reduction), the asymmetry of A,
|A - B| / |B|, and the intrinsic viscosity [mu] = (5/2) Sigma_xy / Sigma^S_xy (mu_eff = mu (1 + [mu] phi)).

Tank-treading (output.tank_treading): the nodes nearest the mid-plane (the latlong ring, the geodesic
band within half an edge) are material
markers; their angles about the trace centroid go to /frames/marker_angle, and the reduced period
T' = k T / (4 pi) with T = oint dl / u_t (the time for a material point to go round the steady trace,
seed §4.5) and the mean tangential speed go to /diagnostics. A rigid sphere gives T' = 1.
"""

from __future__ import annotations

import math

import numpy as np

from . import diagnostics as dg
from .geodesic import node_normals
from .mesh import MESHES
from .kernels import membrane
from .reference import triangle_areas

SIGMA_S = 10.0 / 3.0 * math.pi  # rigid-sphere stresslet Sigma^S_xy / (mu a^3 k)


def trace_interpolation(x: np.ndarray, mesh, c: int, z0: float):
    """(interpolate, points (P, 3)) of capsule c's trace z = z0 (its mesh family's `trace`):
    interpolate(f) is the nodal field f (n, ...) at the trace points."""
    W = MESHES.get(mesh.grids[c].family).trace(x, mesh, c, z0)

    def interpolate(f):
        f = np.asarray(f)
        return (W @ f.reshape(f.shape[0], -1)).reshape((W.shape[0],) + f.shape[1:])

    return interpolate, W @ x


def trace_geometry(pts: np.ndarray):
    """Meridional angle of each trace point about the trace centroid, unit tangents (counterclockwise
    in the xy-plane) and the arc-length weights of the closed trace."""
    spl, N = dg.trace_spline(pts)
    _, _, _, _, cen = dg.deformation(pts)
    ang = np.arctan2(pts[:, 1] - cen[1], pts[:, 0] - cen[0])
    d = spl(np.arange(N, dtype=float), 1)
    rel = pts[:, :2] - cen
    sgn = np.sign(np.mean(rel[:, 0] * d[:, 1] - rel[:, 1] * d[:, 0]))  # make tangents counterclockwise
    tang = np.zeros((N, 3))
    tang[:, :2] = sgn * d / np.linalg.norm(d, axis=1)[:, None]
    ss = np.linspace(0, N, 8 * N + 1)
    seg = np.linalg.norm(np.diff(spl(ss), axis=0), axis=1)
    dl = np.add.reduceat(seg, np.arange(0, 8 * N, 8))  # arc length from point j to j + 1
    return ang, tang, dl, cen


def real_harmonics(l_max: int, d: np.ndarray, l_min: int = 0) -> np.ndarray:
    """The real orthonormal spherical harmonics of degree l_min..l_max in the directions of the vectors d
    (n, 3), any length: an (n, (l_max + 1)^2 - l_min^2) matrix, columns ordered by l and m = -l..l within
    each (m < 0 the sine, m > 0 the cosine harmonics, times sqrt 2; the Condon-Shortley phase, as SciPy's
    sph_harm_y). By the standard three-term recurrence of the fully normalised associated Legendre
    functions in l at fixed m (stable; SciPy's per-(l, m) calls took minutes at l_max = 115 on 40962
    points, sph_harm_y_all two minutes and 17 GB; this a few seconds): Q_m^m = -((2m + 1) / 2m)^(1/2)
    sin(theta) Q_(m-1)^(m-1), Q_(m+1)^m = (2m + 3)^(1/2) cos(theta) Q_m^m, Q_l^m = a (cos(theta) Q_(l-1)^m
    - b Q_(l-2)^m) with a = ((4l^2 - 1) / (l^2 - m^2))^(1/2), b = (((l - 1)^2 - m^2) / (4 (l - 1)^2 - 1))^(1/2)."""
    d = np.asarray(d, np.float64)
    out = np.empty((len(d), (l_max + 1) ** 2 - l_min * l_min), order="F")  # columns written whole
    # NumPy's array operations release the GIL: blocks of rows on every core, on the project's shared pool
    # (warpcapsule/threads.py; 40962 x 13456 in 5.8 s on two cores against 11.6 s on one, measured here)
    from . import threads

    pool = threads.pool_for(0, None)
    n_blocks = 1 if pool is None else max(1, min(pool.n, len(d) // 4096))
    edges = np.linspace(0, len(d), n_blocks + 1).astype(int)
    if n_blocks == 1:
        _harmonic_rows(l_max, l_min, d, out)
    else:
        pool.map(lambda k: _harmonic_rows(l_max, l_min, d[edges[k]:edges[k + 1]], out[edges[k]:edges[k + 1]]),
                 range(n_blocks))
    return out


def _harmonic_rows(l_max: int, l_min: int, d: np.ndarray, out: np.ndarray):
    rho = np.linalg.norm(d, axis=1)
    ct = np.clip(d[:, 2] / rho, -1.0, 1.0)
    st = np.sqrt(np.maximum(0.0, 1.0 - ct * ct))
    phi = np.arctan2(d[:, 1], d[:, 0])

    def put(l, m, col):
        if l >= l_min:
            out[:, l * l + l + m - l_min * l_min] = col

    qmm = np.full(len(d), math.sqrt(1.0 / (4.0 * math.pi)))
    for m in range(l_max + 1):
        if m > 0:
            qmm = -math.sqrt((2.0 * m + 1.0) / (2.0 * m)) * st * qmm
        if m == 0:
            trig = [(0, 1.0)]
        else:
            trig = [(m, math.sqrt(2.0) * np.cos(m * phi)), (-m, math.sqrt(2.0) * np.sin(m * phi))]
        q2, q1 = None, qmm
        for l in range(m, l_max + 1):
            if l == m + 1:
                q2, q1 = q1, math.sqrt(2.0 * m + 3.0) * ct * q1
            elif l > m + 1:
                a = math.sqrt((4.0 * l * l - 1.0) / (l * l - m * m))
                b = math.sqrt(((l - 1.0) ** 2 - m * m) / (4.0 * (l - 1.0) ** 2 - 1.0))
                q2, q1 = q1, a * (ct * q1 - b * q2)
            for mm, t in trig:
                put(l, mm, q1 * t)


def shape_spectrum(x: np.ndarray, tris: np.ndarray, weight: np.ndarray | None = None, l_max: int | None = None,
                   solver: str = "auto"):
    """The shape's power per spherical-harmonic degree: the radial function r(omega) of the closed surface
    (nodes x, triangles tris with their quadrature weights: the mesh's tri_weight, default 1) about its area
    centroid, fitted by area-weighted least squares with the real
    harmonics of degree <= l_max (default: the largest with (l_max + 1)^2 <= n / 3, which the nodes can
    carry), P_l = sum_m c_lm^2 / (4 pi R^2) with R the mean radius (so a sphere of radius R + eps Y_lm
    gives eps^2 / (4 pi R^2) at l). A smooth deformation fills the low degrees (an ellipsoid the even
    ones, falling geometrically with the deformation); a wrinkle of wavelength w fills the degrees about
    l (l + 1) = (2 pi R / w)^2, and grid-scale roughness the last few below l_max. Needs a star-shaped
    surface about its centroid. Returns (l, P_l, R).

    The normal equations: with area weights on a near-sphere the harmonics are nearly orthonormal (the Gram
    matrix is near 4 pi R^2 I, its condition number near 1), so `solver = "cholesky"` (the Gram matrix and its Cholesky
    factor) is as accurate as an SVD, and `"cg"` (SciPy's conjugate gradients on the same equations,
    Jacobi-preconditioned, two products with the harmonics per iteration, to a relative residual of
    1e-14) reaches the same coefficients without forming the Gram matrix: 7e12 flops at s = 6 (40962
    nodes, 13456 harmonics) against about 2e10. "auto": Cholesky up to 4000 harmonics (s = 5: 3364),
    conjugate gradients above. Near a sphere CG converges in tens of iterations; on a strongly deformed
    shape (D above about 0.5) the area-weighted Gram matrix is ill-conditioned and a CG solve that misses
    1e-12 falls back to Cholesky, with a warning."""
    if solver not in ("auto", "cholesky", "cg"):
        raise ValueError(f"shape_spectrum: solver = {solver!r}; allowed: 'auto', 'cholesky', 'cg'")
    x = np.asarray(x, np.float64)
    w = dg.node_areas(x, tris, np.ones(len(tris)) if weight is None else weight)
    c = (w[:, None] * x).sum(0) / w.sum()
    d = x - c
    r = np.linalg.norm(d, axis=1)
    if l_max is None:
        l_max = int(math.floor(math.sqrt(len(x) / 3.0))) - 1
    A = real_harmonics(l_max, d)
    rhs = A.T @ (w * r)

    def cholesky():
        from scipy.linalg import cho_factor, cho_solve

        return cho_solve(cho_factor((A * w[:, None]).T @ A), rhs)

    if solver == "cholesky" or (solver == "auto" and A.shape[1] <= 4000):
        coef = cholesky()
    else:
        from scipy.sparse.linalg import LinearOperator, cg

        nc = A.shape[1]
        diag = np.einsum("ij,ij,i->j", A, A, w)
        M = LinearOperator((nc, nc), matvec=lambda v: A.T @ (w * (A @ v)), dtype=np.float64)
        coef, info = cg(M, rhs, x0=rhs / diag, rtol=1e-14, atol=0.0, maxiter=200,
                        M=LinearOperator((nc, nc), matvec=lambda v: v / diag, dtype=np.float64))
        res = np.linalg.norm(M @ coef - rhs) / np.linalg.norm(rhs)
        if info != 0 or not res < 1e-12:
            # far from a sphere the area weights are not the directions' solid angles and the Gram matrix's
            # condition number grows (a review measured 8e4 at D = 0.41, 1.7e7 at D = 0.53 on s = 4, where 200
            # iterations stop at 2e-5): the dense factorisation then, slower but exact
            import logging

            logging.getLogger("warpcapsule").warning(
                "shape_spectrum: conjugate gradients reached %.1e (info %d) on %d harmonics; solving the normal "
                "equations by Cholesky instead (a strongly deformed shape)", res, info, nc)
            coef = cholesky()
    R = coef[0] / math.sqrt(4.0 * math.pi)
    ls = np.arange(l_max + 1)
    P = np.array([np.sum(coef[l * l:(l + 1) ** 2] ** 2) for l in ls]) / (4.0 * math.pi * R * R)
    return ls, P, R


class TriangleTensions:
    """Cauchy tensions (2.10), normals and principal stretches of the triangles the energy forces sum
    their energy over (EnergyForces.energy: the refined grid's with numerics.membrane_refine), on the
    device; nodal area averages on the host."""

    def __init__(self, sim):
        m = sim.model
        self.model = m
        self.forces = sim.velocity.forces
        e = self.energy = self.forces.energy
        nt = e.tris.shape[0]
        T = m.types
        self.k = membrane.build(m.scalar)
        self.T = m.zeros(T.mat33, nt)
        self.n = m.zeros(T.vec3, nt)
        self.st = m.zeros(T.vec2, nt)

    def triangles(self, sim):
        """(T (nt,3,3), stretches (nt,2), weighted current areas (nt,), positions) at the last evaluation."""
        e, A = self.energy, self.model.arrays
        xw = self.forces.positions(sim.state.x)
        membrane.launch_triangle_tensions(self.k, xw, e.tris, e.tri_ref, e.tri_capsule, A["cap_law"], A["cap_p"],
                                          self.T, self.n, self.st)
        xf = xw.numpy().astype(np.float64)
        S = e.tri_weight * triangle_areas(xf, e.tris_host)
        return self.T.numpy().astype(np.float64), self.st.numpy().astype(np.float64), S, xf

    def nodal(self, sim):
        """Area-averaged T, normal and stretches at the (coarse) nodes."""
        Tt, st, S, xf = self.triangles(sim)
        e = self.energy
        n_acc = np.zeros((e.n_nodes, 3, 3))
        s_acc = np.zeros((e.n_nodes, 2))
        a_acc = np.zeros(e.n_nodes)
        for k in range(3):
            np.add.at(n_acc, e.tris_host[:, k], S[:, None, None] * Tt)
            np.add.at(s_acc, e.tris_host[:, k], S[:, None] * st)
            np.add.at(a_acc, e.tris_host[:, k], S)
        sel = e.coarse_to_fine
        return n_acc[sel] / a_acc[sel, None, None], s_acc[sel] / a_acc[sel, None]


class MembraneFields:
    name = "fields"

    def __init__(self, sim):
        self.tri = TriangleTensions(sim) if hasattr(sim.velocity.forces, "energy") else None

    def scheme_tensions(self, sim, x):
        """Nodal tensions, normals and stretches of the scheme that moves the capsule at the frame's
        velocity evaluation: the seed forces' own central-difference outputs, or the energy triangles'
        averaged to the nodes (normals: area-weighted)."""
        if self.tri is None:
            o = sim.velocity.forces.outputs
            return tuple(o[k].numpy().astype(np.float64) for k in ("node_T", "node_n", "node_stretch"))
        Tn, stn = self.tri.nodal(sim)
        return Tn, node_normals(x, sim.model.mesh.triangles), stn

    def __call__(self, sim, x, u, diag):
        Tn, nn, st = self.scheme_tensions(sim, x)
        w, v = np.linalg.eigh(Tn)  # ascending; the normal direction carries the zero eigenvalue
        # the two tangential eigenpairs: drop the one whose vector is closest to the normal
        normalness = np.abs(np.einsum("nij,ni->nj", v, nn))
        keep = np.argsort(normalness, axis=1)[:, :2]
        wt = np.take_along_axis(w, keep, axis=1)
        order = np.argsort(-wt, axis=1)
        wt = np.take_along_axis(wt, order, axis=1)
        vmax = v[np.arange(len(v)), :, np.take_along_axis(keep, order, axis=1)[:, 0]]
        J = st[:, 0] * st[:, 1]
        arrays = {"T_max": wt[:, 0], "T_min": wt[:, 1], "T_max_dir": vmax, "stretch": st, "thickness": 1.0 / J}
        bend = getattr(sim.velocity.forces, "bending", None)
        if bend is not None:  # membrane.bending > 0: the curvature and the isotropic bending moment per node
            bf = bend.node_fields(sim.model.vectors(x))
            arrays.update(curvature=bf["H2"], bending_moment=bf["moment"])
        mesh = sim.model.mesh
        scal = {"T_max": np.zeros(mesh.n_capsules), "thickness_min": np.zeros(mesh.n_capsules)}
        for c in range(mesh.n_capsules):
            interp, pts = trace_interpolation(x, mesh, c, diag["centroid"][c, 2])
            ang, tang, dl, _ = trace_geometry(pts)
            Tt = interp(Tn)
            ut = np.einsum("nd,nd->n", interp(u), tang)
            sfx = "" if mesh.n_capsules == 1 else f"_{c}"
            arrays.update({
                f"trace_xy{sfx}": pts[:, :2], f"trace_angle{sfx}": ang, f"trace_ut{sfx}": ut,
                f"trace_T1{sfx}": np.einsum("nd,nde,ne->n", tang, Tt, tang), f"trace_T2{sfx}": Tt[:, 2, 2],
                f"trace_thickness{sfx}": 1.0 / interp(J),
            })
            n0, n1 = mesh.capsule_node_start[c], mesh.capsule_node_start[c + 1]
            scal["T_max"][c] = wt[n0:n1, 0].max()
            scal["thickness_min"][c] = (1.0 / J[n0:n1]).min()
        return scal, arrays


class ParticleStress:
    name = "stresslet"

    def __init__(self, sim):
        m = self.model = sim.model
        self.vel = sim.velocity
        if hasattr(self.vel.forces, "energy"):  # forces from a discrete energy (its triangles' tensions)
            self.tri = TriangleTensions(sim)
            # the sources' capsule: that of the edge's first node
            self.src_capsule = m.mesh.node_capsule[m.mesh.edges[:, 0]]

    def tensors(self, sim, x):
        """(Sigma_A, Sigma_B) per capsule, (n_caps, 3, 3), from the last velocity evaluation at x."""
        m = self.model
        nc = m.mesh.n_capsules
        SA = np.zeros((nc, 3, 3))
        SB = np.zeros((nc, 3, 3))
        far, forces = self.vel.far, self.vel.forces
        if hasattr(forces, "energy"):
            ns = far.n_src
            q = far.outputs["src_q"].numpy()[:ns].astype(np.float64)
            xs = far.outputs["src_x"].numpy()[:ns].astype(np.float64)
            C = dg.centroids(x, m.mesh.triangles, m.mesh.tri_weight, m.mesh.capsule_tri_start)
            # about each capsule's centroid: the same when its net force is zero (always, but for the
            # optional repulsion between capsules, whose forces would make the moment origin-dependent)
            np.add.at(SA, self.src_capsule, np.einsum("si,sj->sij", q, xs - C[self.src_capsule]))
            Tt, _, S, _ = self.tri.triangles(sim)
            np.add.at(SB, self.tri.energy.tri_capsule_host, S[:, None, None] * Tt)
        else:
            ef = forces.outputs["elem_f"].numpy().astype(np.float64)
            ea = forces.outputs["elem_area"].numpy().astype(np.float64)
            el = m.mesh.elements
            cen = np.array([x[[v for v in e if v >= 0]].mean(axis=0) for e in el])
            ecap = m.mesh.node_capsule[el[:, 0]]
            np.add.at(SA, ecap, (ea[:, None, None]) * np.einsum("ei,ej->eij", ef, cen))
            Tn = forces.outputs["node_T"].numpy().astype(np.float64)  # the seed forces' own, at x
            tris = m.mesh.triangles
            An = dg.node_areas(x, tris, m.mesh.tri_weight)
            np.add.at(SB, m.mesh.node_capsule, An[:, None, None] * Tn)
        return SA, SB

    def viscosity_ratio_term(self, u) -> np.ndarray:
        """(lambda - 1) mu int (u n + n u) dS per capsule (n_caps, 3, 3): the particle stress of the inner
        fluid's viscosity (zero at lambda = 1; a very viscous drop at rest tends to the rigid sphere's
        (20/3) pi mu a^3 E through it). Node quadrature: the double layer's own lumped areas and
        area-weighted normals (GMRESSolve.area, .normal, from the evaluation at x that the frame ran)."""
        m = self.model
        lam = m.scene.flow.viscosity_ratio
        nc = m.mesh.n_capsules
        if lam == 1.0:
            return np.zeros((nc, 3, 3))
        A = self.vel.area.numpy().astype(np.float64)
        n = self.vel.normal.numpy().astype(np.float64)
        un = np.einsum("i,ia,ib->iab", A, u, n)
        out = np.zeros((nc, 3, 3))
        np.add.at(out, m.mesh.node_capsule, un + un.transpose(0, 2, 1))
        return (lam - 1.0) * out

    def __call__(self, sim, x, u, diag):
        SA, SB = self.tensors(sim, x)
        extra = self.viscosity_ratio_term(u)
        SA, SB = SA + extra, SB + extra
        nc = SA.shape[0]
        out = {k: np.zeros(nc) for k in ("Sxy", "N1", "N2", "stresslet_asym", "stresslet_AB", "intrinsic_viscosity")}
        for c in range(nc):
            S = 0.5 * (SA[c] + SA[c].T)
            S = S - np.trace(S) / 3.0 * np.eye(3)
            nrm = max(np.linalg.norm(SB[c]), 1e-300)
            out["Sxy"][c] = S[0, 1] / SIGMA_S
            out["N1"][c] = (S[0, 0] - S[1, 1]) / SIGMA_S
            out["N2"][c] = (S[1, 1] - S[2, 2]) / SIGMA_S
            out["stresslet_asym"][c] = np.linalg.norm(SA[c] - SA[c].T) / max(np.linalg.norm(SA[c]), 1e-300)
            out["stresslet_AB"][c] = np.linalg.norm(SA[c] - SB[c]) / nrm
            out["intrinsic_viscosity"][c] = 2.5 * out["Sxy"][c]
        if nc > 1:  # the particle stress of the set: the stresslets add
            for k in ("Sxy", "N1", "N2"):
                out[f"{k}_set"] = np.float64(out[k].sum())
        dom = sim.model.scene.domain
        if dom.type == "periodic":  # the bulk stress of the box: Sigma^p = (1/V_box) sum_c int x Delta f dS
            V = float(np.prod(dom.box))
            m = sim.model.mesh
            vols = dg.volume_area(x, m.triangles, m.tri_weight, m.capsule_tri_start)[0]
            out["phi"] = np.float64(np.sum(vols) / V)
            out["eta_r"] = np.float64(1.0 + SIGMA_S * out["Sxy"].sum() / V)
            out["N1_bulk"] = np.float64(SIGMA_S * out["N1"].sum() / V)
            out["N2_bulk"] = np.float64(SIGMA_S * out["N2"].sum() / V)
        return out, {"stresslet": SA, "stresslet_tension": SB}


class TankTreading:
    name = "tank_treading"

    def __init__(self, sim):
        mesh = sim.model.mesh
        self.rings = []
        for c, g in enumerate(mesh.grids):
            self.rings.append(MESHES.get(g.family).markers(mesh, c))  # nodes near the mid-plane

    def __call__(self, sim, x, u, diag):
        mesh = sim.model.mesh
        nc = mesh.n_capsules
        out = {"T_prime": np.zeros(nc), "u_t_mean": np.zeros(nc)}
        arrays = {}
        for c in range(nc):
            interp, pts = trace_interpolation(x, mesh, c, diag["centroid"][c, 2])
            ang, tang, dl, cen = trace_geometry(pts)
            ut = np.einsum("nd,nd->n", interp(u), tang)
            # clockwise tank-treading in simple shear: u_t < 0 around the counterclockwise trace
            speed = -0.5 * (ut + np.roll(ut, -1))
            period = np.sum(dl / speed) if np.all(speed > 0) else np.nan
            out["T_prime"][c] = period / (4.0 * np.pi)
            out["u_t_mean"][c] = np.sum(dl * speed) / np.sum(dl)
            r = self.rings[c]
            sfx = "" if nc == 1 else f"_{c}"
            arrays[f"marker_angle{sfx}"] = np.arctan2(x[r, 1] - cen[1], x[r, 0] - cen[0])
        return out, arrays


ANALYSES = {"fields": MembraneFields, "stresslet": ParticleStress, "tank_treading": TankTreading}


def analyses_for(sim):
    """The analyses the scene's [output] section asks for, built once."""
    out = sim.scene.output
    return [cls(sim) for key, cls in ANALYSES.items() if getattr(out, key)]


def marker_period(t: np.ndarray, angles: np.ndarray, window: float | None = None) -> float:
    """Reduced period T' = k T / (4 pi) from the unwrapped marker angles (frames x markers): the mean
    angular speed over the last `window` of time (default: the last half)."""
    t = np.asarray(t)
    a = np.unwrap(np.asarray(angles), axis=0)
    window = 0.5 * (t[-1] - t[0]) if window is None else window
    sel = t >= t[-1] - window
    rate = np.array([np.polyfit(t[sel], a[sel, j], 1)[0] for j in range(a.shape[1])])
    omega = np.abs(rate).mean()
    return float(2.0 * np.pi / omega / (4.0 * np.pi))
