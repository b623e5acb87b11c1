"""The run loop: a model, a stepper, scheduled writers and checks (in the manner of Oceananigans).

    sim = Simulation(model, path="out.h5", progress=True)
    result = sim.run()

Every `output.every` steps a frame is taken: diagnostics, node positions (if asked) and the fields the
scene asks for, flushed to HDF5. Every `checks.every` steps the health checks run (warpcapsule/health.py);
the first fatal one stops the run with its reason, the step and the time, keeping every good frame
(status "stopped" in the file). At the end the steady-state detector classifies each capsule
(outcome: steady / elongating / unsettled).

Time steps: a number gives fixed steps (the last step of each segment of the flow schedule shortened
to land on the breakpoint). time.dt = "auto" steps adaptively with the integrator's embedded error
estimate (Bogacki-Shampine rk23): a step is accepted when the largest local error of a node
position is below time.tol, the next step is 0.9 (tol/err)^(1/3) times this one (between 0.2 and
5 times), and no step exceeds time.dt_max or the estimate of the explicit stability limit
(stepper.explicit_dt_limit); every accepted dt goes to /diagnostics/dt.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import numpy as np
import warp as wp

from . import analysis as an
from . import diagnostics as dg
from . import health
from . import stepper as stp
from .health import StopRun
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
    rejections: int = 0
    outcome: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.status == "completed"


class Finished(Exception):
    """Not a failure: the run may end early (e.g. every capsule steady and checks.stop_when_steady)."""


def deformation_limit(limit: float = 0.95):
    """A frame check: stop once D_xy exceeds `limit` (an elongation no grid of this size follows)."""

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
        self.checks = [] if checks is None else list(checks)
        self.meta = meta or {}
        self.frame_callbacks = list(frame_callbacks)
        self.frame_checks = list(frame_checks)
        self.analyses = an.analyses_for(self)
        self.monitor = health.HealthMonitor(model) if checks is None else None
        self._checked_step = -1
        self.dt_history = []
        self.rejections = 0
        # fixed steps on a GPU replay a captured CUDA graph (one per step size and shear rate)
        use_graph = wp.get_device(model.device).is_cuda and sc.numerics.cuda_graph
        self._graphs = {} if use_graph else None
        self._seen = set()
        self.outcome = []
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
        if self.monitor is not None:
            # the health check of this step (if it ran) measured this very state
            h = self.monitor.last if self._checked_step == self.step_count else self.monitor.measure(self.state.x)
            d.update({"min_area_ratio": h["min_area"], "min_normal_cos": h["min_cos"],
                      "aspect_growth": h["aspect_growth"]})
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
        self.last_frame = d
        for chk in self.frame_checks:
            chk(self, d)
        if self.scene.checks.stop_when_steady and self.t > 0:
            if all(o in ("steady", "periodic") for o in self._outcomes()):
                raise Finished()
        return d

    def _outcomes(self):
        c = self.scene.checks
        t = self.series("t")
        return [health.steady_state(t, self.series("D_xy", k), self.series("theta", k), c.steady_window, c.steady_tol,
                                    c.steady_theta)
                for k in range(self.model.mesh.n_capsules)]

    def _check(self):
        if self.monitor is not None and self.step_count % self.scene.checks.every == 0:
            self.monitor.check(self, self.state.x)
            self._checked_step = self.step_count
        if self.checks:
            xh = self.state.x.numpy()
            for chk in self.checks:
                chk(self, xh)

    # -- loop ------------------------------------------------------------------------------
    def _segments(self, t_end: float):
        """Time segments between the flow schedule's breakpoints: a step never straddles one."""
        cuts = [b for b in self.model.breakpoints() if 0.0 < b < t_end]
        edges = [0.0] + cuts + [t_end]
        return list(zip(edges[:-1], edges[1:]))

    def _step_in_place(self, h: float):
        """One step that leaves the result in state.x (same buffer): capturable as a CUDA graph."""
        self.stepper.step(self.velocity, self.state.x, self.t, h, self.x_new)
        self.velocity.after_step(self.x_new)
        wp.copy(self.state.x, self.x_new)

    def _smoothing_due(self) -> bool:
        n = self.scene.numerics
        return n.smoothing and (self.step_count + 1) % n.smoothing_every == 0

    def _accept(self):
        """x_new becomes the state: the volume restore, then the seed's smoothing when it is due."""
        self.state.x, self.x_new = self.x_new, self.state.x
        self.velocity.after_step(self.state.x)
        if self._smoothing_due():
            advect.launch_smooth_rings(self.k_adv, self.state.x, self.model.arrays["xi_p"],
                                       self.model.arrays["xi_m"], self.x_new)
            self.state.x, self.x_new = self.x_new, self.state.x

    def _advance(self, h: float):
        if self._graphs is not None and not self._smoothing_due():
            key = (round(h, 15), self.model.shear_rate(self.t))
            g = self._graphs.get(key)
            if g is None and key in self._seen:
                with wp.ScopedCapture(device=self.model.device) as cap:
                    self._step_in_place(h)
                g = self._graphs[key] = cap.graph
            if g is not None:
                wp.capture_launch(g)
                self.stepper.evaluations += self.tableau.stages
            else:
                self._seen.add(key)  # the first step of a kind runs eagerly (compiles kernels)
                self._step_in_place(h)
            return
        self.stepper.step(self.velocity, self.state.x, self.t, h, self.x_new)
        self._accept()

    def run(self, t_end: float | None = None) -> RunResult:
        sc = self.scene
        t_end = sc.time.t_end if t_end is None else t_end
        adaptive = sc.time.dt == "auto"
        segments = self._segments(t_end)
        if adaptive:
            n_est = None
        else:
            dt = float(sc.time.dt)
            plan = [(a, b, max(1, int(np.ceil((b - a) / dt - 1e-9)))) for a, b in segments]
            n_est = sum(n for _, _, n in plan)
        if self.path is not None:
            self.writer = H5Writer(self.path, self.model, self.meta)
        bar = None
        if self.progress:
            from tqdm import tqdm

            bar = tqdm(total=n_est if n_est else None, unit="step", dynamic_ncols=True, leave=True)
        wall0 = _time.perf_counter()
        status, reason = "completed", ""
        final = {}
        self._bar = bar
        try:
            final = self._frame()
            if adaptive:
                final = self._run_adaptive(segments, t_end) or final
            else:
                for a, b, n in plan:
                    for k in range(n):
                        t_next = b if k == n - 1 else a + (k + 1) * dt
                        h = t_next - self.t
                        self._advance(h)
                        self.dt_history.append(h)
                        final = self._after(t_next, n_est) or final
        except Finished:
            final = self.last_frame
        except StopRun as e:
            status = "stopped"
            reason = f"{e.reason} at step {self.step_count}, t = {self.t:.6g}"
            if e.advice:
                reason += f"; {e.advice}"
        finally:
            if bar is not None:
                bar.close()
            wall = _time.perf_counter() - wall0
            self.outcome = self._outcomes()
            if self.writer is not None:
                if self.dt_history:
                    self.writer.write_dt(self.dt_history)
                self.writer.close(status, reason, wall_time=wall, steps=self.step_count,
                                  evaluations=self.stepper.evaluations, stop_step=self.step_count,
                                  stop_time=self.t, rejections=self.rejections, outcome=",".join(self.outcome))
        return RunResult(status=status, reason=reason, steps=self.step_count, t=self.t, wall_time=wall,
                         evaluations=self.stepper.evaluations, final=final, frames=len(self.history["t"]),
                         dt_history=self.dt_history, rejections=self.rejections, outcome=self.outcome)

    def _after(self, t_new, n_total=None):
        """Bookkeeping after an accepted step: checks, frames, progress."""
        self.step_count += 1
        self.t = t_new
        self._check()
        final = None
        last = n_total is not None and self.step_count == n_total
        if self.step_count % self.scene.output.every == 0 or last:
            final = self._frame()
        if self._bar is not None:
            self._bar.update(1)
            if final is not None:
                self._bar.set_postfix(D_xy=f"{final['D_xy'][0]:.4f}", t=f"{self.t:.3f}")
        return final

    def _run_adaptive(self, segments, t_end):
        sc = self.scene
        tol = float(sc.time.tol)
        limit = stp.scene_dt_limit(sc)
        h_cap = min(float(sc.time.dt_max), 0.9 * limit)
        h = min(h_cap, 0.1 * limit)
        err = wp.zeros(1, dtype=self.model.scalar, device=self.model.device)
        final = None
        order = self.tableau.order
        for a, b in segments:
            while self.t < b - 1e-12 * max(1.0, b):
                hh = min(h, b - self.t)
                self.stepper.step(self.velocity, self.state.x, self.t, hh, self.x_new)
                advect.launch_max_norm(self.k_adv, self.stepper.err, err)
                e = float(err.numpy()[0]) / tol
                if not np.isfinite(e):
                    e = 1e6
                if e <= 1.0:
                    self._accept()
                    self.dt_history.append(hh)
                    t_new = b if hh == b - self.t else self.t + hh
                    final = self._after(t_new) or final
                    fac = 5.0 if e == 0 else min(5.0, max(0.2, 0.9 * e ** (-1.0 / (order))))
                else:
                    self.rejections += 1
                    fac = max(0.2, 0.9 * e ** (-1.0 / order))
                h = min(h_cap, hh * fac) if hh == h or e > 1.0 else min(h_cap, max(h, hh * fac))
                if h < 1e-9 * max(1.0, t_end):
                    raise StopRun(f"the adaptive time step collapsed to {h:.3g}", "check the scene (a stiffer "
                                  "membrane needs a finer time resolution), or use a fixed time.dt", "dt")
        if self.history["t"][-1] != self.t:
            final = self._frame()
        return final

    def series(self, name: str, capsule: int = 0) -> np.ndarray:
        if name == "t":
            return np.asarray(self.history["t"])
        return np.asarray([v[capsule] for v in self.history[name]])
