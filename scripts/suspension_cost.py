"""Cost of a suspension step in the sheared periodic box (issue 17's performance targets): RK2 steps per
second for K capsules of one grid at volume fraction phi, for each Fourier part of the Ewald sum,
side by side in one run on one device.

    python scripts/suspension_cost.py --counts 8 --out docs/periodic                       # the CPU
    python scripts/suspension_cost.py --device cuda:0 --counts 8,64,1000 --out susp_gpu     # a GPU

Each case: K neo-Hookean capsules (G = 0.1, latlong 32x16 by default) placed at random without overlap
(warpcapsule.placement.suspension, seed 1) at --phi, fixed RK2 steps of dt = 1e-4 from rest (the
timing does not depend on dt), one warm-up step (compilation) and then --steps steps, the median
wall time per step. The targets of issue 17: on a GPU, 64 capsules of 32x16 at phi = 0.2 at >= 10
RK2 steps/s and 1000 at >= 1. Writes suspension_cost.md and .csv.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import warp as wp

from warpcapsule import model as mdl
from warpcapsule import placement
from warpcapsule import scene as sc
from warpcapsule import simulation as sim

from fine_grids import write_csv


def template(mesh: str) -> dict:
    kind, _, size = mesh.partition(":")
    if kind == "geodesic":
        return {"mesh": "geodesic", "subdivisions": int(size)}
    if kind == "latlong":
        return {"grid": [int(v) for v in size.split("x")]}
    raise SystemExit(f"--mesh {mesh!r}: latlong:NxM or geodesic:S")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--counts", default="8", help="capsule counts K,...")
    ap.add_argument("--phi", type=float, default=0.2)
    ap.add_argument("--mesh", default="latlong:32x16")
    ap.add_argument("--fourier", default="finufft,spectral", help="Fourier parts side by side (domain.ewald_fourier)")
    ap.add_argument("--tol", type=float, default=1e-6, help="domain.ewald_tol")
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--out", default="suspension_cost")
    a = ap.parse_args(argv)
    wp.init()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for K in (int(v) for v in a.counts.split(",")):
        d = placement.suspension(K, a.phi, seed=1, template=template(a.mesh),
                                 membrane={"law": "neo-hookean", "G": 0.1},
                                 time={"integrator": "rk2", "dt": 1e-4, "t_end": 1.0, "check_dt": False},
                                 output={"frames": False})
        for fourier in a.fourier.split(","):
            d["domain"].update({"ewald_fourier": fourier, "ewald_tol": a.tol})
            try:
                m = mdl.Model.from_scene(sc.from_dict(d), device=a.device)
            except sc.SceneError as e:  # e.g. FINUFFT not installed here
                print(f"K = {K} {fourier}: skipped ({e})", flush=True)
                continue
            s = sim.Simulation(m, checks=[])
            m.flow.set_time(0.0)
            s._advance(1e-4)  # compile
            ts = []
            for _ in range(a.steps):
                wp.synchronize_device(a.device)
                t0 = time.perf_counter()
                s._advance(1e-4)
                wp.synchronize_device(a.device)
                ts.append(time.perf_counter() - t0)
            t = float(np.median(ts))
            ew = m.velocity().far.ewald
            row = dict(K=K, mesh=a.mesh, nodes=m.n_nodes, phi=a.phi, box=round(d["domain"]["box"][0], 3),
                       fourier=ew.fourier_method, tol=a.tol, rc=round(ew.rc, 3),
                       grid="x".join(map(str, ew.grid_m if ew.fourier_method == "spectral" else ew.n_modes)),
                       ms_per_step=1e3 * t, steps_per_s=1.0 / t, device=str(wp.get_device(a.device)))
            rows.append(row)
            print(row, flush=True)
    write_csv(out / "suspension_cost.csv", rows)
    dev = wp.get_device(a.device)
    lines = [f"# Suspension RK2 step in the sheared periodic box ({dev}{' ' + dev.name if dev.is_cuda else ''}, fp64, "
             f"phi = {a.phi:g}, ewald_tol = {a.tol:g})", "",
             "| K | mesh | nodes | box (a) | Fourier part | rc | modes / grid | ms per step | RK2 steps/s |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        lines.append(f"| {r['K']} | {r['mesh']} | {r['nodes']} | {r['box']} | {r['fourier']} | {r['rc']} | {r['grid']} | "
                     f"{r['ms_per_step']:.1f} | {r['steps_per_s']:.2f} |")
    (out / "suspension_cost.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
