"""The geodesic mesh (capsule.mesh = "geodesic", warpcapsule/geodesic.py): topology, the butterfly
refinement, the plane-cut trace, the umbrella roughness (NumPy twin of the device check), the sphere
identities of the single layer and the l = 2 relaxation times with observed orders over three
subdivision levels, the small-G linear theory, and the stable step against the latlong grid."""

import numpy as np
import pytest
import warp as wp

from helpers import make_model, sphere_nodes
from warpcapsule import geodesic, health, simulation, stability, stepper, theory
from warpcapsule.mesh import MESHES
from warpcapsule.stepper import observed_order

GEO = {"capsule.mesh": "geodesic"}


def geo_model(s, device="cpu", **keys):
    return make_model(device, **{**GEO, "capsule.subdivisions": s, **keys})


@pytest.mark.parametrize("s", [0, 1, 2, 3])
def test_topology_is_a_closed_oriented_sphere(s):
    x, t = geodesic.sphere(s)
    n, nt = len(x), len(t)
    assert (n, nt) == (10 * 4**s + 2, 20 * 4**s)
    e, _ = geodesic.edges_of(t)
    assert n - len(e) + nt == 2  # Euler characteristic of a sphere
    vol = np.einsum("ij,ij->i", x[t[:, 0]], np.cross(x[t[:, 1]], x[t[:, 2]])).sum() / 6.0
    assert vol > 0  # outward, counterclockwise
    start, nbr = geodesic.neighbour_csr(n, t)
    deg = np.diff(start)
    assert (deg == 5).sum() == 12 and np.all((deg == 5) | (deg == 6))


def test_butterfly_refinement_is_interpolatory_and_smooth():
    """Coarse nodes are kept and the weights sum to one. The new nodes of the sphere lie closer to it
    than the edge midpoints do (measured at s = 1, 2, 3: 7.1e-3, 2.8e-3, 5.6e-4 against the flat
    midpoints' 3.6e-2, 9.2e-3, 2.3e-3), with an order that grows as the valence-5 vertices thin out
    (1.3, then 2.3)."""
    errs, flat = [], []
    for s in (1, 2, 3):
        x, t = geodesic.sphere(s)
        fine, parent, start, idx, w = geodesic.butterfly_refinement(len(x), t)
        np.testing.assert_allclose(np.add.reduceat(w, start[:-1]), 1.0, atol=1e-14)  # partition of unity
        xf = np.zeros((len(start) - 1, 3))
        np.add.at(xf, np.repeat(np.arange(len(xf)), np.diff(start)), w[:, None] * x[idx])
        np.testing.assert_array_equal(xf[:len(x)], x)
        errs.append(np.abs(np.linalg.norm(xf, axis=1) - 1.0).max())
        e, _ = geodesic.edges_of(t)
        flat.append(np.abs(np.linalg.norm(0.5 * (x[e[:, 0]] + x[e[:, 1]]), axis=1) - 1.0).max())
    order = observed_order(errs, [0.5, 0.25, 0.125])
    assert np.all(np.array(errs) < 0.35 * np.array(flat)) and errs[-1] < 6e-4 and order[-1] > 2.0, (errs, flat, order)


def test_trace_of_a_spheroid():
    """D_xy of the rest spheroid from the plane cut (twice-refined surface): (b - c)/(b + c) = 1/3 at
    b/c = 2 within 2e-3 at s = 3 (measured 3.4e-4), and theta along theta0."""
    from warpcapsule import diagnostics

    m = geo_model(3, **{"capsule.shape": "spheroid", "capsule.aspect": 2.0, "capsule.theta0": 0.3})
    d = diagnostics.Diagnostics(m)(m.X)
    np.testing.assert_allclose(d["D_xy"][0], 1 / 3, atol=2e-3)
    np.testing.assert_allclose(d["theta"][0], 0.3, atol=5e-3)
    np.testing.assert_allclose(d["volume"][0], 1.0, rtol=1e-12)


