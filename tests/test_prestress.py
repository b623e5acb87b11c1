"""Prestress (membrane.prestress) and the wrinkling indicator (health.Compression): the inflated rest
sphere carries the law's isotropic tension, the small-deformation theory about the inflated state
(alpha1 = that tension) holds at small G, and compression is measured and named in a stop's reason."""

import numpy as np
import pytest
import warp as wp

from helpers import make_model
from warpcapsule import health, laws, simulation, theory
from warpcapsule.health import StopRun

GEO3 = {"capsule.mesh": "geodesic", "capsule.subdivisions": 3}


@pytest.mark.parametrize("law", list(laws.LAWS))
def test_alphas_about_the_inflated_state(law):
    """alpha1 is the isotropic tension at stretch 1 + alpha, against each law's closed form written
    independently in test_membrane._principal; the tangent moduli tend to the unprestressed ones as alpha -> 0."""
    from test_membrane import _principal

    L = laws.get(law)
    p = L.params(0.1, 2.0)
    a1, a2, a3 = L.alphas(0.1, 2.0, 0.05)
    T1, T2 = _principal(law, p, 1.05, 1.05)
    np.testing.assert_allclose([a1, a1], [T1, T2], rtol=1e-12)
    np.testing.assert_allclose(L.alphas(0.1, 2.0, 1e-7), L.alphas(0.1, 2.0), rtol=1e-4, atol=1e-4)


def test_inflated_rest_sphere_carries_the_isotropic_tension():
    """The load of the initial (inflated) sphere is (2 T0 / a) n with T0 the law's tension at stretch
    1 + alpha (a = 1) on s = 3: within 1 % at the valence-6 nodes (measured 0.84 %), 15 % at the 12
    valence-5 vertices of the icosahedron (measured 14.3 %, which does not shrink with s: the lumped
    area of a five-triangle fan; it does with the latlong grid's pole rings' 6-7 %)."""
    alpha = 0.05
    m = make_model(**{**GEO3, "membrane.G": 0.1, "membrane.prestress": alpha})
    vel = m.velocity()
    vel.loads(m.arrays["X"])
    f = vel.forces.outputs["f"].numpy()
    T0 = laws.get("seed").principal_tensions(laws.get("seed").params(0.1), 1 + alpha, 1 + alpha)[0]
    n = m.X / np.linalg.norm(m.X, axis=1)[:, None]
    err = np.linalg.norm(f - 2 * T0 * n, axis=1) / (2 * T0)
    deg = np.diff(m.mesh.grids[0].neighbours[0])
    assert err[deg == 6].max() < 0.01 and err[deg == 5].max() < 0.15, (err[deg == 6].max(), err[deg == 5].max())
    c = health.Compression(simulation.Simulation(m))
    d = c.measure(m.arrays["X"])
    np.testing.assert_allclose(d["T_min"][0], T0, rtol=0.02)
    assert d["compressed_area"][0] == 0.0


def test_small_G_with_prestress_follows_the_prestressed_theory():
    """G = 0.0125, alpha = 0.05, kt <= 1 on s = 3: D_xy against the theory about the inflated sphere
    within 2 % of its final value (measured 1.65 %); the theory without prestress is 48 % above."""
    G, alpha = 0.0125, 0.05
    m = make_model(**{**GEO3, "membrane.G": G, "membrane.prestress": alpha, "time.t_end": 1.0, "output.every": 5})
    s = simulation.Simulation(m)
    assert s.run().ok
    t, D = s.series("t"), s.series("D_xy")
    Dt = theory.D_theory(t, G, prestress=alpha)
    assert np.abs(D - Dt).max() < 0.02 * Dt[-1], np.abs(D - Dt).max() / Dt[-1]
    assert theory.D_theory(t, G)[-1] > 1.4 * D[-1]
    np.testing.assert_allclose(s.series("volume")[-1], 1.0, atol=1e-12)  # the inflated volume is kept


@pytest.mark.parametrize("law", list(laws.LAWS))
def test_compression_indicator_closed_form(law):
    """A uniformly shrunk sphere (stretch 0.95) is compressed everywhere with T_min the law's tension
    at that stretch; an inflated one is not."""
    m = make_model(**{**GEO3, "membrane.law": law, "membrane.G": 0.1, "membrane.C": 2.0})
    c = health.Compression(simulation.Simulation(m))
    assert c.measure(m.arrays["X"])["compressed_area"][0] == 0.0  # at rest: round-off is no compression
    L = laws.get(law)
    for s in (0.95, 1.05):
        d = c.measure(wp.array(s * m.X, dtype=m.types.vec3))
        T = L.principal_tensions(L.params(0.1, 2.0), s, s)[0]
        # rtol: the equibiaxial discriminant tr C^2 - 4 det C is round-off, its square root 1e-8
        np.testing.assert_allclose(d["T_min"][0], T, rtol=1e-6)
        assert d["compressed_area"][0] == (1.0 if s < 1 else 0.0)


def test_a_stop_after_compression_says_so():
    last = {"compressed_area": np.array([0.4]), "T_min": np.array([-3.2])}
    e = health.Compression.explain(StopRun("an element folded", "use a smaller time.dt", "fold"), last)
    assert "preceded by compression" in e.reason and "40 %" in e.reason and "-3.2" in e.reason
    assert "use a smaller time.dt" in e.advice and "bending" in e.advice and "prestress" in e.advice
    quiet = health.Compression.explain(StopRun("x", "", "volume"), last)
    assert quiet.reason == "x"
    assert health.Compression.explain(StopRun("x", "", "fold"), {"compressed_area": np.array([0.0]),
                                                                 "T_min": np.array([1.0])}).reason == "x"


def test_shear_at_small_G_compresses_part_of_the_membrane():
    """In shear at G = 0.0125 the tank-treading membrane carries a compressive principal tension over
    most of its area (measured at kt = 0.5: 97 % on s = 2, 96 % on s = 3, 95 % on latlong 24x12; the
    smallest tension -1.97, -1.97, -2.10 mu k a): the indicator is in /diagnostics every frame."""
    m = make_model(**{"capsule.mesh": "geodesic", "capsule.subdivisions": 2, "membrane.G": 0.0125,
                      "time.t_end": 0.5, "output.every": 5})
    s = simulation.Simulation(m)
    r = s.run()
    assert r.ok and 0.9 < r.final["compressed_area"][0] < 1.0 and r.final["T_min"][0] < -1.5
