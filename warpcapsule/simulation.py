"""The run loop: a model, a state, a stepper, scheduled frames and checks (in the manner of Oceananigans).

    sim = Simulation(model, path="out.h5", progress=True)
    result = sim.run()
    sim = Simulation.resume("out.h5", t_end=4.0)      continue a run in its own file; result = sim.run()

Frames (output.every steps, or every output.interval of kt, stepped onto exactly as the flow
schedule's breakpoints are): diagnostics, node positions (if asked), the fields the scene asks for
and a checkpoint of the full State, flushed to HDF5. Health checks run every checks.every steps and
at every frame and the last step; the first fatal one stops the run with its reason, the step and the
time, keeping every good frame (status "stopped"). Ctrl-C ends it "interrupted", any other exception
"failed" with its reason. At the end the steady-state detector classifies each capsule (outcome:
steady / periodic / elongating / unsettled).

Time steps: a number gives fixed steps, counted from the start of each segment between breakpoints
and frame times (the last step of a segment shortened to land on its end), so a resumed run takes
the same steps as one never stopped. time.dt = "auto" steps adaptively with the integrator's
embedded error estimate (Bogacki-Shampine rk23): a step is accepted when the largest local error of
a node position is below time.tol, the next step is 0.9 (tol/err)^(1/3) times this one (between 0.2
and 5 times), and no step exceeds time.dt_max or 0.9 times the estimate of the explicit stability
limit (stepper.explicit_dt_limit); the proposed step is the State's `h`. A non-finite error estimate
(a stage that blew up) rejects the step at the smallest factor; one at NONFINITE_REJECTIONS step sizes in
a row stops the run at its last good step, saying that the state, not the step, gives it.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time as _time
from dataclasses import dataclass, field

import numpy as np
import warp as wp

from . import analysis as an
from . import diagnostics as dg
from . import health
from . import stepper as stp
from .errors import SceneError
from .health import StopRun
from .kernels import advect
from .output import H5Writer
from .state import State

log = logging.getLogger(__name__)

NONFINITE_REJECTIONS = 8  # adaptive steps: rejections in a row for a non-finite estimate before the stop (h / 0.2^8)
HISTORY = ("t", "D_xy", "theta", "theta_2", "volume", "area", "umax", "sawtooth")


@dataclass
class RunResult:
    status: str  # layout.STATUSES
    reason: str
    steps: int
    t: float
    wall_time: float
    evaluations: int
    final: dict = field(default_factory=dict)
    frames: int = 0
    dt_history: list = field(default_factory=list)  # the steps taken by this call of run()
    rejections: int = 0
    outcome: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.status == "completed"


class Finished(Exception):
    """Not a failure: the run may end early (e.g. every capsule steady and checks.stop_when_steady)."""


def deformation_limit(limit: float = 0.95, key: str | None = None):
    """A frame check: stop once D_xy exceeds `limit` (an elongation no grid of this size follows); `key`
    names the scene key that set it, for the reason."""
    name = f"{key} = {limit:g}" if key else f"{limit:g}"

    def check(sim, d):
        if float(np.max(d["D_xy"])) > limit:
            raise StopRun(f"D_xy {float(np.max(d['D_xy'])):.3f} above {name}: the grid no longer resolves the shape",
                          "use a finer capsule.grid" + (f", or raise {key} (1 turns the limit off)" if key else ""))

    return check


def check_finite(sim, x: np.ndarray):
    if not np.all(np.isfinite(x)):
        bad = int(np.argmax(~np.all(np.isfinite(x), axis=1)))
        raise StopRun(f"non-finite node position (node {bad})", "use a smaller time.dt, or dt = \"auto\"")


def _stored_trace_resample(model, traces: dict) -> int:
    """The geodesic trace resampling of a file without the trace_resample attribute, from the length of its
    first geodesic capsule's /frames/trace_xy[_c] (1 where the file holds no such trace)."""
    from .mesh import Geodesic

    for c, g in enumerate(model.mesh.grids):
        if g.family != "geodesic":
            continue
        n = traces.get("trace_xy" if model.n_capsules == 1 else f"trace_xy_{c}")
        if n is None:
            return 1
        base = Geodesic.trace_base(g)
        if n % base != 0:
            raise SceneError(f"resume: the stored trace of capsule {c} has {n} points, no resampling of its "
                             f"{base}-point base; this file was not written by this version's geodesic trace")
        return n // base
    return 1


