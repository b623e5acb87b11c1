"""State: everything a run changes, in one object that can be saved and restored (a checkpoint).

  x (n,) vec3           node positions, units a (device)
  u (n,) vec3           interface velocity at x from the last evaluation at this state, units a k
                        (device; the warm start an iterative velocity solve will begin from)
  t                     time k t
  step                  accepted steps so far
  strain                accumulated shear strain int_0^t k(s)/k ds (a sheared periodic box's lattice
                        offset is L_y times it)
  h                     dt = "auto": the step the controller proposes next, before it is clipped to the
                        next breakpoint (the controller's memory); None for fixed steps
  rejections            rejected adaptive steps so far
  evaluations           velocity evaluations so far
  wall                  wall time spent on the run so far, seconds (summed over resumes)

`to_h5(group)` appends it to a checkpoint group of a run file (one entry per frame, warpcapsule/
output.py); `State.from_h5(group, k, model)` reads entry k back, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

# scalar fields of a checkpoint, with (units, description); x and u are arrays (output.DATASETS)
SCALARS = {
    "t": ("1/k", "time k t of the checkpoint"),
    "step": ("1", "accepted steps before the checkpoint"),
    "strain": ("1", "accumulated shear strain int k dt"),
    "h": ("1/k", 'dt = "auto": next proposed step (NaN for fixed steps)'),
    "rejections": ("1", "rejected adaptive steps so far"),
    "evaluations": ("1", "velocity evaluations so far"),
    "wall": ("s", "wall time of the run so far"),
}


@dataclass
class State:
    x: wp.array
    u: wp.array
    t: float = 0.0
    step: int = 0
    strain: float = 0.0
    h: float | None = None
    rejections: int = 0
    evaluations: int = 0
    wall: float = 0.0

    @classmethod
    def initial(cls, model) -> "State":
        """The unstressed capsules at t = 0, at rest."""
        return cls(x=wp.clone(model.arrays["X"]), u=model.zeros(model.types.vec3, model.n_nodes))

    def scalars(self) -> dict:
        return {k: (np.nan if k == "h" and self.h is None else getattr(self, k)) for k in SCALARS}

    def host_x(self) -> np.ndarray:
        return self.x.numpy().astype(np.float64)

    @classmethod
    def from_h5(cls, group, k: int, model) -> "State":
        """Entry k of a checkpoint group (positions and velocity restored in the model's precision)."""
        T = model.types
        vals = {name: group[name][k].item() for name in SCALARS}
        h = vals.pop("h")
        x = wp.array(group["x"][k], dtype=T.vec3, device=model.device)
        u = wp.array(group["u"][k], dtype=T.vec3, device=model.device)
        return cls(x=x, u=u, h=None if np.isnan(h) else float(h), t=float(vals["t"]), step=int(vals["step"]),
                   strain=float(vals["strain"]), rejections=int(vals["rejections"]),
                   evaluations=int(vals["evaluations"]), wall=float(vals["wall"]))
