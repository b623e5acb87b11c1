"""Explicit time integrators for dx/dt = u(x, t), as a registry of Butcher tableaux.

`INTEGRATORS[name]` is a `Tableau`; `Stepper(tableau, n, model)` allocates its stage arrays once and
steps many times. Tests loop over the registry. The seed used Euler's method (§3).

  euler   1 stage, order 1 (the seed's)
  rk2     Heun's method (explicit trapezoid), order 2
  rk3     Shu-Osher SSP RK3, order 3
  rk4     the classical Runge-Kutta method, order 4
  rk23    Bogacki-Shampine 3(2) with an embedded 2nd-order error estimate (adaptive dt)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from types import SimpleNamespace

import numpy as np
import warp as wp

from .kernels import advect


@dataclass(frozen=True)
class Tableau:
    name: str
    order: int
    a: tuple  # lower-triangular rows
    b: tuple
    c: tuple
    b_err: tuple | None = None  # b - b_hat of the embedded method (error estimate), if adaptive
    doc: str = ""

    @property
    def stages(self) -> int:
        return len(self.b)

    @property
    def adaptive(self) -> bool:
        return self.b_err is not None


INTEGRATORS: dict[str, Tableau] = {}


def register(t: Tableau) -> Tableau:
    INTEGRATORS[t.name] = t
    return t


register(Tableau("euler", 1, ((),), (1.0,), (0.0,), doc="forward Euler (seed §3)"))
register(Tableau("rk2", 2, ((), (1.0,)), (0.5, 0.5), (0.0, 1.0), doc="Heun (explicit trapezoid)"))
register(Tableau("rk3", 3, ((), (1.0,), (0.25, 0.25)), (1 / 6, 1 / 6, 2 / 3), (0.0, 1.0, 0.5),
                 doc="SSP RK3 (Shu-Osher)"))
register(Tableau("rk4", 4, ((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)), (1 / 6, 1 / 3, 1 / 3, 1 / 6),
                 (0.0, 0.5, 0.5, 1.0), doc="classical RK4"))
_bs_b = (2 / 9, 1 / 3, 4 / 9, 0.0)
_bs_bhat = (7 / 24, 1 / 4, 1 / 3, 1 / 8)
register(Tableau("rk23", 3, ((), (0.5,), (0.0, 0.75), (2 / 9, 1 / 3, 4 / 9)), _bs_b, (0.0, 0.5, 0.75, 1.0),
                 b_err=tuple(p - q for p, q in zip(_bs_b, _bs_bhat)), doc="Bogacki-Shampine 3(2), adaptive"))


class Stepper:
    """One explicit RK step with arrays allocated once: step(f, x, dt, out), f(x, u) the velocity.

    Stage arrays k (stages,) of (n,) vec3 (units a k), tmp (n,) vec3 the stage positions, err (n,)
    vec3 the embedded error estimate of an adaptive tableau (units a). The incident flow is a device
    parameter of the model, constant over a step (steps never straddle a breakpoint of the schedule),
    and so is the step size (self.dt, set before the launches), so one captured CUDA graph replays
    every step of a fixed-step run, with the bits of eager steps. stabilizer: with stiff
    bending (components/bending.py, BendingStep) each stage velocity is filtered by it."""

    def __init__(self, tableau: Tableau, model, stabilizer=None):
        self.tableau = tableau
        self.stabilizer = stabilizer  # apply(x, u, dt): the stiff bending modes' stage filter, or None
        self.on_stage = None  # on_stage(c_i dt) before stage i: what depends on the stage time (a periodic box)
        vec3, n = model.types.vec3, model.n_nodes
        self.k = [model.zeros(vec3, n) for _ in range(tableau.stages)]
        self.tmp = model.zeros(vec3, n)
        self.err = model.zeros(vec3, n) if tableau.adaptive else None
        self.kern = advect.build(model.scalar)
        self.dt = wp.zeros(1, dtype=wp.float64, device=model.device)  # the step size (set_dt)

    def set_dt(self, dt: float):
        """The step size, a device parameter the stage updates read (outside a captured graph)."""
        self.dt.fill_(dt)

    def step(self, f, x, dt: float, out):
        """out = x advanced by dt; if adaptive, self.err holds the local error estimate (same units)."""
        self.set_dt(dt)
        self.stages(f, x, dt, out)

    def stages(self, f, x, dt: float, out):
        """The launches of step() with the step size already in self.dt (set_dt): a CUDA graph captured from
        them replays any step size. dt on the host serves only on_stage and the stabilizer, neither of which
        a captured run has (Simulation.graph_capable)."""
        tb, k, d, kern = self.tableau, self.k, self.dt, self.kern
        for i in range(tb.stages):
            if i == 0:
                xs = x
            else:
                xs = self.tmp
                advect.launch_axpy_dt(kern, x, d, tb.a[i][0], k[0], xs)
                for j in range(1, i):
                    if tb.a[i][j] != 0.0:
                        advect.launch_accumulate_dt(kern, xs, d, tb.a[i][j], k[j])
            if self.on_stage is not None:
                self.on_stage(dt * tb.c[i])
            f(xs, k[i])
            if self.stabilizer is not None:
                self.stabilizer.apply(xs, k[i], dt)
        advect.launch_axpy_dt(kern, x, d, tb.b[0], k[0], out)
        for i in range(1, tb.stages):
            if tb.b[i] != 0.0:
                advect.launch_accumulate_dt(kern, out, d, tb.b[i], k[i])
        if tb.adaptive:
            self.err.zero_()
            for i in range(tb.stages):
                if tb.b_err[i] != 0.0:
                    advect.launch_accumulate_dt(kern, self.err, d, tb.b_err[i], k[i])


def observed_order(errors, hs) -> np.ndarray:
    """Observed orders log(e_i / e_{i+1}) / log(h_i / h_{i+1})."""
    e = np.asarray(errors, dtype=np.float64)
    h = np.asarray(hs, dtype=np.float64)
    return np.log(e[:-1] / e[1:]) / np.log(h[:-1] / h[1:])


# Stability region of each tableau on the negative real axis: |R(z)| <= 1 for z in [-r, 0]
REAL_AXIS_LIMIT = {"euler": 2.0, "rk2": 2.0, "rk3": 2.5127, "rk4": 2.7853, "rk23": 2.5127}
# Spectral radius of the velocity linearised at rest, rho = c_rho / (G h_min), with h_min the
# smallest node spacing (the azimuthal spacing next to a pole, 2 pi sin(pi / M) / N); c_rho, a property
# of each membrane-force scheme (components/forces.py),
# measured with `warpcapsule stability` on 8x4, 16x8, 24x12 (0.27, 0.37, 0.39 for the energy forces;
# 0.14, 0.16, 0.18 for the seed's; geodesic s = 1, 2, 3: 0.37, 0.42, 0.44 with h_min its shortest
# edge) and, matrix-free (`warpcapsule stability --radius`), on the grids up to latlong 128x64 and geodesic
# s = 5, where it peaks at 0.420 (56x28), 0.190 (32x16, 48x24) and rises to 0.452 (s = 5): the constants
# are set above those peaks (tests/test_stability.py); the grid-scale elastic modes set it: force ~ Eh per unit
# displacement, mobility ~ 1 / (mu h), so rho ~ Eh / (mu h_min).
# Sheared shapes: early in the transient at G >= 0.5 the shape is stiffer than the rest state (elements
# compressed to 0.7 of their rest size, the neo-Hookean law stiffening under areal compression; not the
# tensions): rho G h_min up to 4.2 times the rest value on geodesic s = 4 at G = 5 (scripts/sheared_stiffness.py,
# docs/stability/sheared_radius/transient/sheared_stiffness.md), so
# rho h_min = max(c_rho s / G, s (c_rest / G + c_shear)) with s the stiffness factor, c_rest the measured peak
# at rest (c_rho less its headroom) and c_shear the excess (each scheme's, per mesh family; set so that the
# estimate is at most 0.95 of every sheared shape's limit measured). Below G = (c_rho - c_rest) / c_shear
# (0.1 latlong, 0.25 geodesic, 0.2 the seed's scheme; Skalak's law: SHEARED_C below) the first term holds, so
# stiff runs keep their step.

# c_shear per mesh family for laws other than those the schemes' own was measured with (the neo-Hookean law on
# the energy forces; the seed's law, there and on the seed's scheme, stays under it): Skalak's law hardens under
# stretch and its sheared shapes stay stiff through the steady state. Measured with C = 1 and 10
# (scripts/sheared_stiffness.py --law skalak; docs/stability/sheared_radius/transient/skalak-C1, -C10) on
# geodesic s = 2, 3 and latlong 16x8, 24x12 at G = 0.5-5, kt 0.5-4, and geodesic s = 4 at C = 1, G = 0.5: per unit of
# stiffness the excess needed up to 1.25, 1.37, 1.46 (geodesic s = 2, 3, 4; C = 1, G = 0.5, kt 4) and 1.09, 1.21
# (latlong 16x8, 24x12, kt 3), rising with the mesh by 0.12 and 0.09 a level, so 1.6 and 1.5 cover two levels
# more by that rise (an extrapolation); C = 10 needs less (0.67, 0.52). Measured at G >= 0.5: below, down to the
# crossover (c_rho - c_rest) / c_shear = 0.088 (geodesic), 0.007 (latlong), it is an extrapolation that shortens
# the step.
# Keyed by (forces, law): Skalak on the seed's scheme keeps that scheme's (unmeasured for that pairing).
# Stiffer Skalak membranes (C = 50, 200, 1000: docs/stability/sheared_radius/transient/skalak-C50, -C200, -C1000)
# need less than the stiffness times that: the excess grows as about sqrt(stiffness) (the area term hardens
# less as C holds the area). Per sqrt(stiffness), the excess that puts the margin at 0.95: up to 1.46, 1.58, 2.00,
# 1.57, 0.53 on geodesic meshes at C = 1, 10, 50, 200, 1000 and 1.21, 1.21, 1.79, 1.45, 0.33 on latlong ones; at
# C = 50 it rises with the mesh, 1.51, 1.76, 2.00 on geodesic s = 2, 3, 4 and 1.00, 1.52, 1.79 on latlong 16x8,
# 24x12, 32x16, by about 0.25 a level, so SHEARED_SQRT is set for two levels more by that rise (s = 6, latlong
# 64x32), not measured there. The term is min(SHEARED_C s, SHEARED_SQRT sqrt(s)): SHEARED_C's at C = 1 (s = 1),
# and where the cap binds 1.2-1.5 times the linear form's step at C = 10, 1.7-3.0 at C = 50, 2.0-5.1 at C = 200,
# 2.0-8.3 at C = 1000 (G = 0.5-5); the largest measured margins 0.90, 0.76, 0.90, 0.89, 0.83 at C = 1-1000.
SHEARED_C = {("energy", "skalak"): {"latlong": 1.5, "geodesic": 1.6}}
SHEARED_SQRT = {("energy", "skalak"): {"latlong": 2.1, "geodesic": 2.5}}


def min_spacing(N: int, M: int, aspect: float = 1.0) -> float:
    """Smallest node spacing of the N x M grid on a unit-volume sphere (spheroids: scaled by the
    smaller semi-axis); other meshes: their family's min_spacing (mesh.py)."""
    from .mesh import LatLong

    return LatLong.min_spacing(SimpleNamespace(grid=(N, M), aspect=aspect, shape="spheroid"))


