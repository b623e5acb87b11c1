"""Known answers for the membrane kernels (kernels/membrane.py, kernels/traction.py).

* zero tension, force and traction in the unstressed state and after a rigid motion (round-off);
* principal tensions of every law against closed forms for uniaxial, equibiaxial and general stretch;
* energy-consistent forces: the exact gradient of the discrete energy (finite differences), zero net
  force and torque (round-off), symmetric stiffness;
* isotropic tension gamma on a sphere: Delta f = (2 gamma / a) n, converging at second order, poles included.
"""

import numpy as np
import pytest
import warp as wp

from helpers import SMALL_MESH, make_model, mesh_forces
from warpcapsule import laws, stability
from warpcapsule.kernels import common, membrane

from warpcapsule.stepper import observed_order


def rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


@pytest.mark.parametrize("mesh, forces", mesh_forces())
@pytest.mark.parametrize("law", list(laws.LAWS))
def test_unstressed_and_rigid_motion_give_zero_load(device, mesh, forces, law):
    m = make_model(device, **{**SMALL_MESH[mesh], "membrane.forces": forces, "membrane.law": law,
                              "membrane.G": 0.1, "membrane.C": 3.0})
    X = m.X
    vel = m.velocity()
    R = rotation([0.3, -1.0, 0.5], 0.7)
    for x in (X, X @ R.T + np.array([0.4, -1.2, 2.0])):
        xa = wp.array(x, dtype=m.types.vec3, device=device)
        vel.loads(xa)
        b = vel.forces.outputs
        if forces == "seed":
            np.testing.assert_allclose(b["node_T"].numpy(), 0.0, atol=1e-13)
            np.testing.assert_allclose(b["elem_f"].numpy(), 0.0, atol=1e-12)
        else:
            np.testing.assert_allclose(b["F"].numpy(), 0.0, atol=1e-13)
            np.testing.assert_allclose(b["f"].numpy(), 0.0, atol=1e-12)


def _principal(law, p, l1, l2):
    """Independent closed forms (not via W): T1, T2 for principal stretches l1, l2 (units of p)."""
    J = l1 * l2
    if law == "seed":  # eq. (2.13): T = Eh/(3J) [(2 ln J - 1) I + Lambda^2]
        return p[0] / (3 * J) * (2 * np.log(J) - 1 + l1**2), p[0] / (3 * J) * (2 * np.log(J) - 1 + l2**2)
    if law == "skalak":  # Skalak et al. (1973): T1 = B l1/(2 l2) (l1^2 - 1) + C/2 J (J^2 - 1)
        B, C = p[0], p[1]
        return (B * l1 / (2 * l2) * (l1**2 - 1) + 0.5 * C * J * (J**2 - 1),
                B * l2 / (2 * l1) * (l2**2 - 1) + 0.5 * C * J * (J**2 - 1))
    Gs = p[0]  # neo-Hookean: T1 = Gs / J (l1^2 - 1 / J^2)
    return Gs / J * (l1**2 - 1 / J**2), Gs / J * (l2**2 - 1 / J**2)


