"""Linear stability about the unstressed shape (warpcapsule/stability.py).

Energy-consistent scheme: every eigenvalue of the velocity linearised at rest has Re <= 0 (neutral:
the six rigid motions and the volume, which the volume constraint holds) for every law, the sphere and a spheroid; the slowest shape modes approach
the theory's 12.08 and 1.358. The seed's scheme grows grid-scale modes: measured here its largest
growth rate x G is 0.0578 on 16x8, matching the independent measurement 0.058 quoted in issue 2.
"""

import numpy as np
import pytest

from helpers import make_model
from warpcapsule import stability


l2_relaxation_times = stability.l2_relaxation_times


@pytest.mark.parametrize("law", ["seed", "skalak", "neo-hookean"])
@pytest.mark.parametrize("grid", [[8, 4], [16, 8]])
def test_energy_scheme_has_no_growing_mode(law, grid):
    m = make_model(**{"capsule.grid": grid, "membrane.law": law, "membrane.G": 1.0, "membrane.C": 5.0})
    sp = stability.spectrum(m)
    assert sp.n_rigid == 7  # six rigid motions and the volume (held by the volume constraint)
    assert sp.n_unstable == 0 and sp.max_real < 0, sp.max_real


def test_energy_scheme_spheroid_has_no_growing_mode():
    m = make_model(**{"capsule.grid": [12, 6], "capsule.shape": "spheroid", "capsule.aspect": 2.0,
                      "capsule.theta0": 0.4, "membrane.G": 1.0})
    sp = stability.spectrum(m)
    assert sp.n_unstable == 0 and sp.max_real < 0, sp.max_real


def _l2_times(grid):
    m = make_model(**{"capsule.grid": grid, "membrane.G": 1.0})
    taus = l2_relaxation_times(m, stability.linearised_velocity(m))
    return taus[taus > 5], taus[taus < 5]


def test_relaxation_times_approach_theory():
    """Measured l = 2 times (default scheme): 16x8 slow 12.69-13.01, fast 1.62-1.65;
    24x12 slow 12.37-12.53, fast 1.46-1.47 (theory 12.08, 1.358; the seed's own 16x8 run gave 12.7)."""
    slow, fast = _l2_times([16, 8])
    assert len(slow) >= 3 and len(fast) >= 3
    np.testing.assert_allclose(slow.min(), 12.08, rtol=0.06)
    np.testing.assert_allclose(fast.min(), 1.358, rtol=0.25)


@pytest.mark.slow
def test_relaxation_times_converge():
    s16, f16 = _l2_times([16, 8])
    s24, f24 = _l2_times([24, 12])
    assert abs(s24.min() - 12.08) < 0.6 * abs(s16.min() - 12.08)
    assert abs(f24.min() - 1.358) < 0.6 * abs(f16.min() - 1.358)


def test_seed_scheme_grows_grid_scale_modes():
    m = make_model(**{"capsule.grid": [16, 8], "membrane.forces": "seed", "membrane.G": 1.0})
    sp = stability.spectrum(m)
    assert sp.n_unstable > 20
    np.testing.assert_allclose(sp.max_real, 0.058, rtol=0.05)


def test_energy_scheme_no_growing_mode_24x12():
    m = make_model(**{"capsule.grid": [24, 12], "membrane.G": 1.0})
    sp = stability.spectrum(m)
    assert sp.n_unstable == 0 and sp.max_real < 0, sp.max_real  # measured -0.0139


@pytest.mark.slow
@pytest.mark.parametrize("grid", [[32, 16]])
def test_energy_scheme_no_growing_mode_fine(grid):
    m = make_model(**{"capsule.grid": grid, "membrane.G": 1.0})
    sp = stability.spectrum(m)
    assert sp.n_unstable == 0 and sp.max_real < 0, sp.max_real


def test_the_spectrum_refuses_capsules_of_different_G(capsys):
    """sigma G is in units of E h / (mu a) of one G: capsules with their own different G are refused
    before the eigen-analysis, naming the values."""
    from warpcapsule import cli

    two = ["stability", "pair", "--set", "capsule.0.grid=[8, 4]", "--set", "capsule.1.grid=[8, 4]"]
    assert cli.main([*two, "--set", "capsule.1.membrane.G=0.2"]) == 2
    assert "different membrane.G (0.05, 0.2)" in capsys.readouterr().err


@pytest.mark.parametrize("keys", [{"capsule.grid": [16, 8], "membrane.law": "neo-hookean"},
                                  {"capsule.mesh": "geodesic", "capsule.subdivisions": 2, "membrane.bending": 0.01,
                                   "numerics.bending_step": "explicit"}], ids=["latlong-16x8", "geodesic-2-bending"])
