"""Smoke tests: every script runs with its tiny option and writes what it says (the science runs
behind these are the scripts' full options; their results are in docs/)."""

import csv
import sys
from pathlib import Path

import numpy as np
import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
sys.path.insert(0, str(SCRIPTS))


@pytest.mark.parametrize("name, args, files", [
    ("seed_figures", ["--quick", "--seed-grids", "8x4", "--energy-grids", "8x4"],
     ["fig4.png", "fig6.png", "seed_table.md", "seed_table.csv", "runs.npz"]),
    ("converged_dinf", ["--G", "0.1", "--grids", "8x4,12x6,16x8", "--t-end", "0.3"], ["dinf.md", "dinf.csv", "dinf.png"]),
    ("converged_dinf", ["--G", "0.1", "--grids", "8x4,12x6", "--t-end", "0.3"], ["dinf.md"]),  # no Richardson: n/a
    ("small_g_lambda", ["--lams", "5", "--meshes", "latlong:8x4", "--t-end", "0.3", "--stresslet"],
     ["small_g.md", "small_g.csv", "rheology.md"]),
    ("rheology_sweep", ["--quick"], ["rheology.md", "rheology.csv", "rheology.png"]),
    ("spheroids", ["--quick"], ["fig13.png", "fig14.png", "fig15.png", "fig16.png", "fig17.png", "spheroids.md"]),
    ("stability_report", ["--quick"], ["stability_report.md", "stability_report.csv", "stability_report.png"]),
    ("stability_table", ["--grids", "8x4", "--forces", "energy", "--out", "{out}/stability.md"], ["stability.md"]),
    ("timing", ["--grids", "8x4", "--steps", "2", "--out", "{out}/timing.md"], ["timing.md"]),
    ("benchmark", ["--small", "--parts", "B"], ["benchmark.md", "benchmark.csv"]),
    ("sweep_speedup", ["--quick"], ["sweep_speedup.md", "sweep_speedup.csv"]),
    ("thread_scaling", ["--quick", "--threads", "1,2"], ["thread_scaling.md", "thread_scaling.csv"]),
    ("spheroid_periods", ["--quick", "--workers", "0"], ["periods.md"]),
    ("benchmark", ["--parts", "A", "--cases", "2x8x4"], ["benchmark.md", "benchmark.csv"]),
])
def test_script_runs(name, args, files, tmp_path):
    import importlib

    mod = importlib.import_module(name)
    argv = [a.replace("{out}", str(tmp_path)) for a in args]
    if not any(a.startswith("--out") for a in argv):
        argv += ["--out", str(tmp_path)]
    mod.main(argv)
    for f in files:
        assert (tmp_path / f).exists(), f


def test_benchmark_rejects_a_bad_case():
    import benchmark

    with pytest.raises(SystemExit, match="--cases = '2x8': each case must be written KxNxM"):
        benchmark.main(["--parts", "A", "--cases", "2x8"])


def test_fine_grids_script(tmp_path):
    """scripts/fine_grids.py on tiny meshes: one run per mesh, a completed file is not rerun, a
    stopped one is diagnosed (its worst element located), the table is written."""
    import fine_grids

    args = ["--cases", "neo-hookean:0.1", "--meshes", "latlong:8x4,geodesic:1", "--t-end", "0.3", "--out", str(tmp_path)]
    fine_grids.main(args)
    assert (tmp_path / "fine_grids.md").exists() and (tmp_path / "fine_grids.csv").exists()
    mtime = (tmp_path / "neo-hookean_0.1_geodesic_1.h5").stat().st_mtime
    fine_grids.main(args)  # everything complete: nothing rerun
    assert (tmp_path / "neo-hookean_0.1_geodesic_1.h5").stat().st_mtime == mtime


