"""Error against run time: a convergence and cost study of a scene (`warpcapsule convergence`).

A study reruns a scene over a ladder of grids, over time steps (fixed dt) or tolerances (dt =
"auto"), over integrators and precisions. Each run gives chosen outputs:
  D_xy@T     D_xy at kt = T (cubic interpolation between frames)
  D_inf      mean of D_xy over the last unit of kt (a steady value)
  theta_inf  mean of theta / pi over the last unit of kt (after t = 0)
  theta2_inf mean of theta_2 / pi (the phase of the trace's l = 2 harmonic) over the last unit of kt (after t = 0)
  volume     largest |V/V0 - 1| over the run
  Sxy        Sigma_xy / Sigma^S at the end (turns the stresslet on)
and its wall time, steps, seconds per step and device. The reference of an output is the Richardson
extrapolation of its three finest-grid values (each at the study's finest time resolution), with the
observed order p from those three: f_inf = f3 + (f3 - f2) / ((h2/h3)^p - 1), h = 1/N. The error of
every run is |f - f_inf|; the estimated error of the finest grid is |f3 - f_inf|. The time ladder
gives the temporal order the same way. The cheapest run (wall time) reaching each accuracy level is
the recommendation.
"""

from __future__ import annotations

import csv
import logging
import math
import platform
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import model as mdl
from . import scene as sc
from . import simulation as sim
from . import stepper as stp


def richardson(values, hs):
    """(limit, observed order) from the last three values at mesh sizes hs (decreasing).

    Non-monotone or non-converging data give (nan, nan); fewer than three values are refused."""
    if len(values) < 3 or len(hs) < 3:
        raise ValueError(f"richardson needs three values at three mesh sizes, got {len(values)} and {len(hs)}")
    f1, f2, f3 = (float(v) for v in values[-3:])
    h1, h2, h3 = (float(h) for h in hs[-3:])
    d1, d2 = f1 - f2, f2 - f3
    if d2 == 0.0:
        return f3, float("inf")
    if d1 == 0.0 or d1 * d2 < 0:
        return float("nan"), float("nan")
    r = d1 / d2

    def g(p):
        return (h1**p - h2**p) / (h2**p - h3**p) - r

    lo, hi = 0.05, 12.0
    if g(lo) * g(hi) > 0:
        return float("nan"), float("nan")
    from scipy.optimize import brentq

    p = brentq(g, lo, hi, xtol=1e-14, rtol=4 * np.finfo(float).eps)
    return f3 - d2 / ((h2 / h3) ** p - 1.0), p


EXACT = {"volume": 0.0}  # outputs whose exact value is known: the volume is conserved
# (when the three finest grid values are not monotone, the reference is the finest value)


def output_value(name: str, s) -> float:
    t = s.series("t")
    if name.startswith("D_xy@"):
        # cubic through the frames (linear interpolation would add (frame spacing)^2 D''/8, which
        # swamps the time-step error being measured)
        from scipy.interpolate import CubicSpline

        T = float(name.split("@", 1)[1])
        if T > t[-1] + 1e-12:
            return float("nan")
        return float(CubicSpline(t, s.series("D_xy"))(T))
    if name == "D_inf":
        return float(s.series("D_xy")[t >= t[-1] - 1.0].mean())
    if name in ("theta_inf", "theta2_inf"):  # not the frame at t = 0: a sphere's trace is a circle, its theta noise
        from .diagnostics import late_window

        th = late_window(t, s.series("theta" if name == "theta_inf" else "theta_2"), 1.0, after_start=True)
        return float((th / math.pi).mean())
    if name == "volume":
        return float(np.abs(s.series("volume") - 1.0).max())
    if name == "Sxy":
        return float(s.last_frame["Sxy"][0])
    raise ValueError(f"--outputs {name!r}: allowed D_xy@T, D_inf, theta_inf, theta2_inf, volume, Sxy")


