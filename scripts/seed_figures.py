"""Reproduce the seed's Fig. 4 (D_xy against kt) and Fig. 6 (D_inf against G) for spherical capsules.

Runs the paper's own scheme (forces = "seed", Euler, 16 x 8 as in the paper, and 24x12, 32x16) for
G = 0.0125, 0.025, 0.05, 0.1, 0.2, 1, records where its grid-scale (sawtooth) oscillation starts
(the indicator of warpcapsule.diagnostics.sawtooth passing 1e-3; the health checks stop a run once it
passes checks.sawtooth = 5e-2); and the same G with the stable energy-consistent scheme on finer grids. Writes
  fig4.png, fig6.png, seed_table.md, seed_table.csv, runs.npz
into --out (--replot rewrites them from runs.npz); every run is one point of a sweep (warpcapsule.sweep:
on a Dask LocalCluster when Dask is installed, resumable, the run files kept under OUT/runs). D_inf of a seed run is its plateau: D_xy where it
changes slowest (smallest |dD/dt| after kt = 0.5, before the run stops); of an energy run the mean of
D_xy over the last unit of kt (with the spread over that window). The table also gives when the
sawtooth indicator passes 1e-3 and 1e-2 of the capsule size (the seed's grows from the start: its
linearised velocity has growing modes). G = 1 elongates until the grid fails: its "D_inf" is the
plateau-like value before that.

    python scripts/seed_figures.py --out docs/figures/seed            # ~10 min on 2 CPU cores
    python scripts/seed_figures.py --quick --out /tmp/seed-quick        # seconds (smoke test)
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from warpcapsule import scene as sc
from warpcapsule import stepper as stp
from warpcapsule import sweep
from warpcapsule import theory
from warpcapsule.output import read_run

G_VALUES = (0.0125, 0.025, 0.05, 0.1, 0.2, 1.0)
SEED_DINF = {0.0125: 0.078, 0.025: 0.156, 0.05: 0.27, 0.1: 0.40, 0.2: 0.53}  # seed §4.3
ONSET = 1e-3  # sawtooth "starts": Nyquist mode above 0.1 % of the capsule size
SPOILED = 1e-2  # and visibly spoils the shape above 1 %


def scene_for(G, grid, forces, dt, t_end, integrator):
    return sc.from_dict({
        "capsule": {"grid": list(grid)},
        "membrane": {"G": G, "forces": forces},
        "time": {"dt": dt, "t_end": t_end, "integrator": integrator},
        "checks": {"max_deformation": 0.95},  # an elongation no grid of this size follows (G = 1)
        "output": {"every": max(1, int(round(0.05 / dt))), "frames": False},
    })


def case_from_file(G, grid, forces, dt, integrator, path, row):
    """A case's series and outcome from its run file (warpcapsule.sweep ran it)."""
    r = read_run(path)
    t, D, th, saw = r.t, r.D_xy, r.theta, np.asarray(r.diagnostics["sawtooth"])
    on = np.nonzero(saw > ONSET)[0]
    onset = float(t[on[0]]) if on.size else None
    return dict(G=G, grid=list(grid), forces=forces, dt=dt, integrator=integrator, t=t, D=D, theta=th, saw=saw,
                onset=onset, status=row["status"], reason=row.get("reason", ""), wall=row["wall"], steps=row["steps"])


def plateau(case):
    t, D = case["t"], case["D"]
    if case["forces"] == "seed":
        rate = np.abs(np.gradient(D, t))
        ok = np.nonzero(t > 0.5)[0]
        end = len(t)
        if not ok.size:
            return float(D[max(end - 1, 0)]), float("nan")
        k = ok[np.argmin(rate[ok])]
        return float(D[k]), float("nan")
    sel = t >= t[-1] - 1.0
    return float(D[sel].mean()), float(D[sel].max() - D[sel].min())


