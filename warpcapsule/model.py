"""Model: what a run does not change, built once from a scene and uploaded once.

    model = Model.from_scene(scene, device="cpu", precision="fp64")
    model.velocity()      the velocity solve composed from the scene's components (components/)
    State.initial(model)  the evolving state (warpcapsule/state.py)

The host side builds the mesh (warpcapsule/mesh.py) with numpy; the device holds the tables every
component shares (`Model.arrays`, names below) and the incident flow as device parameters
(`Model.flow`), so a captured CUDA graph stays valid while the shear rate changes. Tables that only
one component reads belong to that component (components/*.py).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import warp as wp

from . import laws
from .errors import SceneError
from .grid import Mesh
from .kernels import common
from .mesh import build_mesh

# "mixed": fp64 everywhere but the far field's pairs (fp32 evaluation, fp64 sums: components/far_field.py)
PRECISIONS = {"fp64": wp.float64, "fp32": wp.float32, "mixed": wp.float64}


def check_device(device: str):
    """Raise SceneError naming --device unless it is a Warp device of this machine."""
    wp.init()
    names = [d.alias for d in wp.get_devices()]
    if device not in names:
        raise SceneError(f"--device {device!r}: allowed devices on this machine are {', '.join(names)}")


def check_precision(precision: str):
    if precision not in PRECISIONS:
        raise SceneError(f"--precision {precision!r}: allowed values are {', '.join(PRECISIONS)}")


class Flow:
    """The incident flow (seed §4): simple shear u_inf = k(t) (y, 0, 0), k(t)/k piecewise constant
    from flow.schedule.

    Device: `grad_u` (1,) mat33, the velocity gradient (units k) that the kernels assembling u read,
    so u_inf = grad_u[0] . x; `zero` (1,) mat33, the flow switched off (linearisations, tests).
    Host: `rate(t)` (right-continuous: a step that starts on a breakpoint sees the new rate; steps
    never straddle one), `breakpoints()`, `set_rate(k)`, which writes grad_u only when k changes."""

    def __init__(self, flow_section, types, device):
        self.schedule = [(float(t0), float(r)) for t0, r in flow_section.schedule]
        self.types = types
        self.grad_u = wp.zeros(1, dtype=types.mat33, device=device)
        self.zero = wp.zeros(1, dtype=types.mat33, device=device)
        self._rate = 0.0

    def rate(self, t: float) -> float:
        """k(t)/k from the piecewise-constant schedule."""
        rate = 0.0
        for t0, r in self.schedule:
            if t + 1e-12 >= t0:
                rate = r
        return rate

    def breakpoints(self) -> list:
        return [t0 for t0, _ in self.schedule if t0 > 0]

    def strain(self, t: float) -> float:
        """The accumulated strain int_0^t k(s)/k ds of the schedule (the periodic box's shear)."""
        pts = sorted(self.schedule)
        total = 0.0
        for i, (t0, r) in enumerate(pts):
            t1 = pts[i + 1][0] if i + 1 < len(pts) else math.inf
            if t <= t0:
                break
            total += r * (min(t, t1) - t0)
        return total

    def gradient(self, rate: float) -> np.ndarray:
        """The velocity gradient of simple shear at shear rate `rate` (host, 3 x 3)."""
        g = np.zeros((3, 3))
        g[0, 1] = rate
        return g

    def set_rate(self, rate: float):
        if rate != self._rate:
            self.grad_u.assign(self.gradient(rate)[None].astype(np.float64))
            self._rate = rate

    def set_time(self, t: float):
        self.set_rate(self.rate(t))


@dataclass
class Model:
    """Static tables of a run. Shared device arrays (`arrays`; n nodes, nt triangles, ne elements,
    ns edges, nc capsules; int32 unless said):

      X (n,) vec3                     initial node positions, units a (unstressed unless membrane.prestress)
      tris (nt, 3)                    quadrature triangles (both splits of every quadrilateral)
      tri_weight (nt,) scalar         their weights (1/2 in a quadrilateral, 1 at a pole)
      tri_element, tri_capsule, tri_pole_corner (nt,)   owning element, capsule, pole corner (or -1)
      elements (ne, 4)                grid elements (pole triangles end in -1)
      node_tri_start (n+1,), node_tri CSR node -> (t * 3 + corner)
      node_capsule (n,)
      edges (ns, 2), edge_tri_start (ns+1,), edge_tri   unique edges and their triangle sides
      xi_p, xi_m, eta_p, eta_m (n,)   grid neighbours (-1 at the poles)
      cap_law (nc,), cap_p (nc,) vec4 each capsule's law id and parameters (kernels/laws.py)
    """

    scene: object
    device: str
    precision: str
    mesh: Mesh
    arrays: dict
    cap_law: list
    cap_params: list
    flow: Flow
    threads: int | None = None  # CPU threads; None: the scene's numerics.threads (0: every core)

    @property
    def scalar(self):
        return PRECISIONS[self.precision]

    @property
    def types(self):
        return common.types(self.scalar)

    @property
    def n_nodes(self) -> int:
        return self.mesh.n_nodes

    @property
    def n_capsules(self) -> int:
        return self.mesh.n_capsules

    @property
    def X(self) -> np.ndarray:
        """Initial node positions (host, float64, (n, 3)): the scene's capsules, unit equivalent radius."""
        return self.mesh.X

    @property
    def rest_scale(self) -> float:
        """The unstressed shape is the initial one scaled by this, 1 / (1 + membrane.prestress)."""
        return 1.0 / (1.0 + self.scene.membrane.prestress)

    @property
    def X_rest(self) -> np.ndarray:
        """Unstressed node positions (host): X * rest_scale (the membrane's reference metric)."""
        return self.mesh.X * self.rest_scale

    # -- uploads (device arrays are made here, once) ------------------------------------------------
    def ints(self, a) -> wp.array:
        return wp.array(np.ascontiguousarray(a, dtype=np.int32), dtype=wp.int32, device=self.device)

    def scalars(self, a) -> wp.array:
        return wp.array(np.asarray(a, dtype=np.float64), dtype=self.scalar, device=self.device)

    def vectors(self, a, dtype=None) -> wp.array:
        return wp.array(np.asarray(a, dtype=np.float64), dtype=dtype or self.types.vec3, device=self.device)

    def zeros(self, dtype, shape) -> wp.array:
        return wp.zeros(shape, dtype=dtype, device=self.device)

    @classmethod
    def from_scene(cls, scene, device: str = "cpu", precision: str = "fp64", force: bool = False,
                   threads: int | None = None) -> "Model":
        """force: build a mesh larger than the host-memory check allows (mesh.check_size); threads: CPU
        threads instead of the scene's numerics.threads (the same results: a sweep's per-worker share)."""
        check_precision(precision)
        check_device(device)
        mesh = build_mesh(scene, force)
        mems = scene.membranes()  # each capsule's own law, G, C over [membrane]
        cap_law = [laws.get(mb.law).id for mb in mems]
        cap_params = [laws.get(mb.law).params(mb.G, mb.C) for mb in mems]
        flow = Flow(scene.flow, common.types(PRECISIONS[precision]), device)
        m = cls(scene=scene, device=device, precision=precision, mesh=mesh, arrays={}, cap_law=cap_law,
                cap_params=cap_params, flow=flow, threads=threads)
        m._upload()
        return m

    def _upload(self):
        mesh, T = self.mesh, self.types
        tri_capsule = np.searchsorted(mesh.capsule_tri_start, np.arange(mesh.triangles.shape[0]), side="right") - 1
        self.arrays = dict(
            X=self.vectors(mesh.X),
            tris=self.ints(mesh.triangles),
            tri_weight=self.scalars(mesh.tri_weight),
            tri_element=self.ints(mesh.tri_element),
            tri_capsule=self.ints(tri_capsule),
            tri_pole_corner=self.ints(mesh.tri_pole_corner),
            elements=self.ints(mesh.elements),
            node_tri_start=self.ints(mesh.node_tri_start),
            node_tri=self.ints(mesh.node_tri),
            node_capsule=self.ints(mesh.node_capsule),
            edges=self.ints(mesh.edges),
            edge_tri_start=self.ints(mesh.edge_tri_start),
            edge_tri=self.ints(mesh.edge_tri),
            xi_p=self.ints(mesh.xi_plus), xi_m=self.ints(mesh.xi_minus),
            eta_p=self.ints(mesh.eta_plus), eta_m=self.ints(mesh.eta_minus),
            cap_law=self.ints(self.cap_law),
            cap_p=self.vectors(self.cap_params, T.vec4),
        )

    @functools.cached_property
    def pool(self):
        """The CPU thread pool of the target-parallel launches (warpcapsule/threads.py), or None (a GPU,
        or one thread)."""
        from . import threads

        n = self.scene.numerics.threads if self.threads is None else self.threads
        return threads.pool_for(n, wp.get_device(self.device))

    @functools.cached_property
    def capsule_meshes(self):
        """One BVH mesh per capsule (contact.CapsuleMeshes), built on first use and shared by the gap
        check, the near field between capsules and the repulsion; each refits it to its own positions."""
        from .contact import CapsuleMeshes

        return CapsuleMeshes(self)

    @property
    def tri_capsule(self) -> np.ndarray:
        """Capsule of every quadrature triangle (host)."""
        return self.arrays["tri_capsule"].numpy().astype(np.int64)

    def velocity(self):
        """The velocity solve of this scene (components/solve.py), its arrays allocated once."""
        from .components.solve import build_solve

        return build_solve(self)
