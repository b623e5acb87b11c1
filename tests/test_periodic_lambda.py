"""Viscosity ratio lambda != 1 in the periodic box (issues 17 and 18): the double layer's periodic sum
(warpcapsule/ewald.py StressletEwald, kernels/ewald.py dl_*) and the periodic second-kind equation
(components/solve.py GMRESSolve, module docstring).

Known answers: the Ewald sum of the stresslet against dense numpy sums (direct image sum of the real
part, direct sum over wave vectors) on a sheared lattice, independent of the splitting parameter; a
unit density on a sphere in a cubic box gives -8 pi (chi - phi) I at points inside and outside (the
k = 0 mode left out: the lattice's back-flow), with the node rule's order 2; the periodic operator
annihilates rigid motions; a uniform traction on a sphere moves it as at lambda = 1 up to O(phi^2)
(the mean-velocity term is O(phi)); at rest the bulk stress of a lattice of drops tends to the lone
drop's 5 (lambda - 1) / (2 lambda + 3) phi; lambda -> 1 joins the explicit periodic path."""

import math

import numpy as np
import pytest
from scipy.special import erfc

import warp as wp

from warpcapsule import model as mdl
from warpcapsule import scene as sc
from warpcapsule.ewald import Lattice, StressletEwald, installed, torch_with_cuda

# FINUFFT's cases skip where it is missing (a GPU host: the spectral part there is PyTorch's FFT)
FOURIERS = pytest.mark.parametrize("fourier", [
    pytest.param("finufft", marks=pytest.mark.skipif(not installed("finufft"), reason="FINUFFT not installed")),
    "spectral"])


def arr(v, device):
    return wp.array(np.asarray(v, np.float64), dtype=wp.vec3d, device=device)


def stresslet_sum(xt, wt, xs, ws, an, box, device, strain=0.0, **kw):
    if kw.get("fourier") == "spectral" and wp.get_device(device).is_cuda and not torch_with_cuda():
        pytest.skip("the spectral FFT on a GPU needs a CUDA build of PyTorch")
    e = StressletEwald(device, wp.float64, len(xt), len(xs), box, strain=strain, **kw)
    e.prepare(arr(xt, device), arr(xs, device))
    e.unit(arr(an, device))
    out = wp.zeros(len(xt), dtype=wp.vec3d, device=device)
    e.apply(arr(wt, device), arr(ws, device), arr(an, device), out)
    return out.numpy(), e


def dense_stresslet(xt, wt, xs, ws, an, lat, xi, n_img=3, n_k=12):
    """sum_j (ws_j - wt_i) . T_per(y_j - x_i) . an_j by direct sums (numpy; T^R over the images |n_c| <= n_img,
    T^F over the wave vectors |n_c| <= n_k)."""
    r = np.arange(-n_img, n_img + 1)
    N = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3) @ lat.A
    out = np.zeros((len(xt), 3))
    for i in range(len(xt)):
        d = (xs - xt[i])[:, None, :] + N[None]  # (sources, images, 3), source less target
        R = np.linalg.norm(d, axis=-1)
        on = R == 0  # a source on the target: left out
        R[on] = 1.0
        e = np.exp(-(xi * R) ** 2)
        A = np.where(on, 0.0, 4 * xi ** 3 / math.sqrt(math.pi) * e)
        B = np.where(on, 0.0, -(2 / R ** 4) * (3 * erfc(xi * R) / R + 2 * xi / math.sqrt(math.pi) * (3 + 2 * (xi * R) ** 2) * e))
        w = (ws - wt[i])[:, None, :]
        rd, rn, wn = np.sum(d * w, -1), np.sum(d * an[:, None], -1), np.sum(w * an[:, None], -1)
        out[i] = np.sum(d * (B * rd * rn + A * wn)[..., None] + w * (A * rn)[..., None] + an[:, None] * (A * rd)[..., None],
                        (0, 1))
    m = np.arange(-n_k, n_k + 1)
    n = np.stack(np.meshgrid(m, m, m, indexing="ij"), -1).reshape(-1, 3)
    k = 2 * math.pi * n[np.any(n != 0, 1)] @ lat.B
    k2 = np.sum(k * k, 1)
    phi = (1 + 0.25 * k2 / xi ** 2) * np.exp(-0.25 * k2 / xi ** 2)

    def modes(S):  # S (modes, 3, 3) symmetric: T^F(k) contracted, less the subtraction's share
        Sk = np.einsum("mab,mb->ma", S, k)
        tr = np.trace(S, axis1=1, axis2=2)
        return -8j * math.pi * phi[:, None] * ((2 * Sk + k * tr[:, None]) / k2[:, None]
                                               - 2 * k * (np.sum(k * Sk, 1) / k2 ** 2)[:, None]) / lat.volume

    src = np.exp(-1j * (xs @ k.T))  # (sources, modes)
    sym = 0.5 * (np.einsum("ja,jb->jab", ws, an) + np.einsum("ja,jb->jba", ws, an))
    out += np.real(np.exp(1j * (xt @ k.T)) @ modes(np.einsum("jm,jab->mab", src, sym)))
    for i in range(len(xt)):  # - wt_i . (the Fourier part of a unit density)
        S = 0.5 * (np.einsum("a,jb->jab", wt[i], an) + np.einsum("a,jb->jba", wt[i], an))
        out[i] -= np.real(np.exp(1j * (xt[i] @ k.T)) @ modes(np.einsum("jm,jab->mab", src, S)))
    return out


