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

The periodic double layer (issue 18 in the box): the stress field of the Stokeslet, T_abc(r) = -6 r_a r_b r_c / r^5
(r = source - target, the sign of kernels/double_layer.py), is a third derivative of the same biharmonic, so the
same split gives (with C_d, C_rr the coefficients of I and r r of S^R above; derived in warpcapsule/ewald.py)

  T^R(r) = B(r) r r r + A(r) (delta r + delta r + delta r),    A = 4 xi^3 / sqrt(pi) exp(-xi^2 r^2),
           B = -(2 / r^4) (3 erfc(xi r) / r + (2 xi / sqrt(pi)) (3 + 2 xi^2 r^2) exp(-xi^2 r^2))
  T^F(k) = -8 pi i [(delta_ab k_c + delta_ac k_b + delta_bc k_a) / k^2 - 2 k_a k_b k_c / k^4]
           (1 + k^2 / 4 xi^2) exp(-k^2 / 4 xi^2)      (r = target - source in the transform: the - sign)

`dl_real_space` sums the subtracted real part, A_j (w_j - wt_i) . T^R(y_j - x_i) . n_j over the sources
within rc (a source on the target, r = 0, left out), `dl_sources` forms the symmetric source strengths
A_j sym(w_j n_j) of the Fourier part, `dl_finish` adds the Fourier part less M_i . wt_i (M_i the Fourier
part of a unit density: the subtraction's share of it).

The spectral Ewald method's two grid passes (Lindbo & Tornberg 2010, J. Comput. Phys. 229, 8994; the
parameters are derived in warpcapsule/ewald.py):
`spread` H(x_g) = sum_j q_j g(x_g - y_j) and `gather` u_i += cell sum_g g(x_i - x_g) U(x_g), with the
Gaussian window g(r) = (2 pi sigma^2)^(-3/2) exp(-r^2 / (2 sigma^2)) on the uniform grid x_g = (i/M1,
j/M2, k/M3) A of the sheared cell, truncated to the index box |i - i0| <= p (periodic indices: images
of the window that overlap are summed). The spread is one thread per source and index row, with
atomic adds (on a GPU their order, hence the last bits, varies from run to run); the gather is one
thread per target, in a fixed order.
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

    @wp.func
    def shift_is_far(g: vec3, widths: vec3, rc: scalar):
        """Whether the cell of an image shift lies further than rc from the target (g: the target's fractional
        coordinates less the shift's; in each lattice direction its distance from [0, 1) times the face
        distance)."""
        far = False
        for k in range(3):
            d = wp.max(zero, wp.max(-g[k], g[k] - one))
            if d * widths[k] > rc:
                far = True
        return far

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
            if shift_is_far(f - shift_n[s], widths, rc):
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

    four_over_sqrt_pi = scalar(2.256758334191025)  # 4 / sqrt(pi)
    two, three = scalar(2.0), scalar(3.0)

    @wp.func
    def dl_real_part(r: vec3, d: vec3, an: vec3, xi: scalar):
        """T^R(r) contracted with d (the density difference) and an (area times normal), r = source - target."""
        R2 = wp.dot(r, r)
        R = wp.sqrt(R2)
        x2 = xi * xi * R2
        e = wp.exp(-x2)
        A = four_over_sqrt_pi * xi * xi * xi * e
        B = -(two / (R2 * R2)) * (three * wp.erfc(xi * R) / R + two_over_sqrt_pi * xi * (three + two * x2) * e)
        rd = wp.dot(r, d)
        rn = wp.dot(r, an)
        return r * (B * rd * rn + A * wp.dot(d, an)) + d * (A * rn) + an * (A * rd)

    @wp.kernel(module="unique")
    def dl_real_space(grid: wp.uint64, xt: wp.array(dtype=vec3), ft: wp.array(dtype=vec3), wt: wp.array(dtype=vec3),
                      ys: wp.array(dtype=vec3), ws: wp.array(dtype=vec3), an: wp.array(dtype=vec3),
                      shifts: wp.array(dtype=vec3), shift_n: wp.array(dtype=vec3), widths: vec3, xi: scalar, rc: scalar,
                      out: wp.array(dtype=vec3), count: wp.array(dtype=int)):
        """out[i] = sum over images t and sources j with 0 < |y_j + t - x_i| < rc of (ws_j - wt_i) . T^R . an_j
        (the image skipping of real_space)."""
        i = wp.tid()
        p = xt[i]
        f = ft[i]
        wi = wt[i]
        acc = vec3(zero, zero, zero)
        n = int(0)
        rc2 = rc * rc
        rq = rc * scalar(1.0001)
        for s in range(shifts.shape[0]):
            if shift_is_far(f - shift_n[s], widths, rc):
                continue
            c = p - shifts[s]
            query = wp.hash_grid_query(grid, c, rq)
            j = int(0)
            while wp.hash_grid_query_next(query, j):
                r = ys[j] - c
                r2 = wp.dot(r, r)
                if r2 < rc2 and r2 > zero:
                    acc += dl_real_part(r, ws[j] - wi, an[j], xi)
                    n += 1
        out[i] = acc
        count[i] = n

    half_ = scalar(0.5)

    @wp.kernel(module="unique")
    def dl_sources(w: wp.array(dtype=vec3), an: wp.array(dtype=vec3), sd: wp.array(dtype=vec3),
                   so: wp.array(dtype=vec3)):
        """The symmetric part of w an^T: sd its diagonal, so its (xy, xz, yz) entries."""
        j = wp.tid()
        a = w[j]
        b = an[j]
        sd[j] = vec3(a[0] * b[0], a[1] * b[1], a[2] * b[2])
        so[j] = vec3(half_ * (a[0] * b[1] + a[1] * b[0]), half_ * (a[0] * b[2] + a[2] * b[0]),
                     half_ * (a[1] * b[2] + a[2] * b[1]))

    @wp.kernel(module="unique")
    def dl_finish(four: wp.array(dtype=vec3), md: wp.array(dtype=vec3), mo: wp.array(dtype=vec3),
                  wt: wp.array(dtype=vec3), out: wp.array(dtype=vec3)):
        """out += four - M . wt, M symmetric with diagonal md and (xy, xz, yz) entries mo."""
        i = wp.tid()
        w = wt[i]
        d = md[i]
        o = mo[i]
        mw = vec3(d[0] * w[0] + o[0] * w[1] + o[1] * w[2], o[0] * w[0] + d[1] * w[1] + o[2] * w[2],
                  o[1] * w[0] + o[2] * w[1] + d[2] * w[2])
        out[i] = out[i] + four[i] - mw

    @wp.kernel(module="unique")
    def add_scaled(a: wp.array(dtype=vec3), s: scalar, out: wp.array(dtype=vec3)):
        i = wp.tid()
        out[i] = out[i] + s * a[i]

    @wp.func
    def window_offset(f: vec3, m: wp.vec3i):
        """The lowest index of the window box around fractional position f (per axis, before wrapping)."""
        return wp.vec3i(int(wp.floor(f[0] * scalar(m[0]))), int(wp.floor(f[1] * scalar(m[1]))),
                        int(wp.floor(f[2] * scalar(m[2]))))

    @wp.func
    def window_z(f: vec3, base: wp.vec3i, m: wp.vec3i, p: wp.vec3i, lz: scalar, inv_2s2: scalar):
        """The z factors of the window along a column (see `spread`): the first index k0 = base_z - p_z,
        the ratio e2 = exp(-2 c zc dz) and its power e2^(-p_z) at the column's first point."""
        dz = lz / scalar(m[2])
        zc = (scalar(base[2]) / scalar(m[2]) - f[2]) * lz
        return (base[2] - p[2], wp.exp(-scalar(2.0) * inv_2s2 * zc * dz),
                wp.exp(scalar(2.0) * inv_2s2 * zc * dz * scalar(p[2])), zc)

    @wp.kernel(module="unique")
    def spread(fs: wp.array(dtype=vec3), q: wp.array(dtype=vec3), a: mat33, m: wp.vec3i, p: wp.vec3i,
               inv_2s2: scalar, norm: scalar, e3: wp.array(dtype=scalar), lo: int, hi: int,
               h: wp.array4d(dtype=scalar)):
        """h[c, i, j, k] += q_c norm exp(-|x_g - y|^2 inv_2s2) over the window box of source j; thread
        (j, row) takes one index i of the box. The lattice's third vector is (0, 0, Lz) and the others
        have no z part (warpcapsule.ewald.Lattice), so with z = zc + tau dz along a column (zc in (-dz, 0] the
        offset of the source's own grid plane, tau in [-p_z, p_z]) the window factors as
        exp(-c(|x_xy|^2 + zc^2)) exp(-2 c zc dz)^tau e3[tau + p_z], e3 = exp(-c tau^2 dz^2) a table (fast
        Gaussian gridding: one exp per column; the power's rounding grows as |tau|, and every factor
        stays within exp(+-2 c dz^2 p_z) or the window's own range, so fp32 neither overflows nor
        underflows to inf * 0). Only grid planes lo <= i < hi are written (a CPU thread's slab: each
        grid point then receives its sources in source order, as in one launch)."""
        j, row = wp.tid()
        a0, a1 = a[0], a[1]
        lz = a[2][2]
        f = fs[j]
        base = window_offset(f, m)
        i = base[0] - p[0] + row
        qj = q[j]
        di = scalar(i) / scalar(m[0]) - f[0]
        ii = ((i % m[0]) + m[0]) % m[0]
        if ii < lo or ii >= hi:
            return
        k0, e2, pw0, zc = window_z(f, base, m, p, lz, inv_2s2)
        for jj in range(base[1] - p[1], base[1] + p[1] + 1):
            dj = scalar(jj) / scalar(m[1]) - f[1]
            jw = ((jj % m[1]) + m[1]) % m[1]
            x = di * a0 + dj * a1  # s A in the xy plane
            e1 = norm * wp.exp(-(wp.dot(x, x) + zc * zc) * inv_2s2)
            pw = pw0
            for t in range(2 * p[2] + 1):
                kk = k0 + t
                kw = ((kk % m[2]) + m[2]) % m[2]
                g = e1 * pw * e3[t]
                wp.atomic_add(h, 0, ii, jw, kw, g * qj[0])
                wp.atomic_add(h, 1, ii, jw, kw, g * qj[1])
                wp.atomic_add(h, 2, ii, jw, kw, g * qj[2])
                pw = pw * e2

    @wp.kernel(module="unique")
    def gather(ft: wp.array(dtype=vec3), a: mat33, m: wp.vec3i, p: wp.vec3i, inv_2s2: scalar, norm: scalar,
               e3: wp.array(dtype=scalar), u_grid: wp.array4d(dtype=scalar), out: wp.array(dtype=vec3)):
        """out[i] += norm sum_g exp(-|x_i - x_g|^2 inv_2s2) u_grid[:, g] over the window box of target i
        (the window factored as in `spread`)."""
        t_ = wp.tid()
        a0, a1 = a[0], a[1]
        lz = a[2][2]
        f = ft[t_]
        base = window_offset(f, m)
        k0, e2, pw0, zc = window_z(f, base, m, p, lz, inv_2s2)
        acc = vec3(zero, zero, zero)
        for i in range(base[0] - p[0], base[0] + p[0] + 1):
            di = scalar(i) / scalar(m[0]) - f[0]
            ii = ((i % m[0]) + m[0]) % m[0]
            for jj in range(base[1] - p[1], base[1] + p[1] + 1):
                dj = scalar(jj) / scalar(m[1]) - f[1]
                jw = ((jj % m[1]) + m[1]) % m[1]
                x = di * a0 + dj * a1
                e1 = wp.exp(-(wp.dot(x, x) + zc * zc) * inv_2s2)
                pw = pw0
                for t in range(2 * p[2] + 1):
                    kk = k0 + t
                    kw = ((kk % m[2]) + m[2]) % m[2]
                    g = e1 * pw * e3[t]
                    acc += g * vec3(u_grid[0, ii, jw, kw], u_grid[1, ii, jw, kw], u_grid[2, ii, jw, kw])
                    pw = pw * e2
        out[t_] = out[t_] + norm * acc

    return SimpleNamespace(wrap=wrap, real_space=real_space, add_scaled=add_scaled, real_part=real_part,
                           spread=spread, gather=gather, dl_real_part=dl_real_part, dl_real_space=dl_real_space,
                           dl_sources=dl_sources, dl_finish=dl_finish)


