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
  node_geometry:  A_i = sum of a third of its triangles' areas (quadrature weights), n_i their
                  area-weighted normal (a gather over the node's triangles: deterministic)

Rigid motions are in the kernel of D (PV = -4 pi u); on the unit sphere a linear field E . x
(E symmetric, traceless) has D[E . x] = (16 pi / 5) E . x, so PV = -(4 pi / 5) E . x and a drop's
surface velocity in a strain is 5 / (2 lambda + 3) E . x (tests/test_double_layer.py).
"""

import functools
from types import SimpleNamespace

import warp as wp

from . import common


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
    def dl_subtracted(x: wp.array(dtype=vec3), area: wp.array(dtype=scalar), normal: wp.array(dtype=vec3),
                      node_capsule: wp.array(dtype=int), w: wp.array(dtype=vec3), out: wp.array(dtype=vec3)):
        """out[i] = sum over the nodes j != i of i's own capsule of A_j (w_j - w_i) . T(x_j - x_i) . n_j."""
        i = wp.tid()
        xi = x[i]
        wi = w[i]
        c = node_capsule[i]
        acc = vec3(zero, zero, zero)
        for j in range(x.shape[0]):
            if j != i and node_capsule[j] == c:
                r = x[j] - xi
                r2 = wp.dot(r, r)
                r5 = r2 * r2 * wp.sqrt(r2)
                acc += r * (-six * area[j] * wp.dot(w[j] - wi, r) * wp.dot(r, normal[j]) / r5)
        out[i] = acc

    return SimpleNamespace(node_geometry=node_geometry, dl_subtracted=dl_subtracted)


def launch_node_geometry(k, x, tris, tri_weight, node_tri_start, node_tri, area, normal):
    wp.launch(k.node_geometry, dim=x.shape[0], device=x.device, inputs=[x, tris, tri_weight, node_tri_start, node_tri],
              outputs=[area, normal])


def launch_dl_subtracted(k, x, area, normal, node_capsule, w, out):
    wp.launch(k.dl_subtracted, dim=x.shape[0], device=x.device, inputs=[x, area, normal, node_capsule, w], outputs=[out])
