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
from warpcapsule import simulation, theory
from warpcapsule.errors import SceneError
from warpcapsule.model import Model


def model(s, lam=2.0, **extra):
    d = {"capsule": {"mesh": "geodesic", "subdivisions": s}, "membrane": {"law": "neo-hookean", "G": 0.1},
         "flow": {"viscosity_ratio": lam}}
    for k, v in extra.items():
        d.setdefault(k, {}).update(v)
    return Model.from_scene(sc.from_dict(d))


def test_double_layer_identities_with_order():
    """D[E . x] = (16 pi / 5) E . x with errors 0.118, 0.031, 0.0080 (relative 2.0e-2, 5.2e-3, 1.3e-3) on geodesic
    s = 2, 3, 4: order 2. The kernel with the target's own density set to 0 is the plain double layer
    sum_j A_j w_j . T(x_j - p) . n_j: for a constant w it gives Gauss's -8 pi w at points inside the sphere
    (|p| = 0.5) and 0 outside (|p| = 1.6), errors 0.52, 0.13, 0.033 (2.1e-2, 5.2e-3, 1.3e-3 of 8 pi) inside
    and 0.044, 0.011, 0.0027 outside: order 2, a check of the node areas and normals that the rigid
    motions cannot give (the subtracted form's D[1] = D[Omega x x] = 0 holds term by term, whatever they are)."""
    import warp as wp

    from warpcapsule.kernels import double_layer

    rng = np.random.default_rng(3)
    P = rng.normal(size=(40, 3))
    radius = np.r_[np.full(20, 0.5), np.full(20, 1.6)]
    P *= (radius / np.linalg.norm(P, axis=1))[:, None]
    gauss = np.where(radius < 1, -8 * math.pi, 0.0)[:, None, None] * np.eye(3)  # (point, w = e_k, component)
    errs, inside, outside = [], [], []
    for s in (2, 3, 4):
        m = model(s)
        v = m.velocity()
        x = m.vectors(m.X)
        A = m.arrays
        double_layer.launch_node_geometry(v.k_dl, x, A["tris"], A["tri_weight"], A["node_tri_start"], A["node_tri"],
                                          v.area, v.normal)
        X = m.X
        for w in (np.ones_like(X), np.cross([0.3, -0.2, 1.0], X)):  # the subtracted form: by construction
            assert np.abs(v.double_layer(x, w)).max() < 1e-12
        E = np.array([[0.2, 0.5, 0.0], [0.5, -0.3, 0.1], [0.0, 0.1, 0.1]])
        lin = X @ E.T
        D = v.double_layer(x, lin)
        errs.append(np.abs(D - 16 * math.pi / 5 * lin).max() / (16 * math.pi / 5 * np.abs(lin).max()))
        xt, wt, out = m.vectors(P), m.vectors(np.zeros_like(P)), m.zeros(m.types.vec3, len(P))
        R = []
        for k in range(3):
            w = m.vectors(np.tile(np.eye(3)[k], (len(X), 1)))
            wp.launch(v.k_dl.dl_subtracted, dim=len(P), inputs=[xt, wt, x, v.area, v.normal, w], outputs=[out])
            R.append(out.numpy().astype(np.float64))
        err = np.abs(np.stack(R, 1) - gauss)
        inside.append(err[radius < 1].max())
        outside.append(err[radius > 1].max())
    for e, last in ((errs, 2e-3), (inside, 0.05), (outside, 4e-3)):
        order = np.log2(np.array(e[:-1]) / np.array(e[1:]))
        assert e[-1] < last and np.all(order > 1.8), (errs, inside, outside)


def velocity_at_rest(m):
    """The node velocities (host, fp64) of model m at t = 0 (no membrane stress), and its velocity solve."""
    m.flow.set_time(0.0)
    v = m.velocity()
    u = m.zeros(m.types.vec3, m.n_nodes)
    v(m.vectors(m.X), u)
    return u.numpy().astype(np.float64), v


def drop_velocity_parts(X, lam):
    """The drop's velocity at rest, Omega x x and 5 / (2 lambda + 3) E . x, for positions X (simple shear, k = 1)."""
    rot = np.stack([0.5 * X[:, 1], -0.5 * X[:, 0], 0 * X[:, 0]], 1)
    return rot, 5 / (2 * lam + 3) * np.stack([0.5 * X[:, 1], 0.5 * X[:, 0], 0 * X[:, 0]], 1)


@pytest.mark.parametrize("lam", [0.1, 0.5, 2.0, 5.0, 10.0])
def test_velocity_at_rest_is_the_drops(lam):
    """The node velocity of the unstressed sphere: Omega x x + 5 / (2 lambda + 3) E . x (simple shear:
    Omega = -k/2 e_z, E_xy = k/2), so the initial slope of D_xy is 5 / (2 (2 lambda + 3)). Measured
    largest error / largest speed: lambda = 0.1: 7.2e-3, 1.8e-3, 4.7e-4; 2: 2.5e-3, 6.3e-4, 1.6e-4; 10:
    3.0e-3, 7.4e-4, 1.9e-4 on s = 2, 3, 4 (order 2); GMRES 3-7 iterations to 1e-8."""
    errs = []
    for s in (2, 3):
        m = model(s, lam)
        u, v = velocity_at_rest(m)
        ref = sum(drop_velocity_parts(m.X, lam))
        errs.append(np.abs(u - ref).max() / np.abs(ref).max())
        assert v.residual < 1e-8 and 0 < v.iterations < 20
    assert errs[1] < 2.5e-3 and errs[0] / errs[1] > 3.5, errs


