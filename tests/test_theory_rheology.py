"""The O(G) small-deformation rheology (theory.rotation_theory, theory.steady_rheology): the ingredients of
its derivation checked independently (the fixed sphere's flow in a strain, the stresslet functional against
an exact exterior solution, the surface integrals by quadrature), its order-1 stresslet against the
membrane-tension derivation of stresslet_theory, the affine limit, and runs at small G."""

import numpy as np
import pytest
from numpy.polynomial.legendre import leggauss

from warpcapsule import theory

E = np.array([[0.0, 0.5, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 0.0]])  # strain rate of u = (y, 0, 0)
W = np.array([[0.0, 0.5, 0.0], [-0.5, 0.0, 0.0], [0.0, 0.0, 0.0]])  # its vorticity tensor
SIGMA_S = 10.0 * np.pi / 3.0  # Sigma^S_xy of the rigid sphere (mu = k = a = 1)


def sphere_rule(nth=40, nph=80):
    """Gauss-Legendre in cos(theta) x uniform phi: exact for the polynomials of degree < 2 nth on the sphere."""
    xg, wg = leggauss(nth)
    ct, ph = np.meshgrid(xg, 2 * np.pi * np.arange(nph) / nph, indexing="ij")
    st = np.sqrt(1 - ct ** 2)
    n = np.stack([st * np.cos(ph), st * np.sin(ph), ct], -1).reshape(-1, 3)
    return n, (wg[:, None] * np.full(ph.shape, 2 * np.pi / nph)).ravel()


N, WQ = sphere_rule()


def stresslet(v):
    """Sigma = -5 int sym(v n) dS on the unit sphere (the functional of the derivation)."""
    S = -5.0 * np.einsum("p,pi,pj->ij", WQ, v, N)
    return 0.5 * (S + S.T)


def fixed_sphere_flow(x):
    """Velocity and pressure of the flow past a fixed rigid sphere in the strain E (mu = 1)."""
    r = np.linalg.norm(x, axis=-1)[..., None]
    xEx = np.einsum("...i,ij,...j->...", x, E, x)[..., None]
    u = x @ E.T * (1 - r ** -5) + 2.5 * xEx * x * (r ** -7 - r ** -5)
    p = -5.0 * xEx[..., 0] / r[..., 0] ** 5
    return u, p


def test_the_fixed_sphere_flow_solves_stokes_and_gives_the_traction_and_shear_used():
    """u_s vanishes on r = 1, is divergence-free and satisfies grad p = lap u (central differences), has
    the surface traction 5 E.n (the reciprocal theorem's kernel) and d(u_s)/dr = 5 (E n - (n.E.n) n)."""
    n = N[::37]
    u, _ = fixed_sphere_flow(n)
    np.testing.assert_allclose(u, 0.0, atol=1e-14)
    h = 1e-4
    x0 = 1.3 * n
    eye = np.eye(3)
    grad = np.stack([(fixed_sphere_flow(x0 + h * eye[j])[0] - fixed_sphere_flow(x0 - h * eye[j])[0]) / (2 * h)
                     for j in range(3)], -1)  # grad[..., i, j] = du_i/dx_j
    np.testing.assert_allclose(np.trace(grad, axis1=-2, axis2=-1), 0.0, atol=1e-8)
    lap = sum((fixed_sphere_flow(x0 + h * eye[j])[0] - 2 * fixed_sphere_flow(x0)[0]
               + fixed_sphere_flow(x0 - h * eye[j])[0]) / h ** 2 for j in range(3))
    gp = np.stack([(fixed_sphere_flow(x0 + h * eye[j])[1] - fixed_sphere_flow(x0 - h * eye[j])[1]) / (2 * h)
                   for j in range(3)], -1)
    np.testing.assert_allclose(lap, gp, atol=1e-5)
    # traction on r = 1 (the closed form is analytic through r = 1, so central differences there)
    x1 = n
    g1 = np.stack([(fixed_sphere_flow(x1 + h * eye[j])[0] - fixed_sphere_flow(x1 - h * eye[j])[0]) / (2 * h)
                   for j in range(3)], -1)
    _, p1 = fixed_sphere_flow(x1)
    trac = -p1[:, None] * n + np.einsum("pij,pj->pi", g1 + np.swapaxes(g1, -1, -2), n)
    En = n @ E.T
    np.testing.assert_allclose(trac, 5 * En, atol=1e-7)
    nEn = np.einsum("pi,pi->p", n, En)[:, None]
    dudr = (fixed_sphere_flow((1 + h) * n)[0] - fixed_sphere_flow((1 - h) * n)[0]) / (2 * h)
    np.testing.assert_allclose(dudr, 5 * (En - nEn * n), atol=1e-7)