def test_stable_dt_script(tmp_path):
    """scripts/stable_dt.py: at the explicit estimate the fixed RK2 step runs its steps; at three times
    it the grid-scale mode grows and a health check stops the run (the estimate is not far too small)."""
    import csv

    import stable_dt

    stable_dt.main(["--meshes", "latlong:12x6,geodesic:1", "--factors", "1.0,3.0", "--steps", "60", "--out", str(tmp_path)])
    rows = list(csv.DictReader(open(tmp_path / "stable_dt.csv")))
    assert [(r["mesh"], r["factor"], r["status"]) for r in rows] == [
        ("latlong:12x6", "1.0", "completed"), ("latlong:12x6", "3.0", "stopped"),
        ("geodesic:1", "1.0", "completed"), ("geodesic:1", "3.0", "stopped")]
    assert all(int(r["steps"]) == 60 for r in rows if r["status"] == "completed")


def test_bending_cost_script(tmp_path):
    import csv

    import bending_cost

    bending_cost.main(["--meshes", "geodesic:1", "--t-end", "0.2", "--out", str(tmp_path)])
    rows = list(csv.DictReader(open(tmp_path / "bending_cost.csv")))
    assert len(rows) == 6 and all(r["status"] == "completed" for r in rows)
    assert float(rows[2]["cg_mean"]) > 0 and float(rows[1]["cg_mean"]) == 0


def test_near_gap_script(tmp_path):
    import near_gap

    near_gap.main(["--coarse", "1", "--fine", "2", "--gaps", "1.0,0.3", "--out", str(tmp_path)])
    assert (tmp_path / "near_gap.md").exists()


def test_interception_script(tmp_path):
    import interception

    interception.main(["--G", "0.1", "--offsets", "0.5", "--lams", "1,2", "--subdivisions", "1", "--t-end", "0.3",
                       "--out", str(tmp_path)])
    assert (tmp_path / "interception.md").exists() and (tmp_path / "interception.png").exists()
    rows = [l for l in (tmp_path / "interception.md").read_text().splitlines() if l.startswith("| 0.1 |")]
    assert [r.split("|")[2].strip() for r in rows] == ["1", "2"] and all("completed" in r for r in rows)


def test_benchmark_part_c(tmp_path):
    """Part C (the suspension's components) runs and names the near field between capsules."""
    import benchmark

    benchmark.main(["--parts", "C", "--small", "--out", str(tmp_path)])
    text = (tmp_path / "benchmark.md").read_text()
    assert "near field between capsules" in text and "far field" in text
    # --cases-c: one capsule's breakdown (no pass between capsules)
    benchmark.main(["--parts", "C", "--cases-c", "1x12x6", "--out", str(tmp_path / "one")])
    rows = list(csv.DictReader(open(tmp_path / "one" / "benchmark.csv")))
    comps = [r["component"] for r in rows]
    assert {r["case"] for r in rows} == {"1 x 12x6"} and "near field between capsules" not in comps
    assert {"forces", "far field", "near field (each capsule's own)"} <= set(comps)
    assert all(0.0 < float(r["share"]) < 1.5 for r in rows)


def test_cluster_run_script(tmp_path):
    """scripts/cluster_run.py: two capsules of 8x4 on the lattice (gap 0.3 a), the near field between them on:
    completed, the gap reported below its rest value (they approach in shear), and the set's stress."""
    import cluster_run

    cluster_run.main(["--count", "2", "--mesh", "latlong:8x4", "--t-end", "0.1", "--frame-dt", "0.05",
                      "--out", str(tmp_path)])
    rows = list(csv.DictReader(open(tmp_path / "cluster.csv")))
    assert len(rows) == 1 and rows[0]["status"] == "completed" and int(rows[0]["nodes"]) == 52
    assert 0.0 < float(rows[0]["min_gap"]) < 0.3 and float(rows[0]["Sxy_set"]) > 0
    assert "| 2 | 52 | completed |" in (tmp_path / "cluster.md").read_text()


