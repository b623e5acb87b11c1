"""The command line: the README's default run, scene checking and clear errors for bad input."""

import subprocess
import sys
from pathlib import Path

import numpy as np

import pytest

from warpcapsule import cli, theory


def test_run_default_scene_short(tmp_path, capsys):
    out = tmp_path / "o.h5"
    rc = cli.main(["run", "--set", "time.t_end=0.1", "-o", str(out), "-q"])
    assert rc == 0 and out.exists()
    text = capsys.readouterr().out
    assert "completed" in text and "D_xy =" in text


def test_check_prints_full_scene(capsys):
    assert cli.main(["check", "seed"]) == 0
    text = capsys.readouterr().out
    assert 'forces = "seed"' in text and "[numerics]" in text


@pytest.mark.parametrize("args, msg", [
    (["run", "--set", "membrane.G=-1"], "membrane.G = -1"),
    (["run", "nosuchscene"], "bundled"),
    (["run", "--set", "capsule.grid=[2, 2]"], "capsule.grid"),
    (["run", "--device", "cuda:7"], "--device 'cuda:7'"),
    (["convergence", "--grids", "16x8,16by8"], "--grids = '16by8': must be written NxM"),
    (["convergence", "--grids", "16x2"], "M >= 3"),
])
def test_bad_input_exit_code_and_message(args, msg, capsys):
    assert cli.main(args) == 2
    assert msg in capsys.readouterr().err


def test_console_script_entry_point():
    r = subprocess.run([sys.executable, "-m", "warpcapsule.cli", "check"], capture_output=True, text=True)
    assert r.returncode == 0 and "[membrane]" in r.stdout


@pytest.mark.parametrize("name", sorted(cli.bundled_scenes()))
def test_every_bundled_scene_runs(name, tmp_path):
    rc = cli.main(["run", name, "--set", "time.t_end=0.02", "--set", "capsule.grid=[8, 4]", "-q",
                   "-o", str(tmp_path / "o.h5")])
    assert rc == 0


def test_stopped_run_exits_3_with_advice(capsys, tmp_path):
    rc = cli.main(["run", "--set", "membrane.G=0.0025", "--set", "time.integrator=rk2", "--set", "time.dt=0.004",
                   "--set", "time.check_dt=false",
                   "--set", "time.t_end=0.2", "-q", "-o", str(tmp_path / "s.h5")])
    assert rc == 3
    err = capsys.readouterr().err
    assert "stopped:" in err and "smaller time.dt" in err


def test_report_writes_the_files_it_names(tmp_path, capsys):
    out = tmp_path / "r.h5"
    assert cli.main(["run", "--set", "time.t_end=0.3", "--set", "capsule.grid=[12, 6]", "--set", "output.every=5",
                     "--set", "output.fields=true", "--set", "output.stresslet=true", "--set", "output.tank_treading=true",
                     "-q", "-o", str(out)]) == 0
    capsys.readouterr()
    assert cli.main(["report", str(out), "--out", str(tmp_path / "rep")]) == 0
    named = [line.split("wrote ", 1)[1] for line in capsys.readouterr().out.splitlines() if line.startswith("wrote ")]
    assert {p.rsplit("/", 1)[-1] for p in named} == {"deformation.png", "trace.png", "rheology.png", "surface.png",
                                                      "summary.md"}
    for p in named:
        assert (tmp_path / "rep" / p.rsplit("/", 1)[-1]).stat().st_size > 0
    text = (tmp_path / "rep" / "summary.md").read_text()
    assert "Sxy" in text and "T_prime" in text and "surface.png" in text
    fb = theory.steady_rheology(0.05, feedback=True)  # the default scene: the seed's law, G = 0.05
    assert f"with the rotated part's feedback (feedback=True) D_xy = {fb['D']:.5g}" in text


