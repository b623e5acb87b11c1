"""Several capsules (issue 16, first part): the gap between capsules (warpcapsule/contact.py) and its
health check; two capsules far apart behave as one alone; two in point-symmetric positions in shear
stay point-symmetric."""

import numpy as np
import pytest

from warpcapsule import model as mdl
from warpcapsule import output
from warpcapsule import scene as sc
from warpcapsule import simulation as sim
from warpcapsule.contact import Gaps

GEO = {"mesh": "geodesic", "subdivisions": 3}


def pair(d, mesh=GEO, **sections):
    return sc.from_dict({"capsule": [{"center": [0, 0, 0], **mesh}, {"center": [d, 0, 0], **mesh}],
                         "time": {"dt": 0.01, "integrator": "rk2", "check_dt": False}, **sections})


@pytest.mark.parametrize("mesh", [GEO, {"grid": [16, 8]}], ids=["geodesic3", "latlong16x8"])
def test_gap_of_two_spheres(device, mesh):
    """The node-to-surface gap of two unit-volume spheres d apart: d - 2 less the faces' sagitta, within
    0.006 (s = 3) and 0.05 (16 x 8) below d - 2 (the mesh's nodes lie on a sphere of the unit volume's
    radius, slightly above 1, and its faces inside it), both ways."""
    tol = 0.006 if mesh is GEO else 0.05
    for d in (3.0, 2.2):
        m = mdl.Model.from_scene(pair(d, mesh), device=device)
        g = Gaps(m).measure(m.vectors(m.X))
        assert np.all(g["gap"] <= d - 2 + 1e-6) and np.all(g["gap"] >= d - 2 - tol), g
        assert list(g["gap_partner"]) == [1, 0]


def test_one_capsule_measures_no_gap():
    s = sim.Simulation(mdl.Model.from_scene(sc.default()))
    assert s.monitor.gaps is None


def test_capsules_too_close_stop_with_the_reason(tmp_path):
    """Geodesic s = 3 (mean edge 0.151): a gap of 0.01 a (0.066 edge) is below checks.gap = 0.1; with
    numerics.cross_near = false the limit is 0.5 edge, so 0.05 a (0.33 edge) stops too; 0.05 a with the
    near field between capsules runs. Each stop says why and keeps the first frame."""
    for d, keys, stops in ((2.01, {}, True), (2.05, {"numerics.cross_near": False}, True), (2.05, {}, False)):
        p = tmp_path / f"close_{d}_{len(keys)}.h5"
        r = sim.Simulation(mdl.Model.from_scene(pair(d).replace(**{"time.t_end": 0.02, **keys})), path=p).run()
        assert (r.status == "stopped") == stops, (d, keys, r.reason)
        if stops:
            assert "capsules 0 and 1 came within" in r.reason and "checks.gap" in r.reason
            run = output.read_run(p)
            assert run.n_frames == 1 and run.gap.shape == (1, 2)


def _segment_distance(p, a, b):
    t = np.clip(np.sum((p - a) * (b - a), 1) / np.sum((b - a) ** 2, 1), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * (b - a)), axis=1)