def test_wrinkles_script(tmp_path):
    """scripts/wrinkles.py on geodesic s = 1 and 3 (a short run at G = 0.05 with bending): the spectra of
    the late frames are written, s = 1 (42 nodes, l_max 2) reports no degrees above the smooth shape's,
    s = 3 a falling even spectrum whose odd degrees are round-off (the point symmetry)."""
    import csv

    import wrinkles

    wrinkles.main(["--cases", "neo-hookean:0.05:b0.003", "--meshes", "geodesic:1,geodesic:3", "--t-end", "0.5",
                   "--window", "0.25", "--out", str(tmp_path)])
    rows = list(csv.DictReader(open(tmp_path / "wrinkles.csv")))
    assert [(r["mesh"], r["l_max"], r["frames"]) for r in rows] == [("geodesic:1", "2", "2"), ("geodesic:3", "13", "2")]
    assert rows[0]["l_rise"] == "-1" and 6 <= int(rows[1]["l_rise"]) <= 12 and int(rows[1]["l_rise"]) % 2 == 0
    # measured: decay 0.0099 per two degrees, largest rise 0.18, odd share at round-off
    assert 0 < float(rows[1]["decay"]) < 0.05 and float(rows[1]["rise"]) < 1 and float(rows[1]["odd_share"]) < 1e-12
    spectra = list(csv.DictReader(open(tmp_path / "wrinkle_spectra.csv")))
    assert len(spectra) == 3 + 14 and (tmp_path / "wrinkles.md").exists()


def test_bending_benchmark_script(tmp_path):
    """A short run of the benchmark on geodesic s = 1, and its rerun reads the complete file instead of
    running again."""
    import bending_benchmark

    args = ["--meshes", "geodesic:1", "--t-end", "0.5", "--out", str(tmp_path)]
    bending_benchmark.main(args)
    text = (tmp_path / "bending_benchmark.md").read_text()
    assert "| geodesic:1 | 0." in text and "completed" in text
    f = tmp_path / "runs" / "geodesic1.h5"
    mtime = f.stat().st_mtime_ns
    bending_benchmark.main(args)
    assert f.stat().st_mtime_ns == mtime


def test_suspension_rheology_script(tmp_path):
    """Two capsules in a box at phi = 0.1 and the dilute table at one box, short runs on geodesic s = 1:
    the tables carry eta_r with a block error, and (eta_r - 1) / phi beside the unbounded [mu]."""
    import csv

    import suspension_rheology

    suspension_rheology.main(["--phis", "0.1", "--n", "2", "--dilute", "5", "--G", "0.1", "--t-end", "1.0",
                              "--interval", "0.05", "--subdivisions", "1", "--out", str(tmp_path)])
    rows = list(csv.DictReader(open(tmp_path / "suspension_rheology.csv")))
    kinds = [r["kind"] for r in rows]
    assert kinds == ["suspension", "unbounded", "dilute"] and all(r["status"] == "completed" for r in rows)
    sus, unb, dil = rows
    assert float(sus["eta_r"]) > 1.0 and float(sus["eta_r_err"]) >= 0.0
    assert float(unb["intrinsic"]) > 0 and abs(float(dil["intrinsic"]) / float(unb["intrinsic"]) - 1) < 0.5
    suspension_rheology.main(["--dilute", "5", "--G", "0.1", "--lam", "3", "--t-end", "0.5", "--interval", "0.05",
                              "--subdivisions", "1", "--out", str(tmp_path / "lam")])
    assert sorted(p.name for p in (tmp_path / "lam" / "runs").glob("*.h5")) == ["dilute_L5_G0.1_s1_lam3.h5",
                                                                               "dilute_unbounded_G0.1_s1_lam3.h5"]
    assert "lambda = 3" in (tmp_path / "lam" / "suspension_rheology.md").read_text()