def explicit_dt_limit(N: int, M: int, G: float, forces: str = "energy", integrator: str = "rk2",
                      aspect: float = 1.0, law: str = "seed", C: float = 1.0) -> float:
    """dt_limit of an N x M latlong grid."""
    return dt_limit(min_spacing(N, M, aspect), G, forces, integrator, law, C, "latlong")


def dt_limit(h_min: float, G: float, forces: str = "energy", integrator: str = "rk2", law: str = "seed",
             C: float = 1.0, mesh: str = "latlong", bending: float = 0.0, sheared: bool = True) -> float:
    """Estimate of the largest stable k dt of an explicit integrator: r / rho (see c_rho above),
    for a mesh whose smallest node spacing is h_min.

    The grid-scale modes see the sum of the area and shear moduli, Ks + Gs = alpha2 + 2 alpha3
    (4 Eh / 3 for the seed's and the neo-Hookean law; (2 Eh / 3)(1 + C/B) for Skalak's), so rho is
    scaled by (Ks + Gs) / (4 Eh / 3). Checked with fixed steps (tests/test_health.py,
    scripts/stability_report.py): runs at 1.0 times the estimate are stable, at 1.2-1.5 times they fold
    (measured with the latlong c_rho = 0.40; 0.43 since, so those factors are now 1.3-1.6).
    With bending (beta = membrane.bending) rho is the larger of the in-plane rate and the bending modes'
    c_b kappa / h_min^3: the two stiff families are different modes (tangential and normal), and the
    measured spectral radius of both together is the larger one within 2 % (latlong 16x8 at beta = 0.01
    and 0.1; geodesic s = 2 at 0.01). So the step falls as h^3 on fine grids.
    The in-plane rate covers the sheared shapes too (c_shear above; sheared = False leaves it out, the rest
    form): without that term the estimate was up to 1.48 and 1.53 times the RK2 limit of the shape at kt 1 on
    geodesic s = 4 and 5 at G = 1, 3.14 on s = 4 at G = 5, 1.95 on latlong 32x16 at G = 5 (kt 3), 5.9 for
    Skalak's law (C = 1, geodesic s = 3, G = 5, kt 3); with it at most 0.96 (0.98 for the seed's scheme, 32x16
    at G = 2, kt 2) on every stable sheared shape measured (tests/test_stability.py checks six).
    """
    from . import laws

    _, a2, a3 = laws.get(law).alphas(G, C)
    stiffness = (a2 + 2.0 * a3) * G / (4.0 / 3.0)
    from .components import FORCES

    scheme = FORCES.get(forces)
    # at rest c_rho (with its headroom over the measured peak c_rest); sheared shapes add c_shear / h_min
    # (sheared = False: the rest form alone, for comparisons)
    rho = scheme.c_rho[mesh] * stiffness / G
    if sheared:
        key = (forces, law)
        excess = SHEARED_C.get(key, scheme.c_shear)[mesh] * stiffness
        if key in SHEARED_SQRT:  # the excess grows as sqrt(stiffness) once the stiffness is past about 2
            excess = min(excess, SHEARED_SQRT[key][mesh] * math.sqrt(stiffness))
        rho = max(rho, stiffness * scheme.c_rest[mesh] / G + excess)
    rho /= h_min
    if bending > 0:  # the bending modes: rho_b = c_b kappa / (mu h_min^3), kappa = beta / G (components/bending.py)
        from .components.bending import Bending

        rho = max(rho, Bending.c_b[mesh] * (bending / G) / h_min ** 3)
    return REAL_AXIS_LIMIT[integrator] / rho


