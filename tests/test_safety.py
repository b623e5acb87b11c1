"""Never lose or mislabel a run: no clobbering, honest statuses, every bad input refused by name before
any work (exit 2, nothing written), and files that survive SIGINT and SIGKILL at any step."""

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from helpers import make_model
from warpcapsule import cli, mesh, output, simulation

TESTS = os.path.dirname(__file__)
QUICK = ["--set", "capsule.grid=[8, 4]", "--set", "time.t_end=0.1", "-q"]


def digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def as_file_owner(monkeypatch):
    """For root (CI containers, this VM): os.access grants root every write, so answer as for the file's
    owner, from the mode bits, to reach the read-only refusals; for other users os.access is left alone."""
    if os.geteuid() != 0:
        return
    real = os.access

    def access(path, mode):
        bits = os.stat(path).st_mode
        if mode & os.W_OK and not bits & 0o200 or mode & os.X_OK and not bits & 0o100:
            return False
        return real(path, mode)

    monkeypatch.setattr(os, "access", access)


def refused(args, capsys, *needles):
    rc = cli.main(args)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.startswith("error: ") and "Traceback" not in err, err
    for n in needles:
        assert n in err, err
    return err


# -- the output file ------------------------------------------------------------------------------

def test_existing_outputs_are_never_clobbered(tmp_path, capsys, monkeypatch):
    run_file = tmp_path / "run.h5"
    assert cli.main(["run", *QUICK, "-o", str(run_file)]) == 0
    text = tmp_path / "notes.txt"
    text.write_text("keep me")
    ro = tmp_path / "ro.h5"
    ro.write_bytes(run_file.read_bytes())
    ro.chmod(0o444)
    scene = tmp_path / "scene.toml"
    scene.write_text("[capsule]\ngrid = [8, 4]\n[time]\nt_end = 0.1\n")
    before = {p: digest(p) for p in (run_file, text, ro, scene)}
    for target in (run_file, text, ro):
        refused(["run", *QUICK, "-o", str(target)], capsys, "-o", "exists", "--overwrite")
    refused(["run", str(scene), "-q", "-o", str(scene), "--overwrite"], capsys, "is the scene file")
    as_file_owner(monkeypatch)
    refused(["run", *QUICK, "-o", str(ro), "--overwrite"], capsys, "read-only")
    monkeypatch.undo()
    assert {p: digest(p) for p in before} == before
    assert cli.main(["run", *QUICK, "-o", str(run_file), "--overwrite"]) == 0  # asked for: replaced


@pytest.mark.parametrize("target, needle", [
    ("{tmp}/newdir/", "is a folder"), ("{tmp}", "is a folder"), (".", "is a folder"), ("", "empty"),
    ("{tmp}/missing/out.h5", "does not exist"), ("{tmp}/" + "x" * 300 + ".h5", "bytes"),
])
def test_bad_output_paths_are_refused_before_any_work(tmp_path, capsys, target, needle):
    listing = sorted(tmp_path.iterdir())
    refused(["run", *QUICK, "-o", target.format(tmp=tmp_path)], capsys, "-o", needle)
    assert sorted(tmp_path.iterdir()) == listing


def test_read_only_folder_and_full_device(tmp_path, capsys, monkeypatch):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    as_file_owner(monkeypatch)
    refused(["run", *QUICK, "-o", str(ro / "o.h5")], capsys, "not writable")
    monkeypatch.undo()
    import shutil

    monkeypatch.setattr(shutil, "disk_usage", lambda p: shutil._ntuple_diskusage(10 << 20, 10 << 20, 1000))
    refused(["run", *QUICK, "-o", str(tmp_path / "o.h5")], capsys, "MB free")
    assert not (tmp_path / "o.h5").exists()


SLOW_RUN = ["--set", "capsule.grid=[12, 6]", "--set", "time.t_end=3.0", "--set", "time.dt=0.01",
            "--set", "time.integrator=rk2", "--set", "output.every=5", "-q"]