@pytest.mark.parametrize("s, bias", [(2, 2e-3), (3, 5e-4)])
def test_trace_is_continuous_in_the_cut_plane(s, bias):
    """The rest spheroid (b/c = 2, D_xy = 1/3) moved along z by -0.03 to 0.03 a in 61 steps: the cut plane
    crosses refined vertices and the loop's first crossing changes, which must not move D_xy. Measured
    with the trace resampled at 4 points per latlong meridian (mesh.TRACE_RESAMPLE): spread 2.5e-6 (s = 2),
    1.4e-6 (s = 3), D_xy - 1/3 = -1.3e-3, -2.0e-4; at one point per meridian the spread was 9.7e-5 and
    3.7e-5, the bias -2.9e-3 on s = 2."""
    from warpcapsule import diagnostics

    m = geo_model(s, **{"capsule.shape": "spheroid", "capsule.aspect": 2.0, "capsule.theta0": 0.3})
    dg = diagnostics.Diagnostics(m)
    D = np.array([dg(m.X + np.array([0.0, 0.0, dz]))["D_xy"][0] for dz in np.linspace(-0.03, 0.03, 61)])
    assert np.ptp(D) < 1e-5, np.ptp(D)
    np.testing.assert_allclose(D, 1 / 3, atol=bias)


def test_roughness_twin_and_the_check(device):
    """The device's umbrella roughness equals its NumPy twin; smooth shapes stay O(h^2) below the
    stop, a node-to-node pattern of normal amplitude a reads about a and stops the run."""
    m = geo_model(3, device)
    mon = health.HealthMonitor(m)
    mesh, fam = m.mesh, MESHES.get("geodesic")
    rng = np.random.default_rng(4)
    for amp in (0.0, 1e-3, 0.03):
        x = m.X * (1 + amp * rng.choice([-1.0, 1.0], size=(m.n_nodes, 1)))
        h = mon.measure(wp.array(x, dtype=m.types.vec3, device=device))
        twin = fam.roughness(x, mesh, 0)
        np.testing.assert_allclose(h["sawtooth"][0], twin, rtol=1e-9, atol=1e-15)
        if amp == 0.0:
            assert twin < 5e-4  # measured 3.7e-4: the mesh's own irregularity, O(h^2)
        else:
            assert 0.9 * amp < twin < 1.3 * amp, (amp, twin)  # measured 1.22 a at 1e-3, 1.02 a at 0.03
    with pytest.raises(health.StopRun, match="sawtooth"):  # 0.06 > checks.sawtooth = 0.05; normals still resolved
        mon.check(None, wp.array(m.X * (1 + 0.06 * rng.choice([-1.0, 1.0], size=(m.n_nodes, 1))),
                                 dtype=m.types.vec3, device=device))


def identity_errors(s):
    m = geo_model(s)
    x = sphere_nodes(m)
    vel = m.velocity()
    xa = wp.array(x, dtype=m.types.vec3)
    e = np.array([0.2, 0.5, -0.3])
    u = vel.single_layer(xa, np.tile(e, (len(x), 1)))
    const = np.abs(u - 16 * np.pi / 3 * e).max() / (16 * np.pi / 3 * np.linalg.norm(e))
    un = vel.single_layer(xa, x)
    return const, np.abs(un).max() / (16 * np.pi / 3)


def test_sphere_identities_converge_at_second_order():
    """int G . e dS = (16 pi / 3) e and int G . n dS = 0 on the unit sphere: measured constant
    density 1.48e-2, 3.61e-3, 8.79e-4 at s = 2, 3, 4 (orders 2.04, 2.04; the latlong 32x16 grid with
    482 nodes: 7.6e-3); density n 1.1e-3, 2.4e-4, 6.4e-5 (order 2)."""
    errs = np.array([identity_errors(s) for s in (2, 3, 4)])
    for k, bound in ((0, 1.0e-3), (1, 8e-5)):
        order = observed_order(errs[:, k], [0.25, 0.125, 0.0625])
        assert np.all(order > 1.8) and errs[-1, k] < bound, (errs, order)


