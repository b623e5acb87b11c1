"""The double layer of the viscosity-ratio problem (issue 18; Pozrikidis 1992, ch. 5; the seed's §2 for
general lambda):

  (1 + lambda)/2 u(x) = u_inf(x) - (1/8 pi mu) int G(x, y) . Delta f(y) dS(y)
                        + (1 - lambda)/(8 pi) PV int u(y) . T(y - x) . n(y) dS(y),

T_abc(r) = -6 r_a r_b r_c / r^5 with r = y - x (source less target) and n the outward normal: then
int T . n dS is -8 pi I inside, 0 outside, -4 pi I on the surface as a principal value (measured on
the geodesic mesh: +25.1 = 8 pi with r = x - y, so this sign). Singularity subtraction:

  PV int u(y) . T . n dS = int (u(y) - u(x)) . T . n dS - 4 pi u(x),

whose integrand is bounded on a smooth surface ((u(y) - u(x)) = O(r), T . n = O(1/r)); it is summed
over the nodes (lumped areas A_j, area-weighted normals n_j), the target's own node left out:

  dl_subtracted:  D[w](x_i) = sum_{j != i} A_j (-6) ((w_j - w_i) . r)(r . n_j) r / r^5,  r = x_j - x_i

With several capsules the integral runs over every surface: the principal value on the target's own,
a regular integral over the others, where int T . n dS = 0 (the target lies outside them), so the
same subtraction of w_i is exact there too, and one sum over all nodes serves one capsule and several.
(The solve passes each capsule's density without its rigid motion, whose double layer vanishes
outside it: components/solve.py GMRESSolve.rigid_free.)

In the periodic box the node sum is the Ewald sum of kernels/ewald.py (dl_real_space and the Fourier
part), and dl_cross_near meets every capsule's images as kernels/cross_near.py does (kernels/contact.py
image; a capsule also its own, but for its primary image).

Near field between capsules (dl_cross_near, the double-layer analogue of kernels/cross_near.py): for a
target i and a triangle t of another capsule b within `reach` of its element sizes (BVH query with a
box of half-width reach times b's current longest edge, exact point-triangle distance d, longest edge
h), t's share of the node rule,
  sum_{v in t} (S_t / 3) (-6) ((w_v - w_i) . r_v)(r_v . n_v) r_v / |r_v|^5     (S_t its weighted area,
                                                                              n_v the node normals),
which is exactly what the node sum above gave t (A_j = sum over j's triangles of S_t / 3), is replaced by
the edge-midpoint rule on 4^L sub-triangles of the curved patch through t's nodes with their normals
(Phong tessellation, alpha = 3/4; each sub-triangle flat between corners on the patch, with its own
normal), L the smallest level >= 1 with 2^L d >= resolve h, at most max_level. Then, since int_b T . n
dS = 0 for x_i outside b, the subtraction is moved from w_i to w_hat, the density (linear on the
triangle) at the point of b nearest x_i: the hybrid rule's int_b of the kernel times (w_i - w_hat) is
added. w - w_hat is small where the kernel peaks, whatever w does across the gap.
  node_geometry:  A_i = sum of a third of its triangles' areas (quadrature weights), n_i their
                  area-weighted normal (a gather over the node's triangles: deterministic)
  dl_subtracted_split  the same sum over S blocks of sources, S n threads, then the S partials added
                  in order (kernels/far_field.py reduce_partial) (a GPU's: a target per thread fills 1 % of it at 2k nodes)
  operator_combine  z = a v + c D[v] + beta y: the product of the second-kind operator (1 + kappa) I
                  - (kappa / 4 pi) D for warp.optim.linear's GMRES on the device (components/solve.py)
  scale_vec       out = s u (the right-hand side 2 / (1 + lambda) u on the device)

Rigid motions are in the kernel of D (PV = -4 pi u); on the unit sphere a linear field E . x
(E symmetric, traceless) has D[E . x] = (16 pi / 5) E . x, so PV = -(4 pi / 5) E . x and a drop's
surface velocity in a strain is 5 / (2 lambda + 3) E . x (tests/test_double_layer.py).
"""

