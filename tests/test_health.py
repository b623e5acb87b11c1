"""Health checks, adaptive steps and the steady-state detector (warpcapsule/health.py, simulation.py)."""

import h5py
import numpy as np
import pytest
import warp as wp

from helpers import make_model
from warpcapsule import critical, health, output, simulation, stepper


def monitor_for(**keys):
    m = make_model(**{"capsule.grid": [16, 8], **keys})
    return m, health.HealthMonitor(m)


def check(m, mon, x):
    mon.check(None, wp.array(x, dtype=m.types.vec3, device=m.device))


def test_healthy_shape_passes():
    m, mon = monitor_for()
    h = mon.measure(wp.array(m.X, dtype=m.types.vec3))
    assert h["nonfinite"][0] == 0 and h["min_area"][0] == pytest.approx(1.0) and h["sawtooth"][0] < 1e-14
    assert h["min_cos"][0] > 0.9 and h["aspect_growth"][0] == pytest.approx(1.0)
    check(m, mon, m.X)  # no exception


def test_nan_fires():
    m, mon = monitor_for()
    x = m.X.copy()
    x[10, 1] = np.nan
    with pytest.raises(health.StopRun, match="non-finite"):
        check(m, mon, x)


def test_node_pushed_through_its_neighbour_fires():
    m, mon = monitor_for()
    x = m.X.copy()
    i, j = m.mesh.rings[0][3, 5], m.mesh.rings[0][3, 6]
    x[i] = x[j] + 0.5 * (x[j] - x[i])  # pushed past its neighbour along the ring: triangles flip
    with pytest.raises(health.StopRun, match="folded or collapsed"):
        check(m, mon, x)


@pytest.mark.parametrize("kind", ["radial", "tangential", "axial"])
def test_sawtooth_fires_in_any_direction(kind):
    m, mon = monitor_for()
    x = m.X.copy()
    ring = m.mesh.rings[0][3]
    phi = np.arctan2(x[ring, 1], x[ring, 0])
    d = {"radial": np.stack([np.cos(phi), np.sin(phi), 0 * phi], 1),
         "tangential": np.stack([-np.sin(phi), np.cos(phi), 0 * phi], 1),
         "axial": np.stack([0 * phi, 0 * phi, 1 + 0 * phi], 1)}[kind]
    x[ring] += 0.1 * d * ((-1.0) ** np.arange(len(ring)))[:, None]
    h = mon.measure(wp.array(x, dtype=m.types.vec3))
    from warpcapsule import diagnostics

    np.testing.assert_allclose(h["sawtooth"][0], diagnostics.sawtooth(x, m.mesh.rings[0], m.mesh.meridians[0]),
                               rtol=1e-10)
    with pytest.raises(health.StopRun, match="sawtooth|no longer resolves"):
        check(m, mon, x)


def test_smooth_ellipse_is_not_a_sawtooth():
    from warpcapsule import diagnostics

    phi = 2 * np.pi * np.arange(16) / 16
    for D in (0.0, 0.3, 0.5):
        L, B = 1 + D, 1 - D
        p = np.stack([L * np.cos(phi), B * np.sin(phi), 0 * phi], 1)
        assert diagnostics.loop_sawtooth(p) < 0.02


def test_volume_drift_fires():
    m, mon = monitor_for()
    with pytest.raises(health.StopRun, match="volume drifted"):
        check(m, mon, 1.01 * m.X)


def test_lost_resolution_fires():
    m, mon = monitor_for(**{"checks.volume": 0.5})
    x = m.X.copy()
    i = m.mesh.rings[0][3, 0]
    x[i] *= 2.0  # a spike: its triangles tilt 76 degrees from the node normals (not folded)
    with pytest.raises(health.StopRun, match="no longer resolves"):
        check(m, mon, x)


@pytest.mark.parametrize("factor, ok", [(0.8, True), (1.0, True), (1.5, False)])
def test_explicit_limit_estimate(tmp_path, factor, ok):
    """Fixed RK2 steps at factor x the estimated limit (16x8, G = 0.0025): stable below, a grid-scale mode
    above, stopped by a fold or the sawtooth check (a fold with c_rho = 0.40; with 0.43 the step is 7 % shorter
    and the sawtooth check stops it first); a stopped run keeps its frames and says why in the file."""
    lim = stepper.explicit_dt_limit(16, 8, 0.0025, "energy", "rk2")
    m = make_model(**{"capsule.grid": [16, 8], "membrane.G": 0.0025, "time.integrator": "rk2", "time.check_dt": False,
                      "time.dt": factor * lim, "time.t_end": 150 * factor * lim, "output.every": 5})
    p = tmp_path / "run.h5"
    r = simulation.Simulation(m, path=p).run()
    assert r.ok == ok, r.reason
    run = output.read_run(p)
    if not ok:
        assert run.status == "stopped" and ("folded" in run.attrs["reason"] or "sawtooth" in run.attrs["reason"])
        assert len(run.t) >= 1 and np.isfinite(run.frame("x")).all()


