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
  3. `all_pairs`: every target node gathers every source (regular rule everywhere). On a GPU,
     `build_far(...).far_tiled`: blocks of TILE threads (one or two targets each) load TILE sources
     at a time into shared memory (wp.tile_load, as in Warp's n-body example) and, when targets are
     few, the sources are split over S thread groups (a 1-D launch of S x threads) whose partial sums
     `reduce_partial` adds in a fixed order (deterministic, no atomics). Sources are padded to a
     multiple of TILE with zero strengths far away. fp64 1/|r| from the hardware's approximate
     reciprocal square root refined by one third-order step (no fp64 divide or square root).
  4. a sparse correction per target, which swaps the regular rule for a better one where the target
     is on or next to the triangle, and assembles u:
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


TILE_SIZE = 128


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
    def all_pairs(
        targets: wp.array(dtype=vec3),
        src_x: wp.array(dtype=vec3),
        src_q: wp.array(dtype=vec3),
        far: wp.array(dtype=vec3),
    ):
        m = wp.tid()
        x0 = targets[m]
        acc = vec3(zero, zero, zero)
        for s in range(src_x.shape[0]):
            acc += stokeslet(src_x[s] - x0, src_q[s])
        far[m] = acc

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
        grad_u: mat33,
        coef: scalar,
        u: wp.array(dtype=vec3),
    ):
        """u = u_inf + coef (far field + the target's near corrections, summed in a fixed order)."""
        m = wp.tid()
        acc = far[m]
        for k in range(near_start[m], near_start[m + 1]):
            acc += contrib[k]
        u[m] = grad_u * x[m] + acc * coef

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
        grad_u: mat33,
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
        u[m] = grad_u * x0 + acc * coef

    @wp.kernel(module="unique")
    def pad_sources(src_x: wp.array(dtype=vec3), src_q: wp.array(dtype=vec3), n_src: int):
        s = wp.tid() + n_src
        far_away = scalar(1.0e6)
        src_x[s] = vec3(far_away, far_away, far_away)
        src_q[s] = vec3(zero, zero, zero)

    return SimpleNamespace(
        pad_sources=pad_sources,
        triangle_sources_fem=triangle_sources_fem,
        triangle_sources_seed=triangle_sources_seed,
        edge_sources=edge_sources,
        all_pairs=all_pairs,
        near_entries=near_entries,
        near_assemble=near_assemble,
        near_correction_seed=near_correction_seed,
        polar=polar,
        regular=regular,
    )


# ---------------------------------------------------------------------------------------------
# the far field on a GPU: tiled, source-split all-pairs sum (pass 3)

RSQRT_MODES = ("native", "fp32")
PER_THREAD = (1, 2)
DEFAULT_PER_THREAD = 2  # chosen by scripts/benchmark.py --variants (docs/performance.md)
DEFAULT_RSQRT = "native"

# fp64 1/|r|: the hardware's approximate fp64 reciprocal square root (PTX rsqrt.approx.ftz.f64, one
# special-function instruction on the double's high word), or on the CPU the exact one
_RSQRT64 = """
#if defined(__CUDA_ARCH__)
    double y;
    asm("rsqrt.approx.ftz.f64 %0, %1;" : "=d"(y) : "d"(d2));
    return y;
#else
    return 1.0 / sqrt(d2);
#endif
"""
# fp32 1/|r|: the approximate reciprocal square root (rsqrtf: MUFU.RSQ, about 2 ulp)
_RSQRT32 = """
#if defined(__CUDA_ARCH__)
    return rsqrtf(d2);
#else
    return 1.0f / sqrtf(d2);
#endif
"""


@wp.func_native(_RSQRT64)
def rsqrt_approx64(d2: wp.float64) -> wp.float64: ...


@wp.func_native(_RSQRT32)
def rsqrt_approx32(d2: wp.float32) -> wp.float32: ...


