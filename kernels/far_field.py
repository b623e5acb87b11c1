"""The far field of the single layer (seed eqs. 2.1, 3.1-3.5, pass 3 of kernels/single_layer.py): every
target node gathers every point source of the edge-midpoint rule with the Stokeslet (2.2),

  far(x0) = sum_s G(x_s - x0) . q_s,   G(r) q = q / |r| + r (r . q) / |r|^3.

Two kernels compute the same sum:
  `build(scalar).all_pairs`   one thread per target, a plain loop over the sources (the CPU's, and
                              the reference every variant is tested against);
  `build_tiled(scalar, ...)`  the GPU's: blocks of TILE threads (one or two targets each) load TILE
                              sources at a time into shared memory (wp.tile_load, as in Warp's n-body
                              example) and, when targets are few, the sources are split over S thread
                              groups (a 1-D launch of S x threads) whose partial sums `reduce_partial`
                              adds in a fixed order (deterministic, no atomics). Sources are padded to
                              a multiple of TILE with zero strengths far away. fp64 1/|r| from the
                              hardware's approximate reciprocal square root refined by one third-order
                              step (no fp64 divide or square root).
"""


import functools
from types import SimpleNamespace

import warp as wp

from . import common


TILE_SIZE = 128


@functools.cache
def build(scalar):
    C = common.build(scalar)
    vec3 = C.types.vec3
    zero = scalar(0.0)
    stokeslet = C.stokeslet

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
    def pad_sources(src_x: wp.array(dtype=vec3), src_q: wp.array(dtype=vec3), n_src: int):
        s = wp.tid() + n_src
        far_away = scalar(1.0e6)
        src_x[s] = vec3(far_away, far_away, far_away)
        src_q[s] = vec3(zero, zero, zero)

    return SimpleNamespace(all_pairs=all_pairs, pad_sources=pad_sources)


# ---------------------------------------------------------------------------------------------
# mixed precision (--precision mixed): the far field's pairs in fp32, its sums in fp64


@functools.cache
def build_mixed():
    """Kernels of the mixed-precision far field: `to32` rounds fp64 vectors to fp32 (positions and
    strengths, once per evaluation); `all_pairs_mixed` evaluates each pair's Stokeslet in fp32 and adds
    it to an fp64 accumulator (the CPU's); `reduce_partial_mixed` adds the fp32 partial sums of the
    tiled GPU kernel's source splits in fp64. Everything else of a mixed run is fp64."""
    v3f, v3d = wp.vec3f, wp.vec3d
    stokeslet32 = common.build(wp.float32).stokeslet
    z = wp.float64(0.0)

    @wp.func
    def widen(a: wp.vec3f):
        return v3d(wp.float64(a[0]), wp.float64(a[1]), wp.float64(a[2]))

    @wp.kernel(module="unique")
    def to32(a: wp.array(dtype=v3d), b: wp.array(dtype=v3f)):
        i = wp.tid()
        v = a[i]
        b[i] = v3f(wp.float32(v[0]), wp.float32(v[1]), wp.float32(v[2]))

    @wp.kernel(module="unique")
    def all_pairs_mixed(targets: wp.array(dtype=v3f), src_x: wp.array(dtype=v3f), src_q: wp.array(dtype=v3f),
                        far: wp.array(dtype=v3d)):
        m = wp.tid()
        x0 = targets[m]
        acc = v3d(z, z, z)
        for s in range(src_x.shape[0]):
            acc += widen(stokeslet32(src_x[s] - x0, src_q[s]))
        far[m] = acc

    @wp.kernel(module="unique")
    def reduce_partial_mixed(partial: wp.array2d(dtype=v3f), far: wp.array(dtype=v3d)):
        m = wp.tid()
        acc = v3d(z, z, z)
        for sp in range(partial.shape[0]):
            acc += widen(partial[sp, m])
        far[m] = acc

    return SimpleNamespace(to32=to32, all_pairs_mixed=all_pairs_mixed, reduce_partial_mixed=reduce_partial_mixed)