def test_auto_dt_stiff_case_within_tolerance(tmp_path):
    """G = 0.0025 with dt = "auto": no blow-up, and D_xy within the tolerance of a run with a small
    fixed step (measured error 4.5e-10 at tol 1e-5); the dt history is in the file."""
    G, T = 0.0025, 0.5
    ref = make_model(**{"capsule.grid": [16, 8], "membrane.G": G, "time.integrator": "rk4",
                        "time.dt": 0.25 * stepper.explicit_dt_limit(16, 8, G, "energy", "rk4"), "time.t_end": T,
                        "output.every": 10 ** 6})
    s_ref = simulation.Simulation(ref)
    s_ref.run()
    tol = 1e-5
    m = make_model(**{"capsule.grid": [16, 8], "membrane.G": G, "time.tol": tol, "time.t_end": T,
                      "output.every": 50})
    p = tmp_path / "auto.h5"
    s = simulation.Simulation(m, path=p)
    r = s.run()
    assert r.ok
    assert abs(s.series("D_xy")[-1] - s_ref.series("D_xy")[-1]) < tol
    with h5py.File(p, "r") as f:
        dts = f["diagnostics/dt"][...]
    assert len(dts) == r.steps and abs(dts.sum() - T) < 1e-12
    assert dts.max() <= 0.9 * stepper.explicit_dt_limit(16, 8, G, "energy", "rk23") * (1 + 1e-12)


def test_auto_dt_error_control_binds():
    """With a loose cap (dt_max = 0.5, G = 1) the step follows the tolerance: smaller tol, more steps,
    and the D_xy error stays below tol (measured 3 steps and 2.4e-6 at tol 1e-3, 9 steps and 1.2e-7 at 1e-5)."""
    base = {"capsule.grid": [8, 4], "membrane.G": 1.0, "time.t_end": 1.0, "time.dt_max": 0.5, "output.every": 10 ** 6}
    ref = make_model(**{**base, "time.integrator": "rk4", "time.dt": 0.002})
    sr = simulation.Simulation(ref)
    sr.run()
    steps = []
    for tol in (1e-3, 1e-5):
        s = simulation.Simulation(make_model(**{**base, "time.tol": tol}))
        r = s.run()
        steps.append(r.steps)
        assert abs(s.series("D_xy")[-1] - sr.series("D_xy")[-1]) < tol
    assert steps[1] > 2 * steps[0]


def test_steady_state_detector():
    t = np.linspace(0, 10, 201)
    D = 0.3 * (1 - np.exp(-t))
    th = np.full_like(t, 0.2)
    assert health.steady_state(t, D, th, 2.0, 1e-3) == "steady"
    assert health.steady_state(t, 0.05 * t, th, 2.0, 1e-3) == "elongating"
    assert health.steady_state(t, 0.3 + 0.01 * np.sin(2 * np.pi * t), th, 2.0, 1e-3) == "periodic"
    assert health.steady_state(t, 0.3 - 0.01 * t, th, 2.0, 1e-3) == "unsettled"
    assert health.steady_state(t, D, 0.2 + 0.02 * t, 2.0, 1e-3, 0.02) == "unsettled"  # still turning


def test_stop_when_steady_ends_early():
    m = make_model(**{"capsule.grid": [16, 8], "membrane.G": 0.05, "time.t_end": 20.0,
                      "checks.stop_when_steady": True, "output.every": 5})
    s = simulation.Simulation(m)
    r = s.run()
    assert r.ok and r.outcome[0] in ("steady", "periodic") and r.t < 20.0


def test_critical_G_bisection_logic(monkeypatch):
    def fake(scene, G, t_max, device="cpu", precision="fp64"):
        return critical.Probe(G, G < 0.37, "steady" if G < 0.37 else "elongating", t_max, 0.5, 0.0)

    monkeypatch.setattr(critical, "probe", fake)
    from warpcapsule import scene as sc

    probes, (lo, hi) = critical.bracket(sc.default(), 0.1, 1.0, iterations=6, log=lambda *_: None)
    assert lo < 0.37 <= hi and hi - lo < 0.9 / 2**6 + 1e-12
    with pytest.raises(ValueError, match="low end"):
        critical.bracket(sc.default(), 0.5, 1.0, log=lambda *_: None)


