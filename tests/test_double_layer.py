"""Viscosity ratio lambda != 1 (issue 18, first part): the double layer (kernels/double_layer.py) and
its GMRES solve (components/solve.py GMRESSolve).

Known answers on the unit sphere: the subtracted double layer D[w] vanishes for rigid motions and is
(16 pi / 5) E . x for a linear field (so PV int (E.x) . T . n dS = -(4 pi / 5) E . x); at t = 0 (no
membrane stress) the interface moves as a drop's, Omega x x + 5 / (2 lambda + 3) E . x, whose D_xy
grows at 5 / (2 (2 lambda + 3)); lambda -> 1 joins the explicit path."""

import math

import numpy as np
import pytest

from warpcapsule import scene as sc
from warpcapsule import simulation
from warpcapsule.errors import SceneError
from warpcapsule.model import Model


def model(s, lam=2.0, **extra):
    d = {"capsule": {"mesh": "geodesic", "subdivisions": s}, "membrane": {"law": "neo-hookean", "G": 0.1},
         "flow": {"viscosity_ratio": lam}}
    for k, v in extra.items():
        d.setdefault(k, {}).update(v)
    return Model.from_scene(sc.from_dict(d))


def test_double_layer_identities_with_order():
    """D[1] = D[Omega x x] = 0 to round-off; D[E . x] = (16 pi / 5) E . x with errors 0.193, 0.048, 0.012
    (relative 1.9e-2, 4.8e-3, 1.2e-3) on geodesic s = 2, 3, 4: order 2."""
    from warpcapsule.kernels import double_layer

    errs = []
    for s in (2, 3, 4):
        m = model(s)
        v = m.velocity()
        x = m.vectors(m.X)
        A = m.arrays
        double_layer.launch_node_geometry(v.k_dl, x, A["tris"], A["tri_weight"], A["node_tri_start"], A["node_tri"],
                                          v.area, v.normal)
        X = m.X
        for w in (np.ones_like(X), np.cross([0.3, -0.2, 1.0], X)):
            assert np.abs(v.double_layer(x, w)).max() < 1e-12
        E = np.array([[0.2, 0.5, 0.0], [0.5, -0.3, 0.1], [0.0, 0.1, 0.1]])
        lin = X @ E.T
        D = v.double_layer(x, lin)
        errs.append(np.abs(D - 16 * math.pi / 5 * lin).max() / (16 * math.pi / 5 * np.abs(lin).max()))
    order = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert errs[-1] < 2e-3 and np.all(order > 1.8), (errs, order)


@pytest.mark.parametrize("lam", [0.1, 0.5, 2.0, 5.0, 10.0])
def test_velocity_at_rest_is_the_drops(lam):
    """The node velocity of the unstressed sphere: Omega x x + 5 / (2 lambda + 3) E . x (simple shear:
    Omega = -k/2 e_z, E_xy = k/2), so the initial slope of D_xy is 5 / (2 (2 lambda + 3)). Measured
    largest error / largest speed: lambda = 0.1: 7.2e-3, 1.8e-3, 4.7e-4; 2: 2.5e-3, 6.3e-4, 1.6e-4; 10:
    3.0e-3, 7.4e-4, 1.9e-4 on s = 2, 3, 4 (order 2); GMRES 3-7 iterations to 1e-8."""
    errs = []
    for s in (2, 3):
        m = model(s, lam)
        m.flow.set_time(0.0)
        v = m.velocity()
        u = m.zeros(m.types.vec3, m.n_nodes)
        v(m.vectors(m.X), u)
        X = m.X
        c = 5 / (2 * lam + 3)
        ref = np.stack([0.5 * X[:, 1], -0.5 * X[:, 0], 0 * X[:, 0]], 1) + c * np.stack([0.5 * X[:, 1], 0.5 * X[:, 0],
                                                                                    0 * X[:, 0]], 1)
        errs.append(np.abs(u.numpy() - ref).max() / np.abs(ref).max())
        assert v.residual < 1e-8 and 0 < v.iterations < 20
    assert errs[1] < 2.5e-3 and errs[0] / errs[1] > 3.5, errs


def run(lam, s=3, t_end=0.05, dt=0.005):
    m = model(s, lam, time={"dt": dt, "integrator": "rk2", "t_end": t_end}, output={"every": 1})
    sim = simulation.Simulation(m)
    assert sim.run().status == "completed"
    return np.asarray(sim.history["t"]), sim.series("D_xy"), sim


def test_initial_slope_of_D_against_lambda():
    """dD_xy/d(kt) over kt = 0.01-0.03 (geodesic s = 3, G = 0.1) against 5 / (2 (2 lambda + 3)): measured
    -1.3 % (lambda = 0.1), -1.4 % (0.5), -1.3 % (1, the explicit path), -1.1 % (2), -0.9 % (5), -2.9 %
    (10): the finite window and the mesh, the same at lambda = 1; relative to the lambda = 1 run within 1.7 %."""
    slopes = {}
    for lam in (0.5, 1.0, 5.0):
        t, D, _ = run(lam, t_end=0.03)
        slopes[lam] = (D[-1] - D[2]) / (t[-1] - t[2])
    for lam in (0.5, 5.0):
        theory = 5 / (2 * (2 * lam + 3))
        np.testing.assert_allclose(slopes[lam], theory, rtol=0.02)
        np.testing.assert_allclose(slopes[lam] / slopes[1.0], theory / 0.5, rtol=0.01)


