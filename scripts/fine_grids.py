"""Fine grids that run: the seed's cases on both mesh families, to kt = 10, resumable across calls.

    python scripts/fine_grids.py --device cuda:0 --cases all --meshes latlong:64x32,geodesic:4 --out docs/fine_grids
    python scripts/fine_grids.py --cases neo-hookean:0.1 --meshes latlong:64x32,latlong-x:64x32,geodesic:4

A case is LAW:G (seed, neo-hookean, skalak), LAW:G:bBETA (with membrane.bending = BETA) or LAW:G:lLAMBDA
(flow.viscosity_ratio = LAMBDA); a mesh is latlong:NxM (poles on the vorticity axis, the
seed's), latlong-x:NxM (the same grid with its poles on the x axis: the discriminating test of
docs/method.md), or geodesic:S. Every run writes OUT/<case>_<mesh>.h5 with dt = "auto"; a file that
exists is resumed (`warpcapsule resume`), so long runs continue across calls. For a run that stops,
the diagnosis reads its last frame: where the worst element lies (polar angle of its centroid from
the vorticity axis, and from the grid's own pole axis), its smaller principal tension, and the
membrane's compressed area. Writes fine_grids.md and fine_grids.csv.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
import warp as wp

from warpcapsule import health, mesh
from warpcapsule import model as mdl
from warpcapsule import output
from warpcapsule import scene as sc
from warpcapsule import simulation as sim

CASES = ["seed:0.1", "seed:0.05", "seed:0.2", "neo-hookean:0.1", "neo-hookean:0.05", "neo-hookean:0.2", "skalak:0.1"]


def mesh_keys(spec: str) -> dict:
    kind, res = spec.split(":")
    if kind == "geodesic":
        return {"capsule.mesh": "geodesic", "capsule.subdivisions": int(res)}
    N, M = (int(v) for v in res.split("x"))
    return {"capsule.mesh": "latlong", "capsule.grid": [N, M], "capsule.grid_axis": "x" if kind == "latlong-x" else "z"}


def scene_for(case: str, mspec: str, t_end: float):
    law, G, *rest = case.split(":")
    keys = {}
    for r in rest:  # bBETA: membrane.bending; lLAMBDA: flow.viscosity_ratio
        if r.startswith("b"):
            keys["membrane.bending"] = float(r[1:])
        elif r.startswith("l"):
            keys["flow.viscosity_ratio"] = float(r[1:])
        else:
            raise SystemExit(f"case {case!r}: after LAW:G come bBETA (bending) or lLAMBDA (viscosity ratio)")
    keys.update({"membrane.law": law, "membrane.G": float(G), "time.t_end": t_end, "time.dt": "auto",
                 "time.integrator": "rk23", "output.interval": 0.25, "output.frames": True, **mesh_keys(mspec)})
    if law == "skalak":
        keys["membrane.C"] = 1.0
    return sc.default().replace(**keys)


def diagnose(path: Path, device: str) -> dict:
    """Where the last frame of a run is worst: the element with the smallest normal cosine."""
    run = output.read_run(path)
    m = mdl.Model.from_scene(run.scene, device=device)
    x = run.frame("x", -1)
    cos = mesh.normal_cosines(x, m.mesh.triangles)
    t = int(np.argmin(cos))
    cen = x[m.mesh.triangles[t]].mean(axis=0) - x.mean(axis=0)
    polar = np.degrees(np.arccos(np.clip(cen[2] / np.linalg.norm(cen), -1, 1)))
    g = m.mesh.grids[0]
    axis = {"z": 2, "x": 0, "y": 1}[g.pole_axis]
    from_pole = np.degrees(np.arccos(np.clip(abs(cen[axis]) / np.linalg.norm(cen), -1, 1)))
    s = sim.Simulation(m)
    c = health.Compression(s)
    d = c.measure(wp.array(x, dtype=m.types.vec3, device=device))
    tm = c.t_min.numpy().astype(np.float64)
    # the energy triangle nearest the worst element's centroid
    et = c.energy.tris_host
    xe = c.forces.positions(wp.array(x, dtype=m.types.vec3, device=device)).numpy()
    k = int(np.argmin(np.linalg.norm(xe[et].mean(axis=1) - (cen + x.mean(axis=0)), axis=1)))
    return dict(worst_cos=float(cos[t]), worst_polar_deg=float(min(polar, 180 - polar)),
                worst_from_pole_deg=float(from_pole), worst_T_min=float(tm[k]),
                compressed_area=float(d["compressed_area"][0]), T_min=float(d["T_min"][0]))


def stored_trace(run, mspec: str):
    """The geodesic trace resampling a kept run file was read with (its attribute; files before it: 1, or 4
    from the commit that made it finer, resume infers which), and a warning when it is not today's
    mesh.TRACE_RESAMPLE: a table rebuilt from such a file mixes D_xy definitions (docs/method.md)."""
    from warpcapsule import mesh as msh

    if not mspec.startswith("geodesic"):
        return None
    ts = int(run.attrs["trace_resample"]) if "trace_resample" in run.attrs else None
    if ts != msh.TRACE_RESAMPLE:
        print(f"warning: {run.path} was written with the geodesic trace at "
              f"{ts if ts is not None else 'an older'} resampling, not {msh.TRACE_RESAMPLE}: its D_xy reads the old "
              "trace; delete the file to rerun it", flush=True)
    return ts


def run_case(case, mspec, t_end, device, out: Path) -> dict:
    p = out / f"{case.replace(':', '_')}_{mspec.replace(':', '_')}.h5"
    sc_ = scene_for(case, mspec, t_end)
    if not p.exists():
        sim.Simulation(mdl.Model.from_scene(sc_, device=device), path=p).run()
    else:  # continue what was cut short; a completed run is kept, and so is a stop (a finding)
        r0 = output.read_run(p)  # a cut-short run that already reaches t_end is read as it is
        if r0.status in ("running", "interrupted", "completed") and r0.t[-1] < t_end - 1e-9:
            sim.Simulation.resume(p, t_end=t_end, device=device).run()
    run = output.read_run(p)
    stored_trace(run, mspec)
    t, D, th = run.t, np.atleast_2d(run.D_xy.T).T[:, 0], np.atleast_2d(run.theta.T).T[:, 0]
    late = t >= t[-1] - 2.0
    row = dict(case=case, mesh=mspec, nodes=int(run.mesh["X"].shape[0]), status=run.status,
               t=float(t[-1]), D_inf=float(D[late].mean()), D_spread=float(np.ptp(D[late])),
               theta_inf=float(th[late].mean() / np.pi), reason=run.attrs.get("reason", "").split(";")[0],
               wall_s=float(run.attrs.get("wall_time", np.nan)), steps=int(run.attrs.get("steps", 0)),
               compressed_area=float(np.atleast_1d(run.diagnostics.get("compressed_area", [np.nan]))[-1]),
               sawtooth_max=float(np.max(run.diagnostics.get("sawtooth", [np.nan]))),
               sawtooth_late=float(np.max(np.atleast_2d(run.diagnostics.get("sawtooth", np.full(t.size, np.nan)).T).T[late])),
               T_min_late=float(np.min(np.atleast_2d(run.diagnostics.get("T_min", np.full(t.size, np.nan)).T).T[late])))
    if run.status == "stopped":
        row.update(diagnose(p, device))
    print(row, flush=True)
    return row


def write_csv(path: Path, rows: list):
    """rows (dicts) as a CSV table with the union of their keys as columns (sorted)."""
    keys = sorted({k for r in rows for k in r})
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--cases", default="neo-hookean:0.1", help="LAW:G,... or all")
    ap.add_argument("--meshes", default="latlong:16x8,geodesic:2")
    ap.add_argument("--t-end", type=float, default=10.0)
    ap.add_argument("--out", default="fine_grids")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    cases = CASES if a.cases == "all" else a.cases.split(",")
    rows = [run_case(c, ms, a.t_end, a.device, out) for c in cases for ms in a.meshes.split(",")]
    write_csv(out / "fine_grids.csv", rows)
    write_md(out / "fine_grids.md", rows, f"# Fine grids ({a.device}, dt = auto, to kt = {a.t_end:g})")


def write_md(path: Path, rows: list, title: str):
    """The table of run_case rows (fine_grids.md)."""
    md = [title, "",
          "| case | mesh | nodes | status | kt | D_inf | theta_inf / pi | compressed area | roughness, last 2 kt | "
          "T_min, last 2 kt | steps | wall s | worst element: polar angle from z / from the grid's poles (deg) | "
          "its T_min | reason |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        worst = (f"{r['worst_polar_deg']:.1f} / {r['worst_from_pole_deg']:.1f}" if "worst_polar_deg" in r else "")
        tmin = f"{r['worst_T_min']:.3g}" if "worst_T_min" in r else ""
        md.append(f"| {r['case']} | {r['mesh']} | {r['nodes']} | {r['status']} | {r['t']:.2f} | {r['D_inf']:.4f} | "
                  f"{r['theta_inf']:.4f} | {r['compressed_area']:.2f} | {r['sawtooth_late']:.2g} | {r['T_min_late']:.3g} | "
                  f"{r['steps']} | {r['wall_s']:.0f} | {worst} | {tmin} | {r['reason']} |")
    path.write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
