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


# --- O(G): the inclination, the normal stress differences and the stresslet by kinematics (issue 19) ------
#
# Derivation (unit sphere, k = 1, mu = 1; E = (e_x e_y + e_y e_x)/2, Omega = (e_x e_y - e_y e_x)/2, so that
# u_inf = (E + Omega) x). Write the first-order displacement of eq. (4.1) for any symmetric traceless
# tensor B as xi = 2 B_K . x' + 2 (x' . B_I . x') x' (BB&R's fields: B_K = K E, B_I = I E); in the
# normal/tangential basis xi = zeta Y n + psi grad_s Y with Y = n . B . n, zeta = 2 J = 2 (K + I), psi = K.
#
# 1. The vorticity's co-rotation. The material point is X = x' + xi(x', t) with dx'/dt = Omega x', so
#    d xi/dt|_x' = E x' + M xi + [Omega xi - (Omega x' . grad) xi] + (terms even in E),
#    M the linear relaxation (the 2 x 2 matrix A of eq. 4.4). The bracket is exact kinematics, linear in
#    xi, and BB&R drop it (it is O(G) beside M xi): for both fields it replaces B by [Omega, B]. With
#    F = (e_x e_x - e_y e_y)/2 (E turned by -45 degrees), [Omega, E] = F and [Omega, F] = -E, so the
#    amplitudes y = (zeta, psi) along E and y' along F obey
#        dy/dt = A y + r b,    dy'/dt = A y' + r y            (r = k(t)/k)
#    (the -r y' that the bracket also adds to dy/dt is O(G^2) beside A y and left out by default: y is
#    BB&R's). No term even in E reaches y' (the only part of the shape not symmetric about the pi/4 line).
#    With `feedback=True` the -r y' is kept, dy/dt = A y + r b - r y': y and y' then carry the whole
#    bracket, and what is left out is even in E (nonlinear strains, E . xi, the load on the deformed
#    shape), which reaches neither amplitude at linear order but changes D by O(G) relative through the
#    second-order shape. At steady state the feedback takes (G tau)^2 / 2 off D to leading order, tau the
#    slow relaxation time in mu a/(E h) (relaxation_times: 7.9, 12.1 and 33.1 at lambda = 0.2, 1 and 5):
#    exactly 0.48 %, 1.1 % and 7.6 % at G = 0.0125 (leading order 0.49, 1.14, 8.6 %). Formally that is
#    beyond the even terms' O(G), but tau^2 makes it the larger at large lambda: runs at lambda = 5 read
#    0.71 % and 1.71 % above the theory with feedback at G = 0.005 and 0.0125 (latlong 24x12; 32x16 the
#    same, 1.70 %), the O(G) residual, and 0.64 % and 6.0 % below the first-order theory (docs/method.md,
#    the lambda section). The feedback also lowers Sigma_xy (0.989, 0.983, 0.960 at steady state) and N1
#    (16.35 G at lambda = 5), and runs at lambda = 5 converge to those values, not to the first order's 1 and
#    19.0 G (Richardson over latlong 24x12, 32x16: 0.9929 and 18.56 G against 0.9927 and 18.52 G at G = 0.005;
#    0.9620 and 16.48 G against 0.9598 and 16.36 G at 0.0125, 48x24 0.9644 and 16.42 G), while it moves theta
#    by under 0.04 % (y' = -A^-1 y at steady state either way; docs/method.md, the lambda section). On the xy-trace r = 1 + J sin 2 phi + J' cos 2 phi, so
#    theta = pi/4 - atan2(J', J) / 2: theta - pi/4 = -6.0625 G at steady state at lambda = 1 for every law
#    here (their linear moduli agree); -3.97 G at lambda = 0.2, -11.29 G at lambda = 3.
# 2. The stresslet from the surface velocity. The particle stresslet is the far-field stresslet of the
#    exterior disturbance flow (Batchelor 1970: true for any viscosity ratio), fixed by the disturbance
#    velocity v on the surface. By the reciprocal theorem with the flow past a fixed rigid sphere in a
#    strain B (surface traction 5 B . n), for v given on the unit sphere
#        Sigma : B = -5 int v . B . n dS,   so   Sigma = -5 int sym(v n) dS,
#    which gives the rigid sphere's (20 pi / 3) E for v = -E x. The deformed surface moves the data
#    onto the sphere (domain perturbation, X = n (1 + h), h = xi . n):
#        v|_{r=1} = -E n + d xi/dt|_x' + (Omega x' . grad) xi - Omega xi - h d(u_s)/dr,
#    u_s the fixed sphere's flow in the strain E, d(u_s)/dr = 5 (E n - (n.E.n) n) at r = 1. With
#    int Y n n dS = (8 pi/15) B and int grad_s Y n dS = (8 pi/5) B a field a Y n + b grad_s Y gives
#    Sigma = -(8 pi / 3)(a + 3 b) B, so (Sigma^S_xy = 10 pi / 3):
#        Sigma_xy / Sigma^S = r - 0.4 (dzeta/dt + 3 dpsi/dt)          (order 1: -(4/5)(L/2 + M/5) of
#                                                                       stresslet_theory at lambda = 1),
#        N1 / Sigma^S = 0.8 (1, 3) . (r y - dy'/dt) = -0.8 (1, 3) . A y'   (order G, transient too),
#        N2 / Sigma^S = -N1 / 2 + (6/7) J  at steady state   (the h term: (80 pi / 7) J E.E, less its trace).
#    Steady (every lambda, every law here): N1 = 19.0 G Sigma^S, N2 = -(29/7) G Sigma^S = -4.143 G Sigma^S
#    (y at steady state, -A^-1 b, does not depend on lambda).
#    The terms not written are even in E (nonlinear strains, the geometry of the load) and reach neither
#    theta nor N1 at O(G); at steady state they reach no stresslet term at O(G) at all, because the
#    second-order displacement does not move in the lab frame. So N1, N2 and theta - pi/4 at O(G) depend
#    on the membrane law only through its linear moduli (the seed's quoted 14.86 G for N1 is 0.78 of
#    this); in a transient, N2 at O(G) would need the second-order displacement's rate, which depends
#    on the nonlinear law, so only its steady value is given. tests/test_theory_rheology.py checks the
#    integrals by quadrature, the order-1 stresslet against stresslet_theory, and all three against runs.
#    theta here is the phase of the trace's l = 2 harmonic (diagnostics.trace_l2_angle). A run's theta, the
#    direction of the longest radius, differs from it at O(G): the second-order shape's l = 4 part, O(G^2) in
#    r, turns the longest radius by O(G) (about -0.5 G at lambda = 5; docs/method.md, the lambda section).


