"""Membrane strain-energy laws (seed eqs. 2.9-2.14), each written once: its parameters, its
small-deformation moduli and its Warp functions W(A1, A2) and (dW/dA1, dW/dA2).

A1 = ln(l1 l2), A2 = (l1^2 + l2^2 - 2) / 2 in the principal stretches l1, l2; W per unit unstressed
area; tensions (2.10) T = (1 / l1 l2) [dW/dA1 (I - n n) + dW/dA2 Lambda^2]. Tensions are in units of
mu k a, so the membrane modulus is Eh = 1 / G (G = mu k a / (E h), seed §4). Every law is normalised
to the same small-deformation shear modulus Gs = Eh / 3, the value of the seed's law (2.13), so G
means the same thing for every law.

  seed         (2.13), W = Eh/3 (A1^2 - A1 + A2): Gs = Eh/3, area modulus Ks = Eh.   p = (Eh, -, -, -)
  skalak       (2.14), W = B/4 [2 A2 (A2 + 1) + 1 - e^{2A1}] + C/8 (e^{2A1} - 1)^2 with B = 2 Gs and
               C = (membrane.C) B: Ks = B/2 + C (Eh at membrane.C = 1, where the law agrees with the
               seed's to first order; red-cell membranes have C/B >> 1).               p = (B, C, -, -)
  neo-hookean  W = Gs/2 (2 A2 + e^{-2A1} - 1): Ks = 3 Gs = Eh (incompressible thin rubber).
                                                                                       p = (Gs, -, -, -)
The small-deformation constants of (2.11) are alpha1 = 0 (no prestress), alpha2 = Ks - Gs, alpha3 = Gs.

A law's index in LAWS is its integer id in the kernels; `common.build(scalar).law_W / law_dW`
dispatch on it over this tuple (an unrolled static loop), so a new law is one class here.
"""

import functools

import warp as wp

from . import common


class Seed:
    name = "seed"
    doc = "eq. (2.13): the small-deformation law of a thin incompressible shell"

    @staticmethod
    def params(G: float, C: float = 1.0) -> tuple:
        return (1.0 / G, 0.0, 0.0, 0.0)

    @staticmethod
    def moduli(G: float, C: float = 1.0) -> tuple:
        """(Gs, Ks): small-deformation shear and area-dilation moduli, units mu k a."""
        return (1.0 / (3.0 * G), 1.0 / G)

    @staticmethod
    def build(scalar):
        T = common.types(scalar)
        vec2, vec4 = T.vec2, T.vec4
        one, three = scalar(1.0), scalar(3.0)

        @wp.func
        def W(p: vec4, A1: scalar, A2: scalar):
            return p[0] / three * (A1 * A1 - A1 + A2)

        @wp.func
        def dW(p: vec4, A1: scalar, A2: scalar):
            return vec2(p[0] / three * (scalar(2.0) * A1 - one), p[0] / three)

        return W, dW


class Skalak:
    name = "skalak"
    doc = "eq. (2.14), Skalak et al. (1973); membrane.C = C/B"

    @staticmethod
    def params(G: float, C: float = 1.0) -> tuple:
        B = 2.0 / (3.0 * G)
        return (B, C * B, 0.0, 0.0)

    @staticmethod
    def moduli(G: float, C: float = 1.0) -> tuple:
        Gs = 1.0 / (3.0 * G)
        return (Gs, Gs + 2.0 * C * Gs)

    @staticmethod
    def build(scalar):
        T = common.types(scalar)
        vec2, vec4 = T.vec2, T.vec4
        one, two, half = scalar(1.0), scalar(2.0), scalar(0.5)

        @wp.func
        def W(p: vec4, A1: scalar, A2: scalar):
            e2 = wp.exp(two * A1)
            return scalar(0.25) * p[0] * (two * A2 * (A2 + one) + one - e2) + scalar(0.125) * p[1] * (e2 - one) * (e2 - one)

        @wp.func
        def dW(p: vec4, A1: scalar, A2: scalar):
            e2 = wp.exp(two * A1)
            return vec2(-half * p[0] * e2 + half * p[1] * (e2 - one) * e2, p[0] * (A2 + half))

        return W, dW


class NeoHookean:
    name = "neo-hookean"
    doc = "incompressible neo-Hookean thin sheet"

    @staticmethod
    def params(G: float, C: float = 1.0) -> tuple:
        return (1.0 / (3.0 * G), 0.0, 0.0, 0.0)

    @staticmethod
    def moduli(G: float, C: float = 1.0) -> tuple:
        return (1.0 / (3.0 * G), 1.0 / G)

    @staticmethod
    def build(scalar):
        T = common.types(scalar)
        vec2, vec4 = T.vec2, T.vec4
        one, two, half = scalar(1.0), scalar(2.0), scalar(0.5)

        @wp.func
        def W(p: vec4, A1: scalar, A2: scalar):
            return half * p[0] * (two * A2 + wp.exp(-two * A1) - one)

        @wp.func
        def dW(p: vec4, A1: scalar, A2: scalar):
            return vec2(-p[0] * wp.exp(-two * A1), p[0])

        return W, dW


LAWS = (Seed, Skalak, NeoHookean)  # the order gives the kernels' integer law ids


@functools.cache
def build_values(scalar):
    """A kernel evaluating one law's W and dW at arrays of (A1, A2): the host side's view of a law
    (warpcapsule/laws.py), so that the host never spells a law either."""
    C = common.build(scalar)
    T = C.types

    @wp.kernel(module="unique")
    def law_values(law: int, p: T.vec4, A1: wp.array(dtype=scalar), A2: wp.array(dtype=scalar),
                   W: wp.array(dtype=scalar), dW: wp.array(dtype=T.vec2)):
        i = wp.tid()
        W[i] = C.law_W(law, p, A1[i], A2[i])
        dW[i] = C.law_dW(law, p, A1[i], A2[i])

    return law_values


def launch_law_values(kernel, law: int, p, A1, A2, W, dW):
    wp.launch(kernel, dim=A1.shape[0], device=A1.device, inputs=[law, p, A1, A2], outputs=[W, dW])
