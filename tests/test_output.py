"""HDF5 output: layout, attributes, flushing, and a stopped run keeps every good frame."""

import h5py
import numpy as np

from helpers import make_model
from warpcapsule import output, simulation


def test_output_layout_and_reader(tmp_path):
    m = make_model(**{"capsule.grid": [8, 4], "time.dt": 0.02, "time.t_end": 0.2, "output.every": 2})
    p = tmp_path / "run.h5"
    r = simulation.Simulation(m, path=p).run()
    assert r.ok
    with h5py.File(p, "r") as f:
        for k in ("t", "D_xy", "theta", "volume", "area", "umax"):
            assert k in f["diagnostics"], k
        assert f["frames/x"].shape == (6, m.n_nodes, 3)
        assert f.attrs["status"] == "completed"
        for k in ("scene", "warpcapsule_version", "warp_version", "device", "precision", "wall_time"):
            assert k in f.attrs, k
    run = output.read_run(p)
    assert run.D_xy.shape == (6,) and run.status == "completed"
    assert run.scene.membrane.G == m.scene.membrane.G
    np.testing.assert_allclose(run.t, [0, 0.04, 0.08, 0.12, 0.16, 0.2], atol=1e-12)
    np.testing.assert_allclose(run.frame("x", 0), m.host["X"])


def test_stopped_run_keeps_good_frames(tmp_path):
    """Inject a NaN at step 7: the run stops with the reason, the step and the time; frames before stay."""
    m = make_model(**{"capsule.grid": [8, 4], "time.dt": 0.01, "time.t_end": 1.0, "output.every": 2})

    def poison(sim, x):
        if sim.step_count == 7:
            x = x.copy()
            x[3, 0] = np.nan
        simulation.check_finite(sim, x)

    p = tmp_path / "stopped.h5"
    r = simulation.Simulation(m, path=p, checks=[poison]).run()
    assert r.status == "stopped" and "non-finite" in r.reason and "step 7" in r.reason
    run = output.read_run(p)
    assert run.status == "stopped" and "non-finite" in run.attrs["reason"]
    assert len(run.t) == 4  # frames at steps 0, 2, 4, 6
    assert np.isfinite(run.frame("x")).all()


KILLED_RUN = """
import os, signal, sys
sys.path.insert(0, {tests!r})
from helpers import make_model
from warpcapsule import simulation
m = make_model(**{{"capsule.grid": [8, 4], "time.dt": 0.01, "time.t_end": 1.0, "output.every": 1}})
def die(sim, x):
    if sim.step_count == 5:
        os.kill(os.getpid(), signal.SIGKILL)
simulation.Simulation(m, path={path!r}, checks=[simulation.check_finite, die]).run()
"""


def test_killed_run_keeps_flushed_frames(tmp_path):
    """A run killed outright (SIGKILL, no clean-up) leaves a readable file with every frame written."""
    import os
    import subprocess
    import sys

    p = tmp_path / "killed.h5"
    code = KILLED_RUN.format(tests=os.path.dirname(__file__), path=str(p))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode != 0
    run = output.read_run(p)
    assert run.status == "running"  # never closed
    assert len(run.t) == 5  # frames at steps 0..4
    assert np.isfinite(run.frame("x")).all()