def _l2_system(G: float, law: str = "seed", C: float = 1.0, lam: float = 1.0, prestress: float = 0.0,
               bending: float = 0.0, spontaneous_curvature="rest"):
    """The l = 2 shape system in (zeta, psi), time 1/k: dy/dt = A y + b r. Without bending, eq. (4.4) (any
    lambda, prestress); with bending, mobility x stiffness (lambda = 1, no prestress: what the mode theory
    above covers)."""
    T = np.array([[2.0, 2.0], [1.0, 0.0]])  # (zeta, psi) = T (K, I)
    if bending:
        if lam != 1.0 or prestress:
            raise ValueError("the l = 2 theory with bending covers lambda = 1 without prestress")
        A = mode_mobility(2) @ mode_stiffness(2, law, C, bending, spontaneous_curvature) / G
        return A, np.array([1.0, 0.5])
    A, b = _coefficients(G, law, C, lam, prestress)
    return T @ A @ np.linalg.inv(T), T @ b


def rotation_theory(t, G: float, law: str = "seed", C: float = 1.0, lam: float = 1.0, rate=None,
                    prestress: float = 0.0, bending: float = 0.0, spontaneous_curvature="rest",
                    feedback: bool = False) -> dict:
    """The linear theory with the vorticity's co-rotation (derivation above) at times t (units 1/k): a dict of
    arrays D (the trace's D_xy, (J^2 + J'^2)^(1/2)), theta (radians; pi/4 at t = 0), Sxy (Sigma_xy /
    Sigma^S, order 1) and N1 (N1 / Sigma^S, order G), and the amplitudes J, Jp. feedback: keep the
    rotated part's return, -r y' in dy/dt (the whole bracket; see above)."""
    t = np.asarray(t, dtype=np.float64)
    A, b = _l2_system(G, law, C, lam, prestress, bending, spontaneous_curvature)
    rate = (lambda s: 1.0) if rate is None else rate
    f = 1.0 if feedback else 0.0

    def rhs(s, w):
        y, yp = w[:2], w[2:]
        r = rate(s)
        return np.concatenate([A @ y + r * b - f * r * yp, A @ yp + r * y])

    tmax = float(t.max()) if t.size else 0.0
    sol = solve_ivp(rhs, (0.0, tmax), np.zeros(4), t_eval=np.sort(t), rtol=1e-11, atol=1e-14, method="LSODA")
    w = np.empty((4, t.size))
    w[:, np.argsort(t)] = sol.y
    y, yp = w[:2], w[2:]
    r = np.array([rate(float(s)) for s in t])
    dy = A @ y + r * b[:, None]  # the E part of dxi/dt less the bracket's (-r y'): the surface velocity's, with or without feedback
    c = np.array([1.0, 3.0])
    J, Jp = 0.5 * y[0], 0.5 * yp[0]
    return {"J": J, "Jp": Jp, "D": np.hypot(J, Jp), "theta": 0.25 * np.pi - 0.5 * np.arctan2(Jp, J),
            "Sxy": r - 0.4 * (c @ dy), "N1": -0.8 * (c @ (A @ yp))}


def steady_rheology(G: float, law: str = "seed", C: float = 1.0, lam: float = 1.0, prestress: float = 0.0,
                    bending: float = 0.0, spontaneous_curvature="rest", feedback: bool = False) -> dict:
    """Steady shear to O(G) (derivation above): D_xy (first order), theta - pi/4 (radians), Sigma_xy /
    Sigma^S (1 at this order), N1 / Sigma^S and N2 / Sigma^S. feedback: the steady state of
    rotation_theory(feedback=True), D = (J^2 + J'^2)^(1/2) and theta from atan2."""
    A, b = _l2_system(G, law, C, lam, prestress, bending, spontaneous_curvature)
    if feedback:  # [[A, -I], [I, A]] [y; y'] = [-b; 0]
        one = np.eye(2)
        w = np.linalg.solve(np.block([[A, -one], [one, A]]), np.concatenate([-b, np.zeros(2)]))
        y, yp = w[:2], w[2:]
    else:
        y = -np.linalg.solve(A, b)
        yp = -np.linalg.solve(A, y)
    J = 0.5 * y[0]
    N1 = 0.8 * (y[0] + 3.0 * y[1])
    out = {"N1": float(N1), "N2": float(-0.5 * N1 + 6.0 / 7.0 * J)}
    if feedback:  # Sigma_xy: r - 0.4 (1, 3) . (A y + b), and A y + b = y' at steady state
        return {"D": float(np.hypot(J, 0.5 * yp[0])), "dtheta": float(-0.5 * np.arctan2(yp[0], y[0])),
                "Sxy": float(1.0 - 0.4 * (yp[0] + 3.0 * yp[1])), **out}
    return {"D": float(J), "dtheta": float(-0.5 * yp[0] / y[0]), "Sxy": 1.0, **out}
