"""Parameter sweeps (warpcapsule.sweep): validation before any task, the same numbers on a Dask
LocalCluster as one by one, resumable reruns, a worker killed mid-sweep, the sequential fallback."""

import csv
import json
import os
import signal
import threading
import time

import numpy as np
import pytest

from warpcapsule import cli, sweep

FAST = """
description = "a 4-point test sweep"
base = "default"
outputs = ["D_inf", "theta_inf", "theta2_inf", "D_spread", "t", "status", "wall", "steps"]
window = 0.1
[axes]
"membrane.G" = [0.05, 0.1]
"capsule.grid" = [[8, 4], [10, 5]]
"time.t_end" = [{t_end}]
"output.every" = [3]
[plot]
x = "membrane.G"
y = ["D_inf"]
hue = "capsule.grid"
"""


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("axes, needle", [
    ('"membrane.nope" = [1]', "membrane.nope"),
    ('"membrane.G" = []', "membrane.G"),
    ('"membrane.G" = [0.1, -1.0]', "membrane.G' = -1.0"),
    ('"membrane.law" = ["seed", "hooke"]', "membrane.law' = 'hooke'"),
    ('"nosection" = [1]', "nosection"),
    ('"membrane.G" = {start = 0.1, stop = 1.0}', "membrane.G"),
])
def test_a_bad_axis_is_refused_before_any_task_naming_the_key(tmp_path, capsys, axes, needle):
    p = write(tmp_path, f"[axes]\n{axes}\n")
    assert cli.main(["sweep", str(p), "-o", str(tmp_path / "out")]) == 2
    assert needle in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_other_bad_sweeps_are_refused_naming_the_field(tmp_path, capsys):
    for text, needle in [('combine = "zip"\n[axes]\n"membrane.G" = [0.1, 0.2]\n"time.t_end" = [1.0]\n', "same number"),
                         ('combine = "cross"\n[axes]\n"membrane.G" = [0.1]\n', "product, zip"),
                         ('outputs = ["D_max"]\n[axes]\n"membrane.G" = [0.1]\n', "'D_max'"),
                         ('base = "nosuch"\n[axes]\n"membrane.G" = [0.1]\n', "base = 'nosuch'"),
                         ('[axes]\n"membrane.G" = [0.1]\n[plot]\nx = "membrane.C"\n', "plot.x"),
                         ('colour = 1\n[axes]\n"membrane.G" = [0.1]\n', "colour")]:
        p = write(tmp_path, text)
        assert cli.main(["sweep", str(p), "-o", str(tmp_path / "out")]) == 2
        assert needle in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_points_ranges_and_ids():
    sw = sweep.load_sweep(text='combine = "zip"\noutputs = ["Sxy", "T_prime"]\n[axes]\n'
                               '"membrane.G" = {start = 0.01, stop = 1.0, num = 3, spacing = "log"}\n'
                               '"membrane.law" = ["seed", "skalak", "neo-hookean"]\n')
    np.testing.assert_allclose([p["membrane.G"] for p in sw.points], [0.01, 0.1, 1.0], rtol=1e-14)
    assert [s.membrane.law for s in sw.scenes] == ["seed", "skalak", "neo-hookean"]
    # the outputs asked for switch their output sections on, and nothing else
    assert all(s.output.stresslet and s.output.tank_treading and not s.output.fields for s in sw.scenes)
    ids = [sw.point_id(k) for k in range(3)]
    assert len(set(ids)) == 3 and all(len(i) == 16 for i in ids)
    again = sweep.load_sweep(text='combine = "zip"\noutputs = ["Sxy", "T_prime"]\n[axes]\n'
                                  '"membrane.G" = [0.01, 0.1, 1.0]\n"membrane.law" = ["seed", "skalak", "neo-hookean"]\n')
    assert again.point_id(1) == ids[1]  # the id is the resolved scene's, however the sweep wrote it
    assert sweep.point_id(sw.scenes[1], "fp32") != ids[1]


@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                       silence_logs=40)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def one_by_one(sw, tmp_path):
    import warpcapsule as wc

    rows = []
    for k, s in enumerate(sw.scenes):
        p = tmp_path / f"single{k}.h5"
        wc.simulate(s, output=p)
        rows.append(sweep.summarise(p, sw.outputs, sw.window))
    return rows


