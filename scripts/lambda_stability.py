"""The explicit step's stiff modes against the viscosity ratio: spectral radius of the velocity linearised
about the unstressed sphere, flow off, for lambda != 1 (the GMRES path) beside lambda = 1.

    python scripts/lambda_stability.py --meshes geodesic:2,geodesic:3 --bendings 0,0.1 --lams 0.2,1,2,5,10,100 \
        --out geo
    python scripts/lambda_stability.py --meshes latlong:16x8,latlong:24x12 --bendings 0 --lams 0.01,0.05,0.2,0.5,5 --out ll
    python scripts/lambda_stability.py --reread geo/lambda_stability.csv,ll/lambda_stability.csv --out docs/lambda
    python scripts/lambda_stability.py --radius arpack --lams 1 --bendings 0,0.01 \
        --meshes geodesic:1,geodesic:2,geodesic:3,geodesic:4,geodesic:5 --out fine     # the fine grids

A short membrane mode of wavenumber q between the outer fluid (mu) and the inner one (lam mu) has the
mobility 1 / (2 mu (1 + lam) q), 2 / (1 + lam) times the lambda = 1 one, so its rate, and the spectral
radius rho that limits an explicit step, should scale by 2 / (1 + lam). Each row gives the measured
rho_lam / rho_1 and c = (rho_lam / rho_1) (1 + lam) / 2 (1 for the force sheet), the largest real part
(a growing mode would be > 0: none), and the estimate's factor of `stepper.scene_dt_limit` against the
measured rho_1 / rho_lam (the factor must not exceed it), and the estimate over the rest state's RK2 limit
r / rho (above 1: the estimate admits a step the rest state cannot take). Neo-Hookean G = 0.1; bending with
numerics.bending_step = "explicit" (the bending modes in the spectrum). Writes OUT/lambda_stability.md, .csv.

--radius dense (the default) forms the Jacobian (6n velocity evaluations) and takes all its eigenvalues;
--radius arpack finds the few of largest magnitude from Jacobian-vector products (stability.spectral_radius,
two evaluations each, some 40-200 products; 1661 on geodesic s = 4 at --tol 1e-6), which reaches the fine grids (geodesic s = 4, 5; latlong
128 x 64) on a CPU; its max Re sigma is over those few only. With no bending and lambda = 1 the margin
column is the measured c_rho over the one the estimate uses (components/forces.py c_rho): its trend with
refinement says whether the estimate stays safe on grids finer than those it was measured on.
--sheared T linearises at the shape after kt = T of shear instead (is the rest state the stiffest?).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from warpcapsule import model as mdl
from warpcapsule import scene as sc
from warpcapsule import stability, stepper

from fine_grids import mesh_keys, write_csv


def scene_of(ms: str, beta: float, lam: float, G: float):
    return sc.default().replace(**{"membrane.law": "neo-hookean", "membrane.G": G, "membrane.bending": beta,
                                   "flow.viscosity_ratio": lam, "numerics.bending_step": "explicit",
                                   "time.integrator": "rk2", "time.dt": 1e-3, "time.check_dt": False,  # no step taken
                                   **mesh_keys(ms)})


def sheared_shape(scene, t_end: float) -> np.ndarray:
    """The node positions after kt = t_end of the scene's shear (dt = "auto"), for a linearisation there."""
    from warpcapsule import simulation

    run = scene.replace(**{"time.integrator": "rk23", "time.dt": "auto", "time.t_end": t_end, "output.frames": False})
    s = simulation.Simulation(mdl.Model.from_scene(run))
    r = s.run()
    if r.status != "completed":
        raise SystemExit(f"lambda_stability --sheared {t_end:g}: the shear run {r.status} at kt {r.t:.3g}: {r.reason}")
    return s.state.x.numpy().astype(np.float64)


