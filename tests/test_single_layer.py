"""Single-layer potential (kernels/single_layer.py) against its NumPy twin and the exact sphere identities.

On the unit sphere, with G = I/r + r r/r^3 and x0 on the sphere (Pozrikidis 1992, ch. 2):
  int G . e dS = (16 pi / 3) e,   int G . n dS = 0 (any closed surface),
  int G . (Omega x n) dS = (8 pi / 3) Omega x n0,   int G . (E . n) dS = (8 pi / 5) E . n0 (E traceless).
Tolerances are the measured errors with a margin of about 1.3.
"""

import numpy as np
import pytest
import warp as wp

from helpers import make_model
from warpcapsule import reference as ref
from warpcapsule.kernels import common, far_field
from warpcapsule.stepper import observed_order

OMEGA = np.array([0.3, -0.5, 1.0])
E_TRACELESS = np.array([[0.2, 0.5, 0.0], [0.5, 0.3, 0.0], [0.0, 0.0, -0.5]])


def sphere_model(N, M, device="cpu", precision="fp64", **kw):
    m = make_model(device, precision, **{"capsule.grid": [N, M], **kw})
    X = m.X
    return m, X / np.linalg.norm(X, axis=1)[:, None]  # nodes on the unit sphere


def identity_errors(N, M, forces="energy", **kw):
    m, x = sphere_model(N, M, **{"membrane.forces": forces, **kw})
    vel = m.velocity()
    xa = wp.array(x, dtype=m.types.vec3)
    n = x
    out = {}
    cases = {
        "const": (np.tile([1.0, 0.0, 0.0], (len(x), 1)), lambda nn: np.tile([16 * np.pi / 3, 0, 0], (len(nn), 1))),
        "rot": (np.cross(OMEGA, n), lambda nn: 8 * np.pi / 3 * np.cross(OMEGA, nn)),
        "E": (n @ E_TRACELESS, lambda nn: 8 * np.pi / 5 * (nn @ E_TRACELESS)),
    }
    for name, (dens, exact) in cases.items():
        if forces == "seed":
            el = m.mesh.elements
            cen = np.array([x[[v for v in e if v >= 0]].mean(axis=0) for e in el])
            cen /= np.linalg.norm(cen, axis=1)[:, None]
            d = {"const": lambda c: np.tile([1.0, 0.0, 0.0], (len(c), 1)), "rot": lambda c: np.cross(OMEGA, c),
                 "E": lambda c: c @ E_TRACELESS}[name](cen)
            u = vel.single_layer(xa, d)
        else:
            u = vel.single_layer(xa, dens)
        ex = exact(n)
        out[name] = np.abs(u - ex).max() / np.abs(ex).max()
    # density n: the flat normal of each triangle (energy) or element (seed); the exact answer is 0
    if forces == "energy":
        # a nodal density equal to the triangle normals is not representable; use n at the nodes and
        # compare with the exact 0 for the smooth sphere (geometry error included)
        u = vel.single_layer(xa, n)
    else:
        el = m.mesh.elements
        nn = []
        for e in el:
            v = [k for k in e if k >= 0]
            c = (np.cross(x[v[2]] - x[v[0]], x[v[3]] - x[v[1]]) if len(v) == 4  # mean normal of the quad
                 else np.cross(x[v[1]] - x[v[0]], x[v[2]] - x[v[0]]))
            nn.append(c / np.linalg.norm(c))
        u = vel.single_layer(xa, np.array(nn))
    out["n"] = np.abs(u).max() / (16 * np.pi / 3)
    return out


@pytest.mark.parametrize("precision", ["fp64", "fp32"])
def test_energy_scheme_single_layer_matches_numpy_twin(device, precision):
    m, x = sphere_model(8, 4, device, precision)
    rng = np.random.default_rng(3)
    x = x * (1 + 0.05 * rng.standard_normal((len(x), 1)))
    dens = rng.standard_normal(x.shape)
    vel = m.velocity()
    u = vel.single_layer(wp.array(x, dtype=m.types.vec3, device=device), dens)
    cf = dens[m.mesh.triangles]
    pc = m.mesh.tri_pole_corner
    for t in np.nonzero(pc >= 0)[0]:  # pole corner blending (kernels/traction.py)
        p = pc[t]
        o = [k for k in range(3) if k != p]
        cf[t, p] = 0.75 * dens[m.mesh.triangles[t, p]] + 0.125 * dens[m.mesh.triangles[t, o]].sum(axis=0)
    near = vel.near
    r = ref.single_layer(x, m.mesh.triangles, m.mesh.tri_weight, cf, near.near_start_host, near.near_host,
                         n_polar=m.scene.numerics.polar_points, near_levels=m.scene.numerics.near_levels)
    tol = 1e-12 if precision == "fp64" else 2e-5
    np.testing.assert_allclose(u, r, atol=tol * np.abs(r).max())


def test_sphere_identities_refined_rule_second_order():
    """Measured max relative errors (8x4, 16x8, 32x16): const 1.3e-1, 3.2e-2, 7.6e-3;
    rot 1.9e-1, 5.0e-2, 1.2e-2; E 2.5e-1, 6.8e-2, 1.7e-2 (nodes on the sphere, flat triangles)."""
    grids = [(8, 4), (16, 8), (32, 16)]
    errs = [identity_errors(N, M) for N, M in grids]
    hs = [1 / N for N, _ in grids]
    for name, bound in (("const", 1.0e-2), ("rot", 1.6e-2), ("E", 2.2e-2)):
        e = [r[name] for r in errs]
        order = observed_order(e, hs)
        assert e[-1] < bound, (name, e)
        assert np.all(order > 1.8), (name, e, order)
    assert errs[-1]["n"] < 2e-2


