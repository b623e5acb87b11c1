"""The periodic Stokeslet by Ewald splitting (warpcapsule/ewald.py, kernels/ewald.py; issue 17):
Hasimoto's constant for a cubic lattice of point forces, the sum against an independent dense
evaluation (direct image sum of the real-space part, direct sum over wave vectors), its independence
of the splitting parameter, the sheared lattice's periodicity in the strain, and the mobility of a
sphere in a cubic array (Hasimoto 1959; Zick & Homsy 1982); each sum test for both Fourier parts
(FINUFFT on the host, and the spectral Ewald gridding on the device)."""

import math

import numpy as np
import pytest
from scipy.special import erfc

pytest.importorskip("finufft")
import warp as wp  # noqa: E402

from warpcapsule.ewald import Ewald, Lattice, torch_with_cuda  # noqa: E402

HASIMOTO = 2.837297  # U / U_0 = 1 - 2.837297 a / L + 4.18879 (a / L)^3 - 27.4 (a / L)^6 (simple cubic)


def arr(v, device):
    return wp.array(np.asarray(v, np.float64), dtype=wp.vec3d, device=device)


def ewald_sum(xt, xs, q, box, device, strain=0.0, **kw):
    if kw.get("fourier") == "spectral" and wp.get_device(device).is_cuda and not torch_with_cuda():
        pytest.skip("the spectral FFT on a GPU needs a CUDA build of PyTorch")
    e = Ewald(device, wp.float64, len(xt), len(xs), box, strain=strain, **kw)
    out = wp.zeros(len(xt), dtype=wp.vec3d, device=device)
    e.evaluate(arr(xt, device), arr(xs, device), arr(q, device), out)
    return out.numpy(), e


def dense_reference(xt, xs, q, lat, xi, n_img=3, n_k=12):
    """sum_j S_per(x_i - y_j) . q_j by direct sums: S^R over the images |n_c| <= n_img and S^F over the
    wave vectors |n_c| <= n_k (numpy, independent of the kernels; xi small enough that both converge)."""
    r = np.arange(-n_img, n_img + 1)
    N = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3) @ lat.A
    u = np.zeros((len(xt), 3))
    for j in range(len(xs)):
        d = (xt - xs[j])[:, None, :] + N[None]  # (targets, images, 3)
        R = np.linalg.norm(d, axis=-1)
        R[R == 0] = np.inf
        a = erfc(xi * R) / R
        b = 2 * xi / math.sqrt(math.pi) * np.exp(-(xi * R) ** 2)
        dq = np.sum(d * q[j], -1)
        u += np.sum((a - b)[..., None] * q[j] + ((a + b) * dq / R ** 2)[..., None] * d, 1)
    m = np.arange(-n_k, n_k + 1)
    n = np.stack(np.meshgrid(m, m, m, indexing="ij"), -1).reshape(-1, 3)
    n = n[np.any(n != 0, 1)]
    k = 2 * math.pi * n @ lat.B
    k2 = np.sum(k * k, 1)
    fac = 8 * math.pi * (1 / k2 + 0.25 / xi ** 2) * np.exp(-0.25 * k2 / xi ** 2) / lat.volume
    S = np.exp(-1j * (xs @ k.T)).T @ q  # (modes, 3): sum_j q_j e^{-i k.y_j}
    S_perp = S - k * (np.sum(k * S, 1) / k2)[:, None]
    u += np.real(np.exp(1j * (xt @ k.T)) @ (fac[:, None] * S_perp))
    same = np.linalg.norm(xt[:, None] - xs[None], axis=-1) == 0  # a source on a target: its smooth part only
    u -= 4 * xi / math.sqrt(math.pi) * same.astype(float) @ q
    return u


FOURIERS = pytest.mark.parametrize("fourier", ["finufft", "spectral"])


