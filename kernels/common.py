"""Precision-parametrised Warp types, the law dispatch and the Stokeslet, shared by the kernel modules.

Every kernel module builds its kernels with `build(scalar)` for scalar = wp.float64 (default) or
wp.float32; literals inside kernels are typed with that scalar (a bare float literal is fp32).

Strain-energy laws (seed eqs. 2.9-2.14) are defined in kernels/laws.py, each once; `law_W(law, p,
A1, A2)` and `law_dW(...)` select one by its integer id (its index in laws.LAWS) with a loop
unrolled at code generation, so no kernel spells a law. p is the law's vec4 of parameters per
capsule (tension unit mu k a). Stokeslet (2.2): G(r) . f = f / |r| + r (r . f) / |r|^3.
"""


import functools
from types import SimpleNamespace

import warp as wp


@functools.cache
def types(scalar):
    return SimpleNamespace(
        scalar=scalar,
        vec2=wp.types.vector(2, scalar),
        vec3=wp.types.vector(3, scalar),
        vec4=wp.types.vector(4, scalar),
        mat33=wp.types.matrix((3, 3), scalar),
    )


@functools.cache
def build(scalar):
    T = types(scalar)
    vec2, vec3, vec4 = T.vec2, T.vec3, T.vec4
    one = scalar(1.0)

    from . import laws

    built = tuple(law.build(scalar) for law in laws.LAWS)
    W_funcs = tuple(w for w, _ in built)
    dW_funcs = tuple(dw for _, dw in built)

    @wp.func
    def law_dW(law: int, p: vec4, A1: scalar, A2: scalar):
        """(dW/dA1, dW/dA2) of law `law` (its index in kernels/laws.py LAWS) with parameters p."""
        out = vec2(scalar(0.0), scalar(0.0))
        for k in range(wp.static(len(dW_funcs))):
            if law == k:
                out = wp.static(dW_funcs[k])(p, A1, A2)
        return out

    @wp.func
    def law_W(law: int, p: vec4, A1: scalar, A2: scalar):
        out = scalar(0.0)
        for k in range(wp.static(len(W_funcs))):
            if law == k:
                out = wp.static(W_funcs[k])(p, A1, A2)
        return out

    @wp.func
    def stokeslet(r: vec3, f: vec3):
        """G(r) . f with G_ij = delta_ij / |r| + r_i r_j / |r|^3 (seed eq. 2.2)."""
        inv = one / wp.length(r)
        return (f + r * (wp.dot(r, f) * inv * inv)) * inv

    return SimpleNamespace(types=T, law_dW=law_dW, law_W=law_W, stokeslet=stokeslet)


# ---------------------------------------------------------------------------------------------
# a target-parallel launch over several CPU threads


def launch_split(kernel, dim, inputs, outputs, split, pool, device):
    """wp.launch(kernel, dim, inputs, outputs) as len(pool) contiguous chunks of [0, dim) launched at
    once from the thread pool `pool` (a list-like of worker count `pool.n` with `.map`; a Warp CPU
    launch releases the GIL, so the chunks run on separate cores). The arrays at positions `split` of
    inputs + outputs are indexed by the launch index along their first axis and are sliced to each
    chunk; the others are passed whole. Every launch index runs the same code with the same data as
    in a single launch, so the results are identical to the bit. pool None: one plain launch."""
    if pool is None or pool.n < 2 or dim < 2 * pool.n:
        wp.launch(kernel, dim=dim, inputs=inputs, outputs=outputs, device=device)
        return
    args = list(inputs) + list(outputs)
    n_in = len(inputs)
    # one chunk per thread: more, smaller chunks (to even out indices of unequal cost) measured slower
    # on 2 cores, each launch costing its Python overhead (scripts/thread_scaling.py)
    n_chunks = pool.n
    cuts = [dim * k // n_chunks for k in range(n_chunks + 1)]

    def chunk(k):
        a, b = cuts[k], cuts[k + 1]
        part = [v[a:b] if i in split else v for i, v in enumerate(args)]
        wp.launch(kernel, dim=b - a, inputs=part[:n_in], outputs=part[n_in:], device=device)

    pool.map(chunk, range(n_chunks))
