"""Velocity solves (registry SOLVES): the interface velocity at the nodes from their positions,
composed once from the scene's components.

  explicit   viscosity ratio 1 (seed eq. 2.1): no double layer and no iterative solve,
             u = u_inf + coef sum_t int_t G . Delta f dS, coef = -1 / (8 pi mu); one evaluation is
             forces (loads, sources) -> far field -> near field (assembles u) -> near field between
             capsules (several capsules) -> volume constraint.
  gmres      viscosity ratio lambda != 1 (issue 18): the second-kind equation (kernels/double_layer.py)
             (1 + kappa) u - (kappa / 4 pi) D[u] = b,  kappa = (1 - lambda) / (1 + lambda),
             b = 2 / (1 + lambda) times the lambda = 1 velocity, solved by SciPy's GMRES (a
             LinearOperator over the double-layer kernel) warm-started from the last solution, then
             the volume constraint. Stats: `iterations` and `residual` of the last solve. With several
             capsules D runs over every surface (the principal value on the target's own) and b has
             the single layer's near field between capsules, as the explicit solve does.
             In the periodic box (domain.type = "periodic") D is the periodic double layer
             (warpcapsule/ewald.py StressletEwald: the same Ewald split as the single layer's), whose
             unit density gives -8 pi (chi - phi) I, and the representation of a periodic flow with
             viscosity lambda mu inside carries a mean-velocity term: with the box-mean disturbance
             velocity zero (as at lambda = 1, Hasimoto's k = 0 convention), the reciprocal theorem in the
             cell gives for x on a surface
               (1 + lambda)/2 u = u_inf - SL_per[Delta f] + (1 - lambda)/(8 pi) PV DL_per[u]
                                  - (1 - lambda) (1/V) sum_c int_{inside c} u dV,
             PV DL_per[u] = sum_j (u_j - u_i) . T_per . n_j A_j + (-4 pi + 8 pi phi) u_i, and
             int_inside u dV = int_S (y - y_c)(u . n) dS. So D~[w] = D_per[w] + (8 pi / V) Q w_i
             - (8 pi / V) sum_j A_j (y_j - y_c)(w_j . n_j), Q = sum_j A_j (y_j - y_c) n_j^T (the discrete
             phi V I, which makes a translation exact), enters the same equation. Rigid motions of a capsule
             are in its kernel in the continuum (tests/test_periodic_lambda.py).

    vel = model.velocity()
    vel(x, u)                   u (n,) vec3 at positions x (n,) vec3, with the flow's current grad_u
    vel(x, u, model.flow.zero)  the same with the incident flow off
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from ..registry import Registry
from .base import Component
from .constraint import VolumeConstraint
from .far_field import FAR_FIELDS, far_field_name
from .forces import FORCES
from .near_field import NEAR_FIELDS

SOLVES = Registry("velocity solve", "flow.viscosity_ratio")


@SOLVES.register
class ExplicitSolve(Component):
    """Components: `forces` (FORCES), `far` (FAR_FIELDS), `near` (NEAR_FIELDS, the forces' rule),
    `constraint` (VolumeConstraint, or None). far_field: a FAR_FIELDS name overriding the scene's."""

    kind = "velocity solve"
    name = "explicit"

    @classmethod
    def needs(cls, scene) -> bool:
        return scene.flow.viscosity_ratio == 1.0

    def __init__(self, model, far_field: str | None = None):
        super().__init__(model)
        sc = model.scene
        self.forces = FORCES.get(sc.membrane.forces)(model)
        self.far = FAR_FIELDS.get(far_field or far_field_name(sc, model.device))(model)
        self.near = NEAR_FIELDS.get(self.forces.near_field)(model, self.forces)
        from .cross_near import CrossNear

        self.cross = CrossNear(model, self.forces) if CrossNear.needs(sc) else None  # several capsules only
        self.constraint = VolumeConstraint(model) if VolumeConstraint.needs(sc) else None
        self.coef = model.scalar(-1.0 / (8.0 * math.pi))  # the lambda = 1 single layer (GMRESSolve scales it)
        self.one = model.scalar(1.0)
        self._u = None

    @property
    def components(self) -> list:
        return [c for c in (self.forces, self.far, self.near, self.cross, self.constraint) if c is not None]

    @property
    def pass_names(self) -> list:
        """The kernel passes of one evaluation, in order."""
        return [p for c in self.components for p in c.passes]

    def __call__(self, x, u, grad_u=None):
        self.forces.evaluate(x)
        self.far.evaluate(x, self.forces.outputs["tri_q"])
        self.near.evaluate(x, self.far.outputs["far"], self.model.flow.grad_u if grad_u is None else grad_u,
                           self.coef, u)
        if self.cross is not None:
            self.cross.evaluate(x, self.coef, u)
        if self.constraint is not None:
            self.constraint.project(x, u)
        return u

    @property
    def timed(self) -> bool:
        """Whether an evaluation depends on the time itself (the periodic box's lattice moves with the strain)."""
        return hasattr(self.far, "set_time")

    @property
    def capturable(self) -> bool:
        """Whether an evaluation is device work alone, so a step can be captured as a CUDA graph: not in the
        periodic box (the Ewald sum resets its lattice, host arrays, at each stage's strain), nor with the
        cross-capsule near field or the contact repulsion (their BVH refits are host calls)."""
        return not self.timed and self.cross is None and getattr(self.forces, "repulsion", None) is None

    def set_time(self, t: float):
        if self.timed:
            self.far.set_time(t)
            if self.cross is not None or getattr(self.forces, "repulsion", None) is not None:
                self.model.capsule_meshes.set_strain(self.far.strain)  # the images the BVH queries meet

    def stabilizer(self, integrator: str):
        """The stage filter of stiff bending (BendingStep) when the scene has bending and
        numerics.bending_step = "stabilized", else None."""
        from .bending import BendingStep

        b = getattr(self.forces, "bending", None)
        if b is None or self.model.scene.numerics.bending_step != "stabilized":
            return None
        return BendingStep(self.model, self.forces, integrator, self.constraint)

    def loads(self, x):
        """The membrane passes only (tensions, forces, load density) at positions x."""
        self.forces.loads(x)

    def after_step(self, x):
        """The post-step constraint: restore each capsule's volume (removes the integrator's drift)."""
        if self.constraint is not None:
            self.constraint.restore(x)

    def volume_flux(self) -> np.ndarray:
        """Per capsule, dV/dt of the velocity before the volume correction (last evaluation)."""
        if self.constraint is None:
            return np.zeros(self.model.n_capsules)
        return self.constraint.flux()

    def single_layer(self, x, density: np.ndarray) -> np.ndarray:
        """sum_t int_t G(x - x_m) . f dS at the nodes for a given density (no u_inf, no -1/8 pi mu):
        nodal values for the energy forces (linear on each triangle), one per element for the seed's
        (eqs. 3.1-3.5). For tests and benchmarks."""
        m = self.model
        if self._u is None:
            self._u = m.zeros(m.types.vec3, m.n_nodes)
        self.forces.set_density(x, density)
        self.far.evaluate(x, self.forces.outputs["tri_q"])
        self.near.evaluate(x, self.far.outputs["far"], m.flow.zero, self.one, self._u)
        if self.cross is not None:
            self.cross.evaluate(x, self.one, self._u)
        return self._u.numpy().astype(np.float64)


@SOLVES.register
class GMRESSolve(ExplicitSolve):
    """lambda != 1: the explicit lambda = 1 velocity scaled to the right-hand side b, then GMRES on the
    double-layer operator (module docstring). `tol`: numerics.gmres_tol (relative residual);
    `iterations`, `residual`: of the last solve; `solves`, `iterations_total` over the run."""

    name = "gmres"

    @classmethod
    def needs(cls, scene) -> bool:
        return scene.flow.viscosity_ratio != 1.0

    def __init__(self, model, far_field: str | None = None):
        super().__init__(model, far_field)
        from ..kernels import double_layer

        lam = model.scene.flow.viscosity_ratio
        self.lam = lam
        self.kappa = (1.0 - lam) / (1.0 + lam)
        self.scale = 2.0 / (1.0 + lam)
        # fp32 kernels: the double layer's round-off floors the residual near 1e-6, so the tolerance is at least 3e-6
        self.tol = float(model.scene.numerics.gmres_tol) if model.scalar.__name__ == "float64" else \
            max(float(model.scene.numerics.gmres_tol), 3e-6)
        self.k_dl = double_layer.build(model.scalar)
        T, n = model.types, model.n_nodes
        self.area, self.normal = model.zeros(model.scalar, n), model.zeros(T.vec3, n)
        self.w, self.dw = model.zeros(T.vec3, n), model.zeros(T.vec3, n)
        self.near_count = model.zeros(int, n)  # other capsules' triangles refined per node (last matvec)
        # the double layer's near rule between capsules (max_level, reach, resolve): tests/test_double_layer.py
        self.dl_near_rule = (5, 3.0, 4.0)
        self.cap_node_start = model.ints(model.mesh.capsule_node_start)
        self._rigid = []
        self.np_dtype = np.float64 if model.scalar.__name__ == "float64" else np.float32
        self.periodic = model.scene.domain.type == "periodic"
        self.dl_ewald = None
        if self.periodic:  # the double layer's periodic sum (warpcapsule/ewald.py StressletEwald)
            from ..ewald import StressletEwald

            d = model.scene.domain
            self.an = model.zeros(T.vec3, n)
            self.box_volume = float(np.prod(d.box))
            self.dl_ewald = StressletEwald(model.device, model.scalar, n, n, d.box, tol=d.ewald_tol,
                                           rc=None if d.ewald_rc == "auto" else float(d.ewald_rc), pool=model.pool,
                                           fourier=d.ewald_fourier)
            self._dl_strain = 0.0
        self.last = None
        self.iterations = self.solves = self.iterations_total = 0
        self.residual = 0.0
        sv = model.scene.numerics.gmres_solver
        # warp.optim.linear's GMRES on the model's device (one capsule in unbounded fluid: no rigid-motion
        # projection or periodic terms, which are host work here): the right-hand side, the products and the
        # Krylov basis stay on the device, warm-started in place from the last solution. "auto" takes it on a
        # GPU only: on the CPU there is no copy to save, and SciPy stops at its iteration where warp's tests at
        # whole cycles (tests/test_double_layer.py and test_periodic_lambda.py: 96 s with SciPy's, 113 s with
        # warp's on this 2-core CPU)
        one = model.n_capsules == 1 and not self.periodic
        self.on_device = sv == "warp" or (sv == "auto" and one and wp.get_device(model.device).is_cuda)
        S = double_layer.dl_splits(model.device, n)  # the node sum's source splits (the periodic box sums by Ewald)
        self._dl_partial = wp.zeros((S, n), dtype=T.vec3, device=model.device) if S > 1 and not self.periodic else None
        if self.on_device:
            self._b, self._x = model.zeros(T.vec3, n), model.zeros(T.vec3, n)
            self._pos = model.zeros(T.vec3, n)  # the positions the products read (one array: a captured cycle's)
            self._krylov = None
            self._warm = False

    @property
    def pass_names(self) -> list:
        names = [p for c in (self.forces, self.far, self.near, self.cross) if c is not None for p in c.passes]
        if self.periodic:
            dl = ["node_geometry", "dl_wrap", "dl_unit_fourier", "dl_real_space (GMRES)", "dl_fourier (GMRES)"]
        else:
            dl = ["node_geometry", "dl_subtracted (GMRES)"]
        dl += ["dl_cross_near (GMRES)"] if self.cross is not None else []
        return names + dl + (list(self.constraint.passes) if self.constraint else [])

    @property
    def capturable(self) -> bool:
        """Never: SciPy's GMRES runs on the host, reading the right-hand side and each product; Warp's checks
        its residual on the host after each cycle (a stopping test a capture cannot hold)."""
        return False

    # GMRES(k) of warp.optim.linear runs whole cycles of k products and tests the residual (an explicit one,
    # b - A x) after each. SciPy's GMRES reaches numerics.gmres_tol = 1e-8 in 10-11 iterations on geodesic s = 3
    # at lambda = 0.2 and 5 (scripts/lambda_cost.py --solvers warp,scipy --restarts 6,8,12): k = 12 converges in
    # one cycle (residual 7e-12, 9e-11), k = 6 and 8 take two (12-18 products)
    DEVICE_RESTART = 12
    DEVICE_MAXITER = 400
    # on a GPU with conditional graphs the solve is one captured graph (warp's Python launches of the Arnoldi
    # steps cost more than the products at 2k nodes: 15.0 ms per 64x32 step eager against SciPy's 8.9 on an H100)
    DEVICE_GRAPH = True

    def _matvec(self, v, y, z, alpha, beta):
        """z = alpha ((1 + kappa) v - (kappa / 4 pi) D[v]) + beta y on the device (warp.optim.linear's form)."""
        from ..kernels import double_layer

        double_layer.launch_dl_subtracted(self.k_dl, self._pos, self.area, self.normal, v, self.dw, self.model.pool,
                                          self._dl_partial)
        kap = self.kappa
        double_layer.launch_operator_combine(self.k_dl, v, self.dw, y, z, float(alpha) * (1.0 + kap),
                                             -float(alpha) * kap / (4.0 * math.pi), float(beta))

    def device_solve(self, x, u):
        """u <- the solution of (1 + kappa) w - (kappa / 4 pi) D[w] = (2 / (1 + lambda)) u by warp.optim.linear's
        GMRES on the device, warm-started from the last solution (the first from b / (1 + kappa))."""
        from warp.optim.linear import LinearOperator, gmres

        from ..kernels import double_layer

        m = self.model
        wp.copy(self._pos, x)
        self.geometry(self._pos)
        double_layer.launch_scale(self.k_dl, u, self.scale, self._b)
        if not self._warm:
            double_layer.launch_scale(self.k_dl, self._b, 1.0 / (1.0 + self.kappa), self._x)
        if self._krylov is None:
            import inspect

            n = m.n_nodes
            op = LinearOperator((3 * n, 3 * n), dtype=m.types.vec3, device=wp.get_device(m.device), matvec=self._matvec)
            self._graphed = (self.DEVICE_GRAPH and wp.get_device(m.device).is_cuda and wp.is_conditional_graph_supported())
            graph = "use_graph" if "use_graph" in inspect.signature(gmres).parameters else "use_cuda_graph"  # warp 1.19
            self._krylov = gmres(op, self._b, self._x, tol=self.tol, atol=0.0, restart=self.DEVICE_RESTART,
                                 maxiter=self.DEVICE_MAXITER, check_every=0 if self._graphed else self.DEVICE_RESTART,
                                 run=False, **{graph: self._graphed})
            self._solve_graph = None
        if self._graphed:
            # the whole solve, its stopping test a conditional node on the device, captured once (the first
            # solve runs it under warp's own capture, which also loads the modules) and replayed: one launch
            if self._solve_graph is None:
                self._solve_out = self._krylov()
                with wp.ScopedCapture(device=m.device) as cap:
                    self._krylov()
                self._solve_graph = cap.graph
            else:
                wp.capture_launch(self._solve_graph)
            it_arr, r2, a2 = self._solve_out
            it, res, atol = int(it_arr.numpy()[0]), math.sqrt(float(r2.numpy().max())), math.sqrt(float(a2.numpy().max()))
        else:
            it, res, atol = self._krylov()
        bnorm = atol / self.tol if self.tol > 0 else 0.0
        rel = float(res) / max(bnorm, 1e-300)
        self.iterations, self.residual = int(it), rel
        self.solves += 1
        self.iterations_total += int(it)
        if not rel <= 10 * self.tol:
            from ..health import StopRun

            raise StopRun(f"the double-layer GMRES solve (warp.optim.linear, on {m.device}) did not converge (relative "
                          f"residual {rel:.3g} after {int(it)} iterations; numerics.gmres_tol = {self.tol:g})",
                          "a finer mesh or a smaller time step; lambda far from 1 conditions the system worse", "gmres")
        self._warm = True
        wp.copy(u, self._x)

    def set_time(self, t: float):
        super().set_time(t)
        if self.dl_ewald is not None and self.far.strain != self._dl_strain:
            self.dl_ewald.set_strain(self.far.strain)
            self._dl_strain = self.far.strain

    def geometry(self, x):
        """The double layer's geometry at x: node areas and normals; with several capsules also each capsule's
        rigid motions (for `rigid_free`), its current longest edge (the near rule's search box) and the
        capsules' BVH refitted. `double_layer` uses the last one."""
        from ..kernels import double_layer

        m = self.model
        A = m.arrays
        double_layer.launch_node_geometry(self.k_dl, x, A["tris"], A["tri_weight"], A["node_tri_start"], A["node_tri"],
                                          self.area, self.normal)
        if m.n_capsules == 1 and not self.periodic:
            return
        X = x.numpy().astype(np.float64)  # one host copy for the rigid modes and the edges
        area = self.area.numpy().astype(np.float64)
        self._rigid = []
        for c in range(m.n_capsules):
            sl = slice(int(m.mesh.capsule_node_start[c]), int(m.mesh.capsule_node_start[c + 1]))
            r = X[sl] - np.average(X[sl], axis=0, weights=area[sl])
            modes = np.stack([np.broadcast_to(e, r.shape) for e in np.eye(3)] + [np.cross(e, r) for e in np.eye(3)], -1)
            B = modes.reshape(-1, 6)  # (3 n_c, 6): translations and rotations about the centroid
            Wt = np.repeat(area[sl], 3)
            self._rigid.append((sl, B, np.linalg.solve(B.T @ (Wt[:, None] * B), (B * Wt[:, None]).T)))
        if self.periodic:
            self._periodic_geometry(x, X, area)
        if self.cross is not None:
            self.cross.bvh.update_near(x)  # the grouped BVH and each capsule's longest edge now (hmax)

    def _periodic_geometry(self, x, X, area):
        """The periodic double layer's geometry at x: its sum's wrapped positions and grid, the Fourier part
        of a unit density M_i, and the inside-volume quadrature r_j A_j n_j (r from each capsule's centroid)
        with its sum Q = sum_j A_j r_j n_j^T (the discrete sum_c V_c I; `double_layer`)."""
        m = self.model
        n = self.normal.numpy().astype(np.float64)
        an = area[:, None] * n
        self.an.assign(an.astype(self.np_dtype))
        self.dl_ewald.prepare(x, x)
        self.dl_ewald.unit(self.an)
        r = np.empty_like(X)
        for c in range(m.n_capsules):
            sl = slice(int(m.mesh.capsule_node_start[c]), int(m.mesh.capsule_node_start[c + 1]))
            r[sl] = X[sl] - np.average(X[sl], axis=0, weights=area[sl])
        self._ran = r * area[:, None]
        self._n = n
        self._Q = self._ran.T @ n

    def rigid_free(self, w: np.ndarray) -> np.ndarray:
        """w less each capsule's rigid motion (its area-weighted least-squares projection onto the six modes).
        The double layer of a rigid motion of a capsule is zero outside it (and exactly zero on itself in the
        subtracted form), so D[w] = D[rigid_free(w)] in the continuum; the discrete rule between capsules only
        approaches that, and at large lambda the rigid modes' small eigenvalue 2 / (1 + lambda) would magnify
        the difference (an independent review measured it), so the density goes in rigid-free. In the periodic
        box the double layer of a capsule's rigid motion v is (8 pi / V) int_inside v dV outside it, not zero:
        there it is the whole D~ (with the 8 pi phi and mean-velocity terms) that vanishes, on the capsule
        and off it, and the projection is applied before all three."""
        w = np.array(w, dtype=np.float64, copy=True)
        for sl, B, P in self._rigid:
            wc = w[sl].reshape(-1)
            w[sl] = (wc - B @ (P @ wc)).reshape(-1, 3)
        return w

    def double_layer(self, x, w: np.ndarray) -> np.ndarray:
        """D[w] at the nodes (host in, host out), geometry from the last `geometry(x)`: the node rule over every
        surface, and with several capsules (numerics.cross_near) the refined rule for other capsules'
        triangles near a node (kernels/double_layer.py dl_cross_near; `near_count` the triangles per node)."""
        from ..kernels import double_layer

        if self.model.n_capsules > 1 or self.periodic:
            w = self.rigid_free(w)
        self.w.assign(w.astype(self.np_dtype))
        if self.periodic:
            self.dl_ewald.apply(self.w, self.w, self.an, self.dw)
        else:
            double_layer.launch_dl_subtracted(self.k_dl, x, self.area, self.normal, self.w, self.dw, self.model.pool,
                                              self._dl_partial)
        if self.cross is not None:
            A = self.model.arrays
            double_layer.launch_dl_cross_near(self.k_dl, x, A["node_capsule"], self.cross.bvh.tri_bvh_id,
                                              self.model.n_capsules, self.cap_node_start, self.cross.bvh.hmax, A["tris"],
                                              A["tri_weight"], self.area, self.normal, self.w, *self.dl_near_rule,
                                              self.cross.bvh, self.dw, self.near_count)
        out = self.dw.numpy().astype(np.float64)
        if self.periodic:
            # the unit density's 8 pi phi I (the subtraction's share of the periodic identity, -4 pi + 8 pi phi, in
            # its discrete form Q / V) and the mean-velocity term -(8 pi / V) sum_c int_c w dV (module docstring)
            c = 8.0 * math.pi / self.box_volume
            out += c * (w @ self._Q.T) - c * (self._ran.T @ np.einsum("ia,ia->i", w, self._n))
        return out

    def __call__(self, x, u, grad_u=None):
        m = self.model
        self.forces.evaluate(x)
        self.far.evaluate(x, self.forces.outputs["tri_q"])
        self.near.evaluate(x, self.far.outputs["far"], m.flow.grad_u if grad_u is None else grad_u, self.coef, u)
        if self.cross is not None:  # several capsules: the single layer's near field between them
            self.cross.evaluate(x, self.coef, u)
        if self.on_device:
            self.device_solve(x, u)
        else:
            sol = self.solve(x, self.scale * u.numpy().astype(np.float64).ravel())
            u.assign(sol.reshape(m.n_nodes, 3).astype(self.np_dtype))
        if self.constraint is not None:
            self.constraint.project(x, u)
        return u

    def solve(self, x, b: np.ndarray) -> np.ndarray:
        """The GMRES solve of (1 + kappa) u - (kappa / 4 pi) D[u] = b (b (3 n,) host) at positions x, warm-started
        from the last solution; the solution (3 n,), before the volume constraint."""
        from scipy.sparse.linalg import LinearOperator, gmres

        m = self.model
        self.geometry(x)
        n = m.n_nodes
        kap = self.kappa

        def matvec(v):
            v = np.asarray(v, np.float64).reshape(n, 3)
            return ((1.0 + kap) * v - (kap / (4.0 * math.pi)) * self.double_layer(x, v)).ravel()

        op = LinearOperator((3 * n, 3 * n), matvec=matvec, dtype=np.float64)
        x0 = self.last if self.last is not None else b / (1.0 + kap)
        count = [0]

        def cb(_):
            count[0] += 1

        sol, info = gmres(op, b, x0=x0, rtol=self.tol, atol=0.0, restart=60, maxiter=20, callback=cb,
                          callback_type="pr_norm")
        res = float(np.linalg.norm(matvec(sol) - b) / max(np.linalg.norm(b), 1e-300))
        self.iterations, self.residual = count[0], res
        self.solves += 1
        self.iterations_total += count[0]
        if info != 0 and res > 10 * self.tol:
            from ..health import StopRun

            raise StopRun(f"the double-layer GMRES solve did not converge (relative residual {res:.3g} after "
                          f"{count[0]} iterations; numerics.gmres_tol = {self.tol:g})",
                          "a finer mesh or a smaller time step; lambda far from 1 conditions the system worse", "gmres")
        self.last = sol
        return sol


def build_solve(model, **kw):
    """The first registered solve the scene needs."""
    for cls in SOLVES.entries.values():
        if cls.needs(model.scene):
            return cls(model, **kw)
    raise ValueError(f"no velocity solve for flow.viscosity_ratio = {model.scene.flow.viscosity_ratio!r}")
