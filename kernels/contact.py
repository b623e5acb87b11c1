"""Gaps between capsules (issue 16): the distance from every node to the nearest point of every other
capsule's surface, by Warp's BVH point queries (wp.Mesh, mesh_query_point_no_sign), refitted to the
current positions before each query. A capsule's surface is its quadrature triangles (the latlong
grid's two splits overlap: the closest point is the same surface's); the BVH works in fp32, so a gap
is known to about 1e-7 a.

  to_points       x (scalar) of the nodes -> the meshes' shared fp32 points
  node_gaps       per node: the smallest distance to another capsule's surface (or max_dist) and
                  that capsule's index (-1 if none is within max_dist), and the smallest such distance
                  in the other capsule's mean edge lengths with its capsule (what the check reads)
  repulsion_forces  the optional short-range repulsion (numerics.repulsion, off by default): per node
                  and other capsule within delta, strength A_i (delta - d) / delta^2 along the unit
                  vector from the closest point of that capsule's surface (not from the seed)
  capsule_sums, capsule_centroids, capsule_radii   each capsule's node centroid and the largest node
                  distance from it (the periodic images' bounds)

Periodic box (issue 17): the other capsules are also met as their images, and a capsule as its own
(`image`: the lattice vector n of the image of capsule b's centre nearest the node, plus one of the
27 offsets m; the image is the capsule shifted by t = n A, A's rows the sheared lattice's vectors;
one function for the gap, the repulsion and the near field between capsules).
An image whose bounding sphere is beyond the query's reach is skipped; a capsule's own primary
image (n = 0) is not another capsule. Unbounded: one image, t = 0.
"""

import functools
from types import SimpleNamespace

import warp as wp

from . import common


