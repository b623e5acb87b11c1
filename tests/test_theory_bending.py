"""The small-deformation theory of the l-modes with bending (theory.mode_relaxation_times): its single-
layer mobility against an independent quadrature, its l = 2 limit without bending against eq. (4.4),
and the discrete capsule's linearised spectrum converging to it with bending."""

import numpy as np
import pytest
from numpy.polynomial.legendre import leggauss
from scipy.special import eval_legendre, lpmv

from warpcapsule import model as mdl
from warpcapsule import scene as sc
from warpcapsule import stability, theory


def quadrature_mobility(l: int, nth: int = 160, nph: int = 64) -> np.ndarray:
    """u = (1 / 8 pi) int G . f dS on the unit sphere at the north pole, in polar coordinates about it
    (the 1/r of G times sin(theta) is smooth there, so Gauss-Legendre in theta converges spectrally),
    for f = Y n and grad_s Y with Y = P_l (m = 0: normal parts) and P_l^1 cos(phi) (m = 1: tangential)."""
    xg, wg = leggauss(nth)
    th = 0.5 * np.pi * (xg + 1)
    T, P = np.meshgrid(th, 2 * np.pi * np.arange(nph) / nph, indexing="ij")
    W = (0.5 * np.pi * wg)[:, None] * (2 * np.pi / nph) * np.sin(T)
    n = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1)
    r = n - np.array([0.0, 0.0, 1.0])
    R = np.linalg.norm(r, axis=-1)
    e_th = np.stack([np.cos(T) * np.cos(P), np.cos(T) * np.sin(P), -np.sin(T)], -1)
    e_ph = np.stack([-np.sin(P), np.cos(P), 0 * P], -1)
    c = np.cos(T)

    def u(f):
        Gf = f / R[..., None] + r * (np.sum(r * f, -1) / R ** 3)[..., None]
        return (Gf * W[..., None]).sum((0, 1)) / (8 * np.pi)

    Y0 = eval_legendre(l, c)
    grad0 = lpmv(1, l, c)[..., None] * e_th  # dP_l(cos th)/d th = P_l^1 (Condon-Shortley phase)
    h = 1e-5
    P1 = lpmv(1, l, c)
    dP1 = (lpmv(1, l, np.cos(T + h)) - lpmv(1, l, np.cos(T - h))) / (2 * h)
    grad1 = (dP1 * np.cos(P))[..., None] * e_th - (P1 / np.sin(T) * np.sin(P))[..., None] * e_ph
    c1 = -l * (l + 1) / 2.0  # P_l^1 cos(phi) = c1 x + O(|x|^2) at the pole: grad_s Y = c1 e_x there
    return np.array([[u(Y0[..., None] * n)[2], u(grad0)[2]],
                     [u((P1 * np.cos(P))[..., None] * n)[0] / c1, u(grad1)[0] / c1]])


