"""Small G against the small-deformation theory at viscosity ratios lambda != 1 (issue 18).

For each lambda and mesh, a neo-Hookean capsule at small G (dt = "auto", frames every 0.1 kt) against
two theories (warpcapsule.theory):
  - first order (Barthes-Biesel & Rallison 1981, theory.D_theory): D = 25 G / 4 at steady state for every
    lambda;
  - the same with the rotated part's feedback (theory.rotation_theory(feedback=True), the vorticity's whole
    bracket), which takes about (G tau)^2 / 2 off the steady D, tau the slow relaxation time
    (7.9, 12.1, 33.1 mu a/(E h) at lambda = 0.2, 1, 5): 7.6 % at lambda = 5 and G = 0.0125.
The roughness indicator (sawtooth) says where the compressed, bending-free membrane wrinkles.

    python scripts/small_g_lambda.py --lams 0.2,1,5 --meshes latlong:24x12 --t-end 4 --out docs/lambda/small_g
    python scripts/small_g_lambda.py --lams 5 --meshes latlong:32x16,geodesic:3 --t-end 4 --out docs/lambda/small_g_fine
    python scripts/small_g_lambda.py --lams 5 --G 0.005 --t-end 4 --out docs/lambda/small_g_G0.005

Writes small_g.md (largest deviations over kt in (0, t_end] and over kt <= 1.5) and small_g.csv (the series).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from warpcapsule import model as mdl
from warpcapsule import scene as sc
from warpcapsule import simulation, theory

from fine_grids import mesh_keys, write_csv


def run_case(lam: float, mesh: str, G: float, t_end: float, prestress: float, device: str) -> dict:
    scene = sc.default().replace(**{"membrane.G": G, "membrane.law": "neo-hookean", "membrane.prestress": prestress,
                                    "flow.viscosity_ratio": lam, "time.t_end": t_end, "time.dt": "auto",
                                    "output.interval": 0.1, **mesh_keys(mesh)})
    s = simulation.Simulation(mdl.Model.from_scene(scene, device=device))
    t0 = time.perf_counter()
    r = s.run()
    t, D, saw = s.series("t")[1:], s.series("D_xy")[1:], s.series("sawtooth")[1:]  # capsule 0, after t = 0
    kw = dict(law="neo-hookean", lam=lam, prestress=prestress)
    first = theory.D_theory(t, G, **kw)
    fb = theory.rotation_theory(t, G, feedback=True, **kw)["D"]
    return dict(lam=lam, mesh=mesh, G=G, prestress=prestress, status=r.status, steps=r.steps,
                wall_s=time.perf_counter() - t0, t=t, D=D, first=first, feedback=fb, sawtooth=saw,
                reason=r.reason.split(";")[0])


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--lams", default="0.2,5")
    ap.add_argument("--meshes", default="latlong:24x12")
    ap.add_argument("--G", type=float, default=0.0125)
    ap.add_argument("--prestress", type=float, default=0.0)
    ap.add_argument("--t-end", type=float, default=4.0)
    ap.add_argument("--out", default="small_g")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, series = [], []
    for lam in (float(v) for v in a.lams.split(",")):
        for mesh in a.meshes.split(","):
            c = run_case(lam, mesh, a.G, a.t_end, a.prestress, a.device)
            d1, dfb = c["D"] / c["first"] - 1, c["D"] / c["feedback"] - 1
            early = c["t"] <= max(1.5, float(c["t"][0])) + 1e-9
            big = np.flatnonzero(c["sawtooth"] > 1e-3)
            rows.append(dict(lam=lam, mesh=mesh, status=c["status"], kt=float(c["t"][-1]),
                             first_max=float(np.abs(d1).max()), feedback_max=float(np.abs(dfb).max()),
                             first_max_15=float(np.abs(d1[early]).max()), feedback_max_15=float(np.abs(dfb[early]).max()),
                             first_end=float(d1[-1]), feedback_end=float(dfb[-1]), sawtooth_max=float(c["sawtooth"].max()),
                             rough_from=float(c["t"][big[0]]) if big.size else float("nan"),
                             steps=c["steps"], wall_s=c["wall_s"], reason=c["reason"]))
            print(rows[-1], flush=True)
            series += [dict(G=a.G, lam=lam, mesh=mesh, t=float(t), D=float(D), first=float(f), feedback=float(b), sawtooth=float(w))
                       for t, D, f, b, w in zip(c["t"], c["D"], c["first"], c["feedback"], c["sawtooth"])]
    write_csv(out / "small_g.csv", series)
    md = [f"# Small G = {a.G:g} against the theory ({a.device}, neo-Hookean, prestress {a.prestress:g}, dt = auto)", "",
          "Largest |D / D_theory - 1| over the frames (every 0.1 kt) for kt <= 1.5 and to the end; 'feedback' is "
          "theory.rotation_theory(feedback=True). Roughness: the sawtooth indicator's largest value, and the first kt "
          "where it passes 1e-3.", "",
          "| lambda | mesh | status | kt | first order, kt <= 1.5 | feedback, kt <= 1.5 | first order, all | feedback, all | "
          "at the end: first order, feedback | roughness max (from kt) | steps | wall s |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    md += [f"| {r['lam']:g} | {r['mesh']} | {r['status']} | {r['kt']:.1f} | {100 * r['first_max_15']:.2f} % | "
           f"{100 * r['feedback_max_15']:.2f} % | {100 * r['first_max']:.2f} % | {100 * r['feedback_max']:.2f} % | "
           f"{100 * r['first_end']:+.2f} %, {100 * r['feedback_end']:+.2f} % | {r['sawtooth_max']:.1e} "
           f"({'-' if np.isnan(r['rough_from']) else format(r['rough_from'], '.1f')}) | {r['steps']} | {r['wall_s']:.0f} |"
           for r in rows]
    (out / "small_g.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