def _start(args, env=None):
    return subprocess.Popen([sys.executable, "-m", "warpcapsule.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def _wait_frames(p: Path, proc, n: int, timeout: float = 120.0):
    t0 = time.time()
    while time.time() - t0 < timeout:
        assert proc.poll() is None, proc.communicate()
        if p.exists() and output.is_locked(p):
            try:  # reading behind the writer's back can catch it mid-write: try again
                with h5py.File(p, "r", locking=False) as f:
                    if int(f.attrs.get("complete_frames", 0)) >= n:
                        return
            except OSError:
                pass
        time.sleep(0.05)
    raise AssertionError("the run wrote no frames in time")


def test_a_second_writer_is_refused_and_the_first_run_is_intact(tmp_path, capsys):
    p = tmp_path / "shared.h5"
    first = _start(["run", *SLOW_RUN, "-o", str(p)])
    try:
        _wait_frames(p, first, 2)
        refused(["run", *QUICK, "-o", str(p)], capsys, "exists")
        refused(["run", *QUICK, "-o", str(p), "--overwrite"], capsys, "open for writing by another run")
        refused(["resume", str(p), "--t-end", "5"], capsys)
    finally:
        out, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    run = output.read_run(p)
    assert run.status == "completed" and run.t[-1] == pytest.approx(3.0) and len(run.t) == 61


def test_sigint_is_an_interrupted_run_that_resumes(tmp_path):
    p = tmp_path / "int.h5"
    proc = _start(["run", *SLOW_RUN, "-o", str(p)])
    _wait_frames(p, proc, 3)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted at step" in err and "warpcapsule resume" in err and "Traceback" not in err
    run = output.read_run(p)
    assert run.status == "interrupted" and "interrupted (SIGINT) at step" in run.attrs["reason"]
    assert run.attrs["stop_time"] < 3.0 and len(run.diagnostics["dt"]) == run.attrs["steps"]
    assert cli.main(["resume", str(p), "-q"]) == 0
    assert output.read_run(p).status == "completed"


def test_a_crash_is_a_failed_run_with_its_reason(tmp_path):
    def boom(sim, x, u):
        if sim.state.step >= 4:
            raise RuntimeError("a bug in an analysis")

    p = tmp_path / "f.h5"
    m = make_model(**{"capsule.grid": [8, 4], "time.dt": 0.02, "time.integrator": "rk2", "output.every": 2})
    with pytest.raises(RuntimeError):
        simulation.Simulation(m, path=p, frame_callbacks=[boom]).run()
    run = output.read_run(p)
    assert run.status == "failed" and "RuntimeError: a bug in an analysis at step 4" in run.attrs["reason"]
    assert len(run.t) == 2  # the frames before the crash


def test_checks_run_at_every_frame_and_the_last_step(capsys, tmp_path):
    """checks.every = 100 no longer lets a folding run finish: a check runs at every frame (and at the
    last step) whatever checks.every says."""
    rc = cli.main(["run", "--set", "membrane.G=0.0025", "--set", "time.integrator=rk2", "--set", "time.dt=0.004",
                   "--set", "time.check_dt=false",
                   "--set", "time.t_end=0.2", "--set", "checks.every=100", "-q", "-o", str(tmp_path / "c.h5")])
    assert rc == 3 and "folded" in capsys.readouterr().err


# -- bad input ------------------------------------------------------------------------------------

PROFILES = {
    "garbage": "hello world\n1,2,3\n", "one column": "0\n0.5\n1\n0.5\n0\n", "one row": "0,1\n", "empty": "",
    "nan": "0,1\nnan,0.5\n1,0\n0.5,-0.5\n0,-1\n", "off axis": "0.2,1\n0.7,0.7\n1,0\n0.7,-0.7\n0.2,-1\n",
    "semicolons": "0;1\n0.7;0.7\n1;0\n0.7;-0.7\n0;-1\n", "binary": b"\x00\x89PNG\r\n\xff\xfe",
    "self-crossing": "0,1\n0.8,0.2\n0.8,0.8\n0.3,0.3\n0.6,-0.5\n0,-1\n",
    "unresolved": "0,1\n0.9,0.4\n0.3,0.6\n1,-0.2\n0.6,-0.8\n0,-1\n",
}


@pytest.mark.parametrize("kind", list(PROFILES))
def test_bad_profiles_are_refused_by_check_and_run(tmp_path, capsys, kind):
    f = tmp_path / "p.csv"
    data = PROFILES[kind]
    f.write_bytes(data if isinstance(data, bytes) else data.encode())
    over = ["--set", "capsule.shape='table'", "--set", f"capsule.profile='{f}'"]
    for cmd in ("check", "run"):
        refused([cmd, *over] + (["-q"] if cmd == "run" else []), capsys, "capsule.profile")


@pytest.mark.parametrize("profile", ["/etc/passwd", "{tmp}", "{tmp}/none.csv"])
def test_profiles_that_are_no_table(tmp_path, capsys, profile):
    refused(["check", "--set", "capsule.shape='table'", "--set", f"capsule.profile='{profile.format(tmp=tmp_path)}'"],
            capsys, "capsule.profile")


@pytest.mark.parametrize("text, needle", [
    ("[capsule]\nshape = 'spheroid'\naspect = 1e300\n", "capsule.aspect"),
    ("[time]\ndt = 1e-320\n", "time.dt"),
    ("[time]\ndt = 1e-8\nt_end = 100.0\n", "time.dt"),
    ("[flow]\nschedule = [[0, true]]\n", "flow.schedule"),
    ("[flow]\nschedule = [[0, 1.0], [1.0, nan]]\n", "flow.schedule"),
    ("[flow]\nschedule = [[0, inf]]\n", "flow.schedule"),
    ("[capsule]\ncenter = [nan, 0.0, 0.0]\n", "capsule.center"),
    ("[[capsule]]\n[[capsule]]\n", "capsule.0.center"),
    ("[[capsule]]\ncenter = [0.0, 0.0, 0.0]\n[[capsule]]\ncenter = [1.2, 0.0, 0.0]\n", "overlaps capsule 1"),
    ("[[capsule]]\ncenter = [0.0, 0.0, 0.0]\n[[capsule]]\ncenter = [0.0, 0.0, 2.5]\ngrid = [15, 8]\n", "capsule.1.grid"),
    ("[capsule]\nshape = 'spheroid'\naspect = 12.0\ngrid = [8, 4]\n", "does not resolve this shape"),
])
def test_bad_scenes_are_refused_by_check_and_run(tmp_path, capsys, text, needle):
    f = tmp_path / "s.toml"
    f.write_text(text)
    for cmd in (["check"], ["run", "-q", "-o", str(tmp_path / "o.h5")]):
        refused([cmd[0], str(f), *cmd[1:]], capsys, needle)
    assert not (tmp_path / "o.h5").exists()


def test_scene_files_that_are_no_text(tmp_path, capsys):
    b = tmp_path / "b.toml"
    b.write_bytes(b"\xff\xfe\x00[capsule]")
    refused(["check", str(b)], capsys, "not UTF-8")
    refused(["check", str(tmp_path)], capsys, "is a directory")


def test_a_mesh_too_large_for_the_host_is_refused_unless_forced(capsys, monkeypatch):
    monkeypatch.setattr(mesh, "available_memory", lambda: 2 << 30)
    refused(["check", "--set", "capsule.grid=[512, 256]", "--set", "time.check_dt=false"], capsys, "capsule.grid", "GB",
            "--force")
    with pytest.raises(Exception):  # refused by the same check inside Model.from_scene
        make_model(**{"capsule.grid": [512, 256]})


@pytest.mark.parametrize("args, needle", [
    (["check", "--set", ".G=1"], "--set .G"),
    (["check", "--set", "membrane.=1"], "--set membrane."),
    (["check", "--set", "membrane.G.x=1"], "--set membrane.G.x"),
    (["check", "--set", "membrane.Gs=1"], "unknown key 'Gs'"),
    (["critical-G", "--low", "-0.1"], "--low"),
    (["critical-G", "--low", "0.5", "--high", "0.2"], "--high"),
    (["convergence", "--dts", "-0.05"], "--dts"),
    (["convergence", "--dts", "abc"], "--dts"),
    (["convergence", "--tols", "abc"], "--tols"),
    (["convergence", "--integrators", "rk9"], "--integrators"),
    (["convergence", "--precisions", "fp16"], "--precision"),
    (["convergence", "--outputs", "D_xy@abc"], "--outputs"),
    (["run", "--precision", "fp16", "-q"], "--precision"),
    (["resume", "nowhere.h5"], "no such file"),
])
def test_options_are_named_in_their_errors(capsys, args, needle):
    refused(args, capsys, needle)


def test_convergence_out_must_be_a_folder(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    refused(["convergence", "--grids", "8x4,12x6,16x8", "--out", str(f)], capsys, "--out")


def test_report_refuses_files_that_are_no_runs(tmp_path, capsys):
    good = tmp_path / "good.h5"
    assert cli.main(["run", *QUICK, "-o", str(good)]) == 0
    (tmp_path / "text.h5").write_text("no")
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f["x"] = np.arange(3)
    (tmp_path / "cut.h5").write_bytes(good.read_bytes()[:3000])
    (tmp_path / "dir.h5").mkdir()
    for name in ("text.h5", "other.h5", "cut.h5", "missing.h5", "dir.h5"):
        refused(["report", str(tmp_path / name)], capsys)
    assert not [p for p in tmp_path.iterdir() if p.name.endswith("_report")]


# -- crash safety: SIGKILL and SIGINT at random steps ---------------------------------------------

CRASH = """
import os, signal, sys
from warpcapsule import cli, simulation
orig = simulation.Simulation._accepted
def accepted(self, h, t_new):
    out = orig(self, h, t_new)
    if self.state.step == {step}:
        os.kill(os.getpid(), signal.{sig})
    return out
simulation.Simulation._accepted = accepted
sys.exit(cli.main(["run", "--set", "capsule.grid=[8, 4]", "--set", "time.t_end=1.0", "--set", "output.every={every}",
                   "--set", "time.dt=0.01", "--set", "time.integrator=rk2",
                   "-q", "-o", {path!r}]))
"""


@pytest.mark.parametrize("seed", range(4))
def test_runs_survive_sigkill_and_sigint_at_random_steps(tmp_path, seed):
    rng = np.random.default_rng(seed)
    for sig in ("SIGKILL", "SIGINT"):
        p = tmp_path / f"{sig}.h5"
        step, every = int(rng.integers(1, 40)), int(rng.integers(1, 8))
        r = subprocess.run([sys.executable, "-c", CRASH.format(step=step, sig=sig, every=every, path=str(p))],
                           capture_output=True, text=True)
        assert r.returncode == (-9 if sig == "SIGKILL" else 130), (sig, step, r.stderr)
        assert "Traceback" not in r.stderr
        run = output.read_run(p)
        n = run.n_frames
        assert n == step // every + 1 and np.isfinite(run.frame("x")).all()
        with h5py.File(p, "r") as f:
            dt_steps = len(f["diagnostics/dt"])
            assert f.attrs["status"] == ("running" if sig == "SIGKILL" else "interrupted")
            # dt goes out with each frame; an interrupted run also writes its steps after the last frame
            assert dt_steps == (int(f["checkpoint/step"][n - 1]) if sig == "SIGKILL" else step)
        assert simulation.Simulation.resume(p).run().ok


def test_a_fixed_step_above_the_explicit_estimate_is_refused(capsys):
    """The default scene with a fixed dt = 0.01 (the bundled default's step before it became adaptive) on
    128x64 folded within 8 steps without warning; now it is refused before any work, naming the estimate
    (time.check_dt = false runs it anyway)."""
    fixed = ["--set", "time.dt=0.01", "--set", "time.integrator=rk2", "--set", "capsule.grid=[128, 64]"]
    err = refused(["check", *fixed], capsys, "time.dt = 0.01", "explicit stability estimate", "0.00056", "check_dt")
    assert "128x64" in err
    assert cli.main(["check", *fixed, "--set", "time.check_dt=false"]) == 0


def test_the_scenes_elongation_limit_stops_a_run_with_its_reason(tmp_path, capsys):
    """checks.max_deformation: a run stops (status stopped, exit 3) at the first frame whose D_xy
    exceeds it, keeping its frames; 1 (the default) never stops one."""
    out = tmp_path / "d.h5"
    rc = cli.main(["run", "--set", "capsule.grid=[8, 4]", "--set", "time.t_end=1.0", "--set", "checks.max_deformation=0.1",
                   "-q", "-o", str(out)])
    assert rc == 3
    err = capsys.readouterr().err
    assert "above checks.max_deformation = 0.1: the grid no longer resolves the shape" in err and "raise checks.max_deformation" in err
    run = output.read_run(out)
    assert run.status == "stopped" and run.D_xy[-1] > 0.1 and run.D_xy[-2] <= 0.1 and run.t[-1] < 1.0
    refused(["check", "--set", "checks.max_deformation=1.5"], capsys, "checks.max_deformation = 1.5", "(0, 1]")