def stable_dt(G, grid, forces, integrator="rk2"):
    """Half the estimated explicit limit (warpcapsule.stepper.explicit_dt_limit)."""
    return 0.5 * stp.explicit_dt_limit(grid[0], grid[1], G, forces, integrator)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", default="docs/figures/seed")
    p.add_argument("--seed-grids", default="16x8,24x12,32x16", help="grids for the seed's scheme (16x8 is the paper's)")
    p.add_argument("--energy-grids", default="16x8,32x16")
    p.add_argument("--t-end", type=float, default=4.0)
    p.add_argument("--device", default="cpu", help="cpu, or cuda (one Dask worker per card)")
    p.add_argument("--workers", type=int, default=None, help="Dask workers (default: one per core or card; 0: in "
                   "this process, one run after another)")
    p.add_argument("--quick", action="store_true", help="two values of G, short runs (a smoke test)")
    p.add_argument("--replot", action="store_true", help="rewrite the figures and tables from OUT/runs.npz")
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.replot:
        write_outputs(load_cases(out / "runs.npz"), out)
        print(f"rewrote {out}")
        return
    Gs = (0.05, 1.0) if a.quick else G_VALUES
    t_end = 0.3 if a.quick else a.t_end
    t0 = time.perf_counter()
    specs = []  # (G, grid, forces, dt, integrator, t_end)
    for G in Gs:
        for g in sc.parse_grids(a.seed_grids, "--seed-grids"):
            specs.append((G, g, "seed", min(0.005 if G >= 0.05 else 0.002, stable_dt(G, g, "seed", "euler")), "euler",
                          t_end))
        for g in sc.parse_grids(a.energy_grids, "--energy-grids"):
            specs.append((G, g, "energy", min(0.01, stable_dt(G, g, "energy")), "rk2",
                          t_end + (2.0 if not a.quick else 0.0)))
    scenes = [scene_for(G, g, f, dt, te, integ) for G, g, f, dt, integ, te in specs]
    # every case is one point of a sweep (warpcapsule.sweep): in parallel, resumable, files under out/runs
    sw = sweep.Sweep.from_scenes(scenes, {"G": [sp[0] for sp in specs], "grid": [f"{sp[1][0]}x{sp[1][1]}" for sp in specs],
                                          "forces": [sp[2] for sp in specs]}, name="seed_figures",
                                 outputs=("D_inf", "status", "reason", "wall", "steps"))
    rows = sweep.run_sweep(sw, out / "runs", echo=print, workers=a.workers, device=a.device.split(":")[0])
    cases = []
    for (G, g, f, dt, integ, _), row in zip(specs, rows):
        if not (out / "runs" / row["file"]).exists():  # a point that failed before writing a frame
            print(f"{f:6s} G={G:<7} {g}: {row['status']} ({row.get('reason', '')}): left out of the figures", flush=True)
            continue
        cases.append(case_from_file(G, g, f, dt, integ, out / "runs" / row["file"], row))
    for c in cases:
        if c["forces"] == "seed":
            print(f"seed   G={c['G']:<7} {c['grid']}: {c['status']:9s} onset {c['onset']} plateau "
                  f"{plateau(c)[0]:.4f} ({c['wall']:.1f} s)", flush=True)
        else:
            print(f"energy G={c['G']:<7} {c['grid']}: {c['status']:9s} D_inf {plateau(c)[0]:.4f} ({c['wall']:.1f} s)",
                  flush=True)
    write_outputs(cases, out)
    print(f"wrote {out} in {time.perf_counter() - t0:.0f} s")


def load_cases(path):
    z = np.load(path, allow_pickle=False)
    meta = json.loads(str(z["meta"]))
    cases = []
    for i, m in enumerate(meta):
        c = dict(m)
        for k in ("t", "D", "theta", "saw"):
            c[k] = z[f"case{i}_{k}"]
        cases.append(c)
    return cases