@FOURIERS
def test_hasimoto_constant(device, fourier):
    """One point force per cubic cell of side L: the images' velocity at the force is
    -(4/3) 2.837297 / L times it (8 pi mu units), for two cutoffs (two splitting parameters)."""
    for L in (1.0, 3.0):
        for rc in (0.3 * L, 0.5 * L):
            u, e = ewald_sum(np.zeros((1, 3)), np.zeros((1, 3)), np.array([[0.3, -1.0, 0.5]]), (L, L, L), device,
                             tol=1e-11, rc=rc, fourier=fourier)
            u = u[0] - e.self_term() * np.array([0.3, -1.0, 0.5])
            np.testing.assert_allclose(u, -(4 / 3) * HASIMOTO / L * np.array([0.3, -1.0, 0.5]), rtol=2e-7)


@FOURIERS
@pytest.mark.parametrize("strain", [0.0, 0.37])
def test_against_dense_sums_and_independent_of_the_split(device, strain, fourier):
    """Random sources of zero net force in a sheared box: the kernel's sum (real space by HashGrid,
    Fourier space by NUFFT) against the dense numpy sums, and at two cutoffs against each other."""
    rng = np.random.default_rng(3)
    box = (2.0, 1.6, 1.8)
    lat = Lattice.at_strain(box, strain)
    xs = rng.uniform(-1.0, 3.0, (40, 3))  # unwrapped: the sum is periodic
    q = rng.normal(size=(40, 3))
    q -= q.mean(0)
    xt = np.concatenate([rng.uniform(-1.0, 3.0, (30, 3)), xs[:5]])
    u1, e1 = ewald_sum(xt, xs, q, box, device, strain=strain, tol=1e-12, rc=0.6, fourier=fourier)
    u2, e2 = ewald_sum(xt, xs, q, box, device, strain=strain, tol=1e-12, rc=0.78, fourier=fourier)
    assert e1.fourier_method == fourier
    assert e1.count.numpy().sum() > 0 and e1.shifts.shape[0] >= 27
    u1[30:] -= e1.self_term() * q[:5]  # the targets on sources: the smooth part of S_per there
    u2[30:] -= e2.self_term() * q[:5]
    np.testing.assert_allclose(u1, u2, atol=1e-9 * np.abs(u1).max())
    ref = dense_reference(xt, xs, q, lat, xi=1.8)
    np.testing.assert_allclose(u1, ref, atol=1e-9 * np.abs(ref).max())


@FOURIERS
def test_sheared_lattice_is_periodic_in_the_strain(device, fourier):
    """The lattice at strain gamma + Lx / Ly is the lattice at gamma; at gamma = 0 the unsheared one."""
    rng = np.random.default_rng(5)
    box = (2.0, 1.5, 1.7)
    xs, xt = rng.uniform(0, 2, (25, 3)), rng.uniform(0, 2, (20, 3))
    q = rng.normal(size=(25, 3))
    q -= q.mean(0)
    g = 0.3
    a, _ = ewald_sum(xt, xs, q, box, device, strain=g, tol=1e-11, rc=0.7, fourier=fourier)
    b, _ = ewald_sum(xt, xs, q, box, device, strain=g + box[0] / box[1], tol=1e-11, rc=0.7, fourier=fourier)
    c, _ = ewald_sum(xt, xs, q, box, device, strain=g - 2 * box[0] / box[1], tol=1e-11, rc=0.7, fourier=fourier)
    np.testing.assert_allclose(b, a, atol=1e-10 * np.abs(a).max())
    np.testing.assert_allclose(c, a, atol=1e-10 * np.abs(a).max())
    assert abs(Lattice.at_strain(box, g + box[0] / box[1]).offset - g * box[1]) < 1e-12
    assert Lattice.at_strain(box, 0.0).offset == 0.0


