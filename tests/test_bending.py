"""Bending stiffness (components/bending.py, kernels/bending.py): the Helfrich energy's discrete forces
and the stabilized step. Known answers: zero force in the rest shape and in it rigidly moved, zero net
force and torque, the forces the exact gradient of the discrete energy, the energy 8 pi kappa of a
sphere at c0 = 0, the normal load of a sphere of radius R != a against the closed form with its
observed order, and the stabilized step against explicit steps at the bending limit."""

import tempfile
from pathlib import Path

import numpy as np
import pytest

from warpcapsule import model as mdl
from warpcapsule import output, stepper
from warpcapsule import scene as sc
from warpcapsule import simulation as sim
from warpcapsule.errors import SceneError

BETA, G = 0.05, 0.1
MESHES = {"geodesic:2": {"capsule.mesh": "geodesic", "capsule.subdivisions": 2},
          "latlong:12x6": {"capsule.grid": [12, 6]}}


def bending_of(device="cpu", **keys):
    s = sc.default().replace(**{"membrane.bending": BETA, "membrane.G": G, **keys})
    m = mdl.Model.from_scene(s, device=device)
    return m, m.velocity().forces.bending


def forces(m, b, X):
    F = m.zeros(m.types.vec3, m.n_nodes)
    b.force(m.vectors(X), F)
    return F.numpy().astype(np.float64)


