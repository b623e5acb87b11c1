"""Traction jumps (seed eqs. 2.3, 3.3) and the load density of the energy-consistent scheme.

With n pointing into the ambient fluid, the force balance on a membrane patch D bounded by C,
  int_D Delta f dS = - oint_C T . b dl,   b = t x n  (t counterclockwise about n: b is the outward
conormal), gives Delta f = -div_s T (eq. 2.4 as printed lost the sign). An isotropic tension gamma on a
sphere of radius a gives Delta f = (2 gamma / a) n.

Seed scheme (3.3): per element, <Delta f>_e = -(1/S_e) sum_edges (L/2) (T_a + T_b) . b, the one-step
trapezoidal rule on each edge, with b = t x n_edge and n_edge the normalised mean of the two nodal
normals (so an edge's two elements see opposite b, and the net force vanishes to round-off). S_e is the
element area: (S_1 + S_2 + S_3 + S_4) / 2 over the two splittings of a quadrilateral (eq. 3.4).

Energy-consistent scheme: F_i = -dE/dx_i is the elastic force on node i; the membrane is massless, so
the fluid's traction jump balances it weakly, int psi_i Delta f dS = -F_i (the discrete form of
Delta f = -div_s T), lumped: Delta f_i = -F_i / A_i with A_i = int psi_i dS. The basis
psi is linear on each triangle except next to a pole, where the pole owns the quarter S_t / 4 of each
fan triangle cut off by the midpoints of its two spokes (the vertex-centred dual cell of the pole) and
each ring node 3 S_t / 8: psi_pole = 3/4 phi_pole, psi_ring = phi_ring + 1/8 phi_pole. With these
areas an isotropic tension gives f = 2 gamma / a at the pole too (the barycentric 1/3 gives 1.5).

Consistent load (numerics.load = "consistent"): instead of lumping, solve the Galerkin system
M Delta f = -F with the mass matrix M_ij = int psi_i psi_j dS exactly (so that the load's force and
torque, int Delta f dS and int x x Delta f dS, equal -sum F_i = 0 and -sum x_i x F_i = 0 to round-off).
Chebyshev iteration preconditioned by the lumped areas D: the spectrum of D^-1 M lies in [1/6, 1]
(element by element: [1/4, 1] for linear triangles, [1/6, 1] for the pole fan's psi), so fixed
coefficients need no inner products (no host round trips); 40 iterations reduce the error by 1e-15.
"""


import functools
from types import SimpleNamespace

import warp as wp

from . import common