def test_report_surface_views_and_movie(tmp_path, capsys):
    """--frames picks the frames nearest to the kt values, --field the colouring, --movie a GIF of every
    frame (Pillow reads it back with one image per frame); a bad field is refused naming the allowed
    ones, and a run without positions refuses surface options, before anything is written."""
    from PIL import Image

    out = tmp_path / "r.h5"
    assert cli.main(["run", "--set", "time.t_end=0.2", "--set", "capsule.grid=[8, 4]", "--set", "output.interval=0.05",
                     "-q", "-o", str(out)]) == 0
    capsys.readouterr()
    assert cli.main(["report", str(out), "--out", str(tmp_path / "bad"), "--field", "T_max"]) == 2
    err = capsys.readouterr().err
    assert "--field 'T_max'" in err and "radius" in err and not (tmp_path / "bad").exists()
    assert cli.main(["report", str(out), "--out", str(tmp_path / "rep"), "--frames", "0,0.1,0.2", "--movie"]) == 0
    text = (tmp_path / "rep" / "summary.md").read_text()
    assert "kt = 0, 0.1, 0.2" in text and "surface.gif" in text
    with Image.open(tmp_path / "rep" / "surface.gif") as im:
        assert im.n_frames == 5
    assert cli.main(["report", str(out), "--out", str(tmp_path / "m"), "--movie", "--movie-format", "avi"]) == 2
    assert "gif, mp4" in capsys.readouterr().err and not (tmp_path / "m").exists()
    assert cli.main(["report", "--movie", str(out), "--out", str(tmp_path / "r2"), "--field", "radius"]) == 0
    assert (tmp_path / "r2" / "surface.gif").exists()  # --movie takes no value: the run is not swallowed
    nox = tmp_path / "n.h5"
    assert cli.main(["run", "--set", "time.t_end=0.02", "--set", "capsule.grid=[8, 4]", "--set", "output.frames=false",
                     "-q", "-o", str(nox)]) == 0
    assert cli.main(["report", str(nox), "--out", str(tmp_path / "n"), "--movie"]) == 2
    assert "output.frames = false" in capsys.readouterr().err
    assert cli.main(["report", str(nox), "--out", str(tmp_path / "n")]) == 0
    assert "No surface views" in (tmp_path / "n" / "summary.md").read_text()


def test_pyproject_installs_every_package():
    """A non-editable install (the README's first command) carries every subpackage of warpcapsule."""
    try:
        import tomllib
    except ModuleNotFoundError:
        import tomli as tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    listed = set(tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(root).parts) for p in (root / "warpcapsule").rglob("__init__.py")}
    assert found | {"warpcapsule.kernels"} == listed


def test_banner_names_each_capsules_membrane():
    """The run banner gives one membrane when all capsules share it, else each group of capsules."""
    from warpcapsule import cli as wcli
    from warpcapsule import scene as wsc

    s = wsc.load(text='[[capsule]]\ncenter = [0, 0, 0]\n[[capsule]]\ncenter = [3, 0, 0]\n[[capsule]]\ncenter = [6, 0, 0]\n'
                      '[membrane]\nlaw = "neo-hookean"\nG = 0.05\n')
    assert wcli.membranes_line(s) == "law neo-hookean, G = 0.05"
    s = s.replace(**{"capsule.1.membrane.G": 0.2, "capsule.2.membrane.bending": 0.01})
    assert wcli.membranes_line(s) == ("capsule 0: law neo-hookean, G = 0.05; capsule 1: law neo-hookean, G = 0.2; "
                                      "capsule 2: law neo-hookean, G = 0.05, bending 0.01")


def test_version_default_output_and_outcome(tmp_path, monkeypatch, capsys):
    """--version answers; a run without -o writes <scene>.h5 in the working folder and never replaces
    one (default-1.h5 next); the end of a run says whether it settled."""
    from warpcapsule import __version__

    with pytest.raises(SystemExit) as e:
        cli.main(["--version"])
    assert e.value.code == 0 and __version__ in capsys.readouterr().out
    monkeypatch.chdir(tmp_path)
    for name in ("default.h5", "default-1.h5"):
        assert cli.main(["run", "--set", "time.t_end=0.05", "--set", "capsule.grid=[8, 4]", "-q"]) == 0
        out = capsys.readouterr().out
        assert f"writing {name}" in out and (tmp_path / name).exists()
        assert "outcome: " in out


def test_source_tree_imports_as_it_stands():
    """In a clone's root (the source tree first on sys.path, no install) warpcapsule.kernels resolves
    to the top-level kernels/ folder."""
    root = Path(__file__).resolve().parents[1]
    code = ("import sys; sys.path.insert(0, %r); import warpcapsule.simulation, warpcapsule.kernels as k; "
            "print(k.__file__)" % str(root))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=str(root.parent))
    assert r.returncode == 0, r.stderr
    assert Path(r.stdout.strip()).resolve() == root / "kernels" / "__init__.py"


def test_report_of_several_capsules(tmp_path, capsys):
    """Every capsule is drawn and tabulated; the summary says whether the run settled."""
    out = tmp_path / "p.h5"
    assert cli.main(["run", "pair", "--set", "time.t_end=0.1", "--set", "capsule.0.subdivisions=1", "-q",
                     "--set", "capsule.1.subdivisions=1", "-o", str(out)]) in (0,)
    capsys.readouterr()
    assert cli.main(["report", str(out), "--out", str(tmp_path / "rep")]) == 0
    text = (tmp_path / "rep" / "summary.md").read_text()
    assert "| 1 |" in text and "state at the end:" in text


