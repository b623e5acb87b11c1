"""Eigenvalues of the velocity linearised about the unstressed sphere, for both membrane schemes.

For each grid: the largest real part of sigma G over the non-neutral modes (units E h / (mu a); > 0
means a growing mode no time step cures), the number of growing modes, the neutral ones, and the
relaxation times -1 / Re(sigma G) of the l = 2 shape modes beside the theory's 12.08 and 1.358.

    python scripts/stability_table.py --grids 8x4,16x8,24x12 --out docs/figures/stability.md
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from warpcapsule import model as mdl
from warpcapsule import scene as sc
from warpcapsule import stability, theory



def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--grids", default="8x4,16x8,24x12")
    ap.add_argument("--forces", default="seed,energy")
    ap.add_argument("--law", default="seed")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    slow_th, fast_th = theory.relaxation_times()
    rows = ["| scheme | grid | max Re(sigma G) | growing modes | neutral | l=2 slow tau (theory "
            f"{slow_th:.2f}) | l=2 fast tau (theory {fast_th:.3f}) | spectral radius G | asymmetry | s |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for forces in a.forces.split(","):
        for N, M in sc.parse_grids(a.grids):
            t0 = time.perf_counter()
            m = mdl.Model.from_scene(sc.from_dict({"capsule": {"grid": [N, M]},
                                                   "membrane": {"G": 1.0, "forces": forces, "law": a.law}}))
            J = stability.linearised_velocity(m)
            ev = np.linalg.eigvals(J)
            scale = np.abs(ev).max()
            neutral = np.abs(ev) < 1e-6 * scale
            rest = ev[~neutral]
            taus = stability.l2_relaxation_times(m, J)
            slow = taus[taus > 5]
            fast = taus[taus <= 5]
            Jn = J / np.abs(J).max()
            asym = np.linalg.norm(Jn - Jn.T) / np.linalg.norm(Jn + Jn.T)
            rng = lambda v: f"{v.min():.3f}-{v.max():.3f}" if len(v) else "-"  # noqa: E731
            rows.append(f"| {forces} | {N}x{M} | {rest.real.max():+.4f} | {int((rest.real > 1e-6 * scale).sum())} | "
                        f"{int(neutral.sum())} | {rng(slow)} | {rng(fast)} | {scale:.2f} | {asym:.2f} | "
                        f"{time.perf_counter() - t0:.0f} |")
            print(rows[-1], flush=True)
    text = f"law {a.law}; eigenvalues of du/dx at rest (finite differences), sigma in units of k at G = 1\n\n" + "\n".join(rows) + "\n"
    print(text)
    if a.out:
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(text)


if __name__ == "__main__":
    main()
