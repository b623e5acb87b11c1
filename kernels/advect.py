"""Marker advection and the seed's optional smoothing (seed §3).

Nodes are Lagrangian markers: dx/dt = u(x) with u the interface velocity (2.1), which already
contains u_inf. Explicit Runge-Kutta stages are built from `axpy_dt` (out = x + h k) and
`accumulate_dt` (out += h k) with h = dt c: the step size dt a device parameter (a one-element fp64
array) and the tableau's c a launch constant, so a captured CUDA graph replays any step size with the
bits of an eager step (dt c in fp64, then rounded to the run's precision, as the host would).
`accumulate` takes h itself (the bending forces' sum, h = 1).

Smoothing: after a step the ring nodes (xi-lines) are repositioned by the five-point formula of
Longuet-Higgins & Cokelet (1976),
  x_j <- (-x_{j-2} + 4 x_{j-1} + 10 x_j + 4 x_{j+1} - x_{j+2}) / 16,
which removes the node-to-node (sawtooth) mode exactly and leaves smooth modes to O(h^4).

Volume constraint (numerics.volume_correction): the discrete single layer is not exactly
solenoidal (the flux of the node velocities through the polyhedron is an O(h^2) discretisation
error, -0.3 % of the volume per unit kt on 24 x 12 at G = 0.05), so the velocity is projected onto
dV/dt = 0 per capsule: u_i <- u_i - alpha g_i with g_i = dV/dx_i = (1/6) sum_t w_t (x_b - x_a) x (x_c - x_a)
over the triangles around node i (the exact gradient of the polyhedral volume) and
alpha = sum g.u / sum g.g, the smallest correction (in the node norm) that conserves the volume.
The time integrator still changes the volume at O(dt^3) per step (V is cubic in x), so after every
step the nodes are moved back onto V = V_0 along the same gradient, x <- x + beta g with
beta = (V_0 - V) / sum g.g (one Newton step; beta is of the size of the integrator's error).
"""


import functools
from types import SimpleNamespace

import warp as wp

from . import common


NONFINITE_NORM = 3.0e38  # max_norm's value where a norm is not finite: finite in fp32 and fp64, far above any tolerance


@functools.cache
def build(scalar):
    T = common.types(scalar)
    vec3 = T.vec3
    sixteenth = scalar(1.0 / 16.0)
    sixth = scalar(1.0 / 6.0)
    big = scalar(NONFINITE_NORM)

    @wp.kernel(module="unique")
    def accumulate(out: wp.array(dtype=vec3), h: scalar, k: wp.array(dtype=vec3)):
        i = wp.tid()
        out[i] = out[i] + k[i] * h

    @wp.kernel(module="unique")
    def axpy_dt(x: wp.array(dtype=vec3), dt: wp.array(dtype=wp.float64), c: wp.float64, k: wp.array(dtype=vec3),
                out: wp.array(dtype=vec3)):
        i = wp.tid()
        out[i] = x[i] + k[i] * scalar(dt[0] * c)

    @wp.kernel(module="unique")
    def accumulate_dt(out: wp.array(dtype=vec3), dt: wp.array(dtype=wp.float64), c: wp.float64,
                      k: wp.array(dtype=vec3)):
        i = wp.tid()
        out[i] = out[i] + k[i] * scalar(dt[0] * c)

    @wp.kernel(module="unique")
    def smooth_rings(x: wp.array(dtype=vec3), xi_p: wp.array(dtype=int), xi_m: wp.array(dtype=int),
                     out: wp.array(dtype=vec3)):
        i = wp.tid()
        p1 = xi_p[i]
        if p1 < 0:
            out[i] = x[i]
            return
        m1 = xi_m[i]
        p2 = xi_p[p1]
        m2 = xi_m[m1]
        out[i] = (x[i] * scalar(10.0) + (x[p1] + x[m1]) * scalar(4.0) - x[p2] - x[m2]) * sixteenth

    @wp.kernel(module="unique")
    def volume_gradient(
        x: wp.array(dtype=vec3),
        u: wp.array(dtype=vec3),
        tris: wp.array2d(dtype=int),
        tri_weight: wp.array(dtype=scalar),
        node_tri_start: wp.array(dtype=int),
        node_tri: wp.array(dtype=int),
        node_capsule: wp.array(dtype=int),
        g: wp.array(dtype=vec3),
        sums: wp.array2d(dtype=scalar),  # (n_caps, 2): sum g.u, sum g.g
    ):
        i = wp.tid()
        xi = x[i]
        acc = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
        for k in range(node_tri_start[i], node_tri_start[i + 1]):
            code = node_tri[k]
            t = code // 3
            c = code - 3 * t
            xb = x[tris[t, (c + 1) % 3]]
            xc = x[tris[t, (c + 2) % 3]]
            acc += wp.cross(xb - xi, xc - xi) * tri_weight[t]
        acc = acc * sixth
        g[i] = acc
        cap = node_capsule[i]
        wp.atomic_add(sums, cap, 0, wp.dot(acc, u[i]))
        wp.atomic_add(sums, cap, 1, wp.dot(acc, acc))

    @wp.kernel(module="unique")
    def volume_project(g: wp.array(dtype=vec3), node_capsule: wp.array(dtype=int), sums: wp.array2d(dtype=scalar),
                       u: wp.array(dtype=vec3)):
        i = wp.tid()
        cap = node_capsule[i]
        u[i] = u[i] - g[i] * (sums[cap, 0] / sums[cap, 1])

    @wp.kernel(module="unique")
    def capsule_volume(x: wp.array(dtype=vec3), tris: wp.array2d(dtype=int), tri_weight: wp.array(dtype=scalar),
                       tri_capsule: wp.array(dtype=int), vol: wp.array(dtype=scalar)):
        t = wp.tid()
        xa = x[tris[t, 0]]
        v = wp.dot(xa, wp.cross(x[tris[t, 1]] - xa, x[tris[t, 2]] - xa)) * tri_weight[t] * sixth
        wp.atomic_add(vol, tri_capsule[t], v)

    @wp.kernel(module="unique")
    def volume_restore(g: wp.array(dtype=vec3), node_capsule: wp.array(dtype=int), sums: wp.array2d(dtype=scalar),
                       vol: wp.array(dtype=scalar), vol0: wp.array(dtype=scalar), x: wp.array(dtype=vec3)):
        i = wp.tid()
        cap = node_capsule[i]
        x[i] = x[i] + g[i] * ((vol0[cap] - vol[cap]) / sums[cap, 1])

    @wp.kernel(module="unique")
    def max_norm(v: wp.array(dtype=vec3), out: wp.array(dtype=scalar)):
        """out[0] = max_i |v_i| (out zeroed before); infinite where any |v_i| is not finite (max skips a NaN,
        as fmax does: a NaN error estimate would read as zero and the step be accepted)."""
        i = wp.tid()
        n = wp.length(v[i])
        if not wp.isfinite(n):
            n = big
        wp.atomic_max(out, 0, n)

    return SimpleNamespace(accumulate=accumulate, axpy_dt=axpy_dt, accumulate_dt=accumulate_dt,
                           smooth_rings=smooth_rings, max_norm=max_norm,
                           volume_gradient=volume_gradient, volume_project=volume_project,
                           capsule_volume=capsule_volume, volume_restore=volume_restore)


