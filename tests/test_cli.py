"""The command line: the README's default run, scene checking and clear errors for bad input."""

import subprocess
import sys

import pytest

from warpcapsule import cli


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
])
def test_bad_input_exit_code_and_message(args, msg, capsys):
    assert cli.main(args) == 2
    assert msg in capsys.readouterr().err


def test_console_script_entry_point():
    r = subprocess.run([sys.executable, "-m", "warpcapsule.cli", "check"], capture_output=True, text=True)
    assert r.returncode == 0 and "[membrane]" in r.stdout
