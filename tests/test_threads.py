"""numerics.threads: the target-parallel launches split over CPU threads give the bits of one thread
(the far field, the near-field entries, a whole run), and the key is validated."""

import numpy as np
import pytest
import warp as wp

from warpcapsule import model as mdl
from warpcapsule import scene as sc
from warpcapsule import simulation, threads


def velocity(scene, n_threads=None, precision="fp64", device="cpu", noise=0.05, seed=1):
    """The velocity of a randomly perturbed rest shape (one evaluation)."""
    m = mdl.Model.from_scene(scene, threads=n_threads, precision=precision, device=device)
    v = m.velocity()
    rng = np.random.default_rng(seed)
    x = m.vectors(m.X * (1 + noise * rng.standard_normal((m.n_nodes, 1))))
    u = m.zeros(m.types.vec3, m.n_nodes)
    m.flow.set_time(0.0)
    v(x, u)
    return m, u.numpy()


@pytest.mark.parametrize("n_threads", [2, 3, 7])
def test_split_launches_give_the_bits_of_one_thread(n_threads):
    scene = sc.from_dict({"capsule": {"grid": [12, 6]}, "membrane": {"G": 0.1}})
    m1, u1 = velocity(scene, 1)
    mt, ut = velocity(scene, n_threads)
    assert m1.pool is None and mt.pool is not None and mt.pool.n == n_threads
    np.testing.assert_array_equal(ut, u1)  # the same bits, not only close


def test_a_run_on_two_threads_is_the_run_on_one():
    base = {"capsule": {"grid": [10, 5]}, "time": {"t_end": 0.3}, "output": {"frames": False}}
    runs = []
    for n in (1, 2):
        scene = sc.from_dict({**base, "numerics": {"threads": n}})
        s = simulation.Simulation(mdl.Model.from_scene(scene))
        s.run()
        runs.append((s.series("t"), s.series("D_xy"), s.series("theta")))
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)


def test_threads_key_and_pools():
    with pytest.raises(sc.SceneError, match="numerics.threads = -1"):
        sc.from_dict({"numerics": {"threads": -1}})
    assert threads.resolve(0) == threads.available_cores() >= 1
    assert threads.pool_for(1, wp.get_device("cpu")) is None
    assert threads.pool_for(4, wp.get_device("cpu")) is threads.pool_for(4, wp.get_device("cpu"))


def test_mixed_precision_far_field_is_close_to_fp64_and_closer_than_fp32(device):
    """--precision mixed: the far field's pairs in fp32, summed in fp64, the rest fp64. Its velocity
    is within 2e-6 (relative to max |u|) of fp64 on a perturbed sphere and within fp32's error; a short
    run's D_xy series within 1e-7 of fp64's (fp32's: about 1e-6), so it is no silent fp32."""
    scene = sc.from_dict({"capsule": {"grid": [16, 8]}})
    # direct on the CPU, tiled on a GPU
    res = {p: velocity(scene, precision=p, device=device, noise=0.1, seed=0)[1].astype(np.float64)
           for p in ("fp64", "mixed", "fp32")}
    scale = np.abs(res["fp64"]).max()
    e_mixed = np.abs(res["mixed"] - res["fp64"]).max() / scale
    e_fp32 = np.abs(res["fp32"] - res["fp64"]).max() / scale
    assert 0 < e_mixed < 2e-6 and e_mixed < e_fp32
    runs = {}
    for prec in ("fp64", "mixed"):
        s = simulation.Simulation(mdl.Model.from_scene(sc.from_dict(
            {"capsule": {"grid": [12, 6]}, "time": {"t_end": 0.5, "dt": 0.01, "integrator": "rk2"},
             "output": {"frames": False, "every": 5}}), precision=prec, device=device))
        s.run()
        runs[prec] = s.series("D_xy")
    d = np.abs(runs["mixed"] - runs["fp64"]).max()
    assert 0 < d < 1e-7


def test_the_periodic_real_space_on_threads_gives_the_bits_of_one():
    """The Ewald sum's real-space launch split over threads: the same bits as one launch."""
    pytest.importorskip("finufft")
    from warpcapsule.ewald import Ewald

    rng = np.random.default_rng(3)
    n = 600
    xs = rng.uniform(0, 5, (n, 3))
    q = rng.standard_normal((n, 3))
    q -= q.mean(axis=0)
    out = []
    for pool in (None, threads.pool_for(3, wp.get_device("cpu"))):
        ew = Ewald("cpu", wp.float64, n, n, (5.0, 5.0, 5.0), tol=1e-6, pool=pool)
        x = wp.array(xs, dtype=wp.vec3d)
        u = wp.zeros(n, dtype=wp.vec3d)
        ew.real_space(x, x, wp.array(q, dtype=wp.vec3d), u)
        out.append((u.numpy(), ew.count.numpy()))
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])


def test_the_spectral_fourier_part_on_threads_gives_the_bits_of_one():
    """The spectral Ewald sum (spread by grid slabs, FFT, gather by target blocks) on 3 threads: the
    same bits as on one."""
    from warpcapsule.ewald import Ewald

    rng = np.random.default_rng(4)
    n = 400
    xs = rng.uniform(0, 5, (n, 3))
    q = rng.standard_normal((n, 3))
    q -= q.mean(axis=0)
    out = []
    for pool in (None, threads.pool_for(3, wp.get_device("cpu"))):
        ew = Ewald("cpu", wp.float64, n, n, (5.0, 4.0, 4.5), tol=1e-6, pool=pool, fourier="spectral", strain=0.3)
        x = wp.array(xs, dtype=wp.vec3d)
        u = wp.zeros(n, dtype=wp.vec3d)
        ew.evaluate(x, x, wp.array(q, dtype=wp.vec3d), u)
        out.append(u.numpy())
    np.testing.assert_array_equal(out[0], out[1])
