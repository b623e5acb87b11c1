"""Tank-treading frequency of the b/c = 2 oblate spheroid (seed §5, Fig. 15) over whole periods.

The seed quotes f/k = 0.30 (f the angular frequency of the membrane's rotation); docs/results.md
used to quote it from kt 6-12, shorter than one tank-treading period (about 20 kt). Here each
inclination theta0 = 0, 0.13 pi, 0.25 pi, 0.35 pi at G = 0.1 runs to kt = --t-end (a sweep:
warpcapsule.sweep, so the points run in parallel and a rerun reuses them), and f/k is the markers'
mean angular speed over the largest whole number of marker periods that fits in [--from, t_end]
(the window is stated). The swing of theta and D_xy is reported over that window too.

    python scripts/spheroid_periods.py --out docs/figures/spheroids/periods    # ~10 min on 2 CPU cores
    python scripts/spheroid_periods.py --quick --out /tmp/sp                    # smoke test
"""

from __future__ import annotations

import argparse
from pathlib import Path

import h5py
import numpy as np

from warpcapsule import analysis, sweep

SWEEP = """
description = "b/c = 2 spheroid, G = 0.1: tank-treading over whole periods"
base = "spheroid"
outputs = ["status", "wall", "steps"]
[axes]
"capsule.theta0" = [{thetas}]
"capsule.grid" = [{grid}]
"time.t_end" = [{t_end}]
"output.every" = [{every}]
"output.fields" = [false]
"output.frames" = [false]
"""


def angular_speed(t, angles, window):
    """f/k: the markers' mean angular speed over the last `window` of kt (analysis.marker_period gives
    the reduced period T' = k T / (4 pi) = 1 / (2 f / k))."""
    return 1.0 / (2.0 * analysis.marker_period(t, angles, window))


def whole_periods(t, angles, t_from):
    """(f/k, window start, window end, periods): the speed first over [t_from, t_end], then over the
    largest whole number of its periods ending at t_end."""
    w0 = angular_speed(t, angles, t[-1] - t_from)
    period = 2 * np.pi / w0
    n = int((t[-1] - t_from) // period)
    if n < 1:
        return w0, t_from, t[-1], round((t[-1] - t_from) / period, 2)
    return angular_speed(t, angles, n * period + 1e-9), t[-1] - n * period, t[-1], n


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--t-end", type=float, default=40.0)
    ap.add_argument("--from", dest="t_from", type=float, default=10.0)
    ap.add_argument("--grid", default="24,12")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--out", default="docs/figures/spheroids/periods")
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    thetas = [0.0, 0.13 * np.pi, 0.25 * np.pi, 0.35 * np.pi]
    if a.quick:
        a.t_end, a.t_from, a.grid, thetas = 1.0, 0.3, "8,4", thetas[:2]
    out = Path(a.out)
    sw = sweep.load_sweep(text=SWEEP.format(thetas=", ".join(repr(float(v)) for v in thetas), grid=f"[{a.grid}]",
                                            t_end=a.t_end, every=5))
    rows = sweep.run_sweep(sw, out / "runs", echo=print, workers=a.workers, progress=False)
    lines = [f"b/c = 2 oblate spheroid, seed law, G = 0.1, grid {a.grid.replace(',', 'x')}, kt 0-{a.t_end:g}; f/k = "
             f"the markers' mean angular speed over whole marker periods ending at kt = {a.t_end:g} (from kt >= "
             f"{a.t_from:g}); the seed: f/k = 0.30", "",
             "| theta0 / pi | status | window kt | periods | f/k | theta / pi mean (swing) | D_xy mean (swing) | "
             "f/k over kt 6-12 |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for th, r in zip(thetas, rows):
        with h5py.File(out / "runs" / r["file"], "r") as f:
            t = f["frames/t"][...]
            ang = f["frames/marker_angle"][...]
            D = f["diagnostics/D_xy"][...].reshape(len(t), -1)[:, 0]
            theta = f["diagnostics/theta"][...].reshape(len(t), -1)[:, 0]
        fk, t0, t1, n = whole_periods(t, ang, a.t_from)
        sel = t >= t0 - 1e-12
        k12 = t <= 12.0 + 1e-9  # the window quoted before: kt 6-12 (half the run in a --quick one)
        fk_short = angular_speed(t[k12], ang[k12], min(6.0, t[k12][-1] / 2))
        lines.append(f"| {th / np.pi:.2f} | {r['status']} | {t0:.2f}-{t1:.2f} | {n} | {fk:.4f} | "
                     f"{theta[sel].mean() / np.pi:.4f} ({np.ptp(theta[sel]) / np.pi:.4f}) | {D[sel].mean():.4f} "
                     f"({np.ptp(D[sel]):.4f}) | {fk_short:.4f} |")
    (out / "periods.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