@pytest.mark.parametrize("l", [1, 2, 3, 4])
def test_mode_mobility_closed_form(l):
    np.testing.assert_allclose(theory.mode_mobility(l), quadrature_mobility(l), rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("law", ["seed", "neo-hookean", "skalak"])
def test_l2_without_bending_is_eq_4_4(law):
    np.testing.assert_allclose(theory.mode_relaxation_times(2, law), theory.relaxation_times(law), rtol=1e-12)


def test_bending_factors_against_the_discrete_energy():
    """E_2 / ((kappa/2) int Y^2) of r = 1 + eps P_l on geodesic s = 4 against F_l: (l-1)^2 (l+2)^2
    at c0 = "rest", (l-1) l (l+1) (l+2) at c0 = 0 (measured 0.1-0.5 % at s = 5; 2 % here)."""
    for c0 in ("rest", 0.0):
        s = sc.default().replace(**{"membrane.bending": 0.1, "membrane.G": 0.1, "capsule.mesh": "geodesic",
                                    "capsule.subdivisions": 4, "membrane.spontaneous_curvature": c0})
        m = mdl.Model.from_scene(s)
        b = m.velocity().forces.bending
        X = m.X
        z = X[:, 2] / np.linalg.norm(X, axis=1)
        E0 = b.energy(m.vectors(X)).sum()
        for l in (2, 3):
            Y = eval_legendre(l, z)
            eps = 1e-3
            Ep, Em = (b.energy(m.vectors(X * (1 + sg * eps * Y)[:, None])).sum() for sg in (1, -1))
            E2 = (Ep + Em - 2 * E0) / (2 * eps ** 2)
            np.testing.assert_allclose(E2 / (0.5 * b.kappa * 4 * np.pi / (2 * l + 1)), theory.bending_factor(l, c0),
                                       rtol=0.02)


def test_discrete_relaxation_with_bending_converges_to_theory():
    """Neo-Hookean, beta = 0.05, geodesic s = 1, 2 (the linearised velocity by finite differences):
    the slow l = 2 and l = 3 times converge at second order. Measured, l = 2: 7.754, 6.280, 5.889
    (s = 1, 2, 3) against 5.756; l = 3 (a 3 + 4 multiplet on the icosahedral mesh): 4.44-4.67,
    2.734-2.760, 2.358-2.363 against 2.2375; without bending l = 3: 16.06-16.47, 15.37-15.46 (s = 2, 3)
    against 15.10."""
    beta, G = 0.05, 0.1
    err = {2: [], 3: []}
    for s_ in (1, 2):
        s = sc.default().replace(**{"membrane.bending": beta, "membrane.G": G, "capsule.mesh": "geodesic",
                                    "capsule.subdivisions": s_, "membrane.law": "neo-hookean"})
        m = mdl.Model.from_scene(s)
        J = stability.linearised_velocity(m) * G
        for l in (2, 3):
            slow = theory.mode_relaxation_times(l, "neo-hookean", bending=beta)[0]
            tt = stability.mode_relaxation_times(m, J, l)
            err[l].append(np.abs(tt[tt > 0.5 * slow] / slow - 1).max())
    for l in (2, 3):
        assert err[l][1] < {2: 0.1, 3: 0.25}[l] and err[l][0] / err[l][1] > 3.5, (l, err[l])


@pytest.mark.parametrize("law", ["seed", "neo-hookean", "skalak"])
def test_steady_D_with_bending_limits(law):
    """theory.D_steady_bending: without bending it is D_steady (25 G / 4); bending only lowers it, more
    at c0 = 0 (F_2 = 24) than at the rest curvature (F_2 = 16), and a stiff membrane goes as 1 / beta."""
    G = 0.03
    np.testing.assert_allclose(theory.D_steady_bending(G, law), theory.D_steady(G, law=law), rtol=1e-12)
    d_rest, d_zero = (theory.D_steady_bending(G, law, bending=0.05, spontaneous_curvature=c) for c in ("rest", 0.0))
    assert d_zero < d_rest < theory.D_steady(G, law=law)
    big = [theory.D_steady_bending(G, law, bending=b) for b in (1e3, 2e3)]
    np.testing.assert_allclose(big[0] / big[1], 2.0, rtol=1e-2)


def test_steady_D_with_bending_against_a_run():
    """A neo-Hookean capsule at G = 0.005 with beta = 0.01 (c0 = "rest") settles (slow l = 2 time 9.9
    mu a / (E h), i.e. kt 0.05) to the first-order D_xy with bending, 0.02561: measured 0.02712 (5.9 %)
    on geodesic s = 2 and 0.02584 (0.9 %) on s = 3 (c0 = 0, beta = 0.05: 19 % and 3.2 % against 0.01179);
    the tolerance is s = 3's with a margin for the O(G^2) terms the theory leaves out."""
    from warpcapsule import simulation
    from warpcapsule.model import Model

    G = 0.005
    scene = sc.from_dict({"capsule": {"mesh": "geodesic", "subdivisions": 3},
                          "membrane": {"law": "neo-hookean", "G": G, "bending": 0.01},
                          "time": {"dt": "auto", "integrator": "rk23", "t_end": 0.5}})
    sim = simulation.Simulation(Model.from_scene(scene))
    assert sim.run().status == "completed"
    np.testing.assert_allclose(sim.series("D_xy")[-1], theory.D_steady_bending(G, "neo-hookean", bending=0.01),
                               rtol=0.015)
