"""The periodic Stokeslet by Ewald splitting (issue 17): the real-space part and the lattice wrap.

Hasimoto (1959) splitting of the Stokeslet S = I/r + r r / r^3 (u = (1 / 8 pi mu) sum S . q) at the
splitting parameter xi, derived in warpcapsule/ewald.py from S = (I grad^2 - grad grad)(-r):

  S^R(r) = (erfc(xi r) / r - (2 xi / sqrt(pi)) exp(-xi^2 r^2)) I
         + (erfc(xi r) / r + (2 xi / sqrt(pi)) exp(-xi^2 r^2)) r r / r^2               (real space)
  S^F(k) = 8 pi (I - k k / k^2) (1 / k^2 + 1 / (4 xi^2)) exp(-k^2 / (4 xi^2))           (Fourier space)

so that S_per(r) = sum_images S^R(r + L n) + (1 / V) sum_{k != 0} S^F(k) exp(i k . r) (Hasimoto's k = 0
convention: zero net force per box), and S^F's value at r = 0, 4 xi / sqrt(pi) I, is the self term.
The lattice is sheared (Lees-Edwards): rows a1 = (Lx, 0, 0), a2 = (dx, Ly, 0), a3 = (0, 0, Lz).

Kernels: `wrap` maps positions into the primary cell (fractional coordinates in [0, 1)); `real_space`
sums S^R over the sources within the cutoff rc of each target and its images, by HashGrid queries
(a grid of the run's precision over the wrapped sources), one query per image shift.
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
    zero, one = scalar(0.0), scalar(1.0)
    two_over_sqrt_pi = scalar(1.1283791670955126)

    @wp.func
    def real_part(r: vec3, q: vec3, xi: scalar):
        """S^R(r) . q."""
        R = wp.length(r)
        a = wp.erfc(xi * R) / R
        b = two_over_sqrt_pi * xi * wp.exp(-(xi * R) * (xi * R))
        return (a - b) * q + (a + b) * (wp.dot(r, q) / (R * R)) * r

    @wp.kernel(module="unique")
    def wrap(x: wp.array(dtype=vec3), a_inv: mat33, a: mat33, frac: wp.array(dtype=vec3), y: wp.array(dtype=vec3)):
        """frac = x A^-1 reduced to [0, 1) (rows of A the lattice vectors), y = frac A."""
        i = wp.tid()
        s = x[i] * a_inv
        s = vec3(s[0] - wp.floor(s[0]), s[1] - wp.floor(s[1]), s[2] - wp.floor(s[2]))
        for c in range(3):
            if s[c] >= one:  # floor's rounding at the upper edge
                s[c] = zero
        frac[i] = s
        y[i] = s * a

    @wp.kernel(module="unique")
    def real_space(grid: wp.uint64, xt: wp.array(dtype=vec3), ft: wp.array(dtype=vec3), ys: wp.array(dtype=vec3),
                   q: wp.array(dtype=vec3), shifts: wp.array(dtype=vec3), shift_n: wp.array(dtype=vec3),
                   widths: vec3, xi: scalar, rc: scalar, u: wp.array(dtype=vec3), count: wp.array(dtype=int)):
        """u[i] = sum over images t and sources j with 0 < |x_i - y_j - t| < rc of S^R . q_j. An image
        shift n whose cell lies further than rc from the target (in each lattice direction, the
        fractional distance of ft - n from [0, 1) times the face distance) is skipped unqueried."""
        i = wp.tid()
        p = xt[i]
        f = ft[i]
        acc = vec3(zero, zero, zero)
        n = int(0)
        rc2 = rc * rc
        rq = rc * scalar(1.0001)
        for s in range(shifts.shape[0]):
            g = f - shift_n[s]
            far = False
            for k in range(3):
                d = wp.max(zero, wp.max(-g[k], g[k] - one))
                if d * widths[k] > rc:
                    far = True
            if far:
                continue
            c = p - shifts[s]
            query = wp.hash_grid_query(grid, c, rq)
            j = int(0)
            while wp.hash_grid_query_next(query, j):
                r = c - ys[j]
                r2 = wp.dot(r, r)
                if r2 < rc2 and r2 > zero:
                    acc += real_part(r, q[j], xi)
                    n += 1
        u[i] = acc
        count[i] = n

    @wp.kernel(module="unique")
    def add_scaled(a: wp.array(dtype=vec3), s: scalar, out: wp.array(dtype=vec3)):
        i = wp.tid()
        out[i] = out[i] + s * a[i]

    return SimpleNamespace(wrap=wrap, real_space=real_space, add_scaled=add_scaled, real_part=real_part)


def launch_wrap(k, x, a_inv, a, frac, y):
    wp.launch(k.wrap, dim=x.shape[0], device=x.device, inputs=[x, a_inv, a], outputs=[frac, y])


def launch_real_space(k, grid, xt, ft, ys, q, shifts, shift_n, widths, xi, rc, u, count, pool=None):
    """pool: CPU threads (warpcapsule.threads), each taking a contiguous block of targets."""
    common.launch_split(k.real_space, xt.shape[0], [grid, xt, ft, ys, q, shifts, shift_n, widths, xi, rc], [u, count],
                        {1, 2, 10, 11}, pool, xt.device)


def launch_add_scaled(k, a, s, out):
    """out += s a."""
    wp.launch(k.add_scaled, dim=out.shape[0], device=out.device, inputs=[a, s], outputs=[out])
