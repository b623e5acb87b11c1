"""Precision-parametrised Warp types and the strain-energy laws, shared by the kernel modules.

Every kernel module builds its kernels with `build(scalar)` for scalar = wp.float64 (default) or
wp.float32; literals inside kernels are typed with that scalar (a bare float literal is fp32).

Strain-energy functions W(A1, A2) (seed eqs. 2.9-2.14), per unit unstressed area, with
A1 = ln(l1 l2) and A2 = (l1^2 + l2^2 - 2) / 2. Each law is a branch of `law_dW` (the partial
derivatives, for eq. 2.10) and of `law_W` (the energy, for the energy-consistent forces); its
parameters come in a vec4 `p` per capsule (tension unit mu k a), filled by warpcapsule/laws.py:
  law 0 "seed"        (2.11)-(2.13): W = Eh/3 (A1^2 - A1 + A2)             p = (Eh, -, -, -)
  law 1 "skalak"      (2.14):  W = B/4 [2 A2 (A2 + 1) + 1 - e^{2A1}] + C/8 (e^{2A1} - 1)^2
                                                                              p = (B, C, -, -)
  law 2 "neo-hookean" W = Gs/2 (2 A2 + e^{-2A1} - 1)                          p = (Gs, -, -, -)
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
    half = scalar(0.5)
    two = scalar(2.0)
    three = scalar(3.0)

    @wp.func
    def law_dW(law: int, p: vec4, A1: scalar, A2: scalar):
        """(dW/dA1, dW/dA2) of law `law` with parameters p."""
        w1 = scalar(0.0)
        w2 = scalar(0.0)
        if law == 0:
            w1 = p[0] / three * (two * A1 - one)
            w2 = p[0] / three
        elif law == 1:
            e2 = wp.exp(two * A1)
            w1 = -half * p[0] * e2 + half * p[1] * (e2 - one) * e2
            w2 = p[0] * (A2 + half)
        elif law == 2:
            w1 = -p[0] * wp.exp(-two * A1)
            w2 = p[0]
        return vec2(w1, w2)

    @wp.func
    def law_W(law: int, p: vec4, A1: scalar, A2: scalar):
        w = scalar(0.0)
        if law == 0:
            w = p[0] / three * (A1 * A1 - A1 + A2)
        elif law == 1:
            e2 = wp.exp(two * A1)
            w = scalar(0.25) * p[0] * (two * A2 * (A2 + one) + one - e2) + scalar(0.125) * p[1] * (e2 - one) * (e2 - one)
        elif law == 2:
            w = half * p[0] * (two * A2 + wp.exp(-two * A1) - one)
        return w

    @wp.func
    def stokeslet(r: vec3, f: vec3):
        """G(r) . f with G_ij = delta_ij / |r| + r_i r_j / |r|^3 (seed eq. 2.2)."""
        inv = one / wp.length(r)
        return (f + r * (wp.dot(r, f) * inv * inv)) * inv

    @wp.func
    def outer(a: vec3, b: vec3):
        return wp.outer(a, b)

    return SimpleNamespace(types=T, law_dW=law_dW, law_W=law_W, stokeslet=stokeslet, outer=outer)
