"""A cluster of capsules on a cubic lattice in simple shear, run with the near field between capsules on
(issue 16: "64 capsules of 32x16 for kt = 5 with the near field on"): wall time, steps, the cost of an
evaluation's pass between capsules, and what the capsules did.

    python scripts/cluster_run.py --count 8 --mesh latlong:16x8 --t-end 0.5 --out /tmp/cluster    # CPU
    python scripts/cluster_run.py --device cuda:0 --count 64 --mesh latlong:32x16 --t-end 5 --out DIR

K neo-Hookean capsules (--G, default 0.1) at the first K sites of a cubic lattice whose neighbours are
--gap apart at rest (warpcapsule.placement.lattice_centers, as scripts/benchmark.py part C), dt =
"auto", frames every --frame-dt kt, output.stresslet on (the set's Sigma_xy, N1, N2). The gap check
(checks.gap) is on: a run that brings two surfaces closer than the quadrature resolves stops with
its reason, and that is reported. Writes cluster.md and cluster.csv: per run the status, steps, wall
time (and that over the evaluations: everything a step does, its checks and frames included, not the
evaluation alone, which scripts/benchmark.py part C times), the smallest gap over the frames (a), the
most other-capsule triangles a node corrected for at the last evaluation, per-capsule D_xy at the last
frame (mean, min, max), the change of the centroids' spread in y (migration across the shear), and the
set's particle stress at the last frame.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from warpcapsule import model as mdl
from warpcapsule import output, placement
from warpcapsule import scene as sc
from warpcapsule import simulation as sim

from fine_grids import write_csv
from suspension_cost import template


def cluster_scene(count: int, mesh: str, gap: float, G: float, t_end: float, frame_dt: float):
    centers = placement.lattice_centers(count, gap)
    return sc.from_dict({"capsule": [{**template(mesh), "center": [float(v) for v in c]} for c in centers],
                         "membrane": {"law": "neo-hookean", "G": G},
                         "time": {"dt": "auto", "t_end": t_end},
                         "output": {"interval": frame_dt, "stresslet": True, "xdmf": False}})


def run_one(count, mesh, gap, G, t_end, frame_dt, device, out: Path) -> dict:
    scene = cluster_scene(count, mesh, gap, G, t_end, frame_dt)
    path = out / f"cluster_{count}_{mesh.replace(':', '_')}_G{G:g}.h5"
    path.unlink(missing_ok=True)
    t0 = time.perf_counter()
    m = mdl.Model.from_scene(scene, device=device)
    s = sim.Simulation(m, path=path)
    setup = time.perf_counter() - t0
    r = s.run()
    run = output.read_run(path)
    dg = run.diagnostics
    gap_a = np.asarray(dg.get("gap", np.full((1, count), np.nan)), float)
    D = np.asarray(dg["D_xy"], float)
    cen = np.asarray(dg["centroid"], float) if "centroid" in dg else None
    row = dict(capsules=count, mesh=mesh, nodes=m.n_nodes, G=G, gap0=gap, status=r.status, reason=r.reason[:160],
               kt=round(r.t, 4), steps=r.steps, evaluations=r.evaluations, setup_s=round(setup, 2),
               wall_s=round(r.wall_time, 2), ms_per_evaluation=round(1e3 * r.wall_time / max(1, r.evaluations), 3),
               min_gap=float(np.nanmin(gap_a)), D_mean=float(D[-1].mean()), D_min=float(D[-1].min()),
               D_max=float(D[-1].max()),
               y_spread=float(np.ptp(cen[-1][:, 1]) - np.ptp(cen[0][:, 1])) if cen is not None else float("nan"))
    cross = s.velocity.cross
    row["max_near_triangles"] = int(cross.outputs["count"].numpy().max()) if cross is not None else 0
    for k in ("Sxy_set", "N1_set", "N2_set"):
        if k in dg:
            row[k] = float(np.asarray(dg[k], float).ravel()[-1])
    return row


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--count", default="8", help="capsule counts, comma-separated")
    ap.add_argument("--mesh", default="latlong:16x8", help="latlong:NxM or geodesic:S")
    ap.add_argument("--gap", type=float, default=0.3, help="the lattice neighbours' gap at rest (a)")
    ap.add_argument("--G", type=float, default=0.1)
    ap.add_argument("--t-end", type=float, default=5.0)
    ap.add_argument("--frame-dt", type=float, default=0.25)
    ap.add_argument("--out", default="cluster")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for k in (int(v) for v in a.count.split(",")):
        rows.append(run_one(k, a.mesh, a.gap, a.G, a.t_end, a.frame_dt, a.device, out))
        print(rows[-1], flush=True)
    write_csv(out / "cluster.csv", rows)
    md = [f"# A lattice cluster in shear ({a.device}; scripts/cluster_run.py --mesh {a.mesh} --gap {a.gap:g} --G {a.G:g} "
          f"--t-end {a.t_end:g})", "",
          "| capsules | nodes | status | kt | steps | evaluations | setup s | wall s | wall ms / evaluation (all of a step) | "
          "smallest gap (a) | most near triangles per node (last evaluation) | D_xy last (mean, min, max) | "
          "y spread change (a) |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        md.append(f"| {r['capsules']} | {r['nodes']} | {r['status']} | {r['kt']:g} | {r['steps']} | {r['evaluations']} | "
                  f"{r['setup_s']:.1f} | {r['wall_s']:.1f} | {r['ms_per_evaluation']:.2f} | {r['min_gap']:.4f} | "
                  f"{r['max_near_triangles']} | {r['D_mean']:.4f}, {r['D_min']:.4f}, {r['D_max']:.4f} | {r['y_spread']:.3f} |")
        if r["reason"]:
            md.append(f"|  | stop: {r['reason']} | | | | | | | | | | | |")
    (out / "cluster.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