def test_the_stresslet_functional_matches_exact_exterior_solutions():
    """For the data a E n + b (n.E.n) n on r = 1 the exterior flow is alpha grad(x.E.x / r^5) +
    beta (x.E.x) x / r^5 with alpha = a/2, beta = b + 5a/2, whose point stresslet (u = -(3/8 pi) (x.S.x) x /
    r^5) is S = -(8 pi / 3) beta E; the functional must give the same; a = -1, b = 0 is the rigid sphere."""
    En = N @ E.T
    nEn = np.einsum("pi,pi->p", N, En)[:, None]
    for a, b in ((-1.0, 0.0), (0.7, 0.0), (0.0, 1.3), (-0.4, 2.1)):
        S = stresslet(a * En + b * nEn * N)
        np.testing.assert_allclose(S, -(8 * np.pi / 3) * (b + 2.5 * a) * E, atol=1e-12)
    np.testing.assert_allclose(stresslet(-En), (20 * np.pi / 3) * E, atol=1e-12)


@pytest.mark.parametrize("law", ["seed", "neo-hookean", "skalak"])
def test_the_steady_normal_stresses_are_the_quadrature_of_the_surface_velocity(law):
    """N1 and N2 of steady_rheology against the functional evaluated by quadrature on the steady first-order
    displacement xi = 2 K E x + 2 I (n.E.n) n: v = (Omega x . grad) xi - Omega xi - h d(u_s)/dr."""
    G = 0.01
    A, b = theory._coefficients(G, law)
    K, I = np.linalg.solve(A, -b)
    En, Wn = N @ E.T, N @ W.T
    nEn = np.einsum("pi,pi->p", N, En)[:, None]
    xi = 2 * K * En + 2 * I * nEn * N
    dxi = 2 * K * (Wn @ E.T) + 2 * I * (2 * np.einsum("pi,pi->p", En, Wn)[:, None] * N + nEn * Wn)
    h = np.einsum("pi,pi->p", xi, N)[:, None]
    v = dxi - xi @ W.T - h * 5 * (En - nEn * N)
    S = stresslet(v)
    s = theory.steady_rheology(G, law)
    np.testing.assert_allclose(S[0, 1] / SIGMA_S, 0.0, atol=1e-14)  # no O(G) shear-thinning (even in k)
    np.testing.assert_allclose((S[0, 0] - S[1, 1]) / SIGMA_S, s["N1"], rtol=1e-12)
    np.testing.assert_allclose((S[1, 1] - S[2, 2]) / SIGMA_S, s["N2"], rtol=1e-12)
    np.testing.assert_allclose(s["N1"] / G, 19.0, rtol=1e-12)  # every law here: the same linear moduli
    np.testing.assert_allclose(s["N2"] / G, -29.0 / 7.0, rtol=1e-12)
    np.testing.assert_allclose(s["dtheta"] / G, -6.0625, rtol=1e-12)
    np.testing.assert_allclose(s["D"], theory.D_steady(G, law), rtol=1e-12)


@pytest.mark.parametrize("law,lam", [("seed", 1.0), ("neo-hookean", 1.0), ("skalak", 1.0)])
def test_the_kinematic_stresslet_is_the_tension_integral_at_order_one(law, lam):
    """Sigma_xy / Sigma^S = r - 0.4 (dzeta/dt + 3 dpsi/dt) (surface velocity) equals stresslet_theory's
    -(4/5)(L/2 + M/5) (the integral of the first-order tensions) through a transient and a stop."""
    G = 0.05
    t = np.linspace(0.0, 3.0, 61)

    def rate(s):
        return 1.0 if s < 1.5 else 0.0

    got = theory.rotation_theory(t, G, law, lam=lam, rate=rate)
    want = theory.stresslet_theory(t, G, law=law, rate=rate)
    np.testing.assert_allclose(got["Sxy"], want, atol=1e-8)
    np.testing.assert_allclose(got["J"], theory.D_theory(t, G, law=law, rate=rate), atol=1e-10)