@dataclass
class Run:
    grid: tuple  # scene.MeshLevel
    dt: object
    integrator: str
    precision: str
    device: str
    outputs: dict
    wall: float
    steps: int
    status: str
    errors: dict = field(default_factory=dict)

    @property
    def label(self):
        return f"{self.grid.label} dt={self.dt} {self.integrator} {self.precision}"

    @property
    def summary(self):
        return f"{self.label}: " + ", ".join(f"{k}={v:.6g}" for k, v in self.outputs.items()) + f" ({self.wall:.1f} s)"


def run_one(scene, grid, dt, integrator, precision, device, outputs, tol=None) -> Run:
    grid = grid if isinstance(grid, sc.MeshLevel) else sc.MeshLevel("latlong", grid)
    over = {**grid.keys, "time.integrator": integrator, "output.frames": False}
    if dt == "auto":
        over.update({"time.dt": "auto", "time.integrator": integrator if stp.INTEGRATORS[integrator].adaptive else "rk23"})
        if tol is not None:
            over["time.tol"] = tol
    else:
        over["time.dt"] = float(dt)
    if "Sxy" in outputs:
        over["output.stresslet"] = True
    s2 = scene.replace(**over)
    m = mdl.Model.from_scene(s2, device=device, precision=precision)
    s = sim.Simulation(m)
    r = s.run()
    vals = {o: (output_value(o, s) if len(s.series("t")) else float("nan")) for o in outputs}
    label_dt = dt if dt != "auto" else f"auto(tol={tol if tol is not None else s2.time.tol:g})"
    return Run(grid, label_dt, s2.time.integrator, precision, device, vals, r.wall_time, r.steps, r.status)


def study(scene, grids, dts, integrators=("rk2",), precisions=("fp64",), outputs=("D_inf",), device="cpu",
          tols=None, log=None):
    """Run the ladders; returns (runs, references, orders) with errors filled in. log(message) takes a line
    per run (default: the `warpcapsule.convergence` logger at INFO; the command line prints them).

    grids: list of scene.MeshLevel (or (N, M) of latlong grids), coarse to fine, one family; dts: fixed time steps (coarse to fine) or ["auto"] with
    tols (loose to tight). The space ladder runs every grid with dt = "auto" at space_tol (each grid at
    its own stable step, so the coarse grids stay cheap; its time error is checked by the time ladder),
    the first integrator (rk23 for auto) and the first precision; the time ladder runs the finest grid
    over dts (or tols) for every integrator and precision."""
    warn = log or logging.getLogger(__name__).warning  # a ladder that is not monotone
    log = log or logging.getLogger(__name__).info
    runs = []
    space_tol = min(tols) if tols else 1e-6
    space = []
    for g in grids:
        r = run_one(scene, g, "auto", "rk23", precisions[0], device, outputs, space_tol)
        runs.append(r)
        space.append(r)
        log(r.summary)
    time_runs = _time_ladders(scene, grids, dts, tols, integrators, precisions, outputs, device, runs, log)
    refs, orders = analyse(space, time_runs, outputs, dts, warn)
    fill_errors(runs, refs, outputs)
    return runs, refs, orders


def analyse(space, time_runs, outputs, dts, log=None):
    """References (Richardson over the space ladder) and observed orders (space, and time per ladder)."""
    log = log or logging.getLogger(__name__).warning  # a ladder that is not monotone: worth seeing
    refs, orders = {}, {}
    hs = [r.grid.h for r in space]
    for o in outputs:
        vals = [r.outputs[o] for r in space]
        if o in EXACT:
            refs[o], orders[(o, "space")] = EXACT[o], float("nan")
        elif len(vals) >= 3:
            refs[o], orders[(o, "space")] = richardson(vals, hs)
            if not np.isfinite(refs[o]):
                # not monotone: the finest value is the reference, its last change the error scale
                refs[o] = vals[-1]
                log(f"{o}: the grid ladder is not monotone ({', '.join(f'{v:.6g}' for v in vals[-3:])}); the "
                    f"reference is the finest grid's value, known to about {abs(vals[-1] - vals[-2]):.2g}")
        else:
            refs[o], orders[(o, "space")] = vals[-1], float("nan")
    for integ, prec, series in time_runs:
        if dts != ["auto"] and len(series) >= 3:
            for o in outputs:
                _, orders[(o, f"time {integ} {prec}")] = richardson([r.outputs[o] for r in series], list(dts))
    return refs, orders