def launch_wrap(k, x, a_inv, a, frac, y):
    wp.launch(k.wrap, dim=x.shape[0], device=x.device, inputs=[x, a_inv, a], outputs=[frac, y])


def launch_real_space(k, grid, xt, ft, ys, q, shifts, shift_n, widths, xi, rc, u, count, pool=None):
    """pool: CPU threads (warpcapsule.threads), each taking a contiguous block of targets."""
    common.launch_split(k.real_space, xt.shape[0], [grid, xt, ft, ys, q, shifts, shift_n, widths, xi, rc], [u, count],
                        {1, 2, 10, 11}, pool, xt.device)


def launch_dl_real_space(k, grid, xt, ft, wt, ys, ws, an, shifts, shift_n, widths, xi, rc, out, count, pool=None):
    """The subtracted real-space double layer (pool: CPU threads, each a contiguous block of targets)."""
    common.launch_split(k.dl_real_space, xt.shape[0], [grid, xt, ft, wt, ys, ws, an, shifts, shift_n, widths, xi, rc],
                        [out, count], {1, 2, 3, 12, 13}, pool, xt.device)


def launch_dl_sources(k, w, an, sd, so):
    wp.launch(k.dl_sources, dim=w.shape[0], device=w.device, inputs=[w, an], outputs=[sd, so])


