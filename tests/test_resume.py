"""Checkpoints and resume (warpcapsule/state.py, simulation.py, output.py): a run stopped at kt = 1 (or
killed with SIGKILL) and resumed to kt = 2 writes the same /diagnostics and /frames, bit for bit on
the CPU in fp64 (cuda:0: within 1e-12), as one run to kt = 2."""

import json
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

from helpers import make_model
from warpcapsule import cli, output, simulation
from warpcapsule.errors import SceneError

TESTS = os.path.dirname(__file__)
BASE = {"capsule.grid": [8, 4], "membrane.G": 0.1, "output.interval": 0.5, "output.stresslet": True}
CASES = {
    "rk2": {"time.integrator": "rk2", "time.dt": 0.02},
    "rk23-auto": {"time.integrator": "rk23", "time.dt": "auto", "time.tol": 1e-6},
}


def run_to(path, t_end, device="cpu", **keys):
    m = make_model(device, **{**BASE, **keys, "time.t_end": t_end})
    return simulation.Simulation(m, path=path).run()


def datasets(path):
    """Every dataset of /diagnostics and /frames (complete frames only)."""
    out = {}
    with h5py.File(path, "r") as f:
        n = int(f.attrs["complete_frames"])
        for g in ("diagnostics", "frames"):
            for k, ds in f[g].items():
                out[f"{g}/{k}"] = ds[:n] if ds.dims[0].label == "frame" else ds[...]
    return out


def assert_same(a, b, atol=0.0):
    assert sorted(a) == sorted(b)
    for k in a:
        assert a[k].shape == b[k].shape, k
        if atol == 0.0:
            assert np.array_equal(a[k], b[k]), (k, np.abs(a[k] - b[k]).max())
        else:
            np.testing.assert_allclose(a[k], b[k], rtol=0, atol=atol, err_msg=k)


@pytest.fixture(scope="module")
def references(tmp_path_factory):
    """One uninterrupted run to kt = 2 per case (CPU, fp64)."""
    d = tmp_path_factory.mktemp("ref")
    out = {}
    for name, keys in CASES.items():
        p = d / f"{name}.h5"
        assert run_to(p, 2.0, **keys).ok
        out[name] = p
    return out


@pytest.mark.parametrize("case", list(CASES))
def test_resumed_run_is_bit_identical(tmp_path, references, case):
    p = tmp_path / "r.h5"
    assert run_to(p, 1.0, **CASES[case]).ok
    s = simulation.Simulation.resume(p, t_end=2.0)
    assert s.state.t == 1.0 and s.state.step > 0
    r = s.run()
    assert r.ok and r.t == 2.0
    assert_same(datasets(p), datasets(references[case]))
    run = output.read_run(p)
    assert run.status == "completed" and run.scene.time.t_end == 2.0
    assert [(e["from_t"], e["t_end"], e["status_before"]) for e in run.resumes] == [(1.0, 2.0, "completed")]
    np.testing.assert_allclose(run.frames_t, [0.0, 0.5, 1.0, 1.5, 2.0])


KILLED = """
import os, signal, sys
sys.path.insert(0, {tests!r})
from helpers import make_model
from warpcapsule import simulation

class KilledAfter(simulation.Simulation):
    def _accepted(self, h, t_new):
        out = super()._accepted(h, t_new)
        if len(self.history["t"]) >= 2 and self.state.step == {kill_step}:
            os.kill(os.getpid(), signal.SIGKILL)  # between frames: steps since the last one are lost
        return out

m = make_model(**{keys!r})
KilledAfter(m, path={path!r}).run()
"""