def fill_errors(runs, refs, outputs):
    """Each run's error |f - f_inf| against the references (nan where a reference is)."""
    for r in runs:
        r.errors = {o: abs(r.outputs[o] - refs[o]) if np.isfinite(refs[o]) else float("nan") for o in outputs}


def _time_ladders(scene, grids, dts, tols, integrators, precisions, outputs, device, runs, log):
    """The time ladder on the finest grid of the space ladder, for every integrator and precision."""
    g = grids[-1]
    time_runs = []
    steps_list = list(dts) if dts != ["auto"] else ["auto"] * len(tols)
    for integ in integrators:
        for prec in precisions:
            series = []
            for k, dt in enumerate(steps_list):
                tol = tols[k] if dt == "auto" else None
                r = run_one(scene, g, dt, integ, prec, device, outputs, tol)
                runs.append(r)
                log(r.summary)
                series.append(r)
            time_runs.append((integ, prec, series))
    return time_runs


def load(folder):
    """Runs of a finished study from its convergence.csv, re-analysed with the current rules:
    (runs, references, orders, outputs)."""
    rows = list(csv.DictReader(open(Path(folder) / "convergence.csv")))
    outputs = [k for k in rows[0] if k not in ("grid", "dt", "integrator", "precision", "device", "status", "wall_s",
                                              "steps", "s_per_step") and not k.startswith(("err_", "precision_err_"))]
    runs = []
    for r in rows:
        grid = sc.parse_meshes(r["grid"], "convergence.csv grid")[0]
        runs.append(Run(grid, r["dt"], r["integrator"], r["precision"], r["device"], {o: float(r[o]) for o in outputs},
                        float(r["wall_s"]), int(r["steps"]), r["status"]))
    space = [r for r in runs if str(r.dt).startswith("auto")]
    if not space:  # an older study: the space ladder at its finest fixed dt
        first = (runs[0].integrator, runs[0].precision)
        by_grid = {}
        for r in runs:
            if (r.integrator, r.precision) == first:
                best = by_grid.get(r.grid)
                if best is None or float(r.dt) < float(best.dt):
                    by_grid[r.grid] = r
        space = [by_grid[g] for g in sorted(by_grid)]
    finest = min(r.grid.h for r in runs)
    time_runs = {}
    for r in runs:
        if r.grid.h == finest and not str(r.dt).startswith("auto"):
            time_runs.setdefault((r.integrator, r.precision), []).append(r)
    dts = sorted({float(r.dt) for rs in time_runs.values() for r in rs}, reverse=True) or ["auto"]
    tl = [(i, p, sorted(rs, key=lambda r: -float(r.dt))) for (i, p), rs in time_runs.items()]
    refs, orders = analyse(space, tl, outputs, dts, log=lambda *_: None)
    fill_errors(runs, refs, outputs)
    return runs, refs, orders, outputs


def pareto(runs, output):
    """Runs on the error-against-wall-time front (no run both cheaper and more accurate)."""
    pts = sorted(runs, key=lambda r: r.wall)
    front, best = [], math.inf
    for r in pts:
        e = r.errors[output]
        if e < best:
            front.append(r)
            best = e
    return front


def recommend(runs, refs, output, levels=(0.01, 0.001)):
    out = []
    if refs[output] == 0.0:  # an exact zero (the volume drift): relative levels do not apply
        worst = max(r.errors[output] for r in runs)
        return [f"{output}: every run within {worst:.2g} of the exact 0"]
    for lev in levels:
        target = lev * abs(refs[output])
        ok = [r for r in runs if r.errors[output] <= target]
        if ok:
            r = min(ok, key=lambda r: r.wall)
            out.append(f"for {100 * lev:g} % in {output}: {r.grid.label}, dt = {r.dt}, {r.integrator}, "
                       f"{r.precision}: {r.wall:.1f} s on {r.device}")
        else:
            out.append(f"for {100 * lev:g} % in {output}: no run of this study reaches it")
    return out


