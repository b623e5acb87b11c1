"""The single layer between capsules near contact (issue 16): for a target node of one capsule, the
triangles of every other capsule within a few element sizes get a subdivided rule in place of the
regular one the far field gave them (seed eqs. 3.1-3.5: the edge-midpoint rule, now on 4^L
sub-triangles with the density linear on the triangle):

  u(x) += coef sum_{t near x} [ sum_{sub, e} G(m_sub,e - x) . (w_t S_sub / 3) f(m_sub,e)
                               - sum_k G(m_k - x) . q_tk ]

with q_tk the far field's own sources (kernels/single_layer.py, triangle_sources_fem), so the
correction removes exactly what the far field added. The candidates come from a query of one grouped BVH
(wp.Bvh of every capsule's quadrature triangles, a group per capsule, refitted to the current
positions in one pass: warpcapsule/contact.py update_near; fp32 boxes rounded outward, fp64
arithmetic), started at capsule b's group root, of the box of half-width radius[b] (b's longest edge
now) around the target, skipped when b's bounding sphere is farther than that; a triangle at distance d (the exact
point-triangle distance, `point_triangle_distance`: Ericson 2005, Real-Time Collision Detection,
5.1.5) of size h (its longest edge) is corrected when d < h, with L = ceil(log2(h / d)) levels,
1 <= L <= max_level (the sub-triangles are then no larger than d). A triangle closer than
h / 2^max_level gets the top level and is counted in `unresolved` (the top level does not resolve it).
Measured (scripts/near_gap.py, docs/contact/near_gap.md): the error against the gap and the cost.
"""

import functools
from types import SimpleNamespace

import warp as wp

from . import common
from . import contact


