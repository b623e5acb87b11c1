"""Membrane fields, particle stress and tank-treading (warpcapsule/analysis.py), seed §4.4-§4.7.

Rigid-like membrane (G = 0.002): Sigma_xy / Sigma^S -> 1, T' -> 1, and along the xy-trace T1 -> 0 and
T2 / (mu k a) -> 2.5 sin 2 theta (the rigid-sphere tensions T = 5 mu k a (P E P + (n.E.n) P), which
satisfy -div_s T = 5 mu E.n, the traction on a freely rotating rigid sphere). Measured with the
energy scheme, max over the trace (16x8, 24x12, 32x16): |T1| 0.344, 0.125, 0.069; |T2 - 2.5 sin 2t|
0.368, 0.199, 0.143; Sigma_xy/Sigma^S 1.0287, 1.0125, 1.0068; T' 1.0002, 1.0003, 1.0003.
"""

import h5py
import numpy as np
import pytest

from helpers import make_model
from warpcapsule import analysis, simulation, stepper


def rigid_like(grid, forces="energy", t_end=0.2, path=None):
    G = 0.002
    dt = 0.5 * stepper.explicit_dt_limit(grid[0], grid[1], G, forces, "rk2")
    m = make_model(**{"capsule.grid": grid, "membrane.G": G, "membrane.forces": forces, "time.dt": dt,
                      "time.t_end": t_end, "output.every": 10000, "output.fields": True, "output.stresslet": True,
                      "output.tank_treading": True})
    s = simulation.Simulation(m, path=path)
    r = s.run()
    assert r.ok, r.reason
    with h5py.File(path, "r") as f:
        ang, T1, T2 = (f[f"frames/trace_{k}"][-1] for k in ("angle", "T1", "T2"))
    return r.final, ang, T1, T2


@pytest.mark.parametrize("forces, t1_tol, t2_tol, sxy_tol", [("energy", 0.36, 0.38, 0.032), ("seed", 0.55, 0.3, 0.025)])
def test_rigid_like_membrane_16x8(tmp_path, forces, t1_tol, t2_tol, sxy_tol):
    d, ang, T1, T2 = rigid_like([16, 8], forces, path=tmp_path / "r.h5")
    assert np.abs(T1).max() < t1_tol
    assert np.abs(T2 - 2.5 * np.sin(2 * ang)).max() < t2_tol
    np.testing.assert_allclose(d["Sxy"][0], 1.0, atol=sxy_tol)
    np.testing.assert_allclose(d["T_prime"][0], 1.0, atol=1e-3)
    np.testing.assert_allclose(d["u_t_mean"][0], 0.5, atol=0.015)  # rigid rotation at k/2


@pytest.mark.slow
def test_rigid_like_membrane_32x16(tmp_path):
    d, ang, T1, T2 = rigid_like([32, 16], path=tmp_path / "r.h5")
    assert np.abs(T1).max() < 0.08 and np.abs(T2 - 2.5 * np.sin(2 * ang)).max() < 0.16
    np.testing.assert_allclose(d["Sxy"][0], 1.0, atol=0.008)


def stresslet_at(grid, t_end=0.3, G=0.05):
    m = make_model(**{"capsule.grid": grid, "membrane.G": G, "time.dt": 0.5 * stepper.explicit_dt_limit(*grid, G),
                      "time.t_end": t_end, "output.every": 10000, "output.stresslet": True})
    s = simulation.Simulation(m)
    r = s.run()
    return r.final, s


def test_stresslet_formulas_agree_and_converge_together():
    """Sigma from the load (A) and as the area integral of T (B): |A - B|/|B| shrinks at about second
    order, and both converge (G = 0.05, kt = 0.3)."""
    res = [stresslet_at(g)[0] for g in ([8, 4], [16, 8], [24, 12])]
    ab = np.array([r["stresslet_AB"][0] for r in res])
    order = stepper.observed_order(ab, [1 / 8, 1 / 16, 1 / 24])
    assert np.all(order > 1.5), (ab, order)
    sxy = [r["Sxy"][0] for r in res]
    assert abs(sxy[2] - sxy[1]) < 0.6 * abs(sxy[1] - sxy[0]), sxy
    for r in res:
        assert r["stresslet_asym"][0] < 1e-3  # symmetric to discretisation error (the load's torque)