def test_the_matrix_free_radius_is_the_dense_spectrum_s(keys):
    """stability.spectral_radius (ARPACK on Jacobian-vector products) against the largest |sigma G| of the
    formed Jacobian's eigenvalues (measured: equal within 6e-11 in 75-104 products; 16x8 114 nodes, s = 2
    with bending 162 nodes)."""
    m = make_model(**{"membrane.G": 0.5, **keys})
    ev = stability.spectrum(m).eigenvalues
    r = stability.spectral_radius(m, k=3)
    np.testing.assert_allclose(r.rho_G, np.abs(ev).max(), rtol=1e-6)  # ARPACK's tol (measured 6e-11)
    # each one found is an eigenvalue (a degenerate one, as on the icosahedral mesh, may come once)
    near = [np.abs(ev - w).min() for w in r.eigenvalues]
    np.testing.assert_allclose(near, 0.0, atol=1e-6 * r.rho_G)
    assert r.max_real < 0 and 0 < r.matvecs < 6 * m.n_nodes  # fewer evaluations than forming J


def test_the_stability_command_gives_the_radius_and_the_step_it_allows(capsys):
    """`warpcapsule stability --radius`: the spectral radius (matrix-free) and the explicit limit it sets, r / rho,
    beside the dt = "auto" estimate; checked against the dense spectrum of the same scene (16x8, G = 0.05)."""
    import re

    from warpcapsule import cli, stepper

    keys = ["--set", "capsule.grid=[16, 8]", "--set", "membrane.law=neo-hookean"]
    assert cli.main(["stability", "--radius", *keys]) == 0
    out = capsys.readouterr().out
    rho = float(re.search(r"spectral radius ([0-9.e+-]+) E h", out).group(1))
    frac = float(re.search(r"estimate [0-9.e+-]+ is ([0-9.]+) of it", out).group(1))
    m = make_model(**{"capsule.grid": [16, 8], "membrane.law": "neo-hookean"})
    G = m.scene.membrane.G
    dense = np.abs(stability.spectrum(m).eigenvalues).max()
    np.testing.assert_allclose(rho, dense, rtol=1e-4)  # printed to 5 digits
    r = stepper.REAL_AXIS_LIMIT[m.scene.time.integrator]
    np.testing.assert_allclose(frac, stepper.scene_dt_limit(m.scene) * dense / G / r, rtol=2e-3)
    assert frac <= 1.0  # the estimate stays within the rest state's limit here
    # bending with the stabilized step: rho has the bending modes, which the estimate leaves out; it says so
    assert cli.main(["stability", "--radius", "--set", "capsule.grid=[8, 4]", "--set", "membrane.bending=0.05"]) == 0
    out = capsys.readouterr().out
    assert "stabilized" in out and "above: the estimate admits" not in out


def _rest_margin(keys, tol=1e-6):
    """The dt = "auto" estimate over the rest state's explicit limit r / rho (rho: stability.spectral_radius)."""
    from warpcapsule import stepper

    m = make_model(**{"membrane.law": "neo-hookean", "membrane.G": 0.1, "time.integrator": "rk2", "time.dt": 1e-3,
                      "time.check_dt": False, **keys})
    rho = stability.spectral_radius(m, k=3, tol=tol).rho_G / 0.1
    return stepper.scene_dt_limit(m.scene) * rho / stepper.REAL_AXIS_LIMIT["rk2"]


FINE = {"latlong-48x24": {"capsule.grid": [48, 24]}, "latlong-64x32": {"capsule.grid": [64, 32]},
        "geodesic-4": {"capsule.mesh": "geodesic", "capsule.subdivisions": 4}}


@pytest.mark.parametrize("keys", [{"capsule.grid": [16, 8]}, {"capsule.grid": [32, 16]},
                                  {"capsule.mesh": "geodesic", "capsule.subdivisions": 3}],
                         ids=["latlong-16x8", "latlong-32x16", "geodesic-3"])
def test_the_step_estimate_stays_within_the_rest_state_s_limit(keys):
    """stepper.scene_dt_limit against the rest state's RK2 limit 2 / rho, measured matrix-free (neo-Hookean
    G = 0.1). Measured c = rho G h_min on latlong: 0.367, 0.407, 0.419, 0.417, 0.374, 0.312 on 16x8, 32x16,
    48x24, 64x32, 96x48, 128x64; with c_rho = 0.40 the estimate was 1.017 and 1.047 times the limit on
    32x16 and 48x24, and a relaxation on 48x24 at fixed dt = the estimate grew a grid-scale mode and folded at
    kt 3.36, where 0.95 times it ran to kt 8.5 (docs/method.md, time stepping). Geodesic s = 1-5: the estimate
    is 0.61-0.75 of the limit. 32x16 fails with the former constant; 48x24, 64x32 and s = 4 are slow."""
    assert _rest_margin(keys) <= 1.0


