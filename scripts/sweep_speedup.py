"""Wall time of one sweep on 1, 2, ... Dask workers against the same points run one after another in
this process (warpcapsule.sweep), side by side in one run on one machine: the speed-up table of
issue 20. Each configuration runs the same points into its own fresh folder; the table gives the
sweep's wall time with and without the LocalCluster's start, the sum of the points' own run times,
and the ratios. With --device cuda the workers share the host's GPUs (one per card, or several per
card with --workers-list larger than the card count).

    python scripts/sweep_speedup.py --out docs/figures/sweep              # 8 points, 24x12, ~3 min on 2 cores
    python scripts/sweep_speedup.py --quick --out /tmp/sw                 # smoke test
"""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

import numpy as np

from warpcapsule import sweep, threads

SWEEP = """
description = "sweep speed-up: {n} spheres, seed law, G from 0.05 to 0.2"
base = "default"
outputs = ["D_inf", "status", "wall", "steps"]
[axes]
"membrane.G" = {{start = 0.05, stop = 0.2, num = {n}}}
"capsule.grid" = [{grid}]
"time.t_end" = [{t_end}]
"output.frames" = [false]
"""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, default=8)
    ap.add_argument("--grid", default="24,12")
    ap.add_argument("--t-end", type=float, default=2.0)
    ap.add_argument("--workers-list", default=None, help="worker counts (default: 1, 2, ... up to the cores)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default="docs/figures/sweep")
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    if a.quick:
        a.points, a.grid, a.t_end = 4, "8,4", 0.2
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    cores = threads.available_cores()
    workers = ([int(w) for w in a.workers_list.split(",")] if a.workers_list else
               sorted({1, 2, *(w for w in (4, 8, 16) if w <= cores), cores}))
    sw = sweep.load_sweep(text=SWEEP.format(n=a.points, grid=f"[{a.grid}]", t_end=a.t_end))
    from distributed import Client, LocalCluster

    results = []
    ref = None
    for w in [0] + workers:
        d = out / "runs" / f"w{w}"
        shutil.rmtree(d, ignore_errors=True)
        t0 = time.perf_counter()
        client = cluster = None
        if w:
            cluster = LocalCluster(n_workers=w, threads_per_worker=1, processes=True, dashboard_address=None,
                                   silence_logs=40)
            client = Client(cluster)
            client.run(lambda: __import__("warpcapsule").init_warp())  # warp initialised in every worker
        t1 = time.perf_counter()
        rows = sweep.run_sweep(sw, d, workers=0 if not w else None, client=client, device=a.device, progress=False,
                               echo=lambda *x: None)
        t2 = time.perf_counter()
        if client is not None:
            client.close()
            cluster.close()
        D = [r["D_inf"] for r in rows]
        if ref is None:
            ref = D
        results.append(dict(workers=w, start=t1 - t0, sweep=t2 - t1, total=t2 - t0, runs=sum(r["wall"] for r in rows),
                            same=bool(np.array_equal(D, ref)), ok=all(r["status"] == "completed" for r in rows)))
        r = results[-1]
        print(f"workers {w or 'in-process'}: start {r['start']:.1f} s, sweep {r['sweep']:.1f} s, runs {r['runs']:.1f} s, "
              f"same D_inf as in-process: {r['same']}", flush=True)
    base = results[0]["sweep"]
    lines = [f"{a.points} points ({a.grid.replace(',', 'x')} grid, kt = {a.t_end:g}), device {a.device}, "
             f"{cores} CPU cores; in-process = one after another, no Dask",
             "", "| workers | cluster start s | sweep wall s | sum of run walls s | speed-up (sweep) | "
             "speed-up (with start) | D_inf identical |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in results:
        lines.append(f"| {r['workers'] or 'in-process'} | {r['start']:.1f} | {r['sweep']:.1f} | {r['runs']:.1f} | "
                     f"{base / r['sweep']:.2f} | {base / r['total']:.2f} | {'yes' if r['same'] else 'NO'} |")
    (out / "sweep_speedup.md").write_text("\n".join(lines) + "\n")
    with open(out / "sweep_speedup.csv", "w") as fh:
        fh.write("workers,start_s,sweep_s,total_s,runs_s,speedup,speedup_with_start,identical\n")
        for r in results:
            fh.write(f"{r['workers']},{r['start']},{r['sweep']},{r['total']},{r['runs']},{base / r['sweep']},"
                     f"{base / r['total']},{r['same']}\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