def scene_dt_limit(scene, sheared: bool = True) -> float:
    """dt_limit for a scene (the smallest over its capsules, each by its mesh family's spacing and its own
    membrane); sheared = False: the rest form (dt_limit)."""
    from .mesh import MESHES

    explicit = scene.numerics.bending_step == "explicit"  # "stabilized": no bending limit
    out = []
    lam = scene.flow.viscosity_ratio
    for i, c in enumerate(scene.capsules):
        m = scene.membrane_of(i)  # the capsule's own law, G, C, bending
        out.append(dt_limit(MESHES.get(c.mesh).min_spacing(c), m.G, m.forces, scene.time.integrator, m.law, m.C,
                            c.mesh, m.bending if explicit else 0.0, sheared) * lambda_dt_factor(lam, c.mesh))
    return min(out)


# below lambda = 1 the estimate's factor is (1 + lam) / (2 (1 + a (1 - lam))), a per mesh family (lambda_dt_factor)
LOW_LAMBDA = {"geodesic": 0.3, "latlong": 4.0}


def lambda_dt_factor(lam: float, mesh: str) -> float:
    """The explicit limit at viscosity ratio lam over the lambda = 1 one. A short membrane mode's mobility is
    1 / (2 mu (1 + lam) q), 2 / (1 + lam) times the lambda = 1 one, so the stiff modes' rates scale by
    2 / (1 + lam). Measured (scripts/lambda_stability.py, docs/lambda/lambda_stability.md; neo-Hookean G = 0.1,
    the rest sphere) the spectral radius is c 2 / (1 + lam) rho_1 with, below lambda = 1, c = 0.96-0.997 on
    geodesic s = 2, 3 but 1.05-1.20 on latlong 16x8 and 24x12 (c grows as lambda -> 0.01 and with the grid:
    the pole rings' modes are not planar sheets), and above it c = 1.002-1.08 (geodesic, up to lambda = 100;
    latlong 0.90-0.92 at lambda = 5). Below 1 the factor is (1 + lam) / (2 (1 + a (1 - lam))): geodesic
    a = 0.3 (room for c up to 1.3; fixed RK2 steps at 1.2 times it ran to kt 2 on s = 2 at lam = 0.01, 0.05, 0.2);
    latlong a = 4, from fixed steps through the deformation to kt 2, where the rest state is not the limit
    and the stable step falls with the grid: on 24x12 at lam = 0.2 0.44 times the lambda = 1 step ran and 0.484
    folded, at lam = 0.05 0.2 ran and 0.3 folded; on 32x16 at lam = 0.05 0.108 ran and 0.156 and 0.217 folded,
    while at 0.1, 0.2, 0.5 the steps of a = 1.5 (0.234, 0.273, 0.429) ran; finer latlong grids are not
    measured. On 24x12 at lam = 0.01 every step folded (0.1-0.36: the pole rings under compression, no dt
    cures it; docs/method.md). (The first version, (1 + lam) / 2 for both, folded latlong 24x12 at lam = 0.2, an
    independent review found; a = 1.5, fitted on 24x12, folded 32x16 at lam = 0.05.) Above 1: (1 + lam) / 2.2,
    never below 1."""
    if lam <= 1.0:
        return 0.5 * (1.0 + lam) / (1.0 + LOW_LAMBDA[mesh] * (1.0 - lam))  # a family without a measured a: KeyError
    return max(1.0, (1.0 + lam) / 2.2)