@pytest.mark.slow
@pytest.mark.parametrize("keys", list(FINE.values()), ids=list(FINE))
def test_the_step_estimate_stays_within_the_rest_state_s_limit_on_finer_grids(keys):
    assert _rest_margin(keys, tol=1e-3) <= 1.0


@pytest.mark.parametrize("grid", [[24, 12], [32, 16]])
def test_the_seed_scheme_s_step_estimate_stays_within_its_rest_limit(grid):
    """The seed's scheme (its own law): measured c = rho G h_min 0.180, 0.190 on 24x12, 32x16 (0.190 on 48x24,
    0.184 on 64x32); its c_rho, 0.18 before, now 0.20."""
    assert _rest_margin({"capsule.grid": grid, "membrane.forces": "seed", "membrane.law": "seed"}, tol=1e-4) <= 1.0


@pytest.mark.slow
def test_a_relaxation_at_the_estimated_step_stays_smooth(tmp_path):
    """48x24, neo-Hookean G = 0.1, shear to kt 0.5 then rest, fixed RK2 dt = the estimate, to kt 8.5: with
    c_rho = 0.40 (dt 0.008543) a grid-scale mode grew from the rest state and folded an element at kt 3.36;
    0.9 and 0.95 times that step ran through, as the rest state's limit (0.955 times it) says."""
    from warpcapsule import simulation, stepper

    keys = {"capsule.grid": [48, 24], "membrane.law": "neo-hookean", "membrane.G": 0.1, "time.integrator": "rk2",
            "time.dt": 1e-3, "flow.schedule": [[0.0, 1.0], [0.5, 0.0]], "output.interval": 0.5}
    dt = stepper.scene_dt_limit(make_model(**keys).scene)
    m = make_model(**{**keys, "time.dt": dt, "time.t_end": 8.5})
    r = simulation.Simulation(m, path=tmp_path / "r.h5").run()
    assert r.status == "completed", r.reason


def test_every_force_scheme_has_its_step_constants():
    """stepper.dt_limit reads c_rho, c_rest and c_shear per mesh family of each scheme: every family a scheme
    runs has all three, and c_rest (the measured peak at rest) is at most c_rho (the rest form with headroom),
    so the sheared form never lowers the rest estimate's rate."""
    from warpcapsule.components import FORCES

    from warpcapsule import laws, stepper

    for name in FORCES.names():
        f = FORCES.get(name)
        assert set(f.c_rho) == set(f.c_rest) == set(f.c_shear), name
        for mesh in f.c_rho:
            assert 0 < f.c_rest[mesh] <= f.c_rho[mesh] and f.c_shear[mesh] >= 0, (name, mesh)
    for (forces, law), c in stepper.SHEARED_C.items():  # the laws' own terms: every family of their scheme
        assert forces in FORCES.names() and law in laws.LAWS and set(c) == set(FORCES.get(forces).c_rho)
    for key, c in stepper.SHEARED_SQRT.items():  # the sqrt(stiffness) form: only beside a linear term of its own
        assert key in stepper.SHEARED_C and set(c) == set(stepper.SHEARED_C[key]) and all(v > 0 for v in c.values())


def _sheared_margins(keys, G, kt, tol=1e-4):
    """The RK2 estimate (today's, and the rest form c_rho / (G h_min) alone: scene_dt_limit(sheared=False)) over the
    explicit limit 2 / rho of the shape after kt of shear (neo-Hookean unless keys say, dt = "auto"), rho
    measured matrix-free there, flow off (ARPACK's relative tolerance tol: the margins to about that)."""
    from warpcapsule import simulation, stepper

    base = {"membrane.law": "neo-hookean", "membrane.G": G, **keys}
    s = simulation.Simulation(make_model(**{**base, "time.t_end": kt, "output.frames": False}))
    r = s.run()
    assert r.status == "completed", r.reason
    m = make_model(**{**base, "time.integrator": "rk2", "time.dt": 1e-3, "time.check_dt": False})
    rho = stability.spectral_radius(m, x=s.state.x.numpy(), k=3, tol=tol).rho_G / G
    c, mb = m.scene.capsules[0], m.scene.membrane_of(0)
    est, rest = (stepper.scene_dt_limit(m.scene, sheared=sh) for sh in (True, False))
    # the same with half the term: above 1 where the shape needs more than half of it
    from unittest import mock

    from warpcapsule.components import FORCES

    table = stepper.SHEARED_C.get((mb.forces, mb.law), FORCES.get(mb.forces).c_shear)
    sqrt = stepper.SHEARED_SQRT.get((mb.forces, mb.law), {c.mesh: float("inf")})
    with mock.patch.dict(table, {c.mesh: 0.5 * table[c.mesh]}), mock.patch.dict(sqrt, {c.mesh: 0.5 * sqrt[c.mesh]}):
        half = stepper.scene_dt_limit(m.scene)
    return est * rho / 2.0, rest * rho / 2.0, half * rho / 2.0