@pytest.mark.parametrize("lam", [1e3, 1e4])
def test_a_nearly_rigid_capsule_needs_no_deflation(lam):
    """lambda up to 1e4 (the rigid modes' eigenvalue 1 + kappa = 2 / (1 + lambda) down to 2e-4): GMRES from a cold
    start converges in 8-10 iterations to 1e-8, and the small strain part of the velocity at rest,
    5 / (2 lambda + 3) E . x, keeps the error it has at lambda = 100: 2.1e-2 and 5.3e-3 on s = 2, 3 (measured;
    2.1e-2, 5.1e-3 at 100), so no Wielandt deflation is needed in the allowed range."""
    errs = []
    for s in (2, 3):
        m = model(s, lam)
        u, v = velocity_at_rest(m)
        rot, strain = drop_velocity_parts(m.X, lam)
        errs.append(np.abs(u - rot - strain).max() / np.abs(strain).max())
        assert v.residual < 1e-8 and v.iterations <= 12
    assert errs[1] < 7e-3 and errs[0] / errs[1] > 3.5, errs


def run(lam, s=3, t_end=0.05, dt=0.005):
    m = model(s, lam, time={"dt": dt, "integrator": "rk2", "t_end": t_end}, output={"every": 1})
    sim = simulation.Simulation(m)
    assert sim.run().status == "completed"
    return np.asarray(sim.history["t"]), sim.series("D_xy"), sim


def test_initial_slope_of_D_against_lambda():
    """dD_xy/d(kt) over kt = 0.03-0.09 (geodesic s = 3, G = 10: a membrane too soft to slow the drop within
    the window) against 5 / (2 (2 lambda + 3)), within 1 %: measured -0.73 % (lambda = 0.1), -0.49 % (0.5),
    -0.37 % (1, the explicit path), -0.27 % (2), -0.22 % (5), -0.24 % (10), the drop's own nonlinearity in the
    strain (smaller where 5 / (2 lambda + 3) is). At G = 0.1 over kt = 0.01-0.03 the membrane's resistance and
    the rest mesh's trace floor (D_xy 6e-4 at t = 0 on s = 3) took 1-4 %, and moved by 0.5 % with the trace's
    resampling (docs/method.md)."""
    for lam in (0.5, 1.0, 5.0):
        m = model(3, lam, membrane={"G": 10.0}, time={"dt": 0.01, "integrator": "rk2", "t_end": 0.09}, output={"every": 1})
        sim = simulation.Simulation(m)
        assert sim.run().status == "completed"
        t, D = np.asarray(sim.history["t"]), sim.series("D_xy")
        i, j = int(np.argmin(abs(t - 0.03))), int(np.argmin(abs(t - 0.09)))
        np.testing.assert_allclose((D[j] - D[i]) / (t[j] - t[i]), 5 / (2 * (2 * lam + 3)), rtol=0.01)


def small_G_model(lam, grid, t_end, G=0.0125, **out):
    """A neo-Hookean capsule at small G on a latlong grid, dt = "auto"; `out` the output keys."""
    d = {"capsule": {"grid": grid}, "membrane": {"law": "neo-hookean", "G": G}, "flow": {"viscosity_ratio": lam},
         "time": {"t_end": t_end, "dt": "auto"}, "output": out}
    return Model.from_scene(sc.from_dict(d))


def small_G_run(lam, grid, t_end, G=0.0125):
    """small_G_model with a frame every 0.1 kt: t, D_xy and the two theories at those times, first order
    (theory.D_theory) and with the rotated part's feedback."""
    sim = simulation.Simulation(small_G_model(lam, grid, t_end, G, interval=0.1))
    assert sim.run().status == "completed"
    t, D = sim.series("t")[1:], sim.series("D_xy")[1:]
    return (t, D, theory.D_theory(t, G, law="neo-hookean", lam=lam),
            theory.rotation_theory(t, G, "neo-hookean", lam=lam, feedback=True)["D"])


