"""Two capsules on crossing streamlines in simple shear (the interception of Lac, Morel & Barthes-Biesel
2007, JFM 573): relative trajectories, the final cross-stream separation against the initial one,
the largest D_xy during the passage and the smallest gap, over G and the initial offset.

    python scripts/interception.py --G 0.1,0.05,0.025 --offsets 0.25,0.5 --out docs/contact
    python scripts/interception.py --G 0.05 --offsets 0.25 --lams 1,3 --out /tmp/lam   # viscosity ratios

The bundled `pair` scene (neo-Hookean, prestress 0.05, geodesic s = 3 each) with centres
(-4, +offset, 0) and (4, -offset, 0) a, i.e. an initial cross-stream separation dy0 = 2 offset; run
until the capsules are about 8 a apart along x again (kt = t_end, default 8 / offset + 4). G = mu k a / (E h)
= Ca / 3 for Lac et al.'s Ca = mu k a / Gs (Gs = Eh / 3 for the neo-Hookean law here). Writes
interception.md, .csv and interception.png (dy against dx).
"""

from __future__ import annotations

import argparse
from pathlib import Path


from warpcapsule import cli, output
from warpcapsule import model as mdl
from warpcapsule import scene as sc
from warpcapsule import simulation as sim

from fine_grids import write_csv


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--G", default="0.1,0.05")
    ap.add_argument("--offsets", default="0.25")
    ap.add_argument("--lams", default="1", help="viscosity ratios (flow.viscosity_ratio), e.g. 1,3")
    ap.add_argument("--subdivisions", type=int, default=3)
    ap.add_argument("--t-end", type=float, default=0.0, help="0: 8 / offset + 4 (dx from -8 to 8 at relative speed 2 offset)")
    ap.add_argument("--out", default="interception")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    base = sc.load(text=cli.bundled_scenes()["pair"].read_text())
    rows, curves = [], {}
    cases = [(G, off, lam) for G in (float(v) for v in a.G.split(",")) for off in (float(v) for v in a.offsets.split(","))
             for lam in (float(v) for v in a.lams.split(","))]
    for G, off, lam in cases:
        t_end = a.t_end or 8.0 / off + 4.0
        scene = base.replace(**{"membrane.G": G, "time.t_end": t_end, "capsule.subdivisions": a.subdivisions,
                                "capsule.0.center": [-4.0, off, 0.0], "capsule.1.center": [4.0, -off, 0.0],
                                "output.frames": False, "flow.viscosity_ratio": lam})
        p = out / (f"pair_G{G:g}_d{off:g}.h5" if lam == 1 else f"pair_G{G:g}_d{off:g}_l{lam:g}.h5")
        r = sim.Simulation(mdl.Model.from_scene(scene, device=a.device), path=p, overwrite=True).run()
        run = output.read_run(p)
        c = run.centroid
        dx, dy = c[:, 0, 0] - c[:, 1, 0], c[:, 0, 1] - c[:, 1, 1]
        curves[(G, off, lam)] = (dx, dy)
        rows.append(dict(G=G, lam=lam, offset=off, dy0=float(dy[0]), dy_final=float(dy[-1]), dx_final=float(dx[-1]),
                         D_max=float(run.D_xy.max()), gap_min=float(run.gap.min()), status=r.status,
                         steps=r.steps, wall_s=r.wall_time, reason=r.reason.split(";")[0]))
        print(rows[-1], flush=True)
    write_csv(out / "interception.csv", rows)
    md = [f"# Interception ({a.device}, geodesic s = {a.subdivisions} each, neo-Hookean, prestress 0.05)", "",
          "| G | lambda | dy0 | dy final | dx final | largest D_xy | smallest gap (a) | status | steps | wall s |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    md += [f"| {r['G']:g} | {r['lam']:g} | {r['dy0']:.3f} | {r['dy_final']:.4f} | {r['dx_final']:.2f} | {r['D_max']:.4f} | "
           f"{r['gap_min']:.3f} | {r['status']} | {r['steps']} | {r['wall_s']:.0f} |" for r in rows]
    (out / "interception.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for (G, off, lam), (dx, dy) in curves.items():
        ax.plot(dx, dy, label=f"G = {G:g}, dy0 = {2 * off:g}" + (f", lambda = {lam:g}" if lam != 1 else ""))
    ax.set_xlabel("dx / a")
    ax.set_ylabel("dy / a")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "interception.png", dpi=120)


if __name__ == "__main__":
    main()