def test_seed_quadrature_no_worse_than_independent_implementation():
    """The seed's element-averaged rule (3.1)-(3.7): an independent implementation gave for constant
    density 3.1e-2 (16x8) and 1.0e-2 (32x16) (two digits), and for density n 1.4e-3 at 16x8.
    Measured here: 3.08e-2, 1.009e-2; density n (mean normal of each element) below."""
    e16 = identity_errors(16, 8, forces="seed")
    e32 = identity_errors(32, 16, forces="seed")
    assert e16["const"] <= 3.1e-2 and e32["const"] < 1.05e-2, (e16, e32)
    assert e16["n"] <= 1.4e-3, e16


@pytest.mark.slow
def test_sphere_identities_fine_grid():
    """64x32, measured: constant 2.74e-3 (order 1.5 from 32x16: the largest error sits at the sliver
    triangles next to the poles, whose aspect ratio grows as N/2 pi), rotation 2.96e-3, E.n 4.08e-3
    (order 2.0)."""
    e = identity_errors(64, 32)
    assert e["const"] < 3e-3 and e["rot"] < 3.5e-3 and e["E"] < 4.5e-3, e
    # the seed's rule: 3.50e-3, largest on the second ring from a pole (1.2e-3 at the equator); the
    # independent implementation quoted in issue 2 gave 3.4e-3 here (3 % less; equal at 16x8, 32x16)
    s = identity_errors(64, 32, forces="seed")
    assert s["const"] <= 3.6e-3, s


@pytest.mark.parametrize("precision", ["fp64", "fp32"])
def test_tiled_far_field_equals_the_simple_loop(device, precision):
    """The GPU's tiled, source-split all-pairs kernel against the one-thread-per-target loop."""
    from warpcapsule.components.solve import ExplicitSolve

    m, x = sphere_model(16, 8, device, precision)
    rng = np.random.default_rng(5)
    dens = rng.standard_normal(x.shape)
    xa = wp.array(x, dtype=m.types.vec3, device=device)
    u_loop = ExplicitSolve(m, far_field="direct").single_layer(xa, dens)
    v = ExplicitSolve(m, far_field="tiled")
    assert v.far.plan.splits > 1  # the 114 targets are few: the sources are split
    u_tiled = v.single_layer(xa, dens)
    tol = 1e-13 if precision == "fp64" else 1e-5
    np.testing.assert_allclose(u_tiled, u_loop, atol=tol * np.abs(u_loop).max())


# the 1/|r| start is an fp64 choice: an fp32 kernel takes the fp32 one whatever rsqrt says
@pytest.mark.parametrize("precision, rsqrt", [("fp64", r) for r in far_field.RSQRT_MODES] + [("fp32", "native")])
@pytest.mark.parametrize("per_thread", far_field.PER_THREAD)
def test_far_field_variants_equal_the_simple_loop(device, precision, per_thread, rsqrt):
    """Every variant of the tiled far field (targets per thread, fp64 1/|r| start) against the
    one-thread-per-target loop on random points: 300 targets (not a multiple of the 128-thread
    block), 1000 sources padded to 1024. Measured on the CPU: 1.1e-15 fp64, 8.6e-7 fp32."""
    scalar = wp.float64 if precision == "fp64" else wp.float32
    vec3 = common.types(scalar).vec3
    rng = np.random.default_rng(1)
    n, ns = 300, 1000
    X, S, Q = rng.standard_normal((n, 3)), rng.standard_normal((ns, 3)), rng.standard_normal((ns, 3))
    k = far_field.build(scalar)
    tgt = wp.array(X, dtype=vec3, device=device)
    far = wp.zeros(n, dtype=vec3, device=device)
    far_field.launch_all_pairs(k, tgt, wp.array(S, dtype=vec3, device=device),
                                  wp.array(Q, dtype=vec3, device=device), far)
    u_loop = far.numpy().astype(np.float64)
    sx, sq = far_field.tiled_sources(k, wp.array(S, dtype=vec3, device=device), wp.array(Q, dtype=vec3, device=device))
    nsp = sx.shape[0]
    assert nsp == far_field.padded(ns) == 1024
    plan = far_field.TiledAllPairs(scalar, n, nsp, device, per_thread=per_thread, rsqrt=rsqrt)
    assert plan.splits > 1
    plan(tgt, sx, sq, far)
    tol = 4e-15 if precision == "fp64" else 3e-6
    np.testing.assert_allclose(far.numpy(), u_loop, atol=tol * np.abs(u_loop).max())


@pytest.mark.parametrize("rsqrt", far_field.RSQRT_MODES)
def test_far_field_inverse_length_is_fp64_round_off(device, rsqrt):
    """1/|r| of the fp64 far field (an approximate start refined by one third-order step) against
    NumPy over r^2 in [1e-8, 1e13]: within 2 ulp (the exact 1/sqrt on the CPU; measured 2.2e-16)."""
    rng = np.random.default_rng(3)
    d2 = 10.0 ** rng.uniform(-8, 13, 1 << 16)
    k = far_field.build_tiled(wp.float64, 1, rsqrt)
    a = wp.array(d2, dtype=wp.float64, device=device)
    y = wp.zeros_like(a)
    wp.launch(k.inv_len_values, dim=len(d2), inputs=[a, y], device=device)
    np.testing.assert_allclose(y.numpy(), 1.0 / np.sqrt(d2), rtol=4.5e-16, atol=0)


def test_far_field_options_are_checked():
    with pytest.raises(ValueError, match="per_thread = 3"):
        far_field.build_tiled(wp.float64, 3, "native")
    with pytest.raises(ValueError, match="rsqrt = 'exact'"):
        far_field.build_tiled(wp.float64, 1, "exact")
