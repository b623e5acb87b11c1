"""Suspension rheology in a sheared periodic box (issue 17): the relative viscosity eta_r and the normal
stress differences against the volume fraction phi and G, and the dilute limit.

    python scripts/suspension_rheology.py --phis 0.05,0.1 --G 0.05,0.1 --n 8 --t-end 4 --out docs/periodic
    python scripts/suspension_rheology.py --dilute 4,6,8,12 --G 0.1 --t-end 4 --out docs/periodic
    python scripts/suspension_rheology.py --dilute 4,6,8 --G 0.1 --lam 5 --t-end 4 --out docs/periodic/lam5

--lam: the viscosity ratio of every capsule (lambda != 1: the double layer, periodic by the same Ewald split).

Suspensions: n neo-Hookean capsules (geodesic s = --subdivisions) placed at random without overlap
(warpcapsule.placement, --seed, minimum-image gaps >= 0.2 a) in a cubic box at each phi; each run writes
OUT/runs/<case>.h5 (a complete file is read, not rerun). The averages are over the second half of the
run (kt >= t_end / 2): mean and standard error of 5 block means (report.block_mean). No repulsion:
a run whose capsules come closer than checks.gap stops with that reason (recorded).

Dilute limit (--dilute L1,L2,...): one capsule per cubic box of side L (a simple cubic lattice of
capsules, phi = (4 pi / 3) / L^3) against the same capsule unbounded: (eta_r - 1) / phi tends to the
intrinsic viscosity [mu] = 2.5 Sigma_xy / Sigma^S of the unbounded run as L grows.
Writes suspension_rheology.md/.csv.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from warpcapsule import output, placement
from warpcapsule import model as mdl
from warpcapsule import scene as sc
from warpcapsule import simulation as sim
from warpcapsule.report import block_mean

from fine_grids import write_csv


def run(d: dict, path: Path):
    if not path.exists() or output.read_run(path).attrs.get("status") == "running":
        path.unlink(missing_ok=True)
        s = sim.Simulation(mdl.Model.from_scene(sc.from_dict(d)), path=path)
        s.run()
    return output.read_run(path)


def sections(G, t_end, interval, lam=1.0):
    return dict(membrane={"law": "neo-hookean", "G": G}, flow={"viscosity_ratio": lam},
                time={"t_end": t_end, "dt": "auto", "integrator": "rk23"},
                output={"interval": interval, "stresslet": True})


def averages(r, keys):
    t = r.t
    out = {"status": r.attrs.get("status"), "reason": r.attrs.get("reason", ""), "t": float(t[-1]),
           "steps": int(r.attrs.get("steps", 0)), "wall_s": round(float(r.attrs.get("wall_time", 0.0)), 1)}
    for k in keys:
        if k in r.diagnostics:
            m, e = block_mean(t, np.asarray(r.diagnostics[k]).reshape(len(t), -1).sum(axis=1), t[-1] / 2)
            out[k], out[f"{k}_err"] = m, e
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--phis", default="")
    ap.add_argument("--G", default="0.1")
    ap.add_argument("--n", type=int, default=8)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--subdivisions", type=int, default=2)
    ap.add_argument("--t-end", type=float, default=4.0)
    ap.add_argument("--dilute", default="", help="box sides L of the dilute-limit table")
    ap.add_argument("--interval", type=float, default=0.1, help="kt between frames (the averages' samples)")
    ap.add_argument("--lam", type=float, default=1.0, help="the viscosity ratio lambda")
    ap.add_argument("--out", default="suspension_rheology")
    a = ap.parse_args(argv)
    tag = "" if a.lam == 1.0 else f"_lam{a.lam:g}"
    out = Path(a.out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    tmpl = {"mesh": "geodesic", "subdivisions": a.subdivisions}
    rows = []
    for G in (float(v) for v in a.G.split(",")):
        for phi in (float(v) for v in a.phis.split(",") if v):
            d = placement.suspension(a.n, phi, seed=a.seed, template=tmpl, **sections(G, a.t_end, a.interval, a.lam))
            r = run(d, out / "runs" / f"susp_n{a.n}_phi{phi:g}_G{G:g}_s{a.subdivisions}{tag}.h5")
            rows.append({"kind": "suspension", "n": a.n, "phi": phi, "G": G, "box": d["domain"]["box"][0],
                         **averages(r, ("eta_r", "N1_bulk", "N2_bulk"))})
            print(rows[-1], flush=True)
        if a.dilute:
            base = {"capsule": tmpl, **sections(G, a.t_end, a.interval, a.lam)}
            r0 = run(base, out / "runs" / f"dilute_unbounded_G{G:g}_s{a.subdivisions}{tag}.h5")
            ref = averages(r0, ("Sxy", "N1"))
            mu = 2.5 * ref["Sxy"]
            rows.append({"kind": "unbounded", "n": 1, "G": G, "phi": 0.0, "intrinsic": mu,
                         "intrinsic_err": 2.5 * ref["Sxy_err"], **{k: ref[k] for k in ("status", "t", "steps", "wall_s")}})
            for L in (float(v) for v in a.dilute.split(",")):
                d = {**base, "domain": {"type": "periodic", "box": [L, L, L]}}
                r = run(d, out / "runs" / f"dilute_L{L:g}_G{G:g}_s{a.subdivisions}{tag}.h5")
                av = averages(r, ("eta_r", "N1_bulk", "N2_bulk"))
                phi = 4 * math.pi / 3 / L ** 3
                rows.append({"kind": "dilute", "n": 1, "G": G, "box": L, "phi": phi,
                             "intrinsic": (av["eta_r"] - 1) / phi, "intrinsic_err": av["eta_r_err"] / phi,
                             "intrinsic_unbounded": mu, **av})
                print(rows[-1], flush=True)
    write_csv(out / "suspension_rheology.csv", rows)
    lines = [f"# Suspension rheology in a sheared periodic box (neo-Hookean, geodesic s = {a.subdivisions}, "
             f"lambda = {a.lam:g}, dt = auto, to kt = {a.t_end:g}; averages over kt >= {a.t_end / 2:g}, block standard errors)", ""]
    sus = [r for r in rows if r["kind"] == "suspension"]
    if sus:
        lines += ["| n | phi | G | box (a) | eta_r | N1 / (mu k) | N2 / (mu k) | status | steps | wall s |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for r in sus:
            f = lambda k: f"{r[k]:.4f} ± {r[k + '_err']:.1g}" if k in r else "-"  # noqa: E731
            lines.append(f"| {r['n']} | {r['phi']:g} | {r['G']:g} | {r['box']:.3f} | {f('eta_r')} | {f('N1_bulk')} | "
                         f"{f('N2_bulk')} | {r['status']} {r['reason']} | {r['steps']} | {r['wall_s']} |")
        lines.append("")
    dil = [r for r in rows if r["kind"] in ("dilute", "unbounded")]
    if dil:
        lines += ["| G | box L (a) | phi | (eta_r - 1) / phi | unbounded [mu] = 2.5 Sigma_xy / Sigma^S | status | wall s |",
                  "| --- | --- | --- | --- | --- | --- | --- |"]
        for r in dil:
            L = f"{r['box']:g}" if "box" in r else "unbounded"
            mu_u = r.get("intrinsic_unbounded", r["intrinsic"])
            lines.append(f"| {r['G']:g} | {L} | {r['phi']:.4g} | {r['intrinsic']:.4f} ± {r['intrinsic_err']:.1g} | "
                         f"{mu_u:.4f} | {r['status']} | {r['wall_s']} |")
    (out / "suspension_rheology.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
