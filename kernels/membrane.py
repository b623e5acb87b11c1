"""Membrane kinematics and tensions (seed §2.1, §3).

Seed scheme, per node (eqs. 2.5-2.10):
  tangents by central differences on the (xi, eta) grid, x_xi = (x_{j+1} - x_{j-1}) / 2, x_eta alike;
  the relative deformation gradient A from  A.X_xi = x_xi,  A.X_eta = x_eta,  A.N = 0  (2.5)-(2.6),
  i.e. A = [x_xi x_eta 0] [X_xi X_eta N]^-1; Lambda^2 = A A^T (2.7); invariants (2.8)-(2.9);
  T = (1 / l1 l2) [dW/dA1 (I - n n) + dW/dA2 Lambda^2] (2.10).
  At the poles (no central difference) T is extrapolated from the ring means, seed §3, "quadratic
  extrapolation using the mean values of the tension at the two previous eta grid lines": with
  T(eta) = a + b eta^2 (even about the pole), T_pole = (4 <T>_1 - <T>_2) / 3, projected on the pole's
  tangent plane.

Energy-consistent scheme, per triangle (constant strain): with reference edges E1, E2 and current
edges e1, e2, the Gram matrices G0_ij = E_i.E_j and g_ij = e_i.e_j give C = G0^-1 g, so that
  l1^2 + l2^2 = tr C,  (l1 l2)^2 = det g / det G0,  A1 = ln(l1 l2),  A2 = (tr C - 2) / 2,
the discrete energy E = sum_t w_t S0_t W(A1, A2) and the nodal forces F = -dE/dx exactly:
  dA1/de_i = g^ij e_j (the dual basis),  dA2/de_i = (G0^-1)_ij e_j.
Per-triangle Cauchy tensions for reports: Lambda^2 = (G0^-1)_ij e_i e_j, T as in (2.10).

Refined membrane energy (numerics.membrane_refine = 1): the energy is summed over the triangles of a
finer grid whose nodes are a fixed linear interpolation x_f = S x of the nodes (warpcapsule/grid.py,
`refinement`), so F = -S^T dE_f/dx_f is still the exact gradient of a discrete energy (symmetric
stiffness, rigid motions its only null modes) while the constant-strain error drops about 4-fold.
"""


import functools
from types import SimpleNamespace

import warp as wp

from . import common


