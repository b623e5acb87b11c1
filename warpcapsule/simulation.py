"""The run loop: a model, a stepper, scheduled writers and checks (in the manner of Oceananigans).

    sim = Simulation(model, path="out.h5", progress=True)
    result = sim.run()

Every `output.every` steps a frame is taken: diagnostics, node positions (if asked) and the fields the
scene asks for, flushed to HDF5. After every step the checks run; the first fatal one stops the run
with its reason, the step and the time, keeping every good frame (status "stopped" in the file).
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field

import numpy as np
import warp as wp

from . import analysis as an
from . import diagnostics as dg
from . import stepper as stp
from .kernels import advect
from .output import H5Writer


@dataclass
class RunResult:
    status: str  # "completed" or "stopped"
    reason: str
    steps: int
    t: float
    wall_time: float
    evaluations: int
    final: dict = field(default_factory=dict)
    frames: int = 0
    dt_history: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.status == "completed"


class StopRun(Exception):
    def __init__(self, reason: str, advice: str = ""):
        super().__init__(reason)
        self.reason = reason
        self.advice = advice


def sawtooth_limit(limit: float = 0.05):
    """A frame check: stop once the grid-scale oscillation exceeds `limit` of the capsule size."""

    def check(sim, d):
        worst = float(np.max(d["sawtooth"]))
        if worst > limit:
            raise StopRun(f"grid-scale (sawtooth) oscillation {worst:.3g} above {limit:g} of the capsule size",
                          "use the energy-consistent forces, a smaller dt, or numerics.smoothing = true")

    return check


def deformation_limit(limit: float = 0.95):
    def check(sim, d):
        if float(np.max(d["D_xy"])) > limit:
            raise StopRun(f"D_xy {float(np.max(d['D_xy'])):.3f} above {limit:g}: the grid no longer resolves the shape",
                          "use a finer capsule.grid")

    return check


def check_finite(sim, x: np.ndarray):
    if not np.all(np.isfinite(x)):
        bad = int(np.argmax(~np.all(np.isfinite(x), axis=1)))
        raise StopRun(f"non-finite node position (node {bad})", "use a smaller time.dt, or dt = \"auto\"")


class Simulation:
    def __init__(self, model, path=None, progress: bool = False, checks=None, meta: dict | None = None,
                 frame_callbacks=(), frame_checks=()):
        self.model = model
        sc = model.scene
        self.scene = sc
        self.velocity = model.velocity()
        self.state = model.state()
        T = model.types
        n = model.n_nodes
        d = model.device
        self.k_adv = advect.build(model.scalar)
        self.tableau = stp.INTEGRATORS[sc.time.integrator]
        self.stepper = stp.Stepper(self.tableau, n, T.vec3, d, self.k_adv)
        self.x_new = wp.zeros(n, dtype=T.vec3, device=d)
        self.u = wp.zeros(n, dtype=T.vec3, device=d)
        self.diag = dg.Diagnostics(model)
        self.path = path
        self.progress = progress
        self.checks = [check_finite] if checks is None else list(checks)
        self.meta = meta or {}
        self.frame_callbacks = list(frame_callbacks)
        self.frame_checks = list(frame_checks)
        self.analyses = an.analyses_for(self)
        self.t = 0.0
        self.step_count = 0
        self.history = {k: [] for k in ("t", "D_xy", "theta", "volume", "area", "umax", "sawtooth")}
        self.writer = None

    # -- frames -----------------------------------------------------------------------------
    def _frame(self):
        self.velocity(self.state.x, self.t, self.u)
        x = self.state.x.numpy().astype(np.float64)
        u = self.u.numpy().astype(np.float64)
        d = self.diag(x, u)
        for k in self.history:
            self.history[k].append(self.t if k == "t" else d[k].copy())
        arrays = {}
        if self.scene.output.frames:
            arrays["x"] = x
        for a in self.analyses:
            scal, arr = a(self, x, u, d)
            d.update(scal)
            arrays.update(arr)
        for cb in self.frame_callbacks:
            arrays.update(cb(self, x, u) or {})
        if self.writer is not None:
            self.writer.write_frame(self.t, self.step_count, d, arrays)
        for chk in self.frame_checks:
            chk(self, d)
        return d

    # -- loop ------------------------------------------------------------------------------
    def _segments(self, t_end: float):
        """Time segments between the flow schedule's breakpoints: a step never straddles one."""
        cuts = [b for b in self.model.breakpoints() if 0.0 < b < t_end]
        edges = [0.0] + cuts + [t_end]
        return list(zip(edges[:-1], edges[1:]))

    def _advance(self, h: float):
        sc = self.scene
        self.stepper.step(self.velocity, self.state.x, self.t, h, self.x_new)
        self.state.x, self.x_new = self.x_new, self.state.x
        self.velocity.after_step(self.state.x)
        if sc.numerics.smoothing:
            advect.launch_smooth_rings(self.k_adv, self.state.x, self.model.arrays["xi_p"],
                                       self.model.arrays["xi_m"], self.x_new)
            self.state.x, self.x_new = self.x_new, self.state.x

    def run(self, t_end: float | None = None) -> RunResult:
        """Fixed steps of time.dt; the last step of each segment of the flow schedule is shortened to
        land on the breakpoint (so a stop of the shear is exact)."""
        sc = self.scene
        t_end = sc.time.t_end if t_end is None else t_end
        dt = float(sc.time.dt)
        segments = self._segments(t_end)
        plan = []
        for a, b in segments:
            n = max(1, int(np.ceil((b - a) / dt - 1e-9)))
            plan.append((a, b, n))
        n_steps = sum(n for _, _, n in plan)
        every = sc.output.every
        if self.path is not None:
            self.writer = H5Writer(self.path, self.model, self.meta)
        bar = None
        if self.progress:
            from tqdm import tqdm

            bar = tqdm(total=n_steps, unit="step", dynamic_ncols=True, leave=True)
        wall0 = _time.perf_counter()
        status, reason = "completed", ""
        final = {}
        try:
            final = self._frame()
            for a, b, n in plan:
                for k in range(n):
                    t_next = b if k == n - 1 else a + (k + 1) * dt
                    self._advance(t_next - self.t)
                    self.step_count += 1
                    self.t = t_next
                    if self.checks:
                        xh = self.state.x.numpy()
                        for chk in self.checks:
                            chk(self, xh)
                    if self.step_count % every == 0 or self.step_count == n_steps:
                        final = self._frame()
                    if bar is not None:
                        bar.update(1)
                        if self.step_count % max(1, every) == 0:
                            bar.set_postfix(D_xy=f"{final['D_xy'][0]:.4f}", t=f"{self.t:.3f}")
        except StopRun as e:
            status = "stopped"
            reason = f"{e.reason} at step {self.step_count}, t = {self.t:.6g}"
            if e.advice:
                reason += f"; {e.advice}"
        finally:
            if bar is not None:
                bar.close()
            wall = _time.perf_counter() - wall0
            if self.writer is not None:
                self.writer.close(status, reason, wall_time=wall, steps=self.step_count,
                                  evaluations=self.stepper.evaluations, stop_step=self.step_count,
                                  stop_time=self.t)
        return RunResult(status=status, reason=reason, steps=self.step_count, t=self.t, wall_time=wall,
                         evaluations=self.stepper.evaluations, final=final, frames=len(self.history["t"]))

    def series(self, name: str, capsule: int = 0) -> np.ndarray:
        if name == "t":
            return np.asarray(self.history["t"])
        return np.asarray([v[capsule] for v in self.history[name]])