@functools.cache
def build(scalar):
    C = common.build(scalar)
    T = C.types
    vec3, mat33 = T.vec3, T.mat33
    image = contact.build(scalar).image
    zero, half, one = scalar(0.0), scalar(0.5), scalar(1.0)
    third = scalar(1.0 / 3.0)
    stokeslet = C.stokeslet

    @wp.func
    def closest_point(p: vec3, a: vec3, b: vec3, c: vec3):
        """The point q of triangle abc nearest p (Voronoi regions of the vertices, edges, face)."""
        ab = b - a
        ac = c - a
        ap = p - a
        d1 = wp.dot(ab, ap)
        d2 = wp.dot(ac, ap)
        q = a
        done = False
        if d1 <= zero and d2 <= zero:
            done = True
        bp = p - b
        d3 = wp.dot(ab, bp)
        d4 = wp.dot(ac, bp)
        if not done and d3 >= zero and d4 <= d3:
            q = b
            done = True
        vc = d1 * d4 - d3 * d2
        if not done and vc <= zero and d1 >= zero and d3 <= zero:
            q = a + ab * (d1 / (d1 - d3))
            done = True
        cp = p - c
        d5 = wp.dot(ab, cp)
        d6 = wp.dot(ac, cp)
        if not done and d6 >= zero and d5 <= d6:
            q = c
            done = True
        vb = d5 * d2 - d1 * d6
        if not done and vb <= zero and d2 >= zero and d6 <= zero:
            q = a + ac * (d2 / (d2 - d6))
            done = True
        va = d3 * d6 - d5 * d4
        if not done and va <= zero and (d4 - d3) >= zero and (d5 - d6) >= zero:
            q = b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)))
            done = True
        if not done:
            den = one / (va + vb + vc)
            q = a + ab * (vb * den) + ac * (vc * den)
        return q

    @wp.func
    def point_triangle_distance(p: vec3, a: vec3, b: vec3, c: vec3):
        """|p - q| for q the point of triangle abc nearest p."""
        return wp.length(p - closest_point(p, a, b, c))

    @wp.func
    def sub_corners(i: int, j: int, up: int):
        """Barycentric corners (along x1, along x2; in units of 1/n) of the sub-triangle (i, j, up) of a triangle
        cut into n^2: up = 0 has corners (i, j), (i + 1, j), (i, j + 1) in the parent's orientation, up = 1
        (for j < n - i - 1) has (i + 1, j + 1), (i + 1, j), (i, j + 1), which run the other way round."""
        a1 = scalar(i)
        a2 = scalar(j)
        if up == 1:
            a1 = scalar(i + 1)
            a2 = scalar(j + 1)
        return a1, a2, scalar(i + 1), scalar(j), scalar(i), scalar(j + 1)

    @wp.func
    def edge_midpoint(e: int, a1: scalar, a2: scalar, b1: scalar, b2: scalar, c1: scalar, c2: scalar):
        """The midpoint of edge e (ab, bc, ca) of a sub-triangle with those corners (the same units)."""
        u1 = half * (a1 + b1)
        u2 = half * (a2 + b2)
        if e == 1:
            u1 = half * (b1 + c1)
            u2 = half * (b2 + c2)
        elif e == 2:
            u1 = half * (c1 + a1)
            u2 = half * (c2 + a2)
        return u1, u2

    @wp.func
    def sub_rule(p: vec3, x0: vec3, x1: vec3, x2: vec3, f0: vec3, f1: vec3, f2: vec3, w: scalar, n: int):
        """sum over the n^2 sub-triangles of the edge-midpoint rule, positions and density linear."""
        acc = vec3(zero, zero, zero)
        inv = one / scalar(n)
        S = half * wp.length(wp.cross(x1 - x0, x2 - x0)) * inv * inv
        ws = w * S * third
        for i in range(n):
            for j in range(n - i):
                for up in range(2):
                    if up == 0 or j < n - i - 1:
                        a1, a2, b1, b2, c1, c2 = sub_corners(i, j, up)
                        for e in range(3):
                            u1, u2 = edge_midpoint(e, a1, a2, b1, b2, c1, c2)
                            s1 = u1 * inv
                            s2 = u2 * inv
                            s0 = one - s1 - s2
                            m = x0 * s0 + x1 * s1 + x2 * s2
                            f = f0 * s0 + f1 * s1 + f2 * s2
                            acc += stokeslet(m - p, f * ws)
        return acc

    @wp.kernel(module="unique")
    def cross_near(x: wp.array(dtype=vec3), node_capsule: wp.array(dtype=int), bvh: wp.uint64, n_caps: int,
                   radius: wp.array(dtype=wp.float32),
                   tris: wp.array2d(dtype=int), tri_weight: wp.array(dtype=scalar), corner: wp.array(dtype=vec3),
                   tri_q: wp.array(dtype=vec3), max_level: int, coef: scalar, n_img: int, A: mat33, A_inv: mat33,
                   cen: wp.array(dtype=vec3), rad: wp.array(dtype=scalar), u: wp.array(dtype=vec3),
                   count: wp.array(dtype=int), unresolved: wp.array(dtype=int)):
        i = wp.tid()
        a = node_capsule[i]
        acc = vec3(zero, zero, zero)
        n_near = int(0)
        n_short = int(0)
        for b in range(n_caps):
            for im in range(n_img):
                # the node moved by -s meets image s of capsule b (kernels/contact.py image)
                s, bound, primary = image(x[i], a, b, im, n_img, A, A_inv, cen[b], rad[b])
                r = radius[b]
                if primary or bound > scalar(r):  # no triangle of it within its longest edge
                    continue
                p = x[i] - s
                pf = wp.vec3f(wp.float32(p[0]), wp.float32(p[1]), wp.float32(p[2]))
                q = wp.bvh_query_aabb(bvh, pf - wp.vec3f(r, r, r), pf + wp.vec3f(r, r, r), wp.bvh_get_group_root(bvh, b))
                t = int(0)
                while wp.bvh_query_next(q, t):
                    x0 = x[tris[t, 0]]
                    x1 = x[tris[t, 1]]
                    x2 = x[tris[t, 2]]
                    h = wp.max(wp.length(x1 - x0), wp.max(wp.length(x2 - x1), wp.length(x0 - x2)))
                    d = point_triangle_distance(p, x0, x1, x2)
                    if d < h:
                        L = int(1)
                        n = int(2)
                        while L < max_level and scalar(n) * d < h:
                            L = L + 1
                            n = n * 2
                        if scalar(n) * d < h:
                            n_short += 1
                        m0 = (x0 + x1) * half
                        m1 = (x1 + x2) * half
                        m2 = (x2 + x0) * half
                        regular = stokeslet(m0 - p, tri_q[3 * t]) + stokeslet(m1 - p, tri_q[3 * t + 1]) + stokeslet(
                            m2 - p, tri_q[3 * t + 2])
                        refined = sub_rule(p, x0, x1, x2, corner[3 * t], corner[3 * t + 1], corner[3 * t + 2],
                                           tri_weight[t], n)
                        acc += refined - regular
                        n_near += 1
        u[i] = u[i] + coef * acc
        count[i] = n_near
        unresolved[i] = n_short

    @wp.kernel(module="unique")
    def distances(p: wp.array(dtype=vec3), a: wp.array(dtype=vec3), b: wp.array(dtype=vec3), c: wp.array(dtype=vec3),
                  d: wp.array(dtype=scalar)):
        i = wp.tid()
        d[i] = point_triangle_distance(p[i], a[i], b[i], c[i])

    return SimpleNamespace(cross_near=cross_near, distances=distances, point_triangle_distance=point_triangle_distance,
                           closest_point=closest_point, sub_corners=sub_corners, edge_midpoint=edge_midpoint)


def launch_cross_near(k, x, node_capsule, bvh, n_caps, radius, tris, tri_weight, corner, tri_q, max_level,
                      coef, img, u, count, unresolved):
    """bvh: the id of the grouped BVH of every capsule's quadrature triangles (group = capsule, item = the
    global triangle index); radius (nc,): each capsule's longest edge now (CapsuleMeshes.update_near)."""
    wp.launch(k.cross_near, dim=x.shape[0], device=x.device,
              inputs=[x, node_capsule, bvh, n_caps, radius, tris, tri_weight, corner, tri_q, max_level, coef,
                      img.n_img, img.A, img.A_inv, img.cen, img.rad],
              outputs=[u, count, unresolved])


def launch_distances(k, p, a, b, c, d):
    """d[i] = distance from p[i] to the triangle a[i] b[i] c[i] (the known-answer test's entry)."""
    wp.launch(k.distances, dim=p.shape[0], device=p.device, inputs=[p, a, b, c], outputs=[d])