@pytest.mark.parametrize("precision", ["fp64", "fp32"])
def test_error_norm_of_a_non_finite_estimate_is_huge(precision):
    """The adaptive step's error norm (kernels/advect.py max_norm): a NaN or an infinity anywhere gives a
    value far above any tolerance (a float max skips NaN, as fmax does: it read as zero before)."""
    from warpcapsule.kernels import advect

    sc, vec = (wp.float64, wp.vec3d) if precision == "fp64" else (wp.float32, wp.vec3f)
    k, out = advect.build(sc), wp.zeros(1, dtype=sc)
    ones = np.ones((7, 3))
    for bad in (np.nan, np.inf, -np.inf):
        for where in ((0, 0), (3, 1), slice(None)):
            v = ones.copy()
            v[where] = bad
            advect.launch_max_norm(k, wp.array(v, dtype=vec), out)
            assert out.numpy()[0] > 1e38, (bad, where)
    advect.launch_max_norm(k, wp.array(ones, dtype=vec), out)
    np.testing.assert_allclose(out.numpy()[0], np.sqrt(3.0), rtol=1e-7)


def test_adaptive_steps_stop_on_a_lasting_nan(monkeypatch):
    """A velocity that turns NaN mid-run for good (dt = "auto"): no step is accepted after it, and after
    NONFINITE_REJECTIONS smaller steps the run stops saying the state gives it, at the time of the last good
    step (it used to accept the NaN step with a zero error estimate, grow the step five-fold and stop later
    at the non-finite check, past the failure)."""
    from warpcapsule.components.solve import ExplicitSolve

    m = make_model(**{"capsule.grid": [8, 4], "membrane.G": 0.1, "time.t_end": 1.0, "output.every": 10 ** 6})
    s = simulation.Simulation(m)
    real = ExplicitSolve.__call__
    calls = [0]

    def poisoned(self, x, u, grad_u=None):
        real(self, x, u, grad_u)
        calls[0] += 1
        if calls[0] > 40:
            u.fill_(wp.vec3d(np.nan, np.nan, np.nan))
        return u

    monkeypatch.setattr(ExplicitSolve, "__call__", poisoned)
    accepted = []
    real_accepted = simulation.Simulation._accepted
    monkeypatch.setattr(simulation.Simulation, "_accepted",
                        lambda self, h, t_new: (accepted.append((calls[0], t_new)), real_accepted(self, h, t_new))[1])
    r = s.run()
    assert r.status == "stopped" and "velocity is non-finite" in r.reason and "8 step sizes" in r.reason, r.reason
    assert accepted and all(c <= 40 for c, _ in accepted)
    assert r.t == pytest.approx(accepted[-1][1]) and np.isfinite(s.state.x.numpy()).all()
    assert s.state.rejections == simulation.NONFINITE_REJECTIONS - 1


def test_adaptive_steps_recover_from_a_stage_that_blows_up_at_a_large_step(monkeypatch):
    """A step that gives NaN only when it is too large (as an explicit step beyond its stability limit
    can): rejected and retried smaller, and the run completes with every accepted step below that size."""
    m = make_model(**{"capsule.grid": [8, 4], "membrane.G": 0.1, "time.t_end": 0.5, "time.dt_max": 0.1,
                      "output.every": 10 ** 6})
    s = simulation.Simulation(m)
    h_bad = 0.02
    cls = type(s.stepper)
    real = cls.step

    def step(self, velocity, x, h, x_new):
        real(self, velocity, x, h, x_new)
        if h > h_bad:
            x_new.fill_(wp.vec3d(np.nan, np.nan, np.nan))
            self.err.fill_(wp.vec3d(np.nan, 0.0, 0.0))

    monkeypatch.setattr(cls, "step", step)
    r = s.run()
    assert r.ok, r.reason
    assert s.state.rejections > 0 and len(s.dt_history) == r.steps and max(s.dt_history) <= h_bad


def test_a_collapsed_adaptive_step_names_the_most_compressed_element():
    """Where the adaptive step collapses (latlong 48x24, neo-Hookean G = 5 at kt 2.93: a pole-ring triangle at
    stretches 3.0 and 0.0023), the stop says which element and that no step resolves it: here a node of the
    ring next to a pole is pushed 0.9 of the way to its neighbour on the next ring (same meridian), which
    squeezes the refined triangles between them to 0.095 of their height (measured). The seed's scheme (no
    energy triangles) keeps the plain reason."""
    m = make_model(**{"capsule.grid": [16, 8], "membrane.law": "neo-hookean", "membrane.G": 5.0})
    s = simulation.Simulation(m)
    x = m.X.copy()
    ring = m.mesh.rings[0]
    a, b = ring[0, 0], ring[1, 0]  # first and second ring around the pole, one meridian
    x[a] = x[b] + 0.1 * (x[a] - x[b])
    s.state.x.assign(x)
    stop = s._collapse(1e-10)
    assert stop.condition == "dt" and "the most compressed element has principal stretches" in stop.reason
    l2 = float(stop.reason.split(" and ")[1].split()[0])
    assert 0.05 < l2 < 0.15 and "no time step resolves it" in stop.advice, stop
    assert "degrees from the vorticity axis" in stop.reason
    seed = simulation.Simulation(make_model(**{"capsule.grid": [16, 8], "membrane.forces": "seed"}))
    plain = seed._collapse(1e-10)
    assert plain.reason == "the adaptive time step collapsed to 1e-10" and "finer time resolution" in plain.advice