import functools
from types import SimpleNamespace

import warp as wp

from . import common
from . import contact as _contact
from . import cross_near as _cross
from . import far_field as _far


@functools.cache
def build(scalar):
    T = common.build(scalar).types
    vec3 = T.vec3
    zero, half, six = scalar(0.0), scalar(0.5), scalar(6.0)
    third = scalar(1.0 / 3.0)

    @wp.kernel(module="unique")
    def node_geometry(x: wp.array(dtype=vec3), tris: wp.array2d(dtype=int), tri_weight: wp.array(dtype=scalar),
                      node_tri_start: wp.array(dtype=int), node_tri: wp.array(dtype=int), area: wp.array(dtype=scalar),
                      normal: wp.array(dtype=vec3)):
        i = wp.tid()
        acc = vec3(zero, zero, zero)
        a = zero
        for k in range(node_tri_start[i], node_tri_start[i + 1]):
            t = node_tri[k] // 3
            xa = x[tris[t, 0]]
            c = wp.cross(x[tris[t, 1]] - xa, x[tris[t, 2]] - xa) * (half * tri_weight[t])
            acc += c
            a += wp.length(c) * third
        area[i] = a
        normal[i] = wp.normalize(acc)

    @wp.kernel(module="unique")
    def dl_subtracted(xt: wp.array(dtype=vec3), wt: wp.array(dtype=vec3), x: wp.array(dtype=vec3),
                      area: wp.array(dtype=scalar), normal: wp.array(dtype=vec3), w: wp.array(dtype=vec3),
                      out: wp.array(dtype=vec3)):
        """out[i] = sum over the source nodes j (every capsule) of A_j (w_j - wt_i) . T(x_j - xt_i) . n_j, the
        target's own node (r = 0) left out. Targets (xt, wt, out) are a contiguous block of the nodes, so a
        launch can be split over CPU threads (common.launch_split) with the same bits."""
        i = wp.tid()
        xi = xt[i]
        wi = wt[i]
        acc = vec3(zero, zero, zero)
        for j in range(x.shape[0]):
            r = x[j] - xi
            r2 = wp.dot(r, r)
            if r2 > zero:
                r5 = r2 * r2 * wp.sqrt(r2)
                acc += r * (-six * area[j] * wp.dot(w[j] - wi, r) * wp.dot(r, normal[j]) / r5)
        out[i] = acc

    @wp.kernel(module="unique")
    def dl_subtracted_split(x: wp.array(dtype=vec3), area: wp.array(dtype=scalar), normal: wp.array(dtype=vec3),
                            w: wp.array(dtype=vec3), partial: wp.array2d(dtype=vec3)):
        """dl_subtracted's sum over the sources of split s of S (a contiguous block of about n / S of them) for
        target i: partial[s, i]. On a GPU a target per thread leaves most of the card idle at a few thousand
        nodes (2k threads on 132 multiprocessors); S splits give S n threads, and the far field's
        reduce_partial adds the S partials in split order (deterministic)."""
        s, i = wp.tid()
        n = x.shape[0]
        S = partial.shape[0]
        xi = x[i]
        wi = w[i]
        acc = vec3(zero, zero, zero)
        for j in range(s * n // S, (s + 1) * n // S):
            r = x[j] - xi
            r2 = wp.dot(r, r)
            if r2 > zero:
                r5 = r2 * r2 * wp.sqrt(r2)
                acc += r * (-six * area[j] * wp.dot(w[j] - wi, r) * wp.dot(r, normal[j]) / r5)
        partial[s, i] = acc

    near = _cross.build(scalar)
    closest, sub_corners, edge_midpoint = near.closest_point, near.sub_corners, near.edge_midpoint
    one = scalar(1.0)

    mat33 = T.mat33

    @wp.func
    def dl_kernel(p: vec3, y: vec3, n: vec3, weight: scalar):
        """K with K . (w(y) - w_p) the double layer's integrand times weight: -6 weight (r . n) r r^T / r^5."""
        r = y - p
        r2 = wp.dot(r, r)
        return wp.outer(r, r) * (-six * weight * wp.dot(r, n) / (r2 * r2 * wp.sqrt(r2)))

    alpha = scalar(0.75)

    @wp.func
    def phong(s0: scalar, s1: scalar, s2: scalar, x0: vec3, x1: vec3, x2: vec3, n0: vec3, n1: vec3, n2: vec3):
        """Phong tessellation (Boubekeur & Alexa 2008, alpha = 3/4): the point of barycentrics s on the curved
        patch through the vertices with the node normals n (the flat point blended with its projections on
        the vertices' tangent planes)."""
        p = x0 * s0 + x1 * s1 + x2 * s2
        q = (p - n0 * wp.dot(p - x0, n0)) * s0 + (p - n1 * wp.dot(p - x1, n1)) * s1 + (p - n2 * wp.dot(p - x2, n2)) * s2
        return p * (one - alpha) + q * alpha

    @wp.func
    def dl_sub_rule(p: vec3, wi: vec3, x0: vec3, x1: vec3, x2: vec3, n0: vec3, n1: vec3, n2: vec3, w0: vec3, w1: vec3,
                    w2: vec3, tw: scalar, n: int):
        """(w(y) - wi) . T(y - p) . n(y) over the curved patch (phong) as n^2 flat sub-triangles with their
        corners on it, each by the edge-midpoint rule (w linear in the barycentrics; weight tw); and the same
        rule's integral of the kernel itself (the matrix K summed)."""
        acc = vec3(zero, zero, zero)
        kern = mat33()
        inv = one / scalar(n)
        for i in range(n):
            for j in range(n - i):
                for up in range(2):
                    if up == 0 or j < n - i - 1:
                        a1, a2, b1, b2, c1, c2 = sub_corners(i, j, up)
                        pa = phong(one - (a1 + a2) * inv, a1 * inv, a2 * inv, x0, x1, x2, n0, n1, n2)
                        pb = phong(one - (b1 + b2) * inv, b1 * inv, b2 * inv, x0, x1, x2, n0, n1, n2)
                        pc = phong(one - (c1 + c2) * inv, c1 * inv, c2 * inv, x0, x1, x2, n0, n1, n2)
                        c = wp.cross(pb - pa, pc - pa)
                        if up == 1:  # these corners run the other way round
                            c = -c
                        S = half * tw * wp.length(c)
                        ns = wp.normalize(c)
                        for e in range(3):
                            u1, u2 = edge_midpoint(e, a1, a2, b1, b2, c1, c2)
                            u1 = u1 * inv
                            u2 = u2 * inv
                            y = (pa + pb) * half  # the same edge's midpoint on the flat sub-triangle
                            if e == 1:
                                y = (pb + pc) * half
                            elif e == 2:
                                y = (pc + pa) * half
                            K = dl_kernel(p, y, ns, S * third)
                            acc += K * (w0 * (one - u1 - u2) + w1 * u1 + w2 * u2 - wi)
                            kern += K
        return acc, kern

    image = _contact.build(scalar).image

    @wp.kernel(module="unique")
    def dl_cross_near(x: wp.array(dtype=vec3), node_capsule: wp.array(dtype=int), bvh: wp.uint64, n_caps: int,
                      cap_node_start: wp.array(dtype=int), hmax: wp.array(dtype=wp.float32), tris: wp.array2d(dtype=int), tri_weight: wp.array(dtype=scalar),
                      area: wp.array(dtype=scalar), normal: wp.array(dtype=vec3), w: wp.array(dtype=vec3), max_level: int,
                      reach: scalar, resolve: scalar, n_img: int, A: mat33, A_inv: mat33, cen: wp.array(dtype=vec3),
                      rad: wp.array(dtype=scalar), out: wp.array(dtype=vec3), count: wp.array(dtype=int)):
        """out[i] += for each other capsule b (in a periodic box: each image of b, and of the node's own capsule
        but its primary one; kernels/contact.py image) with triangles near x_i: (refined - node rule) over
        those triangles, and the subtraction moved from w_i to w at b's point nearest x_i (module docstring)."""
        i = wp.tid()
        a = node_capsule[i]
        wi = w[i]
        acc = vec3(zero, zero, zero)
        n_near = int(0)
        for b in range(n_caps):
            for im in range(n_img):
                # the node moved by -s meets image s of capsule b
                s, bound, primary = image(x[i], a, b, im, n_img, A, A_inv, cen[b], rad[b])
                r = wp.float32(reach) * hmax[b]  # a triangle within reach * h of p has its nearest point in the box
                if primary or bound > scalar(r):
                    continue
                p = x[i] - s
                pf = wp.vec3f(wp.float32(p[0]), wp.float32(p[1]), wp.float32(p[2]))
                q = wp.bvh_query_aabb(bvh, pf - wp.vec3f(r, r, r), pf + wp.vec3f(r, r, r), wp.bvh_get_group_root(bvh, b))
                t = int(0)
                here = int(0)
                kern = mat33()  # the hybrid rule's int over b of the kernel: its near triangles' change here
                best = scalar(1.0e30)
                w_hat = wi
                while wp.bvh_query_next(q, t):
                    i0 = tris[t, 0]
                    i1 = tris[t, 1]
                    i2 = tris[t, 2]
                    x0 = x[i0]
                    x1 = x[i1]
                    x2 = x[i2]
                    h = wp.max(wp.length(x1 - x0), wp.max(wp.length(x2 - x1), wp.length(x0 - x2)))
                    qt = closest(p, x0, x1, x2)
                    d = wp.length(p - qt)
                    if d < best:  # the nearest point of b so far, and the density there (w linear on t)
                        best = d
                        e0 = x1 - x0
                        e1 = x2 - x0
                        g = qt - x0
                        d00 = wp.dot(e0, e0)
                        d01 = wp.dot(e0, e1)
                        d11 = wp.dot(e1, e1)
                        den = d00 * d11 - d01 * d01
                        s1 = (d11 * wp.dot(g, e0) - d01 * wp.dot(g, e1)) / den
                        s2 = (d00 * wp.dot(g, e1) - d01 * wp.dot(g, e0)) / den
                        w_hat = w[i0] * (one - s1 - s2) + w[i1] * s1 + w[i2] * s2
                    if d < reach * h:
                        n = int(2)
                        L = int(1)
                        while L < max_level and scalar(n) * d < resolve * h:
                            L = L + 1
                            n = n * 2
                        S3 = half * tri_weight[t] * wp.length(wp.cross(x1 - x0, x2 - x0)) * third
                        K0 = dl_kernel(p, x0, normal[i0], S3)
                        K1 = dl_kernel(p, x1, normal[i1], S3)
                        K2 = dl_kernel(p, x2, normal[i2], S3)
                        fine, kfine = dl_sub_rule(p, wi, x0, x1, x2, normal[i0], normal[i1], normal[i2], w[i0], w[i1],
                                                  w[i2], tri_weight[t], n)
                        acc += fine - (K0 * (w[i0] - wi) + K1 * (w[i1] - wi) + K2 * (w[i2] - wi))
                        kern += kfine - (K0 + K1 + K2)
                        here += 1
                if here > 0:
                    # int_b T . n dS = 0 (x_i outside b), so w_i may be replaced by any constant: the density at the
                    # point of b nearest x_i, where the kernel peaks, leaves (w - w_hat) small there (a translation
                    # of b is then exact however w jumps across the gap)
                    for j in range(cap_node_start[b], cap_node_start[b + 1]):
                        kern += dl_kernel(p, x[j], normal[j], area[j])
                    acc += kern * (wi - w_hat)
                    n_near += here
        out[i] = out[i] + acc
        count[i] = n_near

    @wp.kernel(module="unique")
    def operator_combine(v: wp.array(dtype=vec3), dv: wp.array(dtype=vec3), y: wp.array(dtype=vec3),
                         z: wp.array(dtype=vec3), a: scalar, c: scalar, beta: scalar):
        """z = a v + c dv + beta y, elementwise (y may be z): the second-kind operator's product
        alpha ((1 + kappa) v - (kappa / 4 pi) D[v]) + beta y with a = alpha (1 + kappa), c = -alpha kappa / 4 pi,
        dv = D[v], the form warp.optim.linear's LinearOperator asks of a matvec."""
        i = wp.tid()
        acc = a * v[i] + c * dv[i]
        if beta != zero:
            acc = acc + beta * y[i]
        z[i] = acc

    @wp.kernel(module="unique")
    def scale_vec(u: wp.array(dtype=vec3), s: scalar, out: wp.array(dtype=vec3)):
        i = wp.tid()
        out[i] = s * u[i]

    return SimpleNamespace(node_geometry=node_geometry, dl_subtracted=dl_subtracted, dl_cross_near=dl_cross_near,
                           dl_subtracted_split=dl_subtracted_split,
                           operator_combine=operator_combine, scale_vec=scale_vec)


def launch_node_geometry(k, x, tris, tri_weight, node_tri_start, node_tri, area, normal):
    wp.launch(k.node_geometry, dim=x.shape[0], device=x.device, inputs=[x, tris, tri_weight, node_tri_start, node_tri],
              outputs=[area, normal])


def dl_splits(device, n: int) -> int:
    """The source splits S of dl_subtracted_split on a GPU (S n >= 2^17 threads, S <= 64), 1 on the CPU."""
    if not wp.get_device(device).is_cuda:
        return 1
    return max(1, min(64, -(-(1 << 17) // max(n, 1))))


def launch_dl_subtracted(k, x, area, normal, w, out, pool=None, partial=None):
    """D[w] at every node; pool: numerics.threads' pool (the targets split over CPU threads) or None; partial
    (S, n) vec3 with S > 1: the sum split over S source blocks (dl_subtracted_split, then the far field's
    reduce_partial adds the partials in order; a GPU's)."""
    if partial is not None and partial.shape[0] > 1:
        wp.launch(k.dl_subtracted_split, dim=(partial.shape[0], x.shape[0]), device=x.device,
                  inputs=[x, area, normal, w], outputs=[partial])
        red = _far.build_tiled(out.dtype._wp_scalar_type_).reduce_partial
        wp.launch(red, dim=x.shape[0], device=x.device, inputs=[partial], outputs=[out])
        return
    common.launch_split(k.dl_subtracted, x.shape[0], [x, w, x, area, normal, w], [out], {0, 1, 6}, pool, x.device)


def launch_operator_combine(k, v, dv, y, z, a, c, beta):
    """z = a v + c dv + beta y (the GMRES operator's product, a matvec of warp.optim.linear)."""
    sc = z.dtype._wp_scalar_type_
    wp.launch(k.operator_combine, dim=z.shape[0], device=z.device, inputs=[v, dv, y, z, sc(a), sc(c), sc(beta)])


def launch_scale(k, u, s, out):
    """out = s u."""
    wp.launch(k.scale_vec, dim=u.shape[0], device=u.device, inputs=[u, out.dtype._wp_scalar_type_(s)], outputs=[out])


def launch_dl_cross_near(k, x, node_capsule, bvh, n_caps, cap_node_start, hmax, tris, tri_weight, area, normal,
                         w, max_level, reach, resolve, img, out, count):
    """out += the refined-minus-node-rule double layer of other capsules' near triangles (the grouped BVH of
    the quadrature triangles refitted to x, its id bvh; hmax (nc,) each capsule's longest edge now): a triangle
    within reach * h of the node, on 4^L sub-triangles with 2^L d >= resolve * h, L <= max_level.
    img: the CapsuleMeshes (its n_img, lattice A, A_inv and capsule bounds: the images of a periodic box)."""
    sc = out.dtype._wp_scalar_type_
    wp.launch(k.dl_cross_near, dim=x.shape[0], device=x.device,
              inputs=[x, node_capsule, bvh, n_caps, cap_node_start, hmax, tris, tri_weight, area, normal, w,
                      max_level, sc(reach), sc(resolve), img.n_img, img.A, img.A_inv, img.cen, img.rad],
              outputs=[out, count])