@FOURIERS
def test_tolerance_sets_the_error(device, fourier):
    """The error against a tight reference falls with the tolerance, and stays near it. Measured on the
    CPU (fp64), FINUFFT / spectral: 2.7e-5 / 3.1e-5 at 1e-4, 5.7e-7 / 5.6e-7 at 1e-6, 3.55e-9 / 3.57e-9
    at 1e-8 (the split's truncation, nearly the same in both)."""
    rng = np.random.default_rng(11)
    box = (2.0, 2.0, 2.0)
    xs, xt = rng.uniform(0, 2, (60, 3)), rng.uniform(0, 2, (40, 3))
    q = rng.normal(size=(60, 3))
    q -= q.mean(0)
    ref, _ = ewald_sum(xt, xs, q, box, device, tol=1e-13, rc=0.9)
    for tol in (1e-4, 1e-6, 1e-8):
        u, _ = ewald_sum(xt, xs, q, box, device, tol=tol, rc=0.5, fourier=fourier)
        err = np.abs(u - ref).max() / np.abs(ref).max()
        assert err < 3 * tol, (tol, err)


def periodic_scene(L, s=3, **sections):
    from warpcapsule import scene as sc

    d = {"capsule": {"mesh": "geodesic", "subdivisions": s}, "membrane": {"law": "neo-hookean", "G": 0.1},
         "domain": {"type": "periodic", "box": list(L) if np.ndim(L) else [L, L, L]},
         "time": {"dt": 0.01, "integrator": "rk2", "check_dt": False}}
    for k, v in sections.items():
        d.setdefault(k, {}).update(v)
    return sc.from_dict(d)


def mean_velocity_of_uniform_traction(scene):
    from warpcapsule import model as mdl

    m = mdl.Model.from_scene(scene)
    v = m.velocity()
    dens = np.zeros((m.n_nodes, 3))
    dens[:, 0] = 1.0
    u = v.single_layer(m.vectors(m.X), dens)
    return u[:, 0].mean() / (16 * math.pi / 3), v  # free space: U = F / (6 pi mu a) = (2/3) f a


def test_sphere_in_a_cubic_array():
    """Uniform traction on a unit sphere (geodesic s = 3) in a cubic box of side L: the node-mean
    velocity's change from free space against Hasimoto's series -2.837297/L + 4.18879/L^3 - 27.4/L^6
    (the mobility of a sphere in a simple cubic array, Zick & Homsy 1982). Measured: -2.14e-4 at L = 8
    and -2.15e-4 at 12 on s = 3; at L = 12 -8.9e-4, -2.1e-4, -4.7e-5 on s = 2, 3, 4 (the mesh's error,
    order 2). That error does not depend on L, so the change from L = 8 to 12 checks the series beyond
    the mesh: within 1e-6 of its 5.76e-3 (the L^-6 term's share 9.5e-5; asserted to 2e-5)."""
    from warpcapsule import scene as sc

    free, _ = mean_velocity_of_uniform_traction(sc.from_dict({"capsule": {"mesh": "geodesic", "subdivisions": 3},
                                                              "membrane": {"law": "neo-hookean"}}))
    change, expect = [], []
    for L in (8.0, 12.0):
        per, v = mean_velocity_of_uniform_traction(periodic_scene(L, domain={"ewald_tol": 1e-9}))
        assert v.far.name == "ewald" and "nufft" in v.pass_names
        series = -HASIMOTO / L + 4.18879 / L ** 3 - 27.4 / L ** 6
        assert abs(per - free - series) < 4e-4, (L, per - free, series)
        change.append(per - free)
        expect.append(series)
    assert abs((change[0] - change[1]) - (expect[0] - expect[1])) < 2e-5, (change, expect)