class Simulation:
    """model: a Model; state: where to start (default: State.initial); writer: an open H5Writer to
    append to (resume) instead of a new file at `path`; checks: extra per-step checks f(sim, x_host)
    (replacing the health monitor); frame_callbacks f(sim, x, u) -> arrays for /frames; frame_checks
    f(sim, diag) that may raise StopRun; overwrite: replace an existing file at `path`."""

    def __init__(self, model, path=None, progress: bool = False, checks=None, meta: dict | None = None,
                 frame_callbacks=(), frame_checks=(), state: State | None = None, writer: H5Writer | None = None,
                 history: dict | None = None, overwrite: bool = False):
        self.model = model
        sc = self.scene = model.scene
        self.velocity = model.velocity()
        self.state = State.initial(model) if state is None else state
        self.tableau = stp.INTEGRATORS[sc.time.integrator]
        self.stepper = stp.Stepper(self.tableau, model, stabilizer=self.velocity.stabilizer(sc.time.integrator))
        if self.velocity.timed:  # a periodic box: each stage's lattice at its own strain
            self.stepper.on_stage = lambda tau: self.velocity.set_time(self.state.t + tau)
        self.x_new = model.zeros(model.types.vec3, model.n_nodes)
        self.k_adv = advect.build(model.scalar)
        self.diag = dg.Diagnostics(model)
        self.path, self.progress, self.meta, self.overwrite = path, progress, meta or {}, overwrite
        self.checks = [] if checks is None else list(checks)
        self.frame_callbacks, self.frame_checks = list(frame_callbacks), list(frame_checks)
        if self.scene.checks.max_deformation < 1.0:  # the scene's own elongation limit
            self.frame_checks.append(deformation_limit(self.scene.checks.max_deformation, "checks.max_deformation"))
        self.analyses = an.analyses_for(self)
        self.monitor = health.HealthMonitor(model, self.velocity.forces) if checks is None else None
        self.compression = health.Compression(self) if hasattr(self.velocity.forces, "energy") else None
        self._checked_step = -1
        self.dt_history = []
        # fixed steps on a GPU replay one captured CUDA graph (the flow and the step size are device parameters)
        self._replay = wp.get_device(model.device).is_cuda and self.graph_capable()
        self._graph, self._warm = None, False
        self.outcome = []
        self.history = {k: [] for k in HISTORY} if history is None else history
        self.writer = writer
        self._resumed = writer is not None
        self.last_frame = {}
        self._bar = None

    def graph_capable(self) -> bool:
        """Whether fixed steps may be captured as a CUDA graph (on a GPU): numerics.cuda_graph, no stabilized
        bending step (its solve checks its residual on the host) and a solve that is device work alone
        (components/solve.py `capturable`: not GMRES, the Ewald sum or BVH refits)."""
        return bool(self.scene.numerics.cuda_graph and self.stepper.stabilizer is None and self.velocity.capturable)

    @property
    def t(self) -> float:
        return self.state.t

    @property
    def step_count(self) -> int:
        return self.state.step

    # -- frames -----------------------------------------------------------------------------------
    def _frame(self):
        st = self.state
        self.model.flow.set_time(st.t)
        self.velocity.set_time(st.t)
        self.velocity(st.x, st.u)
        x = st.host_x()
        u = st.u.numpy().astype(np.float64)
        d = self.diag(x, u)
        if self.monitor is not None:
            # the health check of this step (if it ran) measured this very state
            h = self.monitor.last if self._checked_step == st.step else self.monitor.measure(st.x, st.t)
            d.update({"min_area_ratio": h["min_area"], "min_normal_cos": h["min_cos"],
                      "aspect_growth": h["aspect_growth"]})
            if "min_area_refined" in h:
                d.update({"min_area_ratio_refined": h["min_area_refined"], "min_normal_cos_refined": h["min_cos_refined"]})
            if "gap" in h:
                d["gap"] = h["gap"]
        if self.compression is not None:
            d.update(self.compression.measure(st.x, evaluated=True))
        bend = getattr(self.velocity.forces, "bending", None)
        if bend is not None:
            d["bending_energy"] = bend.energy(st.x)
        if hasattr(self.velocity, "iterations_total"):  # lambda != 1: the GMRES solves since the last frame
            v, (n0, i0) = self.velocity, getattr(self, "_gmres_mark", (0, 0))
            d["gmres_iterations"] = np.float64((v.iterations_total - i0) / max(1, v.solves - n0))
            d["gmres_residual"] = np.float64(v.residual)
            self._gmres_mark = (v.solves, v.iterations_total)
        for k in self.history:
            self.history[k].append(st.t if k == "t" else d[k].copy())
        arrays = {"x": x} if self.scene.output.frames else {}
        for a in self.analyses:
            scal, arr = a(self, x, u, d)
            d.update(scal)
            arrays.update(arr)
        for cb in self.frame_callbacks:
            arrays.update(cb(self, x, u) or {})
        st.wall = self._wall_base + (_time.perf_counter() - self._wall0)
        if self.writer is not None:
            self.writer.write_frame(st.t, st.step, d, arrays, st, x, u)
        self.last_frame = d
        if log.isEnabledFor(logging.DEBUG):
            log.debug("frame %d: step %d, kt = %.6g, D_xy %s, volume %s", len(self.history["t"]) - 1, st.step, st.t,
                      np.array2string(np.atleast_1d(d["D_xy"]), precision=5), np.array2string(
                          np.atleast_1d(d["volume"]), precision=6))
        for chk in self.frame_checks:
            chk(self, d)
        if self.scene.checks.stop_when_steady and st.t > 0:
            if all(o in ("steady", "periodic") for o in self._outcomes()):
                raise Finished()
        return d

    def _outcomes(self):
        c = self.scene.checks
        t = self.series("t")
        return [health.steady_state(t, self.series("D_xy", k), self.series("theta", k), c.steady_window, c.steady_tol,
                                    c.steady_theta)
                for k in range(self.model.n_capsules)]

    def _check(self, forced: bool):
        """Health checks: every checks.every steps, and whenever `forced` (a frame, the last step)."""
        st = self.state
        if self.monitor is not None and (forced or st.step % self.scene.checks.every == 0):
            try:
                self.monitor.check(self, st.x)
            except StopRun as e:
                raise health.Compression.explain(e, self.last_frame) from None
            self._checked_step = st.step
        if self.checks:
            xh = st.x.numpy()
            for chk in self.checks:
                chk(self, xh)

    # -- schedule ----------------------------------------------------------------------------------
    def _plan(self, t_end: float):
        """Segment ends (flow breakpoints, frame times, t_end) and the frame times of output.interval."""
        iv = float(self.scene.output.interval)
        frames = set()
        if iv > 0:
            k = 1
            while k * iv < t_end - 1e-12 * max(1.0, t_end):
                frames.add(k * iv)
                k += 1
        cuts = sorted({b for b in self.model.flow.breakpoints() if 0.0 < b < t_end} | frames | {t_end})
        return cuts, frames

    def _frame_due(self, t_new: float) -> bool:
        if t_new == self._t_end:
            return True
        if self.scene.output.interval > 0:
            return t_new in self._frame_times
        return self.state.step % self.scene.output.every == 0

    # -- steps -------------------------------------------------------------------------------------
    def _step_in_place(self, h: float):
        """One step, its size already set (stepper.set_dt), that leaves the result in state.x (same buffer):
        capturable as a CUDA graph."""
        self.stepper.stages(self.velocity, self.state.x, h, self.x_new)
        self.velocity.after_step(self.x_new)
        wp.copy(self.state.x, self.x_new)

    def _smoothing_due(self) -> bool:
        n = self.scene.numerics
        return n.smoothing and (self.state.step + 1) % n.smoothing_every == 0

    def _accept(self):
        """x_new becomes the state: the volume restore, then the seed's smoothing when it is due."""
        st = self.state
        st.x, self.x_new = self.x_new, st.x
        self.velocity.after_step(st.x)
        if self._smoothing_due():
            advect.launch_smooth_rings(self.k_adv, st.x, self.model.arrays["xi_p"], self.model.arrays["xi_m"],
                                       self.x_new)
            st.x, self.x_new = self.x_new, st.x

    def _advance(self, h: float):
        """One fixed step of size h from the state (a CUDA graph replay where possible: one graph for every
        step size, which is a device parameter set before it)."""
        if self._replay and not self._smoothing_due():
            self.stepper.set_dt(h)
            if self._graph is None and not self._warm:  # the first step runs eagerly (compiles the kernels)
                self._step_in_place(h)
                self._warm = True
            else:
                if self._graph is None:  # the second is captured
                    with wp.ScopedCapture(device=self.model.device) as cap:
                        self._step_in_place(h)
                    self._graph = cap.graph
                wp.capture_launch(self._graph)
        else:
            self.stepper.step(self.velocity, self.state.x, h, self.x_new)
            self._accept()
        self.state.evaluations += self.tableau.stages

    def _accepted(self, h: float, t_new: float):
        """Bookkeeping after an accepted step: time, strain, dt record, checks, frames, progress."""
        st = self.state
        st.strain += self._rate * h
        st.step += 1
        st.t = t_new
        self.dt_history.append(h)
        if self.writer is not None:
            self.writer.add_dt(h)
        due = self._frame_due(t_new)
        self._check(forced=due)
        final = self._frame() if due else None
        if self._bar is not None:
            self._bar.update(h)
            if final is not None:
                D = np.atleast_1d(final["D_xy"])
                if D.size == 1:
                    self._bar.set_postfix(D_xy=f"{D[0]:.4f}", steps=st.step)
                else:  # several capsules: the range over them
                    self._bar.set_postfix(D_xy=f"{D.min():.4f}-{D.max():.4f}", steps=st.step)
        return final

    def _check_interrupt(self):
        """Before each step: Ctrl-C (run's handler) stops here, between complete steps."""
        if getattr(self, "_interrupt", False):
            raise KeyboardInterrupt

    def _segment_fixed(self, a: float, b: float, dt: float):
        n = max(1, int(np.ceil((b - a) / dt - 1e-9)))
        k0 = int(round((self.state.t - a) / dt))
        if self.state.t != (a if k0 == 0 else a + k0 * dt):  # not on this segment's ladder: start one here
            a, k0 = self.state.t, 0
            n = max(1, int(np.ceil((b - a) / dt - 1e-9)))
        for k in range(k0, n):
            self._check_interrupt()
            t_next = b if k == n - 1 else a + (k + 1) * dt
            h = t_next - self.state.t
            self._advance(h)
            self._accepted(h, t_next)

    def _segment_adaptive(self, b: float):
        sc, st = self.scene, self.state
        tol, order = float(sc.time.tol), self.tableau.order
        limit = stp.scene_dt_limit(sc)
        h_cap = min(float(sc.time.dt_max), 0.9 * limit)
        if st.h is None:
            st.h = min(h_cap, 0.1 * limit)
        err = self.model.zeros(self.model.scalar, 1)
        nonfinite = 0  # consecutive steps rejected for a non-finite error estimate
        while st.t < b - 1e-12 * max(1.0, b):
            self._check_interrupt()
            h = st.h
            rem = b - st.t
            # land on b exactly when the step would end within round-off of it: a step ending at b less
            # 1e-17 would skip the frame due at b (its time would not be the frame time)
            hh = rem if h >= rem - 1e-12 * max(1.0, b) else h
            self.stepper.step(self.velocity, st.x, hh, self.x_new)
            st.evaluations += self.tableau.stages
            advect.launch_max_norm(self.k_adv, self.stepper.err, err)
            norm = float(err.numpy()[0])
            e = norm / tol
            if norm >= 0.5 * advect.NONFINITE_NORM:  # a stage blew up (advect.max_norm: a non-finite norm's value)
                nonfinite += 1
                if nonfinite >= NONFINITE_REJECTIONS:
                    raise StopRun(f"the velocity is non-finite from t = {st.t:.6g} at every step tried, down to "
                                  f"{hh:.3g} ({nonfinite} step sizes): the state itself gives it, not the step",
                                  "look at the last frames (a shape the health checks let through); a finer mesh "
                                  "or a smaller time.tol", "nonfinite")
                e = 1e6
            else:
                nonfinite = 0
            if e <= 1.0:
                self._accept()
                fac = 5.0 if e == 0 else min(5.0, max(0.2, 0.9 * e ** (-1.0 / order)))
                st.h = min(h_cap, hh * fac) if hh == h else min(h_cap, max(h, hh * fac))
                self._accepted(hh, b if hh == b - st.t else st.t + hh)
            else:
                st.rejections += 1
                st.h = min(h_cap, hh * max(0.2, 0.9 * e ** (-1.0 / order)))
            if st.h < 1e-9 * max(1.0, self._t_end):
                raise health.Compression.explain(self._collapse(st.h), self.last_frame)

    def _collapse(self, h: float) -> StopRun:
        """The stop of a collapsed adaptive step, with the membrane's most compressed element named (energy
        forces): a shape whose element is squeezed to a sliver in one direction has a rate that grows as its
        height shrinks (latlong 48x24, neo-Hookean G = 5, kt 2.93: a pole-ring triangle at stretches 3.0 and
        0.0023, the velocity's sensitivity ~1e4 k there), which no step resolves, fixed or adaptive. (Its refined
        triangle collapses within one step: the health check of the refined triangles catches it only where an
        accepted step lands inside that step; this stop names the element otherwise.)"""
        reason = f"the adaptive time step collapsed to {h:.3g}"
        advice = "check the scene (a stiffer membrane needs a finer time resolution), or use a fixed time.dt"
        if self.compression is not None:
            from .analysis import TriangleTensions

            tt = TriangleTensions(self)
            self.velocity.forces.loads(self.state.x)
            _, stretch, _, xf = tt.triangles(self)
            t = int(np.argmin(stretch[:, 1]))
            l1, l2 = float(stretch[t, 0]), float(stretch[t, 1])
            e = tt.energy
            c = int(e.tri_capsule_host[t])
            tag = "" if self.model.n_capsules == 1 else f" of capsule {c}"
            centre = xf[np.unique(e.tris_host[e.tri_capsule_host == c])].mean(0)  # the capsule's nodes, once each
            r = xf[e.tris_host[t]].mean(0) - centre
            polar = float(np.degrees(np.arccos(np.clip(abs(r[2]) / max(np.linalg.norm(r), 1e-300), 0.0, 1.0))))
            reason += (f"; the most compressed element{tag} has principal stretches {l1:.3g} and {l2:.3g} "
                       f"({polar:.0f} degrees from the vorticity axis)")
            if l2 < 0.25:
                advice = (f"an element squeezed to {l2:.2g} of its rest length is the stiffest part of the membrane "
                          "(its rate grows as its height shrinks): no time step resolves it, fixed or adaptive, and "
                          "the grid no longer resolves the shape there")
                last = self.last_frame or {}
                if float(np.max(last.get("compressed_area", [0.0]))) <= 0.01:  # else explain() names compression
                    finer = self.monitor.finer[c] if self.monitor is not None else "a finer mesh"
                    advice += f": use {finer}"
        return StopRun(reason, advice, "dt")

    # -- the loop ----------------------------------------------------------------------------------
    def _catch_sigint(self):
        """Ctrl-C during a run sets a flag that the step loop turns into KeyboardInterrupt after the
        step in hand (a KeyboardInterrupt raised at an arbitrary bytecode can land in a callback that
        Python ignores, e.g. a weakref's, and the run would go on); a second Ctrl-C interrupts at once.
        Returns the previous handler (None off the main thread, where signals cannot be caught)."""
        self._interrupt = False
        if threading.current_thread() is not threading.main_thread():
            return None
        previous = signal.getsignal(signal.SIGINT)
        if previous is None or previous is signal.SIG_IGN:  # not installed from Python, or ignored on purpose
            return None

        def handler(signum, frame):
            if self._interrupt:
                raise KeyboardInterrupt
            self._interrupt = True

        signal.signal(signal.SIGINT, handler)
        return previous

    def run(self, t_end: float | None = None) -> RunResult:
        sc, st = self.scene, self.state
        self._t_end = t_end = float(sc.time.t_end if t_end is None else t_end)
        cuts, self._frame_times = self._plan(t_end)
        edges = [0.0] + cuts
        segments = [(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > st.t]
        if self.writer is None and self.path is not None:
            self.writer = H5Writer.create(self.path, self.model, self.meta, self.overwrite)
        if self.progress:
            from tqdm import tqdm

            self._bar = tqdm(total=t_end, initial=st.t, unit="kt", dynamic_ncols=True, leave=True,
                             bar_format="{l_bar}{bar}| kt {n:.3f}/{total:.3f} [{elapsed}<{remaining}{postfix}]")
        self._wall0, self._wall_base = _time.perf_counter(), st.wall
        status, reason, final = "completed", "", self.last_frame
        previous_handler = self._catch_sigint()
        at = lambda: f" at step {st.step}, t = {st.t:.6g}"  # noqa: E731
        try:
            if not self._resumed:
                final = self._frame()
            for a, b in segments:
                self._rate = self.model.flow.rate(max(a, st.t))
                self.model.flow.set_rate(self._rate)
                if sc.time.dt == "auto":
                    self._segment_adaptive(b)
                else:
                    self._segment_fixed(a, b, float(sc.time.dt))
            final = self.last_frame or final
            self._check_interrupt()  # Ctrl-C during the last step or frame: still an interrupted run
        except Finished:
            final = self.last_frame
        except StopRun as e:
            status, reason = "stopped", e.reason + at() + (f"; {e.advice}" if e.advice else "")
            log.debug("stopped: %s", reason)
        except KeyboardInterrupt:
            status, reason = "interrupted", "interrupted (SIGINT)" + at()
            raise
        except Exception as e:
            status, reason = "failed", f"{type(e).__name__}: {e}" + at()
            raise
        finally:
            if previous_handler is not None:
                signal.signal(signal.SIGINT, previous_handler)
            if self._bar is not None:
                self._bar.close()
            st.wall = self._wall_base + (_time.perf_counter() - self._wall0)
            self.outcome = self._outcomes()
            if self.writer is not None:
                try:
                    self.writer.close(status, reason, wall_time=st.wall, steps=st.step, evaluations=st.evaluations,
                                      stop_step=st.step, stop_time=st.t, rejections=st.rejections,
                                      outcome=",".join(self.outcome))
                except OSError as e:  # e.g. a full device: the frames flushed before stay readable
                    status, reason = "failed", f"could not finish {self.writer.f.filename}: {e}; " + reason
        return RunResult(status=status, reason=reason, steps=st.step, t=st.t, wall_time=st.wall,
                         evaluations=st.evaluations, final=final, frames=len(self.history["t"]),
                         dt_history=self.dt_history, rejections=st.rejections, outcome=self.outcome)

    def series(self, name: str, capsule: int = 0) -> np.ndarray:
        if name == "t":
            return np.asarray(self.history["t"])
        return np.asarray([v[capsule] for v in self.history[name]])

    # -- resume ------------------------------------------------------------------------------------
    @classmethod
    def resume(cls, path, t_end: float | None = None, device: str | None = None, **kw) -> "Simulation":
        """A simulation that continues the run in `path` from its last complete checkpoint, in the same
        file (frames and steps after that checkpoint are cut; a resume is recorded in `resumes`).
        t_end extends (or sets) time.t_end. Call .run() on it."""
        from . import scene as scmod
        from .model import Model

        from .output import open_run

        if not os.access(path, os.W_OK) and os.path.exists(path):
            raise SceneError(f"resume {str(path)!r}: the file is read-only")
        with open_run(path) as f:
            if "complete_frames" not in f.attrs or int(f.attrs["complete_frames"]) == 0:
                raise SceneError(f"resume {str(path)!r}: the file holds no complete checkpoint to resume from")
            n = int(f.attrs["complete_frames"])
            text, prec = f.attrs["scene"], f.attrs["precision"]
            dev = device or f.attrs["device"]
            t_ck = float(f["checkpoint/t"][n - 1])
            status = f.attrs["status"]
            # the geodesic trace's resampling the file was written with: a run continues with its own trace, so its
            # /frames/trace_* keep their shape and D_xy its definition. Without the attribute (files before it):
            # read off the stored trace's length, else 1 (the resampling before it was made finer)
            trace_resample = int(f.attrs["trace_resample"]) if "trace_resample" in f.attrs else None
            traces = {k: ds.shape[1] for k, ds in f["frames"].items() if k.startswith("trace_xy")}
        scene = scmod.load(text=text)
        if t_end is not None:
            scene = scene.replace(**{"time.t_end": float(t_end)})
        if scene.time.t_end <= t_ck + 1e-12 * max(1.0, t_ck):
            why = "completed" if status == "completed" else f"{status}, its last checkpoint"
            raise SceneError(f"--t-end {scene.time.t_end:g}: the run is {why} at kt = {t_ck:g}; give a later --t-end")
        model = Model.from_scene(scene, device=dev, precision=prec)
        model.mesh.trace_resample = trace_resample if trace_resample is not None else \
            _stored_trace_resample(model, traces)
        writer = H5Writer.reopen(path, model, t_end)
        state = State.from_h5(writer.f["checkpoint"], n - 1, model)
        diag = writer.f["diagnostics"]
        # a series an older version did not write (theta_2) is NaN before the resume, as in the file (output._append)
        nan = np.full(model.mesh.n_capsules, np.nan)
        history = {k: (list(diag[k][:n]) if k == "t" else [np.atleast_1d(r) for r in diag[k][:n]] if k in diag
                       else [nan.copy() for _ in range(n)]) for k in HISTORY}
        sim = cls(model, writer=writer, state=state, history=history, **kw)
        sim.last_frame = {k: ds[n - 1] for k, ds in diag.items() if ds.dims[0].label == "frame"}
        return sim
