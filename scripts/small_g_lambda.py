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

    python scripts/small_g_lambda.py --lams 1,3,5 --meshes latlong:24x12,latlong:32x16 --t-end 4 --interval 0.02 \
        --stresslet --out docs/lambda/small_g_rheology/G0.0125_lam1_3_5_24x12_32x16   (the others: its README.md)

Writes small_g.md (largest deviations over kt in (0, t_end] and over kt <= 1.5) and small_g.csv (the series);
with --stresslet also rheology.md (theta, Sigma_xy, N1: late-window means against both theories).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from warpcapsule import model as mdl
from warpcapsule import scene as sc
from warpcapsule import output, simulation, theory

from fine_grids import mesh_keys, write_csv


def run_case(lam: float, mesh: str, G: float, t_end: float, prestress: float, device: str, interval: float = 0.1,
             stresslet: bool = False, h5=None) -> dict:
    """One run against both theories. stresslet: also theta, Sigma_xy / Sigma^S and N1 / Sigma^S (written to the
    HDF5 file h5 and read back), against rotation_theory with and without feedback."""
    scene = sc.default().replace(**{"membrane.G": G, "membrane.law": "neo-hookean", "membrane.prestress": prestress,
                                    "flow.viscosity_ratio": lam, "time.t_end": t_end, "time.dt": "auto",
                                    "output.interval": interval, "output.stresslet": stresslet,
                                    "output.xdmf": False, **mesh_keys(mesh)})
    s = simulation.Simulation(mdl.Model.from_scene(scene, device=device), path=h5, overwrite=True)
    t0 = time.perf_counter()
    r = s.run()
    wall = time.perf_counter() - t0
    t, D, saw = s.series("t")[1:], s.series("D_xy")[1:], s.series("sawtooth")[1:]  # capsule 0, after t = 0
    kw = dict(law="neo-hookean", lam=lam, prestress=prestress)
    first = theory.rotation_theory(t, G, **kw)  # its theta, Sxy, N1; D as BB&R's (D_theory: J, not (J^2 + J'^2)^(1/2))
    fb = theory.rotation_theory(t, G, feedback=True, **kw)
    out = dict(lam=lam, mesh=mesh, G=G, prestress=prestress, status=r.status, steps=r.steps, wall_s=wall,
               t=t, D=D, first=theory.D_theory(t, G, **kw), feedback=fb["D"], sawtooth=saw, reason=r.reason.split(";")[0])
    if stresslet:
        run = output.read_run(h5)
        out["rheology"] = {k: run.diagnostics[k][1:] for k in ("theta", "Sxy", "N1")}
        out["rheology"]["theta_l2"] = run.diagnostics["theta_2"][1:]  # the trace's l = 2 phase: the theory's theta
        out["theory_first"], out["theory_feedback"] = first, fb
    return out


def steady_window(c: dict, window: float) -> dict:
    """Means over the last `window` in kt (on latlong N x M one passage of the trace's nodes, 4 pi / N: theta
    from the discrete trace swings with that period) of the run and of both transient theories, for
    theta - pi/4, Sigma_xy, N1."""
    t = c["t"]
    m = t >= t[-1] - window - 1e-9
    get = {"run": lambda k: c["rheology"][k], "first": lambda k: c["theory_first"][k],
           "feedback": lambda k: c["theory_feedback"][k]}
    out = {src: {"dtheta": float(np.mean(f("theta")[m])) - np.pi / 4, "Sxy": float(np.mean(f("Sxy")[m])),
                 "N1": float(np.mean(f("N1")[m]))} for src, f in get.items()}
    out["run"]["dtheta_l2"] = float(np.mean(c["rheology"]["theta_l2"][m])) - np.pi / 4
    return out


def write_tables(a, out: Path, rows: list, series: list, rheo: list):
    """small_g.csv, small_g.md and (with --stresslet) rheology.md from the cases so far."""
    write_csv(out / "small_g.csv", series)
    md = [f"# Small G = {a.G:g} against the theory ({a.device}, neo-Hookean, prestress {a.prestress:g}, dt = auto)", "",
          f"Largest |D / D_theory - 1| over the frames (every {a.interval:g} kt) for kt <= 1.5 and to the end; 'feedback' is "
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
    if rheo:
        G = a.G
        md = [f"# Rheology at small G = {G:g} against the theory ({a.device}, neo-Hookean, prestress {a.prestress:g})", "",
              "Means over the last window of kt (latlong N x M: 4 pi / N, one passage of the trace's nodes) of the run, "
              "of theory.rotation_theory (first order) and of rotation_theory(feedback=True); theta - pi/4 and N1 "
              "divided by G, Sigma_xy and N1 by Sigma^S_xy. theta is the run's (the longest radius of the trace), "
              "theta_2 the phase of the trace's l = 2 harmonic (diagnostics.trace_l2_angle), the theory's theta.", "",
              "| lambda | mesh | status, kt | window kt | (theta - pi/4)/G: run, first, feedback | (theta_2 - pi/4)/G: run | "
              "Sigma_xy: run, first, feedback | N1/G: run, first, feedback |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        for r in rheo:
            def trio(k, scale, fmt):
                return ", ".join(format(r[src][k] / scale, fmt) for src in ("run", "first", "feedback"))
            cells = [trio("dtheta", G, ".3f"), format(r["run"]["dtheta_l2"] / G, ".3f"), trio("Sxy", 1.0, ".4f"),
                     trio("N1", G, ".2f")]
            md.append(f"| {r['lam']:g} | {r['mesh']} | {r['status']}, {r['kt']:.2f} | {r['window']:.2f} | " + " | ".join(cells) + " |")
        (out / "rheology.md").write_text("\n".join(md) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--lams", default="0.2,5")
    ap.add_argument("--meshes", default="latlong:24x12")
    ap.add_argument("--G", type=float, default=0.0125)
    ap.add_argument("--prestress", type=float, default=0.0)
    ap.add_argument("--t-end", type=float, default=4.0)
    ap.add_argument("--out", default="small_g")
    ap.add_argument("--interval", type=float, default=0.1, help="frame interval in kt")
    ap.add_argument("--stresslet", action="store_true",
                    help="also theta, Sigma_xy and N1 against both theories (rheology.md: late-window means)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, series, rheo = [], [], []
    for lam in (float(v) for v in a.lams.split(",")):
        for mesh in a.meshes.split(","):
            with tempfile.TemporaryDirectory() as tmp:
                c = run_case(lam, mesh, a.G, a.t_end, a.prestress, a.device, a.interval, a.stresslet,
                             Path(tmp) / "run.h5" if a.stresslet else None)
            if a.stresslet:
                kind, _, size = mesh.partition(":")
                window = 4 * np.pi / int(size.split("x")[0]) if kind == "latlong" else 0.5
                rheo.append(dict(lam=lam, mesh=mesh, status=c["status"], kt=float(c["t"][-1]), window=window,
                                 **steady_window(c, window)))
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
            cols = dict(D=c["D"], first=c["first"], feedback=c["feedback"], sawtooth=c["sawtooth"])
            if a.stresslet:
                cols.update({k: c["rheology"][k] for k in ("theta", "theta_l2", "Sxy", "N1")})
            series += [dict(G=a.G, lam=lam, mesh=mesh, t=float(t), **{k: float(v[i]) for k, v in cols.items()})
                       for i, t in enumerate(c["t"])]
            write_tables(a, out, rows, series, rheo)  # after each case: a long sweep keeps what it has
    print((out / "small_g.md").read_text())
    if rheo:
        print((out / "rheology.md").read_text())


if __name__ == "__main__":
    main()
