"""Wall time per time step for a ladder of grids on one device, both membrane schemes.

    python scripts/timing.py --device cpu --grids 16x8,32x16
    python scripts/timing.py --device cuda:0 --grids 16x8,32x16,64x32,128x64 --out timing_cuda.md

Each case: build the model, run 3 warm-up steps (kernel compilation), then time `--steps` steps of
the stepper alone (synchronised) and report ms per step, ms per velocity evaluation and the number
of target-source pairs of the all-pairs sum per evaluation. Writes a markdown table (and CSV).
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import warp as wp

from warpcapsule import model as mdl
from warpcapsule import scene as sc
from warpcapsule import stepper as stp


def time_case(grid, forces, integrator, device, steps, precision="fp64"):
    scene = sc.from_dict({"capsule": {"grid": list(grid)}, "membrane": {"forces": forces, "G": 0.05},
                          "time": {"integrator": integrator, "dt": 1e-4}})
    m = mdl.Model.from_scene(scene, device=device, precision=precision)
    m.flow.set_time(0.0)
    vel = m.velocity()
    st = stp.Stepper(stp.INTEGRATORS[integrator], m)
    x = wp.clone(m.arrays["X"])
    x2 = wp.zeros_like(x)
    for _ in range(3):
        st.step(vel, x, 1e-4, x2)
        vel.after_step(x2)
        x, x2 = x2, x
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    for _ in range(steps):
        st.step(vel, x, 1e-4, x2)
        vel.after_step(x2)
        x, x2 = x2, x
    wp.synchronize_device(device)
    dt = (time.perf_counter() - t0) / steps
    pairs = m.n_nodes * m.mesh.edges.shape[0]
    return dict(grid=f"{grid[0]}x{grid[1]}", nodes=m.n_nodes, forces=forces, integrator=integrator,
                ms_step=dt * 1e3, ms_eval=dt * 1e3 / stp.INTEGRATORS[integrator].stages, pairs=pairs,
                device=device, precision=precision)


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--device", default="cpu")
    p.add_argument("--grids", default="16x8,32x16")
    p.add_argument("--forces", default="energy,seed")
    p.add_argument("--integrator", default="rk2")
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--precision", default="fp64")
    p.add_argument("--out", default=None)
    a = p.parse_args(argv)
    wp.init()
    dev = wp.get_device(a.device)
    rows = []
    for grid in sc.parse_grids(a.grids):
        for forces in a.forces.split(","):
            n = max(3, a.steps if grid[0] <= 64 or dev.is_cuda else a.steps // 4)
            r = time_case(grid, forces, a.integrator, a.device, n, a.precision)
            rows.append(r)
            print(f"{r['grid']:>8} {forces:6} {r['nodes']:6d} nodes  {r['ms_step']:9.3f} ms/step  "
                  f"{r['ms_eval']:9.3f} ms/eval  {r['pairs']:.3g} pairs/eval", flush=True)
    head = (f"device {a.device} ({dev.name}; host {platform.processor() or platform.machine()}), {a.precision}, "
            f"{a.integrator}, warp {wp.config.version}")
    md = [head, "", "| grid | nodes | forces | ms/step | ms/evaluation | pairs/evaluation |",
          "| --- | --- | --- | --- | --- | --- |"]
    md += [f"| {r['grid']} | {r['nodes']} | {r['forces']} | {r['ms_step']:.3f} | {r['ms_eval']:.3f} | {r['pairs']:.3g} |"
           for r in rows]
    text = "\n".join(md) + "\n"
    print(text)
    if a.out:
        Path(a.out).write_text(text)


if __name__ == "__main__":
    main()
