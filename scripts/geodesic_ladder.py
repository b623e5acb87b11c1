"""Geodesic ladders of scripts/fine_grids.py's tables: D_inf and theta_inf per subdivision level, the observed
ratio of the last two differences, and a Richardson value with its error bar, per case.

    python scripts/geodesic_ladder.py --tables docs/fine_grids/fine_grids_cpu.csv,docs/fine_grids/geodesic_more_cpu.csv,\\
        docs/fine_grids/gpu_h100/fine_grids.csv --out docs/fine_grids/convergence_geodesic.md

A later table's row of the same case and mesh replaces an earlier one. Levels are taken from s = 2 up while
they are consecutive and completed. D_inf: D_s + d_s r / (1 - r) with d_s the last difference and r = d_s / d_(s-1),
where |r| < 1, its bar the larger of that correction and half the finest level's late swing (D_spread);
"not converging" where the differences do not shrink (a membrane that wrinkles at the grid scale). theta_inf:
the finest level's, with the last change (at least 1e-4) as its bar.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

FLOATS = ("D_inf", "theta_inf", "D_spread", "compressed_area", "T_min_late")


def read_tables(paths):
    rows, order = {}, []
    for p in paths:
        for r in csv.DictReader(open(p)):
            r = {k: (float(v) if v not in ("", None) else (0.0 if k == "D_spread" else float("nan")))
                 if k in FLOATS else v for k, v in r.items()}
            if r["case"] not in order:
                order.append(r["case"])
            rows[(r["case"], r["mesh"])] = r
    return rows, order


def ladder(rows, case):
    lv = []
    for s in range(2, 9):
        r = rows.get((case, f"geodesic:{s}"))
        if r is None or r["status"] != "completed":
            break
        lv.append((s, r))
    return lv


def summarise(lv):
    D = [r["D_inf"] for _, r in lv]
    th = [r["theta_inf"] for _, r in lv]
    d = [b - a for a, b in zip(D[:-1], D[1:])]
    out = dict(levels=[s for s, _ in lv], D=D, theta=th, d=d, r=None, D_rich=None, D_bar=None)
    if len(d) >= 2 and d[-2] != 0:
        r = d[-1] / d[-2]
        out["r"] = r
        if -1 < r < 1:  # shrinking differences, of one sign or alternating (the geometric series' sum either way)
            corr = d[-1] * r / (1 - r)
            out["D_rich"] = D[-1] + corr
            out["D_bar"] = max(abs(corr), 0.5 * lv[-1][1]["D_spread"])
    out["theta_bar"] = max(abs(th[-1] - th[-2]), 1e-4) if len(th) > 1 else None
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tables", required=True, help="fine_grids.csv tables, CSV,... (later ones replace earlier rows)")
    ap.add_argument("--out", default="convergence_geodesic.md")
    a = ap.parse_args(argv)
    rows, order = read_tables(a.tables.split(","))
    md = ["# Geodesic ladders (scripts/fine_grids.py, dt = auto; D_inf and theta_inf: means over the last 2 kt)", "",
          f"Tables: {', '.join(a.tables.split(','))}.", "",
          "| case | levels | D_inf per level | differences | r | D_inf | theta_inf / pi per level | theta_inf / pi | "
          "compressed area (finest) | T_min, late (finest) |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for case in order:
        lv = ladder(rows, case)
        if len(lv) < 3:
            continue
        s = summarise(lv)
        fin = lv[-1][1]
        val = f"{s['D_rich']:.5f} ± {s['D_bar']:.1e}" if s["D_rich"] is not None else "not converging"
        md.append(f"| {case} | s = {s['levels'][0]}-{s['levels'][-1]} | {', '.join('%.5f' % x for x in s['D'])} | "
                  f"{', '.join('%+.1e' % x for x in s['d'])} | {'-' if s['r'] is None else '%.2f' % s['r']} | {val} | "
                  f"{', '.join('%.4f' % x for x in s['theta'])} | {s['theta'][-1]:.4f} ± {s['theta_bar']:.0e} | "
                  f"{fin['compressed_area']:.2f} | {fin['T_min_late']:.3g} |")
    Path(a.out).write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
