"""Whole runs: node velocity = u_inf at t = 0, the initial slope 1/2, small-G linear theory, volume,
every registered integrator at its order, and the seed's smoothing filter."""

import numpy as np
import pytest
import warp as wp

from helpers import SMALL_MESH, make_model, mesh_forces, velocity_at
from warpcapsule import laws, simulation, stepper, theory
from warpcapsule.kernels import advect


@pytest.mark.parametrize("mesh, forces", mesh_forces())
@pytest.mark.parametrize("law", list(laws.LAWS))
def test_node_velocity_is_u_inf_at_t0(device, mesh, forces, law):
    m = make_model(device, **{**SMALL_MESH[mesh], "membrane.forces": forces, "membrane.law": law})
    X = m.X
    u, _ = velocity_at(m, X)
    u_inf = np.stack([X[:, 1], np.zeros(len(X)), np.zeros(len(X))], axis=1)
    np.testing.assert_allclose(u, u_inf, atol=1e-13)


def run(device="cpu", **keys):
    m = make_model(device, **keys)
    s = simulation.Simulation(m)
    r = s.run()
    assert r.ok, r.reason
    return s, r


def test_initial_slope_is_one_half():
    """dD_xy/d(kt) at t = 0 is 1/2 for lambda = 1 (a soft membrane, G = 1, over kt = 0.01)."""
    s, _ = run(**{"capsule.grid": [16, 8], "membrane.G": 1.0, "time.dt": 0.001, "time.t_end": 0.01,
                  "time.integrator": "rk4", "output.every": 5})
    t, D = s.series("t"), s.series("D_xy")
    slope = (D[-1] - D[0]) / (t[-1] - t[0])
    np.testing.assert_allclose(slope, 0.5, rtol=0.01)


