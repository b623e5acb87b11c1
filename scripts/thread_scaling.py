"""Every CPU core in one run (issue 21): the time of an RK2 step and of each component of a velocity
evaluation with numerics.threads = 1, 2, 4, ... side by side in one run on one machine, and the
speed-up over one thread. The split launches (the all-pairs far field, the near-field entries) give
the bits of one thread (checked here on the step's positions too); the other passes stay serial,
and the table shows what share of a step they leave (Amdahl's ceiling).

    python scripts/thread_scaling.py --out docs/performance/threads          # 32x16, 64x32
    python scripts/thread_scaling.py --quick --out /tmp/thr                   # smoke test
"""

from __future__ import annotations

import argparse
from pathlib import Path

import benchmark  # scripts/benchmark.py: the timing loop
import numpy as np
import warp as wp

from warpcapsule import model as mdl
from warpcapsule import scene as sc
from warpcapsule import simulation as sim
from warpcapsule import threads


def timed(fn, min_time):
    """benchmark.py's timing loop (a warm-up, then repeats for min_time and at least 3) on the CPU."""
    return benchmark.timed(fn, lambda: None, min_time=min_time)


def case(N, M, n_threads, min_time):
    scene = sc.from_dict({"capsule": {"grid": [N, M]}, "membrane": {"G": 0.05},
                          "time": {"integrator": "rk2", "dt": 1e-4, "t_end": 1.0}, "output": {"frames": False}})
    m = mdl.Model.from_scene(scene, threads=n_threads)
    s = sim.Simulation(m, checks=[])
    m.flow.set_time(0.0)
    for _ in range(3):  # the same three steps on every thread count: their positions must be the same bits
        s._advance(1e-4)
    x_after = s.state.x.numpy().copy()
    step = timed(lambda: s._advance(1e-4), min_time)
    v = m.velocity()
    x = m.vectors(m.X)
    u = m.zeros(m.types.vec3, m.n_nodes)
    parts = {"forces": lambda: v.forces.evaluate(x),
             "far field": lambda: v.far.evaluate(x, v.forces.outputs["tri_q"]),
             "near field": lambda: v.near.evaluate(x, v.far.outputs["far"], m.flow.grad_u, v.coef, u)}
    if v.constraint is not None:
        parts["volume constraint"] = lambda: v.constraint.project(x, u)
    v(x, u)
    total = timed(lambda: v(x, u), min_time)
    comp = {k: timed(f, min_time / 2) for k, f in parts.items()}
    return dict(grid=f"{N}x{M}", nodes=m.n_nodes, threads=n_threads, step_ms=step * 1e3, eval_ms=total * 1e3,
                **{f"{k} ms": t * 1e3 for k, t in comp.items()}), x_after


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grids", default="32x16,64x32")
    ap.add_argument("--threads", default=None, help="thread counts (default 1, 2, 4, ... up to the cores)")
    ap.add_argument("--min-time", type=float, default=1.0, help="seconds of repeats per timing")
    ap.add_argument("--out", default="docs/performance/threads")
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    if a.quick:
        a.grids, a.min_time = "12x6", 0.05
    cores = threads.available_cores()
    counts = ([int(v) for v in a.threads.split(",")] if a.threads else
              sorted({1, *(c for c in (2, 4, 8, 16, 32) if c <= cores), cores}))
    rows = []
    for N, M in sc.parse_grids(a.grids, "--grids"):
        ref = None
        for n in counts:
            r, x = case(N, M, n, a.min_time)
            ref = x if ref is None else ref
            r["identical"] = bool(np.array_equal(x, ref))
            rows.append(r)
            print(f"{r['grid']} threads {n}: step {r['step_ms']:.2f} ms, evaluation {r['eval_ms']:.2f} ms, "
                  + ", ".join(f"{k} {v:.2f}" for k, v in r.items() if k.endswith(" ms") and k not in ("step_ms",)),
                  flush=True)
    comps = [k for k in rows[0] if k.endswith(" ms")]
    head = (f"CPU: {cores} cores available; warp {wp.config.version}; RK2 step of a sphere (G = 0.05, energy forces); "
            "component times of one velocity evaluation; speed-up over 1 thread of the same grid")
    head += ("; 'rest of the step' = step - 2 evaluations (RK2: the advection passes, the stage arithmetic, "
             "the health checks)")
    md = [head, "", "| grid | nodes | threads | step ms | speed-up | evaluation ms | " + " | ".join(comps) +
          " | rest of the step ms | serial share at 1 thread | same positions as 1 thread |",
          "| --- | --- | --- | --- | --- | --- | " + " | ".join("---" for _ in comps) + " | --- | --- | --- |"]
    for r in rows:
        one = next(q for q in rows if q["grid"] == r["grid"] and q["threads"] == counts[0])
        serial = 1 - 2 * (one["far field ms"] + one["near field ms"]) / one["step_ms"]
        md.append(f"| {r['grid']} | {r['nodes']} | {r['threads']} | {r['step_ms']:.2f} | {one['step_ms'] / r['step_ms']:.2f} | "
                  f"{r['eval_ms']:.2f} | " + " | ".join(f"{r[k]:.2f}" for k in comps) +
                  f" | {r['step_ms'] - 2 * r['eval_ms']:.2f} | {100 * serial:.0f} % | {'yes' if r['identical'] else 'NO'} |")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "thread_scaling.md").write_text("\n".join(md) + "\n")
    keys = list(rows[0])
    (out / "thread_scaling.csv").write_text(",".join(keys) + "\n" + "\n".join(",".join(str(r[k]) for k in keys)
                                                                             for r in rows) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