SHEARED = {"geodesic-2-G2-kt1.5": ({"capsule.mesh": "geodesic", "capsule.subdivisions": 2}, 2.0, 1.5, False),
           "geodesic-3-G1-kt1": ({"capsule.mesh": "geodesic", "capsule.subdivisions": 3}, 1.0, 1.0, True),
           "latlong-24x12-G5-kt3": ({"capsule.grid": [24, 12]}, 5.0, 3.0, True),
           "skalak-C1-geodesic-2-G1-kt3": ({"capsule.mesh": "geodesic", "capsule.subdivisions": 2,
                                            "membrane.law": "skalak", "membrane.C": 1.0}, 1.0, 3.0, True)}
SHEARED_FINE = {"geodesic-4-G1-kt1": ({"capsule.mesh": "geodesic", "capsule.subdivisions": 4}, 1.0, 1.0),
                "latlong-32x16-G5-kt3": ({"capsule.grid": [32, 16]}, 5.0, 3.0)}


@pytest.mark.parametrize("keys, G, kt, needs_most", list(SHEARED.values()), ids=list(SHEARED))
def test_the_step_estimate_stays_within_the_sheared_shapes_limit(keys, G, kt, needs_most):
    """Early in the shear transient at G >= 0.5 the shape is stiffer than the rest state (compressed elements,
    the neo-Hookean law stiffening under areal compression): the rest form c_rho / (G h_min) was measured at
    1.508, 1.376 and 1.706 times these shapes' RK2 limits (docs/stability/sheared_radius/transient/sheared_stiffness.md;
    up to 3.14 on geodesic s = 4 at G = 5), and for Skalak's law (C = 1), which hardens under stretch, 2.385
    at kt 3 (transient/skalak-C1/; up to 5.9). The estimate's term c_shear / h_min keeps it below them
    (0.580, 0.818, 0.797, 0.695 measured); the rest form's margin above 1.1 shows each case tests the term,
    and each needs most of its c_shear (latlong 24x12 at G = 5, kt 3: >= 0.063 of 0.10; geodesic s = 3 at
    G = 1: >= 0.37 of 0.55; Skalak on s = 2: >= 0.97 of 1.6, above the neo-Hookean 0.55): with half of it
    their margin is above 1."""
    today, rest_form, half = _sheared_margins(keys, G, kt)
    assert today <= 1.0 and rest_form > 1.1, (today, rest_form)
    assert half > 1.0 if needs_most else half <= 1.0, half


def test_a_stiff_skalak_membrane_gets_the_longer_step_it_can_take():
    """Skalak at C = 50 (stiffness 25.5; geodesic s = 2, G = 1, kt 3): the rest form is unsafe (margin 1.171);
    the sheared term scaled by the stiffness gave a step 0.368 of the shape's limit; its sqrt(stiffness) form
    (stepper.SHEARED_SQRT) gives 0.735 (measured), still below 1."""
    from unittest import mock

    from warpcapsule import stepper

    keys = {"capsule.mesh": "geodesic", "capsule.subdivisions": 2, "membrane.law": "skalak", "membrane.C": 50.0}
    today, rest_form, _ = _sheared_margins(keys, 1.0, 3.0)
    with mock.patch.dict(stepper.SHEARED_SQRT, clear=True):
        linear, _, _ = _sheared_margins(keys, 1.0, 3.0)
    assert rest_form > 1.1 and today <= 0.95 and linear < 0.5 and today > 1.5 * linear, (rest_form, today, linear)


@pytest.mark.slow
@pytest.mark.parametrize("keys, G, kt", list(SHEARED_FINE.values()), ids=list(SHEARED_FINE))
def test_the_step_estimate_stays_within_the_sheared_shapes_limit_on_finer_grids(keys, G, kt):
    """Measured: rest form 1.477, 1.951; today 0.878, 0.912 (geodesic s = 4 at G = 1, latlong 32x16 at G = 5)."""
    today, rest_form, _ = _sheared_margins(keys, G, kt, tol=1e-3)
    assert today <= 1.0 and rest_form > 1.1, (today, rest_form)
