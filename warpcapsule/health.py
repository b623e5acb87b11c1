"""Run health: fatal-condition detectors (every `checks.every` steps) and the steady-state detector.

Detectors (device reductions in kernels/health.py; thresholds in the scene's [checks] section):
  non-finite node positions;
  an inverted, folded or collapsed element: a triangle whose area falls below checks.min_area of its
    unstressed area, or whose normal makes more than checks.normal_angle degrees with its nodes'
    normals (90 degrees or more: folded through its neighbours); with the energy forces on a refined
    membrane (numerics.membrane_refine = 1) the same area and fold tests on the refined triangles the
    energy is summed over, whose nodes are interpolated from the grid's;
  loss of resolution: the same angle test (large angles between neighbouring normals mean the grid
    no longer resolves the curvature), and an element aspect ratio grown checks.aspect_growth-fold;
  grid-scale (sawtooth) oscillation: the Nyquist component of the nodes along any xi-line or great
    circle of eta-lines above checks.sawtooth of its size;
  volume drift beyond checks.volume;
  two capsules closer than checks.gap times the mean edge of the one whose elements are the source
    (warpcapsule/contact.py): with the near field between capsules (components/cross_near.py) the
    error at the nearest node stays at 1.0-1.4e-3 down to a tenth of an edge (geodesic s = 3 against
    s = 6, scripts/near_gap.py; 1e-3 far away); the regular rule alone degrades below half an edge
    (3.9e-3 at 0.33, 9.6e-3 at 0.1), so without it the limit is at least 0.5. At lambda != 1 the double
    layer between capsules has its own near rule (kernels/double_layer.py: 8.3e-3 at 0.66 of an edge,
    1.4e-2 at 0.2 on s = 3, tests/test_double_layer.py); its node rule alone reads 0.11 at one edge and 0.70
    at 0.66 edges (s = 2, 3), so without the near rules the limit at lambda != 1 is at least 2 edges.
Each raises `StopRun` naming the condition; the run keeps every good frame and says what to change.

Steady state (frames): the means of D_xy and theta over the last two checks.steady_window of kt
agree within checks.steady_tol (theta: checks.steady_theta radians; on coarse grids both jitter as
the nodes tank-tread past the tips); "elongating": the mean of D_xy still grows by more than
checks.steady_tol from window to window.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from . import diagnostics as dg
from .kernels import advect
from .kernels import health as hk
from .kernels import membrane as mk
from .reference import triangle_areas


class StopRun(Exception):
    def __init__(self, reason: str, advice: str = "", condition: str = ""):
        super().__init__(reason)
        self.reason = reason
        self.advice = advice
        self.condition = condition


def loops(mesh):
    """CSR of the loops the sawtooth detector sums over (diagnostics.capsule_loops of every capsule),
    with the capsule of each."""
    lists, caps = [], []
    for c in range(mesh.n_capsules):
        if not mesh.rings[c].size:
            continue  # no grid lines (geodesic): the umbrella measure instead
        lc = dg.capsule_loops(mesh.rings[c], mesh.meridians[c])
        lists += lc
        caps += [c] * len(lc)
    start = np.zeros(len(lists) + 1, np.int64)
    start[1:] = np.cumsum([len(v) for v in lists])
    return start, np.concatenate(lists) if lists else np.zeros(0, np.int64), np.array(caps, np.int64)


def umbrella_tables(model):
    """Device CSR of the neighbours of every node of a capsule without grid lines (the others empty),
    for kernels/health.py umbrella_*; None when every capsule has grid lines."""
    mesh = model.mesh
    if all(g.neighbours == () for g in mesh.grids):
        return None
    counts, nbrs = np.zeros(mesh.n_nodes, np.int64), []
    for c, g in enumerate(mesh.grids):
        if g.neighbours:
            start, nbr = g.neighbours
            n0 = mesh.capsule_node_start[c]
            counts[n0:n0 + g.n_nodes] = np.diff(start)
            nbrs.append(nbr + n0)
    start = np.concatenate([[0], np.cumsum(counts)])
    return (model.ints(start), model.ints(np.concatenate(nbrs)), model.arrays["node_capsule"],
            model.zeros(model.scalar, mesh.n_nodes))


def _rest_shape(X, tris):
    """Per triangle of positions X: its area S0 and aspect ratio (longest edge)^2 / S0, the references of the
    area and aspect-growth tests."""
    e1, e2 = X[tris[:, 1]] - X[tris[:, 0]], X[tris[:, 2]] - X[tris[:, 0]]
    S0 = triangle_areas(X, tris)
    emax = np.max([np.sum(e1 * e1, 1), np.sum((e2 - e1) ** 2, 1), np.sum(e2 * e2, 1)], axis=0)
    return S0, emax / S0


def _worst_failing(cos, area, min_area) -> int:
    """The capsule a fold/collapse stop names: among those failing (cos < 0 or area < min_area), the one with
    the smallest area ratio (a fold before a collapse where only folds fail)."""
    fail = (cos < 0.0) | (area < min_area)
    idx = np.flatnonzero(fail)
    key = np.where(area[idx] < min_area, area[idx], 1.0 + cos[idx])  # collapses first, then the deepest fold
    return int(idx[np.argmin(key)])


class HealthMonitor:
    def __init__(self, model, forces=None):
        """forces: the run's membrane-force component; with the energy forces on a refined membrane
        (numerics.membrane_refine = 1) the refined triangles the energy is summed over are checked for
        folding and collapse too (`refined`)."""
        self.model = model
        self.cfg = model.scene.checks
        mesh = model.mesh
        X = mesh.X
        S0, aspect0 = _rest_shape(X, mesh.triangles)
        T, s, m = model.types, model.scalar, model
        self.k = hk.build(s)
        self.k_adv = advect.build(s)
        ls, ln, lc = loops(mesh)
        nc = mesh.n_capsules
        self.arr = dict(S0=m.scalars(S0), aspect0=m.scalars(aspect0), loop_start=m.ints(ls), loop_nodes=m.ints(ln),
                        loop_capsule=m.ints(lc), n_node=m.zeros(T.vec3, model.n_nodes),
                        nonfinite=m.zeros(wp.int32, nc), hf=m.zeros(s, (nc, 3)), nyq=m.zeros(s, nc),
                        vol=m.zeros(s, nc))
        self.umbrella = umbrella_tables(model)
        self.refined = self._refined_tables(forces, nc)
        self.V0 = dg.volume_area(X, mesh.triangles, mesh.tri_weight, mesh.capsule_tri_start)[0]
        self.last = {}
        # the advice for each capsule's mesh
        self.finer = ["a finer capsule.grid (or capsule.mesh = \"geodesic\", which has no poles)"
                      if g.rings.size else "more capsule.subdivisions" for g in mesh.grids]
        from .contact import Gaps

        self.gaps = Gaps(model) if Gaps.needs(model.scene) else None  # several capsules only

    def _refined_tables(self, forces, nc):
        """Device tables of the refined membrane's triangles (components/forces.py EnergyForces with
        numerics.membrane_refine = 1), or None. Their nodes are interpolated from the grid's (x_fine = S x),
        so a refined triangle can collapse while the grid's own triangles look healthy: latlong 48x24,
        neo-Hookean G = 5, kt 2.93, a refined pole-ring triangle at principal stretches 3.0 and 0.0023
        (area ratio 0.007) while every grid triangle kept 0.41 of its area or more. At rest the refined normals
        agree better than the grid's (smallest cosine 0.54-0.87 against 0.32-0.62 on 8x4-16x8 spheroids of
        aspect 0.2 and 5 and the Evans-Fung shape), so the absolute fold test (cosine < 0) is no tighter there.
        The rest areas are fp64, from the host tables."""
        if forces is None or not getattr(forces, "refined", False):
            return None
        m, T, t, e = self.model, self.model.types, forces.tables, forces.energy
        if e.n_nodes == m.n_nodes and np.array_equal(e.tris_host, m.mesh.triangles):
            return None  # the energy's triangles are the grid's own (geodesic meshes): checked already
        # the refined nodes of the grid's initial shape mesh.X: refined_membrane's unstressed ones (fp64, host) over
        # the rest scale, as the grid's own checks measure against mesh.X
        S0, aspect0 = _rest_shape(e.X_host / m.rest_scale, e.tris_host)
        return dict(k=mk.build(m.scalar), x=m.zeros(T.vec3, e.n_nodes), tris=t["tris"], tri_capsule=t["tri_capsule"],
                    node_tri_start=t["node_tri_start"], node_tri=t["node_tri"], S_start=t["S_start"], S_idx=t["S_idx"],
                    S_w=t["S_w"], S0=m.scalars(S0), aspect0=m.scalars(aspect0), no_loops=m.ints(np.zeros(1, np.int64)),
                    n_node=m.zeros(T.vec3, e.n_nodes), nonfinite=m.zeros(wp.int32, nc), hf=m.zeros(m.scalar, (nc, 3)),
                    nyq=m.zeros(m.scalar, nc))

    def measure(self, x, t: float | None = None) -> dict:
        A, m = self.arr, self.model.arrays
        hk.launch_health(self.k, x, m["tris"], m["tri_capsule"], A["S0"], A["aspect0"], m["node_tri_start"],
                         m["node_tri"], A["loop_start"], A["loop_nodes"], A["loop_capsule"], A["n_node"],
                         A["nonfinite"], A["hf"], A["nyq"], self.umbrella)
        A["vol"].zero_()
        wp.launch(self.k_adv.capsule_volume, dim=m["tris"].shape[0], device=x.device,
                  inputs=[x, m["tris"], m["tri_weight"], m["tri_capsule"]], outputs=[A["vol"]])
        hf = A["hf"].numpy().astype(np.float64)
        out = dict(nonfinite=A["nonfinite"].numpy(), min_area=hf[:, 0], min_cos=hf[:, 1], aspect_growth=hf[:, 2],
                   sawtooth=A["nyq"].numpy().astype(np.float64),
                   volume=A["vol"].numpy().astype(np.float64) / self.V0)
        F = self.refined
        if F is not None:
            mk.launch_sparse_apply(F["k"], x, F["S_start"], F["S_idx"], F["S_w"], F["x"])
            hk.launch_health(self.k, F["x"], F["tris"], F["tri_capsule"], F["S0"], F["aspect0"], F["node_tri_start"],
                             F["node_tri"], F["no_loops"], F["no_loops"], F["no_loops"], F["n_node"], F["nonfinite"],
                             F["hf"], F["nyq"])
            hr = F["hf"].numpy().astype(np.float64)
            out.update(min_area_refined=hr[:, 0], min_cos_refined=hr[:, 1])
        if self.gaps is not None:
            out.update(self.gaps.measure(x, t))
        self.last = out
        return out

    def check(self, sim, x):
        """Raise StopRun on the first fatal condition (in order of severity)."""
        h = self.measure(x, getattr(sim, "t", None))
        cfg = self.cfg
        cap = lambda i: f" (capsule {i})" if self.model.mesh.n_capsules > 1 else ""  # noqa: E731
        finer = lambda i: self.finer[i]  # noqa: E731
        if np.any(h["nonfinite"] > 0):
            i = int(np.argmax(h["nonfinite"] > 0))
            raise StopRun(f"non-finite node positions{cap(i)}", 'use a smaller time.dt, or dt = "auto"', "nonfinite")
        if np.any(h["min_cos"] < 0.0) or np.any(h["min_area"] < cfg.min_area):
            i = _worst_failing(h["min_cos"], h["min_area"], cfg.min_area)
            raise StopRun(f"an element folded or collapsed{cap(i)} (area ratio {h['min_area'][i]:.3g}, "
                          f"normal cosine {h['min_cos'][i]:.3g})",
                          f"use a smaller time.dt or {finer(i)}", "fold")
        if "min_area_refined" in h and (np.any(h["min_cos_refined"] < 0.0) or np.any(h["min_area_refined"] < cfg.min_area)):
            i = _worst_failing(h["min_cos_refined"], h["min_area_refined"], cfg.min_area)
            raise StopRun(f"an element of the refined membrane folded or collapsed{cap(i)} (area ratio "
                          f"{h['min_area_refined'][i]:.3g}, normal cosine {h['min_cos_refined'][i]:.3g}; the grid's own "
                          f"triangles: {h['min_area'][i]:.3g}, {h['min_cos'][i]:.3g})",
                          f"use a smaller time.dt or {finer(i)}", "fold")
        lim = math.cos(math.radians(cfg.normal_angle))
        if np.any(h["min_cos"] < lim) or np.any(h["aspect_growth"] > cfg.aspect_growth):
            i = int(np.argmin(h["min_cos"]))
            ang = math.degrees(math.acos(max(-1.0, min(1.0, h["min_cos"][i]))))
            raise StopRun(f"the grid no longer resolves the shape{cap(i)} (normals {ang:.0f} degrees apart, "
                          f"aspect ratio grown {h['aspect_growth'][i]:.3g}-fold)", f"use {finer(i)}", "resolution")
        if np.any(h["sawtooth"] > cfg.sawtooth):
            i = int(np.argmax(h["sawtooth"]))
            raise StopRun(f"grid-scale (sawtooth) oscillation {h['sawtooth'][i]:.3g} above {cfg.sawtooth:g} of the "
                          f"capsule size{cap(i)}", 'use membrane.forces = "energy", a smaller time.dt'
                          + (", or numerics.smoothing = true" if self.model.mesh.grids[i].rings.size else ""),
                          "sawtooth")
        dv = np.abs(h["volume"] - 1.0)
        if np.any(dv > cfg.volume):
            i = int(np.argmax(dv))
            raise StopRun(f"volume drifted by {100 * dv[i]:.3g} % (limit {100 * cfg.volume:g} %){cap(i)}",
                          'use membrane.forces = "energy" (volume constraint) or a finer grid', "volume")
        if self.gaps is not None:
            ratio = h["gap_edges"]  # in the partner's (the source's) edges, over every partner
            sc_ = self.model.scene
            lim = cfg.gap if sc_.numerics.cross_near else max(cfg.gap, 0.5)  # the regular rule alone
            if not sc_.numerics.cross_near and sc_.flow.viscosity_ratio != 1.0:
                lim = max(lim, 2.0)  # the double layer's node rule alone: 0.1-0.7 relative error at 1 edge or less
            if np.any(ratio < lim):
                i = int(np.argmin(ratio))
                j = int(h["gap_edges_partner"][i])
                who = (f"capsule {i} came within {ratio[i] * self.gaps.edge[j]:.3g} a of its own periodic image" if i == j
                       else f"capsules {i} and {j} came within {ratio[i] * self.gaps.edge[j]:.3g} a")
                raise StopRun(f"{who} ({ratio[i]:.2f} of "
                              f"capsule {j}'s mean "
                              f"edge {self.gaps.edge[j]:.3g}; limit {lim:g}, checks.gap = {cfg.gap:g}), closer than the "
                              "single-layer rule between capsules resolves", f"use {finer(j)} (smaller elements resolve a smaller "
                              "gap), or place the capsules further apart", "gap")
        return h


class Compression:
    """The wrinkling indicator of membranes with forces from a discrete energy (components/forces.py
    EnergyForces): per capsule the smallest principal tension T_min (units mu k a) and the fraction of
    the membrane's area whose smaller principal tension is negative (below -1e-6 of the law's modulus,
    so that round-off at rest does not count; compressed_area). A membrane
    without bending stiffness has no resistance to compression: where it is compressed it buckles at
    the shortest wavelength the grid allows, so a stop for folding, lost resolution, a sawtooth or a collapsed
    adaptive step that follows compression is physical (wrinkling, Lac et al. 2004), not a numerical failure."""

    def __init__(self, sim):
        m = self.model = sim.model
        self.forces = sim.velocity.forces
        e = self.energy = self.forces.energy
        self.k = mk.build(m.scalar)
        nt = e.tris.shape[0]
        self.t_min = m.zeros(m.scalar, nt)
        self.area = m.zeros(m.scalar, nt)
        self.cap = e.tri_capsule_host
        # compressed: a principal tension below -1e-6 of the capsule's modulus (the law's first parameter,
        # about 1/G): round-off at rest is not compression
        self.threshold = -1e-6 * np.array([abs(p[0]) for p in m.cap_params])[self.cap]

    def measure(self, x, evaluated: bool = False) -> dict:
        """At positions x (device): {"T_min": (nc,), "compressed_area": (nc,)}. evaluated: the forces
        were just evaluated at x (a frame), so their refined nodes are x's."""
        e, A = self.energy, self.model.arrays
        xe = self.forces.positions(x)
        if xe is not x and not evaluated:
            self.forces.loads(x)  # the refined nodes of these positions
        mk.launch_triangle_min_tension(self.k, xe, e.tris, e.tri_ref, e.tri_det0, e.tri_capsule, A["cap_law"],
                                       A["cap_p"], self.t_min, self.area)
        tm, S = self.t_min.numpy().astype(np.float64), self.area.numpy().astype(np.float64)
        nc = self.model.n_capsules
        comp = np.bincount(self.cap, S * (tm < self.threshold), nc) / np.bincount(self.cap, S, nc)
        tmin = np.full(nc, np.inf)
        np.minimum.at(tmin, self.cap, tm)
        return {"T_min": tmin, "compressed_area": comp}

    @staticmethod
    def explain(stop: "StopRun", last: dict, threshold: float = 0.01) -> "StopRun":
        """The stop with its cause named when the last frame before it was compressed (more than
        `threshold` of some capsule's area under a negative principal tension)."""
        if stop.condition not in ("fold", "resolution", "sawtooth", "dt") or not last or "compressed_area" not in last:
            return stop
        c = int(np.argmax(last["compressed_area"]))
        if last["compressed_area"][c] <= threshold:
            return stop
        reason = (f"{stop.reason}; preceded by compression: at the last frame {100 * last['compressed_area'][c]:.0f} % "
                  f"of the membrane{'' if len(last['compressed_area']) == 1 else f' of capsule {c}'} carried a negative "
                  f"principal tension (smallest {last['T_min'][c]:.3g} mu k a)")
        advice = ((stop.advice + "; or: ") if stop.advice else "") + (
            "a membrane without bending stiffness buckles under compression at the grid scale (wrinkling, "
            "physical: Lac et al. 2004; a finer grid stops sooner), which bending stiffness (membrane.bending) or "
            "prestress (membrane.prestress) resist")
        return StopRun(reason, advice, stop.condition)


def steady_state(t, D, theta, window: float, tol: float, tol_theta: float = 0.02) -> str:
    """Classify one capsule's frame history by the means of D_xy and theta over the last two windows:
    'steady' when they agree within tol (theta within tol_theta radians) and D_xy varies by less than
    5 tol in the last window; 'periodic' when the means agree but D_xy oscillates more (coarse grids,
    swinging spheroids); 'elongating' when the mean of D_xy grows by more than tol from one window
    to the next and D_xy rose through the last window; else 'unsettled'."""
    t = np.asarray(t)
    if len(t) < 5 or t[-1] - t[0] < 2 * window:
        return "unsettled"
    last = t >= t[-1] - window
    prev = (t >= t[-1] - 2 * window) & ~last
    if prev.sum() < 2 or last.sum() < 2:
        return "unsettled"
    D = np.asarray(D)
    th = np.asarray(theta)
    dD = D[last].mean() - D[prev].mean()
    dth = th[last].mean() - th[prev].mean()
    if abs(dD) < tol and abs(dth) < tol_theta:
        return "steady" if np.ptp(D[last]) < 5 * tol else "periodic"
    if dD > tol and D[last][-1] > D[last][0]:
        return "elongating"
    return "unsettled"