@pytest.mark.parametrize("forces, tol", [("energy", 0.04), ("seed", 0.065)])
def test_small_G_follows_linear_theory_16x8(forces, tol):
    """G = 0.0125 on 16x8 for kt <= 1. Measured max deviation: energy 3.3 %, seed 5.7 %, both near kt = 0.1 (an independent
    implementation of the seed's scheme was 5-7 % off). Volume drift below 1 % (seed) / 1e-12 (energy)."""
    integ, dt = ("euler", 0.002) if forces == "seed" else ("rk2", 0.005)
    s, _ = run(**{"capsule.grid": [16, 8], "membrane.G": 0.0125, "membrane.forces": forces, "time.dt": dt,
                  "time.t_end": 1.0, "time.integrator": integ, "output.every": 10})
    t, D, V = s.series("t"), s.series("D_xy"), s.series("volume")
    Dt = theory.D_theory(t, 0.0125)
    dev = np.abs(D[1:] / Dt[1:] - 1)
    assert dev.max() < tol, dev.max()
    assert abs(V[-1] - 1) < (1e-2 if forces == "seed" else 1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("grid", [[24, 12], [32, 16]])
def test_small_G_linear_theory_fine_grids(grid):
    """Issue 3: within 2 % of the linear theory for kt <= 3, and smooth (steady) to kt = 10."""
    s, _ = run(**{"capsule.grid": grid, "membrane.G": 0.0125, "time.t_end": 10.0, "time.dt": "auto",
                  "output.every": 20})
    t, D = s.series("t"), s.series("D_xy")
    Dt = theory.D_theory(t, 0.0125)
    sel = (t > 0) & (t <= 3)
    assert np.abs(D[sel] / Dt[sel] - 1).max() < 0.02
    late = t > 5
    assert D[late].max() - D[late].min() < 0.002
    # the roughness near the poles (no bending stiffness, compressive tensions) saturates well below the
    # 5e-2 stop: measured at most 1.34e-2 on 32x16 (7.6e-3 at kt = 10)
    assert s.series("sawtooth").max() < 2e-2


@pytest.mark.parametrize("name", list(stepper.INTEGRATORS))
def test_every_integrator_runs_at_its_order(name):
    """Errors of x(t = 0.16) against a run with dt/8 on 8x4, G = 0.1: observed order vs the tableau's."""
    tb = stepper.INTEGRATORS[name]
    finals = []
    for dt in (0.04, 0.02, 0.01, 0.005):
        s, _ = run(**{"capsule.grid": [8, 4], "membrane.G": 0.1, "time.dt": dt, "time.t_end": 0.16,
                      "time.integrator": name, "output.every": 1000})
        finals.append(s.state.x.numpy().astype(np.float64))
    e = [np.abs(f - finals[-1]).max() for f in finals[:-1]]
    order = stepper.observed_order(e[:2], [0.04, 0.02])[0]
    assert abs(order - tb.order) < 0.35, (name, e, order)


def test_smoothing_filter_removes_sawtooth_and_keeps_smooth_rings():
    m = make_model(**{"capsule.grid": [16, 8]})
    k = advect.build(wp.float64)
    X = m.X.copy()
    A = m.arrays
    ring = m.mesh.xi_plus >= 0
    saw = X.copy()
    j = np.arange(len(X))
    # a node-to-node pattern along every ring: alternate +-1e-2 in z
    saw[ring, 2] += 1e-2 * (-1.0) ** ((j[ring] - 1) % 16)
    out = wp.zeros(len(X), dtype=m.types.vec3)
    advect.launch_smooth_rings(k, wp.array(saw, dtype=m.types.vec3), A["xi_p"], A["xi_m"], out)
    smoothed_saw = out.numpy().copy()
    advect.launch_smooth_rings(k, wp.array(X, dtype=m.types.vec3), A["xi_p"], A["xi_m"], out)
    smoothed = out.numpy()
    np.testing.assert_allclose(smoothed_saw, smoothed, atol=1e-15)  # the node-to-node mode is removed exactly
    # a ring (circle) sampled at 16 points shrinks by (10 + 8 cos h - 2 cos 2h)/16 - 1 = O(h^4)
    h = 2 * np.pi / 16
    r0 = np.hypot(X[ring, 0], X[ring, 1])
    r1 = np.hypot(smoothed[ring, 0], smoothed[ring, 1])
    np.testing.assert_allclose(r1 / r0, (10 + 8 * np.cos(h) - 2 * np.cos(2 * h)) / 16, rtol=1e-13)
    np.testing.assert_allclose(smoothed[0], X[0])  # poles untouched


def test_seed_scheme_with_smoothing_shrinks_rings_as_predicted():
    """The five-point filter shrinks an N-node ring by (1 - cos 2 pi/N)^2 / 4 per application, so the
    seed's smoothing after every step costs volume (0.29 % per step on 16 x 8): measured against it."""
    s, r = run(**{"capsule.grid": [16, 8], "membrane.forces": "seed", "time.integrator": "euler",
                  "time.dt": 0.005, "time.t_end": 0.025, "numerics.smoothing": True, "output.every": 1,
                  "checks.volume": 0.5})
    V = s.series("volume")
    shrink = 1 - (1 - np.cos(2 * np.pi / 16)) ** 2 / 8
    per_step = V[-1] ** (1 / 5)
    assert shrink**2 * 0.99 < per_step < shrink ** 1.5  # rings only: between r^2 and r^1.5 of a sphere's volume
    s2, _ = run(**{"capsule.grid": [16, 8], "membrane.forces": "seed", "time.integrator": "euler",
                   "time.dt": 0.005, "time.t_end": 0.05, "numerics.smoothing": True, "numerics.smoothing_every": 5,
                   "output.every": 1})
    assert s2.series("volume")[-1] > V[-1]  # two applications instead of five


def test_two_capsules_run_and_keep_their_volumes():
    """Several capsules share one all-pairs sum; each keeps its own volume and the pair moves apart
    in the shear (one above, one below the centre plane). No cross-capsule near-field correction is
    applied: keep capsules a few element sizes apart."""
    from warpcapsule import scene as sc
    from warpcapsule import model as mdl

    s = sc.load(text="[[capsule]]\ngrid = [8, 4]\ncenter = [0.0, 1.5, 0.0]\n[[capsule]]\ngrid = [8, 4]\n"
                     "center = [0.0, -1.5, 0.0]\n[time]\ndt = 0.02\nintegrator = 'rk2'\nt_end = 0.4\n[output]\nevery = 5\n")
    m = mdl.Model.from_scene(s)
    sim_ = simulation.Simulation(m)
    r = sim_.run()
    assert r.ok
    np.testing.assert_allclose(r.final["volume"], 1.0, atol=1e-12)
    c = r.final["centroid"]
    assert c[0, 0] > 0.5 and c[1, 0] < -0.5  # advected by u = (y, 0, 0)


@pytest.mark.parametrize("keys", [
    {"capsule.mesh": "geodesic", "capsule.subdivisions": 2, "time.integrator": "rk2",
     "flow.schedule": [[0.0, 1.0], [0.155, -2.0]]},
    {"capsule.grid": [12, 6], "time.integrator": "rk4", "numerics.smoothing": True,
     "numerics.smoothing_every": 3},
], ids=["geodesic-schedule", "latlong-smoothing"])
def test_graph_replayed_steps_equal_eager_steps(keys, device, monkeypatch):
    """The CUDA-graph path of fixed steps (simulation.py _advance: the first step eager, the second captured,
    the rest replayed, whatever their size; the state's buffers swapped by reference around it), run on the
    CPU, where Warp captures graphs too: one graph, and the same positions as eager steps bit for bit, under a
    shear-rate schedule (a device parameter the graph reads) whose breakpoint at 0.155 makes a half step and
    steps that differ from 0.01 in the last bits, and with the five-point smoothing every third step (eager).
    On a GPU the same to 1e-13: there the volume constraint's atomic sums add in an order that varies."""
    replays, captures = [0], [0]
    real_launch, real_capture = wp.capture_launch, wp.ScopedCapture

    def counted(g, *a, **k):
        replays[0] += 1
        return real_launch(g, *a, **k)

    def counted_capture(*a, **k):
        captures[0] += 1
        return real_capture(*a, **k)

    monkeypatch.setattr(wp, "capture_launch", counted)
    monkeypatch.setattr(wp, "ScopedCapture", counted_capture)
    x = {}
    for graph in (False, True):
        m = make_model(device, **{"time.dt": 0.01, "time.t_end": 0.3, "time.check_dt": False,
                                  "numerics.threads": 1, "output.every": 10 ** 6, **keys})
        s = simulation.Simulation(m)
        assert s.graph_capable() and s._replay == wp.get_device(device).is_cuda  # GPU: replays; CPU: eager
        s._replay = graph
        assert s.run().ok
        x[graph] = s.state.x.numpy().copy()
    assert replays[0] >= 15 and captures[0] == 1
    if wp.get_device(device).is_cuda:
        np.testing.assert_allclose(x[True], x[False], rtol=0, atol=1e-13)
    else:  # the step size is a device parameter: the same bits
        np.testing.assert_array_equal(x[True], x[False])


@pytest.mark.parametrize("keys, capable", [
    ({}, True),
    ({"numerics.cuda_graph": False}, False),
    ({"membrane.bending": 0.01}, False),  # the stabilized bending step (the default with bending)
    ({"membrane.bending": 0.01, "numerics.bending_step": "explicit", "time.dt": 1e-4}, True),
    ({"flow.viscosity_ratio": 2.0}, False),
])
def test_which_runs_would_replay_graphs(keys, capable):
    """The decision a GPU run makes (Simulation.graph_capable), read on the CPU."""
    m = make_model(**{"capsule.mesh": "geodesic", "capsule.subdivisions": 2, "time.dt": 0.01, "time.check_dt": False,
                      **keys})
    assert simulation.Simulation(m).graph_capable() is capable