def test_periodic_sum_is_translation_invariant():
    """The same capsule and density centred anywhere, across the box's faces or a lattice vector away
    (coordinates are kept unwrapped), gives the same velocities."""
    ref = None
    for c in ([0.0, 0.0, 0.0], [2.7, 3.0, -2.9], [12.0, -6.0, 6.0]):
        u = None
        from warpcapsule import model as mdl

        m = mdl.Model.from_scene(periodic_scene(6.0, s=2, capsule={"center": c}))
        v = m.velocity()
        y = m.X - np.asarray(c)
        dens = np.stack([1 + 0.5 * y[:, 2], 0.3 * y[:, 0], -y[:, 1]], 1)
        u = v.single_layer(m.vectors(m.X), dens)
        if ref is None:
            ref = u
        else:
            np.testing.assert_allclose(u, ref, atol=1e-9 * np.abs(ref).max())


def test_spectral_fourier_part_in_a_scene():
    """domain.ewald_fourier = "spectral" gives a capsule's velocities as FINUFFT does, to the tolerance."""
    from warpcapsule import model as mdl

    us = {}
    for fourier in ("finufft", "spectral"):
        m = mdl.Model.from_scene(periodic_scene(6.0, s=2, domain={"ewald_fourier": fourier, "ewald_tol": 1e-9}))
        v = m.velocity()
        assert v.far.ewald.fourier_method == fourier
        y = m.X
        dens = np.stack([1 + 0.5 * y[:, 2], 0.3 * y[:, 0], -y[:, 1]], 1)
        us[fourier] = v.single_layer(m.vectors(m.X), dens)
    np.testing.assert_allclose(us["spectral"], us["finufft"], atol=1e-8 * np.abs(us["finufft"]).max())


def test_periodic_scene_checks():
    from warpcapsule import scene as sc
    from warpcapsule.errors import SceneError
    from warpcapsule.model import Model

    with pytest.raises(SceneError, match=r"overlaps capsule 1 \(its periodic image\)"):  # 1.5 apart across the face
        Model.from_scene(sc.from_dict({"capsule": [{"center": [-2.25, 0, 0]}, {"center": [2.25, 0, 0]}],
                                       "domain": {"type": "periodic", "box": [6.0, 6.0, 6.0]}}))
    with pytest.raises(SceneError, match="numerics.far_field = 'direct'"):
        periodic_scene(8.0, numerics={"far_field": "direct"})
    with pytest.raises(SceneError, match="only with domain.type"):
        sc.from_dict({"numerics": {"far_field": "ewald"}})
    with pytest.raises(SceneError, match="domain.box"):
        sc.from_dict({"domain": {"type": "periodic", "box": [8, 0, 8]}})
    with pytest.raises(SceneError, match="domain.type"):
        sc.from_dict({"domain": {"type": "lattice"}})
    with pytest.raises(SceneError, match="domain.ewald_fourier.*spectral"):
        sc.from_dict({"domain": {"type": "periodic", "ewald_fourier": "fft"}})
    with pytest.raises(SceneError, match="spans"):
        Model.from_scene(periodic_scene([8.0, 1.9, 8.0]))


def test_spectral_gridding_error_against_finufft(device):
    """At the same tolerance and cutoff the two Fourier parts differ by the gridding's own error alone
    (the split's truncation is common): within tol, at strains 0 and near the Lees-Edwards limit."""
    rng = np.random.default_rng(2)
    box = (2.0, 1.6, 1.8)
    xs, xt = rng.uniform(-1.0, 3.0, (50, 3)), rng.uniform(0, 2, (30, 3))
    q = rng.normal(size=(50, 3))
    q -= q.mean(0)
    for strain in (0.0, 0.62):  # offset 0.99 of Lx / 2 = 1
        for tol in (1e-4, 1e-7, 1e-10):
            a, _ = ewald_sum(xt, xs, q, box, device, strain=strain, tol=tol, rc=0.6, fourier="finufft")
            b, _ = ewald_sum(xt, xs, q, box, device, strain=strain, tol=tol, rc=0.6, fourier="spectral")
            np.testing.assert_allclose(b, a, atol=tol * np.abs(a).max())