def launch_accumulate(k, out, h, v):
    wp.launch(k.accumulate, dim=out.shape[0], device=out.device, inputs=[out, h, v])


def launch_axpy_dt(k, x, dt, c, v, out):
    """out = x + (dt[0] c) v, dt a one-element fp64 device array, c a Python float."""
    wp.launch(k.axpy_dt, dim=x.shape[0], device=x.device, inputs=[x, dt, wp.float64(c), v], outputs=[out])


def launch_accumulate_dt(k, out, dt, c, v):
    """out += (dt[0] c) v."""
    wp.launch(k.accumulate_dt, dim=out.shape[0], device=out.device, inputs=[out, dt, wp.float64(c), v])


def launch_smooth_rings(k, x, xi_p, xi_m, out):
    wp.launch(k.smooth_rings, dim=x.shape[0], device=x.device, inputs=[x, xi_p, xi_m], outputs=[out])


def launch_volume_correction(k, x, u, tris, tri_weight, node_tri_start, node_tri, node_capsule, g, sums):
    """Project u onto dV/dt = 0 per capsule; sums[c] keeps (sum g.u before, sum g.g) for diagnostics."""
    sums.zero_()
    wp.launch(k.volume_gradient, dim=x.shape[0], device=x.device,
              inputs=[x, u, tris, tri_weight, node_tri_start, node_tri, node_capsule], outputs=[g, sums])
    wp.launch(k.volume_project, dim=x.shape[0], device=x.device, inputs=[g, node_capsule, sums], outputs=[u])


def launch_volume_restore(k, x, tris, tri_weight, tri_capsule, node_tri_start, node_tri, node_capsule, g, sums, vol,
                          vol0):
    """Move the nodes back onto each capsule's volume vol0 along the volume gradient (one Newton step)."""
    vol.zero_()
    sums.zero_()
    wp.launch(k.capsule_volume, dim=tris.shape[0], device=x.device, inputs=[x, tris, tri_weight, tri_capsule],
              outputs=[vol])
    wp.launch(k.volume_gradient, dim=x.shape[0], device=x.device,
              inputs=[x, x, tris, tri_weight, node_tri_start, node_tri, node_capsule], outputs=[g, sums])
    wp.launch(k.volume_restore, dim=x.shape[0], device=x.device, inputs=[g, node_capsule, sums, vol, vol0],
              outputs=[x])


def launch_max_norm(k, v, out):
    out.zero_()
    wp.launch(k.max_norm, dim=v.shape[0], device=v.device, inputs=[v], outputs=[out])