def precision_error(runs, r, o) -> float:
    """|value - the fp64 run's value| for a run of another precision on the same grid, dt and
    integrator (the error the precision adds, beside the discretisation error); nan otherwise."""
    if r.precision == "fp64":
        return float("nan")
    ref = next((q for q in runs if q.precision == "fp64" and q.grid.label == r.grid.label and q.dt == r.dt
                and q.integrator == r.integrator), None)
    return abs(r.outputs[o] - ref.outputs[o]) if ref is not None else float("nan")


def write(out: Path, scene_name, runs, refs, orders, outputs, device):
    out.mkdir(parents=True, exist_ok=True)
    host = platform.processor() or platform.machine()
    with open(out / "convergence.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["grid", "dt", "integrator", "precision", "device", "status", "wall_s", "steps", "s_per_step"]
                   + [f"{o}" for o in outputs] + [f"err_{o}" for o in outputs]
                   + [f"precision_err_{o}" for o in outputs])
        for r in runs:
            w.writerow([r.grid.label, r.dt, r.integrator, r.precision, r.device, r.status, f"{r.wall:.4g}",
                        r.steps, f"{r.wall / max(r.steps, 1):.4g}"] + [f"{r.outputs[o]:.10g}" for o in outputs]
                       + [f"{r.errors[o]:.3g}" for o in outputs]
                       + [f"{precision_error(runs, r, o):.3g}" for o in outputs])
    md = [f"# Convergence and cost: {scene_name}", "", f"device {device} (host {host}); error: against the "
          "Richardson reference (the discretisation's); vs fp64: what a precision other than fp64 adds "
          "(against the fp64 run of the same grid, dt and integrator)", "",
          "| grid | dt | integrator | precision | wall s | steps | ms/step | " + " | ".join(
              f"{o} | error | vs fp64" for o in outputs) + " |",
          "| --- | --- | --- | --- | --- | --- | --- | " + " | ".join("--- | --- | ---" for _ in outputs) + " |"]
    for r in runs:
        md.append(f"| {r.grid.label} | {r.dt} | {r.integrator} | {r.precision} | {r.wall:.2f} | {r.steps} | "
                  f"{1e3 * r.wall / max(r.steps, 1):.2f} | " + " | ".join(
                      f"{r.outputs[o]:.6g} | {r.errors[o]:.2e} | " + (
                          f"{precision_error(runs, r, o):.2e}" if r.precision != "fp64" else "")
                      for o in outputs) + " |")
    md += ["", "| output | Richardson reference | observed orders |", "| --- | --- | --- |"]
    for o in outputs:
        ords = ", ".join(f"{k[1]}: {v:.2f}" for k, v in orders.items() if k[0] == o)
        md.append(f"| {o} | {refs[o]:.8g} | {ords} |")
    md.append("")
    for o in outputs:
        md += ["- " + line for line in recommend(runs, refs, o)]
    (out / "convergence.md").write_text("\n".join(md) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(outputs), figsize=(5.5 * len(outputs), 4.5), squeeze=False)
    for ax, o in zip(axes[0], outputs):
        for r in runs:
            e = max(r.errors[o], 1e-17)
            ax.loglog(r.wall, e, "o", ms=4, color="C0" if r.precision == "fp64" else "C3")
            ax.annotate(f"{r.grid.label} {r.dt} {r.integrator}", (r.wall, e), fontsize=5)
        fr = pareto(runs, o)
        ax.loglog([r.wall for r in fr], [max(r.errors[o], 1e-17) for r in fr], "k-", lw=1, label="cheapest front")
        for lev in (0.01, 0.001):
            ax.axhline(lev * abs(refs[o]), color="gray", ls=":", lw=0.8)
        ax.set_xlabel(f"wall time s ({device})")
        ax.set_ylabel(f"|{o} - reference|")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "convergence.png", dpi=130)
    plt.close(fig)
    return [out / "convergence.csv", out / "convergence.md", out / "convergence.png"]