@FOURIERS
def test_near_the_lees_edwards_limit_against_dense_sums(device, fourier):
    """At an offset of 0.99 Lx / 2 (the most sheared lattice the reduction keeps) against the dense sums
    (with more images and wave vectors than at small strain)."""
    rng = np.random.default_rng(8)
    box = (2.0, 1.6, 1.8)
    strain = 0.99 * box[0] / 2 / box[1]
    lat = Lattice.at_strain(box, strain)
    xs, xt = rng.uniform(0, 2, (20, 3)), rng.uniform(0, 2, (15, 3))
    q = rng.normal(size=(20, 3))
    q -= q.mean(0)
    u, _ = ewald_sum(xt, xs, q, box, device, strain=strain, tol=1e-12, rc=0.6, fourier=fourier)
    ref = dense_reference(xt, xs, q, lat, xi=1.8, n_img=5, n_k=16)
    np.testing.assert_allclose(u, ref, atol=1e-10 * np.abs(ref).max())


@FOURIERS
def test_fp32_error(device, fourier):
    """fp32 (tol 1e-6) against the fp64 sum at 1e-12: measured on the CPU 2.3e-6 (FINUFFT, fp64 on the
    host) and 2.0e-6 (spectral, every pass in fp32)."""
    if fourier == "spectral" and wp.get_device(device).is_cuda and not torch_with_cuda():
        pytest.skip("the spectral FFT on a GPU needs a CUDA build of PyTorch")
    rng = np.random.default_rng(3)
    box = (2.0, 1.6, 1.8)
    xs, xt = rng.uniform(-1.0, 3.0, (100, 3)), rng.uniform(0, 2, (50, 3))
    q = rng.normal(size=(100, 3))
    q -= q.mean(0)
    ref, _ = ewald_sum(xt, xs, q, box, device, strain=0.3, tol=1e-12)
    e = Ewald(device, wp.float32, len(xt), len(xs), box, strain=0.3, tol=1e-6, fourier=fourier)
    out = wp.zeros(len(xt), dtype=wp.vec3f, device=device)
    e.evaluate(*(wp.array(v, dtype=wp.vec3f, device=device) for v in (xt, xs, q)), out)
    err = np.abs(out.numpy() - ref).max() / np.abs(ref).max()
    assert err < 5e-6, err


def test_spectral_parameters_and_choice(monkeypatch):
    """The spectral grid resolves every mode |k| <= k_max at any strain, its alias spacing is >= BETA
    k_max along each reciprocal vector, the window's box holds its radius at the face distances of the
    current strain; "auto" is FINUFFT on the CPU; a bad value names the key and the choices."""
    from warpcapsule import ewald
    from warpcapsule.errors import SceneError

    box = (3.0, 2.0, 2.5)
    e = Ewald("cpu", wp.float64, 10, 10, box, tol=1e-8, rc=0.8, fourier="spectral", strain=0.4)
    for strain in (0.0, 0.4, 0.74):
        e.set_strain(strain)
        lat = e.lattice
        for i in range(3):
            assert (e.grid_m[i] - 1) // 2 >= e.kmax * np.linalg.norm(lat.A[i]) / (2 * math.pi)
            assert 2 * math.pi * e.grid_m[i] / box[i] >= ewald.BETA * e.kmax
            assert (e.p_vec[i] - 1) / e.grid_m[i] * lat.widths[i] >= e.sigma * math.sqrt(-2 * math.log(1e-8))
    assert ewald.resolve_fourier("auto", "cpu") == "finufft"
    real = ewald.importlib.util.find_spec  # without FINUFFT the CPU takes the spectral part (SciPy's FFT only)
    monkeypatch.setattr(ewald.importlib.util, "find_spec", lambda name, *a: None if name == "finufft" else real(name, *a))
    assert ewald.resolve_fourier("auto", "cpu") == "spectral"
    with pytest.raises(SceneError, match=r"domain.ewald_fourier = 'fft'.*'auto', 'finufft', 'spectral'"):
        ewald.resolve_fourier("fft", "cpu")