@functools.cache
def build(scalar):
    T = common.types(scalar)
    vec3, mat33 = T.vec3, T.mat33
    zero, half, one = scalar(0.0), scalar(0.5), scalar(1.0)
    m_diag, m_off = scalar(2.0 / 12.0), scalar(1.0 / 12.0)  # P1 mass pattern / S (typed here, not in a kernel)

    @wp.func
    def tri_area(x: wp.array(dtype=vec3), a: int, b: int, c: int):
        return half * wp.length(wp.cross(x[b] - x[a], x[c] - x[a]))

    @wp.kernel(module="unique")
    def element_tractions_seed(
        x: wp.array(dtype=vec3),
        elements: wp.array2d(dtype=int),
        node_T: wp.array(dtype=mat33),
        node_n: wp.array(dtype=vec3),
        elem_f: wp.array(dtype=vec3),
        elem_area: wp.array(dtype=scalar),
    ):
        e = wp.tid()
        nv = 4
        if elements[e, 3] < 0:
            nv = 3
        s = vec3(zero, zero, zero)
        for k in range(nv):
            a = elements[e, k]
            b = elements[e, (k + 1) % nv]
            d = x[b] - x[a]
            L = wp.length(d)
            t = d / L
            ne = wp.normalize(node_n[a] + node_n[b])
            bv = wp.cross(t, ne)
            s += (node_T[a] + node_T[b]) * bv * (half * L)
        v0 = elements[e, 0]
        v1 = elements[e, 1]
        v2 = elements[e, 2]
        S = zero
        if nv == 3:
            S = tri_area(x, v0, v1, v2)
        else:
            v3 = elements[e, 3]
            S = half * (tri_area(x, v0, v1, v2) + tri_area(x, v0, v2, v3) + tri_area(x, v0, v1, v3) + tri_area(x, v1, v2, v3))
        elem_f[e] = -s / S
        elem_area[e] = S

    @wp.func
    def corner_fraction(pole_corner: int, c: int):
        """int psi_c dS / S_t on a triangle (1/3; 1/4 and 3/8 on a pole fan triangle)."""
        fr = one / scalar(3.0)
        if pole_corner >= 0:
            if c == pole_corner:
                fr = scalar(0.25)
            else:
                fr = scalar(0.375)
        return fr

    @wp.kernel(module="unique")
    def nodal_density(
        x: wp.array(dtype=vec3),
        tris: wp.array2d(dtype=int),
        tri_weight: wp.array(dtype=scalar),
        tri_pole_corner: wp.array(dtype=int),
        node_tri_start: wp.array(dtype=int),
        node_tri: wp.array(dtype=int),
        F: wp.array(dtype=vec3),
        f: wp.array(dtype=vec3),
        area: wp.array(dtype=scalar),
    ):
        i = wp.tid()
        A = zero
        for k in range(node_tri_start[i], node_tri_start[i + 1]):
            code = node_tri[k]
            t = code // 3
            c = code - 3 * t
            S = tri_area(x, tris[t, 0], tris[t, 1], tris[t, 2])
            A += tri_weight[t] * S * corner_fraction(tri_pole_corner[t], c)
        f[i] = -F[i] / A
        area[i] = A

    @wp.func
    def mass_entry(pole_corner: int, c: int, j: int):
        """(int psi_c psi_j dS) / S_t: (1 + delta_cj) / 12 for linear psi; B M B^T on a pole triangle."""
        if pole_corner < 0:
            return wp.where(c == j, m_diag, m_off)
        acc = zero
        for k in range(3):
            bck = wp.where(k == c, one, zero)
            if k == pole_corner:
                bck = wp.where(c == pole_corner, scalar(0.75), scalar(0.125))
            for l in range(3):
                bjl = wp.where(l == j, one, zero)
                if l == pole_corner:
                    bjl = wp.where(j == pole_corner, scalar(0.75), scalar(0.125))
                acc += bck * bjl * wp.where(k == l, m_diag, m_off)
        return acc

    @wp.kernel(module="unique")
    def mass_residual(
        x: wp.array(dtype=vec3),
        tris: wp.array2d(dtype=int),
        tri_weight: wp.array(dtype=scalar),
        tri_pole_corner: wp.array(dtype=int),
        node_tri_start: wp.array(dtype=int),
        node_tri: wp.array(dtype=int),
        d: wp.array(dtype=vec3),
        r: wp.array(dtype=vec3),
    ):
        """r_i -= (M d)_i."""
        i = wp.tid()
        acc = vec3(zero, zero, zero)
        for k in range(node_tri_start[i], node_tri_start[i + 1]):
            code = node_tri[k]
            t = code // 3
            c = code - 3 * t
            S = tri_area(x, tris[t, 0], tris[t, 1], tris[t, 2]) * tri_weight[t]
            pc = tri_pole_corner[t]
            for j in range(3):
                acc += d[tris[t, j]] * (S * mass_entry(pc, c, j))
        r[i] = r[i] - acc

    @wp.kernel(module="unique")
    def chebyshev_step(area: wp.array(dtype=scalar), r: wp.array(dtype=vec3), a: scalar, c: scalar,
                       d: wp.array(dtype=vec3), f: wp.array(dtype=vec3)):
        """d = a d + c D^-1 r;  f += d."""
        i = wp.tid()
        di = d[i] * a + r[i] * (c / area[i])
        d[i] = di
        f[i] = f[i] + di

    @wp.kernel(module="unique")
    def load_rhs(F: wp.array(dtype=vec3), r: wp.array(dtype=vec3), d: wp.array(dtype=vec3),
                 f: wp.array(dtype=vec3)):
        i = wp.tid()
        r[i] = -F[i]
        d[i] = vec3(zero, zero, zero)
        f[i] = vec3(zero, zero, zero)

    return SimpleNamespace(element_tractions_seed=element_tractions_seed, nodal_density=nodal_density,
                           tri_area=tri_area, corner_fraction=corner_fraction, mass_entry=mass_entry,
                           mass_residual=mass_residual, chebyshev_step=chebyshev_step, load_rhs=load_rhs)


def chebyshev_coefficients(iterations: int, lmin: float = 1.0 / 6.0, lmax: float = 1.0):
    """(a_k, c_k) of the Chebyshev iteration for D^-1 M with spectrum in [lmin, lmax]."""
    theta = 0.5 * (lmax + lmin)
    delta = 0.5 * (lmax - lmin)
    sigma = theta / delta
    out = [(0.0, 1.0 / theta)]
    rho = 1.0 / sigma
    for _ in range(1, iterations):
        rho_new = 1.0 / (2.0 * sigma - rho)
        out.append((rho_new * rho, 2.0 * rho_new / delta))
        rho = rho_new
    return out


def launch_element_tractions_seed(k, x, elements, node_T, node_n, elem_f, elem_area):
    wp.launch(k.element_tractions_seed, dim=elements.shape[0], device=x.device,
              inputs=[x, elements, node_T, node_n], outputs=[elem_f, elem_area])


def launch_nodal_density(k, x, tris, tri_weight, tri_pole_corner, node_tri_start, node_tri, F, f, area):
    wp.launch(k.nodal_density, dim=x.shape[0], device=x.device,
              inputs=[x, tris, tri_weight, tri_pole_corner, node_tri_start, node_tri, F], outputs=[f, area])


def launch_consistent_load(k, x, tris, tri_weight, tri_pole_corner, node_tri_start, node_tri, F, area, coeffs,
                           r, d, f):
    """f = -M^-1 F by Chebyshev iteration (coeffs from chebyshev_coefficients); area = lumped areas."""
    n = x.shape[0]
    wp.launch(k.load_rhs, dim=n, device=x.device, inputs=[F], outputs=[r, d, f])
    last = len(coeffs) - 1
    for it, (a, c) in enumerate(coeffs):
        wp.launch(k.chebyshev_step, dim=n, device=x.device, inputs=[area, r, a, c], outputs=[d, f])
        if it < last:
            wp.launch(k.mass_residual, dim=n, device=x.device,
                      inputs=[x, tris, tri_weight, tri_pole_corner, node_tri_start, node_tri, d], outputs=[r])
