"""First-order small-deformation theory of Barthes-Biesel & Rallison (1981), seed §4.1 (eqs. 4.1-4.4).

Material points of a spherical capsule (radius a) in simple shear u = k (y, 0, 0):
  x = x' + K(t) [y', x', 0] + 2 I(t) (x' y' / (a |x'|)) [x', y', 0],   dx'/dt = (k/2) [[0,1,0],[-1,0,0],[0,0,0]] x'
  dK/dt = 5/(2 lam + 3) (1/2 + L/5 + (2/5)(3 lam + 2)/(19 lam + 16) M),   dI/dt = 2/(19 lam + 16) M
  L = [4 (a2 + a3) J - (6 a2 + 10 a3) K] / (mu k a),  M = [-4 (a1 + 2 a2 + 2 a3) J + (12 a2 + 16 a3) K] / (mu k a)
with J = I + K and time in 1/k. On the xy-trace r = a [1 + J sin 2 phi] to first order, so the theory's
D_xy = J(t) at inclination pi/4; at steady state (lam = 1, law 2.13) D_xy = 25 G / 4.

With the flow stopped the same system without the 1/2 decays with two rates; in units mu a/(E h)
the relaxation times are 12.08 and 1.358 for lam = 1 and the seed's law (seed §4.8 quotes 12.1 and 1.36).
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from . import laws


def _coefficients(G: float, law: str = "seed", C: float = 1.0, lam: float = 1.0, prestress: float = 0.0):
    a1, a2, a3 = laws.get(law).alphas(G, C, prestress)  # in units mu k a, about the initial (inflated) sphere
    # d/dt [K, I] = A [K, I] + b * rate   (J = I + K)
    # L = cLK K + cLI I,  M = cMK K + cMI I
    cLK = 4 * (a2 + a3) - (6 * a2 + 10 * a3)
    cLI = 4 * (a2 + a3)
    cMK = -4 * (a1 + 2 * a2 + 2 * a3) + (12 * a2 + 16 * a3)
    cMI = -4 * (a1 + 2 * a2 + 2 * a3)
    pK = 5.0 / (2 * lam + 3)
    qM = 0.4 * (3 * lam + 2) / (19 * lam + 16)
    r = 2.0 / (19 * lam + 16)
    A = np.array([[pK * (cLK / 5 + qM * cMK), pK * (cLI / 5 + qM * cMI)], [r * cMK, r * cMI]])
    b = np.array([pK * 0.5, 0.0])
    return A, b


def linear_theory(t, G: float, law: str = "seed", C: float = 1.0, lam: float = 1.0, rate=None, y0=(0.0, 0.0),
                  prestress: float = 0.0):
    """K(t), I(t) and D_xy = J(t) = K + I at times t (units 1/k). `rate(t)` is k(t)/k (default 1);
    prestress: membrane.prestress (the alphas about the inflated sphere, laws.Law.alphas)."""
    t = np.asarray(t, dtype=np.float64)
    A, b = _coefficients(G, law, C, lam, prestress)
    rate = (lambda s: 1.0) if rate is None else rate

    def rhs(s, y):
        return A @ y + b * rate(s)

    sol = solve_ivp(rhs, (0.0, float(t.max()) if t.size else 0.0), np.asarray(y0, float), t_eval=np.sort(t),
                    rtol=1e-11, atol=1e-13, method="LSODA")
    order = np.argsort(t)
    K = np.empty_like(t)
    I = np.empty_like(t)
    K[order], I[order] = sol.y[0], sol.y[1]
    return K, I, K + I


def D_theory(t, G: float, **kw):
    return linear_theory(t, G, **kw)[2]


def D_steady(G: float, law: str = "seed", C: float = 1.0, lam: float = 1.0, prestress: float = 0.0) -> float:
    A, b = _coefficients(G, law, C, lam, prestress)
    K, I = np.linalg.solve(A, -b)
    return float(K + I)


def relaxation_times(law: str = "seed", C: float = 1.0, lam: float = 1.0, prestress: float = 0.0):
    """The two relaxation times of the linear theory, in units mu a / (E h) (slow first)."""
    A, _ = _coefficients(1.0, law, C, lam, prestress)  # G = 1: time unit 1/k = mu a / (E h)
    ev = np.linalg.eigvals(A)
    return tuple(sorted((-1.0 / ev.real).tolist(), reverse=True))


def thickness_theory(phi, t, G: float, **kw):
    """h'/h = 1/(l1 l2) around the xy-trace: ln(l1 l2) = 2 x'y' (2J - 3K) / a^2 (seed §4.6).

    phi is the angle of the material point x' on the trace (x' = (cos phi, sin phi, 0))."""
    K, I, J = linear_theory(np.atleast_1d(t), G, **kw)
    phi = np.asarray(phi)
    return np.exp(-np.sin(2 * phi) * (2 * J[-1] - 3 * K[-1]))


def stresslet_theory(t, G: float, **kw):
    """First-order Sigma_xy / Sigma^S_xy (lambda = 1), Sigma^S_xy = (10/3) pi mu a^3 k.

    Derivation (the seed's eq. 4.5 as printed, -(7/10)(L/2 + M/5), tends to 7/8 instead of 1):
    at lambda = 1, Sigma = int Delta f x dS = int T dS (divergence theorem, Delta f = -div_s T). To
    first order T = alpha2 (tr e) P + 2 alpha3 e on the unit sphere, with the strains of the K and I
    fields of (4.1), e_K = 2K P E P and e_I = 2I (n.E.n) P, E = (e_x e_y + e_y e_x)/2. With
    int (n.E.n) P dS = -(8 pi/15) E and int P E P dS = (28 pi/15) E,
        Sigma = (8 pi/15) [(2 alpha2 + 14 alpha3) K - 4 (alpha2 + alpha3) I] E = (8 pi/15)(-5 L - 2 M) E,
    (L, M of eq. 4.4 with J = I + K), so that
        Sigma_xy / Sigma^S_xy = -(4/5) (L/2 + M/5).
    At steady state M = 0 and L = -5/2 (dK/dt = dI/dt = 0), and the ratio is exactly 1, as the seed's
    text says: the prefactor is 4/5, not 7/10.
    """
    t = np.asarray(t, dtype=np.float64)
    K, I, J = linear_theory(t, G, **kw)
    law = kw.get("law", "seed")
    C = kw.get("C", 1.0)
    a1, a2, a3 = laws.get(law).alphas(G, C)
    L = 4 * (a2 + a3) * J - (6 * a2 + 10 * a3) * K
    M = -4 * (a1 + 2 * a2 + 2 * a3) * J + (12 * a2 + 16 * a3) * K
    return -0.8 * (0.5 * L + 0.2 * M)


# --- relaxation of the l-modes of a spherical capsule with bending (issue 15) ---------------------
#
# Derivation (lambda = 1, unit sphere, unstressed: no prestress, time in mu a / (E h)). A membrane
# displacement xi = zeta Y n + psi grad_s Y (Y a spherical harmonic of degree l, L = l (l + 1); the
# toroidal part decouples and bending does not act on it) has the linear strain
#   e = psi grad_s grad_s Y + zeta Y P,   tr e = (2 zeta - L psi) Y,
# the tensions T = alpha2 (tr e) P + 2 alpha3 e (eq. 2.11 without prestress), and the load on the fluid
# f = div_s T - (T : P) n (div_s grad_s grad_s Y = (1 - L) grad_s Y on the unit sphere):
#   f_n = -2 (alpha2 + alpha3)(2 zeta - L psi) - kappa F_l zeta,
#   f_t = 2 (alpha2 + alpha3) zeta - (alpha2 L + 2 alpha3 (L - 1)) psi     (f = f_n Y n + f_t grad_s Y),
# where the bending term is the normal load of the Helfrich energy's second variation about the sphere,
# E_2 = (kappa / 2) F_l int zeta^2 dOmega with F_l = (l - 1)^2 (l + 2)^2 for c0 = 2 (the rest sphere's
# curvature, membrane.spontaneous_curvature = "rest") and (l - 1) l (l + 1)(l + 2) for c0 = 0
# (Milner & Safran 1987; both checked against the discrete energy, tests/test_bending.py). The single
# layer (u = (1 / 8 pi mu) int G . f dS) maps the load to the velocity u = u_n Y n + u_t grad_s Y by
#   [u_n, u_t] = 1 / ((2l - 1)(2l + 1)(2l + 3)) [[2L, 3L], [3, 2L + 3]] [f_n, f_t]
# (the closed form of the quadrature in tests/test_theory_bending.py, to 1e-12). The rates are the
# eigenvalues of mobility x stiffness. At l = 2 without bending they are those of eq. (4.4) (the K, I
# system above): 12.079 and 1.3582 for the seed's law.


def mode_mobility(l: int) -> np.ndarray:
    """2 x 2 single-layer mobility of the (n Y, grad_s Y) pair of degree l on the unit sphere, lambda = 1,
    units a / mu."""
    L = l * (l + 1)
    return np.array([[2.0 * L, 3.0 * L], [3.0, 2.0 * L + 3.0]]) / ((2 * l - 1) * (2 * l + 1) * (2 * l + 3))


def bending_factor(l: int, spontaneous_curvature="rest") -> float:
    """F_l of the bending load -kappa F_l zeta / a^4 about the sphere (see above)."""
    if spontaneous_curvature == "rest" or spontaneous_curvature == 2.0:
        return float((l - 1) ** 2 * (l + 2) ** 2)
    if spontaneous_curvature == 0.0:
        return float((l - 1) * l * (l + 1) * (l + 2))
    raise ValueError(f"spontaneous_curvature = {spontaneous_curvature!r}: the theory has \"rest\" (2) and 0")


def mode_stiffness(l: int, law: str = "seed", C: float = 1.0, bending: float = 0.0,
                   spontaneous_curvature="rest") -> np.ndarray:
    """[f_n, f_t] = S [zeta, psi] at G = 1 (units E h / a^2); bending = membrane.bending (kappa = beta E h a^2)."""
    _, a2, a3 = laws.get(law).alphas(1.0, C)
    L = l * (l + 1)
    kF = bending * bending_factor(l, spontaneous_curvature) if bending else 0.0
    return np.array([[-4.0 * (a2 + a3) - kF, 2.0 * (a2 + a3) * L],
                     [2.0 * (a2 + a3), -(a2 * L + 2.0 * a3 * (L - 1))]])


def D_steady_bending(G: float, law: str = "seed", C: float = 1.0, bending: float = 0.0,
                     spontaneous_curvature="rest") -> float:
    """First-order steady D_xy with bending (lambda = 1, no prestress): the l = 2 response to the shear's
    strain. On the unit sphere the strain rate E (E_xy = k / 2) gives the surface velocity
    u = Y n + (1/2) grad_s Y with Y = x . E . x / k; the steady shape xi = -(M S)^-1 u (mobility M,
    stiffness S above, time in mu a / (E h), so k = G) is r = 1 + G zeta Y, and in the xy plane Y
    ranges over +-1/2, so D = G zeta / 2. Without bending this is D_steady (25 G / 4 for every law
    here; tests/test_theory_bending.py)."""
    A = mode_mobility(2) @ mode_stiffness(2, law, C, bending, spontaneous_curvature)
    zeta = -np.linalg.solve(A, np.array([1.0, 0.5]))[0]
    return float(0.5 * G * zeta)


def mode_relaxation_times(l: int, law: str = "seed", C: float = 1.0, bending: float = 0.0,
                          spontaneous_curvature="rest") -> tuple:
    """The two relaxation times of the degree-l shape modes (slow first), units mu a / (E h); lambda = 1."""
    ev = np.linalg.eigvals(mode_mobility(l) @ mode_stiffness(l, law, C, bending, spontaneous_curvature))
    return tuple(sorted((-1.0 / ev.real).tolist(), reverse=True))