@pytest.mark.parametrize("lam, grid, t_end, tol", [(5.0, [24, 12], 1.5, 0.02), (0.2, [16, 8], 1.0, 0.04)])
def test_small_G_follows_the_lambda_theory(lam, grid, t_end, tol):
    """G = 0.0125 (issue 18). lambda = 5 on 24x12 to kt 1.5: within 2 % of the theory with the rotated part's
    feedback (measured 1.15 %), while the first-order theory is 4.6 % above the run at kt 1.5: the feedback
    (to leading order (G tau)^2 / 2, tau = 33.1 the slow time at lambda = 5) takes 7.6 % off the steady D (the run
    to kt 6 reads -6.0 % and +1.7 % against the two; docs/lambda/small_g). lambda = 0.2 on 16x8 to kt 1: within
    4 % (measured 3.5 % at kt 0.1, the coarse grid's early trace; 1.6 % after kt 0.3); there the feedback is
    0.5 %, so this case checks the solver, not the feedback. 24x12 to kt 4 and 6: test below (slow)."""
    t, D, first, fb = small_G_run(lam, grid, t_end)
    dev = np.abs(D / fb - 1)
    assert dev.max() < tol, (dev.max(), t[np.argmax(dev)])
    if lam == 5.0:
        assert D[-1] / first[-1] - 1 < -0.04


def test_small_G_stresslet_follows_the_feedback_at_lambda_5(tmp_path):
    """lambda = 5, G = 0.0125, 24x12 to kt 3 with the stresslet; means over the last 4 pi / 24 kt (one passage
    of the trace's nodes) against theory.rotation_theory with and without the rotated part's feedback. The
    feedback takes 0.040 off Sigma_xy / Sigma^S (first order: 1) and 13 % off N1 over the window (16.35 G for
    18.81 G, still relaxing to the steady 16.35 G and 19.0 G); measured Sigma_xy 0.9730 and N1 17.00 G
    (feedback 0.9601, 16.35 G; first order 0.9996, 18.81 G). The run's own grid error on 24x12 is about +0.013 in Sigma_xy and +4 % in N1 (the
    24x12 / 32x16 / 48x24 ladder, docs/method.md, the lambda section), so: Sigma_xy within 0.02 of the
    feedback's and below 0.985, N1 within 6 % of the feedback's and more than 5 % below the first order's."""
    from warpcapsule import output

    G, lam = 0.0125, 5.0
    sim = simulation.Simulation(small_G_model(lam, [24, 12], 3.0, G, interval=0.02, stresslet=True, xdmf=False),
                                path=tmp_path / "s.h5")
    assert sim.run().status == "completed"
    r = output.read_run(tmp_path / "s.h5")
    t = r.t
    m = t >= t[-1] - 4 * np.pi / 24 - 1e-9
    first = theory.rotation_theory(t[m], G, "neo-hookean", lam=lam)
    fb = theory.rotation_theory(t[m], G, "neo-hookean", lam=lam, feedback=True)
    run = {k: float(np.mean(r.diagnostics[k][m])) for k in ("Sxy", "N1")}
    assert abs(run["Sxy"] - np.mean(fb["Sxy"])) < 0.02 and run["Sxy"] < 0.985, run
    np.testing.assert_allclose(run["N1"], np.mean(fb["N1"]), rtol=0.06)
    assert run["N1"] < 0.95 * np.mean(first["N1"]), run


@pytest.mark.slow
@pytest.mark.parametrize("lam, t_end", [(0.2, 4.0), (5.0, 6.0)])
def test_small_G_lambda_theory_24x12(lam, t_end):
    """G = 0.0125 on 24x12 through the transient to steady state: within 2.5 % of the theory with feedback
    (measured 2.41 % at lambda = 0.2, 1.72 % at lambda = 5, and lambda = 1 1.96 % to kt 4: above it at every lambda,
    by the terms even in E it leaves out, O(G) relative: at lambda = 5 0.71 % at G = 0.005, and 1.70 % on 32x16,
    so not a latlong resolution effect). Against the first-order theory lambda = 0.2 is within 2 % (1.92 %) and
    lambda = 5 is not (-6.0 % at steady state: the feedback's 7.6 % less those 1.7 %). At lambda = 0.2 the late
    values include the compressed membrane's wrinkling (roughness 9e-3 from kt 1.1; docs/method.md)."""
    t, D, first, fb = small_G_run(lam, [24, 12], t_end)
    assert np.abs(D / fb - 1).max() < 0.025
    if lam == 0.2:
        assert np.abs(D / first - 1).max() < 0.02
    else:
        assert D[-1] / first[-1] - 1 < -0.05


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
    two = sc.from_dict({"capsule": [{"center": [0, 0, 0]}, {"center": [3, 0, 0]}], "flow": {"viscosity_ratio": 2.0}})
    assert len(two.capsules) == 2  # several capsules: the double layer runs over every surface
    box = sc.from_dict({"domain": {"type": "periodic"}, "flow": {"viscosity_ratio": 2.0}})  # the periodic double layer
    assert box.flow.viscosity_ratio == 2.0  # (tests/test_periodic_lambda.py)
    with pytest.raises(SceneError, match="membrane.forces = 'seed'"):
        sc.from_dict({"membrane": {"forces": "seed"}, "flow": {"viscosity_ratio": 2.0}})
    for step in ("stabilized", "explicit"):  # bending at lambda != 1, either step
        sc.from_dict({"membrane": {"bending": 0.01}, "flow": {"viscosity_ratio": 2.0}, "numerics": {"bending_step": step}})
    one = model(2, 1.0).velocity()
    assert one.name == "explicit" and not any("dl_" in p for p in one.pass_names)  # lambda = 1: no double layer
    assert "dl_subtracted (GMRES)" in model(2, 3.0).velocity().pass_names


