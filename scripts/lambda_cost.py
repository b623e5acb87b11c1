"""Cost of the viscosity ratio (issue 18): GMRES iterations per solve and wall time per RK2 step against
lambda, beside the lambda = 1 explicit step, side by side in one run on one device.

    python scripts/lambda_cost.py --lams 0.1,0.5,1,2,5,10 --meshes geodesic:2,geodesic:3 --steps 30 --out docs/lambda
    python scripts/lambda_cost.py --box 4 --lams 0.2,1,5 --meshes geodesic:2,geodesic:3 --out docs/lambda

--box L: the capsule in a sheared cubic box of side L (domain.type = "periodic": the single layer and, at
lambda != 1, the double layer by Ewald sums; --fourier their Fourier part, --tol domain.ewald_tol).

--solvers warp,scipy: numerics.gmres_solver side by side (warp.optim.linear's GMRES on the device, SciPy's on
the host); --restarts 8,12: the device GMRES(k)'s cycle length k (GMRESSolve.DEVICE_RESTART).

Each case: a neo-Hookean capsule (G = 0.1) from rest, fixed RK2 steps of the scene's explicit estimate,
--steps steps after one warm-up step (compilation excluded); the time per step is the median over the
steps; the iterations are the mean per solve (two solves per step). Writes lambda_cost.md/.csv.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import warp as wp

from warpcapsule import model as mdl
from warpcapsule import scene as sc
from warpcapsule import simulation as sim
from warpcapsule import stepper

from fine_grids import mesh_keys, write_csv


def one_case(a, mspec, lam, solver, box, base) -> dict:
    scene = sc.default().replace(**{"membrane.law": "neo-hookean", "membrane.G": 0.1, "flow.viscosity_ratio": lam,
                                    "time.integrator": "rk2", "time.dt": 0.01, "time.check_dt": False,
                                    **({"numerics.gmres_solver": solver} if solver else {}), **mesh_keys(mspec), **box})
    dt = stepper.scene_dt_limit(scene)
    scene = scene.replace(**{"time.dt": dt, "time.t_end": dt * (a.steps + 1)})
    s = sim.Simulation(mdl.Model.from_scene(scene, device=a.device))
    s._advance(dt)  # warm-up: compiles
    wp.synchronize_device(a.device)
    v = s.velocity
    n0, i0 = getattr(v, "solves", 0), getattr(v, "iterations_total", 0)
    ts = []
    for _ in range(a.steps):
        t0 = time.perf_counter()
        s._advance(dt)
        wp.synchronize_device(a.device)
        ts.append(time.perf_counter() - t0)
    ms = round(1e3 * float(np.median(ts)), 3)  # as tabulated (the ratio below uses the same numbers)
    its = (getattr(v, "iterations_total", 0) - i0) / max(1, getattr(v, "solves", 0) - n0)
    if lam == 1.0:
        base[mspec] = (ms, dt)
    on_dev = getattr(v, "on_device", None)
    kind = "explicit" if on_dev is None else (f"warp GMRES({v.DEVICE_RESTART})" if on_dev else "scipy")
    return dict(mesh=mspec, nodes=s.model.n_nodes, lam=lam, solve=v.name, solver=kind, dt=dt, iterations=round(its, 2),
                residual=float(getattr(v, "residual", 0.0)), ms_per_step=ms, device=a.device,
                box=a.box if a.box > 0 else "unbounded", fourier=v.far.ewald.fourier_method if a.box > 0 else "")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--lams", default="0.1,1,10")
    ap.add_argument("--meshes", default="geodesic:2")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--box", type=float, default=0.0, help="a periodic cubic box of this side (0: unbounded)")
    ap.add_argument("--fourier", default="auto", help="periodic: domain.ewald_fourier")
    ap.add_argument("--tol", type=float, default=1e-8, help="periodic: domain.ewald_tol")
    ap.add_argument("--solvers", default="auto", help="numerics.gmres_solver values side by side: auto, warp, scipy")
    ap.add_argument("--restarts", default="", help="the warp solver's GMRES(k) cycle lengths (default: the class's)")
    ap.add_argument("--out", default="lambda_cost")
    a = ap.parse_args(argv)
    box = {} if a.box <= 0 else {"domain.type": "periodic", "domain.box": [a.box] * 3, "domain.ewald_fourier": a.fourier,
                                 "domain.ewald_tol": a.tol}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, base = [], {}
    from warpcapsule.components.solve import GMRESSolve

    default_restart = GMRESSolve.DEVICE_RESTART
    restarts = [int(v) for v in a.restarts.split(",") if v] or [default_restart]
    try:
        for mspec in a.meshes.split(","):
            for lam in (float(v) for v in a.lams.split(",")):
                variants = [("", None)] if lam == 1.0 else [(sv, k) for sv in a.solvers.split(",")
                                                              for k in (restarts if sv == "warp" else [None])]
                for solver, restart in variants:
                    GMRESSolve.DEVICE_RESTART = restart or default_restart
                    rows.append(one_case(a, mspec, lam, solver, box, base))
                    print(rows[-1], flush=True)
    finally:
        GMRESSolve.DEVICE_RESTART = default_restart
    for r in rows:
        b = base.get(r["mesh"])
        r["ratio_to_lambda1"] = round(r["ms_per_step"] / b[0], 2) if b else float("nan")
        # per unit kt: each run steps at its own estimate (stepper.lambda_dt_factor)
        r["ratio_per_kt"] = round(r["ms_per_step"] / b[0] * b[1] / r["dt"], 2) if b else float("nan")
    write_csv(out / "lambda_cost.csv", rows)
    where = (f"a periodic cubic box of side {a.box:g} (Ewald tol {a.tol:g}, Fourier part {rows[0]['fourier']})"
             if a.box > 0 else "unbounded")
    lines = [f"# Cost of lambda != 1 ({a.device}, fp64, neo-Hookean G = 0.1, RK2 at the explicit estimate, "
             f"{a.steps} steps, {where})", "", "| mesh | nodes | lambda | solver | dt | GMRES iterations / solve | "
             "last residual | ms / step | / lambda = 1 | / lambda = 1 per kt |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    lines += [f"| {r['mesh']} | {r['nodes']} | {r['lam']:g} | {r['solver']} | {r['dt']:.3g} | {r['iterations']} | "
              f"{r['residual']:.1e} | "
              f"{r['ms_per_step']} | {r['ratio_to_lambda1']} | {r['ratio_per_kt']} |" for r in rows]
    (out / "lambda_cost.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