def test_point_triangle_distance(device):
    """kernels/cross_near.point_triangle_distance against an independent construction: the distance to
    the plane where the projection falls inside the triangle, else the nearest of the three edges;
    points in every Voronoi region (near vertices, edges, above the face, in the plane), fp64 to 1e-12."""
    import warp as wp

    from warpcapsule.kernels import cross_near

    rng = np.random.default_rng(7)
    n = 4000
    a, b, c = (rng.normal(size=(n, 3)) for _ in range(3))
    p = rng.normal(size=(n, 3)) * 1.5
    p[: n // 8] = (a + b + c)[: n // 8] / 3 + 1e-3 * rng.normal(size=(n // 8, 3))  # close above the face
    p[n // 8: n // 4] = (0.3 * a + 0.7 * b)[n // 8: n // 4]  # on an edge: distance 0
    nrm = np.cross(b - a, c - a)
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    h = np.sum((p - a) * nrm, 1)
    q = p - h[:, None] * nrm
    # barycentric coordinates of the projection
    v0, v1, v2 = b - a, c - a, q - a
    d00, d01, d11 = np.sum(v0 * v0, 1), np.sum(v0 * v1, 1), np.sum(v1 * v1, 1)
    d20, d21 = np.sum(v2 * v0, 1), np.sum(v2 * v1, 1)
    den = d00 * d11 - d01 ** 2
    s, t = (d11 * d20 - d01 * d21) / den, (d00 * d21 - d01 * d20) / den
    inside = (s >= 0) & (t >= 0) & (s + t <= 1)
    ref = np.minimum.reduce([_segment_distance(p, a, b), _segment_distance(p, b, c), _segment_distance(p, c, a)])
    ref[inside] = np.abs(h[inside])
    k = cross_near.build(wp.float64)
    arr = lambda v: wp.array(v, dtype=wp.vec3d, device=device)  # noqa: E731
    d = wp.zeros(n, dtype=wp.float64, device=device)
    cross_near.launch_distances(k, arr(p), arr(a), arr(b), arr(c), d)
    np.testing.assert_allclose(d.numpy(), ref, rtol=1e-12, atol=1e-12)
    assert inside.sum() > n // 10 and (~inside).sum() > n // 2  # both kinds of region were sampled


def test_near_field_between_capsules_is_accurate_and_only_where_needed():
    """The single layer of a smooth density on capsule B at A's nodes (scripts/near_gap.py, coarse
    s = 2 against s = 4 here): at a tenth of an edge the near field between capsules cuts the error
    to the s = 2 mesh's own (measured 1.7e-2 -> 4.7e-3; s = 3 against s = 6: 3.9e-3 -> 1.2e-3 at a third
    of an edge, 9.6e-3 -> 1.4e-3 at a tenth); far apart it changes nothing; one capsule runs no
    cross-capsule pass."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import near_gap

    edge = 0.28  # geodesic s = 2
    gap = edge / 10
    ur = near_gap.velocity_at_A(4, 2 + gap, 2, True)[0]
    err = {c: np.abs(near_gap.velocity_at_A(2, 2 + gap, 2, c)[0] - ur).max() / np.abs(ur).max() for c in (False, True)}
    assert err[True] < 0.5 * err[False], err
    # 2.5 mean edges away: inside the candidate box (4 longest edges), none with d < h
    vel = []
    for c in (False, True):
        scene = pair(2 + 2.5 * edge, {"mesh": "geodesic", "subdivisions": 2}).replace(**{"numerics.cross_near": c})
        v = mdl.Model.from_scene(scene).velocity()
        dens = np.ones((v.model.n_nodes, 3))
        vel.append(v.single_layer(v.model.vectors(v.model.X), dens))
        if c:
            assert v.cross.outputs["count"].numpy().sum() == 0 and v.cross.outputs["unresolved"].numpy().sum() == 0
    np.testing.assert_array_equal(vel[0], vel[1])
    assert mdl.Model.from_scene(sc.default()).velocity().cross is None
    two = mdl.Model.from_scene(pair(3.0)).velocity()
    assert two.cross is not None and "cross_near" in two.pass_names


def run_capsules(centers, t_end=1.0, grid=(16, 8), path=None):
    scene = sc.from_dict({"capsule": [{"center": list(c), "grid": list(grid)} for c in centers],
                          "membrane": {"G": 0.1, "law": "neo-hookean"},
                          "time": {"dt": 0.02, "integrator": "rk2", "t_end": t_end}, "output": {"interval": 0.25}})
    s = sim.Simulation(mdl.Model.from_scene(scene), path=path)
    s.run()
    return s


def test_far_apart_capsules_move_as_one_alone():
    """Centres 30 a apart along the vorticity axis: each D_xy(t) is the lone capsule's within 1e-3
    relative (the other's disturbance decays as 1/r^2, the stresslet's)."""
    two = run_capsules([(0, 0, -15), (0, 0, 15)])
    one = run_capsules([(0, 0, 0)])
    D1 = one.series("D_xy")
    for c in (0, 1):
        np.testing.assert_allclose(two.series("D_xy", c), D1, rtol=1e-3)


def test_point_symmetric_pair_stays_symmetric(tmp_path):
    """Two identical capsules at +-(1.5, 0.3, 0) in shear: the flow is symmetric under x -> -x, so
    their centroids stay opposite and their D_xy and theta equal, to round-off in fp64."""
    run_capsules([(-1.5, -0.3, 0), (1.5, 0.3, 0)], t_end=0.5, path=tmp_path / "pair.h5")
    r = output.read_run(tmp_path / "pair.h5")
    c = r.centroid
    np.testing.assert_allclose(c[:, 0], -c[:, 1], atol=1e-12)
    np.testing.assert_allclose(r.D_xy[:, 0], r.D_xy[:, 1], atol=1e-12)
    np.testing.assert_allclose(r.theta[1:, 0], r.theta[1:, 1], atol=1e-12)  # (a sphere at t = 0 has no inclination)
    assert np.abs(c[-1, 1] - c[0, 1]).max() > 1e-3  # they did move
    assert np.all(np.diff(r.gap[:, 0]) != 0) and np.all(r.gap > 0.5)


def test_per_capsule_membrane():
    """[[capsule]] membrane = {...} over [membrane]: each capsule's law and G reach the kernels' tables
    and the dt estimate (the stiffer capsule's), --set capsule.<i>.membrane.G targets one, a key that
    is not per-capsule is refused naming the allowed ones; bending on one capsule only."""
    from warpcapsule import laws, stepper
    from warpcapsule.errors import SceneError

    s = sc.from_dict({"capsule": [{"center": [0, 0, 0]}, {"center": [3, 0, 0], "membrane": {"G": 0.05, "law": "skalak"}}],
                      "membrane": {"G": 0.2, "law": "neo-hookean"}, "time": {"dt": "auto"}})
    assert [m.G for m in s.membranes()] == [0.2, 0.05] and s.membrane_of(1).law == "skalak"
    m = mdl.Model.from_scene(s)
    assert m.cap_law == [laws.get("neo-hookean").id, laws.get("skalak").id]
    assert m.cap_params[1] == laws.get("skalak").params(0.05, 1.0)
    one = lambda G: stepper.scene_dt_limit(sc.from_dict({"membrane": {"G": G, "law": "skalak"}}))  # noqa: E731
    assert stepper.scene_dt_limit(s) == pytest.approx(one(0.05))
    s2 = s.replace(**{"capsule.0.membrane.G": 0.1})
    assert [m.G for m in s2.membranes()] == [0.1, 0.05]
    with pytest.raises(SceneError, match=r"capsule.1.membrane.forces: not a per-capsule key; allowed are law, G"):
        sc.from_dict({"capsule": [{}, {"center": [3, 0, 0], "membrane": {"forces": "seed"}}]})
    with pytest.raises(SceneError, match=r"capsule.1.membrane.G = -1"):
        sc.from_dict({"capsule": [{}, {"center": [3, 0, 0], "membrane": {"G": -1}}]})
    b = s.replace(**{"capsule.1.membrane.bending": 0.05})
    bend = mdl.Model.from_scene(b).velocity().forces.bending
    assert bend is not None and list(bend.kappa_capsule) == [0.0, 0.05 / 0.05]
    try:
        import tomllib
    except ModuleNotFoundError:
        import tomli as tomllib

    assert sc.from_dict(tomllib.loads(b.to_toml())).membranes() == b.membranes()  # the file says it back


def test_suspension_outputs(tmp_path):
    """Per capsule the centroid velocity (at t = 0 the unstressed capsules move with the shear: the
    centroid at y moves at (y, 0, 0), exact for u linear) and, with output.stresslet, the set's sums."""
    scene = sc.from_dict({"capsule": [{"center": [-2, 0.5, 0], "grid": [12, 6]}, {"center": [2, -0.5, 0], "grid": [12, 6]}],
                          "membrane": {"G": 0.1}, "time": {"dt": 0.02, "integrator": "rk2", "t_end": 0.1},
                          "output": {"interval": 0.05, "stresslet": True}})
    p = tmp_path / "s.h5"
    sim.Simulation(mdl.Model.from_scene(scene), path=p).run()
    r = output.read_run(p)
    np.testing.assert_allclose(r.centroid_velocity[0], [[0.5, 0, 0], [-0.5, 0, 0]], atol=1e-12)
    # the set's sum from the raw per-capsule stresslet tensors of /frames (symmetric, deviatoric part)
    from warpcapsule.analysis import SIGMA_S

    S = output.read_run(p).frame("stresslet")  # (frames, capsules, 3, 3)
    S = 0.5 * (S + np.swapaxes(S, -1, -2))
    np.testing.assert_allclose(r.Sxy_set, S[..., 0, 1].sum(axis=1) / SIGMA_S, rtol=1e-12)
    np.testing.assert_allclose(r.N1_set, (S[..., 0, 0] - S[..., 1, 1]).sum(axis=1) / SIGMA_S, rtol=1e-12)
    # the velocity of the centroid is the rate of its position (frames 0.05 apart, second order)
    np.testing.assert_allclose((r.centroid[2] - r.centroid[0]) / 0.1, r.centroid_velocity[1], atol=2e-3)


def test_repulsion_is_off_by_default_and_pushes_apart():
    """numerics.repulsion (off by default): two spheres 0.05 a apart with range 0.1 a: the capsules'
    nodes facing each other are pushed apart along x, the totals on the two capsules are opposite (the
    closest points of two meshes are not symmetric in general; these meshes are mirror images, so to
    round-off: 2.4e-7), nothing beyond the range, and a scene without it builds no pass."""
    assert mdl.Model.from_scene(pair(2.5)).velocity().forces.repulsion is None
    m = mdl.Model.from_scene(pair(2.05).replace(**{"numerics.repulsion": 1.0, "numerics.repulsion_range": 0.1}))
    rep = m.velocity().forces.repulsion
    F = m.zeros(m.types.vec3, m.n_nodes)
    rep.add(m.vectors(m.X), F)
    F = F.numpy()
    A, B = m.mesh.node_capsule == 0, m.mesh.node_capsule == 1
    fa, fb = F[A].sum(0), F[B].sum(0)
    assert fa[0] < 0 < fb[0]
    # mirror-image meshes: opposite to the fp32 closest points' round-off (measured 2.4e-7 of the x component)
    np.testing.assert_allclose(fa, -fb, rtol=0, atol=1e-5 * abs(fa[0]))
    far = np.linalg.norm(m.X[A] - np.array([2.05, 0, 0]), axis=1) > 1.0 + 0.1 + 0.02
    assert np.all(F[A][far] == 0)
    r = sim.Simulation(mdl.Model.from_scene(pair(2.05).replace(**{"numerics.repulsion": 1.0, "time.t_end": 0.04}))).run()
    assert r.status == "completed"


def test_gap_check_reads_each_partner_in_its_own_edges(tmp_path):
    """Three capsules about capsule 0 (geodesic s = 3): a coarse one (s = 1, mean edge 0.609) 0.041 a
    away (0.067 of its edge: below checks.gap = 0.1) and a fine one (s = 4, edge 0.076) 0.026 a away
    (0.35 of its edge): the nearest capsule is the fine one, but the stop names the coarse one."""
    scene = sc.from_dict({"capsule": [{"center": [0, 0, 0], "mesh": "geodesic", "subdivisions": 3},
                                      {"center": [2.09, 0, 0], "mesh": "geodesic", "subdivisions": 1},
                                      {"center": [-2.03, 0, 0], "mesh": "geodesic", "subdivisions": 4}],
                          "time": {"dt": 0.001, "integrator": "rk2", "t_end": 0.002, "check_dt": False}})
    m = mdl.Model.from_scene(scene)
    g = Gaps(m).measure(m.vectors(m.X))
    assert g["gap_partner"][0] == 2 and g["gap_edges_partner"][0] == 1, g
    r = sim.Simulation(m).run()
    assert r.status == "stopped" and "capsules 0 and 1" in r.reason, r.reason


def test_critical_G_refuses_a_capsule_with_its_own_G():
    from warpcapsule import critical
    from warpcapsule.errors import SceneError

    s = sc.from_dict({"capsule": [{}, {"center": [3, 0, 0], "membrane": {"G": 0.05}}]})
    with pytest.raises(SceneError, match=r"capsule.1.membrane.G = 0.05: critical-G varies \[membrane\].G"):
        critical.probe(s, 0.1, 0.1)
