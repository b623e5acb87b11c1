"""Converged steady deformation D_inf of spherical capsules (seed law) with the stable scheme.

For each G and grid of the ladder: run to kt = --t-end with RK2 at half the estimated explicit
limit (at most 0.01), every run a point of one sweep (warpcapsule.sweep: on a Dask LocalCluster when
Dask is installed, resumable, the run files kept under OUT/runs), then report D_inf and theta_inf (means over the last 2 kt), their spread over
that window (steadiness), the volume drift, the grid-to-grid change and a Richardson estimate
of the limit with the observed order. Writes dinf.md, dinf.csv, dinf.png into --out.

    python scripts/converged_dinf.py --grids 16x8,24x12,32x16 --out docs/figures/dinf          # CPU, ~1 h
    python scripts/converged_dinf.py --device cuda:0 --grids 32x16,48x24,64x32 --out /tmp/dinf
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from warpcapsule import scene as sc
from warpcapsule import stepper as stp
from warpcapsule import sweep
from warpcapsule.convergence import richardson
from warpcapsule.output import read_run

SEED_DINF = {0.05: 0.27, 0.1: 0.40, 0.2: 0.53}


def scene_for(G, grid, t_end, dt_max=0.01):
    dt = min(dt_max, 0.5 * stp.explicit_dt_limit(grid[0], grid[1], G))
    steps = int(np.ceil(t_end / dt))
    dt = t_end / steps
    return sc.from_dict({"capsule": {"grid": list(grid)}, "membrane": {"G": G},
                         "time": {"dt": dt, "t_end": t_end, "integrator": "rk2"},
                         "output": {"every": max(1, int(round(0.05 / dt))), "frames": False}})


def result(G, grid, scene, path: Path, row: dict):
    """The table's numbers from a point's file (warpcapsule.sweep ran it)."""
    r = read_run(path)
    t, D, th, V, saw = r.t, r.D_xy, r.theta, r.volume, r.diagnostics["sawtooth"]
    w = t >= t[-1] - 2.0
    return dict(G=G, grid=grid, dt=scene.time.dt, status=row["status"], reason=row.get("reason", ""), wall=row["wall"],
                steps=row["steps"], D=float(D[w].mean()), D_spread=float(D[w].max() - D[w].min()),
                theta=float(th[w].mean() / np.pi), vol=float(V[-1] - 1.0), saw=float(np.max(saw)), t=t, Dt=D)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--G", default="0.05,0.1,0.2")
    ap.add_argument("--grids", default="16x8,24x12,32x16")
    ap.add_argument("--t-end", type=float, default=10.0)
    ap.add_argument("--device", default="cpu", help="cpu, or cuda (one Dask worker per card)")
    ap.add_argument("--workers", type=int, default=None, help="Dask workers (default: one per core or card; 0: in "
                    "this process, one run after another)")
    ap.add_argument("--out", default="docs/figures/dinf")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    grids = sc.parse_grids(a.grids)
    t0 = time.perf_counter()
    cases = [(float(G), g) for G in a.G.split(",") for g in grids]
    scenes = [scene_for(G, g, a.t_end) for G, g in cases]
    # every run is one point of a sweep (warpcapsule.sweep): in parallel, resumable, files under out/runs
    sw = sweep.Sweep.from_scenes(scenes, {"G": [G for G, _ in cases], "grid": [f"{g[0]}x{g[1]}" for _, g in cases]},
                                 name="converged_dinf", outputs=("D_inf", "status", "reason", "wall", "steps"), window=2.0)
    rows = sweep.run_sweep(sw, out / "runs", echo=print, workers=a.workers, device=a.device.split(":")[0])
    res = [result(G, g, s, out / "runs" / row["file"], row) for (G, g), s, row in zip(cases, scenes, rows)]
    for r in res:
        g = r["grid"]
        print(f"G={r['G']:<5} {g[0]}x{g[1]}: {r['status']} D_inf={r['D']:.4f} (spread {r['D_spread']:.1e}) "
              f"theta={r['theta']:.4f}pi vol drift {r['vol']:+.1e} dt={r['dt']:.4g} {r['wall']:.0f}s", flush=True)
    rows = ["| G | grid | dt | D_inf | spread (last 2 kt) | theta_inf / pi | change vs previous grid | volume drift | "
            "max sawtooth | outcome | wall s |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    csv = ["G,grid,dt,D_inf,spread,theta_over_pi,volume_drift,sawtooth,status,wall,device"]
    summary = ["", "| G | Richardson D_inf | observed order | finest-grid error estimate | seed (paper) | 25G/4 |",
               "| --- | --- | --- | --- | --- | --- |"]
    for G in sorted({r["G"] for r in res}):
        rs = [r for r in res if r["G"] == G]
        prev = None
        for r in rs:
            ch = f"{100 * (r['D'] / prev - 1):+.2f} %" if prev else ""
            outcome = r["status"] if r["status"] == "completed" else r["reason"].split(";")[0]
            rows.append(f"| {G:g} | {r['grid'][0]}x{r['grid'][1]} | {r['dt']:.4g} | {r['D']:.4f} | {r['D_spread']:.1e} | "
                        f"{r['theta']:.4f} | {ch} | {r['vol']:+.1e} | {r['saw']:.1e} | {outcome} | {r['wall']:.0f} |")
            csv.append(f"{G},{r['grid'][0]}x{r['grid'][1]},{r['dt']},{r['D']},{r['D_spread']},{r['theta']},{r['vol']},"
                       f"{r['saw']},{r['status']},{r['wall']},{a.device}")
            prev = r["D"]
        if len(rs) >= 3:
            lim, p = richardson([r["D"] for r in rs], [1.0 / r["grid"][0] for r in rs])
        else:  # Richardson needs three grids: the summary row says n/a (nan)
            lim, p = float("nan"), float("nan")
        err = abs(rs[-1]["D"] - lim) if np.isfinite(lim) else float("nan")
        summary.append(f"| {G:g} | {lim:.4f} | {p:.2f} | {err:.1e} | {SEED_DINF.get(G, float('nan')):.2f} | {25 * G / 4:.4f} |")
    text = f"device {a.device}, kt_end = {a.t_end}, seed law, energy forces, RK2\n\n" + "\n".join(rows + summary) + "\n"
    (out / "dinf.md").write_text(text)
    (out / "dinf.csv").write_text("\n".join(csv) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for r in res:
        ax.plot(r["t"], r["Dt"], label=f"G={r['G']:g} {r['grid'][0]}x{r['grid'][1]}", lw=1)
    ax.set_xlabel("kt")
    ax.set_ylabel("D_xy")
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "dinf.png", dpi=130)
    print(text)
    print(f"total {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