@FOURIERS
@pytest.mark.parametrize("strain", [0.0, 0.41])
def test_stresslet_against_dense_sums_and_independent_of_the_split(device, strain, fourier):
    """Random sources in a sheared box, targets with their own densities (some on sources): the Ewald sum
    against the dense sums, and at two cutoffs against each other, to 1e-9 of the largest value."""
    rng = np.random.default_rng(7)
    box = (2.0, 1.7, 1.9)
    lat = Lattice.at_strain(box, strain)
    xs = rng.uniform(-1.0, 3.0, (30, 3))
    ws, an = rng.normal(size=(30, 3)), rng.normal(size=(30, 3))
    xt = np.concatenate([rng.uniform(-1.0, 3.0, (20, 3)), xs[:4]])
    wt = rng.normal(size=(24, 3))
    u1, e1 = stresslet_sum(xt, wt, xs, ws, an, box, device, strain=strain, tol=1e-12, rc=0.62, fourier=fourier)
    u2, _ = stresslet_sum(xt, wt, xs, ws, an, box, device, strain=strain, tol=1e-12, rc=0.8, fourier=fourier)
    assert e1.fourier_method == fourier and e1.count.numpy().sum() > 0
    np.testing.assert_allclose(u1, u2, atol=1e-9 * np.abs(u1).max())
    ref = dense_stresslet(xt, wt, xs, ws, an, lat, xi=1.8)
    np.testing.assert_allclose(u1, ref, atol=1e-9 * np.abs(ref).max())


@FOURIERS
def test_stresslet_tolerance_sets_the_error(device, fourier):
    """The error against a tight reference (tol 1e-14) falls with the tolerance and stays near it: measured
    0.65-0.96 tol at 1e-4, 0.83-0.91 at 1e-6, 1.15-1.44 at 1e-8, 1.36-1.60 at 1e-10 (cutoffs 0.5 and 0.8,
    both Fourier parts; the Stokeslet's 0.27-0.57: the multiplier's extra |k|, warpcapsule/ewald.py
    StressletEwald), and a tenth of the tolerance brings it well below the tolerance asked (0.08-0.22 tol)."""
    rng = np.random.default_rng(11)
    box = (2.0, 2.0, 2.0)
    xs, xt = rng.uniform(0, 2, (60, 3)), rng.uniform(0, 2, (40, 3))
    ws, an, wt = rng.normal(size=(60, 3)), rng.normal(size=(60, 3)), rng.normal(size=(40, 3))
    ref, _ = stresslet_sum(xt, wt, xs, ws, an, box, device, tol=1e-14, rc=0.9)
    for tol in (1e-4, 1e-6, 1e-8, 1e-10):
        for rc in (0.5, 0.8):
            u, _ = stresslet_sum(xt, wt, xs, ws, an, box, device, tol=tol, rc=rc, fourier=fourier)
            err = np.abs(u - ref).max() / np.abs(ref).max()
            assert 0.5 * tol < err < 2 * tol, (tol, rc, err)
            u, _ = stresslet_sum(xt, wt, xs, ws, an, box, device, tol=0.1 * tol, rc=rc, fourier=fourier)
            err = np.abs(u - ref).max() / np.abs(ref).max()
            assert err < 0.5 * tol, (tol, rc, err)