def test_the_rotation_theory_limits():
    """Steady limits are steady_rheology's (theta through atan2, so to O(G^2)); before the membrane
    responds (t << G) the shape is the affine one, theta = pi/4 - kt/4 + O(kt^3)... to first order in kt;
    N1 relaxes to its steady value; no O(G) N1 or inclination at t = 0."""
    G = 0.002
    r = theory.rotation_theory([0.0, 2.0], G)
    s = theory.steady_rheology(G)
    np.testing.assert_allclose(r["N1"][-1], s["N1"], rtol=1e-6)
    np.testing.assert_allclose(r["theta"][-1] - np.pi / 4, s["dtheta"], rtol=2 * abs(s["dtheta"]))
    np.testing.assert_allclose(r["J"][-1], s["D"], rtol=1e-8)
    assert r["N1"][0] == 0.0 and r["theta"][0] == np.pi / 4
    big = theory.rotation_theory([1e-3, 2e-3], 1e4)  # a membrane that has not responded yet
    np.testing.assert_allclose(big["theta"] - np.pi / 4, -np.array([1e-3, 2e-3]) / 4, rtol=1e-3)
    with pytest.raises(ValueError, match="lambda = 1"):
        theory.steady_rheology(0.01, lam=2.0, bending=0.01)


@pytest.mark.parametrize("lam", [0.2, 1.0, 5.0])
def test_the_rotated_parts_feedback_is_second_order(lam):
    """feedback=True keeps -r y' in dy/dt. At steady state it takes (G tau)^2 / 2 off D to leading order
    (tau the slow relaxation time, relaxation_times), a relative change that quadruples when G doubles;
    theta - pi/4 keeps its O(G) slope; the transient settles to steady_rheology(feedback=True) (D, theta,
    Sigma_xy, N1), and before the membrane responds (D ~ kt / 2 ~ G) the two theories agree to O(G^2)
    relative."""
    tau = theory.relaxation_times("neo-hookean", lam=lam)[0]
    rel = []
    for G in (1e-3, 2e-3):
        a = theory.steady_rheology(G, "neo-hookean", lam=lam)
        b = theory.steady_rheology(G, "neo-hookean", lam=lam, feedback=True)
        rel.append(1.0 - b["D"] / a["D"])
        np.testing.assert_allclose(b["dtheta"] / a["dtheta"], 1.0, atol=3 * (G * tau) ** 2)
    np.testing.assert_allclose(rel[1] / rel[0], 4.0, rtol=0.01)
    np.testing.assert_allclose(rel[0], 0.5 * (1e-3 * tau) ** 2, rtol=0.05)
    G = 0.0125
    r = theory.rotation_theory([0.02, 60.0], G, "neo-hookean", lam=lam, feedback=True)
    s = theory.steady_rheology(G, "neo-hookean", lam=lam, feedback=True)
    np.testing.assert_allclose([r["D"][-1], r["theta"][-1] - np.pi / 4, r["Sxy"][-1], r["N1"][-1]],
                               [s["D"], s["dtheta"], s["Sxy"], s["N1"]], rtol=1e-7)
    assert s["Sxy"] < 1.0  # the turned shape's surface velocity lowers the stresslet
    r0 = theory.rotation_theory([0.02], G, "neo-hookean", lam=lam)
    np.testing.assert_allclose(r["D"][0], r0["D"][0], rtol=0.02 ** 2)


def small_G_run(path, grid, lam=1.0, G=0.005, t_end=0.95):
    """A capsule at small G (the seed's law; slow l = 2 time 12.1 G, so steady from kt 0.3) with the
    stresslet every 0.01 kt, written to `path`: the series t, D_xy, theta, theta_2, Sxy, N1, N2 read back."""
    import warpcapsule
    from warpcapsule import output

    scene = warpcapsule.load_scene("default", {"capsule.grid": list(grid), "membrane.G": G,
                                               "flow.viscosity_ratio": lam, "time.t_end": t_end,
                                               "output.stresslet": True, "output.interval": 0.01,
                                               "output.xdmf": False})
    assert warpcapsule.simulate(scene, path).result.status == "completed"
    r = output.read_run(path)
    return {"t": r.t, "D_xy": r.D_xy, "theta": r.theta, "theta_2": r.theta_2,
            **{k: r.diagnostics[k] for k in ("Sxy", "N1", "N2")}}


def steady_means(s, grid_n, t0=0.4):
    """Means over one passage of the trace's nodes (2 pi / N of the membrane's rotation at k/2): theta from
    the discrete trace swings with that period."""
    t = s["t"]
    m = (t >= t0) & (t <= t0 + 4 * np.pi / grid_n + 1e-9)
    return {k: float(np.mean(v[m])) for k, v in s.items()}


