"""The explicit step along a shear transient: the spectral radius of the sheared shapes against the estimate.

    python scripts/sheared_stiffness.py --meshes geodesic:2,geodesic:3,latlong:16x8,latlong:24x12,latlong:32x16 \
        --G 0.1,0.5,1,2,5 --kt 0.25,0.5,1,1.5,2,3 --out OUT
    python scripts/sheared_stiffness.py --law seed --forces seed --meshes latlong:16x8,latlong:24x12 --G 0.2,1,2
    python scripts/sheared_stiffness.py --reread OUT/sheared_stiffness.csv,... --out docs/stability/sheared_radius/transient
    python scripts/sheared_stiffness.py --compare-auto geodesic:3@1,latlong:24x12@0.2 --kt 3 --out OUT

One run per (mesh, G) (dt = "auto", rk23), stopped at each kt of --kt in turn; at each, the velocity
linearised at that shape, flow off (stability.spectral_radius, ARPACK), beside the shape's principal
tensions (largest T_max and smallest T_min over the energy's triangles, units mu k a; not for the seed's
scheme), its shortest edge h_now, D_xy, and the RK2 estimate with its margin estimate * rho / 2 (> 1: the
estimate admits a step this shape cannot take), today's and the rest form's (c_rho / (G h_min), without the
sheared term). Written per row to OUT/sheared_stiffness.csv (with each shape, x_*.npy), so a long run keeps
what it measured; OUT/sheared_stiffness.md has the largest margins per mesh and G. --reread recomputes the
estimate columns of earlier rows with today's stepper.

What it found (docs/method.md, time stepping): at G >= 0.5 the shape early in the transient is up to 1.5-4.2
times stiffer than the rest state (compressed elements: h_now 0.7 of the rest spacing, the neo-Hookean
law stiffening under areal compression; not the tensions, which are small there), which the estimate's
c_shear / h_min term (stepper.dt_limit) now covers.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

from fine_grids import mesh_keys, write_csv
from warpcapsule import analysis, stability, stepper
from warpcapsule import model as mdl
from warpcapsule import scene as sc
from warpcapsule import simulation as sim
from warpcapsule.mesh import MESHES


def principal(T: np.ndarray):
    """(T1 >= T2) of in-plane tension tensors T (nt, 3, 3) (one eigenvalue zero, along the normal)."""
    tr = np.trace(T, axis1=1, axis2=2)
    fro2 = np.einsum("tij,tij->t", T, T)
    d = np.sqrt(np.maximum(2.0 * fro2 - tr * tr, 0.0))
    return 0.5 * (tr + d), 0.5 * (tr - d)


def shortest_edge(x: np.ndarray, tris: np.ndarray) -> float:
    e = [np.linalg.norm(x[tris[:, i]] - x[tris[:, (i + 1) % 3]], axis=1).min() for i in range(3)]
    return float(min(e))


def scene_for(ms: str, G: float, law: str, forces: str, t_end: float, C: float = 1.0):
    return sc.default().replace(**{"membrane.law": law, "membrane.forces": forces, "membrane.G": G, "membrane.C": C,
                                   "time.integrator": "rk23", "time.dt": "auto", "time.t_end": t_end,
                                   "output.frames": False, **mesh_keys(ms)})


def estimates(rows: list):
    """Each row's RK2 estimate from today's stepper.dt_limit, and the rest form's (sheared = False: c_rho alone,
    without the sheared shapes' term), with their margins estimate rho / 2 (> 1: the estimate is above that
    shape's limit)."""
    for r in rows:
        scene = scene_for(r["mesh"], r["G"], r["law"], r["forces"], 1.0, float(r.get("C", 1.0))).replace(
            **{"time.integrator": "rk2", "time.dt": 1e-3, "time.check_dt": False})
        est, est_rest = (stepper.scene_dt_limit(scene, sheared=sh) for sh in (True, False))
        r.update(estimate=est, margin=est * r["rho"] / 2.0, estimate_rest_form=est_rest,
                 margin_rest_form=est_rest * r["rho"] / 2.0)


