"""Dilute-suspension rheology and membrane failure indicators against G (seed §4.5-§4.7, Fig. 9, 11).

For G = 0.0125, 0.025, 0.05, 0.1, 0.2 (spheres, seed law, stable scheme): run with fields, stresslet
and tank-treading on, and tabulate the late-time (last kt) values of
  Sigma_xy / Sigma^S, N1 / Sigma^S and N2 / Sigma^S (beside the O(G) theory, theory.steady_rheology: 19.0 G, -4.143 G;
  the seed quotes 14.86 G for N1), theta (beside pi/4 - 6.0625 G), [mu] = 2.5 Sigma_xy/Sigma^S,
  T' (from the trace velocity, and from the markers), the mean tangential speed,
  the largest principal tension on the membrane and where it is, the smallest thickness h'/h and where,
with positions given as the angle in the xy-plane from the capsule's major axis (counterclockwise)
and the elevation from the xy-plane. Every G is a point of one sweep (warpcapsule.sweep: a Dask
LocalCluster when Dask is installed, resumable, run files under OUT/runs). Writes rheology.md, rheology.csv, rheology.png into --out.

    python scripts/rheology_sweep.py --grid 24x12 --out docs/figures/rheology      # ~10 min on 2 CPU cores
    python scripts/rheology_sweep.py --quick --out /tmp/rheo                         # smoke test
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import h5py
import numpy as np

from warpcapsule import analysis
from warpcapsule import scene as sc
from warpcapsule import stepper as stp
from warpcapsule import sweep
from warpcapsule import theory

G_VALUES = (0.0125, 0.025, 0.05, 0.1, 0.2)


def where(x, k, theta, centroid):
    """Angle from the major axis in the xy-plane (in units of pi) and elevation (degrees) of node k."""
    r = x[k] - centroid
    az = np.arctan2(r[1], r[0]) - theta
    az = (az + np.pi) % (2 * np.pi) - np.pi
    el = np.degrees(np.arctan2(r[2], np.hypot(r[0], r[1])))
    return az / np.pi, el


def scene_for(G, grid, t_end):
    dt = min(0.01, 0.5 * stp.explicit_dt_limit(grid[0], grid[1], G))
    steps = int(np.ceil(t_end / dt))
    dt = t_end / steps
    every = max(1, int(round(0.1 / dt)))
    return sc.from_dict({"capsule": {"grid": list(grid)}, "membrane": {"G": G},
                         "time": {"dt": dt, "t_end": t_end, "integrator": "rk2"},
                         "output": {"every": every, "fields": True, "stresslet": True, "tank_treading": True}})


def result(G, grid, dt, path: Path, row: dict):
    """The table's numbers from a point's file (warpcapsule.sweep ran it)."""
    with h5py.File(path, "r") as f:
        d = {k: f["diagnostics"][k][...] for k in f["diagnostics"]}
        t = d["t"]
        fr = f["frames"]
        x = fr["x"][-1]
        Tmax = fr["T_max"][-1]
        thick = fr["thickness"][-1]
        mt = fr["t"][...]
        ma = fr["marker_angle"][...]
        tr_ang = fr["trace_angle"][-1]
        tr_T2 = fr["trace_T2"][-1]
        tr_T1 = fr["trace_T1"][-1]
        tr_h = fr["trace_thickness"][-1]
    w = t >= t[-1] - 1.0
    col = lambda k: d[k][:, 0] if d[k].ndim == 2 else d[k]  # noqa: E731
    theta = float(col("theta")[-1])
    cen = d["centroid"][-1, 0] if d["centroid"].ndim == 3 else d["centroid"][-1]
    kT, kh = int(np.argmax(Tmax)), int(np.argmin(thick))
    rel = lambda a: float(((a - theta + np.pi) % (2 * np.pi) - np.pi) / np.pi)  # noqa: E731  from the major axis
    k2, k1, kth = int(np.argmax(tr_T2)), int(np.argmax(tr_T1)), int(np.argmin(tr_h))
    res = dict(G=G, grid=grid, dt=dt, status=row["status"], wall=row["wall"], t=t,
               D=float(col("D_xy")[w].mean()), theta=theta / np.pi,
               Sxy=float(col("Sxy")[w].mean()), N1=float(col("N1")[w].mean()), N2=float(col("N2")[w].mean()),
               Sxy_spread=float(np.ptp(col("Sxy")[w])), AB=float(col("stresslet_AB")[-1]),
               Tp=float(col("T_prime")[w].mean()), Tp_markers=analysis.marker_period(mt, ma),
               ut=float(col("u_t_mean")[w].mean()),
               Tmax=float(Tmax[kT]), Tmax_at=where(x, kT, theta, cen), hmin=float(thick[kh]),
               hmin_at=where(x, kh, theta, cen), series={k: col(k) for k in ("Sxy", "N1", "N2")},
               trT2=float(tr_T2[k2]), trT2_at=rel(tr_ang[k2]), trT1=float(tr_T1[k1]), trT1_at=rel(tr_ang[k1]),
               trh=float(tr_h[kth]), trh_at=rel(tr_ang[kth]))
    return res


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--grid", default="24x12")
    ap.add_argument("--t-end", type=float, default=8.0)
    ap.add_argument("--device", default="cpu", help="cpu, or cuda (one Dask worker per card)")
    ap.add_argument("--workers", type=int, default=None, help="Dask workers (default: one per core or card; 0: in "
                    "this process, one run after another)")
    ap.add_argument("--out", default="docs/figures/rheology")
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    grid, = sc.parse_grids(a.grid, "--grid")
    Gs = (0.05, 0.2) if a.quick else G_VALUES
    t_end = 0.5 if a.quick else a.t_end
    if a.quick:
        grid = (8, 4)
    t0 = time.perf_counter()
    scenes = [scene_for(G, grid, t_end) for G in Gs]
    # every G is one point of a sweep (warpcapsule.sweep): in parallel, resumable, files under out/runs
    sw = sweep.Sweep.from_scenes(scenes, {"G": list(Gs)}, name="rheology_sweep",
                                 outputs=("D_inf", "status", "reason", "wall", "steps"))
    rows = sweep.run_sweep(sw, out / "runs", echo=print, workers=a.workers, device=a.device.split(":")[0])
    res = [result(G, grid, s.time.dt, out / "runs" / row["file"], row) for G, s, row in zip(Gs, scenes, rows)]
    for r in res:
        G = r["G"]
        print(f"G={G:<7} D={r['D']:.4f} Sxy={r['Sxy']:.4f} N1={r['N1']:.4f} N2={r['N2']:.4f} T'={r['Tp']:.3f} "
              f"({r['wall']:.0f} s)", flush=True)
    rows = ["| G | D_xy | theta/pi | O(G): theta/pi | Sigma_xy/Sigma^S | [mu] | N1/Sigma^S | O(G): N1 | N2/Sigma^S | "
            "O(G): N2 | T' (velocity) | "
            "T' (markers) | mean u_t | max tension (az/pi from major axis, elevation deg) | min h'/h (az/pi, elev) | "
            "trace: max T1 (az/pi) | trace: max T2 (az/pi) | trace: min h'/h (az/pi) | |A-B|/|B| |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    csv = ["G,D,theta_over_pi,theta_over_pi_OG,Sxy,intrinsic_viscosity,N1,N1_OG,N2,N2_OG,T_prime,T_prime_markers,u_t,T_max,"
           "T_max_az,T_max_el,h_min,h_min_az,h_min_el,trace_T1_max,trace_T1_az,trace_T2_max,trace_T2_az,trace_h_min,"
           "trace_h_az,stresslet_AB,grid,dt"]
    for r in res:
        th = theory.steady_rheology(r["G"])  # O(G): a guide at small G only
        th_theta = 0.25 + th["dtheta"] / np.pi
        rows.append(f"| {r['G']:g} | {r['D']:.4f} | {r['theta']:.4f} | {th_theta:.4f} | {r['Sxy']:.4f} | "
                    f"{2.5 * r['Sxy']:.3f} | {r['N1']:.4f} | {th['N1']:.4f} | {r['N2']:.4f} | {th['N2']:.4f} | "
                    f"{r['Tp']:.3f} | {r['Tp_markers']:.3f} | "
                    f"{r['ut']:.3f} | {r['Tmax']:.3f} ({r['Tmax_at'][0]:+.2f}, {r['Tmax_at'][1]:+.0f}) | "
                    f"{r['hmin']:.4f} ({r['hmin_at'][0]:+.2f}, {r['hmin_at'][1]:+.0f}) | {r['trT1']:.3f} ({r['trT1_at']:+.2f}) | "
                    f"{r['trT2']:.3f} ({r['trT2_at']:+.2f}) | {r['trh']:.4f} ({r['trh_at']:+.2f}) | {r['AB']:.1e} |")
        csv.append(",".join(str(v) for v in (r["G"], r["D"], r["theta"], th_theta, r["Sxy"], 2.5 * r["Sxy"], r["N1"],
                                              th["N1"], r["N2"], th["N2"], r["Tp"], r["Tp_markers"], r["ut"], r["Tmax"], *r["Tmax_at"],
                                              r["hmin"], *r["hmin_at"], r["trT1"], r["trT1_at"], r["trT2"], r["trT2_at"],
                                              r["trh"], r["trh_at"], r["AB"], f"{grid[0]}x{grid[1]}", r["dt"])))
    head = (f"spheres, seed law, energy forces, grid {grid[0]}x{grid[1]}, RK2, dt = min(0.01, half the explicit "
            f"limit), late-time means over the last kt of kt = {t_end:g}")
    (out / "rheology.md").write_text(head + "\n\n" + "\n".join(rows) + "\n")
    (out / "rheology.csv").write_text("\n".join(csv) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(13, 4))
    for r in res:
        for a_, k in zip(ax, ("Sxy", "N1", "N2")):
            a_.plot(r["t"], r["series"][k], label=f"G={r['G']:g}")
        tt = np.linspace(0, r["t"][-1], 200)
        rt = theory.rotation_theory(tt, r["G"])
        c = ax[0].lines[-1].get_color()
        ax[0].plot(tt, rt["Sxy"], ":", color=c, lw=0.8)
        ax[1].plot(tt, rt["N1"], ":", color=c, lw=0.8)
        ax[2].hlines(theory.steady_rheology(r["G"])["N2"], 0.5 * tt[-1], tt[-1], color=c, ls=":", lw=0.8)
    for a_, k in zip(ax, ("Sigma_xy", "N1", "N2")):
        a_.set_xlabel("kt")
        a_.set_ylabel(f"{k} / Sigma^S_xy")
    ax[0].legend(fontsize=7)
    fig.suptitle("Fig. 11: particle stress (dotted: the small-deformation theory, order 1 for Sigma_xy, O(G) for N1, "
                 "steady O(G) for N2)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "rheology.png", dpi=130)
    print((out / "rheology.md").read_text())
    print(f"total {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