@functools.cache
def build(scalar):
    C = common.build(scalar)
    T = C.types
    vec2, vec3, vec4, mat33 = T.vec2, T.vec3, T.vec4, T.mat33
    zero, half, one, two = scalar(0.0), scalar(0.5), scalar(1.0), scalar(2.0)
    law_dW, law_W = C.law_dW, C.law_W

    @wp.func
    def tension_from_L2(L2: mat33, n: vec3, law: int, p: vec4):
        """T (2.10) and (l1, l2) from Lambda^2 and the unit normal."""
        tr = wp.trace(L2)
        tr4 = wp.trace(L2 * L2)
        J2 = half * (tr * tr - tr4)
        J = wp.sqrt(J2)
        A1 = half * wp.log(J2)
        A2 = half * (tr - two)
        dW = law_dW(law, p, A1, A2)
        P = wp.identity(n=3, dtype=scalar) - wp.outer(n, n)
        Tn = (P * dW[0] + L2 * dW[1]) / J
        disc = wp.max(scalar(0.25) * tr * tr - J2, zero)
        l1s = half * tr + wp.sqrt(disc)
        l2s = J2 / l1s
        return Tn, vec2(wp.sqrt(l1s), wp.sqrt(l2s))

    @wp.func
    def gram(e1: vec3, e2: vec3, r: vec4):
        """(g11, g12, g22, tr C) of a triangle's current edges e1, e2 against its reference r = tri_ref
        (G0^-1 entries): C = G0^-1 g, so tr C = l1^2 + l2^2."""
        g11 = wp.dot(e1, e1)
        g12 = wp.dot(e1, e2)
        g22 = wp.dot(e2, e2)
        return vec4(g11, g12, g22, r[0] * g11 + two * r[1] * g12 + r[2] * g22)

    @wp.kernel(module="unique")
    def node_tensions_seed(
        x: wp.array(dtype=vec3),
        minv: wp.array(dtype=mat33),
        xi_p: wp.array(dtype=int),
        xi_m: wp.array(dtype=int),
        eta_p: wp.array(dtype=int),
        eta_m: wp.array(dtype=int),
        node_capsule: wp.array(dtype=int),
        cap_law: wp.array(dtype=int),
        cap_p: wp.array(dtype=vec4),
        T_out: wp.array(dtype=mat33),
        n_out: wp.array(dtype=vec3),
        stretch_out: wp.array(dtype=vec2),
    ):
        i = wp.tid()
        if xi_p[i] < 0:
            return
        x_xi = (x[xi_p[i]] - x[xi_m[i]]) * half
        x_eta = (x[eta_p[i]] - x[eta_m[i]]) * half
        n = wp.normalize(wp.cross(x_eta, x_xi))
        A = wp.matrix_from_cols(x_xi, x_eta, vec3(zero, zero, zero)) * minv[i]
        L2 = A * wp.transpose(A)
        c = node_capsule[i]
        Tn, st = tension_from_L2(L2, n, cap_law[c], cap_p[c])
        T_out[i] = Tn
        n_out[i] = n
        stretch_out[i] = st

    @wp.kernel(module="unique")
    def pole_tensions_seed(
        x: wp.array(dtype=vec3),
        pole: wp.array(dtype=int),  # (2 n_caps,) pole node
        ring1: wp.array(dtype=int),  # first node of the ring next to the pole
        ring2: wp.array(dtype=int),  # first node of the ring after it (-1 if none)
        ring_n: wp.array(dtype=int),  # N
        sign: wp.array(dtype=int),  # +1 north (ring order counterclockwise about n), -1 south
        T_out: wp.array(dtype=mat33),
        n_out: wp.array(dtype=vec3),
        stretch_out: wp.array(dtype=vec2),
    ):
        k = wp.tid()
        p = pole[k]
        N = ring_n[k]
        r1 = ring1[k]
        r2 = ring2[k]
        xp = x[p]
        nsum = vec3(zero, zero, zero)
        T1 = mat33()
        T2 = mat33()
        s1 = vec2(zero, zero)
        s2 = vec2(zero, zero)
        for j in range(N):
            jn = (j + 1) % N
            nsum += wp.cross(x[r1 + j] - xp, x[r1 + jn] - xp)
            T1 += T_out[r1 + j]
            s1 += stretch_out[r1 + j]
            if r2 >= 0:
                T2 += T_out[r2 + j]
                s2 += stretch_out[r2 + j]
        n = wp.normalize(nsum) * wp.where(sign[k] > 0, one, -one)
        inv = one / scalar(N)
        Tp = T1 * inv
        sp = s1 * inv
        if r2 >= 0:
            Tp = (T1 * scalar(4.0) - T2) * (inv / scalar(3.0))
            sp = (s1 * scalar(4.0) - s2) * (inv / scalar(3.0))
        P = wp.identity(n=3, dtype=scalar) - wp.outer(n, n)
        T_out[p] = P * Tp * P
        n_out[p] = n
        stretch_out[p] = sp

    @wp.kernel(module="unique")
    def triangle_forces(
        x: wp.array(dtype=vec3),
        tris: wp.array2d(dtype=int),
        tri_ref: wp.array(dtype=vec4),  # (G0inv_11, G0inv_12, G0inv_22, w_t S0_t)
        tri_det0: wp.array(dtype=scalar),  # det G0
        tri_capsule: wp.array(dtype=int),
        cap_law: wp.array(dtype=int),
        cap_p: wp.array(dtype=vec4),
        tri_force: wp.array(dtype=vec3),  # (3 n_tri,) force on corner k of triangle t at 3 t + k
        tri_energy: wp.array(dtype=scalar),
    ):
        t = wp.tid()
        xa = x[tris[t, 0]]
        e1 = x[tris[t, 1]] - xa
        e2 = x[tris[t, 2]] - xa
        r = tri_ref[t]
        gm = gram(e1, e2, r)
        g11, g12, g22, trC = gm[0], gm[1], gm[2], gm[3]
        detg = g11 * g22 - g12 * g12
        A1 = half * wp.log(detg / tri_det0[t])
        A2 = half * (trC - two)
        c = tri_capsule[t]
        dW = law_dW(cap_law[c], cap_p[c], A1, A2)
        # dual basis e^1, e^2
        d1 = (e1 * g22 - e2 * g12) / detg
        d2 = (e2 * g11 - e1 * g12) / detg
        Fb = -(d1 * dW[0] + (e1 * r[0] + e2 * r[1]) * dW[1]) * r[3]
        Fc = -(d2 * dW[0] + (e1 * r[1] + e2 * r[2]) * dW[1]) * r[3]
        tri_force[3 * t + 0] = -(Fb + Fc)
        tri_force[3 * t + 1] = Fb
        tri_force[3 * t + 2] = Fc
        tri_energy[t] = law_W(cap_law[c], cap_p[c], A1, A2) * r[3]

    @wp.kernel(module="unique")
    def gather_node_forces(
        tri_force: wp.array(dtype=vec3),
        node_tri_start: wp.array(dtype=int),
        node_tri: wp.array(dtype=int),
        F: wp.array(dtype=vec3),
    ):
        i = wp.tid()
        s = vec3(zero, zero, zero)
        for k in range(node_tri_start[i], node_tri_start[i + 1]):
            s += tri_force[node_tri[k]]
        F[i] = s

    @wp.kernel(module="unique")
    def triangle_tensions(
        x: wp.array(dtype=vec3),
        tris: wp.array2d(dtype=int),
        tri_ref: wp.array(dtype=vec4),
        tri_capsule: wp.array(dtype=int),
        cap_law: wp.array(dtype=int),
        cap_p: wp.array(dtype=vec4),
        T_out: wp.array(dtype=mat33),
        n_out: wp.array(dtype=vec3),
        stretch_out: wp.array(dtype=vec2),
    ):
        t = wp.tid()
        xa = x[tris[t, 0]]
        e1 = x[tris[t, 1]] - xa
        e2 = x[tris[t, 2]] - xa
        r = tri_ref[t]
        L2 = (wp.outer(e1, e1) * r[0] + (wp.outer(e1, e2) + wp.outer(e2, e1)) * r[1] + wp.outer(e2, e2) * r[2])
        n = wp.normalize(wp.cross(e1, e2))
        c = tri_capsule[t]
        Tn, st = tension_from_L2(L2, n, cap_law[c], cap_p[c])
        T_out[t] = Tn
        n_out[t] = n
        stretch_out[t] = st

    @wp.kernel(module="unique")
    def triangle_min_tension(
        x: wp.array(dtype=vec3),
        tris: wp.array2d(dtype=int),
        tri_ref: wp.array(dtype=vec4),
        tri_det0: wp.array(dtype=scalar),
        tri_capsule: wp.array(dtype=int),
        cap_law: wp.array(dtype=int),
        cap_p: wp.array(dtype=vec4),
        t_min: wp.array(dtype=scalar),
        area: wp.array(dtype=scalar),
    ):
        """The smaller principal tension (2.10) of each triangle, (dW/dA1 + dW/dA2 l^2) / (l1 l2) at the
        smaller stretch (at the larger one if dW/dA2 < 0), and its weighted current area."""
        t = wp.tid()
        xa = x[tris[t, 0]]
        e1 = x[tris[t, 1]] - xa
        e2 = x[tris[t, 2]] - xa
        r = tri_ref[t]
        gm = gram(e1, e2, r)
        trC = gm[3]
        J2 = (gm[0] * gm[2] - gm[1] * gm[1]) / tri_det0[t]
        c = tri_capsule[t]
        dW = law_dW(cap_law[c], cap_p[c], half * wp.log(J2), half * (trC - two))
        disc = wp.sqrt(wp.max(trC * trC - scalar(4.0) * J2, zero))
        J = wp.sqrt(J2)
        ta = (dW[0] + dW[1] * half * (trC + disc)) / J
        tb = (dW[0] + dW[1] * half * (trC - disc)) / J
        t_min[t] = wp.min(ta, tb)
        area[t] = r[3] * J  # w S0 (l1 l2)

    @wp.kernel(module="unique")
    def sparse_apply(
        v: wp.array(dtype=vec3),
        start: wp.array(dtype=int),
        idx: wp.array(dtype=int),
        w: wp.array(dtype=scalar),
        out: wp.array(dtype=vec3),
    ):
        """out_i = sum_k w_k v[idx_k] over row i of a CSR map (x_f = S x, or F = S^T F_f)."""
        i = wp.tid()
        acc = vec3(zero, zero, zero)
        for k in range(start[i], start[i + 1]):
            acc += v[idx[k]] * w[k]
        out[i] = acc

    return SimpleNamespace(
        sparse_apply=sparse_apply,
        node_tensions_seed=node_tensions_seed,
        pole_tensions_seed=pole_tensions_seed,
        triangle_forces=triangle_forces,
        gather_node_forces=gather_node_forces,
        triangle_tensions=triangle_tensions,
        triangle_min_tension=triangle_min_tension,
        tension_from_L2=tension_from_L2,
    )