def test_a_sweep_on_two_workers_gives_the_runs_made_one_by_one_and_reruns_nothing(tmp_path, client):
    sw = sweep.load_sweep(write(tmp_path, FAST.format(t_end=0.3)))
    out = tmp_path / "out"
    rows = sweep.run_sweep(sw, out, client=client, progress=False, echo=lambda *a: None)
    assert [r["status"] for r in rows] == ["completed"] * 4 and all(r["action"] == "ran" for r in rows)
    ref = one_by_one(sw, tmp_path)
    for r, s in zip(rows, ref):
        for o in ("D_inf", "theta_inf", "theta2_inf", "D_spread", "t", "steps"):
            np.testing.assert_allclose(r[o], s[o], rtol=1e-12, atol=0, err_msg=o)
        assert 0.0 < r["theta2_inf"] < 0.25 and abs(r["theta2_inf"] - r["theta_inf"]) < 0.01  # both in pi
    assert len({r["D_inf"] for r in rows}) == len(rows)  # the axes took effect: every point differs
    # the tables: one row per point, the axis values and outputs, readable by csv and json
    with open(out / "summary.csv") as fh:
        table = list(csv.DictReader(fh))
    assert [float(t["D_inf"]) for t in table] == [r["D_inf"] for r in rows]
    assert json.loads(table[1]["capsule.grid"]) == [10, 5] and table[0]["membrane.G"] == "0.05"
    recs = json.loads((out / "summary.json").read_text())
    assert recs[3]["membrane.G"] == 0.1 and recs[3]["status"] == "completed"
    assert (out / "plot.png").stat().st_size > 0 and (out / "sweep.json").exists()
    # a rerun does no work; deleting one point's file reruns just that point
    mtimes = [os.path.getmtime(out / r["file"]) for r in rows]
    again = sweep.run_sweep(sw, out, client=client, progress=False, echo=lambda *a: None)
    assert [r["action"] for r in again] == ["skipped"] * 4
    assert [os.path.getmtime(out / r["file"]) for r in rows] == mtimes
    assert [r["D_inf"] for r in again] == [r["D_inf"] for r in rows]
    (out / rows[2]["file"]).unlink()
    third = sweep.run_sweep(sw, out, client=client, progress=False, echo=lambda *a: None)
    assert [r["action"] for r in third] == ["skipped", "skipped", "ran", "skipped"]
    assert third[2]["D_inf"] == rows[2]["D_inf"]


def test_a_failing_point_is_recorded_and_the_sweep_goes_on(tmp_path):
    """A point whose run stops (here: too large a fixed step, the health checks' stop) or fails keeps
    its status and reason in the table; the other points complete (sequentially, workers = 0)."""
    text = ('outputs = ["D_inf", "status", "reason"]\n[axes]\n"time.dt" = [0.02, 0.2]\n"time.check_dt" = [false]\n'
            '"time.integrator" = ["rk2"]\n"time.t_end" = [0.4]\n"capsule.grid" = [[8, 4]]\n"membrane.G" = [0.02]\n')
    rows = sweep.run_sweep(sweep.load_sweep(write(tmp_path, text)), tmp_path / "o", workers=0, progress=False,
                           echo=lambda *a: None)
    assert rows[0]["status"] == "completed"
    assert rows[1]["status"] == "stopped" and rows[1]["reason"]
    with open(tmp_path / "o" / "summary.csv") as fh:
        assert list(csv.DictReader(fh))[1]["reason"] == rows[1]["reason"]


def test_without_dask_a_sweep_runs_in_process_with_the_same_outputs(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sweep, "dask_available", lambda: False)
    sw = sweep.load_sweep(write(tmp_path, FAST.format(t_end=0.1)))
    rows = sweep.run_sweep(sw, tmp_path / "o", progress=False)
    assert "Dask is not installed" in capsys.readouterr().out
    ref = one_by_one(sw, tmp_path)
    for r, s in zip(rows, ref):
        np.testing.assert_allclose(r["D_inf"], s["D_inf"], rtol=1e-12)


def test_a_worker_killed_mid_sweep_still_completes_every_point(tmp_path, client):
    """SIGKILL to the worker process running a point: Dask reruns the task on a worker (the nanny
    restarts the dead one); the rerun resumes the point's file, and every point completes."""
    sw = sweep.load_sweep(write(tmp_path, FAST.format(t_end=1.5)))
    out = tmp_path / "out"
    result = {}
    th = threading.Thread(target=lambda: result.setdefault(
        "rows", sweep.run_sweep(sw, out, client=client, progress=False, echo=lambda *a: None)))
    th.start()
    pids = client.run(os.getpid)  # {worker address: pid}
    victim = None
    deadline = time.monotonic() + 120
    while victim is None and time.monotonic() < deadline:
        for f in (out / "points").glob("*.h5") if (out / "points").exists() else ():
            st, n = sweep.file_state(f)
            if st == "running" and n >= 2:
                victim = f
                break
        time.sleep(0.05)
    assert victim is not None, "no point got under way"
    # the worker that holds the victim's task: the one whose process has the file open
    owner = next((pid for pid in pids.values() if any(os.path.realpath(os.path.join(f"/proc/{pid}/fd", fd)) ==
                                                       str(victim.resolve()) for fd in _fds(pid))), None)
    assert owner is not None
    os.kill(owner, signal.SIGKILL)
    th.join(timeout=300)
    rows = result["rows"]
    assert [r["status"] for r in rows] == ["completed"] * 4, [r.get("reason") for r in rows]
    k = next(i for i, r in enumerate(rows) if out / r["file"] == victim)
    assert rows[k]["action"] == "resumed"
    import h5py

    with h5py.File(victim, "r") as f:
        assert json.loads(f.attrs["resumes"])[0]["status_before"] == "running"


