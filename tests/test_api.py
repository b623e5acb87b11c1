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
                 "placement", "report", "log_to_console", "__version__"):
        assert name in dir(wc) and getattr(wc, name) is not None


@pytest.mark.parametrize("script", sorted(p.name for p in (ROOT / "examples").glob("*.py")))
def test_examples_run(script, tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "examples" / script), str(tmp_path / "out")], capture_output=True,
                       text=True, cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "D_xy" in r.stdout


class Collect:
    """A logging handler that keeps (level, message) of the `warpcapsule` loggers."""

    def __enter__(self):
        import logging

        self.records = []
        self.h = logging.Handler()
        self.h.emit = lambda r: self.records.append((r.levelname, r.getMessage()))
        self.log = logging.getLogger("warpcapsule")
        self.old = self.log.level
        self.log.addHandler(self.h)
        self.log.setLevel(logging.INFO)
        return self

    def __exit__(self, *a):
        self.log.removeHandler(self.h)
        self.log.setLevel(self.old)


def test_the_api_logs_the_end_of_a_run_and_warns_of_a_stop(tmp_path):
    """simulate() says how a run ended through the `warpcapsule.simulation` logger: INFO when it completed,
    WARNING with the reason and where the frames are when it stopped (here checks.max_deformation)."""
    with Collect() as c:
        wc.simulate(wc.load_scene("default", {"time.t_end": 0.1, "capsule.grid": [8, 4]}), output=tmp_path / "a.h5")
        wc.simulate(wc.load_scene("default", {"time.t_end": 0.5, "capsule.grid": [8, 4],
                                              "checks.max_deformation": 0.01}), output=tmp_path / "b.h5")
    info = [m for lv, m in c.records if lv == "INFO" and m.startswith("completed")]
    warn = [m for lv, m in c.records if lv == "WARNING"]
    assert len(info) == 1 and "a.h5" in info[0], c.records
    assert len(warn) == 1 and warn[0].startswith("stopped") and "max_deformation" in warn[0] and "b.h5" in warn[0], warn


def test_a_stop_reaches_stderr_without_logging_configured(tmp_path):
    """A script that configures no logging still sees a stopped run (Python's last-resort handler prints
    WARNINGs on stderr) and no INFO lines; log_to_console("INFO") adds those on stdout."""
    code = ("import warpcapsule as wc, sys\n"
            "s = wc.load_scene('default', {'time.t_end': 0.5, 'capsule.grid': [8, 4], 'checks.max_deformation': 0.01})\n"
            "wc.simulate(s)\n"
            "if len(sys.argv) > 1:\n"
            "    wc.log_to_console('INFO'); wc.simulate(wc.load_scene('default', {'time.t_end': 0.05, 'capsule.grid': [8, 4]}))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "stopped at kt" in r.stderr and "max_deformation" in r.stderr and "completed" not in r.stdout
    r = subprocess.run([sys.executable, "-c", code, "x"], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert r.returncode == 0 and "completed:" in r.stdout, (r.stdout, r.stderr[-2000:])