@pytest.mark.parametrize("case", list(CASES))
def test_resume_after_sigkill_is_bit_identical(tmp_path, references, case):
    """kill -9 after the second frame, some steps past it; the resumed run cuts those steps and
    repeats them exactly."""
    with h5py.File(references[case], "r") as f:
        frame_steps = f["diagnostics/step"][...]
    kill_step = int(frame_steps[1] + (frame_steps[2] - frame_steps[1]) // 2)
    p = tmp_path / "k.h5"
    keys = {**BASE, **CASES[case], "time.t_end": 2.0}
    code = KILLED.format(tests=TESTS, keys=keys, path=str(p), kill_step=kill_step)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == -9, r.stderr
    with h5py.File(p, "r") as f:
        assert f.attrs["status"] == "running" and int(f.attrs["complete_frames"]) == 2
    s = simulation.Simulation.resume(p)
    assert s.state.step == frame_steps[1]
    assert s.run().ok
    assert_same(datasets(p), datasets(references[case]))


@pytest.mark.gpu
def test_resume_on_cuda_agrees(tmp_path):
    """cuda:0, fixed rk2 steps (CUDA graphs): a resumed run against one run, within 1e-12."""
    ref, p = tmp_path / "ref.h5", tmp_path / "r.h5"
    assert run_to(ref, 2.0, "cuda:0", **CASES["rk2"]).ok
    assert run_to(p, 1.0, "cuda:0", **CASES["rk2"]).ok
    assert simulation.Simulation.resume(p, t_end=2.0).run().ok
    a, b = datasets(p), datasets(ref)
    assert_same({k: v for k, v in a.items() if v.dtype.kind == "f"},
                {k: v for k, v in b.items() if v.dtype.kind == "f"}, atol=1e-12)


def test_stopped_run_resumes_from_its_last_frame(tmp_path):
    """A run stopped by a health check resumes from its last good frame (and, unchanged, stops again
    at the same step for the same reason)."""
    keys = {"capsule.grid": [16, 8], "membrane.G": 0.0025, "time.integrator": "rk2", "time.dt": 0.004, "time.check_dt": False,
            "time.t_end": 0.2, "output.every": 5}
    p = tmp_path / "s.h5"
    r1 = simulation.Simulation(make_model(**keys), path=p).run()
    assert r1.status == "stopped"
    r2 = simulation.Simulation.resume(p).run()
    assert r2.status == "stopped" and r2.reason == r1.reason and r2.steps == r1.steps
    assert output.read_run(p).resumes[0]["status_before"] == "stopped"


def test_resume_refuses_what_it_cannot_do(tmp_path):
    p = tmp_path / "c.h5"
    assert run_to(p, 0.5, **CASES["rk2"]).ok
    with pytest.raises(SceneError, match="--t-end 0.5: the run is completed at kt = 0.5"):
        simulation.Simulation.resume(p)
    with pytest.raises(SceneError, match="--t-end 0.25"):
        simulation.Simulation.resume(p, t_end=0.25)
    (tmp_path / "text.h5").write_text("not hdf5")
    with pytest.raises(SceneError, match="is not a readable HDF5 file"):
        simulation.Simulation.resume(tmp_path / "text.h5")
    with h5py.File(tmp_path / "empty.h5", "w"):
        pass
    with pytest.raises(SceneError, match="not a warpcapsule run file"):
        simulation.Simulation.resume(tmp_path / "empty.h5")
    m = make_model(**BASE)
    output.H5Writer.create(tmp_path / "noframe.h5", m).close("running")  # killed before its first frame
    with pytest.raises(SceneError, match="no complete checkpoint"):
        simulation.Simulation.resume(tmp_path / "noframe.h5")
    before = json.loads(h5py.File(p, "r").attrs["resumes"])
    assert before == []  # refusals touch nothing


def test_cli_resume_extends_a_run(tmp_path, capsys):
    p = tmp_path / "o.h5"
    assert cli.main(["run", "--set", "time.t_end=0.2", "--set", "capsule.grid=[8, 4]", "-q", "-o", str(p)]) == 0
    assert cli.main(["resume", str(p), "--t-end", "0.4", "-q"]) == 0
    out = capsys.readouterr().out
    assert "from step" in out and "completed" in out
    run = output.read_run(p)
    assert run.t[-1] == pytest.approx(0.4) and len(run.resumes) == 1
    assert cli.main(["resume", str(p), "-q"]) == 2  # nothing left to do: says so, exit 2
    assert "give a later --t-end" in capsys.readouterr().err


@pytest.mark.parametrize("written", [1, 4])
def test_a_geodesic_run_resumes_with_the_trace_it_was_written_with(tmp_path, written):
    """A file records its geodesic trace's resampling (attribute trace_resample). Resumed, the run keeps that
    trace, so /frames/trace_* keep their shape (a different one failed on the first new frame and left the
    file 'failed') and D_xy its definition. A file without the attribute (written before it: with 1 point per
    meridian, or with 4 by the commit that made the trace finer) has it read off its stored trace's length;
    a new run takes mesh.TRACE_RESAMPLE."""
    from warpcapsule import mesh as msh

    keys = {"capsule.mesh": "geodesic", "capsule.subdivisions": 1, "membrane.G": 0.1, "output.interval": 0.1,
            "output.fields": True, "time.integrator": "rk2", "time.dt": 0.02}
    old = tmp_path / "old.h5"
    m = make_model("cpu", **{**keys, "time.t_end": 0.2})
    m.mesh.trace_resample = written
    simulation.Simulation(m, path=old).run()
    with h5py.File(old, "r+") as f:
        assert int(f.attrs["trace_resample"]) == written
        del f.attrs["trace_resample"]  # as a file from before the attribute
        n_old = f["frames"]["trace_xy"].shape[1]
    sim = simulation.Simulation.resume(old, t_end=0.4)
    assert sim.model.mesh.trace_resample == written
    assert sim.run().status == "completed"
    with h5py.File(old, "r") as f:
        assert f.attrs["status"] == "completed" and f["frames"]["trace_xy"].shape[1] == n_old
    new = tmp_path / "new.h5"
    simulation.Simulation(make_model("cpu", **{**keys, "time.t_end": 0.2}), path=new).run()
    with h5py.File(new, "r") as f:
        assert int(f.attrs["trace_resample"]) == msh.TRACE_RESAMPLE
        assert f["frames"]["trace_xy"].shape[1] == msh.TRACE_RESAMPLE * n_old // written


def test_a_file_without_a_later_diagnostic_resumes_with_its_rows_aligned(tmp_path, references):
    """A file written before a diagnostic existed (here /diagnostics/theta_2, deleted from a run to kt = 1)
    resumes to kt = 2: the new dataset gets NaN for the frames before the resume and the values of the
    uninterrupted run after it, so every row still belongs to the frame of the same row of t; every other
    dataset is bit-identical to the uninterrupted run's."""
    p = tmp_path / "old.h5"
    assert run_to(p, 1.0, **CASES["rk2"]).ok
    with h5py.File(p, "r+") as f:
        n = int(f.attrs["complete_frames"])
        del f["diagnostics"]["theta_2"]
    assert simulation.Simulation.resume(p, t_end=2.0).run().ok
    a, b = datasets(p), datasets(references["rk2"])
    th, ref = a.pop("diagnostics/theta_2"), b.pop("diagnostics/theta_2")
    assert th.shape == ref.shape == (len(a["diagnostics/t"]), 1)
    assert np.isnan(th[:n]).all() and np.array_equal(th[n:], ref[n:])
    assert_same(a, b)
    # the report's late means and a sweep's theta2_inf leave the NaN rows out (the window reaches before kt 1)
    from warpcapsule import report, sweep

    report.write_report(p, tmp_path / "rep")
    row = next(ln for ln in (tmp_path / "rep" / "summary.md").read_text().splitlines() if ln.startswith("| theta_2"))
    assert "nan" not in row, row
    got = sweep.summarise(p, ["theta2_inf"], 2.0)["theta2_inf"]
    np.testing.assert_allclose(got, np.mean(ref[n:]) / np.pi, rtol=1e-12)