def test_a_run_at_small_G_follows_the_O_G_theory(tmp_path):
    """Seed's law, G = 0.005, 24 x 12 (measured: N1 19.46 G against 19.0 G, N2 -4.26 G against -4.143 G,
    theta_2 - pi/4 = -6.23 G against -6.06 G (theta_2: the trace's l = 2 phase, the theory's theta; theta, the
    longest radius, -6.41 G, carries the l = 4 part and swings 0.82 G over a passage of the trace's nodes where
    theta_2 swings 0.063 G), Sigma_xy 1.010 against 1, D_xy 6.284 G against 6.25 G; the transient N1 within
    1.7 % for 0.02 < kt <= 0.2: 2.4 % at 0.02, 1.2 % at 0.2). Tolerances: these with a margin, each far below
    the size of the effect (N1 = 0 and N2 = 0 are what a first-order theory says; the seed's 14.86 G is 22 %
    off)."""
    G = 0.005
    s = small_G_run(tmp_path / "g.h5", (24, 12), G=G)
    m = steady_means(s, 24)
    th = theory.steady_rheology(G)
    np.testing.assert_allclose(m["N1"], th["N1"], rtol=0.04)
    np.testing.assert_allclose(m["N2"], th["N2"], rtol=0.05)
    np.testing.assert_allclose(m["theta_2"] - np.pi / 4, th["dtheta"], rtol=0.04)
    np.testing.assert_allclose(m["theta"] - np.pi / 4, th["dtheta"], rtol=0.1)
    late = s["t"] >= 0.4
    assert np.ptp(s["theta_2"][late]) < 0.25 * np.ptp(s["theta"][late])
    np.testing.assert_allclose(m["Sxy"], 1.0, rtol=0.02)
    np.testing.assert_allclose(m["D_xy"], th["D"], rtol=0.01)
    early = (s["t"] > 0.02) & (s["t"] <= 0.2)
    rt = theory.rotation_theory(s["t"][early], G)
    np.testing.assert_allclose(s["N1"][early], rt["N1"], rtol=0.03)


def test_the_viscosity_ratio_turns_the_capsule_but_leaves_N1(tmp_path):
    """lambda = 3 (double layer), 16 x 8, G = 0.005: theta_2 - pi/4 = -11.42 G (theta, the longest radius:
    -10.96 G) against -11.29 G (lambda = 1: -6.06 G), N1 = 19.35 G against 19.0 G for every lambda
    (measured)."""
    G = 0.005
    m = steady_means(small_G_run(tmp_path / "l.h5", (16, 8), lam=3.0, G=G), 16)
    th = theory.steady_rheology(G, lam=3.0)
    np.testing.assert_allclose(th["N1"], theory.steady_rheology(G)["N1"], rtol=1e-12)
    np.testing.assert_allclose(m["theta_2"] - np.pi / 4, th["dtheta"], rtol=0.025)
    np.testing.assert_allclose(m["theta"] - np.pi / 4, th["dtheta"], rtol=0.06)
    np.testing.assert_allclose(m["N1"], th["N1"], rtol=0.04)


@pytest.mark.slow
def test_the_O_G_normal_stress_is_approached_under_refinement(tmp_path):
    """N1 / G at G = 0.005 on 16 x 8, 24 x 12, 32 x 16: measured 19.94, 19.46, 19.23 against 19.0 (errors
    0.94, 0.46, 0.23: about second order in 1/N); the second-order Richardson value from the two finer
    grids, 18.95, lies within 0.5 % of the theory."""
    G = 0.005
    n1 = [steady_means(small_G_run(tmp_path / f"{g[0]}.h5", g, G=G), g[0])["N1"] / G
          for g in ((16, 8), (24, 12), (32, 16))]
    err = [abs(v - 19.0) for v in n1]
    assert err[0] > err[1] > err[2], n1
    rich = n1[2] + (n1[2] - n1[1]) / ((32 / 24) ** 2 - 1)
    np.testing.assert_allclose(rich, 19.0, rtol=0.005)


@pytest.mark.parametrize("lam", [0.2, 3.0, 1e4])
def test_the_kinematic_stresslet_at_any_lambda_starts_at_the_drops(lam):
    """At t = 0 (no membrane stress yet) the surface moves as a drop's, Omega x + 5 / (2 lambda + 3) E x, and
    the stresslet from the surface velocity is 2 (lambda - 1) / (2 lambda + 3) Sigma^S: the closed form that
    tests/test_double_layer.py checks the runs' particle stress against (with its (lambda - 1) term); it
    tends to the rigid sphere's 1 as lambda grows, and the order-1 Sigma_xy settles to 1 for every lambda."""
    r = theory.rotation_theory([0.0, 40.0], 0.05, lam=lam)
    np.testing.assert_allclose(r["Sxy"][0], 2 * (lam - 1) / (2 * lam + 3), rtol=1e-12)
    if lam < 100:  # a nearly rigid capsule relaxes over a time of order lambda G / k
        np.testing.assert_allclose(r["Sxy"][-1], 1.0, atol=1e-6)