@pytest.mark.parametrize("fmt", ["vtu", "xdmf"])
def test_export_opens_in_meshio(fmt, tmp_path, capsys, monkeypatch):
    """warpcapsule export writes what meshio (hence ParaView) reads back: the deformed surface of each
    frame (vtu) or the displacement on the rest surface (xdmf), with the per-node fields."""
    meshio = pytest.importorskip("meshio")
    out = tmp_path / "r.h5"
    assert cli.main(["run", "--set", "time.t_end=0.1", "--set", "capsule.grid=[8, 4]", "--set", "output.every=5",
                     "--set", "output.fields=true", "-q", "-o", str(out)]) == 0
    capsys.readouterr()
    assert cli.main(["export", str(out), "--format", fmt, "--out", str(tmp_path / "e")]) == 0
    from warpcapsule.output import read_run

    run = read_run(out)
    x_last = run.frame("x", -1)
    if fmt == "vtu":
        files = sorted((tmp_path / "e").glob("*.vtu"))
        assert len(files) == run.n_frames and (tmp_path / "e" / "r.pvd").exists()
        m = meshio.read(files[-1])
        np.testing.assert_allclose(m.points, x_last, rtol=0, atol=1e-12)
        assert "T_max" in m.point_data and "capsule" in m.point_data
        area = 0.5 * np.linalg.norm(np.cross(m.points[m.cells[0].data[:, 1]] - m.points[m.cells[0].data[:, 0]],
                                             m.points[m.cells[0].data[:, 2]] - m.points[m.cells[0].data[:, 0]]), axis=1)
        assert abs(area.sum() / (4 * np.pi) - 1) < 0.15  # each surface covered once (both splits: twice that)
    else:
        assert (tmp_path / "e" / "r.h5").exists()
        monkeypatch.chdir(tmp_path / "e")  # meshio's reader opens the HDF5 file relative to the working folder
        with meshio.xdmf.TimeSeriesReader("r.xdmf") as r:
            points, cells = r.read_points_cells()
            steps = [r.read_data(k) for k in range(r.num_steps)]
        assert len(steps) == run.n_frames
        np.testing.assert_allclose(points + steps[-1][1]["displacement"], x_last, atol=1e-12)


def test_export_refuses_a_run_without_positions(tmp_path, capsys):
    out = tmp_path / "r.h5"
    assert cli.main(["run", "--set", "time.t_end=0.05", "--set", "capsule.grid=[8, 4]", "--set", "output.frames=false",
                     "-q", "-o", str(out)]) == 0
    capsys.readouterr()
    assert cli.main(["export", str(out)]) == 2
    assert "output.frames = true" in capsys.readouterr().err


def test_logging_levels_of_the_command_line(tmp_path, capsys):
    """-v adds debug messages (the resolved scene, each frame); -q leaves warnings and errors only (a
    stop's reason still reaches stderr); messages go through the `warpcapsule` logger, results of
    commands (check's scene) stay on stdout at every level."""
    import logging

    base = ["run", "--set", "time.t_end=0.05", "--set", "capsule.grid=[8, 4]"]
    assert cli.main(["-v", *base, "-q", "-o", str(tmp_path / "v.h5")]) == 0
    out = capsys.readouterr().out
    assert "[warpcapsule.simulation] frame 1:" in out and "resolved scene:" in out and "completed:" in out
    assert cli.main(["-q", *base, "-o", str(tmp_path / "q.h5")]) == 0
    cap = capsys.readouterr()
    assert cap.out == "" and "completed" not in cap.err and (tmp_path / "q.h5").exists()
    rc = cli.main(["-q", "run", "--set", "membrane.G=0.0025", "--set", "time.integrator=rk2", "--set", "time.dt=0.004",
                   "--set", "time.check_dt=false", "--set", "time.t_end=0.2", "-o", str(tmp_path / "s.h5")])
    cap = capsys.readouterr()
    assert rc == 3 and cap.out == "" and "stopped:" in cap.err
    assert cli.main(["-q", "check", "seed"]) == 0
    assert 'forces = "seed"' in capsys.readouterr().out
    assert logging.getLogger("warpcapsule").level == logging.WARNING
    cli.setup_logging()  # back to the default for the tests after this one