def test_tension_integral_equals_nodal_virial():
    """For the energy scheme int T dS over its triangles equals -sum_i F_i x_i exactly."""
    d, s = stresslet_at([8, 4], t_end=0.1)
    ps = next(a for a in s.analyses if a.name == "stresslet")
    x = s.state.x.numpy()
    s.velocity(s.state.x, s.state.u)
    _, SB = ps.tensors(s, x)
    F = s.velocity.forces.outputs["F"].numpy()
    virial = -np.einsum("ni,nj->ij", F, x)
    np.testing.assert_allclose(SB[0], virial, atol=1e-12 * np.abs(virial).max())


def test_plain_scene_runs_no_analysis():
    m = make_model(**{"capsule.grid": [8, 4]})
    s = simulation.Simulation(m)
    assert s.analyses == []
    m2 = make_model(**{"capsule.grid": [8, 4], "output.stresslet": True, "output.fields": True})
    s2 = simulation.Simulation(m2)
    assert [a.name for a in s2.analyses] == ["fields", "stresslet"]
    assert s.velocity.pass_names == s2.velocity.pass_names  # the time step is the same


def test_marker_period_of_a_rigid_rotation():
    t = np.linspace(0, 10, 201)
    phases = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    angles = np.angle(np.exp(1j * (-0.5 * t[:, None] + phases[None, :])))
    np.testing.assert_allclose(analysis.marker_period(t, angles), 1.0, rtol=1e-10)


def geodesic_sphere(s):
    from warpcapsule import model as mdl
    from warpcapsule import scene as sc

    m = mdl.Model.from_scene(sc.from_dict({"capsule": {"mesh": "geodesic", "subdivisions": s}}))
    X = np.asarray(m.mesh.X, np.float64)
    return X / np.linalg.norm(X, axis=1)[:, None], np.asarray(m.mesh.triangles)  # nodes on the unit sphere


def test_real_harmonics_match_scipy():
    """analysis.real_harmonics (the normalised Legendre recurrence) against SciPy's sph_harm_y per (l, m),
    to l = 40 on random directions and the poles: measured 3e-14 at most."""
    from scipy import special

    rng = np.random.default_rng(3)
    d = np.vstack([rng.normal(size=(400, 3)) * rng.uniform(0.5, 2.0, (400, 1)), [[0, 0, 1], [0, 0, -3], [2, 0, 0]]])
    theta = np.arccos(np.clip(d[:, 2] / np.linalg.norm(d, axis=1), -1, 1))
    phi = np.arctan2(d[:, 1], d[:, 0])
    A = analysis.real_harmonics(40, d, l_min=3)
    for l in (3, 4, 17, 40):
        for m in range(-l, l + 1):
            y = special.sph_harm_y(l, abs(m), theta, phi) if hasattr(special, "sph_harm_y") else special.sph_harm(abs(m), l, phi, theta)
            ref = y.real if m == 0 else np.sqrt(2.0) * (y.imag if m < 0 else y.real)
            np.testing.assert_allclose(A[:, l * l + l + m - 9], ref, rtol=0, atol=1e-12)


def test_shape_spectrum_solvers_agree():
    """The conjugate-gradient solve of the normal equations against the Cholesky one on a rough ellipsoid
    (geodesic s = 4, l_max 28, P_l falling from 3e-3 at l = 2 to 1e-20): the amplitudes P_l^(1/2) (in units
    of the mean radius) within 1e-14, measured 1.1e-15, the fp64 round-off of the coefficients; a solver
    name outside the allowed ones is refused by name."""
    X, T = geodesic_sphere(4)
    x = X * np.array([1.1, 0.9, 1.0]) + 0.01 * np.sin(7 * X[:, 0])[:, None] * X
    l, P1, R1 = analysis.shape_spectrum(x, T, solver="cholesky")
    l, P2, R2 = analysis.shape_spectrum(x, T, solver="cg")
    np.testing.assert_allclose(np.sqrt(P2), np.sqrt(P1), rtol=0, atol=1e-14)
    np.testing.assert_allclose(R2, R1, rtol=1e-14)
    with pytest.raises(ValueError, match="solver = 'lu'.*'cholesky', 'cg'"):
        analysis.shape_spectrum(x, T, solver="lu")