@pytest.mark.parametrize("precision", ["fp64", "fp32"])
def test_torch_fft_path_matches_scipy(precision):
    """The spectral part's PyTorch path (the GPU's default: views of Warp's grids, multipliers built by
    torch, in-place mode products) run on the CPU against the SciPy path, for the Stokeslet and the
    stresslet (unit density and the full sum), at two strains of one sum: equal to round-off (measured
    4e-16 in fp64, 2e-7 in fp32). Skips without PyTorch (CI); the GPU's stream is the one thing not run."""
    pytest.importorskip("torch")
    from warpcapsule.ewald import StressletEwald

    sc, vec, rtol = (wp.float64, wp.vec3d, 1e-13) if precision == "fp64" else (wp.float32, wp.vec3f, 2e-6)
    rng = np.random.default_rng(5)
    box = (2.0, 1.6, 1.8)
    xs, xt = rng.uniform(-1.0, 3.0, (50, 3)), rng.uniform(0, 2, (30, 3))
    q, ws, an, wt = rng.normal(size=(50, 3)), rng.normal(size=(50, 3)), rng.normal(size=(50, 3)), rng.normal(size=(30, 3))
    q -= q.mean(0)
    A = lambda v: wp.array(np.asarray(v), dtype=vec, device="cpu")  # noqa: E731
    got = {}
    for fft in ("scipy", "torch"):
        e = Ewald("cpu", sc, 30, 50, box, tol=1e-10, rc=0.6, fourier="spectral", strain=0.62, fft=fft)
        assert (e.torch is not None) == (fft == "torch")
        res = []
        for strain in (0.62, 0.3):
            e.set_strain(strain)
            out = wp.zeros(30, dtype=vec, device="cpu")
            e.evaluate(A(xt), A(xs), A(q), out)
            res.append(out.numpy())
        s = StressletEwald("cpu", sc, 30, 50, box, tol=1e-10, rc=0.6, fourier="spectral", strain=0.41, fft=fft)
        s.prepare(A(xt), A(xs))
        s.unit(A(an))
        out = wp.zeros(30, dtype=vec, device="cpu")
        s.apply(A(wt), A(ws), A(an), out)
        got[fft] = res + [out.numpy(), s.md.numpy(), s.mo.numpy()]
    for a, b in zip(got["scipy"], got["torch"]):
        assert np.abs(a).max() > 0
        np.testing.assert_allclose(b, a, atol=rtol * np.abs(a).max())
    with pytest.raises(ValueError, match=r"fft = 'cufft'.*'scipy', 'torch'"):
        Ewald("cpu", wp.float64, 3, 3, box, fourier="spectral", fft="cufft")