@functools.cache
def build_far(scalar, per_thread: int = DEFAULT_PER_THREAD, rsqrt: str = DEFAULT_RSQRT):
    """The tiled far-field kernel: blocks of TILE threads, each thread `per_thread` targets, load TILE
    sources at a time into shared memory (wp.tile_load) and gather them (no atomics); the sources are
    split over thread groups (a 1-D launch of splits x threads) whose partial sums `reduce_partial`
    adds in a fixed order, so the result is bitwise reproducible.

    1/|r|: fp32 uses rsqrtf. fp64 starts from an approximation y0 of relative error d (rsqrt =
    "native": the fp64 approximate instruction; "fp32": rsqrtf of the value converted to fp32, two
    conversions per pair) and takes one third-order step y = y0 (1 + e/2 + 3 e^2/8), e = 1 - r^2 y0^2,
    whose truncation error 5 |e|^3 / 16 = 2.5 d^3 is far below fp64 round-off (d = 9.1e-7 measured for
    the fp64 instruction on an H200, 1.2e-7 for rsqrtf; the refined value is within 2.2e-16, tested).
    The pair update acc += q y + r ((r.q) y^3) is 23 fp64 instructions (3 for r, 3 for r.r, 5 for y,
    3 for r.q, 3 for y^3 (r.q), 6 fused multiply-adds: 13 DFMA, 7 DMUL, 3 DADD counted by Nsight
    Compute). Two targets per thread halve the shared-memory loads per pair (docs/performance.md)."""
    if per_thread not in PER_THREAD:
        raise ValueError(f"per_thread = {per_thread!r}: allowed {PER_THREAD}")
    if rsqrt not in RSQRT_MODES:
        raise ValueError(f"rsqrt = {rsqrt!r}: allowed {RSQRT_MODES}")
    T = common.types(scalar)
    vec3 = T.vec3
    zero, half, one = scalar(0.0), scalar(0.5), scalar(1.0)
    c38 = scalar(0.375)
    TILE = TILE_SIZE
    P = per_thread
    fp64 = scalar == wp.float64
    native = rsqrt == "native"

    @wp.func
    def inv_len(d2: scalar):
        if wp.static(fp64):
            y = zero
            if wp.static(native):
                y = rsqrt_approx64(d2)
            else:
                y = wp.float64(rsqrt_approx32(wp.float32(d2)))
            e = one - d2 * y * y
            return y + (y * e) * (half + c38 * e)
        else:
            return rsqrt_approx32(d2)

    @wp.func
    def add_pair(acc: vec3, r: vec3, q: vec3):
        """acc + G(r) . q, G(r) q = q / |r| + r (r.q) / |r|^3 (seed eq. 2.2)."""
        y = inv_len(wp.dot(r, r))
        s = wp.dot(r, q) * (y * y * y)
        return acc + q * y + r * s

    @wp.kernel(module="unique", module_options={"fast_math": True})
    def far_tiled(
        targets: wp.array(dtype=vec3),
        n_targets: int,
        n_thr: int,
        src_x: wp.array(dtype=vec3),
        src_q: wp.array(dtype=vec3),
        tiles_per_split: int,
        partial: wp.array2d(dtype=vec3),
    ):
        g = wp.tid()
        sp = g // n_thr
        i = g - sp * n_thr
        x0 = vec3(zero, zero, zero)
        x1 = vec3(zero, zero, zero)
        if i < n_targets:
            x0 = targets[i]
        if wp.static(P == 2):
            if i + n_thr < n_targets:
                x1 = targets[i + n_thr]
        acc0 = vec3(zero, zero, zero)
        acc1 = vec3(zero, zero, zero)
        n_tiles = src_x.shape[0] // TILE
        k0 = sp * tiles_per_split
        k1 = wp.min(k0 + tiles_per_split, n_tiles)
        for k in range(k0, k1):
            tx = wp.tile_load(src_x, shape=TILE, offset=k * TILE)
            tq = wp.tile_load(src_q, shape=TILE, offset=k * TILE)
            for j in range(0, TILE, 2):
                xa = tx[j]
                qa = tq[j]
                xb = tx[j + 1]
                qb = tq[j + 1]
                if wp.static(P == 2):
                    acc0 = add_pair(acc0, xa - x0, qa)
                    acc1 = add_pair(acc1, xa - x1, qa)
                    acc0 = add_pair(acc0, xb - x0, qb)
                    acc1 = add_pair(acc1, xb - x1, qb)
                else:
                    acc0 = add_pair(acc0, xa - x0, qa)
                    acc1 = add_pair(acc1, xb - x0, qb)
        if wp.static(P == 2):
            partial[sp, i] = acc0
            partial[sp, i + n_thr] = acc1
        else:
            partial[sp, i] = acc0 + acc1

    @wp.kernel(module="unique")
    def reduce_partial(partial: wp.array2d(dtype=vec3), far: wp.array(dtype=vec3)):
        m = wp.tid()
        acc = vec3(zero, zero, zero)
        for sp in range(partial.shape[0]):
            acc += partial[sp, m]
        far[m] = acc

    @wp.kernel(module="unique")
    def inv_len_values(d2: wp.array(dtype=scalar), y: wp.array(dtype=scalar)):
        i = wp.tid()
        y[i] = inv_len(d2[i])

    return SimpleNamespace(TILE=TILE, far_tiled=far_tiled, reduce_partial=reduce_partial,
                           inv_len_values=inv_len_values)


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


