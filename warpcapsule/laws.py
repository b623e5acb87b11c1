"""Membrane laws: the registry that maps a scene's `membrane.law` to kernel parameters.

Units: tensions in mu k a, so the membrane modulus is Eh = 1 / G with G = mu k a / (E h) (seed §4).
Every law is normalised to the same small-deformation shear modulus Gs = Eh / 3, the value of the
seed's law (2.13) (Eh is then the surface Young modulus of the seed's law, whose surface Poisson
ratio is 1/2): so G means the same thing for every law.

  seed         (2.13), W = Eh/3 (A1^2 - A1 + A2): Gs = Eh/3, area modulus Ks = Eh.
  skalak       (2.14) with B = 2 Gs = 2 Eh / 3 and C = C_ratio * B (scene key membrane.C, default 1:
               then Ks = B/2 + C = Eh and the law agrees with the seed's to first order); red-cell
               membranes have C_ratio >> 1 (nearly area-incompressible).
  neo-hookean  W = Gs/2 (I1 + 1/(I2 + 1) - 1) = Gs/2 (2 A2 + e^{-2 A1} - 1): Ks = 3 Gs = Eh
               (an incompressible thin rubber sheet).

Small-deformation constants (2.11): alpha1 = 0 (no prestress), alpha2 = Ks - Gs, alpha3 = Gs; the
theory module takes them from here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Law:
    name: str
    id: int  # branch in kernels/common.py
    doc: str

    def params(self, G: float, C: float = 1.0) -> tuple:
        Eh = 1.0 / G
        if self.name == "seed":
            return (Eh, 0.0, 0.0, 0.0)
        if self.name == "skalak":
            B = 2.0 * Eh / 3.0
            return (B, C * B, 0.0, 0.0)
        return (Eh / 3.0, 0.0, 0.0, 0.0)

    def alphas(self, G: float, C: float = 1.0) -> tuple:
        """(alpha1, alpha2, alpha3) of (2.11) in units of mu k a."""
        Eh = 1.0 / G
        Gs = Eh / 3.0
        Ks = Eh if self.name != "skalak" else Gs + C * 2.0 * Gs
        return (0.0, Ks - Gs, Gs)

    # NumPy twins of kernels/common.py: law_dW, law_W
    def dW(self, p, A1, A2):
        A1 = np.asarray(A1, dtype=np.float64)
        A2 = np.asarray(A2, dtype=np.float64)
        if self.name == "seed":
            return p[0] / 3.0 * (2.0 * A1 - 1.0), np.full_like(A1, p[0] / 3.0)
        if self.name == "skalak":
            e2 = np.exp(2.0 * A1)
            return -0.5 * p[0] * e2 + 0.5 * p[1] * (e2 - 1.0) * e2, p[0] * (A2 + 0.5)
        return -p[0] * np.exp(-2.0 * A1), np.full_like(A1, p[0])

    def W(self, p, A1, A2):
        if self.name == "seed":
            return p[0] / 3.0 * (A1 * A1 - A1 + A2)
        if self.name == "skalak":
            e2 = np.exp(2.0 * A1)
            return 0.25 * p[0] * (2.0 * A2 * (A2 + 1.0) + 1.0 - e2) + 0.125 * p[1] * (e2 - 1.0) ** 2
        return 0.5 * p[0] * (2.0 * A2 + np.exp(-2.0 * A1) - 1.0)

    def principal_tensions(self, p, l1, l2):
        """(T1, T2) for principal stretches l1, l2 (eq. 2.10 in principal axes)."""
        l1 = np.asarray(l1, dtype=np.float64)
        l2 = np.asarray(l2, dtype=np.float64)
        J = l1 * l2
        A1 = np.log(J)
        A2 = 0.5 * (l1**2 + l2**2 - 2.0)
        w1, w2 = self.dW(p, A1, A2)
        return (w1 + w2 * l1**2) / J, (w1 + w2 * l2**2) / J


LAWS = {
    "seed": Law("seed", 0, "eq. (2.13): the small-deformation law of a thin incompressible shell"),
    "skalak": Law("skalak", 1, "eq. (2.14), Skalak et al. (1973); membrane.C = C/B"),
    "neo-hookean": Law("neo-hookean", 2, "incompressible neo-Hookean thin sheet"),
}


def get(name: str) -> Law:
    try:
        return LAWS[name]
    except KeyError:
        raise ValueError(f"membrane.law = {name!r}: allowed values are {', '.join(map(repr, LAWS))}") from None