def test_ewald_cost_script(tmp_path):
    import csv

    import ewald_cost

    ewald_cost.main(["--sizes", "300,600", "--tols", "1e-4,1e-8", "--repeat", "1", "--out", str(tmp_path)])
    rows = list(csv.DictReader(open(tmp_path / "ewald_cost.csv")))
    assert len(rows) == 8 and {r["fourier"] for r in rows} == {"finufft", "spectral"}
    for r in rows:
        assert float(r["error"]) < 30 * float(r["tol"])


def test_suspension_cost_script(tmp_path):
    import csv

    import suspension_cost

    suspension_cost.main(["--counts", "2", "--mesh", "geodesic:1", "--steps", "1", "--out", str(tmp_path)])
    rows = list(csv.DictReader(open(tmp_path / "suspension_cost.csv")))
    assert [r["fourier"] for r in rows] == ["finufft", "spectral"]
    assert all(int(r["nodes"]) == 84 and float(r["steps_per_s"]) > 0 for r in rows)


def test_lambda_cost_script(tmp_path):
    import csv

    import lambda_cost

    lambda_cost.main(["--lams", "1,3", "--meshes", "geodesic:1", "--steps", "2", "--out", str(tmp_path)])
    rows = list(csv.DictReader(open(tmp_path / "lambda_cost.csv")))
    assert [r["solve"] for r in rows] == ["explicit", "gmres"] and float(rows[1]["iterations"]) > 0
    assert float(rows[0]["ratio_to_lambda1"]) == 1.0 and rows[1]["solver"] == "scipy"  # "auto" on the CPU
    # --solvers side by side, --restarts the device GMRES(k)'s cycle
    lambda_cost.main(["--lams", "3", "--meshes", "geodesic:1", "--steps", "1", "--solvers", "warp,scipy", "--restarts", "6,12",
                      "--out", str(tmp_path / "solvers")])
    rows = list(csv.DictReader(open(tmp_path / "solvers" / "lambda_cost.csv")))
    assert [r["solver"] for r in rows] == ["warp GMRES(6)", "warp GMRES(12)", "scipy"]
    assert all(float(r["residual"]) < 1e-8 for r in rows)
    lambda_cost.main(["--lams", "1,3", "--meshes", "geodesic:1", "--steps", "2", "--box", "4", "--tol", "1e-6",
                      "--out", str(tmp_path / "box")])
    rows = list(csv.DictReader(open(tmp_path / "box" / "lambda_cost.csv")))
    assert [r["box"] for r in rows] == ["4.0", "4.0"] and float(rows[1]["iterations"]) > 0
    assert "periodic cubic box of side 4" in (tmp_path / "box" / "lambda_cost.md").read_text()


def test_lambda_stability_reads_the_force_sheet(tmp_path):
    """scripts/lambda_stability.py on geodesic s = 1: the spectral radius at lambda = 3 over lambda = 1's is
    the force sheet's 2 / (1 + lambda) = 0.5 within 10 %, and dt's factor stays below the measured one."""
    import csv

    import lambda_stability

    lambda_stability.main(["--meshes", "geodesic:1", "--bendings", "0", "--lams", "3", "--out", str(tmp_path)])
    assert (tmp_path / "lambda_stability.md").exists()
    rows = {float(r["lam"]): r for r in csv.DictReader(open(tmp_path / "lambda_stability.csv"))}
    np.testing.assert_allclose(float(rows[3.0]["ratio"]), 0.5, rtol=0.1)
    assert float(rows[3.0]["estimate_factor"]) <= float(rows[3.0]["allowed_factor"])
    # --radius arpack (matrix-free, for the fine grids) finds the same radii, lambda = 3 through GMRES too
    lambda_stability.main(["--meshes", "geodesic:1", "--bendings", "0", "--lams", "3", "--radius", "arpack",
                           "--out", str(tmp_path / "arpack")])
    free = {float(r["lam"]): r for r in csv.DictReader(open(tmp_path / "arpack" / "lambda_stability.csv"))}
    for lam in (1.0, 3.0):
        np.testing.assert_allclose(float(free[lam]["rho"]), float(rows[lam]["rho"]), rtol=1e-6)
        assert 0 < int(free[lam]["products"]) < 6 * int(free[lam]["nodes"])
    # --sheared: linearised at the shape after kt 0.5 of shear, a different (deformed) operator
    lambda_stability.main(["--meshes", "geodesic:1", "--bendings", "0", "--lams", "1", "--radius", "arpack",
                           "--sheared", "0.5", "--out", str(tmp_path / "sheared")])
    sh = next(csv.DictReader(open(tmp_path / "sheared" / "lambda_stability.csv")))
    assert float(sh["sheared"]) == 0.5 and abs(float(sh["rho"]) / float(free[1.0]["rho"]) - 1.0) > 1e-3
    assert "kt 0.5 of shear" in (tmp_path / "sheared" / "lambda_stability.md").read_text()


