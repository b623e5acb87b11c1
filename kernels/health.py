"""Per-step health of the discrete membrane (issue: detect, adapt, report; seed §3 on sawtooth).

Device-side reductions into a few numbers per capsule, so a check costs a few small kernels and one
copy of O(n_capsules) values:
  node_normals     area-weighted normals of the triangles around each node
  triangle_health  per capsule: non-finite node count, smallest area ratio S/S0, smallest cosine of
                   the angle between a triangle's normal and its nodes' normals (negative: folded or
                   inverted; small: the grid no longer resolves the local curvature), largest growth
                   of the aspect ratio |e|^2 / S against the unstressed triangle
  loop_nyquist     per capsule: the grid-scale ("sawtooth") content of the node positions along any
                   xi-line (ring) or great circle of two eta-lines: the square root of the fraction of
                   the loop's position energy (about its centroid) in the discrete Fourier modes
                   k = n/2 - 1, n/2, n/2 + 1: a node-to-node pattern in the loop's own frame (radial,
                   tangential, axial) lands there; a smooth shape's content there is exponentially
                   small (warpcapsule.diagnostics.sawtooth is its twin)
  umbrella_*       the same measure on a mesh without grid lines (geodesic): s_i = (L x)_i . n_i, the
                   normal part of the umbrella Laplacian L x_i = x_i - mean of its neighbours, then
                   |(L s)_i| / 3 atomically maxed per capsule (warpcapsule.geodesic.roughness is its twin)
"""

import functools
from types import SimpleNamespace

import warp as wp

from . import common


