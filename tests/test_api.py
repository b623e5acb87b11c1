"""The Python API (warpcapsule/__init__.py, docs/api.md) and the examples/ scripts."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import warpcapsule as wc

ROOT = Path(__file__).resolve().parents[1]


def test_three_lines(tmp_path):
    sim = wc.simulate(wc.load_scene("default", {"time.t_end": 0.1, "capsule.grid": [8, 4]}), output=tmp_path / "a.h5")
    D = sim.series("D_xy")
    assert sim.result.status == "completed" and D.shape == sim.series("t").shape and D[-1] > 0
    run = wc.read_run(tmp_path / "a.h5")
    np.testing.assert_allclose(run.D_xy, D, rtol=1e-12)
    with pytest.raises(wc.SceneError, match="membrane.G"):
        wc.load_scene("default", {"membrane.G": -1})
    with pytest.raises(wc.SceneError, match="exists"):
        wc.simulate(wc.load_scene("default"), output=tmp_path / "a.h5")


def test_public_names():
    for name in ("load_scene", "simulate", "read_run", "Scene", "Simulation", "Model", "SceneError", "theory",
                 "placement", "report", "__version__"):
        assert name in dir(wc) and getattr(wc, name) is not None


@pytest.mark.parametrize("script", sorted(p.name for p in (ROOT / "examples").glob("*.py")))
def test_examples_run(script, tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "examples" / script), str(tmp_path / "out")], capture_output=True,
                       text=True, cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "D_xy" in r.stdout