@functools.cache
def build(scalar):
    T = common.types(scalar)
    vec3, mat33 = T.vec3, T.mat33

    @wp.func
    def image(q: vec3, own: int, b: int, m: int, n_img: int, A: mat33, A_inv: mat33, cb: vec3, rb: scalar):
        """Image m of capsule b as the node q meets it: (t, bound, primary), t the lattice shift (the image is
        the capsule moved by t: query at q - t), bound a lower bound of q's distance to that image
        (|q - t - centre| - radius), primary whether it is q's own capsule unshifted (not another
        capsule). Unbounded (n_img = 1): t = 0, the bound about b's centre, primary b == own. Periodic:
        image m of 27 about the lattice vector of b's centre nearest q."""
        if n_img == 1:
            return vec3(scalar(0.0), scalar(0.0), scalar(0.0)), wp.length(q - cb) - rb, b == own
        s = (q - cb) * A_inv
        n = vec3(wp.round(s[0]) + scalar(m % 3 - 1), wp.round(s[1]) + scalar((m // 3) % 3 - 1),
                 wp.round(s[2]) + scalar(m // 9 - 1))
        t = n * A
        return t, wp.length(q - t - cb) - rb, b == own and wp.length(n) == scalar(0.0)

    @wp.kernel(module="unique")
    def capsule_sums(x: wp.array(dtype=vec3), node_capsule: wp.array(dtype=int), acc: wp.array(dtype=vec3)):
        i = wp.tid()
        wp.atomic_add(acc, node_capsule[i], x[i])

    @wp.kernel(module="unique")
    def capsule_centroids(acc: wp.array(dtype=vec3), count: wp.array(dtype=scalar), cen: wp.array(dtype=vec3),
                          rad: wp.array(dtype=scalar)):
        c = wp.tid()
        cen[c] = acc[c] / count[c]
        rad[c] = scalar(0.0)

    @wp.kernel(module="unique")
    def capsule_radii(x: wp.array(dtype=vec3), node_capsule: wp.array(dtype=int), cen: wp.array(dtype=vec3),
                      rad: wp.array(dtype=scalar)):
        i = wp.tid()
        c = node_capsule[i]
        wp.atomic_max(rad, c, wp.length(x[i] - cen[c]))

    @wp.kernel(module="unique")
    def tri_bounds(x: wp.array(dtype=vec3), tris: wp.array2d(dtype=int), tri_capsule: wp.array(dtype=int),
                   lo: wp.array(dtype=wp.vec3f), hi: wp.array(dtype=wp.vec3f), hmax: wp.array(dtype=wp.float32)):
        """fp32 boxes of the quadrature triangles, rounded outward (by 1e-6 (1 + |coordinate|), far above fp32's
        6e-8 relative rounding), and each capsule's longest current edge (rounded up as much), the reach of
        the queries between capsules."""
        t = wp.tid()
        x0 = x[tris[t, 0]]
        x1 = x[tris[t, 1]]
        x2 = x[tris[t, 2]]
        h = wp.max(wp.length(x1 - x0), wp.max(wp.length(x2 - x1), wp.length(x0 - x2)))
        l = wp.min(x0, wp.min(x1, x2))
        u = wp.max(x0, wp.max(x1, x2))
        lf = wp.vec3f(wp.float32(l[0]), wp.float32(l[1]), wp.float32(l[2]))
        uf = wp.vec3f(wp.float32(u[0]), wp.float32(u[1]), wp.float32(u[2]))
        big = wp.max(wp.max(wp.abs(lf[0]), wp.abs(lf[1])), wp.max(wp.abs(lf[2]), wp.max(wp.abs(uf[0]),
                     wp.max(wp.abs(uf[1]), wp.abs(uf[2])))))
        pad = wp.float32(1.0e-6) * (wp.float32(1.0) + big)
        lo[t] = lf - wp.vec3f(pad, pad, pad)
        hi[t] = uf + wp.vec3f(pad, pad, pad)
        wp.atomic_max(hmax, tri_capsule[t], wp.float32(h) * wp.float32(1.000001) + wp.float32(1.0e-6))

    @wp.kernel(module="unique")
    def to_points(x: wp.array(dtype=vec3), pts: wp.array(dtype=wp.vec3f)):
        i = wp.tid()
        p = x[i]
        pts[i] = wp.vec3f(wp.float32(p[0]), wp.float32(p[1]), wp.float32(p[2]))

    @wp.kernel(module="unique")
    def node_gaps(x: wp.array(dtype=vec3), node_capsule: wp.array(dtype=int), meshes: wp.array(dtype=wp.uint64),
                  edge: wp.array(dtype=wp.float32), max_dist: wp.float32, n_img: int, A: mat33, A_inv: mat33,
                  cen: wp.array(dtype=vec3), rad: wp.array(dtype=scalar), gap: wp.array(dtype=scalar),
                  partner: wp.array(dtype=int), ratio: wp.array(dtype=scalar), ratio_partner: wp.array(dtype=int)):
        i = wp.tid()
        a = node_capsule[i]
        q = x[i]
        best = max_dist
        who = int(-1)
        best_r = max_dist
        who_r = int(-1)
        for b in range(meshes.shape[0]):
            for m in range(n_img):
                t, bound, primary = image(q, a, b, m, n_img, A, A_inv, cen[b], rad[b])
                # skip an image beyond every distance found so far, in either measure
                if not primary and not (wp.float32(bound) > best_r * edge[b] and wp.float32(bound) > best):
                    qs = q - t
                    p = wp.vec3f(wp.float32(qs[0]), wp.float32(qs[1]), wp.float32(qs[2]))
                    r = wp.mesh_query_point_no_sign(meshes[b], p, max_dist)
                    if r.result:
                        c = wp.mesh_eval_position(meshes[b], r.face, r.u, r.v)
                        d = wp.length(c - p)
                        if d < best:
                            best = d
                            who = b
                        if d / edge[b] < best_r:  # in the partner's (the source's) edge lengths
                            best_r = d / edge[b]
                            who_r = b
        gap[i] = scalar(best)
        partner[i] = who
        ratio[i] = scalar(best_r)
        ratio_partner[i] = who_r

    @wp.kernel(module="unique")
    def repulsion_forces(x: wp.array(dtype=vec3), node_capsule: wp.array(dtype=int), meshes: wp.array(dtype=wp.uint64),
                         area: wp.array(dtype=scalar), strength: wp.array(dtype=scalar), delta: scalar, n_img: int,
                         A: mat33, A_inv: mat33, cen: wp.array(dtype=vec3), rad: wp.array(dtype=scalar),
                         F: wp.array(dtype=vec3)):
        """F[i] += strength[a] area[i] (delta - d) / delta^2 e for every other capsule's surface within
        delta of node i (d its distance, e the unit vector from the closest point to the node)."""
        i = wp.tid()
        a = node_capsule[i]
        q = x[i]
        acc = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
        for b in range(meshes.shape[0]):
            for m in range(n_img):
                t, bound, primary = image(q, a, b, m, n_img, A, A_inv, cen[b], rad[b])
                if not primary and bound <= delta:
                    qs = q - t
                    p = wp.vec3f(wp.float32(qs[0]), wp.float32(qs[1]), wp.float32(qs[2]))
                    r = wp.mesh_query_point_no_sign(meshes[b], p, wp.float32(delta))
                    if r.result:
                        c = wp.mesh_eval_position(meshes[b], r.face, r.u, r.v)
                        e = vec3(scalar(p[0] - c[0]), scalar(p[1] - c[1]), scalar(p[2] - c[2]))
                        d = wp.length(e)
                        if d < delta and d > scalar(0.0):
                            acc += e * (strength[a] * area[i] * (delta - d) / (delta * delta * d))
        F[i] = F[i] + acc

    return SimpleNamespace(to_points=to_points, tri_bounds=tri_bounds, node_gaps=node_gaps, repulsion_forces=repulsion_forces,
                           image=image, capsule_sums=capsule_sums, capsule_centroids=capsule_centroids,
                           capsule_radii=capsule_radii)


def launch_to_points(k, x, pts):
    wp.launch(k.to_points, dim=pts.shape[0], device=pts.device, inputs=[x], outputs=[pts])


def launch_tri_bounds(k, x, tris, tri_capsule, lo, hi, hmax):
    """lo, hi (nt,): the triangles' outward-rounded fp32 boxes; hmax (nc,): each capsule's longest edge."""
    hmax.zero_()
    wp.launch(k.tri_bounds, dim=tris.shape[0], device=x.device, inputs=[x, tris, tri_capsule], outputs=[lo, hi, hmax])


def launch_repulsion(k, x, node_capsule, meshes, area, strength, delta, img, F):
    wp.launch(k.repulsion_forces, dim=x.shape[0], device=x.device,
              inputs=[x, node_capsule, meshes, area, strength, delta, img.n_img, img.A, img.A_inv, img.cen, img.rad],
              outputs=[F])


def launch_node_gaps(k, x, node_capsule, meshes, edge, max_dist, img, gap, partner, ratio, ratio_partner):
    wp.launch(k.node_gaps, dim=x.shape[0], device=x.device,
              inputs=[x, node_capsule, meshes, edge, wp.float32(max_dist), img.n_img, img.A, img.A_inv, img.cen, img.rad],
              outputs=[gap, partner, ratio, ratio_partner])


def launch_bounds(k, x, node_capsule, acc, count, cen, rad):
    """cen, rad (nc,): each capsule's node centroid and largest node distance from it."""
    acc.zero_()
    wp.launch(k.capsule_sums, dim=x.shape[0], device=x.device, inputs=[x, node_capsule], outputs=[acc])
    wp.launch(k.capsule_centroids, dim=acc.shape[0], device=x.device, inputs=[acc, count], outputs=[cen, rad])
    wp.launch(k.capsule_radii, dim=x.shape[0], device=x.device, inputs=[x, node_capsule, cen], outputs=[rad])