def summary(rows: list, path: Path):
    lines = ["# The explicit step along the shear transient (scripts/sheared_stiffness.py)", "",
             "Per mesh and G, the largest margin (RK2 estimate times rho / 2) over the kt measured: the rest form "
             "(c_rho / (G h_min)) and today's estimate (with the sheared shapes' term).", "",
             "| forces | mesh | G | kt measured | rest form: margin (kt) | today: margin (kt) "
             "| rho h_min G there (at rest) |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    keys = sorted({(r["forces"], r["mesh"], r["G"]) for r in rows}, key=lambda k: (k[0], k[1], k[2]))
    for f, ms, G in keys:
        sel = [r for r in rows if (r["forces"], r["mesh"], r["G"]) == (f, ms, G)]
        w0 = max(sel, key=lambda r: r["margin_rest_form"])
        w = max(sel, key=lambda r: r["margin"])
        kts = ", ".join(f"{r['kt']:g}" for r in sel)
        lines.append(f"| {f} | {ms} | {G:g} | {kts} | {w0['margin_rest_form']:.3f} ({w0['kt']:g}) | "
                     f"{w['margin']:.3f} ({w['kt']:g}) | {w['rho_h_G']:.3f} ({w['c_el']:.3f}) |")
    path.write_text("\n".join(lines) + "\n")


def compare_auto(specs: str, t_end: float, law: str, forces: str, out: Path, C: float = 1.0):
    """dt = "auto" runs (the default scene's time section) with the estimate's sheared term and without it
    (scene_dt_limit(sheared=False), the rest form): the estimate's cap 0.9 estimate (limit_cap), the step's cap min(time.dt_max, limit_cap),
    steps, rejections, final D_xy.
    specs: MESH@G,... (e.g. geodesic:3@1,latlong:24x12@0.2). Written per row to OUT/auto_steps.csv."""
    import functools
    from unittest import mock

    rows = []
    for spec in specs.split(","):
        ms, G = spec.split("@")
        scene = scene_for(ms, float(G), law, forces, t_end, C)
        for name, zero in (("without the term", True), ("with it", False)):
            rest_form = functools.partial(stepper.scene_dt_limit, sheared=False)  # without the term: the rest form
            with mock.patch.object(stepper, "scene_dt_limit", rest_form if zero else stepper.scene_dt_limit):
                limit = 0.9 * stepper.scene_dt_limit(scene)
                cap = min(float(scene.time.dt_max), limit)
                s = sim.Simulation(mdl.Model.from_scene(scene))
                r = s.run()
            rows.append(dict(mesh=ms, G=float(G), estimate=name, limit_cap=limit, cap=cap, status=r.status, kt=r.t,
                             steps=s.state.step, rejections=s.state.rejections, D_xy=float(s.last_frame["D_xy"][0])))
            print(rows[-1], flush=True)
            write_csv(out / "auto_steps.csv", rows)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--meshes", default="geodesic:2")
    ap.add_argument("--G", default="1")
    ap.add_argument("--kt", default="0.25,0.5,1,2")
    ap.add_argument("--law", default="neo-hookean")
    ap.add_argument("--C", type=float, default=1.0, help="membrane.C (Skalak's area-dilation ratio)")
    ap.add_argument("--forces", default="energy", help='membrane.forces ("seed": with --law seed, latlong meshes)')
    ap.add_argument("--tol", type=float, default=1e-4, help="ARPACK's relative tolerance")
    ap.add_argument("--reread", default=None, help="CSV,...: earlier rows with the estimate columns recomputed (rows "
                    "without law, forces or C columns take --law, --forces, --C)")
    ap.add_argument("--compare-auto", default=None, help='MESH@G,...: dt = "auto" runs to the last --kt with the '
                    "estimate's sheared term and without it (OUT/auto_steps.csv)")
    ap.add_argument("--out", default="sheared_stiffness")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.compare_auto:
        compare_auto(a.compare_auto, max(float(v) for v in a.kt.split(",")), a.law, a.forces, out, a.C)
        return
    if a.reread:
        rows = []
        for f in a.reread.split(","):
            for r in csv.DictReader(open(f)):
                rows.append({k: (v if k in ("mesh", "law", "forces") else float(v) if v != "" else float("nan"))
                             for k, v in r.items() if k != "extra"})  # extra: rho_h_G - c_el, an early column
                C = rows[-1].get("C", float("nan"))
                rows[-1]["C"] = a.C if C != C else C  # rows before the column (or empty there): --C
                for k in ("law", "forces"):  # rows before the columns: --law, --forces
                    rows[-1][k] = rows[-1].get(k) or getattr(a, k)
        seen, kept = set(), []
        for r in rows:  # a point measured again (a later run to a longer kt) once, the first
            key = (r["mesh"], r["law"], r["forces"], r.get("C", 1.0), r["G"], r["kt"])
            if key not in seen:
                seen.add(key)
                kept.append(r)
        if len(kept) < len(rows):
            print(f"sheared_stiffness --reread: {len(rows) - len(kept)} points measured twice, the first kept")
        estimates(kept)
        write_csv(out / "sheared_stiffness.csv", kept)
        summary(kept, out / "sheared_stiffness.md")
        return
    kts = sorted(float(v) for v in a.kt.split(","))
    rows = []
    for ms in a.meshes.split(","):
        for G in (float(v) for v in a.G.split(",")):
            scene = scene_for(ms, G, a.law, a.forces, kts[-1], a.C)
            model = mdl.Model.from_scene(scene)
            s = sim.Simulation(model)
            h_rest = MESHES.get(scene.capsules[0].mesh).min_spacing(scene.capsules[0])
            rest = stability.spectral_radius(mdl.Model.from_scene(scene), tol=a.tol)
            c_el = rest.rho_G * h_rest
            tens = analysis.TriangleTensions(s) if hasattr(s.velocity.forces, "energy") else None  # energy forces
            tris = model.mesh.triangles
            for kt in kts:
                t0 = time.perf_counter()
                r = s.run(t_end=kt)
                if r.status != "completed":
                    print(f"{ms} G {G:g}: the run {r.status} at kt {r.t:.3g}: {r.reason}", flush=True)
                    break
                x = s.state.x.numpy().astype(np.float64)
                if tens is not None:
                    s.velocity.forces.loads(s.state.x)  # the refined nodes of this state (not of the last stage)
                    T, _, S, _ = tens.triangles(s)
                    T1, T2 = principal(T)
                else:  # the seed's scheme: its tensions are per node, not of triangles; not tabulated
                    T1 = T2 = S = np.full(1, np.nan)
                rad = stability.spectral_radius(model, x=x, tol=a.tol)
                rho = rad.rho_G / G
                rows.append(dict(mesh=ms, law=a.law, forces=a.forces, C=a.C, G=G, kt=kt, rho=rho,
                                 max_real=rad.max_real / G,
                                 products=rad.matvecs, h_rest=float(h_rest), h_now=shortest_edge(x, tris),
                                 T_max=float(T1.max()), T_min=float(T2.min()),
                                 T_mean=float((S * (T1 + T2)).sum() / (2 * S.sum())),
                                 D_xy=float(s.last_frame["D_xy"][0]) if s.last_frame else float("nan"),
                                 c_el=float(c_el), rho_h_G=float(rho * h_rest * G), nodes=model.n_nodes,
                                 wall_s=time.perf_counter() - t0))
                estimates(rows[-1:])
                print({k: (round(v, 5) if isinstance(v, float) else v) for k, v in rows[-1].items()}, flush=True)
                write_csv(out / "sheared_stiffness.csv", rows)
                np.save(out / f"x_{ms.replace(':', '')}_G{G:g}_kt{kt:g}.npy", x)  # the shape, for other models of rho
    summary(rows, out / "sheared_stiffness.md")


if __name__ == "__main__":
    main()