def sphere(s):
    """A geodesic unit sphere's nodes, node areas times normals (the double layer's quadrature) and its volume."""
    from warpcapsule.kernels import double_layer

    m = mdl.Model.from_scene(sc.from_dict({"capsule": {"mesh": "geodesic", "subdivisions": s}}))
    k = double_layer.build(m.scalar)
    A = m.arrays
    area, normal = m.zeros(m.scalar, m.n_nodes), m.zeros(m.types.vec3, m.n_nodes)
    double_layer.launch_node_geometry(k, m.vectors(m.X), A["tris"], A["tri_weight"], A["node_tri_start"], A["node_tri"],
                                      area, normal)
    an = area.numpy()[:, None] * normal.numpy()
    return m.X, an, np.sum(an * m.X) / 3.0


@FOURIERS
def test_unit_density_gives_the_periodic_identity(device, fourier):
    """A unit density on a sphere in a cubic box of side 4: sum_j T_per . an_j = -8 pi (chi - phi) I at points
    0.6 inside and outside the surface and near the box's faces (an image inside); the node rule's error
    0.48, 0.12 on s = 2, 3 (largest over the points, of 8 pi (1 - phi) = 23.5: order 2), the same at two cutoffs
    to 1e-8."""
    L = 4.0
    rng = np.random.default_rng(0)
    d = rng.normal(size=(24, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    P = d * np.repeat([0.4, 1.6], 12)[:, None]
    P = np.concatenate([P, [[2.0, 2.0, 2.0], [2.0, 0.1, 0.3], [-1.99, 0.7, 1.9], [0.0, 0.0, 3.7]]])
    Pw = P - L * np.round(P / L)
    chi = (np.linalg.norm(Pw, axis=1) < 1.0).astype(float)
    assert chi.sum() == 13  # the point at z = 3.7 has its image inside
    errs = []
    for s in (2, 3):
        X, an, V = sphere(s)
        phi = V / L ** 3
        outs = []
        for rc in (1.2, 1.6):
            out = np.zeros((3, len(P), 3))
            for c in range(3):
                w = np.zeros_like(X)
                w[:, c] = 1.0
                out[c] = stresslet_sum(P, np.zeros_like(P), X, w, an, (L, L, L), device, tol=1e-10, rc=rc,
                                       fourier=fourier)[0]
            outs.append(out)
        np.testing.assert_allclose(outs[0], outs[1], atol=1e-8 * 8 * math.pi)
        expect = -8 * math.pi * (chi - phi)[None, :, None] * np.eye(3)[:, None, :]
        errs.append(np.abs(outs[0] - expect).max())
    assert errs[0] < 0.55 and errs[1] < 0.14 and errs[0] / errs[1] > 3.5, errs


def periodic_scene(L, s=2, lam=2.0, **sections):
    d = {"capsule": {"mesh": "geodesic", "subdivisions": s}, "membrane": {"law": "neo-hookean", "G": 0.1},
         "flow": {"viscosity_ratio": lam}, "domain": {"type": "periodic", "box": list(L) if np.ndim(L) else [L, L, L]},
         "time": {"dt": 0.01, "integrator": "rk2", "check_dt": False}}
    for k, v in sections.items():
        d.setdefault(k, {}).update(v)
    return sc.from_dict(d)


def periodic_operator(v, X):
    """The periodic D~ (GMRESSolve.double_layer) at the rest positions X."""
    x = v.model.vectors(X)
    v.geometry(x)
    return lambda w: v.double_layer(x, w)


def test_periodic_operator_on_rigid_and_linear_fields():
    """Without the solve's rigid-motion projection: D~[1] = 0 to round-off (the subtraction, the discrete
    8 pi phi I and the mean term cancel); D~[Omega x x] vanishes in the continuum, here 3.4e-5 and 9.9e-6 of
    |Omega x x| on s = 2, 3 at L = 5 (3.3e-7 at L = 10 on s = 2); D~[E . x] tends to the free-space
    (16 pi / 5) E . x as the box grows: its lattice change 0.399, 0.052 at L = 5, 10 (of 5.84: 7.7 times
    less, phi's 8; the same on s = 3 to 2 %: the lattice's, not the mesh's)."""
    E = np.array([[0.2, 0.5, 0.0], [0.5, -0.3, 0.1], [0.0, 0.1, 0.1]])
    Omega = np.array([0.3, -0.2, 1.0])
    rot = {}
    for s in (2, 3):
        free = mdl.Model.from_scene(sc.from_dict({"capsule": {"mesh": "geodesic", "subdivisions": s},
                                                  "flow": {"viscosity_ratio": 2.0}}))
        X = free.X
        ref = periodic_operator(free.velocity(), X)(X @ E.T)
        diffs = []
        for L in ((5.0, 10.0) if s == 2 else (5.0,)):
            v = mdl.Model.from_scene(periodic_scene(L, s)).velocity()
            v.rigid_free = lambda w: w
            D = periodic_operator(v, X)
            assert np.abs(D(np.ones_like(X))).max() < 1e-12
            rot[s, L] = np.abs(D(np.cross(Omega, X))).max() / np.abs(np.cross(Omega, X)).max()
            diffs.append(np.abs(D(X @ E.T) - ref).max())
        if s == 2:
            assert diffs[1] < 1e-2 * np.abs(ref).max()
            assert 8 / 1.3 < diffs[0] / diffs[1] < 8 * 1.3, diffs
            lattice = diffs[0]
        else:  # the lattice's change, not the mesh's
            np.testing.assert_allclose(diffs[0], lattice, rtol=0.05)
    assert rot[2, 5.0] < 5e-5 and rot[2, 5.0] / rot[3, 5.0] > 2.5 and rot[2, 10.0] < 1e-6, rot


def mean_velocity_of_uniform_traction(L, lam, s=2):
    m = mdl.Model.from_scene(periodic_scene(L, s, lam))
    v = m.velocity()
    x = m.vectors(m.X)
    dens = np.zeros((m.n_nodes, 3))
    dens[:, 0] = 1.0
    u1 = -v.single_layer(x, dens) / (8 * math.pi)
    if lam == 1.0:
        return u1.mean(0)
    u = v.solve(x, 2.0 / (1.0 + lam) * u1.ravel()).reshape(-1, 3)
    assert v.residual < 1e-8 and v.iterations < 15
    return u.mean(0)


def test_uniform_traction_moves_a_sphere_as_at_lambda_one():
    """A uniform traction on a sphere is a rigid translation for any lambda in free space; in a cubic
    array the neighbours' strain makes it lambda-dependent at O(phi^2): the node-mean velocity of the
    whole solve at lambda = 0.2 and 5 against lambda = 1 differs by 6.8e-3 and 7.4e-3 (relative) at L = 4,
    and 7e-5 and 8e-5 at L = 8 (64 times less: L^-6). (The solve's rigid projection keeps the
    translation itself out of the 8 pi phi and mean-velocity terms, so this does not test them:
    test_rigid_motion_of_one_capsule_of_a_pair does.)"""
    rel = {}
    for L in (4.0, 8.0):
        u1 = mean_velocity_of_uniform_traction(L, 1.0)
        for lam in (0.2, 5.0):
            rel[L, lam] = abs(mean_velocity_of_uniform_traction(L, lam)[0] / u1[0] - 1.0)
    for lam in (0.2, 5.0):
        assert rel[4.0, lam] < 1e-2 and rel[8.0, lam] < 1.5e-4 and rel[4.0, lam] / rel[8.0, lam] > 40, rel


def test_rigid_motion_of_one_capsule_of_a_pair():
    """Without the rigid projection: a translation or a rotation of one capsule of a pair in a box (L = 6,
    gaps 1 a directly and through the faces) has a vanishing D~ on both capsules in the continuum (off the
    moving capsule the periodic double layer's (8 pi / V) int v dV is cancelled by the mean-velocity term, on
    it -8 pi phi v by the 8 pi phi term). Measured, largest over the nodes of |w|: translation 2.1e-3, 5.0e-4
    on s = 2, 3 (order 2), rotation 2.9e-3, 5.1e-4; with the mean term left out the other capsule reads
    0.50 (8 pi phi_0 = 0.49)."""
    L = 6.0
    U = np.array([0.3, -1.0, 0.5])
    worst = {}
    for s in (2, 3):
        d = {"capsule": [{"mesh": "geodesic", "subdivisions": s, "center": list(c)}
                         for c in ((-1.5, 0.2, 0.0), (1.5, -0.2, 0.1))],
             "membrane": {"law": "neo-hookean", "G": 0.1}, "flow": {"viscosity_ratio": 2.0},
             "domain": {"type": "periodic", "box": [L, L, L]}, "time": {"dt": 0.01, "check_dt": False}}
        m = mdl.Model.from_scene(sc.from_dict(d))
        v = m.velocity()
        v.rigid_free = lambda w: w
        X = m.X
        D = periodic_operator(v, X)
        cap = m.mesh.node_capsule
        for name, w0 in (("translation", np.broadcast_to(U, X.shape)), ("rotation", np.cross(U, X - X[cap == 0].mean(0)))):
            w = np.zeros_like(X)
            w[cap == 0] = w0[cap == 0]
            worst[s, name] = np.abs(D(w)).max() / np.abs(w).max()
        if s == 2:  # the mean-velocity term's share: 8 pi phi_0 |U| off the moving capsule
            v._ran[:] = 0.0
            w = np.zeros_like(X)
            w[cap == 0] = U
            np.testing.assert_allclose(np.abs(D(w)[cap == 1]).max() / np.abs(U).max(), 8 * math.pi * (4 * math.pi / 3) / L ** 3,
                                       rtol=0.05)
    for name in ("translation", "rotation"):
        assert worst[2, name] < 4e-3 and worst[3, name] < 1e-3 and worst[2, name] / worst[3, name] > 3, worst


def test_lattice_vector_and_strain_period_leave_the_operator():
    """A pair in a sheared box, 0.47 a apart directly and 0.2 a through the x faces: moving one capsule by a
    lattice vector (so that the near rule meets the other directly instead of through an image, and the
    reverse) or shearing the lattice on by Lx / Ly gives the same D~ (to 1e-9); a strain that is not a period
    changes it."""
    L = (4.6, 4.4, 4.2)
    d = {"capsule": [{"mesh": "geodesic", "subdivisions": 2, "center": list(c)} for c in ((-1.2, 0.3, 0.0), (1.2, -0.3, 0.0))],
         "membrane": {"law": "neo-hookean", "G": 0.1}, "flow": {"viscosity_ratio": 2.0},
         "domain": {"type": "periodic", "box": list(L)}, "time": {"dt": 0.01, "check_dt": False}}
    m = mdl.Model.from_scene(sc.from_dict(d))
    v = m.velocity()
    X = m.X
    w = np.stack([1 + 0.5 * X[:, 2], 0.3 * X[:, 0] * X[:, 1], -X[:, 1]], 1)
    g = 0.05  # simple shear at rate 1: the strain is the time (small: the 0.2 a gap through the x faces stays)
    v.set_time(g)
    a = periodic_operator(v, X)(w)
    counts = v.near_count.numpy().copy()
    moved = X.copy()
    moved[m.mesh.node_capsule == 1] -= Lattice.at_strain(L, g).A[0]
    b = periodic_operator(v, moved)(w)
    assert counts.max() > 0 and v.near_count.numpy().sum() == counts.sum()
    v.set_time(g + L[0] / L[1])
    c = periodic_operator(v, X)(w)
    np.testing.assert_allclose(b, a, atol=1e-9 * np.abs(a).max())
    np.testing.assert_allclose(c, a, atol=1e-9 * np.abs(a).max())
    v.set_time(g + 0.5)
    assert np.abs(periodic_operator(v, X)(w) - a).max() > 1e-4 * np.abs(a).max()


def test_bulk_stress_at_rest_tends_to_the_lone_drop(tmp_path):
    """At t = 0 (no membrane stress) a simple cubic lattice of spheres moves as drops: (eta_r - 1) / phi
    tends to the lone capsule's 2.5 Sigma_xy / Sigma^S (5 (lambda - 1) / (2 lambda + 3) in the continuum:
    1.581, -1.184 and 2.588 on s = 2 against 1.538, -1.176 and 2.499 at lambda = 5, 0.2 and 1e4, the last the
    rigid sphere's: Einstein's 2.5 phi) as the box grows, the difference falling as phi: lambda = 5: -0.031,
    -0.013, -0.0034; 0.2: -0.018, -0.0075, -0.0019; 1e4: -0.080, -0.035, -0.0089 at L = 4, 6, 10 (phi = 0.065,
    0.019, 0.0042: the difference falls 9 times while phi falls 15.6 times, not quite as phi)."""
    from warpcapsule import output, simulation

    def frame0(lam, L=None):
        d = {"capsule": {"mesh": "geodesic", "subdivisions": 2}, "membrane": {"law": "neo-hookean", "G": 0.1},
             "flow": {"viscosity_ratio": lam}, "time": {"dt": 0.01, "integrator": "rk2", "t_end": 0.01,
                                                        "check_dt": False},
             "output": {"interval": 0.01, "stresslet": True}}
        if L is not None:
            d["domain"] = {"type": "periodic", "box": [L, L, L]}
        p = tmp_path / f"{lam}_{L}.h5"
        assert simulation.Simulation(mdl.Model.from_scene(sc.from_dict(d)), path=p).run().status == "completed"
        return output.read_run(p).diagnostics

    for lam in (5.0, 0.2, 1e4):
        lone = 2.5 * frame0(lam)["Sxy"][0]
        np.testing.assert_allclose(lone, 5 * (lam - 1) / (2 * lam + 3), rtol=4e-2)
        dev = []
        for L in (4.0, 6.0, 10.0):
            dg = frame0(lam, L)
            dev.append((dg["eta_r"][0] - 1.0) / dg["phi"][0] - lone)
        assert abs(dev[2]) < 5e-3 * abs(lone) and 6 < dev[0] / dev[2] < 12 and 2 < dev[0] / dev[1] < 3, (lam, dev)


def box_pair_run(lam, t_end=0.1, L=4.6):
    """Two capsules at -+(1.2, 0.3, 0) in a cubic box of side L = 4.6: 0.47 a apart directly and 0.2 a through
    the box's x faces (each meets the other's image)."""
    from warpcapsule import simulation

    d = {"capsule": [{"mesh": "geodesic", "subdivisions": 2, "center": list(c)} for c in ((-1.2, 0.3, 0.0), (1.2, -0.3, 0.0))],
         "membrane": {"law": "neo-hookean", "G": 0.1}, "flow": {"viscosity_ratio": lam},
         "domain": {"type": "periodic", "box": [L, L, L]},
         "time": {"dt": 0.01, "integrator": "rk2", "t_end": t_end, "check_dt": False}, "output": {"every": 1}}
    sim = simulation.Simulation(mdl.Model.from_scene(sc.from_dict(d)))
    assert sim.run().status == "completed"
    cen = np.asarray(sim.last_frame["centroid"])
    return np.array([sim.series("D_xy", c)[-1] for c in range(2)]), cen, sim


def test_a_box_pair_near_lambda_one_joins_the_explicit_pair():
    """The pair in the box (near each other and each other's images): lambda = 1 -+ 1e-3 through the periodic
    GMRES path against the explicit periodic lambda = 1 run: D_xy and the centroids move by -+ 1e-3 dX/dlambda,
    antisymmetric to 1e-3 (a right-hand side unlike the explicit velocity would jump at lambda -> 1). The
    slope dD/dlambda, -0.0164 here, sits 18 % below the lone capsule's initial -5 t / 25 (the neighbours):
    a loose check; the operator tests above pin D~ itself."""
    D1, c1, s1 = box_pair_run(1.0)
    assert s1.velocity.name == "explicit"
    Dm, cm, sm = box_pair_run(0.999)
    Dp, cp, _ = box_pair_run(1.001)
    assert sm.velocity.name == "gmres" and sm.velocity.dl_ewald is not None
    assert sm.velocity.near_count.numpy().max() > 0  # the near rule met the pair (and the images)
    np.testing.assert_allclose(Dp - D1, -(Dm - D1), rtol=3e-3)
    np.testing.assert_allclose(cp - c1, -(cm - c1), rtol=0.05, atol=1e-9)
    np.testing.assert_allclose((Dp - D1) / 1e-3, -5 * 0.1 / 25, rtol=0.25)


def test_a_box_pair_at_lambda_three_keeps_its_point_symmetry():
    """x -> -x maps the pair, the shear, the mesh and the sheared lattice (any lattice) onto themselves, so at
    lambda = 3 capsule 1's nodes are capsule 0's reflected, to the GMRES tolerance, with the near rule running
    through the images (0.2 a across the x faces)."""
    from scipy.spatial import cKDTree

    D, cen, sim = box_pair_run(3.0)
    x, cap = sim.state.x.numpy(), sim.model.mesh.node_capsule
    dist, _ = cKDTree(x[cap == 0]).query(-x[cap == 1])
    assert dist.max() < 1e-8, dist.max()
    np.testing.assert_allclose(cen[0], -cen[1], atol=1e-8)
    assert sim.velocity.near_count.numpy().max() > 0


@FOURIERS
def test_fp32_periodic_solve_is_close_to_fp64(fourier):
    """--precision fp32 in the box at lambda = 5 (tol 1e-6): the drop velocity at rest within 3e-6 of fp64's
    (measured 3.1e-7 FINUFFT, 5.3e-7 spectral; the fp32 GMRES floor is 3e-6)."""
    from test_double_layer import velocity_at_rest

    us = {}
    for prec in ("fp64", "fp32"):
        m = mdl.Model.from_scene(periodic_scene(4.0, 2, 5.0, domain={"ewald_fourier": fourier, "ewald_tol": 1e-6}),
                                 precision=prec)
        us[prec], v = velocity_at_rest(m)
        assert v.residual < (1e-8 if prec == "fp64" else 3e-6)
    assert np.abs(us["fp32"] - us["fp64"]).max() < 3e-6 * np.abs(us["fp64"]).max()


def test_a_periodic_scene_runs_only_the_double_layer_it_needs():
    """lambda = 1 in the box: no double layer; lambda != 1: the periodic sum's passes, not the free one's;
    unbounded lambda != 1: no Ewald double layer."""
    one = mdl.Model.from_scene(periodic_scene(5.0, lam=1.0)).velocity()
    assert one.name == "explicit" and not any("dl_" in p for p in one.pass_names)
    box = mdl.Model.from_scene(periodic_scene(5.0, lam=2.0)).velocity()
    assert box.dl_ewald is not None and "dl_real_space (GMRES)" in box.pass_names
    assert "dl_subtracted (GMRES)" not in box.pass_names
    free = mdl.Model.from_scene(sc.from_dict({"flow": {"viscosity_ratio": 2.0}})).velocity()
    assert free.dl_ewald is None and "dl_subtracted (GMRES)" in free.pass_names
