"""Oblate spheroidal capsules (seed §5): Figs. 13-17 and the headline numbers beside the seed's.

b/c = 2 (D_xy^0 = 1/3), seed law, stable scheme:
  fig13.png  D_xy and theta against kt, theta0 = pi/4, G = 0.0125 ... 1
  fig14.png  xy-trace with its marker points at the seed's times (G = 0.025 and 0.1)
  fig15.png  D_xy and theta at G = 0.1 for theta0 = 0, 0.13 pi, 0.25 pi, 0.35 pi
  fig16.png  u_t, h'/h, T1, T2 along the trace at G = 0.1, kt = 0.595 (theta0 = 0.25 pi, 0.13 pi)
  fig17.png  relaxation of D_xy - 1/3 after the shear stops, with the fitted relaxation time
  spheroids.md, spheroids.csv   every run's outcome and the headline table
The long-time inclination is the mean of theta over the last tank-treading half-period window
(the capsules swing: theta and D_xy oscillate at twice the tank-treading frequency), f is the
angular tank-treading frequency 2 pi / T of the markers (0.5 k for a rigid sphere).

    python scripts/spheroids.py --out docs/figures/spheroids     # ~15 min on 2 CPU cores (24x12)
    python scripts/spheroids.py --quick --out /tmp/sph            # smoke test
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import h5py
import numpy as np

from warpcapsule import analysis, relaxation
from warpcapsule import model as mdl
from warpcapsule import scene as sc
from warpcapsule import simulation as sim
from warpcapsule import stepper as stp

ASPECT = 2.0
SEED = {"f/k": 0.30, "theta_inf/pi": 0.13, "tau": 7.0, "D0": 1 / 3, "G_crit": "just below 0.2"}


def run(out: Path, G, theta0, grid, t_end, schedule=None, fields=False, every_kt=0.05, tag="", device="cpu"):
    dt = min(0.01, 0.5 * stp.explicit_dt_limit(grid[0], grid[1], G, aspect=ASPECT))
    steps = int(np.ceil(t_end / dt))
    dt = t_end / steps
    flow = {"schedule": schedule} if schedule else {}
    scene = sc.from_dict({"capsule": {"grid": list(grid), "shape": "spheroid", "aspect": ASPECT, "theta0": theta0},
                          "membrane": {"G": G}, "flow": flow, "time": {"dt": dt, "t_end": t_end},
                          "output": {"every": max(1, int(round(every_kt / dt))), "tank_treading": True,
                                     "fields": fields}})
    path = out / f"{tag}G{G:g}_th{theta0 / np.pi:.2f}pi.h5"
    s = sim.Simulation(mdl.Model.from_scene(scene, device=device), path=path, overwrite=True,
                       frame_checks=[sim.deformation_limit(0.95)])
    r = s.run()
    return dict(G=G, theta0=theta0, path=path, status=r.status, reason=r.reason, wall=r.wall_time, dt=dt,
                t=s.series("t"), D=s.series("D_xy"), theta=s.series("theta"), grid=grid)


def tank_treading(path):
    with h5py.File(path, "r") as f:
        t = f["frames/t"][...]
        a = f["frames/marker_angle"][...]
    Tp = analysis.marker_period(t, a)
    return Tp, 1.0 / (2.0 * Tp)


def late_inclination(c, f_over_k):
    """Mean theta over the last tank-treading period (the swing period is half of it)."""
    T = 2 * np.pi / f_over_k if np.isfinite(f_over_k) and f_over_k > 0 else 2.0
    sel = c["t"] >= c["t"][-1] - T
    return float(c["theta"][sel].mean() / np.pi), float(np.ptp(c["theta"][sel]) / np.pi), float(c["D"][sel].mean()), float(np.ptp(c["D"][sel]))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--grid", default="24x12")
    ap.add_argument("--t-end", type=float, default=12.0)
    ap.add_argument("--out", default="docs/figures/spheroids")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    grid = (8, 4) if a.quick else sc.parse_grids(a.grid, "--grid")[0]
    T = 0.4 if a.quick else a.t_end
    t0 = time.perf_counter()
    Gs = (0.05, 1.0) if a.quick else (0.0125, 0.025, 0.05, 0.1, 0.2, 1.0)
    fig13 = [run(out, G, np.pi / 4, grid, T, device=a.device, every_kt=0.02 if G in (0.025, 0.1) else 0.05) for G in Gs]
    for c in fig13:
        print(f"fig13 G={c['G']:<6} {c['status']} D_end={c['D'][-1]:.4f} ({c['wall']:.0f} s)", flush=True)
    th0s = (0.0, 0.25 * np.pi) if a.quick else (0.0, 0.13 * np.pi, 0.25 * np.pi, 0.35 * np.pi)
    fig15 = [run(out, 0.1, th, grid, T, device=a.device, tag="f15_") for th in th0s]
    for c in fig15:
        print(f"fig15 theta0={c['theta0'] / np.pi:.2f}pi {c['status']} ({c['wall']:.0f} s)", flush=True)
    t16 = 0.3 if a.quick else 0.595
    fig16 = [run(out, 0.1, th, grid, t16, fields=True, every_kt=t16, device=a.device, tag="f16_")
             for th in (0.25 * np.pi, 0.13 * np.pi)]
    # relaxation from two shapes of the G = 0.1 run (stop at kt = 0.4 and 0.8), Fig. 17
    stops = (0.2,) if a.quick else (0.4, 0.8)
    relax_T = 0.3 if a.quick else 4.0
    fig17 = []
    for ts in stops:
        c = run(out, 0.1, np.pi / 4, grid, ts + relax_T, schedule=[[0.0, 1.0], [ts, 0.0]], device=a.device,
                tag=f"relax{ts:g}_", every_kt=0.02)
        try:
            c["fit"] = relaxation.fit_relaxation(c["t"], c["D"], 1 / 3, ts, 0.1, start=2.0, floor=2e-4)
        except ValueError as e:
            c["fit"] = None
            c["fit_error"] = str(e)
        c["t_stop"] = ts
        fig17.append(c)
    write(out, fig13, fig15, fig16, fig17, grid)
    print(f"total {time.perf_counter() - t0:.0f} s")


def d_theta_figure(plt, cases, label, title, path, theta_line=None):
    """D_xy and theta / pi against kt, one line per case (label(case) in the legend)."""
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for c in cases:
        ax[0].plot(c["t"], c["D"], label=label(c))
        ax[1].plot(c["t"], c["theta"] / np.pi)
    if theta_line is not None:
        ax[1].axhline(theta_line, color="k", ls=":", lw=0.8)
    ax[0].set_ylabel("D_xy")
    ax[1].set_ylabel("theta / pi")
    for x in ax:
        x.set_xlabel("kt")
    ax[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def write(out, fig13, fig15, fig16, fig17, grid):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d_theta_figure(plt, fig13, lambda c: f"G={c['G']:g}", "Fig. 13: oblate spheroid b/c = 2, theta0 = pi/4",
                   out / "fig13.png")

    fig, ax = plt.subplots(1, 2, figsize=(10, 5))
    for axi, (G, times) in zip(ax, ((0.025, (0.0, 0.1, 0.2, 0.3)), (0.1, (0.195, 0.395, 0.595, 0.795)))):
        c = next((c for c in fig13 if c["G"] == G), None)
        if c is None:
            continue
        with h5py.File(c["path"], "r") as f:
            ft = f["frames/t"][...]
            X = f["frames/x"]
            ring = f["mesh/meridians_0"][...][:, (c["grid"][1] // 2)]
            for k, tt in enumerate(times):
                i = int(np.argmin(np.abs(ft - tt)))
                p = X[i][ring]
                axi.plot(np.append(p[:, 0], p[0, 0]), np.append(p[:, 1], p[0, 1]) + 0.0 * k, "-o", ms=3,
                         label=f"kt={ft[i]:.3f}")
        axi.set_aspect("equal")
        axi.set_title(f"G = {G:g}")
        axi.legend(fontsize=7)
    fig.suptitle("Fig. 14: marker points on the xy-trace")
    fig.tight_layout()
    fig.savefig(out / "fig14.png", dpi=130)
    plt.close(fig)

    d_theta_figure(plt, fig15, lambda c: f"theta0={c['theta0'] / np.pi:.2f} pi",
                   "Fig. 15: G = 0.1, b/c = 2 (dotted: the seed's 0.13 pi)", out / "fig15.png", theta_line=0.13)

    fig, ax = plt.subplots(2, 2, figsize=(10, 7))
    for c in fig16:
        with h5py.File(c["path"], "r") as f:
            fr = f["frames"]
            ang = fr["trace_angle"][-1]
            o = np.argsort(ang)
            for a_, key in zip(ax.ravel(), ("trace_ut", "trace_thickness", "trace_T1", "trace_T2")):
                a_.plot(ang[o] / np.pi, fr[key][-1][o], "o-", ms=3, label=f"theta0={c['theta0'] / np.pi:.2f} pi")
                a_.set_title(key.replace("trace_", ""))
                a_.set_xlabel("meridional angle / pi")
    ax[0, 0].legend(fontsize=7)
    fig.suptitle(f"Fig. 16: G = 0.1, kt = {fig16[0]['t'][-1]:.3f}")
    fig.tight_layout()
    fig.savefig(out / "fig16.png", dpi=130)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    for c in fig17:
        s = (c["t"] - c["t_stop"]) / 0.1
        sel = s >= 0
        ax.semilogy(s[sel], np.maximum(c["D"][sel] - 1 / 3, 1e-8), label=f"stop at kt={c['t_stop']:g}")
        if c.get("fit"):
            f = c["fit"]
            ss = np.linspace(*f.window, 50)
            ax.semilogy(ss, f.amplitude * np.exp(-(ss - f.window[0]) / f.tau), "k:", lw=1)
    ax.set_xlabel("t E h / (mu a)")
    ax.set_ylabel("D_xy - 1/3")
    ax.legend(fontsize=7)
    fig.suptitle("Fig. 17: relaxation of the spheroid")
    fig.tight_layout()
    fig.savefig(out / "fig17.png", dpi=130)
    plt.close(fig)

    rows = ["| run | G | theta0/pi | dt | outcome | D_xy(0) | late D_xy (mean, swing) | late theta/pi (mean, swing) | T' | f/k |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    fs, incl = [], []
    for name, group in (("fig13", fig13), ("fig15", fig15)):
        for c in group:
            Tp, f = tank_treading(c["path"])
            th_m, th_s, D_m, D_s = c["late"] = late_inclination(c, f)
            if c["status"] == "completed" and c["G"] == 0.1:
                fs.append(f)
                incl.append(th_m)
            outcome = c["status"] if c["status"] == "completed" else "stopped: " + c["reason"].split(";")[0]
            rows.append(f"| {name} | {c['G']:g} | {c['theta0'] / np.pi:.2f} | {c['dt']:.4g} | {outcome} | {c['D'][0]:.4f} | "
                        f"{D_m:.4f} ({D_s:.3f}) | {th_m:.4f} ({th_s:.3f}) | {Tp:.3f} | {f:.3f} |")
    taus = [c["fit"].tau for c in fig17 if c.get("fit")]
    fits = "; ".join(f"stop at kt={c['t_stop']:g}: tau = {c['fit'].tau:.2f} over t' in [{c['fit'].window[0]:.1f}, "
                     f"{c['fit'].window[1]:.1f}], rms residual {c['fit'].residual:.1e}" if c.get("fit") else
                     f"stop at kt={c['t_stop']:g}: {c.get('fit_error')}" for c in fig17)
    crit = [c for c in fig13 if c["G"] >= 0.2]
    head = ["| quantity | seed | here |", "| --- | --- | --- |",
            f"| D_xy^0 at b/c = 2 | 1/3 | {fig13[0]['D'][0]:.4f} |",
            f"| tank-treading f/k (G = 0.1) | 0.30 | {np.mean(fs):.3f} |" if fs else "",
            f"| long-time inclination theta/pi (G = 0.1) | 0.13 (about 21 deg) | {np.mean(incl):.3f} ({180 * np.mean(incl):.1f} deg) |" if incl else "",
            f"| relaxation time tau (mu a / E h) | 7.0 | {np.mean(taus):.2f} |" if taus else "",
            "| critical G | just below 0.2 | " + ", ".join(f"G={c['G']:g}: {c['status']}, late D {c['late'][2]:.3f}" for c in crit) + " |"]
    text = (f"oblate spheroid b/c = 2, seed law, energy forces, grid {grid[0]}x{grid[1]}, RK2, dt = min(0.01, half "
            f"the explicit limit)\n\n" + "\n".join(r for r in head if r) + "\n\nRelaxation fits: " + fits + "\n\n" +
            "\n".join(rows) + "\n")
    (out / "spheroids.md").write_text(text)
    (out / "spheroids.csv").write_text("\n".join(r.strip("|").replace(" | ", ",") for r in rows if "---" not in r) + "\n")
    print(text)


if __name__ == "__main__":
    main()
