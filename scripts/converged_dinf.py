"""Converged steady deformation D_inf of spherical capsules (seed law) with the stable scheme.

For each G and grid of the ladder: run to kt = --t-end with RK2 at half the estimated explicit
limit (at most 0.01), then report D_inf and theta_inf (means over the last 2 kt), their spread over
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

from warpcapsule import model as mdl
from warpcapsule.convergence import richardson
from warpcapsule import scene as sc
from warpcapsule import simulation as sim
from warpcapsule import stepper as stp

SEED_DINF = {0.05: 0.27, 0.1: 0.40, 0.2: 0.53}


def run(G, grid, t_end, device, dt_max=0.01):
    dt = min(dt_max, 0.5 * stp.explicit_dt_limit(grid[0], grid[1], G))
    steps = int(np.ceil(t_end / dt))
    dt = t_end / steps
    scene = sc.from_dict({"capsule": {"grid": list(grid)}, "membrane": {"G": G},
                          "time": {"dt": dt, "t_end": t_end},
                          "output": {"every": max(1, int(round(0.05 / dt))), "frames": False}})
    m = mdl.Model.from_scene(scene, device=device)
    s = sim.Simulation(m, frame_checks=[sim.deformation_limit(0.95)])
    r = s.run()
    t, D, th, V, saw = (s.series(k) for k in ("t", "D_xy", "theta", "volume", "sawtooth"))
    w = t >= t[-1] - 2.0
    return dict(G=G, grid=grid, dt=dt, status=r.status, reason=r.reason, wall=r.wall_time, steps=r.steps,
                D=float(D[w].mean()), D_spread=float(D[w].max() - D[w].min()), theta=float(th[w].mean() / np.pi),
                vol=float(V[-1] - 1.0), saw=float(saw.max()), t=t, Dt=D)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--G", default="0.05,0.1,0.2")
    ap.add_argument("--grids", default="16x8,24x12,32x16")
    ap.add_argument("--t-end", type=float, default=10.0)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default="docs/figures/dinf")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    grids = sc.parse_grids(a.grids)
    res = []
    t0 = time.perf_counter()
    for G in (float(v) for v in a.G.split(",")):
        for g in grids:
            r = run(G, g, a.t_end, a.device)
            res.append(r)
            print(f"G={G:<5} {g[0]}x{g[1]}: {r['status']} D_inf={r['D']:.4f} (spread {r['D_spread']:.1e}) "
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
        lim, p = richardson([r["D"] for r in rs], [1.0 / r["grid"][0] for r in rs])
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