def _fds(pid):
    try:
        return os.listdir(f"/proc/{pid}/fd")
    except OSError:
        return []


def test_resume_failed_points_all_rows_have_a_status_and_duplicates_are_refused(tmp_path):
    """An interrupted point is resumed from its file (not rerun); a point that fails (a device this
    host lacks) is a "failed" row with its reason and keeps nothing it should not; every row has
    status and reason even when the outputs leave them out; the same scene twice is refused; a
    bundled sweep is found although a folder of that name exists."""
    import h5py

    from warpcapsule import model as mdl
    from warpcapsule import simulation

    text = ('outputs = ["D_inf"]\n[axes]\n"membrane.G" = [0.05, 0.1]\n"capsule.grid" = [[8, 4]]\n'
            '"time.t_end" = [0.3]\n"output.every" = [2]\n')
    sw = sweep.load_sweep(write(tmp_path, text))
    out = tmp_path / "o"
    (out / "points").mkdir(parents=True)
    # point 0 interrupted (Ctrl-C) after a few frames, in the file the sweep will find
    p0 = out / "points" / f"{sw.point_id(0)}.h5"

    def interrupt(sim, d):
        if len(sim.history["t"]) == 3:
            raise KeyboardInterrupt

    s = simulation.Simulation(mdl.Model.from_scene(sw.scenes[0]), path=p0, frame_checks=[interrupt])
    with pytest.raises(KeyboardInterrupt):
        s.run()
    assert sweep.file_state(p0) == ("interrupted", 3)
    rows = sweep.run_sweep(sw, out, workers=0, progress=False, echo=lambda *a: None)
    assert [r["action"] for r in rows] == ["resumed", "ran"]
    assert [r["status"] for r in rows] == ["completed", "completed"]  # status although outputs lack it
    with h5py.File(p0, "r") as f:
        assert json.loads(f.attrs["resumes"])[0]["status_before"] == "interrupted"
    ref = one_by_one(sw, tmp_path)
    np.testing.assert_allclose([r["D_inf"] for r in rows], [r["D_inf"] for r in ref], rtol=1e-12)
    with open(out / "summary.csv") as fh:
        assert [t["status"] for t in csv.DictReader(fh)] == ["completed", "completed"]
    # a failing point: its row says why; the sweep's other points are unaffected
    bad = sweep.run_point(sw.scenes[1].to_toml(), str(tmp_path / "bad.h5"), device="cuda:7", outputs=("D_inf",))
    assert bad["status"] == "failed" and "cuda:7" in bad["reason"] and np.isnan(bad["D_inf"])
    from warpcapsule.errors import SceneError

    with pytest.raises(SceneError, match="same scene"):
        sweep.load_sweep(text='[axes]\n"time.t_end" = [1, 1.0]\n')
    (tmp_path / "fig6").mkdir()
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        assert sweep.load_sweep("fig6").name == "fig6"
    finally:
        os.chdir(cwd)


def test_error_names_the_whole_key():
    from warpcapsule.errors import SceneError

    with pytest.raises(SceneError, match=r"axes\.'time\.dt_max' = -1"):
        sweep.load_sweep(text='[axes]\n"time.dt" = [0.01]\n"time.dt_max" = [-1.0]\n"time.integrator" = ["rk2"]\n')


def test_several_capsules_sum_their_stress_and_spread_per_capsule(tmp_path):
    """A pair's Sxy, N1, N2 are the set's sums (Sxy_set ...), D_spread the larger capsule's own."""
    import warpcapsule as wc

    sc_ = wc.load_scene("pair", {"time.t_end": 0.2, "capsule.0.grid": [8, 4], "capsule.1.grid": [8, 4],
                                 "output.stresslet": True, "output.every": 2})
    p = tmp_path / "pair.h5"
    wc.simulate(sc_, output=p)
    row = sweep.summarise(p, ("Sxy", "N1", "D_spread"), window=0.1)
    r = wc.read_run(p)
    t = r.t
    sel = t >= t[-1] - 0.1
    np.testing.assert_allclose(row["Sxy"], r.diagnostics["Sxy_set"][sel].mean(), rtol=1e-12)
    np.testing.assert_allclose(row["D_spread"], np.ptp(r.D_xy[sel], axis=0).max(), rtol=1e-12)


def test_point_ids_follow_the_code(monkeypatch):
    """A point's id hashes the code (version and a hash of the package's and kernels' source) as well
    as the scene: a changed code reruns every point instead of reusing results of another code."""
    sw = sweep.load_sweep(text='[axes]\n"membrane.G" = [0.1]\n')
    cv = sweep.code_version()
    assert cv.startswith(__import__("warpcapsule").__version__ + "+") and len(cv.split("+")[1]) == 12
    before = sw.point_id(0)
    monkeypatch.setattr(sweep, "code_version", lambda: cv + "-changed")
    assert sw.point_id(0) != before