# ---------------------------------------------------------------------------------------------
# the tiled GPU kernel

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
def build_tiled(scalar, per_thread: int = DEFAULT_PER_THREAD, rsqrt: str = DEFAULT_RSQRT):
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


def launch_all_pairs(k, targets, src_x, src_q, far, pool=None):
    """pool: CPU threads (warpcapsule.threads), each taking a contiguous block of targets."""
    common.launch_split(k.all_pairs, targets.shape[0], [targets, src_x, src_q], [far], {0, 3}, pool, targets.device)


def launch_to32(k, a, b, n=None):
    wp.launch(k.to32, dim=a.shape[0] if n is None else n, device=a.device, inputs=[a], outputs=[b])


def launch_all_pairs_mixed(k, targets32, src_x32, src_q32, far, pool=None):
    """pool: CPU threads (warpcapsule.threads), each taking a contiguous block of targets."""
    common.launch_split(k.all_pairs_mixed, targets32.shape[0], [targets32, src_x32, src_q32], [far], {0, 3}, pool,
                        targets32.device)


class TiledAllPairs:
    """Launch plan of `build_tiled(...).far_tiled` for a fixed number of targets and sources (GPU).

    The splits of the sources are chosen so that splits x threads fill the GPU (about `threads`
    threads) when the targets are few; buffers are allocated once."""

    def __init__(self, scalar, n_targets: int, n_src_pad: int, device, per_thread: int = DEFAULT_PER_THREAD,
                 rsqrt: str = DEFAULT_RSQRT, threads: int = 1 << 18):
        self.k = k = build_tiled(scalar, per_thread, rsqrt)
        self.n_targets = n_targets
        T = k.TILE
        self.n_thr = (n_targets + per_thread * T - 1) // (per_thread * T) * T  # threads per split
        n_tiles = n_src_pad // T
        splits = max(1, min(n_tiles, threads // self.n_thr))
        self.tiles_per_split = (n_tiles + splits - 1) // splits
        self.splits = (n_tiles + self.tiles_per_split - 1) // self.tiles_per_split
        self.partial = wp.zeros((self.splits, per_thread * self.n_thr), dtype=common.types(scalar).vec3,
                                device=device)

    def __call__(self, targets, src_x, src_q, far, reduce=None):
        """reduce: the kernel adding the splits' partial sums into far (default the plan's own;
        build_mixed().reduce_partial_mixed for fp32 partials into an fp64 far)."""
        k = self.k
        wp.launch(k.far_tiled, dim=self.splits * self.n_thr, block_dim=k.TILE, device=targets.device,
                  inputs=[targets, self.n_targets, self.n_thr, src_x, src_q, self.tiles_per_split],
                  outputs=[self.partial])
        wp.launch(reduce or k.reduce_partial, dim=self.n_targets, device=targets.device, inputs=[self.partial],
                  outputs=[far])


def padded(n: int) -> int:
    return (n + TILE_SIZE - 1) // TILE_SIZE * TILE_SIZE


def launch_pad_sources(k, src_x, src_q, n_src):
    n_pad = src_x.shape[0] - n_src
    if n_pad > 0:
        wp.launch(k.pad_sources, dim=n_pad, device=src_x.device, inputs=[src_x, src_q, n_src])



def tiled_sources(k, src_x, src_q):
    """Copies of the sources padded to whole tiles (padded(n) entries, the tail far away with zero
    strength), for a TiledAllPairs plan over sources held in unpadded arrays."""
    n = src_x.shape[0]
    sx = wp.zeros(padded(n), dtype=src_x.dtype, device=src_x.device)
    sq = wp.zeros(padded(n), dtype=src_q.dtype, device=src_q.device)
    wp.copy(sx, src_x, count=n)
    wp.copy(sq, src_q, count=n)
    launch_pad_sources(k, sx, sq, n)
    return sx, sq