def write_outputs(cases, out: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    np.savez(out / "runs.npz", **{f"case{i}_{k}": v for i, c in enumerate(cases) for k, v in c.items()
                                  if isinstance(v, np.ndarray)},
             meta=json.dumps([{k: v for k, v in c.items() if not isinstance(v, np.ndarray)} for c in cases]))
    Gs = sorted({c["G"] for c in cases})
    colors = dict(zip(Gs, plt.cm.viridis(np.linspace(0, 0.9, len(Gs)))))
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    for c in cases:
        if c["forces"] == "seed" and c["grid"][0] != 16:
            continue  # the figure shows the paper's 16x8 for the seed scheme; the table has every grid
        ls = "-" if c["forces"] == "seed" else ("--" if c["grid"][0] <= 16 else "-.")
        lab = f"G={c['G']:g} {c['forces']} {c['grid'][0]}x{c['grid'][1]}"
        ax[0].plot(c["t"], c["D"], ls, color=colors[c["G"]], lw=1.2, label=lab)
        if c["forces"] == "seed" and c["onset"] is not None:
            k = np.searchsorted(c["t"], c["onset"])
            ax[0].plot(c["t"][k], c["D"][k], "x", color=colors[c["G"]], ms=8)
        ax[1].semilogy(c["t"], np.maximum(c["saw"], 1e-17), ls, color=colors[c["G"]], lw=1.0)
    tt = np.linspace(0, max(c["t"][-1] for c in cases), 300)
    for G in Gs:
        if G <= 0.2:
            ax[0].plot(tt, theory.D_theory(tt, G), ":", color=colors[G], lw=1)
    ax[0].set_xlabel("kt")
    ax[0].set_ylabel("D_xy")
    ax[0].set_ylim(0, 1)
    ax[0].set_title("Fig. 4: seed scheme (solid, x = sawtooth onset), energy scheme (dashed), linear theory (dotted)",
                    fontsize=8)
    ax[0].legend(fontsize=5, ncol=2)
    ax[1].axhline(ONSET, color="k", lw=0.5)
    ax[1].set_xlabel("kt")
    ax[1].set_ylabel("sawtooth indicator")
    ax[1].set_title("grid-scale oscillation (Nyquist mode / size)", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig4.png", dpi=140)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    gg = np.linspace(0, 0.22, 50)
    ax.plot(gg, 25 * gg / 4, "k:", label="first-order theory 25G/4")
    ax.plot(list(SEED_DINF), list(SEED_DINF.values()), "ks", mfc="none", label="seed (paper)")
    for key in sorted({(c["forces"], tuple(c["grid"])) for c in cases}):
        sel = [c for c in cases if (c["forces"], tuple(c["grid"])) == key and c["G"] <= 0.2]
        ax.plot([c["G"] for c in sel], [plateau(c)[0] for c in sel], "o-" if key[0] == "energy" else "^-",
                label=f"{key[0]} {key[1][0]}x{key[1][1]}")
    ax.set_xlabel("G")
    ax.set_ylabel("D_inf")
    ax.set_title("Fig. 6: asymptotic deformation", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "fig6.png", dpi=140)
    plt.close(fig)

    rows = ["| G | scheme | grid | dt | D_inf (plateau) | spread last kt | sawtooth onset kt (1e-3) | spoiled kt (1e-2) | "
            "outcome | seed paper | 25G/4 | wall s |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    csv = ["G,scheme,grid,dt,D_inf,spread,onset,spoiled,status,paper,theory,wall"]
    for c in sorted(cases, key=lambda c: (c["G"], c["forces"] != "seed", c["grid"][0])):
        d, spread = plateau(c)
        onset = f"{c['onset']:.2f}" if c["onset"] is not None else "none"
        bad = np.nonzero(c["saw"] > SPOILED)[0]
        spoiled = f"{c['t'][bad[0]]:.2f}" if bad.size else "none"
        paper = SEED_DINF.get(c["G"], float("nan"))
        outcome = c["status"] if c["status"] == "completed" else "stopped: " + c["reason"].split(" at step")[0]
        g = f"{c['grid'][0]}x{c['grid'][1]}"
        rows.append(f"| {c['G']:g} | {c['forces']} | {g} | {c['dt']:.4g} | {d:.4f} | {spread:.4f} | {onset} | {spoiled} | "
                    f"{outcome} | {paper:.3g} | {25 * c['G'] / 4:.4f} | {c['wall']:.0f} |")
        csv.append(f"{c['G']},{c['forces']},{g},{c['dt']},{d},{spread},{c['onset']},{spoiled},{c['status']},{paper},"
                   f"{25 * c['G'] / 4},{c['wall']}")
    (out / "seed_table.md").write_text("\n".join(rows) + "\n")
    (out / "seed_table.csv").write_text("\n".join(csv) + "\n")


if __name__ == "__main__":
    main()
