"""Wrinkles of a compressed membrane with bending (issue 15): the shape's spherical-harmonic spectrum.

    python scripts/wrinkles.py --cases neo-hookean:0.05:b0.00028,neo-hookean:0.05:b0.001 \
        --meshes geodesic:3,geodesic:4 --t-end 6 --runs RUNS --out docs/fine_grids/wrinkles

Runs (or reads, or resumes) the cases of scripts/fine_grids.py (LAW:G:bBETA, dt = "auto", frames every
0.25 kt) and reads each frame of the late window (the last --window kt) with analysis.shape_spectrum: the
power P_l of the radial function about the centroid per degree l, averaged over the window's frames.

What to read. The steady tank-treading shape is point-symmetric about its centroid (the flow and the
geodesic mesh are), so it has even degrees only: the odd share is a check (round-off). A smooth shape
falls geometrically in the even degrees (an ellipsoid of D = 0.08 by about 1/300 per step of 2; the
`decay` column is the geometric mean of P_(l+2) / P_l over l = 2..8). A wrinkle of wavelength w adds a
hump near l (l + 1) = (2 pi R / w)^2, grid-scale roughness a rise in the top degrees: the `rise` columns
give the largest P_l / P_(l-2) over even l >= 6 and where (above 1: the spectrum rises there), the
top-quarter share the power of the top quarter of the degrees among those >= 6. Below either, the
smooth shape's own power masks what it does not exceed: a wrinkle of rms amplitude below sqrt(P_l) R at
degree l would not show (`mask` at l = 8, 10, 12). Below about 1e-11 (G = 0.05) to 1e-12 (G = 0.0125) on
s = 4 the spectrum flattens: the discretisation's own error in the deformed shape (the rest sphere reads
1e-30), the floor.

The estimates beside them: a sphere of bending modulus E_B = beta E h a^2 buckles under a compressive
tension 2 (E_B E h)^(1/2) / a = 2 beta^(1/2) / G in units mu k a (Zoelly's, also the axially compressed
cylinder's), at the wavelength 2 pi beta^(1/4) a; a free flat plate under the run's most compressive
tension T_min < 0 can buckle at wavelengths down to 2 pi (kappa / |T_min|)^(1/2) with kappa = beta / G (units
mu k a^3): a lower bound, not a selected wavelength (at the shell's threshold it is the shell's wavelength
over 2^(1/2)). --at T ends the window at kt = T instead of each run's last frame, so runs of different
lengths are compared over the same window. Writes wrinkles.md, wrinkles.csv (the summary, with D_inf,
its late swing and theta_inf over the window of fine_grids.py, the last 2 kt) and wrinkle_spectra.csv (P_l per run).
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np

from warpcapsule import analysis, output

from fine_grids import run_case, write_csv


def late_spectrum(path: Path, window: float, at: float | None = None):
    """(l, P_l averaged over the frames of the `window` kt ending at kt = `at` (default: the last frame), R,
    frames used, the run's membrane)."""
    run = output.read_run(path)
    tris, weight = run.mesh["triangles"], run.mesh["tri_weight"]
    ft = run.frames_t
    end = ft[-1] if at is None else at
    if end > ft[-1] + 1e-9:
        raise SystemExit(f"--at {at:g}: {path} has frames to kt = {ft[-1]:g} only")
    use = np.flatnonzero((ft >= end - window - 1e-9) & (ft <= end + 1e-9))
    spectra, radii = [], []
    for k in use:
        l, P, R = analysis.shape_spectrum(run.frame("x", int(k)), tris, weight)
        spectra.append(P)
        radii.append(R)
    return l, np.mean(spectra, axis=0), float(np.mean(radii)), len(use), run.scene.membrane


def summarise(case: str, mspec: str, row: dict, l, P, R, n_frames: int, membrane) -> dict:
    G, beta = membrane.G, membrane.bending
    T = -row["T_min_late"]  # the most compressive tension's size (a plate estimate needs compression)
    nan = float("nan")
    out = dict(case=case, mesh=mspec, nodes=row["nodes"], status=row["status"], kt=round(row["t"], 3), frames=n_frames,
               l_max=int(l[-1]), D_inf=row["D_inf"], D_swing=row["D_spread"], theta_inf=row["theta_inf"],
               T_min=row["T_min_late"],
               threshold=2 * math.sqrt(beta) / G, plate=2 * math.pi * math.sqrt(beta / G / T) if beta > 0 and T > 0 else nan,
               shell=2 * math.pi * beta ** 0.25 if beta > 0 else nan,
               decay=float(np.exp(np.mean(np.log(P[4:10:2] / P[2:8:2])))) if l[-1] >= 8 else nan,
               steps=row["steps"], wall_s=row["wall_s"], rise=nan, l_rise=-1, top_share=nan, odd_share=nan, rms_6up=nan, mask_8=nan, mask_10=nan, mask_12=nan)
    if l[-1] < 8:  # a mesh too coarse to carry degrees above the smooth shape's (s <= 2)
        return out
    ev = np.arange(6, l[-1] + 1, 2)
    r = P[ev] / P[ev - 2]
    hi = l >= 6
    top = l > l[-1] - (l[-1] + 1) // 4
    out.update(rise=float(r.max()), l_rise=int(ev[np.argmax(r)]), top_share=float(P[top].sum() / P[hi].sum()),
               odd_share=float(P[hi & (l % 2 == 1)].sum() / P[hi].sum()), rms_6up=math.sqrt(P[hi].sum()) * R,
               **{f"mask_{k}": math.sqrt(P[k]) * R if k <= l[-1] else nan for k in (8, 10, 12)})
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--cases", default="neo-hookean:0.0125:b0.00028")
    ap.add_argument("--meshes", default="geodesic:2,geodesic:3")
    ap.add_argument("--t-end", type=float, default=10.0)
    ap.add_argument("--window", type=float, default=2.0, help="the late window (kt) the spectra are averaged over")
    ap.add_argument("--at", type=float, default=None, help="end the window at this kt (default: each run's last frame)")
    ap.add_argument("--runs", default=None, help="where the run files are (default OUT/runs)")
    ap.add_argument("--out", default="wrinkles")
    a = ap.parse_args(argv)
    out = Path(a.out)
    runs = Path(a.runs) if a.runs else out / "runs"
    out.mkdir(parents=True, exist_ok=True)
    runs.mkdir(parents=True, exist_ok=True)
    rows, spectra = [], []
    for case in a.cases.split(","):
        for ms in a.meshes.split(","):
            row = run_case(case, ms, a.t_end, a.device, runs)
            p = runs / f"{case.replace(':', '_')}_{ms.replace(':', '_')}.h5"
            l, P, R, nf, membrane = late_spectrum(p, a.window, a.at)
            rows.append(summarise(case, ms, row, l, P, R, nf, membrane))
            spectra.append((case, ms, l, P))
            print(rows[-1], flush=True)
    write_csv(out / "wrinkles.csv", rows)
    with open(out / "wrinkle_spectra.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["case", "mesh", "l", "P_l"])
        for case, ms, l, P in spectra:
            w.writerows([case, ms, int(li), f"{pi:.6e}"] for li, pi in zip(l, P))
    where = f"the last {a.window:g} kt" if a.at is None else f"kt {a.at - a.window:g}-{a.at:g}"
    md = [f"# Wrinkles: the late shape's spectrum ({a.device}, dt = auto, runs to kt >= {a.t_end:g}, spectra averaged "
          f"over {where}; D_inf, its swing and theta_inf over each run's last 2 kt; columns: scripts/wrinkles.py)", "",
          "| case | mesh | nodes | status | kt | l_max | D_inf (swing) | theta_inf / pi | T_min (mu k a) | "
          "buckling tension 2 beta^1/2 / G | "
          "decay | largest rise (at l) | top-quarter share | odd share | mask at l = 8, 10, 12 (a) | "
          "shell wavelength (a) | plate wavelength (a) | steps | wall s |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        md.append(f"| {r['case']} | {r['mesh']} | {r['nodes']} | {r['status']} | {r['kt']:.2f} | {r['l_max']} | "
                  f"{r['D_inf']:.5f} ({r['D_swing']:.1e}) | {r['theta_inf']:.4f} | {r['T_min']:.3g} | {r['threshold']:.3g} | "
                  f"{r['decay']:.3g} | "
                  f"{r['rise']:.3g} ({r['l_rise']}) | {r['top_share']:.2g} | {r['odd_share']:.1e} | "
                  f"{r['mask_8']:.1e}, {r['mask_10']:.1e}, {r['mask_12']:.1e} | {r['shell']:.3f} | {r['plate']:.3f} | "
                  f"{r['steps']} | {r['wall_s']:.0f} |")
    md += ["", "P_l per even degree (l = 2, 4, ...):", ""]
    for case, ms, l, P in spectra:
        md.append(f"- {case} {ms}: " + ", ".join(f"{P[k]:.1e}" for k in range(2, len(l), 2)))
    (out / "wrinkles.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