def launch_all_pairs(k, targets, src_x, src_q, far):
    wp.launch(k.all_pairs, dim=targets.shape[0], device=targets.device, inputs=[targets, src_x, src_q],
              outputs=[far])


class TiledAllPairs:
    """Launch plan of `build_far(...).far_tiled` for a fixed number of targets and sources (GPU).

    The splits of the sources are chosen so that splits x threads fill the GPU (about `threads`
    threads) when the targets are few; buffers are allocated once."""

    def __init__(self, scalar, n_targets: int, n_src_pad: int, device, per_thread: int = DEFAULT_PER_THREAD,
                 rsqrt: str = DEFAULT_RSQRT, threads: int = 1 << 18):
        self.k = k = build_far(scalar, per_thread, rsqrt)
        self.n_targets = n_targets
        T = k.TILE
        self.n_thr = (n_targets + per_thread * T - 1) // (per_thread * T) * T  # threads per split
        n_tiles = n_src_pad // T
        splits = max(1, min(n_tiles, threads // self.n_thr))
        self.tiles_per_split = (n_tiles + splits - 1) // splits
        self.splits = (n_tiles + self.tiles_per_split - 1) // self.tiles_per_split
        self.partial = wp.zeros((self.splits, per_thread * self.n_thr), dtype=common.types(scalar).vec3,
                                device=device)

    def __call__(self, targets, src_x, src_q, far):
        k = self.k
        wp.launch(k.far_tiled, dim=self.splits * self.n_thr, block_dim=k.TILE, device=targets.device,
                  inputs=[targets, self.n_targets, self.n_thr, src_x, src_q, self.tiles_per_split],
                  outputs=[self.partial])
        wp.launch(k.reduce_partial, dim=self.n_targets, device=targets.device, inputs=[self.partial], outputs=[far])


def padded(n: int) -> int:
    return (n + TILE_SIZE - 1) // TILE_SIZE * TILE_SIZE


def launch_pad_sources(k, src_x, src_q, n_src):
    n_pad = src_x.shape[0] - n_src
    if n_pad > 0:
        wp.launch(k.pad_sources, dim=n_pad, device=src_x.device, inputs=[src_x, src_q, n_src])


def launch_near_correction(k, x, tris, tri_weight, tri_S, corner, tri_q, near_start, near_target, near, gl_s, gl_w,
                           sub_l, contrib, far, grad_u, coef, u):
    if near.shape[0] > 0:
        wp.launch(k.near_entries, dim=near.shape[0], device=x.device,
                  inputs=[x, tris, tri_weight, tri_S, corner, tri_q, near_target, near, gl_s, gl_w, sub_l],
                  outputs=[contrib])
    wp.launch(k.near_assemble, dim=x.shape[0], device=x.device, inputs=[x, near_start, contrib, far, grad_u, coef],
              outputs=[u])


def launch_near_correction_seed(k, x, tris, tri_S, tri_q, elem_tri_start, elem_f, elem_area, node_elem_start,
                                node_elem, gl_s, gl_w, far, grad_u, coef, u):
    wp.launch(k.near_correction_seed, dim=x.shape[0], device=x.device,
              inputs=[x, tris, tri_S, tri_q, elem_tri_start, elem_f, elem_area, node_elem_start, node_elem,
                      gl_s, gl_w, far, grad_u, coef], outputs=[u])