def estimates(rows: list, G: float):
    """The estimate columns of each row from today's stepper.scene_dt_limit (the spectra are not recomputed)."""
    for r in rows:
        r["estimate"] = stepper.scene_dt_limit(scene_of(r["mesh"], r["bending"], r["lam"], G))
        r["margin"] = r["estimate"] * r["rho"] / stepper.REAL_AXIS_LIMIT["rk2"]
    for r in rows:
        one = next((q for q in rows if q["mesh"] == r["mesh"] and q["bending"] == r["bending"] and q["lam"] == 1.0
                    and q.get("sheared", 0.0) == r.get("sheared", 0.0)), None)
        if one is None:
            raise SystemExit(f"lambda_stability: no lambda = 1 row for {r['mesh']}, beta = {r['bending']:g} (each set needs one)")
        r["ratio"] = r["rho"] / one["rho"]
        r["c"] = r["ratio"] * (1.0 + r["lam"]) / 2.0
        r["estimate_factor"] = r["estimate"] / one["estimate"]
        r["allowed_factor"] = one["rho"] / r["rho"]


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--meshes", default="geodesic:2")
    ap.add_argument("--bendings", default="0,0.1", help="membrane.bending values (beta)")
    ap.add_argument("--lams", default="0.2,1,5")
    ap.add_argument("--G", type=float, default=0.1)
    ap.add_argument("--radius", choices=("dense", "arpack"), default="dense",
                    help="dense: every eigenvalue of the formed Jacobian; arpack: the largest few, matrix-free")
    ap.add_argument("--tol", type=float, default=1e-6, help="--radius arpack: ARPACK's relative tolerance (the fine "
                    "grids' fastest modes cluster: geodesic s = 4 took 1661 products at 1e-6)")
    ap.add_argument("--sheared", type=float, default=0.0, help="linearise at the shape after this kt of shear (a run "
                    "with dt = auto first; the flow's own Jacobian, of size k, left out) instead of at rest")
    ap.add_argument("--reread", default=None,
                    help="CSV,... of earlier runs: their spectra with the estimate columns recomputed (no new spectra)")
    ap.add_argument("--out", default="lambda_stability")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    lams = sorted({1.0, *(float(v) for v in a.lams.split(","))})
    rows = []
    if a.reread:
        import csv

        for f in a.reread.split(","):
            for r in csv.DictReader(open(f)):
                if float(r.get("G", a.G)) != a.G:
                    raise SystemExit(f"lambda_stability --reread: {f} has G = {r['G']}, not --G {a.G:g}")
                rows.append(dict(mesh=r["mesh"], bending=float(r["bending"]), lam=float(r["lam"]), rho=float(r["rho"]),
                                 max_real=float(r["max_real"]), wall_s=float(r["wall_s"]), G=a.G,
                                 nodes=int(r.get("nodes") or 0), products=int(r.get("products") or 0),
                                 radius=r.get("radius") or "dense", sheared=float(r.get("sheared") or 0.0)))
    else:
        for ms in a.meshes.split(","):
            for beta in (float(v) for v in a.bendings.split(",")):
                for lam in lams:
                    t0 = time.perf_counter()
                    m = mdl.Model.from_scene(scene_of(ms, beta, lam, a.G))
                    x = sheared_shape(m.scene, a.sheared) if a.sheared > 0 else None
                    if a.radius == "arpack":
                        r = stability.spectral_radius(m, x=x, tol=a.tol)
                        rho, max_real, products = r.rho_G / a.G, r.max_real / a.G, r.matvecs
                    else:
                        ev = np.linalg.eigvals(stability.linearised_velocity(m, x=x))
                        rho, max_real, products = float(np.abs(ev).max()), float(ev.real.max()), 0
                    rows.append(dict(mesh=ms, bending=beta, lam=lam, rho=rho, max_real=max_real, nodes=m.n_nodes,
                                     products=products, wall_s=time.perf_counter() - t0, G=a.G, radius=a.radius,
                                     sheared=a.sheared))
                    print(rows[-1], flush=True)
                    write_csv(out / "lambda_stability.csv", rows)  # after each: a long run keeps what it measured
    estimates(rows, a.G)
    write_csv(out / "lambda_stability.csv", rows)
    lines = [f"# Spectral radius against lambda (neo-Hookean G = {a.G:g}, flow off; at rest or a sheared shape)", "",
             "| mesh | nodes | shape | beta | lambda | rho (k) | rho / rho_1 | 2 / (1 + lambda) | c | max Re sigma | "
             "estimate factor | measured rho_1 / rho | estimate / (r / rho) | radius (products) | s |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        how = f"arpack ({r['products']})" if r["radius"] == "arpack" else "dense"
        shape = f"kt {r['sheared']:g} of shear" if r.get("sheared") else "rest"
        lines.append(f"| {r['mesh']} | {r['nodes'] or ''} | {shape} | {r['bending']:g} | {r['lam']:g} | {r['rho']:.4g} | "
                     f"{r['ratio']:.4f} | {2 / (1 + r['lam']):.4f} | {r['c']:.3f} | {r['max_real']:.1e} | "
                     f"{r['estimate_factor']:.3f} | {r['allowed_factor']:.3f} | {r['margin']:.3f} | {how} | "
                     f"{r['wall_s']:.0f} |")
    (out / "lambda_stability.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
