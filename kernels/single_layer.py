"""Single-layer potential at the nodes (seed eqs. 2.1, 3.1-3.7) for viscosity ratio 1:

  u(x0) = u_inf(x0) + coef * sum_t w_t int_t G(x - x0) . f(x) dS,   coef = -1 / (8 pi mu),

over the triangles t of all capsules (each quadrilateral split both ways with w_t = 1/2, eq. 3.4; pole
triangles w_t = 1). f is linear on each triangle with per-corner values ("corner values"): for the
seed scheme the element's constant <Delta f>_e S_e / (S_1 + S_2) (eqs. 3.1-3.4), for the
energy-consistent scheme the nodal load density (kernels/traction.py).

Passes, in order:
  1. `triangle_sources_*`: corner values and, per triangle edge k, the strength of the 3-point
     edge-midpoint rule  q_tk = w_t S_t / 3 * f(midpoint k)  (seed §3: "the mean value of the Green
     function evaluated at the mid-points of each one of the three sides").
  2. `edge_sources`: one Stokeslet source per unique edge (grid edges and quad diagonals): position
     at the midpoint, strength the sum over the triangles sharing it (a gather: no atomics).
  3. the far field: every target node gathers every source with the regular rule
     (kernels/far_field.py: a plain loop, or the GPU's tiled, source-split kernel).
  4. a sparse correction per target, which swaps the regular rule for a better one where the target
     is on or next to the triangle, and assembles u (grad_u, the incident flow's velocity gradient,
     is a one-element device array, so a captured CUDA graph stays valid when the shear rate changes):
       seed (`near_correction_seed`): on each element with the target at a vertex, eq. (3.5): the
       split whose diagonal avoids the target, the singular triangle by the polar rule (3.6)-(3.7),
       the other by the 3-point rule;
       refined (`near_correction`): the polar rule on every triangle with the target at a corner,
       and on the triangles of nearby elements the 3-point rule on 4^L similar sub-triangles.
Polar rule: with x = x0 + rho c(psi) on a flat triangle, G(rho c) = G(c) / rho, so the rho integral is
exact, int_0^R G f rho drho = R G(c) . f(x0 + R c / 2) for linear f, and psi in [0, phi] (the vertex
angle) is done by Gauss-Legendre. This is (3.7) with the physical polar angle instead of the angle of
the mapped right triangle (3.6), a smooth reparametrisation; the area ratio of (3.7) is exact here.
"""


import functools
from types import SimpleNamespace

import warp as wp

from . import common