def test_the_gpu_choice_needs_a_cuda_build_of_torch(monkeypatch):
    """On a GPU "auto" takes the spectral part only with a CUDA build of PyTorch (a CPU build imports but
    cannot take Warp's GPU arrays: it raised a bare RuntimeError before), else FINUFFT, else a SceneError
    that says so; asking for the spectral part on a GPU with a CPU build of torch names the cause."""
    from warpcapsule import ewald
    from warpcapsule.errors import SceneError

    monkeypatch.setattr(ewald, "torch_with_cuda", lambda: True)
    assert ewald._resolve("auto", cuda=True) == "spectral"
    monkeypatch.setattr(ewald, "torch_with_cuda", lambda: False)
    assert ewald._resolve("auto", cuda=True) == "finufft"
    assert ewald._resolve("spectral", cuda=True) == "spectral"
    real = ewald.importlib.util.find_spec
    monkeypatch.setattr(ewald.importlib.util, "find_spec", lambda name, *a: None if name == "finufft" else real(name, *a))
    with pytest.raises(SceneError, match="PyTorch with CUDA.*FINUFFT"):
        ewald._resolve("auto", cuda=True)
    import builtins

    real_import = builtins.__import__
    monkeypatch.setattr(builtins, "__import__",
                        lambda name, *a, **k: (_ for _ in ()).throw(ImportError(name)) if name == "torch"
                        else real_import(name, *a, **k))
    with pytest.raises(SceneError, match=r"fft = 'torch'.*pip install torch, or fft = 'scipy'"):
        ewald._torch(cuda=False)
    with pytest.raises(SceneError, match=r"on a GPU.*ewald_fourier = \"finufft\""):
        ewald._torch(cuda=True)
    monkeypatch.undo()
    torch = pytest.importorskip("torch")
    if torch.cuda.is_available():
        assert ewald.torch_with_cuda()
    else:
        assert not ewald.torch_with_cuda()
        with pytest.raises(SceneError, match=r"has no CUDA.*ewald_fourier = \"finufft\""):
            ewald._torch(cuda=True)
    assert ewald._torch(cuda=False) is torch


def test_missing_finufft_is_named(monkeypatch):
    import builtins

    from warpcapsule import ewald
    from warpcapsule.errors import SceneError

    real = builtins.__import__

    def fake(name, *a, **k):
        if name == "finufft":
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", fake)
    with pytest.raises(SceneError, match=r"warpcapsule\[periodic\]"):
        ewald._finufft()


def test_strain_of_a_schedule():
    from warpcapsule import scene as sc
    from warpcapsule.model import Model

    m = Model.from_scene(sc.from_dict({"flow": {"schedule": [[0.0, 1.0], [1.0, 0.0], [2.0, -0.5]]}}))
    np.testing.assert_allclose([m.flow.strain(t) for t in (0.0, 0.5, 1.0, 1.7, 2.0, 3.0)],
                               [0.0, 0.5, 1.0, 1.0, 1.0, 0.5], atol=1e-15)