def launch_dl_finish(k, four, md, mo, wt, out):
    wp.launch(k.dl_finish, dim=out.shape[0], device=out.device, inputs=[four, md, mo, wt], outputs=[out])


def launch_add_scaled(k, a, s, out):
    """out += s a."""
    wp.launch(k.add_scaled, dim=out.shape[0], device=out.device, inputs=[a, s], outputs=[out])


def launch_spread(k, fs, q, a, m, p, inv_2s2, norm, e3, h, pool=None):
    """h (zeroed by the caller) += the windows of the sources; m, p: wp.vec3i grid size and half-width;
    e3: the window's z table exp(-c tau^2 dz^2), tau = -p_z..p_z. pool: CPU threads (warpcapsule.threads),
    each writing one slab of grid planes i, so the sums are those of one thread to the bit."""
    dim = (fs.shape[0], 2 * p[0] + 1)
    if pool is None or pool.n < 2 or m[0] < 2 * pool.n:
        wp.launch(k.spread, dim=dim, device=fs.device, inputs=[fs, q, a, m, p, inv_2s2, norm, e3, 0, m[0]], outputs=[h])
        return
    cuts = [m[0] * c // pool.n for c in range(pool.n + 1)]
    pool.map(lambda c: wp.launch(k.spread, dim=dim, device=fs.device,
                                 inputs=[fs, q, a, m, p, inv_2s2, norm, e3, cuts[c], cuts[c + 1]], outputs=[h]),
             range(pool.n))


def launch_gather(k, ft, a, m, p, inv_2s2, norm, e3, u_grid, out, pool=None):
    """out += the windowed grid field at the targets (pool: CPU threads, each a block of targets)."""
    common.launch_split(k.gather, ft.shape[0], [ft, a, m, p, inv_2s2, norm, e3, u_grid], [out], {0, 8}, pool, ft.device)
