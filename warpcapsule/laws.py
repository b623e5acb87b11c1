"""Membrane laws: the registry behind the scene key `membrane.law`.

Each law is written once, in kernels/laws.py (parameters, small-deformation moduli, W and its
derivatives as Warp functions); this module gives the host's view of it: `LAWS[name]` with its kernel
id, the parameters of a given G and C, the constants (2.11) for the small-deformation theory, and W,
dW and principal tensions at arrays of invariants (evaluated by the kernels themselves, on the CPU).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from .errors import SceneError
from .kernels import laws as klaws


@dataclass(frozen=True)
class Law:
    name: str
    id: int  # the kernels' integer id (index in kernels/laws.py LAWS)
    definition: type  # the class in kernels/laws.py

    @property
    def doc(self) -> str:
        return self.definition.doc

    def params(self, G: float, C: float = 1.0) -> tuple:
        """The kernels' vec4 of parameters (tension unit mu k a)."""
        return tuple(float(v) for v in self.definition.params(G, C))

    def alphas(self, G: float, C: float = 1.0, prestress: float = 0.0) -> tuple:
        """(alpha1, alpha2, alpha3) of (2.11) in units of mu k a, the expansion about the capsule's
        initial state: unprestressed 0, Ks - Gs, Gs. Prestressed by alpha (stretch l0 = 1 + alpha),
        (2.11) gives principal tensions T_i = alpha1 + alpha2 (e1 + e2) + 2 alpha3 e_i for small
        strains e_i about it, so alpha1 = T(l0, l0), the isotropic prestress, and alpha2, alpha3 the
        tangent moduli there (central differences of the law's own tensions, step 1e-5)."""
        Gs, Ks = self.definition.moduli(G, C)
        if prestress == 0.0:
            return (0.0, Ks - Gs, Gs)
        p, l0, h = self.params(G, C), 1.0 + prestress, 1e-5
        T = lambda e1, e2: self.principal_tensions(p, l0 * (1 + e1), l0 * (1 + e2))  # noqa: E731
        a1 = float(T(0.0, 0.0)[0])
        d11 = float((T(h, 0.0)[0] - T(-h, 0.0)[0]) / (2 * h))  # alpha2 + 2 alpha3
        d12 = float((T(0.0, h)[0] - T(0.0, -h)[0]) / (2 * h))  # alpha2
        return (a1, d12, 0.5 * (d11 - d12))

    def _values(self, p, A1, A2):
        A1 = np.atleast_1d(np.asarray(A1, dtype=np.float64))
        A2 = np.broadcast_to(np.asarray(A2, dtype=np.float64), A1.shape).copy()
        shape = A1.shape
        T = wp.types.vector(4, wp.float64)
        dev = "cpu" if wp.is_cpu_available() else wp.get_preferred_device()  # a CUDA-only Warp build too
        a1 = wp.array(A1.ravel(), dtype=wp.float64, device=dev)
        a2 = wp.array(A2.ravel(), dtype=wp.float64, device=dev)
        W = wp.zeros(a1.shape[0], dtype=wp.float64, device=dev)
        dW = wp.zeros(a1.shape[0], dtype=wp.types.vector(2, wp.float64), device=dev)
        klaws.launch_law_values(klaws.build_values(wp.float64), self.id, T(*p), a1, a2, W, dW)
        d = dW.numpy()
        return W.numpy().reshape(shape), d[:, 0].reshape(shape), d[:, 1].reshape(shape)

    def W(self, p, A1, A2) -> np.ndarray:
        return self._values(p, A1, A2)[0]

    def dW(self, p, A1, A2):
        """(dW/dA1, dW/dA2) at arrays A1, A2."""
        _, w1, w2 = self._values(p, A1, A2)
        return w1, w2

    def principal_tensions(self, p, l1, l2):
        """(T1, T2) for principal stretches l1, l2 (eq. 2.10 in principal axes)."""
        l1 = np.asarray(l1, dtype=np.float64)
        l2 = np.asarray(l2, dtype=np.float64)
        J = l1 * l2
        w1, w2 = self.dW(p, np.log(J), 0.5 * (l1**2 + l2**2 - 2.0))
        w1, w2 = w1.reshape(J.shape), w2.reshape(J.shape)
        return (w1 + w2 * l1**2) / J, (w1 + w2 * l2**2) / J


LAWS = {d.name: Law(d.name, i, d) for i, d in enumerate(klaws.LAWS)}


def get(name: str) -> Law:
    try:
        return LAWS[name]
    except KeyError:
        raise SceneError(f"membrane.law = {name!r}: allowed values are {', '.join(map(repr, LAWS))}") from None