@pytest.mark.parametrize("grid", [[16, 8], [24, 12]])
def test_a_collapsed_refined_triangle_stops_the_run(grid):
    """The energy is summed over a refined membrane whose nodes are interpolated from the grid's
    (x_fine = S x), so a refined triangle can collapse while the grid's own look healthy (latlong 48x24,
    neo-Hookean G = 5, kt 2.93: stretches 3.0 and 0.0023, the grid's triangles at 0.41 of their area or more).
    Here the smallest correction of the grid's nodes that puts an interpolated corner of a refined triangle
    on the opposite edge (at its rest projection: a linear condition on x) collapses that triangle exactly;
    for the first such triangle whose grid triangles stay unfolded (area ratio > 0.05, normal cosine > 0)
    the check stops with "fold" and names the refined membrane; the areas match a host recomputation
    through forces.refined_membrane's map. Geodesic meshes sum over their own triangles: nothing more."""
    from warpcapsule.components.forces import refined_membrane
    from warpcapsule.reference import triangle_areas

    m = make_model(**{"capsule.grid": grid})
    s = simulation.Simulation(m)
    f = refined_membrane(m.mesh)
    S = np.zeros((f["X"].shape[0], m.n_nodes))
    for r in range(S.shape[0]):
        S[r, f["S_idx"][f["S_start"][r]:f["S_start"][r + 1]]] = f["S_w"][f["S_start"][r]:f["S_start"][r + 1]]
    tris, coarse, X0 = f["triangles"], set(f["coarse_to_fine"].tolist()), S @ m.X
    tried = 0
    for t, k in ((t, k) for t, tr in enumerate(tris) for k in range(3) if tr[k] not in coarse):
        c, a, b = tris[t][[k, (k + 1) % 3, (k + 2) % 3]]
        al = np.dot(X0[c] - X0[b], X0[a] - X0[b]) / np.dot(X0[a] - X0[b], X0[a] - X0[b])
        w = S[c] - al * S[a] - (1.0 - al) * S[b]  # x_fine[c] - its point on the edge ab = w @ x
        x = m.X - np.outer(w, w @ m.X) / (w @ w)
        h = s.monitor.measure(wp.array(x, dtype=m.types.vec3, device=m.device))
        tried += 1
        if h["min_area"][0] > 0.05 and h["min_cos"][0] > 0.0:
            break
    else:
        pytest.fail("no refined triangle collapses with the grid's unfolded")
    xf = S @ x
    np.testing.assert_allclose(xf[c], al * xf[a] + (1.0 - al) * xf[b], atol=1e-13)
    np.testing.assert_allclose(h["min_area_refined"][0], (triangle_areas(xf, tris) / triangle_areas(X0, tris)).min(),
                               atol=1e-12)
    assert h["min_area_refined"][0] < 1e-10, h
    with pytest.raises(health.StopRun, match="refined membrane folded or collapsed") as e:
        s.monitor.check(s, wp.array(x, dtype=m.types.vec3, device=m.device))
    assert e.value.condition == "fold" and "the grid's own triangles" in e.value.reason
    print(f"{grid}: refined triangle {t} of {len(tris)} ({tried} tried); the grid's area ratio {h['min_area'][0]:.3g}")
    # the rest shape passes; without the refinement, or on a geodesic mesh, there is nothing more to check
    assert s.monitor.measure(s.state.x)["min_area_refined"][0] == pytest.approx(1.0)
    for keys in ({"capsule.grid": grid, "numerics.membrane_refine": 0}, {"capsule.mesh": "geodesic"}):
        plain = simulation.Simulation(make_model(**keys))
        assert plain.monitor.refined is None and "min_area_refined" not in plain.monitor.measure(plain.state.x)


def test_a_fold_stop_names_a_failing_capsule():
    """The capsule a fold/collapse stop names fails the test: a healthy capsule with a small (positive) normal
    cosine is not named for another's collapse; among collapses the smallest area, else the deepest fold."""
    cos, area = np.array([0.9, 0.003]), np.array([0.005, 0.5])
    assert health._worst_failing(cos, area, 0.01) == 0
    assert health._worst_failing(np.array([0.5, -0.2, -0.6]), np.array([0.5, 0.4, 0.3]), 0.01) == 2
    assert health._worst_failing(np.array([-0.5, 0.9]), np.array([0.5, 0.002]), 0.01) == 1