def test_continuity_at_lambda_one():
    """lambda = 1 -+ 1e-3 through the GMRES path against the explicit lambda = 1 run: D_xy(kt) differs by
    +-dD/dlambda 1e-3, antisymmetric to 2 %, with dD/dlambda near the initial -5 t / (2 lambda + 3)^2."""
    t, D1, s1 = run(1.0, s=2, t_end=0.1, dt=0.01)
    assert s1.velocity.name == "explicit"
    _, Dm, sm = run(0.999, s=2, t_end=0.1, dt=0.01)
    _, Dp, _ = run(1.001, s=2, t_end=0.1, dt=0.01)
    assert sm.velocity.name == "gmres"
    dm, dp = Dm[-1] - D1[-1], Dp[-1] - D1[-1]
    np.testing.assert_allclose(dp, -dm, rtol=0.02)
    deriv = dp / 1e-3
    np.testing.assert_allclose(deriv, -5 * t[-1] / 25, rtol=0.1)


def test_lambda_scene_checks():
    with pytest.raises(SceneError, match="flow.viscosity_ratio"):
        sc.from_dict({"flow": {"viscosity_ratio": 0.0}})
    with pytest.raises(SceneError, match="2 capsules"):
        sc.from_dict({"capsule": [{"center": [0, 0, 0]}, {"center": [3, 0, 0]}], "flow": {"viscosity_ratio": 2.0}})
    with pytest.raises(SceneError, match="periodic"):
        sc.from_dict({"domain": {"type": "periodic"}, "flow": {"viscosity_ratio": 2.0}})
    with pytest.raises(SceneError, match="membrane.forces = 'seed'"):
        sc.from_dict({"membrane": {"forces": "seed"}, "flow": {"viscosity_ratio": 2.0}})
    with pytest.raises(SceneError, match="bending"):
        sc.from_dict({"membrane": {"bending": 0.01}, "flow": {"viscosity_ratio": 2.0}})
    one = model(2, 1.0).velocity()
    assert one.name == "explicit" and not any("dl_" in p for p in one.pass_names)  # lambda = 1: no double layer
    assert "dl_subtracted (GMRES)" in model(2, 3.0).velocity().pass_names


@pytest.mark.parametrize("lam", [0.2, 10.0])
def test_particle_stress_of_a_drop_at_rest(lam, tmp_path):
    """At t = 0 (no membrane stress) the particle stress is the viscosity-ratio term alone: with
    u = Omega x x + 5/(2 lambda + 3) E . x, (lambda - 1) int (u n + n u) dS gives
    Sigma_xy / Sigma^S = 2 (lambda - 1) / (2 lambda + 3) (-> 1, the rigid sphere's, as lambda -> inf)."""
    m = model(3, lam, time={"dt": 0.001, "integrator": "rk2", "t_end": 0.001}, output={"every": 1, "stresslet": True})
    simulation.Simulation(m, path=tmp_path / "a.h5").run()
    from warpcapsule.output import read_run

    dg = read_run(tmp_path / "a.h5").diagnostics
    sxy = np.asarray(dg["Sxy"])[0]
    assert np.all(dg["gmres_residual"] < 1e-8) and np.all(dg["gmres_iterations"] > 0)
    np.testing.assert_allclose(sxy, 2 * (lam - 1) / (2 * lam + 3), rtol=1e-2)  # measured 0.77 % at lambda = 10 (s = 3)


def test_relaxation_times_against_the_lambda_theory():
    """The discrete linearised spectrum (stability.l2_relaxation_times, geodesic s = 1, 2) against the
    first-order theory's l = 2 times for lambda != 1 (theory.relaxation_times, Barthes-Biesel & Rallison
    1981): slow time lambda = 0.2: 9.083, 8.256 against 7.887; lambda = 5: 36.57, 34.33 against 33.10
    (mu a / (E h)); the errors fall 3.2 and 2.8 times per subdivision, as at lambda = 1 (13.65, 12.59
    against 12.08: 3.1 times): an independent check of the theory's lambda dependence."""
    from warpcapsule import stability, theory

    for lam in (0.2, 5.0):
        slow = theory.relaxation_times("neo-hookean", lam=lam)[0]
        err = []
        for s in (1, 2):
            m = model(s, lam, membrane={"G": 0.05})
            t = stability.l2_relaxation_times(m, stability.linearised_velocity(m) * 0.05)
            err.append(t.max() / slow - 1)
        assert 0 < err[1] < 0.05 and err[0] / err[1] > 2.5, (lam, err)


def test_fp32_solve_converges_and_is_close_to_fp64():
    """fp32 kernels (the GMRES itself in fp64 on the host, tolerance raised to 3e-6): the velocity at
    rest within 1e-5 of fp64's (lambda = 5, s = 2)."""
    u = {}
    for prec in ("fp64", "fp32"):
        m = Model.from_scene(sc.from_dict({"capsule": {"mesh": "geodesic", "subdivisions": 2},
                                           "membrane": {"law": "neo-hookean", "G": 0.1},
                                           "flow": {"viscosity_ratio": 5.0}}), precision=prec)
        m.flow.set_time(0.0)
        v = m.velocity()
        out = m.zeros(m.types.vec3, m.n_nodes)
        v(m.vectors(m.X), out)
        u[prec] = out.numpy().astype(np.float64)
        assert v.residual <= v.tol
    np.testing.assert_allclose(u["fp32"], u["fp64"], atol=1e-5 * np.abs(u["fp64"]).max())
