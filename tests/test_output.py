"""HDF5 output: layout, attributes, flushing, and a stopped run keeps every good frame."""

import h5py
import pytest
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


def _sidecar_grids(xdmf_path):
    import xml.etree.ElementTree as ET

    root = ET.parse(xdmf_path).getroot()
    return root.findall("./Domain/Grid/Grid")


def test_run_writes_an_xdmf_sidecar_that_reads_back_as_the_run(tmp_path, capsys):
    """RUN.xdmf beside RUN.h5: one grid per complete frame at its kt, the positions a hyperslab of
    /frames/x, the triangles /mesh/cells, and each per-node field (vectors whole, two-column fields
    split, the velocity from /checkpoint/u, the capsule index), every one resolving to the run's own
    data when read as an XDMF reader reads it (warpcapsule.xdmf.resolve: h5py on the named hyperslab)."""
    from pathlib import Path

    from warpcapsule import cli, xdmf

    out = tmp_path / "r.h5"
    assert cli.main(["run", "--set", "time.t_end=0.1", "--set", "capsule.grid=[8, 4]", "--set", "output.every=2",
                     "--set", "output.fields=true", "-q", "-o", str(out)]) == 0
    capsys.readouterr()
    side = tmp_path / "r.xdmf"
    grids = _sidecar_grids(side)
    with h5py.File(out, "r") as f:
        n = int(f.attrs["complete_frames"])
        assert len(grids) == n >= 3
        for k, g in enumerate(grids):
            assert float(g.find("Time").get("Value")) == f["frames/t"][k]
            np.testing.assert_array_equal(xdmf.resolve(g.find("Geometry/DataItem"), Path(tmp_path)), f["frames/x"][k])
            np.testing.assert_array_equal(xdmf.resolve(g.find("Topology/DataItem"), Path(tmp_path)), f["mesh/cells"][...])
            attrs = {a.get("Name"): xdmf.resolve(a.find("DataItem"), Path(tmp_path)) for a in g.findall("Attribute")}
            assert {"T_max", "T_min", "T_max_dir", "stretch_1", "stretch_2", "thickness", "velocity", "capsule"} <= set(attrs)
            np.testing.assert_array_equal(attrs["T_max"], f["frames/T_max"][k])
            np.testing.assert_array_equal(attrs["stretch_2"], f["frames/stretch"][k, :, 1])
            np.testing.assert_array_equal(attrs["velocity"], f["checkpoint/u"][k])
            assert attrs["T_max_dir"].shape == (f["frames/x"].shape[1], 3)
            assert all(v.shape[0] == f["frames/x"].shape[1] for v in attrs.values())


def test_the_sidecar_is_left_out_or_left_alone_when_it_should_be(tmp_path, capsys):
    """output.xdmf = false writes none; output.frames = false has nothing to point at; a file of that
    name that warpcapsule did not write is never replaced; a stopped run's sidecar has its good frames."""
    from warpcapsule import cli

    base = ["run", "--set", "time.t_end=0.04", "--set", "capsule.grid=[8, 4]", "--set", "output.every=1", "-q"]
    assert cli.main([*base, "--set", "output.xdmf=false", "-o", str(tmp_path / "a.h5")]) == 0
    assert cli.main([*base, "--set", "output.frames=false", "-o", str(tmp_path / "b.h5")]) == 0
    (tmp_path / "c.xdmf").write_text("mine\n")
    assert cli.main([*base, "-o", str(tmp_path / "c.h5")]) == 0
    assert not (tmp_path / "a.xdmf").exists() and not (tmp_path / "b.xdmf").exists()
    assert (tmp_path / "c.xdmf").read_text() == "mine\n"
    rc = cli.main(["run", "--set", "membrane.G=0.0025", "--set", "time.integrator=rk2", "--set", "time.dt=0.004",
                   "--set", "time.check_dt=false", "--set", "time.t_end=0.2", "-q", "-o", str(tmp_path / "s.h5")])
    assert rc == 3
    capsys.readouterr()
    with h5py.File(tmp_path / "s.h5", "r") as f:
        assert f.attrs["status"] == "stopped"
        assert len(_sidecar_grids(tmp_path / "s.xdmf")) == int(f.attrs["complete_frames"]) >= 1


def test_the_sidecar_opens_in_vtk(tmp_path, capsys):
    """VTK's XDMF reader (ParaView's "XDMF Reader") gives each frame's positions and fields (skipped
    without the vtk wheel, which warpcapsule does not need)."""
    vtk_np = pytest.importorskip("vtkmodules.util.numpy_support")
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as S
    from vtkmodules.vtkIOXdmf2 import vtkXdmfReader

    from warpcapsule import cli

    out = tmp_path / "r.h5"
    assert cli.main(["run", "--set", "time.t_end=0.05", "--set", "capsule.grid=[8, 4]", "--set", "output.every=2",
                     "--set", "output.fields=true", "-q", "-o", str(out)]) == 0
    capsys.readouterr()
    r = vtkXdmfReader()
    r.SetFileName(str(tmp_path / "r.xdmf"))
    r.UpdateInformation()
    ts = r.GetOutputInformation(0).Get(S.TIME_STEPS())
    with h5py.File(out, "r") as f:
        np.testing.assert_allclose(ts, f["frames/t"][...], rtol=0, atol=1e-15)
        r.UpdateTimeStep(ts[-1])
        g = r.GetOutputDataObject(0)
        np.testing.assert_allclose(vtk_np.vtk_to_numpy(g.GetPoints().GetData()), f["frames/x"][-1], atol=1e-12)
        np.testing.assert_allclose(vtk_np.vtk_to_numpy(g.GetPointData().GetArray("T_max")), f["frames/T_max"][-1])


def test_the_sidecar_of_a_long_run_a_resume_and_a_pair(tmp_path, capsys):
    """Past 64 frames (rewritten every 16th, and at the end), after a resume (frames cut back, then
    appended), and for two capsules (each node's capsule index): the sidecar has every complete
    frame and points at the right data."""
    from pathlib import Path

    from warpcapsule import cli, xdmf

    out = tmp_path / "long.h5"
    fixed = ["--set", "time.dt=0.002", "--set", "time.integrator=rk2", "--set", "capsule.grid=[8, 4]",
             "--set", "output.every=1", "-q"]
    assert cli.main(["run", *fixed, "--set", "time.t_end=0.15", "-o", str(out)]) == 0
    assert len(_sidecar_grids(tmp_path / "long.xdmf")) == 76
    assert cli.main(["resume", str(out), "--t-end", "0.17", "-q"]) == 0
    grids = _sidecar_grids(tmp_path / "long.xdmf")
    with h5py.File(out, "r") as f:
        assert len(grids) == int(f.attrs["complete_frames"]) == 86
        np.testing.assert_array_equal(xdmf.resolve(grids[-1].find("Geometry/DataItem"), Path(tmp_path)), f["frames/x"][-1])
    pair = tmp_path / "pair.h5"
    assert cli.main(["run", "pair", "--set", "time.t_end=0.05", "--set", "capsule.0.grid=[8, 4]",
                     "--set", "capsule.1.grid=[8, 4]", "-q", "-o", str(pair)]) == 0
    capsys.readouterr()
    g = _sidecar_grids(tmp_path / "pair.xdmf")[-1]
    cap = next(a for a in g.findall("Attribute") if a.get("Name") == "capsule")
    with h5py.File(pair, "r") as f:
        np.testing.assert_array_equal(xdmf.resolve(cap.find("DataItem"), Path(tmp_path)), f["mesh/node_capsule"][...])
        assert set(f["mesh/node_capsule"][...]) == {0, 1}
