"""Cost and error of the periodic Stokeslet sum (warpcapsule/ewald.py) against the number of sources,
beside the free-space all-pairs kernel, side by side in one run on one device.

    python scripts/ewald_cost.py --sizes 1000,4000,16000,64000 --tols 1e-4,1e-6,1e-8 --out docs/periodic
    python scripts/ewald_cost.py --device cuda:0 --sizes 1000,10000,100000,1000000 --out periodic_gpu

N random point sources of zero net force at a fixed density (--density per a^3, so the box grows as
(N / density)^(1/3), as a suspension of more capsules at one volume fraction does), as many targets;
for each tolerance the wall time of one evaluation (median of --repeat, after a warm-up that compiles),
split into the real-space kernel and the Fourier part (each of --fourier: FINUFFT on the host, or the
spectral Ewald gridding and FFT on the device), and its error against the same sum at tolerance 1e-13 (largest over targets, relative to the largest velocity; up to --error-max
sources). The all-pairs column times kernels/far_field.py's direct loop (the tiled kernel on a GPU) on the
same sources, at targets offset by half their mean spacing (the free-space sum: the cost to beat, not the
same quantity). Writes ewald_cost.md/.csv
with the growth exponent of each column (a least-squares fit of log time on log N).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
import warp as wp

from warpcapsule import ewald, threads
from warpcapsule.ewald import Ewald
from warpcapsule.kernels import far_field as kff

from fine_grids import write_csv


def timed(fn, repeat: int, device):
    fn()
    wp.synchronize_device(device)
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        wp.synchronize_device(device)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def all_pairs(k_ff, xs, X, Q, u, dev, pool, spacing):
    """The free-space all-pairs sum as runs launch it, at targets offset from the sources by half the mean
    spacing (no target on a source: a run's nodes are never its quadrature points): the tiled kernel on a
    GPU (sources padded to whole tiles, as components/far_field.py does), the direct loop on the CPU's
    threads."""
    xt = wp.array(xs + 0.5 * spacing / math.sqrt(3.0), dtype=wp.vec3d, device=dev)
    if not wp.get_device(dev).is_cuda:
        return lambda: kff.launch_all_pairs(k_ff, xt, X, Q, u, pool)
    sx, sq = kff.tiled_sources(k_ff, X, Q)
    plan = kff.TiledAllPairs(wp.float64, len(xs), sx.shape[0], dev)
    return lambda: plan(xt, sx, sq, u)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--sizes", default="1000,4000,16000")
    ap.add_argument("--tols", default="1e-4,1e-6,1e-8")
    ap.add_argument("--density", type=float, default=4.0, help="sources per a^3")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--error-max", type=int, default=20000, help="largest N whose error is measured")
    ap.add_argument("--all-pairs-max", type=int, default=70000, help="largest N the all-pairs kernel is timed at")
    ap.add_argument("--fourier", default="finufft,spectral", help="Fourier parts side by side (warpcapsule.ewald.FOURIER)")
    ap.add_argument("--threads", type=int, default=0, help="CPU threads of the Warp launches (numerics.threads; 0: all)")
    ap.add_argument("--out", default="ewald_cost")
    a = ap.parse_args(argv)
    dev = a.device
    wp.init()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    k_ff = kff.build(wp.float64)
    fouriers = []
    for f in a.fourier.split(","):  # leave out a Fourier part whose package this machine lacks, saying so
        if f not in ("finufft", "spectral"):
            raise SystemExit(f"--fourier {f!r}: finufft or spectral")
        if not ewald.fourier_available(f, wp.get_device(dev).is_cuda):
            need = ewald.fourier_package(f, dev)
            print(f"--fourier {f}: left out ({need} is not installed here" + (" with CUDA" if need == "torch" else "") + ")",
                  flush=True)
        else:
            fouriers.append(f)
    if not fouriers:
        raise SystemExit("--fourier: none of the Fourier parts can run here")
    pool = threads.pool_for(a.threads, wp.get_device(dev))
    rows = []
    for N in (int(v) for v in a.sizes.split(",")):
        rng = np.random.default_rng(N)
        L = (N / a.density) ** (1.0 / 3.0)
        box = (L, L, L)
        xs = rng.uniform(0, L, (N, 3))
        q = rng.normal(size=(N, 3))
        q -= q.mean(0)
        X, Q = (wp.array(v, dtype=wp.vec3d, device=dev) for v in (xs, q))
        u = wp.zeros(N, dtype=wp.vec3d, device=dev)
        ref = None
        if N <= a.error_max:  # the targets are the sources: compare S_per's smooth part (less each self term)
            e = Ewald(dev, wp.float64, N, N, box, tol=1e-13, fourier=fouriers[0], pool=pool)
            e.evaluate(X, X, Q, u)
            ref = u.numpy() - e.self_term() * q
        t_ap = timed(all_pairs(k_ff, xs, X, Q, u, dev, pool, a.density ** (-1.0 / 3.0)), 1 if N > 20000 else a.repeat, dev) \
            if N <= a.all_pairs_max else float("nan")
        for tol, fourier in ((float(v), f) for v in a.tols.split(",") for f in fouriers):
            e = Ewald(dev, wp.float64, N, N, box, tol=tol, fourier=fourier, pool=pool)
            t_real = timed(lambda: e.real_space(X, X, Q, u), a.repeat, dev)
            t_four = timed((lambda: e.fourier(Q)) if fourier == "finufft" else (lambda: e.spectral(Q, u)), a.repeat, dev)
            t_all = timed(lambda: e.evaluate(X, X, Q, u), a.repeat, dev)
            err = (float(np.abs(u.numpy() - e.self_term() * q - ref).max() / np.abs(ref).max()) if ref is not None
                   else float("nan"))
            grid = e.n_modes if fourier == "finufft" else e.grid_m
            row = dict(N=N, box=round(L, 3), tol=tol, fourier=fourier, rc=round(e.rc, 3), xi=round(e.xi, 3),
                       modes="x".join(map(str, grid)), pairs_per_target=round(float(e.count.numpy().mean()), 1),
                       error=err, t_real_ms=1e3 * t_real, t_fourier_ms=1e3 * t_four, t_ewald_ms=1e3 * t_all,
                       t_all_pairs_ms=1e3 * t_ap, device=dev)
            rows.append(row)
            print(row, flush=True)
    write_csv(out / "ewald_cost.csv", rows)
    threads_used = None if wp.get_device(dev).is_cuda else (pool.n if pool is not None else 1)
    write_report(out / "ewald_cost.md", rows, str(dev), a.density, threads_used, fouriers)


def write_report(path: Path, rows: list, dev: str, density: float, nthr, fouriers):
    """ewald_cost.md from the rows (one per N, tolerance and Fourier part), with the growth exponents; nthr: the
    CPU threads of a CPU run (None on a GPU)."""
    lines = [f"# Periodic Stokeslet by Ewald sums: cost and error against N ({dev}, fp64, {density:g} sources per a^3"
             + (f", {nthr} CPU threads" if nthr is not None else "") + ")", "",
             "| N | box (a) | tol | Fourier part | rc | modes (FINUFFT) or grid (spectral) | pairs / target | error | real ms "
             "| Fourier ms | Ewald ms | all-pairs ms |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        lines.append(f"| {r['N']} | {r['box']} | {r['tol']:g} | {r['fourier']} | {r['rc']} | {r['modes']} | {r['pairs_per_target']} | "
                     f"{r['error']:.2e} | {r['t_real_ms']:.1f} | {r['t_fourier_ms']:.1f} | {r['t_ewald_ms']:.1f} | "
                     f"{r['t_all_pairs_ms']:.1f} |")
    lines.append("")
    for tol, fourier in sorted({(r["tol"], r["fourier"]) for r in rows}):
        sel = [r for r in rows if r["tol"] == tol and r["fourier"] == fourier]
        if len(sel) > 1:
            n = np.log([r["N"] for r in sel])
            slope = np.polyfit(n, np.log([r["t_ewald_ms"] for r in sel]), 1)[0]
            lines.append(f"Growth exponent of the Ewald sum at tol {tol:g} ({fourier}): {slope:.2f} (N^p fit over N = "
                         f"{sel[0]['N']}-{sel[-1]['N']}).")
    ap_rows = [r for r in rows if r["tol"] == rows[0]["tol"] and r["fourier"] == fouriers[0] and np.isfinite(r["t_all_pairs_ms"])]
    if len(ap_rows) > 1:
        slope = np.polyfit(np.log([r["N"] for r in ap_rows]), np.log([r["t_all_pairs_ms"] for r in ap_rows]), 1)[0]
        lines.append(f"Growth exponent of the all-pairs kernel: {slope:.2f}.")
    path.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
