"""Unstressed shapes and relaxation (seed §4.8, §5): spheroids, tabulated profiles, flow schedules."""

import numpy as np
import pytest

from helpers import make_model, velocity_at
from warpcapsule.components import FORCES
from warpcapsule import diagnostics, relaxation, shapes, simulation, stepper


@pytest.mark.parametrize("theta0", [0.0, 0.13 * np.pi, 0.25 * np.pi, 1.0])
@pytest.mark.parametrize("forces", list(FORCES))
def test_spheroid_is_unstressed_at_any_inclination(theta0, forces):
    m = make_model(**{"capsule.grid": [16, 8], "capsule.shape": "spheroid", "capsule.aspect": 2.0,
                      "capsule.theta0": theta0, "membrane.forces": forces})
    X = m.X
    u, vel = velocity_at(m, X)
    u_inf = np.stack([X[:, 1], 0 * X[:, 1], 0 * X[:, 1]], axis=1)
    np.testing.assert_allclose(u, u_inf, atol=1e-13)  # zero load: the node velocity is u_inf
    d = diagnostics.Diagnostics(m)(X)
    np.testing.assert_allclose(d["D_xy"][0], 1 / 3, atol=2e-4)  # (b - c)/(b + c) at b/c = 2
    ang = d["theta"][0]
    dev = (ang - theta0 + np.pi / 2) % np.pi - np.pi / 2  # inclination is defined modulo pi
    assert abs(dev) < 1e-3  # the trace's major axis from a 16-point periodic spline
    np.testing.assert_allclose(d["volume"][0], 1.0)


def test_equivalent_radius_is_one():
    for shape, kw in (("spheroid", {"capsule.aspect": 2.0}), ("spheroid", {"capsule.aspect": 0.5}),
                      ("table", {"capsule.profile": "evans-fung"})):
        m = make_model(**{"capsule.grid": [16, 8], "capsule.shape": shape, **kw})
        V, _ = diagnostics.volume_area(m.X, m.mesh.triangles, m.mesh.tri_weight, m.mesh.capsule_tri_start)
        np.testing.assert_allclose(V[0], 4 * np.pi / 3, rtol=1e-12)


def test_prolate_major_axis_along_theta0():
    m = make_model(**{"capsule.grid": [16, 8], "capsule.shape": "spheroid", "capsule.aspect": 0.5,
                      "capsule.theta0": 0.3})
    d = diagnostics.Diagnostics(m)(m.X)
    np.testing.assert_allclose(d["theta"][0], 0.3, atol=1e-3)
    np.testing.assert_allclose(d["D_xy"][0], 1 / 3, atol=2e-4)


def test_tabulated_sphere_reproduces_sphere():
    """A table sampling the unit circle's meridian gives the sphere's grid and the same run."""
    a = np.linspace(0, np.pi, 181)
    prof = {"r": np.sin(a).tolist(), "z": np.cos(a).tolist()}
    base = {"capsule.grid": [12, 6], "time.dt": 0.01, "time.t_end": 0.3, "output.every": 10}
    ms = make_model(**base)
    mt = make_model(**{**base, "capsule.shape": "table", "capsule.profile": prof})
    np.testing.assert_allclose(mt.X, ms.X, atol=1e-6)
    rs = simulation.Simulation(ms)
    rt = simulation.Simulation(mt)
    rs.run()
    rt.run()
    np.testing.assert_allclose(rt.series("D_xy"), rs.series("D_xy"), atol=1e-5)


def test_evans_fung_profile_is_biconcave():
    p = shapes.evans_fung_profile()
    rho, zeta = p(np.array([0.0, 0.25 * np.pi, 0.5 * np.pi]))
    assert zeta[0] < zeta[1]  # thinner at the centre than on the torus: a dimple


def test_schedule_stops_the_shear_exactly():
    m = make_model(**{"capsule.grid": [8, 4], "time.dt": 0.03, "time.t_end": 0.2,
                      "flow.schedule": [[0.0, 1.0], [0.1, 0.0]], "output.every": 1})
    s = simulation.Simulation(m)
    s.run()
    t = s.series("t")
    assert np.any(np.isclose(t, 0.1, atol=1e-14))  # a step lands on the breakpoint
    assert m.flow.rate(0.05) == 1.0 and m.flow.rate(0.1) == 0.0 and m.flow.rate(0.15) == 0.0
    # every step sees its own segment's rate (none straddles 0.1): the strain int k dt is 0.1 exactly
    np.testing.assert_allclose(s.state.strain, 0.1, rtol=0, atol=1e-15)


def test_relaxation_time_of_a_slightly_deformed_sphere():
    """Deform at G = 0.05 to kt = 0.1 (D = 0.044), stop, fit ln D: within 5 % of the theory's 12.08 on
    24x12 (measured 12.52; 12.96 on 16x8)."""
    G, ts = 0.05, 0.1
    dt = 0.5 * stepper.explicit_dt_limit(24, 12, G)
    m = make_model(**{"capsule.grid": [24, 12], "membrane.G": G, "time.dt": dt, "time.t_end": ts + 40 * G,
                      "flow.schedule": [[0.0, 1.0], [ts, 0.0]], "output.every": 5})
    s = simulation.Simulation(m)
    s.run()
    fit = relaxation.fit_relaxation(s.series("t"), s.series("D_xy"), 0.0, ts, G)
    np.testing.assert_allclose(fit.tau, 12.08, rtol=0.05)
    assert fit.residual < 1e-3 and 0 < fit.tau_err < 0.01 * fit.tau  # curve_fit's standard error


def test_local_relaxation_times_are_flat_for_one_exponential_and_rise_for_two():
    """fit_relaxation's `local` taus over thirds of its window: one exponential gives its tau in
    every third (1e-10); a sum of two (8 and 2) gives taus that rise towards 8 and stay below it."""
    s = np.linspace(0.0, 30.0, 301)
    G, ts = 0.1, 1.0
    t = ts + G * s
    one = relaxation.fit_relaxation(t, 0.05 * np.exp(-s / 7.0), 0.0, ts, G, start=2.0, floor=1e-12)
    np.testing.assert_allclose([v for _, _, v in one.local], 7.0, rtol=1e-10)
    two = relaxation.fit_relaxation(t, 0.03 * np.exp(-s / 8.0) + 0.03 * np.exp(-s / 2.0), 0.0, ts, G, start=2.0,
                                    floor=1e-12)
    taus = [v for _, _, v in two.local]
    assert len(taus) == 3 and taus[0] < taus[1] < taus[2] < 8.0 and taus[2] > 7.9