def test_dilute_box_runs_like_the_unbounded_capsule(tmp_path):
    """A capsule alone in a large sheared box (L = 10, phi = 0.004) deforms as in free space to 1 %
    (the images' effect is O(phi)), the lattice follows the strain stage by stage, and the bulk stress
    is reported: eta_r - 1 = Sigma_xy / V_box from the capsule's own stresslet."""
    from warpcapsule import output
    from warpcapsule import scene as sc
    from warpcapsule import simulation
    from warpcapsule.model import Model

    base = {"capsule": {"mesh": "geodesic", "subdivisions": 2}, "membrane": {"law": "neo-hookean", "G": 0.1},
            "time": {"dt": 0.02, "integrator": "rk2", "t_end": 0.6, "check_dt": False},
            "output": {"interval": 0.2, "stresslet": True}}
    runs = {}
    for name, dom in (("free", {}), ("box", {"type": "periodic", "box": [10.0, 10.0, 10.0]})):
        s = simulation.Simulation(Model.from_scene(sc.from_dict({**base, "domain": dom})), path=tmp_path / f"{name}.h5")
        assert s.run().status == "completed"
        runs[name] = output.read_run(tmp_path / f"{name}.h5")
        if name == "box":
            assert abs(s.velocity.far.strain - 0.6) < 1e-12 and not s._replay
    D = {k: np.asarray(r.D_xy) for k, r in runs.items()}
    np.testing.assert_allclose(D["box"], D["free"], rtol=1e-2, atol=1e-4)
    dg = runs["box"].diagnostics
    assert "eta_r" in dg and "eta_r" not in runs["free"].diagnostics
    sxy = np.asarray(dg["Sxy"])
    np.testing.assert_allclose(dg["eta_r"] - 1.0, (10.0 / 3.0) * math.pi * sxy / 1000.0, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(dg["phi"], 4 * math.pi / 3 / 1000.0, rtol=2e-2)


def pair_in_box(xb, L=6.0, s=2):
    from warpcapsule import scene as sc

    return sc.from_dict({"capsule": [{"center": [-1.9, 0.1, 0], "mesh": "geodesic", "subdivisions": s},
                                     {"center": [xb, -0.1, 0], "mesh": "geodesic", "subdivisions": s}],
                         "membrane": {"law": "neo-hookean", "G": 0.1},
                         "domain": {"type": "periodic", "box": [L, L, L]},
                         "time": {"dt": 0.01, "integrator": "rk2", "check_dt": False}})


def test_gap_and_near_field_meet_the_images():
    """Two capsules 0.2 a apart across the box's face (centres at x = -1.9 and 1.9 in a box of 6, 3.8
    apart directly): the gap is measured through the image, and the single layer (with the near field
    between capsules) equals that of the same pair side by side (x = -1.9 and -4.1, a lattice vector
    away), to round-off: the images enter the near field exactly as the capsules do."""
    from warpcapsule import model as mdl
    from warpcapsule.contact import Gaps

    vel = []
    for xb in (1.9, -4.1):  # across the face; side by side
        m = mdl.Model.from_scene(pair_in_box(xb))
        g = Gaps(m).measure(m.vectors(m.X), 0.0)
        assert 0.209 < g["gap"][0] < 0.23 and g["gap_partner"][0] == 1, g  # centres 2.209 apart
        v = m.velocity()
        assert v.cross is not None
        c = np.asarray(m.scene.capsules[1].center)
        y = m.X - np.where(m.mesh.node_capsule[:, None] == 1, c, [-1.9, 0.1, 0.0])
        dens = np.stack([1 + 0.5 * y[:, 2], 0.3 * y[:, 0], -y[:, 1]], 1)
        vel.append(v.single_layer(m.vectors(m.X), dens))
        assert v.cross.outputs["count"].numpy().sum() > 0
    np.testing.assert_allclose(vel[0], vel[1], atol=1e-9 * np.abs(vel[1]).max())


def test_a_capsule_meets_its_own_image():
    """One capsule in a box 2.25 a wide along x: its gap is to its own image (0.25 a less the faces'
    sagitta) and the near field corrects for it."""
    from warpcapsule import model as mdl
    from warpcapsule.contact import Gaps

    m = mdl.Model.from_scene(periodic_scene([2.25, 6.0, 6.0], s=2))
    g = Gaps(m).measure(m.vectors(m.X), 0.0)
    assert 0.2 < g["gap"][0] < 0.25 and g["gap_partner"][0] == 0
    v = m.velocity()
    v.single_layer(m.vectors(m.X), np.ones((m.n_nodes, 3)))
    assert v.cross.outputs["count"].numpy().sum() > 0
    far = mdl.Model.from_scene(periodic_scene(8.0, s=2))
    gf = Gaps(far).measure(far.vectors(far.X), 0.0)
    assert gf["gap"][0] > 5.9


def test_random_placement_is_seeded_and_overlap_free():
    from warpcapsule import placement
    from warpcapsule.errors import SceneError

    a = placement.suspension(12, 0.15, seed=4, min_gap=0.3)
    b = placement.suspension(12, 0.15, seed=4, min_gap=0.3)
    assert a == b and a != placement.suspension(12, 0.15, seed=5, min_gap=0.3)
    L = a["domain"]["box"][0]
    np.testing.assert_allclose(12 * 4 * math.pi / 3 / L ** 3, 0.15, rtol=1e-5)
    c = np.array([k["center"] for k in a["capsule"]])
    d = c[:, None] - c[None]
    d -= L * np.round(d / L)
    r = np.linalg.norm(d, axis=-1) + 10 * np.eye(len(c))
    assert r.min() >= 2.3 - 1e-5
    with pytest.raises(SceneError, match="phi"):
        placement.suspension(8, 0.35)