def test_shape_spectrum_cg_falls_back_far_from_a_sphere():
    """An ellipsoid of semi-axes (1.9, 0.55, 1), D = 0.55: the area-weighted Gram matrix is ill-conditioned
    (a review measured 1.7e7 at D = 0.53), CG misses 1e-12 in 200 iterations, and the solve falls back to
    Cholesky with a warning: the same spectrum (amplitudes within 1e-12)."""
    import logging

    X, T = geodesic_sphere(4)
    x = X * np.array([1.9, 0.55, 1.0])
    _, P1, _ = analysis.shape_spectrum(x, T, solver="cholesky")
    seen = []

    class Keep(logging.Handler):
        def emit(self, record):
            seen.append(record.getMessage())

    log = logging.getLogger("warpcapsule")
    h = Keep(logging.WARNING)
    log.addHandler(h)
    try:
        _, P2, _ = analysis.shape_spectrum(x, T, solver="cg")
    finally:
        log.removeHandler(h)
    assert any("solving the normal equations by Cholesky instead" in m for m in seen), seen
    np.testing.assert_allclose(np.sqrt(P2), np.sqrt(P1), rtol=0, atol=1e-12)


@pytest.mark.parametrize("l0, m0", [(2, 0), (7, 3), (10, -4)])
def test_shape_spectrum_of_a_perturbed_sphere(l0, m0):
    """analysis.shape_spectrum: a sphere of radius 1.3 displaced radially by eps Y_lm (real, orthonormal)
    has P_l = eps^2 / (4 pi R^2) at l alone: measured on geodesic s = 3 (l_max 13) to 2e-11 relative at
    l and below 4e-6 of it elsewhere (the area centroid's shift); the unperturbed sphere's P_l, l >= 1,
    1.6e-30 at most."""
    X, T = geodesic_sphere(3)
    R0, eps = 1.3, 1e-3
    l, P, R = analysis.shape_spectrum(R0 * X, T)
    assert l[-1] == 13 and abs(R - R0) < 1e-12 and P[1:].max() < 1e-28
    Y = analysis.real_harmonics(l0, X)[:, l0 * l0 + l0 + m0]
    l, P, R = analysis.shape_spectrum(R0 * X * (1 + eps * Y)[:, None], T)
    expect = (R0 * eps) ** 2 / (4 * np.pi * R ** 2)
    np.testing.assert_allclose(P[l0], expect, rtol=1e-9)
    assert np.delete(P, [0, l0]).max() < 1e-5 * expect


def test_shape_spectrum_of_an_ellipsoid():
    """An ellipsoid of semi-axes (1 + d, 1 - d, 1): even degrees only (point symmetry, odd below 1e-25 of
    P_2), P_2 = 4 d^2 / 15 at first order (r = 1 + d sin^2 theta cos 2 phi + O(d^2), sin^2 theta cos 2 phi
    = 4 (pi / 15)^(1/2) Y_22), within 2 d^2 relative (the O(d^2) term of r has no Y_2,+-2 part: measured
    0.48 d^2), and each even degree below the last by about d^2 up to l = 10 (measured 0.44-0.73 d^2; beyond it
    the fp64 floor)."""
    X, T = geodesic_sphere(4)
    d = 1e-2
    l, P, _ = analysis.shape_spectrum(X * np.array([1 + d, 1 - d, 1.0]), T)
    np.testing.assert_allclose(P[2], 4 * d * d / 15, rtol=2 * d * d)
    assert P[1::2].max() < 1e-25 * P[2]
    ratios = P[4:12:2] / P[2:10:2]
    assert np.all(ratios < 2 * d * d) and np.all(ratios > 0.2 * d * d), ratios
