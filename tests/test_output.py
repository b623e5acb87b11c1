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
    np.testing.assert_allclose(run.frame("x", 0), m.X)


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


def test_every_dataset_is_described_and_scaled(tmp_path):
    """Every dataset of a run with every output on (two capsules: the per-capsule names too) has units,
    a description and a dimension scale on each axis; the file states its format version."""
    from warpcapsule import layout
    from warpcapsule import scene as sc
    from warpcapsule import model as mdl

    text = ("[[capsule]]\ngrid = [8, 4]\ncenter = [0.0, 1.6, 0.0]\n[[capsule]]\ngrid = [8, 4]\n"
            "center = [0.0, -1.6, 0.0]\n[time]\ndt = 0.02\nintegrator = 'rk2'\nt_end = 0.06\n[output]\nevery = 1\n"
            "fields = true\nstresslet = true\ntank_treading = true\n")
    m = mdl.Model.from_scene(sc.load(text=text))
    p = tmp_path / "all.h5"
    assert simulation.Simulation(m, path=p).run().ok
    seen = []
    with h5py.File(p, "r") as f:
        assert f.attrs["format_version"] == layout.FORMAT_VERSION
        assert f.attrs["status"] in layout.STATUSES

        def visit(name, obj):
            if not isinstance(obj, h5py.Dataset):
                return
            seen.append(name)
            assert obj.attrs["units"] and obj.attrs["description"], name
            for i, dim in enumerate(obj.dims):
                assert obj.is_scale or len(dim) == 1, (name, i)  # one scale per axis
                if not obj.is_scale:
                    assert len(dim[0]) == obj.shape[i], (name, i)

        f.visititems(visit)
        assert f["frames/x"] == f["checkpoint/x"]  # one dataset, two names
        # the viewer's cells cover each surface once: their area is the quadrature triangles' weighted area
        X, cells, tris, w = (f[f"mesh/{k}"][...] for k in ("X", "cells", "triangles", "tri_weight"))
        from warpcapsule.reference import triangle_areas

        np.testing.assert_allclose(triangle_areas(X, cells).sum(), (w * triangle_areas(X, tris)).sum(), rtol=1e-12)
        assert cells.shape[0] == 2 * (2 * 16 + 16)  # per 8x4 capsule: 16 quadrilaterals split in two, 16 pole triangles
    for name in ("frames/trace_T1_1", "frames/marker_angle_0", "diagnostics/Sxy", "checkpoint/u", "mesh/meridians_1"):
        assert name in seen, name


def test_adaptive_run_writes_every_frame_of_its_interval(tmp_path):
    """dt = "auto" with its cap at the frame interval: a step that ends within round-off of a frame
    time lands on it (before the fix, 6 * 0.05 = 0.30000000000000004 was missed by a step ending at 0.3,
    and frames 0.3-0.6 of such a run were silently absent)."""
    from warpcapsule import scene as sc
    from warpcapsule import simulation
    from warpcapsule.model import Model
    from warpcapsule.output import read_run

    scene = sc.from_dict({"capsule": {"mesh": "geodesic", "subdivisions": 1}, "membrane": {"law": "neo-hookean", "G": 0.1},
                          "time": {"dt": "auto", "integrator": "rk23", "t_end": 1.0, "dt_max": 0.05},
                          "output": {"interval": 0.05}})
    simulation.Simulation(Model.from_scene(scene), path=tmp_path / "a.h5").run()
    t = read_run(tmp_path / "a.h5").t
    np.testing.assert_allclose(t, 0.05 * np.arange(21), atol=1e-12)