def test_sheared_stiffness_measures_the_transient(tmp_path):
    """scripts/sheared_stiffness.py on geodesic s = 1 at G = 2: the rows at kt 0.25 and 0.5 carry a radius that
    grows along the transient (the compressed shape is stiffer), today's margin is the rest form's divided by
    the sheared term's factor, --reread reproduces the estimate columns, and --compare-auto runs both caps."""
    import csv

    import sheared_stiffness as ss

    ss.main(["--meshes", "geodesic:1", "--G", "2", "--kt", "0.25,0.5", "--out", str(tmp_path)])
    rows = list(csv.DictReader(open(tmp_path / "sheared_stiffness.csv")))
    assert [float(r["kt"]) for r in rows] == [0.25, 0.5]
    rho = [float(r["rho"]) for r in rows]
    assert rho[1] > rho[0] > float(rows[0]["c_el"]) / (2.0 * float(rows[0]["h_rest"]))  # above the rest state's
    for r in rows:
        np.testing.assert_allclose(float(r["margin"]), float(r["estimate"]) * float(r["rho"]) / 2.0, rtol=1e-12)
        assert float(r["margin"]) < float(r["margin_rest_form"])
        assert (tmp_path / f"x_geodesic1_G2_kt{float(r['kt']):g}.npy").exists()
    assert "| energy | geodesic:1 | 2 | 0.25, 0.5 |" in (tmp_path / "sheared_stiffness.md").read_text()
    ss.main(["--reread", str(tmp_path / "sheared_stiffness.csv"), "--out", str(tmp_path / "re")])
    again = list(csv.DictReader(open(tmp_path / "re" / "sheared_stiffness.csv")))
    for a, b in zip(rows, again):
        np.testing.assert_allclose(float(b["margin"]), float(a["margin"]), rtol=1e-12)
    ss.main(["--compare-auto", "geodesic:1@2", "--kt", "0.5", "--out", str(tmp_path / "auto")])
    auto = list(csv.DictReader(open(tmp_path / "auto" / "auto_steps.csv")))
    assert [r["estimate"] for r in auto] == ["without the term", "with it"]
    assert float(auto[1]["limit_cap"]) < float(auto[0]["limit_cap"]) and all(r["status"] == "completed" for r in auto)
    assert auto[0]["cap"] == auto[1]["cap"] == "0.05" and auto[0]["steps"] == auto[1]["steps"]  # dt_max binds
    # Skalak's law has its own term (stepper.SHEARED_C): the comparison takes it out too
    ss.main(["--compare-auto", "geodesic:1@2", "--law", "skalak", "--kt", "0.1", "--out", str(tmp_path / "sk")])
    sk = list(csv.DictReader(open(tmp_path / "sk" / "auto_steps.csv")))
    assert float(sk[1]["limit_cap"]) < 0.5 * float(sk[0]["limit_cap"])
    # a CSV with the early 'extra' column, empty on some rows (rows of two script versions merged), rereads
    with open(tmp_path / "mixed.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["extra", *rows[0]])
        w.writeheader()
        w.writerows([{**rows[0], "extra": "0.5"}, {**rows[1], "extra": ""}])
    ss.main(["--reread", str(tmp_path / "mixed.csv"), "--out", str(tmp_path / "mixed")])
    mixed = list(csv.DictReader(open(tmp_path / "mixed" / "sheared_stiffness.csv")))
    assert "extra" not in mixed[0] and len(mixed) == len(rows)


def test_a_kept_run_file_with_an_older_trace_is_named(tmp_path, capsys):
    """scripts/fine_grids.py keeps run files; one written with another geodesic trace resampling (or none
    recorded) is named in a warning, since a table rebuilt from it mixes D_xy definitions."""
    import h5py

    import fine_grids

    fine_grids.main(["--cases", "neo-hookean:0.1", "--meshes", "geodesic:1", "--t-end", "0.1", "--out", str(tmp_path)])
    assert "warning" not in capsys.readouterr().out
    (h5,) = tmp_path.glob("*.h5")
    with h5py.File(h5, "r+") as f:
        del f.attrs["trace_resample"]
    fine_grids.main(["--cases", "neo-hookean:0.1", "--meshes", "geodesic:1", "--t-end", "0.1", "--out", str(tmp_path)])
    assert "older resampling" in capsys.readouterr().out


def test_geodesic_ladder_script(tmp_path):
    """scripts/geodesic_ladder.py: a ladder halving its differences (r = 0.5) extrapolates to its limit (0.38),
    one whose differences grow reads "not converging", one whose differences alternate in sign and shrink
    converges, a later table's row replaces an earlier one, a level that stopped ends the ladder, and an empty
    late-swing cell or a zero difference is read."""
    import geodesic_ladder

    head = "case,mesh,status,D_inf,theta_inf,D_spread,compressed_area,T_min_late\n"
    a = tmp_path / "a.csv"
    b = tmp_path / "b.csv"
    rows = [("good", s, "completed", D) for s, D in zip((2, 3, 4, 5), (0.40, 0.39, 0.385, 0.3825))]
    rows += [("wrinkles", s, "completed", D) for s, D in zip((2, 3, 4), (0.30, 0.299, 0.296))]
    rows += [("good", 6, "stopped", 0.1)]
    rows += [("alternating", s, "completed", D) for s, D in zip((2, 3, 4, 5), (0.40, 0.38, 0.39, 0.385))]
    a.write_text(head + "".join(f"{c},geodesic:{s},{st},{D},0.13,1e-6,0.3,-0.1\n" for c, s, st, D in rows))
    b.write_text(head + "wrinkles,geodesic:4,completed,0.290,0.14,1e-6,0.6,-0.8\n")
    geodesic_ladder.main(["--tables", f"{a},{b}", "--out", str(tmp_path / "l.md")])
    text = (tmp_path / "l.md").read_text()
    good = next(line for line in text.splitlines() if line.startswith("| good"))
    assert "s = 2-5" in good and "0.38000 ± 2.5e-03" in good and "| 0.50 |" in good
    bad = next(line for line in text.splitlines() if line.startswith("| wrinkles"))
    assert "not converging" in bad and "0.29000" in bad and "0.1400 ± 1e-02" in bad
    alt = next(line for line in text.splitlines() if line.startswith("| alternating"))  # r = -0.5: 0.385 + 0.005 / 3
    assert "| -0.50 |" in alt and "0.38667 ± 1.7e-03" in alt
    (tmp_path / "c.csv").write_text(head + "".join(f"flat,geodesic:{s},completed,0.3,0.1,,0.3,-0.1\n" for s in (2, 3, 4)))
    geodesic_ladder.main(["--tables", str(tmp_path / "c.csv"), "--out", str(tmp_path / "f.md")])  # empty swing, d = 0
    assert "| flat | s = 2-4 |" in (tmp_path / "f.md").read_text()