@pytest.mark.parametrize("precision", ["fp64", "fp32"])
@pytest.mark.parametrize("law", list(laws.LAWS))
def test_principal_tensions_closed_form(device, law, precision):
    scalar = wp.float64 if precision == "fp64" else wp.float32
    T = common.types(scalar)
    k = membrane.build(scalar)

    @wp.kernel(module="unique")
    def eval_tension(stretch: wp.array(dtype=T.vec2), law_id: int, p: T.vec4, out: wp.array(dtype=T.mat33)):
        i = wp.tid()
        s = stretch[i]
        z = scalar(0.0)
        L2 = T.mat33(s[0] * s[0], z, z, z, s[1] * s[1], z, z, z, z)
        Tn, st = k.tension_from_L2(L2, T.vec3(z, z, scalar(1.0)), law_id, p)
        out[i] = Tn

    cases = np.array([[1.0, 1.0], [1.3, 1.0], [0.8, 1.0], [1.2, 1.2], [0.9, 0.9], [1.5, 0.7], [2.0, 1.1]])
    L = laws.get(law)
    p = L.params(G=0.2, C=10.0)
    out = wp.zeros(len(cases), dtype=T.mat33, device=device)
    wp.launch(eval_tension, dim=len(cases), device=device,
              inputs=[wp.array(cases, dtype=T.vec2, device=device), L.id, T.vec4(*p)], outputs=[out])
    Tk = out.numpy().astype(np.float64)
    T1, T2 = _principal(law, p, cases[:, 0], cases[:, 1])
    tol = 1e-12 if precision == "fp64" else 2e-5
    scale = np.abs(np.concatenate([T1, T2])).max()
    np.testing.assert_allclose(Tk[:, 0, 0], T1, atol=tol * scale)
    np.testing.assert_allclose(Tk[:, 1, 1], T2, atol=tol * scale)
    np.testing.assert_allclose(Tk[:, 2, 2], 0.0, atol=tol * scale)  # no normal tension
    # the NumPy twin of the law agrees too
    t1, t2 = L.principal_tensions(p, cases[:, 0], cases[:, 1])
    np.testing.assert_allclose(t1, T1, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(t2, T2, rtol=1e-12, atol=1e-12)
    # unstressed: zero
    np.testing.assert_allclose(Tk[0], 0.0, atol=tol * scale)


@pytest.mark.parametrize("mesh", ["latlong", "geodesic"])
@pytest.mark.parametrize("refine", [0, 1])
@pytest.mark.parametrize("law", list(laws.LAWS))
def test_energy_forces_are_the_energy_gradient(law, refine, mesh):
    small = {"latlong": {"capsule.grid": [8, 4]}, "geodesic": {"capsule.mesh": "geodesic", "capsule.subdivisions": 1}}
    m = make_model(**{**small[mesh], "membrane.law": law, "membrane.G": 0.5, "membrane.C": 2.0,
                      "numerics.membrane_refine": refine})
    vel = m.velocity()
    rng = np.random.default_rng(1)
    x0 = m.X * 1.05 + 0.04 * rng.standard_normal(m.X.shape)

    def energy(x):
        vel.loads(wp.array(x, dtype=m.types.vec3))
        return float(vel.forces.outputs["tri_energy"].numpy().sum())

    vel.loads(wp.array(x0, dtype=m.types.vec3))
    F = vel.forces.outputs["F"].numpy().copy()
    eps = 1e-6
    fd = np.zeros_like(x0)
    for i in range(x0.shape[0]):
        for d in range(3):
            xp, xm = x0.copy(), x0.copy()
            xp[i, d] += eps
            xm[i, d] -= eps
            fd[i, d] = -(energy(xp) - energy(xm)) / (2 * eps)
    np.testing.assert_allclose(F, fd, atol=1e-7 * np.abs(F).max())
    # net force and torque vanish to round-off
    np.testing.assert_allclose(F.sum(axis=0), 0.0, atol=1e-13 * np.abs(F).max() * len(F))
    np.testing.assert_allclose(np.cross(x0, F).sum(axis=0), 0.0, atol=1e-13 * np.abs(F).max() * len(F))


def test_stiffness_is_symmetric():
    m = make_model(**{"capsule.grid": [8, 4], "membrane.G": 1.0})
    K = stability.stiffness(m)
    np.testing.assert_allclose(K, K.T, atol=1e-7 * np.abs(K).max())
    w = np.linalg.eigvalsh(0.5 * (K + K.T))
    assert np.sum(np.abs(w) < 1e-6 * w.max()) == 6  # only the rigid motions are free
    assert w.min() > -1e-6 * w.max()


def _isotropic_errors(forces, grids, s=1.1):
    """Relative errors of Delta f against (2 T / R) n under a uniform inflation x = s X (isotropic T).

    Energy scheme (nodal densities): per grid (pole nodes, the rings next to the poles, nodes between
    30 and 150 degrees from the z axis). Seed scheme (element averages): max over elements."""
    out = []
    for N, M in grids:
        m = make_model(**{"capsule.grid": [N, M], "membrane.forces": forces, "membrane.G": 1.0})
        X = m.X
        x = s * X
        vel = m.velocity()
        vel.loads(wp.array(x, dtype=m.types.vec3))
        p = laws.get("seed").params(1.0)
        T, _ = laws.get("seed").principal_tensions(p, s, s)
        R = s * np.linalg.norm(X, axis=1).mean()
        exact = 2 * T / R
        if forces == "seed":
            el = m.mesh.elements
            cen = np.array([x[[v for v in e if v >= 0]].mean(axis=0) for e in el])
            n = cen / np.linalg.norm(cen, axis=1)[:, None]
            err = np.linalg.norm(vel.forces.outputs["elem_f"].numpy() - exact * n, axis=1) / exact
            out.append(err.max())
            continue
        n = x / np.linalg.norm(x, axis=1)[:, None]
        err = np.linalg.norm(vel.forces.outputs["f"].numpy() - exact * n, axis=1) / exact
        g = m.mesh.grids[0]
        polar = np.degrees(np.arccos(np.clip(n[:, 2], -1, 1)))
        band = (polar > 30) & (polar < 150)
        out.append((err[m.mesh.pole_nodes[0]].max(), err[np.concatenate([g.rings[0], g.rings[-1]])].max(),
                    err[band].max()))
    return np.array(out)


def test_isotropic_tension_second_order_energy_scheme():
    """Delta f -> (2 gamma / a) n at second order at the poles and on the body. Measured (16x8, 32x16,
    64x32): poles 6.6 %, 1.7 %, 0.44 %; nodes 30-150 degrees from the axis 1.2 %, 0.40 %, 0.10 %.
    The ring next to each pole is the exception: on the seed's grid the trapezoids there double their
    width from ring 1 to ring 2, the lumped share of their area is off the dual cell, and the error
    stays near 6-7 % (tangential, towards the pole) without shrinking; the rings beyond converge."""
    grids = [(16, 8), (32, 16), (64, 32)]
    e = _isotropic_errors("energy", grids)
    hs = [1 / g[0] for g in grids]
    assert np.all(observed_order(e[:, 0], hs) > 1.8), e
    body = observed_order(e[:, 2], hs)  # 1.58 from 16x8 (pre-asymptotic), then 2.0
    assert body[0] > 1.4 and body[-1] > 1.8, (e, body)
    assert e[-1, 0] < 0.006 and e[-1, 2] < 0.0015, e
    assert np.all(e[:, 1] < 0.075), e


def test_isotropic_tension_seed_scheme_converges():
    grids = [(8, 4), (16, 8), (32, 16)]
    e = _isotropic_errors("seed", grids)
    order = observed_order(e, [1 / g[0] for g in grids])
    assert e[-1] < 2e-2, e
    assert np.all(order > 1.0), (e, order)


def test_seed_tractions_have_zero_net_force():
    """sum_e S_e <Delta f>_e vanishes to round-off for any shape: each edge's two elements see
    opposite conormals (n_edge is the mean of the two nodal normals)."""
    m = make_model(**{"capsule.grid": [12, 6], "membrane.forces": "seed", "membrane.G": 0.2})
    rng = np.random.default_rng(2)
    x = m.X * 1.1 + 0.03 * rng.standard_normal(m.X.shape)
    vel = m.velocity()
    vel.loads(wp.array(x, dtype=m.types.vec3))
    f = vel.forces.outputs["elem_f"].numpy()
    S = vel.forces.outputs["elem_area"].numpy()
    total = (S[:, None] * f).sum(axis=0)
    np.testing.assert_allclose(total, 0.0, atol=1e-13 * np.abs(S[:, None] * f).sum())