def rotation(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


@pytest.mark.parametrize("mesh", list(MESHES))
@pytest.mark.parametrize("shape", [{}, {"capsule.shape": "spheroid", "capsule.aspect": 2.0}], ids=["sphere", "spheroid"])
def test_rest_shape_and_rigid_motion_are_load_free(device, mesh, shape):
    """c0 = "rest": F_b = 0 at the unstressed shape and after a rotation and translation of it (to
    1e-10 of the force scale kappa / a, i.e. of one curvature-change's worth of load)."""
    m, b = bending_of(device, **MESHES[mesh], **shape)
    scale = b.kappa
    np.testing.assert_allclose(forces(m, b, m.X_rest), 0.0, atol=1e-10 * scale)
    X = m.X_rest @ rotation([1.0, 2.0, 0.5], 0.7).T + np.array([0.3, -1.2, 2.0])
    np.testing.assert_allclose(forces(m, b, X), 0.0, atol=1e-10 * scale)


@pytest.mark.parametrize("mesh", list(MESHES))
@pytest.mark.parametrize("c0", [0.0, 2.0, "rest"])
def test_net_force_torque_and_exact_gradient(device, mesh, c0):
    """On a randomly perturbed shape: sum F = 0 and sum x x F = 0 (translation and rotation
    invariance of the energy), and F = -dE/dx against a central difference of the energy along a
    random direction (relative 1e-6), for each kind of spontaneous curvature."""
    m, b = bending_of(device, **MESHES[mesh], **{"membrane.spontaneous_curvature": c0})
    rng = np.random.default_rng(3)
    X = m.X + 0.03 * rng.standard_normal(m.X.shape)
    F = forces(m, b, X)
    size = np.abs(F).sum()
    np.testing.assert_allclose(F.sum(0), 0.0, atol=1e-12 * size)
    np.testing.assert_allclose(np.cross(X, F).sum(0), 0.0, atol=1e-12 * size)
    d = rng.standard_normal(X.shape)
    eps = 1e-6
    dE = (b.energy(m.vectors(X + eps * d)).sum() - b.energy(m.vectors(X - eps * d)).sum()) / (2 * eps)
    np.testing.assert_allclose(-(F * d).sum(), dE, rtol=1e-6)


def test_sphere_energy_at_zero_spontaneous_curvature():
    """E_b = (kappa/2) int (2/R)^2 dA = 8 pi kappa for every R: 0.5 % at s = 3 (the discrete 2H of the
    geodesic sphere is 1.994 on average there), 1 % on latlong 32x16."""
    for keys, tol in (({"capsule.mesh": "geodesic", "capsule.subdivisions": 3}, 5e-3), ({"capsule.grid": [32, 16]}, 1e-2)):
        m, b = bending_of(**keys, **{"membrane.spontaneous_curvature": 0.0})
        for R in (1.0, 1.7):
            np.testing.assert_allclose(b.energy(m.vectors(R * m.X))[0], 8 * np.pi * b.kappa, rtol=tol)


def sphere_load_errors(s: int, R: float = 1.2, c0: float = 2.0):
    """Normal load density F.n / A of the sphere of radius R at spontaneous curvature c0 against the
    closed form f_n = kappa c0 (2 - c0 R) / R^2 (from E = 2 pi kappa (2 - c0 R)^2 and the virtual work
    -dE/dR = int f_n dA): (rms and max relative error per node, error of the integrated load)."""
    m, b = bending_of(**{"capsule.mesh": "geodesic", "capsule.subdivisions": s, "membrane.spontaneous_curvature": c0})
    X = R * m.X
    F = forces(m, b, X)
    n = X / np.linalg.norm(X, axis=1)[:, None]
    A = np.bincount(b.lnode_node, b.lnode_weight * b.work.A.numpy(), m.n_nodes)  # the energy's own areas
    fn = (F * n).sum(1) / A
    exact = b.kappa * c0 * (2 - c0 * R) / R ** 2
    rel = fn / exact - 1
    total = (F * n).sum() / (exact * 4 * np.pi * R ** 2) - 1
    return np.sqrt(np.mean(rel ** 2)), np.abs(rel).max(), total


def test_sphere_normal_load_closed_form_and_order():
    """Measured (geodesic s = 2, 3, 4, 5): rms 5.4, 2.7, 1.9, 1.4 % (order 1.0, 0.5, 0.5), max 8.3, 6.0,
    5.0, 4.8 % (at or beside the 12 valence-5 vertices: not converging), the integrated load 4.9,
    1.24, 0.31, 0.078 % (order 2.0). The pointwise error of gradient-of-Meyer bending forces is known
    to stall on irregular vertices (Guckenberger et al. 2016, Comput. Phys. Commun. 207, 1)."""
    errs = np.array([sphere_load_errors(s) for s in (2, 3, 4)])
    rms, mx, total = errs.T
    assert np.all(np.diff(rms) < 0) and np.all(np.diff(mx) < 0), errs
    assert rms[-1] < 0.02 and mx[-1] < 0.055, errs
    h = np.array([1.0, 0.5, 0.25])
    order_total = stepper.observed_order(np.abs(total), h)
    assert np.all(order_total > 1.7), (total, order_total)
    assert abs(total[-1]) < 4e-3


def test_scene_checks():
    with pytest.raises(SceneError, match=r"membrane.bending.*energy"):
        sc.default().replace(**{"membrane.bending": 0.01, "membrane.forces": "seed", "time.dt": 0.01,
                                "time.integrator": "rk2", "numerics.volume_correction": "off"})
    with pytest.raises(SceneError, match=r"spontaneous_curvature.*rest"):
        sc.default().replace(**{"membrane.spontaneous_curvature": "flat"})
    with pytest.raises(SceneError, match=r"membrane.bending"):
        sc.default().replace(**{"membrane.bending": -0.1})
    with pytest.raises(SceneError, match=r'numerics.load = "consistent".*lumped'):
        sc.default().replace(**{"membrane.bending": 0.01, "numerics.load": "consistent"})
    sc.default().replace(**{"membrane.bending": 0.01, "numerics.load": "consistent", "numerics.bending_step": "explicit",
                            "time.dt": 1e-4, "time.integrator": "rk2"})


def test_scene_without_bending_runs_no_bending_pass():
    plain = mdl.Model.from_scene(sc.default()).velocity()
    assert plain.forces.bending is None and not any("bending" in p for p in plain.pass_names)
    assert plain.stabilizer("rk23") is None
    m, _ = bending_of()
    v = m.velocity()
    names = v.pass_names
    assert names.index("bending_gather_forces") < names.index("nodal_density")


def test_dt_estimate_with_bending():
    """The estimate's form (stepper.dt_limit): explicit, c_b beta / h_min^3 once bending dominates, so about
    8-fold smaller from geodesic s = 3 to 4; stabilized, the in-plane estimate. Whether it is the stable
    limit: test_explicit_bending_limit_holds."""
    keys = {"capsule.mesh": "geodesic", "membrane.G": G, "time.integrator": "rk2", "time.dt": 1e-4, "time.check_dt": False}
    lim = {}
    for s in (3, 4):
        for step in ("explicit", "stabilized"):
            scn = sc.default().replace(**keys, **{"capsule.subdivisions": s, "membrane.bending": 0.5,
                                                  "numerics.bending_step": step})
            lim[s, step] = stepper.scene_dt_limit(scn)
        lim[s, "none"] = stepper.scene_dt_limit(sc.default().replace(**keys, **{"capsule.subdivisions": s}))
    np.testing.assert_allclose(lim[3, "explicit"] / lim[4, "explicit"], 8.0, rtol=0.05)
    assert lim[3, "stabilized"] == lim[3, "none"] and lim[4, "stabilized"] == lim[4, "none"]
    with pytest.raises(SceneError, match=r"bending 0.5 stepped explicitly.*stabilized"):
        sc.default().replace(**{**keys, "time.check_dt": True, "capsule.subdivisions": 4, "membrane.bending": 0.5,
                                "numerics.bending_step": "explicit"})


def run_D(keys, t_end=1.0, device="cpu", precision="fp64"):
    """(status, D_xy at t_end, the Simulation) of the neo-Hookean G = 0.1, beta = 0.1 capsule on geodesic s = 2."""
    base = sc.default().replace(**{"membrane.bending": 0.1, "membrane.G": G, "membrane.law": "neo-hookean",
                                   "capsule.mesh": "geodesic", "capsule.subdivisions": 2, "time.integrator": "rk2",
                                   "time.dt": 0.01, "time.t_end": t_end, "output.interval": 0.25,
                                   "time.check_dt": False})
    scn = base.replace(**keys)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "r.h5"
        s = sim.Simulation(mdl.Model.from_scene(scn, device=device, precision=precision), path=p)
        s.run()
        r = output.read_run(p)
        return r.status, r.D_xy[-1], s


@pytest.mark.parametrize("factor, status", [(1.0, "completed"), (2.0, "stopped")])
def test_explicit_bending_limit_holds(factor, status):
    """Explicit RK2 at factor x the bending estimate (neo-Hookean G = 0.1, beta = 0.1, geodesic s = 2, to kt = 1):
    measured completed at 0.5, 1.0 and 1.5 (D_xy 0.18541, 0.18540, 0.18468), stopped at 2.0 (19 steps)
    and 3.0 (6 steps)."""
    scn = sc.default().replace(**{"membrane.bending": 0.1, "membrane.G": G, "capsule.mesh": "geodesic",
                                  "capsule.subdivisions": 2, "time.integrator": "rk2", "time.dt": 0.01,
                                  "numerics.bending_step": "explicit"})
    dt_b = stepper.scene_dt_limit(scn)
    assert run_D({"numerics.bending_step": "explicit", "time.dt": factor * dt_b})[0] == status


def test_stabilized_step_runs_at_the_in_plane_limit_and_converges(device):
    """Neo-Hookean, G = 0.1, beta = 0.1, geodesic s = 2: the explicit bending estimate is 0.0198, the
    in-plane one 0.093. Explicit RK2 at the in-plane step grows the bending modes and stops; the
    stabilized step runs it, and its D_xy(kt = 1) approaches the explicit one at half the bending
    estimate at order 1.5 (measured 1.63e-3, 5.95e-4, 1.95e-4 at dt_e, dt_e/2, dt_e/4: orders 1.46, 1.61;
    on s = 3 6.2e-4, 2.4e-4, 9.2e-5, order 1.4: scripts/bending_cost.py); asserted above order 1.2 on dt_e, dt_e/2."""
    scn = sc.default().replace(**{"membrane.bending": 0.1, "membrane.G": G, "capsule.mesh": "geodesic",
                                  "capsule.subdivisions": 2, "time.integrator": "rk2", "time.dt": 0.01})
    dt_b = stepper.scene_dt_limit(scn.replace(**{"numerics.bending_step": "explicit"}))
    dt_e = stepper.scene_dt_limit(scn)
    assert dt_e > 4 * dt_b
    status, _, _ = run_D({"numerics.bending_step": "explicit", "time.dt": dt_e}, t_end=0.5, device=device)
    assert status == "stopped"
    status, D_ref, _ = run_D({"numerics.bending_step": "explicit", "time.dt": 0.5 * dt_b}, device=device)
    assert status == "completed"
    errs = []
    for f in (1.0, 0.5):
        status, D, s = run_D({"time.dt": f * dt_e}, device=device)
        assert status == "completed"
        assert s.stepper.stabilizer.iterations_max < BendingIterationsCap
        errs.append(abs(D - D_ref))
    assert errs[0] < 3e-3 and errs[0] / errs[1] > 2.3, errs


BendingIterationsCap = 200


def test_unconverged_bending_solve_stops_the_run(monkeypatch):
    """A solve that does not reach its tolerance is a stop with the reason, not a silent wrong step."""
    from warpcapsule.components.bending import BendingStep

    monkeypatch.setattr(BendingStep, "max_iterations", 1)
    monkeypatch.setattr(BendingStep, "check_every", 1)
    scn = sc.default().replace(**{"membrane.bending": 0.1, "membrane.G": G, "capsule.mesh": "geodesic",
                                  "capsule.subdivisions": 2, "time.integrator": "rk2", "time.dt": 0.05})
    status, _, s = run_D({"time.dt": stepper.scene_dt_limit(scn)}, t_end=0.2)
    assert status == "stopped" and s.stepper.stabilizer.solves == 1 and s.stepper.stabilizer.iterations_max == 1


def test_stabilized_step_in_fp32(device):
    """fp32 (its own tolerance and finite-difference step, BendingStep): runs at the in-plane limit on
    s = 2 and 3; D_xy(kt = 1) against the fp64 run measured 1.3e-7 (s = 2), 7.3e-5 (s = 3), 1.7e-6
    (s = 4). (With the fp32 solve at a relative residual of 1e-4 instead of 3e-6 it was 6.7e-4 at s = 2,
    at every step size: the solve's tolerance, not the precision, set it.)"""
    for s_ in (2, 3):
        keys = {"capsule.subdivisions": s_, "time.dt": 0.01}
        scn = sc.default().replace(**{"membrane.bending": 0.1, "membrane.G": G, "capsule.mesh": "geodesic",
                                      "time.integrator": "rk2", **keys})
        keys["time.dt"] = stepper.scene_dt_limit(scn)
        st32, D32, _ = run_D(keys, device=device, precision="fp32")
        st64, D64, _ = run_D(keys, device=device)
        assert st32 == st64 == "completed"
        assert abs(D32 - D64) < 2e-4, (s_, D32, D64)
