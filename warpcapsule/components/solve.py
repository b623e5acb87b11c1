"""Velocity solves (registry SOLVES): the interface velocity at the nodes from their positions,
composed once from the scene's components.

  explicit   viscosity ratio 1 (seed eq. 2.1): no double layer and no iterative solve,
             u = u_inf + coef sum_t int_t G . Delta f dS, coef = -1 / (8 pi mu); one evaluation is
             forces (loads, sources) -> far field -> near field (assembles u) -> near field between
             capsules (several capsules) -> volume constraint.

    vel = model.velocity()
    vel(x, u)                   u (n,) vec3 at positions x (n,) vec3, with the flow's current grad_u
    vel(x, u, model.flow.zero)  the same with the incident flow off
"""

from __future__ import annotations

import math

import numpy as np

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
        self.coef = model.scalar(-1.0 / (4.0 * math.pi * (1.0 + sc.flow.viscosity_ratio)))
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

    def set_time(self, t: float):
        if self.timed:
            self.far.set_time(t)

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


def build_solve(model, **kw):
    """The first registered solve the scene needs."""
    for cls in SOLVES.entries.values():
        if cls.needs(model.scene):
            return cls(model, **kw)
    raise ValueError(f"no velocity solve for flow.viscosity_ratio = {model.scene.flow.viscosity_ratio!r}")