@functools.cache
def build(scalar):
    C = common.build(scalar)
    T = C.types
    vec3, mat33 = T.vec3, T.mat33
    zero, half, one = scalar(0.0), scalar(0.5), scalar(1.0)
    third = scalar(1.0 / 3.0)
    stokeslet = C.stokeslet

    @wp.func
    def area3(a: vec3, b: vec3, c: vec3):
        return half * wp.length(wp.cross(b - a, c - a))

    @wp.func
    def regular(x0: vec3, xa: vec3, xb: vec3, xc: vec3, q: wp.array(dtype=vec3), t: int):
        """The regular rule of triangle t (strengths q[3t + k] at the edge midpoints) at x0."""
        s = stokeslet((xa + xb) * half - x0, q[3 * t + 0])
        s += stokeslet((xb + xc) * half - x0, q[3 * t + 1])
        s += stokeslet((xc + xa) * half - x0, q[3 * t + 2])
        return s

    @wp.func
    def polar(x0: vec3, xb: vec3, xc: vec3, fa: vec3, fb: vec3, fc: vec3,
              gl_s: wp.array(dtype=scalar), gl_w: wp.array(dtype=scalar)):
        """int over the triangle (x0, xb, xc) of G(x - x0) . f dS, f linear with corner values."""
        e1 = xb - x0
        e2 = xc - x0
        l1 = wp.length(e1)
        u1 = e1 / l1
        px = wp.dot(e2, u1)
        w2 = e2 - u1 * px
        py = wp.length(w2)
        u2 = w2 / py
        phi = wp.atan2(py, px)
        out = vec3(zero, zero, zero)
        for q in range(gl_s.shape[0]):
            psi = gl_s[q] * phi
            cx = wp.cos(psi)
            cy = wp.sin(psi)
            det = -cx * py - cy * (l1 - px)
            R = -l1 * py / det
            tt = -cy * l1 / det
            c3 = u1 * cx + u2 * cy
            fm = fa * half + (fb * (one - tt) + fc * tt) * half
            out += (fm + c3 * wp.dot(c3, fm)) * (gl_w[q] * phi * R)
        return out

    @wp.kernel(module="unique")
    def triangle_sources_fem(
        x: wp.array(dtype=vec3),
        tris: wp.array2d(dtype=int),
        tri_weight: wp.array(dtype=scalar),
        tri_pole_corner: wp.array(dtype=int),
        f: wp.array(dtype=vec3),
        corner: wp.array(dtype=vec3),
        tri_q: wp.array(dtype=vec3),
        tri_S: wp.array(dtype=scalar),
    ):
        t = wp.tid()
        a = tris[t, 0]
        b = tris[t, 1]
        c = tris[t, 2]
        fa = f[a]
        fb = f[b]
        fc = f[c]
        pc = tri_pole_corner[t]
        # pole fan: the density at the pole corner blends in the ring values (psi, kernels/traction.py)
        if pc == 0:
            fa = fa * scalar(0.75) + (fb + fc) * scalar(0.125)
        elif pc == 1:
            fb = fb * scalar(0.75) + (fa + fc) * scalar(0.125)
        elif pc == 2:
            fc = fc * scalar(0.75) + (fa + fb) * scalar(0.125)
        S = area3(x[a], x[b], x[c])
        ws = tri_weight[t] * S * third * half
        corner[3 * t + 0] = fa
        corner[3 * t + 1] = fb
        corner[3 * t + 2] = fc
        tri_q[3 * t + 0] = (fa + fb) * ws
        tri_q[3 * t + 1] = (fb + fc) * ws
        tri_q[3 * t + 2] = (fc + fa) * ws
        tri_S[t] = S

    @wp.kernel(module="unique")
    def triangle_sources_seed(
        x: wp.array(dtype=vec3),
        tris: wp.array2d(dtype=int),
        tri_weight: wp.array(dtype=scalar),
        tri_element: wp.array(dtype=int),
        elem_tri_start: wp.array(dtype=int),
        elem_f: wp.array(dtype=vec3),
        elem_area: wp.array(dtype=scalar),
        corner: wp.array(dtype=vec3),
        tri_q: wp.array(dtype=vec3),
        tri_S: wp.array(dtype=scalar),
    ):
        t = wp.tid()
        e = tri_element[t]
        S = area3(x[tris[t, 0]], x[tris[t, 1]], x[tris[t, 2]])
        ft = elem_tri_start[e]
        val = elem_f[e]
        if elem_tri_start[e + 1] - ft == 4:
            p0 = ft + 2 * ((t - ft) // 2)
            Ssplit = area3(x[tris[p0, 0]], x[tris[p0, 1]], x[tris[p0, 2]]) + area3(
                x[tris[p0 + 1, 0]], x[tris[p0 + 1, 1]], x[tris[p0 + 1, 2]])
            val = val * (elem_area[e] / Ssplit)
        ws = tri_weight[t] * S * third
        for k in range(3):
            corner[3 * t + k] = val
            tri_q[3 * t + k] = val * ws
        tri_S[t] = S

    @wp.kernel(module="unique")
    def edge_sources(
        x: wp.array(dtype=vec3),
        edges: wp.array2d(dtype=int),
        edge_tri_start: wp.array(dtype=int),
        edge_tri: wp.array(dtype=int),
        tri_q: wp.array(dtype=vec3),
        src_x: wp.array(dtype=vec3),
        src_q: wp.array(dtype=vec3),
    ):
        s = wp.tid()
        src_x[s] = (x[edges[s, 0]] + x[edges[s, 1]]) * half
        acc = vec3(zero, zero, zero)
        for k in range(edge_tri_start[s], edge_tri_start[s + 1]):
            acc += tri_q[edge_tri[k]]
        src_q[s] = acc

    @wp.kernel(module="unique")
    def near_entries(
        x: wp.array(dtype=vec3),
        tris: wp.array2d(dtype=int),
        tri_weight: wp.array(dtype=scalar),
        tri_S: wp.array(dtype=scalar),
        corner: wp.array(dtype=vec3),
        tri_q: wp.array(dtype=vec3),
        near_target: wp.array(dtype=int),
        near: wp.array(dtype=int),
        gl_s: wp.array(dtype=scalar),
        gl_w: wp.array(dtype=scalar),
        sub_l: wp.array(dtype=vec3),
        contrib: wp.array(dtype=vec3),
    ):
        """One thread per (target, near triangle) entry: the better rule minus the regular one."""
        k = wp.tid()
        x0 = x[near_target[k]]
        code = near[k]
        t = code // 4
        c = code - 4 * t
        xa = x[tris[t, 0]]
        xb = x[tris[t, 1]]
        xc = x[tris[t, 2]]
        acc = -regular(x0, xa, xb, xc, tri_q, t)
        if c < 3:
            c1 = (c + 1) % 3
            c2 = (c + 2) % 3
            acc += polar(x0, x[tris[t, c1]], x[tris[t, c2]], corner[3 * t + c], corner[3 * t + c1],
                         corner[3 * t + c2], gl_s, gl_w) * tri_weight[t]
        else:
            nsub = sub_l.shape[0]
            fa = corner[3 * t + 0]
            fb = corner[3 * t + 1]
            fc = corner[3 * t + 2]
            s = vec3(zero, zero, zero)
            for p in range(nsub):
                l = sub_l[p]
                s += stokeslet(xa * l[0] + xb * l[1] + xc * l[2] - x0, fa * l[0] + fb * l[1] + fc * l[2])
            acc += s * (tri_weight[t] * tri_S[t] / scalar(nsub))
        contrib[k] = acc

    @wp.kernel(module="unique")
    def near_assemble(
        x: wp.array(dtype=vec3),
        near_start: wp.array(dtype=int),
        contrib: wp.array(dtype=vec3),
        far: wp.array(dtype=vec3),
        grad_u: wp.array(dtype=mat33),
        coef: scalar,
        u: wp.array(dtype=vec3),
    ):
        """u = u_inf + coef (far field + the target's near corrections, summed in a fixed order)."""
        m = wp.tid()
        acc = far[m]
        for k in range(near_start[m], near_start[m + 1]):
            acc += contrib[k]
        u[m] = grad_u[0] * x[m] + acc * coef

    @wp.kernel(module="unique")
    def near_correction_seed(
        x: wp.array(dtype=vec3),
        tris: wp.array2d(dtype=int),
        tri_S: wp.array(dtype=scalar),
        tri_q: wp.array(dtype=vec3),
        elem_tri_start: wp.array(dtype=int),
        elem_f: wp.array(dtype=vec3),
        elem_area: wp.array(dtype=scalar),
        node_elem_start: wp.array(dtype=int),
        node_elem: wp.array(dtype=int),
        gl_s: wp.array(dtype=scalar),
        gl_w: wp.array(dtype=scalar),
        far: wp.array(dtype=vec3),
        grad_u: wp.array(dtype=mat33),
        coef: scalar,
        u: wp.array(dtype=vec3),
    ):
        m = wp.tid()
        x0 = x[m]
        acc = far[m]
        for k in range(node_elem_start[m], node_elem_start[m + 1]):
            code = node_elem[k]
            e = code // 4
            v = code - 4 * e
            ft = elem_tri_start[e]
            nt = elem_tri_start[e + 1] - ft
            for j in range(nt):
                t = ft + j
                acc -= regular(x0, x[tris[t, 0]], x[tris[t, 1]], x[tris[t, 2]], tri_q, t)
            val = elem_f[e]
            if nt == 1:
                c1 = (v + 1) % 3
                c2 = (v + 2) % 3
                acc += polar(x0, x[tris[ft, c1]], x[tris[ft, c2]], val, val, val, gl_s, gl_w)
            else:
                # eq. (3.5): the split whose diagonal avoids the target vertex v
                ts = ft  # singular triangle
                to = ft  # the other one
                cs = 0  # target's corner in ts
                if v == 0:
                    ts = ft + 2
                    to = ft + 3
                    cs = 0
                elif v == 2:
                    ts = ft + 3
                    to = ft + 2
                    cs = 1
                elif v == 1:
                    ts = ft + 0
                    to = ft + 1
                    cs = 1
                else:
                    ts = ft + 1
                    to = ft + 0
                    cs = 2
                dens = val * (elem_area[e] / (tri_S[ts] + tri_S[to]))
                c1 = (cs + 1) % 3
                c2 = (cs + 2) % 3
                acc += polar(x0, x[tris[ts, c1]], x[tris[ts, c2]], dens, dens, dens, gl_s, gl_w)
                xa = x[tris[to, 0]]
                xb = x[tris[to, 1]]
                xc = x[tris[to, 2]]
                g = stokeslet((xa + xb) * half - x0, dens) + stokeslet((xb + xc) * half - x0, dens) + stokeslet(
                    (xc + xa) * half - x0, dens)
                acc += g * (tri_S[to] * third)
        u[m] = grad_u[0] * x0 + acc * coef

    return SimpleNamespace(
        triangle_sources_fem=triangle_sources_fem,
        triangle_sources_seed=triangle_sources_seed,
        edge_sources=edge_sources,
        near_entries=near_entries,
        near_assemble=near_assemble,
        near_correction_seed=near_correction_seed,
        polar=polar,
        regular=regular,
    )


# ---------------------------------------------------------------------------------------------
# thin launch wrappers


def launch_triangle_sources_fem(k, x, tris, tri_weight, tri_pole_corner, f, corner, tri_q, tri_S):
    wp.launch(k.triangle_sources_fem, dim=tris.shape[0], device=x.device,
              inputs=[x, tris, tri_weight, tri_pole_corner, f], outputs=[corner, tri_q, tri_S])


def launch_triangle_sources_seed(k, x, tris, tri_weight, tri_element, elem_tri_start, elem_f, elem_area,
                                 corner, tri_q, tri_S):
    wp.launch(k.triangle_sources_seed, dim=tris.shape[0], device=x.device,
              inputs=[x, tris, tri_weight, tri_element, elem_tri_start, elem_f, elem_area],
              outputs=[corner, tri_q, tri_S])


def launch_edge_sources(k, x, edges, edge_tri_start, edge_tri, tri_q, src_x, src_q):
    wp.launch(k.edge_sources, dim=edges.shape[0], device=x.device,
              inputs=[x, edges, edge_tri_start, edge_tri, tri_q], outputs=[src_x, src_q])


def launch_near_correction(k, x, tris, tri_weight, tri_S, corner, tri_q, near_start, near_target, near, gl_s, gl_w,
                           sub_l, contrib, far, grad_u, coef, u, pool=None):
    """pool: CPU threads (warpcapsule.threads), each taking a contiguous block of near entries."""
    if near.shape[0] > 0:
        common.launch_split(k.near_entries, near.shape[0],
                            [x, tris, tri_weight, tri_S, corner, tri_q, near_target, near, gl_s, gl_w, sub_l],
                            [contrib], {6, 7, 11}, pool, x.device)
    wp.launch(k.near_assemble, dim=x.shape[0], device=x.device, inputs=[x, near_start, contrib, far, grad_u, coef],
              outputs=[u])


def launch_near_correction_seed(k, x, tris, tri_S, tri_q, elem_tri_start, elem_f, elem_area, node_elem_start,
                                node_elem, gl_s, gl_w, far, grad_u, coef, u):
    wp.launch(k.near_correction_seed, dim=x.shape[0], device=x.device,
              inputs=[x, tris, tri_S, tri_q, elem_tri_start, elem_f, elem_area, node_elem_start, node_elem,
                      gl_s, gl_w, far, grad_u, coef], outputs=[u])