@pytest.mark.parametrize("lam", [0.2, 10.0, 1e4])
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
        u[prec], v = velocity_at_rest(m)
        assert v.residual <= v.tol
    np.testing.assert_allclose(u["fp32"], u["fp64"], atol=1e-5 * np.abs(u["fp64"]).max())


# --- several capsules (issue 18, part 6) -------------------------------------------------------------------


def pair_model(s, gap, lam=2.0, **extra):
    d = {"capsule": [{"mesh": "geodesic", "subdivisions": s, "center": [0.0, 0.0, 0.0]},
                     {"mesh": "geodesic", "subdivisions": s, "center": [2.0 + gap, 0.0, 0.0]}],
         "membrane": {"law": "neo-hookean", "G": 0.1}, "flow": {"viscosity_ratio": lam}}
    for k, v in extra.items():
        d.setdefault(k, {}).update(v)
    return Model.from_scene(sc.from_dict(d))


def exterior_double_layer(c, E, xt, n_th=240, n_ph=480):
    """int over the unit sphere about c of w . T(y - x) . n dS, w = E . (y - c), at targets xt outside it:
    a Gauss-Legendre x uniform product rule (spectral for a smooth integrand) with its pole turned
    towards each target, where the integrand peaks."""
    from numpy.polynomial.legendre import leggauss

    xg, wg = leggauss(n_th)
    ph = 2 * np.pi * np.arange(n_ph) / n_ph
    st = np.sqrt(1 - xg ** 2)
    out = np.zeros_like(xt)
    for k, x in enumerate(xt):
        e3 = (x - c) / np.linalg.norm(x - c)
        e1 = np.cross(e3, [0.0, 0.0, 1.0] if abs(e3[2]) < 0.9 else [1.0, 0.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(e3, e1)
        n = (st[:, None, None] * (np.cos(ph)[None, :, None] * e1 + np.sin(ph)[None, :, None] * e2)
             + xg[:, None, None] * e3).reshape(-1, 3)
        wq = np.repeat(wg, n_ph) * (2 * np.pi / n_ph)
        r = c + n - x
        r2 = np.einsum("pi,pi->p", r, r)
        f = -6 * np.einsum("pi,pi->p", n @ E.T, r) * np.einsum("pi,pi->p", r, n) / r2 ** 2.5
        out[k] = (wq * f) @ r
    return out


def other_capsule_errors(s, gap, cross_near=True):
    """Capsule 0's nodes nearest capsule 1 (12 of them), two unit spheres `gap` apart: the error of the other
    capsule's part of D for a global linear field E . x against a fine quadrature (the own part taken from a
    one-capsule model, so its O(h^2) error drops out), and D for w a translation of capsule 0 and a rotation
    of capsule 1 (exactly 0: rigid motions of each), both relative to the largest value of their density."""
    E = np.array([[0.2, 0.5, 0.0], [0.5, -0.3, 0.1], [0.0, 0.1, 0.1]])
    m = pair_model(s, gap, numerics={"cross_near": cross_near})
    v = m.velocity()
    x = m.vectors(m.X)
    v.geometry(x)
    X, cap = m.X, m.mesh.node_capsule
    c1 = np.array([2.0 + gap, 0.0, 0.0])
    one = model(s).velocity()
    one.geometry(one.model.vectors(one.model.X))
    near = np.argsort(np.linalg.norm(X[cap == 0] - c1, axis=1))[:12]
    other = v.double_layer(x, X @ E.T)[cap == 0][near] - one.double_layer(one.model.vectors(one.model.X),
                                                                            one.model.X @ E.T)[near]
    ref = exterior_double_layer(c1, E, X[cap == 0][near])
    scale = np.abs(16 * math.pi / 5 * (X[cap == 0][near] @ E.T) + ref).max()
    w = np.where((cap == 0)[:, None], np.array([0.3, -0.2, 0.5]), np.cross([0.0, 0.0, 1.0], X - c1))
    rigid = np.abs(v.double_layer(x, w)).max() / np.abs(w).max()
    return np.abs(other - ref).max() / scale, rigid


def test_double_layer_between_two_capsules_against_quadrature():
    """Two unit spheres (geodesic s = 2, 3; s = 4 measured with the same helper), gaps 1 to 0.1. The density
    goes in rigid-free (GMRESSolve.rigid_free), so a translation of one capsule beside a rotation of the
    other gives exactly 0 (measured 1e-15). For a global linear field E . x, the other capsule's part of D
    against a fine quadrature (relative to the largest value), node rule alone -> with the near rule:

    | gap | s = 2 | s = 3 | s = 4 |
    | 1 | 3.5e-3 | 9.1e-4 (no triangle that near at s >= 3) | 2.1e-4 |
    | 0.3 | 0.11 -> 1.2e-2 | 5.8e-3 -> 2.0e-3 | 1.8e-3 (none that near) |
    | 0.1 | 6.9 -> 4.1e-2 | 0.70 -> 8.3e-3 | 4.4e-2 -> 1.3e-3 |
    | 0.05, 0.03 (near rule) | 5.9e-2, 6.4e-2 | 1.2e-2, 1.4e-2 | |

    (The node rule alone is this poor because the rigid-free density jumps across the gap; the near rule
    subtracts the density at the nearest point of the other capsule and so does not mind the jump.)"""
    for gap, lin_max in ((1.0, 1.2e-3), (0.3, 2.5e-3), (0.1, 1.2e-2)):
        lin, rig = other_capsule_errors(3, gap)
        assert lin < lin_max and rig < 1e-12, (gap, lin, rig)
    coarse = other_capsule_errors(2, 0.1)
    assert coarse[0] / other_capsule_errors(3, 0.1)[0] > 3  # converging with the mesh
    node_rule = other_capsule_errors(3, 0.1, cross_near=False)
    assert node_rule[0] > 20 * other_capsule_errors(3, 0.1)[0]  # what the near rule is for


def test_a_pair_at_large_lambda_converges_in_lambda():
    """At large lambda the rigid modes' eigenvalue 2 / (1 + lambda) magnifies any rigid part that the discrete
    double layer between capsules gives a rigid motion (an independent review measured capsule 0's x-velocity
    at rest 0.100, 0.107, 0.149 at lambda = 1e2, 1e3, 1e4 on s = 2, gap 1, before the density went in
    rigid-free). Now 0.0996, 0.1024, 0.1027 on s = 2 (pinned: a regression check of this code's values), an
    O(1 / lambda) approach (asserted), and 0.0969, 0.0999 at 1e2, 1e4 on s = 3: the change from 1e2 to 1e4
    is 3.14e-3 on s = 2 and 2.99e-3 on s = 3 (asserted within 10 % of each other), so the mesh difference
    (2.7e-3, 2.8e-3) does not grow with lambda as a spurious rigid part would make it."""
    def x_velocity(s, lam):
        d = {"capsule": [{"mesh": "geodesic", "subdivisions": s, "center": [0.0, 0.0, 0.0]},
                         {"mesh": "geodesic", "subdivisions": s, "center": [3.0 / math.sqrt(2), 3.0 / math.sqrt(2), 0.0]}],
             "membrane": {"law": "neo-hookean", "G": 0.1}, "flow": {"viscosity_ratio": lam}}
        m = Model.from_scene(sc.from_dict(d))
        U, v = velocity_at_rest(m)
        assert v.residual < 1e-8
        return U[m.mesh.node_capsule == 0].mean(0)[0]

    out = {lam: x_velocity(2, lam) for lam in (1e2, 1e3, 1e4)}
    np.testing.assert_allclose([out[l] for l in (1e2, 1e3, 1e4)], [0.0996, 0.1024, 0.1027], atol=5e-4)
    assert abs(out[1e4] - out[1e3]) < 0.2 * abs(out[1e3] - out[1e2])  # the approach is O(1 / lambda)
    fine = {lam: x_velocity(3, lam) for lam in (1e2, 1e4)}
    np.testing.assert_allclose(fine[1e4] - fine[1e2], out[1e4] - out[1e2], rtol=0.1)


def pair_run(lam, t_end=0.1, centers=((-1.2, 0.3, 0.0), (1.2, -0.3, 0.0)), s=2):
    d = {"capsule": [{"mesh": "geodesic", "subdivisions": s, "center": list(c)} for c in centers],
         "membrane": {"law": "neo-hookean", "G": 0.1}, "flow": {"viscosity_ratio": lam},
         "time": {"dt": 0.01, "integrator": "rk2", "t_end": t_end}, "output": {"every": 1}}
    sim = simulation.Simulation(Model.from_scene(sc.from_dict(d)))
    assert sim.run().status == "completed"
    cen = np.asarray(sim.last_frame["centroid"])
    return np.array([sim.series("D_xy", c)[-1] for c in range(len(centers))]), cen, sim


def test_a_pair_at_lambda_near_one_joins_the_explicit_pair():
    """Two capsules 0.47 a apart (geodesic s = 2, inside the near rules' reach): lambda = 1 -+ 1e-3 through
    the GMRES path (double layer over both surfaces, both near rules) against the explicit lambda = 1 pair:
    D_xy and the centroids differ by -+ 1e-3 dX/dlambda, antisymmetric (measured: within 1 %), with
    dD/dlambda near the single capsule's -5 t / 25 (as in test_continuity_at_lambda_one). What this catches:
    a right-hand side b that differs from the explicit pair's velocity (the single layer's near field
    between capsules left out of b would show as a jump at lambda -> 1). What it cannot catch: any error
    in the double layer itself, which enters with kappa and changes sign with lambda - 1 as the correct
    one does (an independent review checked: the own-capsule-only double layer passes too); the
    quadrature test above covers that."""
    D1, c1, s1 = pair_run(1.0)
    assert s1.velocity.name == "explicit"
    Dm, cm, sm = pair_run(0.999)
    Dp, cp, _ = pair_run(1.001)
    assert sm.velocity.name == "gmres" and sm.velocity.near_count.numpy().max() > 0  # the near rule ran
    np.testing.assert_allclose(Dp - D1, -(Dm - D1), rtol=0.03)
    np.testing.assert_allclose(cp - c1, -(cm - c1), rtol=0.05, atol=1e-9)
    np.testing.assert_allclose((Dp - D1) / 1e-3, -5 * 0.1 / 25, rtol=0.2)


def test_a_pair_at_lambda_three_keeps_its_point_symmetry_and_far_pairs_are_single_capsules():
    """The point reflection x -> -x maps the pair (and the shear, and the icosahedral mesh, node set onto
    node set) to itself, so at lambda = 3 capsule 1's nodes are capsule 0's reflected (to the GMRES
    tolerance; D_xy from the traces differs by 4e-4 relatively, at lambda = 1 too: the trace's sampling is
    not reflection-invariant); a pair 20 a apart moves as one capsule alone (the other's disturbance there
    is O((a / r)^2) of the shear)."""
    from scipy.spatial import cKDTree

    D, cen, sim = pair_run(3.0)
    assert sim.velocity.name == "gmres"
    x, cap = sim.state.x.numpy(), sim.model.mesh.node_capsule
    dist, _ = cKDTree(x[cap == 0]).query(-x[cap == 1])
    assert dist.max() < 1e-8, dist.max()
    np.testing.assert_allclose(cen[0], -cen[1], atol=1e-8)
    # far apart: the xy moment of each capsule's nodes about its centroid (D_xy from a geodesic s = 2 trace
    # moves by up to 6 % with the mesh's orientation at this D, so the nodes themselves are compared)
    _, cf, far = pair_run(3.0, centers=((-10.0, 0.0, 0.0), (10.0, 0.0, 0.0)))
    _, c1, one = pair_run(3.0, centers=((0.0, 0.0, 0.0),))

    def moment(y, c):
        return float(np.mean((y[:, 0] - c[0]) * (y[:, 1] - c[1])))

    xf, capf = far.state.x.numpy(), far.model.mesh.node_capsule
    ref = moment(one.state.x.numpy(), c1[0])
    for c in (0, 1):  # measured: 1.5e-4 relative
        np.testing.assert_allclose(moment(xf[capf == c], cf[c]), ref, rtol=1e-3)


def test_bending_runs_at_lambda_not_one_with_explicit_steps():
    """membrane.bending at lambda = 2 with numerics.bending_step = "explicit": dt = "auto" takes the bending
    modes' limit (times stepper.lambda_dt_factor(2, mesh) = 3 / 2.2) and the run completes."""
    from warpcapsule import stepper

    d = {"capsule": {"mesh": "geodesic", "subdivisions": 2}, "membrane": {"law": "neo-hookean", "G": 0.1, "bending": 0.1},
         "flow": {"viscosity_ratio": 2.0}, "numerics": {"bending_step": "explicit"},
         "time": {"dt": "auto", "integrator": "rk23", "t_end": 0.05}}
    s = sc.from_dict(d)
    flat = sc.from_dict({**d, "membrane": {"law": "neo-hookean", "G": 0.1}})
    assert stepper.scene_dt_limit(s) < 0.5 * stepper.scene_dt_limit(flat)  # the bending modes set it (0.030, 0.159)
    sim = simulation.Simulation(Model.from_scene(s))
    assert sim.run().status == "completed" and sim.velocity.name == "gmres"
    assert sim.series("D_xy")[-1] > 0


def test_the_explicit_limit_scales_with_lambda():
    """stepper.lambda_dt_factor against the measured spectral radii (scripts/lambda_stability.py,
    docs/lambda/lambda_stability.md, neo-Hookean G = 0.1): the factor stays under every measured
    rho_1 / rho_lambda, on geodesic (in-plane s = 2, whose c is the larger above lambda = 1, and at lambda = 0.2
    the tightest row, s = 3 with beta = 0.1; within 25 % of it)
    and latlong 24x12 (whose pole-ring modes give the larger c below it)."""
    from warpcapsule.stepper import lambda_dt_factor

    geodesic = {0.2: 749.755 / 1245.52, 2.0: 15.1252 / 10.3303, 5.0: 15.1252 / 5.30214, 10.0: 15.1252 / 2.92886,
                100.0: 15.1252 / 0.323514}
    latlong = {0.01: 57.9942 / 137.625, 0.05: 57.9942 / 130.392, 0.2: 57.9942 / 108.924, 0.5: 57.9942 / 81.9409,
               5.0: 57.9942 / 17.3720}
    for lam, allowed in geodesic.items():
        assert 0.75 * allowed <= lambda_dt_factor(lam, "geodesic") <= allowed, lam
    for lam, allowed in latlong.items():  # below 1 the deforming runs, not the rest state, set it (a = 4)
        assert lambda_dt_factor(lam, "latlong") <= allowed, lam
    for mesh in ("geodesic", "latlong"):
        assert lambda_dt_factor(1.0, mesh) == 1.0 and lambda_dt_factor(1.1, mesh) == 1.0
        assert abs(lambda_dt_factor(1.0 - 1e-9, mesh) - 1.0) < 1e-8  # continuous at lambda = 1
    with pytest.raises(KeyError):
        lambda_dt_factor(0.5, "unmeasured")


@pytest.mark.parametrize("mesh, lam", [({"grid": [24, 12]}, 0.2), ({"grid": [24, 12]}, 0.05), ({"grid": [16, 8]}, 5.0),
                                       pytest.param({"grid": [32, 16]}, 0.05, marks=pytest.mark.slow),
                                       ({"mesh": "geodesic", "subdivisions": 2}, 5.0),
                                       ({"mesh": "geodesic", "subdivisions": 2}, 0.2),
                                       ({"mesh": "geodesic", "subdivisions": 2}, 0.05)],
                         ids=["latlong24x12-0.2", "latlong24x12-0.05", "latlong16x8-5", "latlong32x16-0.05", "geodesic2-5",
                              "geodesic2-0.2",
                              "geodesic2-0.05"])
def test_fixed_steps_at_the_lambda_estimate_run(mesh, lam):
    """Fixed RK2 steps at 1.0 times stepper.scene_dt_limit through the deformation (neo-Hookean G = 0.1, to
    kt = 2) complete. With the first factor, (1 + lambda) / 2 below lambda = 1, latlong 24x12 at lambda = 0.2
    folded an element (an independent review found it; at (1 + lambda) / (2 (1 + 0.3 (1 - lambda))) it still
    folded at kt 1.67), hence latlong's own coefficient (stepper.LOW_LAMBDA: 1.5 from 24x12 folded 32x16 at
    lambda = 0.05, so 4; the 32x16 case is marked slow, 1-2 min); above lambda = 1 the estimate grew
    2.7-fold at lambda = 5, and these runs back it beyond the rest-state spectra. (Latlong 24x12 at
    lambda = 0.01 folds at every step tried, 0.1-0.36 of the lambda = 1 limit: no dt cures it.)"""
    from warpcapsule import stepper

    d = {"capsule": mesh, "membrane": {"law": "neo-hookean", "G": 0.1}, "flow": {"viscosity_ratio": lam},
         "time": {"integrator": "rk2", "dt": 0.001, "t_end": 2.0}, "output": {"interval": 1.0}}
    dt = stepper.scene_dt_limit(sc.from_dict(d))
    d["time"]["dt"] = dt
    sim = simulation.Simulation(Model.from_scene(sc.from_dict(d)))
    r = sim.run()
    assert r.status == "completed", r.reason
    assert sim.series("D_xy")[-1] > 0.1


def _bending_run(lam, step, dt, t_end=1.0):
    import tempfile
    from pathlib import Path

    from warpcapsule import output

    d = {"capsule": {"mesh": "geodesic", "subdivisions": 2}, "membrane": {"law": "neo-hookean", "G": 0.1, "bending": 0.1},
         "flow": {"viscosity_ratio": lam}, "numerics": {"bending_step": step},
         "time": {"dt": dt, "integrator": "rk2", "t_end": t_end, "check_dt": False}, "output": {"interval": 0.25}}
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "r.h5"
        s = simulation.Simulation(Model.from_scene(sc.from_dict(d)), path=p)
        s.run()
        r = output.read_run(p)
        return r.status, r.D_xy[-1], s


@pytest.mark.parametrize("lam", [0.2, 5.0])
def test_stabilized_bending_step_at_lambda_not_one(lam):
    """The stabilized bending step at lambda != 1 (its mobility 1 / (2 mu (1 + lambda) q), components/bending.py):
    neo-Hookean G = 0.1, beta = 0.1, geodesic s = 2. Explicit RK2 at the in-plane limit dt_e grows the
    bending modes and stops; the stabilized step runs it, and its D_xy(kt = 1) approaches the explicit run at
    half the bending limit faster than dt (asserted: order > 1 from dt_e to dt_e / 2; the mobility's scaling,
    tau = dt s with s ~ dt^(1/3), suggests 4/3). Measured errors at dt_e, dt_e / 2, dt_e / 4: 5.4e-4, 2.4e-4,
    3.0e-6 (lambda = 0.2: order 1.15, then the error changes sign), 3.1e-3, 1.1e-3, 4.2e-4 (lambda = 5: 1.48,
    1.42), 1.63e-3, 5.95e-4, 1.95e-4 (lambda = 1: 1.46, 1.61); the reference's own step error 6e-7 and 4e-6."""
    from warpcapsule import stepper

    base = sc.from_dict({"capsule": {"mesh": "geodesic", "subdivisions": 2},
                         "membrane": {"law": "neo-hookean", "G": 0.1, "bending": 0.1}, "flow": {"viscosity_ratio": lam},
                         "time": {"integrator": "rk2", "dt": 0.001}})
    dt_e = stepper.scene_dt_limit(base)
    dt_b = stepper.scene_dt_limit(base.replace(**{"numerics.bending_step": "explicit"}))
    assert dt_e > 4 * dt_b
    status, _, _ = _bending_run(lam, "explicit", dt_e, t_end=10 * dt_e)
    assert status == "stopped"
    _, D_ref, _ = _bending_run(lam, "explicit", 0.5 * dt_b)
    errs = []
    for f in (1.0, 0.5):
        status, D, s = _bending_run(lam, "stabilized", f * dt_e)
        assert status == "completed" and s.velocity.name == "gmres"
        assert s.stepper.stabilizer.lam == lam and s.stepper.stabilizer.iterations_max < 100
        errs.append(abs(D - D_ref))
    assert errs[0] < 5e-3 and errs[1] < 0.5 * errs[0], errs
    # the mobility: s(lambda) = s(1) ((1 + lambda) / 2)^(-4/3) at one dt
    st = s.stepper.stabilizer
    s_lam = st.mobility(0.01)
    st.lam = 1.0
    np.testing.assert_allclose(s_lam / st.mobility(0.01), (0.5 * (1.0 + lam)) ** (-4.0 / 3.0), rtol=1e-12)


@pytest.mark.parametrize("lam", [0.2, 5.0])
def test_device_and_host_gmres_agree(lam, device):
    """numerics.gmres_solver: warp.optim.linear's GMRES on the model's device (the default for one capsule) and
    SciPy's on the host solve the same system: the velocity of a deformed capsule (geodesic s = 2, nodes
    stretched by diag(1.1, 0.95, 0.97), so the membrane loads) within 5e-8 relative (both solve to 1e-8;
    measured 6.2e-9 and 2.1e-9 at lambda = 0.2, 5), SciPy in 7 and 8 iterations (residuals 6.6e-9, 3.0e-9),
    the device in one GMRES(12) cycle (12; 1.0e-14, 1.5e-13): a whole cycle buys the smaller residual. A
    device solve of several capsules is refused by name."""
    us, its = {}, {}
    for solver in ("warp", "scipy"):
        d = {"capsule": {"mesh": "geodesic", "subdivisions": 2}, "membrane": {"law": "neo-hookean", "G": 0.1},
             "flow": {"viscosity_ratio": lam}, "numerics": {"gmres_solver": solver}}
        m = Model.from_scene(sc.from_dict(d), device=device)
        v = m.velocity()
        assert v.on_device is (solver == "warp")
        m.flow.set_time(0.0)
        u = m.zeros(m.types.vec3, m.n_nodes)
        v(m.vectors(m.X * np.array([1.1, 0.95, 0.97])), u)
        us[solver], its[solver] = u.numpy().astype(np.float64), v.iterations
        assert v.residual < 1e-8
    np.testing.assert_allclose(us["warp"], us["scipy"], rtol=0, atol=5e-8 * np.abs(us["scipy"]).max())
    assert its["warp"] == 12 and 5 <= its["scipy"] <= 12, its
    two = {"capsule": [{"mesh": "geodesic", "subdivisions": 1, "center": [0, 0, 0]},
                       {"mesh": "geodesic", "subdivisions": 1, "center": [4, 0, 0]}],
           "flow": {"viscosity_ratio": lam}, "numerics": {"gmres_solver": "warp"}}
    with pytest.raises(SceneError, match='numerics.gmres_solver = "warp": the device solve covers one capsule'):
        sc.from_dict(two)


def test_split_double_layer_sum_matches_the_single_pass(device):
    """kernels/double_layer.py dl_subtracted_split + far_field reduce_partial (a GPU's form: the sources in S blocks) against
    dl_subtracted on a deformed geodesic s = 2 mesh with a random density, S = 7 (blocks of unequal length):
    within 1e-13 relative (the order of the sum differs), and dl_splits' choice (1 on the CPU; on a GPU
    S n >= 2^17, S <= 64)."""
    import warp as wp

    from warpcapsule.kernels import double_layer as kdl

    m = model(2, 3.0)
    k = kdl.build(m.scalar)
    T, n = m.types, m.n_nodes
    rng = np.random.default_rng(5)
    x = wp.array(m.X * np.array([1.1, 0.95, 0.97]), dtype=T.vec3, device=device)
    area = wp.array(rng.uniform(0.01, 0.02, n), dtype=m.scalar, device=device)
    nrm = rng.normal(size=(n, 3))
    normal = wp.array(nrm / np.linalg.norm(nrm, axis=1)[:, None], dtype=T.vec3, device=device)
    w = wp.array(rng.normal(size=(n, 3)), dtype=T.vec3, device=device)
    one, split = (wp.zeros(n, dtype=T.vec3, device=device) for _ in range(2))
    kdl.launch_dl_subtracted(k, x, area, normal, w, one)
    kdl.launch_dl_subtracted(k, x, area, normal, w, split, partial=wp.zeros((7, n), dtype=T.vec3, device=device))
    a, b = one.numpy(), split.numpy()
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-13 * np.abs(a).max())
    assert kdl.dl_splits("cpu", 2000) == 1
    if wp.get_device(device).is_cuda:
        assert kdl.dl_splits(device, 1986) == 64 and kdl.dl_splits(device, 32514) == 5