# ---------------------------------------------------------------------------------------------
# thin launch wrappers: arguments are Warp arrays held by the caller (allocated once)


def launch_node_tensions_seed(k, x, minv, xi_p, xi_m, eta_p, eta_m, node_capsule, cap_law, cap_p, T, n, stretch):
    wp.launch(k.node_tensions_seed, dim=x.shape[0], device=x.device,
              inputs=[x, minv, xi_p, xi_m, eta_p, eta_m, node_capsule, cap_law, cap_p], outputs=[T, n, stretch])


def launch_pole_tensions_seed(k, x, pole, ring1, ring2, ring_n, sign, T, n, stretch):
    wp.launch(k.pole_tensions_seed, dim=pole.shape[0], device=x.device,
              inputs=[x, pole, ring1, ring2, ring_n, sign], outputs=[T, n, stretch])


def launch_triangle_forces(k, x, tris, tri_ref, tri_det0, tri_capsule, cap_law, cap_p, tri_force, tri_energy):
    wp.launch(k.triangle_forces, dim=tris.shape[0], device=x.device,
              inputs=[x, tris, tri_ref, tri_det0, tri_capsule, cap_law, cap_p], outputs=[tri_force, tri_energy])


def launch_gather_node_forces(k, tri_force, node_tri_start, node_tri, F):
    wp.launch(k.gather_node_forces, dim=F.shape[0], device=F.device,
              inputs=[tri_force, node_tri_start, node_tri], outputs=[F])


def launch_triangle_tensions(k, x, tris, tri_ref, tri_capsule, cap_law, cap_p, T, n, stretch):
    wp.launch(k.triangle_tensions, dim=tris.shape[0], device=x.device,
              inputs=[x, tris, tri_ref, tri_capsule, cap_law, cap_p], outputs=[T, n, stretch])


def launch_triangle_min_tension(k, x, tris, tri_ref, tri_det0, tri_capsule, cap_law, cap_p, t_min, area):
    wp.launch(k.triangle_min_tension, dim=tris.shape[0], device=x.device,
              inputs=[x, tris, tri_ref, tri_det0, tri_capsule, cap_law, cap_p], outputs=[t_min, area])


def launch_sparse_apply(k, v, start, idx, w, out):
    wp.launch(k.sparse_apply, dim=out.shape[0], device=out.device, inputs=[v, start, idx, w], outputs=[out])