def l2_times(s):
    m = geo_model(s, **{"membrane.G": 1.0})
    taus = stability.l2_relaxation_times(m, stability.linearised_velocity(m), overlap=0.8)
    return taus[taus > 5].min(), taus[taus < 5].min()


def test_relaxation_times_approach_theory_with_order():
    """The l = 2 relaxation times of the linearised geodesic capsule against the theory's 12.08 and
    1.358 mu a / (E h): measured (s = 1, 2, 3) slow 13.647, 12.589, 12.217, fast 2.105, 1.545, 1.403
    (observed orders slow 1.6, 1.9; fast 2.0, 2.05; each a five-fold multiplet to round-off; latlong
    24x12: 12.37-12.53, 1.46-1.47)."""
    res = np.array([l2_times(s) for s in (1, 2, 3)])
    exact = np.array(theory.relaxation_times())
    err = np.abs(res - exact)
    for k in range(2):
        order = observed_order(err[:, k], [0.5, 0.25, 0.125])
        assert np.all(order > 1.5), (res, order)
    np.testing.assert_allclose(res[-1], exact, rtol=0.035)  # measured 1.1 %, 3.3 % at s = 3


def test_no_growing_mode():
    m = geo_model(2, **{"membrane.G": 1.0})
    sp = stability.spectrum(m)
    assert sp.n_unstable == 0 and sp.max_real < 0 and sp.n_rigid == 7


def test_small_G_follows_linear_theory_within_2_percent():
    """G = 0.0125, kt <= 1 on s = 3 (642 nodes): measured max deviation 0.83 % (latlong 16x8: 3.3 %)."""
    m = geo_model(3, **{"membrane.G": 0.0125, "time.t_end": 1.0, "output.every": 5})
    s = simulation.Simulation(m)
    assert s.run().ok
    t, D = s.series("t"), s.series("D_xy")
    dev = np.abs(D[1:] / theory.D_theory(t[1:], 0.0125) - 1)
    assert dev.max() < 0.02, dev.max()
    np.testing.assert_allclose(s.series("volume")[-1], 1.0, atol=1e-12)


def test_stable_step_against_the_latlong_grid_at_equal_nodes():
    """The explicit limit set by the smallest spacing: 642 geodesic nodes (s = 3) allow 4.12 times the
    step of 614 latlong nodes (36x18), and 8.20 times at 2562 against 2522 (72x36) (3.83 and 7.62 with the
    latlong c_rho = 0.40 before it was measured on the finer grids)."""
    ratios = []
    for s, (N, M) in ((3, (36, 18)), (4, (72, 36))):
        geo = stepper.scene_dt_limit(geo_model(s).scene)
        ll = stepper.explicit_dt_limit(N, M, 0.05)
        ratios.append(geo / ll)
    np.testing.assert_allclose(ratios, [4.12, 8.20], rtol=0.01)


@pytest.mark.parametrize("factor, ok", [(1.0, True), (2.0, False)])
def test_explicit_limit_holds_on_the_geodesic_mesh(factor, ok):
    """Fixed RK2 steps at factor x the estimate (s = 2, G = 0.0025, 300 steps): stable at 1.0; measured
    stable to 1.6 and folded at 2.0 (s = 3: stable to 1.4, stopped at 1.6)."""
    sc = geo_model(2, **{"membrane.G": 0.0025}).scene
    lim = stepper.scene_dt_limit(sc.replace(**{"time.integrator": "rk2", "time.dt": 0.01, "time.check_dt": False}))
    m = geo_model(2, **{"membrane.G": 0.0025, "time.integrator": "rk2", "time.dt": factor * lim, "time.check_dt": False,
                        "time.t_end": 300 * factor * lim, "output.every": 10})
    assert simulation.Simulation(m).run().ok == ok
