"""Numerical stability on stiff and extreme cases: outcome, time steps and cost of each.

Cases (spheres unless said; seed law; energy forces; dt = "auto" unless said):
  large G (G = 1; continued elongation in the seed), stiff membranes (G = 0.0025, 0.001),
  Skalak law with a large area-dilation constant (C/B = 10, 100, and the red-cell value 10^4 for a
  few steps), an oblate spheroid b/c = 3 at theta0 = 0, relaxation to rest after the shear stops,
  a 64x32 grid at small G, fp32 against fp64, and the seed's scheme with and without its smoothing
  (whose effect on D_xy is measured against grid refinement in a second table).
Writes stability_report.md, stability_report.csv, stability_report.png into --out.

    python scripts/stability_report.py --out docs/figures/stability      # ~20 min on 2 CPU cores
    python scripts/stability_report.py --quick --out /tmp/stab            # smoke test
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from warpcapsule import model as mdl
from warpcapsule import scene as sc
from warpcapsule import simulation as sim
from warpcapsule import stepper as stp


def case(name, keys, device="cpu", precision="fp64", note=""):
    d = {}
    for k, v in keys.items():
        s, key = k.split(".")
        d.setdefault(s, {})[key] = v
    d.setdefault("output", {}).setdefault("frames", False)
    scene = sc.from_dict(d)
    m = mdl.Model.from_scene(scene, device=device, precision=precision)
    s = sim.Simulation(m)
    r = s.run()
    dts = np.array(r.dt_history) if r.dt_history else np.array([np.nan])
    est = stp.scene_dt_limit(scene)
    return dict(name=name, scene=scene, status=r.status, reason=r.reason, outcome=",".join(r.outcome), steps=r.steps,
                rejections=r.rejections, wall=r.wall_time, dt_med=float(np.median(dts)), dt_max=float(np.max(dts)),
                estimate=est, D=float(s.series("D_xy")[-1]), t=s.series("t"), Dt=s.series("D_xy"),
                V=float(s.series("volume")[-1]), saw=float(np.max(s.series("sawtooth"))), precision=precision,
                note=note, dt_hist=dts, kt=r.t)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="docs/figures/stability")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    q = a.quick
    g16 = [8, 4] if q else [16, 8]
    g24 = [8, 4] if q else [24, 12]
    T = lambda v: min(v, 0.2) if q else v  # noqa: E731
    dev = a.device
    t0 = time.perf_counter()
    rows = []
    runs = [
        ("large G = 1", {"capsule.grid": g16, "membrane.G": 1.0, "time.t_end": T(20.0), "checks.stop_when_steady": True}),
        ("large G = 1", {"capsule.grid": g24, "membrane.G": 1.0, "time.t_end": T(20.0), "checks.stop_when_steady": True}),
        ("stiff G = 0.0025", {"capsule.grid": g16, "membrane.G": 0.0025, "time.t_end": T(2.0)}),
        ("stiff G = 0.001", {"capsule.grid": g16, "membrane.G": 0.001, "time.t_end": T(1.0)}),
        ("Skalak C/B = 10", {"capsule.grid": g16, "membrane.law": "skalak", "membrane.C": 10.0, "time.t_end": T(3.0)}),
        ("Skalak C/B = 100", {"capsule.grid": g16, "membrane.law": "skalak", "membrane.C": 100.0, "time.t_end": T(1.0)}),
        ("Skalak C/B = 1e4 (red cell)", {"capsule.grid": g16, "membrane.law": "skalak", "membrane.C": 1e4,
                                         "time.t_end": T(0.02)}),
        ("spheroid b/c = 3, theta0 = 0", {"capsule.grid": g16, "capsule.shape": "spheroid", "capsule.aspect": 3.0,
                                          "membrane.G": 0.1, "time.t_end": T(8.0)}),
        ("spheroid b/c = 3, theta0 = 0", {"capsule.grid": g24, "capsule.shape": "spheroid", "capsule.aspect": 3.0,
                                          "membrane.G": 0.1, "time.t_end": T(8.0)}),
        ("relaxation to rest", {"capsule.grid": g16, "membrane.G": 0.1, "flow.schedule": [[0.0, 1.0], [T(2.0), 0.0]],
                                "time.t_end": T(2.0) + (0.1 if q else 12.0)}),
        ("64x32 at small G", {"capsule.grid": [8, 4] if q else [64, 32], "membrane.G": 0.0125, "time.t_end": T(0.5)}),
        ("seed scheme", {"capsule.grid": g16, "membrane.forces": "seed", "time.integrator": "euler", "time.dt": 0.005,
                         "time.t_end": T(4.0)}),
        ("seed scheme, auto dt", {"capsule.grid": g16, "membrane.forces": "seed", "time.t_end": T(4.0)}),
    ]
    for name, keys in runs:
        r = case(name, keys, dev)
        rows.append(r)
        print(f"{name:32s} {r['status']:9s} {r['outcome']:10s} steps {r['steps']:6d} rej {r['rejections']:4d} "
              f"dt {r['dt_med']:.2e} (est {r['estimate']:.2e}) D {r['D']:.4f} {r['wall']:.0f}s {r['reason'][:60]}",
              flush=True)
    for prec in ("fp64", "fp32"):
        r = case(f"precision {prec}", {"capsule.grid": g24, "membrane.G": 0.05, "time.t_end": T(3.0)}, dev, prec)
        rows.append(r)
        print(f"precision {prec}: D {r['D']:.6f} {r['status']} {r['wall']:.0f}s", flush=True)
    # smoothing against refinement (seed scheme, G = 0.05, Euler at dt 0.005 / 0.0025 / 0.00125)
    smooth = []
    for g, dt in (([16, 8], 0.005), ([24, 12], 0.0025), ([32, 16], 0.00125)):
        if q and g[0] > 16:
            continue
        for on in (False, True):
            r = case(f"smoothing {'on' if on else 'off'}", {"capsule.grid": [8, 4] if q else g, "membrane.forces": "seed",
                                                            "time.integrator": "euler", "time.dt": dt, "time.t_end": T(3.0),
                                                            "numerics.smoothing": on, "checks.volume": 0.5}, dev)
            smooth.append((g, on, r))
            print(f"smoothing {on} {g}: {r['status']} D {r['D']:.4f} at kt {r['kt']:.2f} volume {r['V']:.4f}", flush=True)
    write(out, rows, smooth)
    print(f"total {time.perf_counter() - t0:.0f} s")


def write(out, rows, smooth):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    md = ["| case | grid | law | dt | outcome | explicit limit estimate | accepted dt (median, max) | steps | rejections | "
          "wall s | final kt | final D_xy | max sawtooth | note |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    csv = ["case,grid,law,dt,status,outcome,estimate,dt_median,dt_max,steps,rejections,wall,kt,D,sawtooth,reason"]
    p64 = next((r for r in rows if r["name"] == "precision fp64"), None)
    for r in rows:
        s = r["scene"]
        g = f"{s.capsule.grid[0]}x{s.capsule.grid[1]}"
        law = s.membrane.law + (f" C/B={s.membrane.C:g}" if s.membrane.law == "skalak" else "")
        outcome = (f"{r['status']}: {r['outcome']}" if r["status"] == "completed"
                   else "stopped: " + r["reason"].split(";")[0])
        note = ""
        if r["name"] == "precision fp32" and p64:
            note = f"D - D(fp64) = {r['D'] - p64['D']:+.1e}"
        if r["name"].startswith("Skalak C/B = 1e4"):
            note = f"kt = 1 would take {r['wall'] / max(r['kt'], 1e-12):.0f} s here"
        md.append(f"| {r['name']} | {g} | {law} | {s.time.dt} | {outcome} | {r['estimate']:.2e} | "
                  f"{r['dt_med']:.2e}, {r['dt_max']:.2e} | {r['steps']} | {r['rejections']} | {r['wall']:.0f} | "
                  f"{r['kt']:.3g} | {r['D']:.4f} | {r['saw']:.1e} | {note} |")
        csv.append(",".join(str(v) for v in (r["name"], g, law, s.time.dt, r["status"], r["outcome"], r["estimate"],
                                              r["dt_med"], r["dt_max"], r["steps"], r["rejections"], r["wall"], r["kt"],
                                              r["D"], r["saw"], r["reason"].replace(",", ";"))))
    md2 = ["", "Seed scheme with and without its five-point smoothing (G = 0.05, Euler):", "",
           "| grid | smoothing | outcome | final kt | D_xy at the end | volume V/V0 |", "| --- | --- | --- | --- | --- | --- |"]
    for g, on, r in smooth:
        md2.append(f"| {g[0]}x{g[1]} | {'on' if on else 'off'} | {r['status']} {r['reason'].split(';')[0]} | {r['kt']:.2f} | "
                   f"{r['D']:.4f} | {r['V']:.4f} |")
    (out / "stability_report.md").write_text("\n".join(md + md2) + "\n")
    (out / "stability_report.csv").write_text("\n".join(csv) + "\n")
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    for r in rows:
        ax[0].plot(r["t"], r["Dt"], label=f"{r['name']} {r['scene'].capsule.grid[0]}x{r['scene'].capsule.grid[1]}")
        if np.isfinite(r["dt_hist"]).all() and len(r["dt_hist"]) > 1:
            ax[1].semilogy(np.cumsum(r["dt_hist"]), r["dt_hist"], lw=0.8)
    ax[0].set_xlabel("kt")
    ax[0].set_ylabel("D_xy")
    ax[0].legend(fontsize=5)
    ax[1].set_xlabel("kt")
    ax[1].set_ylabel("accepted dt")
    fig.tight_layout()
    fig.savefig(out / "stability_report.png", dpi=130)
    print("\n".join(md + md2))


if __name__ == "__main__":
    main()