@functools.cache
def build(scalar):
    T = common.types(scalar)
    vec3 = T.vec3
    zero, one, half = scalar(0.0), scalar(1.0), scalar(0.5)
    tiny = scalar(1e-300 if scalar is wp.float64 else 1e-30)
    two_pi = scalar(6.283185307179586)

    @wp.kernel(module="unique")
    def node_normals(x: wp.array(dtype=vec3), tris: wp.array2d(dtype=int), node_tri_start: wp.array(dtype=int),
                     node_tri: wp.array(dtype=int), n_out: wp.array(dtype=vec3)):
        i = wp.tid()
        acc = vec3(zero, zero, zero)
        for k in range(node_tri_start[i], node_tri_start[i + 1]):
            t = node_tri[k] // 3
            xa = x[tris[t, 0]]
            acc += wp.cross(x[tris[t, 1]] - xa, x[tris[t, 2]] - xa)
        ln = wp.length(acc)
        if ln > zero:
            acc = acc / ln
        n_out[i] = acc

    @wp.kernel(module="unique")
    def triangle_health(x: wp.array(dtype=vec3), tris: wp.array2d(dtype=int), tri_capsule: wp.array(dtype=int),
                        tri_S0: wp.array(dtype=scalar), tri_aspect0: wp.array(dtype=scalar),
                        n_node: wp.array(dtype=vec3), nonfinite: wp.array(dtype=int),
                        hf: wp.array2d(dtype=scalar)):
        """hf[c] = (min S/S0, min cos(normal angle), max aspect growth)."""
        t = wp.tid()
        c = tri_capsule[t]
        xa = x[tris[t, 0]]
        xb = x[tris[t, 1]]
        xc = x[tris[t, 2]]
        bad = 0
        for k in range(3):
            if not (wp.isfinite(xa[k]) and wp.isfinite(xb[k]) and wp.isfinite(xc[k])):
                bad = 1
        if bad == 1:
            wp.atomic_add(nonfinite, c, 1)
            return
        cr = wp.cross(xb - xa, xc - xa)
        S = half * wp.length(cr)
        nt = cr / wp.max(wp.length(cr), tiny)
        cmin = one
        for k in range(3):
            cmin = wp.min(cmin, wp.dot(nt, n_node[tris[t, k]]))
        e = wp.max(wp.max(wp.length_sq(xb - xa), wp.length_sq(xc - xb)), wp.length_sq(xa - xc))
        growth = (e / wp.max(S, tiny)) / tri_aspect0[t]
        wp.atomic_min(hf, c, 0, S / tri_S0[t])
        wp.atomic_min(hf, c, 1, cmin)
        wp.atomic_max(hf, c, 2, growth)

    @wp.kernel(module="unique")
    def loop_nyquist(x: wp.array(dtype=vec3), loop_start: wp.array(dtype=int), loop_nodes: wp.array(dtype=int),
                     loop_capsule: wp.array(dtype=int), out: wp.array(dtype=scalar)):
        """sqrt of the fraction of a closed loop's (mean-free) position energy in the discrete Fourier
        modes k = n/2 - 1, n/2, n/2 + 1 (where node-to-node patterns in the loop's own frame land);
        atomically maxed per capsule."""
        l = wp.tid()
        s0 = loop_start[l]
        n = loop_start[l + 1] - s0
        cen = vec3(zero, zero, zero)
        for j in range(n):
            cen += x[loop_nodes[s0 + j]]
        cen = cen / scalar(n)
        total = zero
        for j in range(n):
            total += wp.length_sq(x[loop_nodes[s0 + j]] - cen)
        if total <= zero:
            return
        high = zero
        for k in range(n // 2 - 1, n - n // 2 + 2):
            re = vec3(zero, zero, zero)
            im = vec3(zero, zero, zero)
            for j in range(n):
                ang = two_pi * scalar(j * k) / scalar(n)
                p = x[loop_nodes[s0 + j]] - cen
                re += p * wp.cos(ang)
                im -= p * wp.sin(ang)
            high += wp.length_sq(re) + wp.length_sq(im)
        wp.atomic_max(out, loop_capsule[l], wp.sqrt(high / (scalar(n) * total)))

    @wp.kernel(module="unique")
    def reset(hf: wp.array2d(dtype=scalar), nonfinite: wp.array(dtype=int), nyquist: wp.array(dtype=scalar)):
        c = wp.tid()
        hf[c, 0] = scalar(1e30)
        hf[c, 1] = one
        hf[c, 2] = zero
        nonfinite[c] = 0
        nyquist[c] = zero

    @wp.kernel(module="unique")
    def umbrella_normal(x: wp.array(dtype=vec3), nbr_start: wp.array(dtype=int), nbr: wp.array(dtype=int),
                        n_node: wp.array(dtype=vec3), s: wp.array(dtype=scalar)):
        i = wp.tid()
        k0 = nbr_start[i]
        k1 = nbr_start[i + 1]
        if k1 == k0:
            return
        m = vec3(zero, zero, zero)
        for k in range(k0, k1):
            m += x[nbr[k]]
        s[i] = wp.dot(x[i] - m / scalar(k1 - k0), n_node[i])

    @wp.kernel(module="unique")
    def umbrella_roughness(s: wp.array(dtype=scalar), nbr_start: wp.array(dtype=int), nbr: wp.array(dtype=int),
                           node_capsule: wp.array(dtype=int), out: wp.array(dtype=scalar)):
        i = wp.tid()
        k0 = nbr_start[i]
        k1 = nbr_start[i + 1]
        if k1 == k0:
            return
        m = zero
        for k in range(k0, k1):
            m += s[nbr[k]]
        wp.atomic_max(out, node_capsule[i], wp.abs(s[i] - m / scalar(k1 - k0)) / scalar(3.0))

    return SimpleNamespace(node_normals=node_normals, triangle_health=triangle_health, loop_nyquist=loop_nyquist,
                           reset=reset, umbrella_normal=umbrella_normal, umbrella_roughness=umbrella_roughness)


def launch_health(k, x, tris, tri_capsule, tri_S0, tri_aspect0, node_tri_start, node_tri, loop_start, loop_nodes,
                  loop_capsule, n_node, nonfinite, hf, nyquist, umbrella=None):
    """Fill nonfinite (n_caps,), hf (n_caps, 3) and nyquist (n_caps,) for positions x. umbrella:
    (nbr_start (n+1,), nbr, node_capsule, s (n,) scratch) for the capsules without grid lines (the
    nodes of the others have no neighbours in this CSR)."""
    wp.launch(k.reset, dim=hf.shape[0], device=x.device, inputs=[], outputs=[hf, nonfinite, nyquist])
    wp.launch(k.node_normals, dim=x.shape[0], device=x.device, inputs=[x, tris, node_tri_start, node_tri],
              outputs=[n_node])
    wp.launch(k.triangle_health, dim=tris.shape[0], device=x.device,
              inputs=[x, tris, tri_capsule, tri_S0, tri_aspect0, n_node], outputs=[nonfinite, hf])
    if loop_start.shape[0] > 1:
        wp.launch(k.loop_nyquist, dim=loop_start.shape[0] - 1, device=x.device,
                  inputs=[x, loop_start, loop_nodes, loop_capsule], outputs=[nyquist])
    if umbrella is not None:
        nbr_start, nbr, node_capsule, s = umbrella
        wp.launch(k.umbrella_normal, dim=x.shape[0], device=x.device, inputs=[x, nbr_start, nbr, n_node], outputs=[s])
        wp.launch(k.umbrella_roughness, dim=x.shape[0], device=x.device, inputs=[s, nbr_start, nbr, node_capsule],
                  outputs=[nyquist])

