"""The scene schema: every key with its default, type, allowed values and a line of documentation.

One source of truth: validation (warpcapsule/scene.py), the error messages that name the field, and
the README's key table (`schema_markdown`, tested) all come from SCHEMA. Names offered by a registry
(meshes, membrane forces, far fields, integrators) are that registry's.

Units (seed §4): lengths in the capsule's equivalent radius a, time in 1/k (k the shear rate),
velocities in a k, tensions in mu k a; G = mu k a / (E h).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from . import laws
from .components import FAR_FIELDS, FORCES
from .errors import SceneError
from .mesh import MESHES


@dataclass(frozen=True)
class Key:
    default: Any
    kind: type | tuple
    doc: str
    choices: tuple | None = None
    check: Any = None  # callable(value) -> error text or None


def _positive(v):
    return None if v > 0 else "must be > 0"


def _between(lo, hi, why=""):
    def check(v):
        return None if lo <= v <= hi else f"must be in [{lo:g}, {hi:g}]{why}"

    return check


def _dt(v):
    if isinstance(v, str):
        return None if v == "auto" else 'must be a number > 0 or "auto"'
    if not math.isfinite(v):
        return "must be finite"
    return None if v >= DT_MIN else f"must be >= {DT_MIN:g} (or \"auto\")"


def _curvature(v):
    if isinstance(v, str):
        return None if v == "rest" else 'must be "rest" or a number (units 1/a; 2 is a sphere of radius a)'
    return None if math.isfinite(v) and abs(v) <= 1e3 else "must be a finite number in [-1000, 1000] (units 1/a)"


DT_MIN = 1e-9  # the smallest fixed step (units 1/k)
MAX_STEPS = 1e9  # the most fixed steps a scene may ask for (t_end / dt)


def _number(k) -> bool:
    return isinstance(k, (int, float)) and not isinstance(k, bool) and math.isfinite(k)


def _grid(v):
    if len(v) != 2 or not all(isinstance(k, int) and not isinstance(k, bool) for k in v):
        return "must be [N, M], two integers"
    N, M = v
    if N < 4 or M < 3:
        return "must be [N, M] with N >= 4 azimuthal and M >= 3 meridional intervals"
    if N > 4096 or M > 2048:
        return "must have N <= 4096 and M <= 2048"
    return None


def parse_grids(text: str, field: str = "--grids") -> list:
    """Grids written NxM, comma-separated ("16x8,24x12"), as [(N, M), ...], each checked as capsule.grid
    is; a bad one raises SceneError naming `field`."""
    out = []
    for g in text.split(","):
        parts = g.strip().split("x")
        try:
            v = [int(p) for p in parts]
        except ValueError:
            v = []
        err = _grid(v) if len(parts) == 2 and v else "must be written NxM, two integers (e.g. 16x8)"
        if err:
            raise SceneError(f"{field} = {g!r}: {err}")
        out.append(tuple(v))
    return out


class MeshLevel(tuple):
    """One rung of a resolution ladder: ("latlong", (N, M)) or ("geodesic", s), written NxM or gS."""

    def __new__(cls, family: str, res):
        return super().__new__(cls, (family, tuple(res) if family == "latlong" else int(res)))

    @property
    def family(self) -> str:
        return self[0]

    @property
    def label(self) -> str:
        return f"{self[1][0]}x{self[1][1]}" if self[0] == "latlong" else f"g{self[1]}"

    @property
    def h(self) -> float:
        """Mesh size for Richardson extrapolation: 1/N (latlong), 2^-s (geodesic)."""
        return 1.0 / self[1][0] if self[0] == "latlong" else 2.0 ** -self[1]

    @property
    def keys(self) -> dict:
        """The scene overrides that select this mesh."""
        if self[0] == "latlong":
            return {"capsule.mesh": "latlong", "capsule.grid": list(self[1])}
        return {"capsule.mesh": "geodesic", "capsule.subdivisions": self[1]}


def parse_meshes(text: str, field: str = "--grids") -> list:
    """A ladder of one mesh family: NxM,... (latlong) or gS,... (geodesic, S subdivisions)."""
    items = [g.strip() for g in text.split(",")]
    if all(g.startswith("g") and g[1:].isdigit() for g in items):
        out = [MeshLevel("geodesic", int(g[1:])) for g in items]
        for g, m in zip(items, out):
            if not 0 <= m[1] <= 8:
                raise SceneError(f"{field} = {g!r}: geodesic subdivisions must be in 0..8")
        return out
    if any(g.startswith("g") for g in items):
        raise SceneError(f"{field} = {text!r}: one mesh family per ladder: NxM,... (latlong) or gS,... (geodesic)")
    return [MeshLevel("latlong", g) for g in parse_grids(text, field)]


def _vec3(v):
    if len(v) != 3 or not all(_number(k) for k in v):
        return "must be a list of 3 finite numbers"
    if max(abs(k) for k in v) > 1e6:
        return "must lie within 1e6 of the origin (units a)"
    return None


def _box(v):
    if len(v) != 3 or not all(_number(k) for k in v):
        return "must be [Lx, Ly, Lz], three finite numbers (units a)"
    if min(v) <= 0 or max(v) > 1e4:
        return "must be [Lx, Ly, Lz] with every side in (0, 1e4] (units a)"
    return None


def _ewald_rc(v):
    if isinstance(v, str):
        return None if v == "auto" else 'must be "auto" or a number > 0 (units a)'
    return None if _number(v) and v > 0 else 'must be "auto" or a number > 0 (units a)'


def _schedule(v):
    if not isinstance(v, list) or not v:
        return "must be a list of [t, rate] pairs"
    last = -math.inf
    for p in v:
        if not (isinstance(p, list) and len(p) == 2 and all(_number(k) for k in p)):
            return "must be a list of [t, rate] pairs of finite numbers"
        if p[0] <= last:
            return "times must increase"
        last = p[0]
    if v[0][0] != 0:
        return "must start at t = 0"
    return None


NUM = (int, float)
CAPSULE_MEMBRANE_KEYS = ("law", "G", "C", "bending", "spontaneous_curvature")  # per-capsule [membrane] keys

SCHEMA: dict[str, dict[str, Key]] = {
    "capsule": {
        "mesh": Key("latlong", str, 'mesh family: "latlong", the seed\'s N x M grid (capsule.grid), or "geodesic", '
                    "a subdivided icosahedron without poles (capsule.subdivisions)", MESHES.names()),
        "subdivisions": Key(3, int, "geodesic: subdivisions s of the icosahedron (10 4^s + 2 nodes: 162, 642, 2562, "
                            "10242, 40962 for s = 2..6)", check=lambda v: None if 0 <= v <= 8 else "must be in 0..8"),
        "shape": Key("sphere", str, "unstressed shape", ("sphere", "spheroid", "table")),
        "grid": Key([16, 8], list, "[N, M]: N azimuthal, M meridional intervals (seed §3)", check=_grid),
        "grid_axis": Key("z", str, "latlong: the axis through the grid's poles, z (the vorticity axis, the seed's) or "
                         "x or y (in the shear plane)", ("z", "x", "y")),
        "aspect": Key(1.0, NUM, "spheroid: b/c of the generating ellipse (> 1 oblate, < 1 prolate)",
                      check=_between(0.05, 20.0, " (no practical grid resolves a flatter or longer spheroid)")),
        "theta0": Key(0.0, NUM, "initial inclination of the major axis of the xy-trace to x (radians)"),
        "axis": Key("in-plane", str, "shape symmetry axis: in the shear plane, or along the vorticity (z)",
                    ("in-plane", "vorticity")),
        "profile": Key("", (str, dict), 'table: "evans-fung", a CSV file of r,z rows, or {r = [...], z = [...]}'),
        "center": Key([0.0, 0.0, 0.0], list, "centre of the capsule", check=_vec3),
        "membrane": Key({}, dict, "this capsule's own membrane, e.g. {G = 0.2, law = \"skalak\"}: any of "
                        + ", ".join(f"`{k}`" for k in ("law", "G", "C", "bending", "spontaneous_curvature"))
                        + " (the rest from [membrane])"),
    },
    "membrane": {
        "law": Key("seed", str, "strain-energy function", tuple(laws.LAWS)),
        "G": Key(0.05, NUM, "dimensionless shear rate mu k a / (E h)", check=_positive),
        "C": Key(1.0, NUM, "skalak: area-dilation constant C/B", check=_positive),
        "prestress": Key(0.0, NUM, "isotropic prestress alpha: the unstressed shape is the capsule scaled by "
                         "1/(1 + alpha), the run starts inflated to the scene's size (a = its equivalent radius; "
                         "Lac & Barthes-Biesel 2005)", check=lambda v: None if 0 <= v <= 1 else "must be in [0, 1]"),
        "bending": Key(0.0, NUM, "bending modulus beta = E_B / (Eh a^2), Helfrich energy (0: none; papers' "
                       "E_B / (Gs a^2) is 3 beta); energy forces only", check=_between(0.0, 10.0)),
        "spontaneous_curvature": Key("rest", (str, int, float), 'bending: c0 in (kappa/2)(2H - c0)^2, "rest" (the '
                                     "unstressed shape's own curvature: load-free at rest) or a number in 1/a "
                                     "(2H = 2 on a sphere of radius a; 0 is the usual benchmark)", check=_curvature),
        "forces": Key("energy", str, 'membrane-force discretisation: "energy" (stable, default) or "seed" (the paper\'s)',
                      FORCES.names()),
    },
    "flow": {
        "viscosity_ratio": Key(1.0, NUM, "lambda = inner / outer viscosity: 1 (the seed's: no double layer), or any "
                               "other value in [0.01, 1e4] (the double layer over every capsule, solved by GMRES; "
                               "unbounded or periodic (its Ewald sum), energy forces, bending with either step; below about 0.05 use the "
                               "geodesic mesh: latlong pole rings fold)", check=_between(0.01, 1.0e4)),
        "type": Key("shear", str, "incident flow: u = k (y, 0, 0)", ("shear",)),
        "schedule": Key([[0.0, 1.0]], list, "shear rate k(t)/k as [[t0, r0], [t1, r1], ...], piecewise constant",
                        check=_schedule),
    },
    "domain": {
        "type": Key("unbounded", str, 'the fluid: "unbounded" (the seed\'s) or "periodic", a triply periodic box sheared '
                    "with the flow (Lees-Edwards), the single layer summed by Ewald's method (Fourier part: see "
                    "domain.ewald_fourier)", ("unbounded", "periodic")),
        "box": Key([8.0, 8.0, 8.0], list, "periodic: the box [Lx, Ly, Lz] (units a); y is the gradient direction",
                   check=_box),
        "ewald_tol": Key(1e-8, NUM, "periodic: the Ewald sum's relative truncation error (sets the splitting, the "
                         "cutoff's error and the Fourier grid; measured 0.3-0.6 tol for the single layer; for lambda != 1's "
                         "double layer 0.7-1.5 tol at 1e-4 to 1e-8, up to 2.2 tol at 1e-11: a tenth of the tolerance "
                         "gives 0.08-0.22 of it)", check=_between(1e-14, 1e-2)),
        "ewald_rc": Key("auto", (str, int, float), 'periodic: the real-space cutoff (units a), or "auto" (about 200 '
                        "sources within it, at most half the box's smallest width)", check=_ewald_rc),
        "ewald_fourier": Key("auto", str, 'periodic: the Fourier part of the Ewald sum: "finufft" (the non-uniform FFT '
                             'on the host), "spectral" (spectral Ewald: Gaussian gridding on the run\'s device and an '
                             'FFT there, scipy.fft or torch.fft) or "auto" (spectral on a GPU with PyTorch, else FINUFFT where installed, else spectral)',
                             ("auto", "finufft", "spectral")),
    },
    "time": {
        "dt": Key("auto", (int, float, str), 'time step k dt, or "auto": adaptive (embedded error estimate, '
                  'capped at the explicit stability estimate)', check=_dt),
        "t_end": Key(2.0, NUM, "final time k t", check=lambda v: None if 0 < v <= 1e6 else "must be in (0, 1e6]"),
        "integrator": Key("rk23", str, "explicit integrator: euler, rk2, rk3, rk4, rk23 (adaptive)", None),  # registry
        "tol": Key(1e-5, NUM, 'dt = "auto": largest local error of a step in node position (units of a)',
                   check=lambda v: None if 0 < v <= 0.1 else "must be in (0, 0.1]"),
        "dt_max": Key(0.05, NUM, 'dt = "auto": largest step', check=_positive),
        "check_dt": Key(True, bool, "refuse a fixed time.dt above the explicit stability estimate of the scene's mesh "
                        "(stepper.dt_limit) before any work; false: run it anyway (to study the instability)"),
    },
    "numerics": {
        "near_rings": Key(2, int, "element rings around a target that get the refined rule (energy forces)",
                          (0, 1, 2, 3)),
        "near_levels": Key(1, int, "subdivision levels of the refined rule (4^L sub-triangles)", (0, 1, 2, 3)),
        "polar_points": Key(6, int, "Gauss-Legendre points of the polar rule (seed: 4 or 6)",
                            check=lambda v: None if 2 <= v <= 32 else "must be in 2..32"),
        "membrane_refine": Key(1, int, "energy forces: sum the membrane energy on a grid refined this many times by "
                               "four-point interpolation (0: the grid itself)", (0, 1)),
        "load": Key("lumped", str, "energy forces: load density from the nodal forces, lumped (F/A) or consistent (M^-1 F)",
                    ("lumped", "consistent")),
        "mass_iterations": Key(40, int, "Chebyshev iterations of the consistent load solve",
                               check=lambda v: None if 1 <= v <= 200 else "must be in 1..200"),
        "volume_correction": Key("auto", str, "project the velocity on dV/dt = 0 per capsule (auto: on for energy "
                                 "forces, off for the seed's)", ("auto", "on", "off")),
        "gmres_tol": Key(1e-8, NUM, "lambda != 1: the relative residual of each double-layer GMRES solve",
                         check=_between(1e-14, 1e-3)),
        "gmres_solver": Key("auto", str, 'lambda != 1: "warp" (warp.optim.linear\'s GMRES on the model\'s device, no host '
                            'round trip: one capsule in unbounded fluid), "scipy" (SciPy\'s on the host, every scene) or '
                            '"auto" (warp on a GPU where it applies, else scipy)', ("auto", "warp", "scipy")),
        "far_field": Key("auto", str, 'the all-pairs single-layer sum: "direct" (a loop per target), "tiled" (shared-memory '
                         'tiles, split sources: the GPU\'s), "ewald" (the periodic box\'s) or "auto" (ewald in a '
                         'periodic box, else tiled on a GPU, direct on the CPU)',
                         ("auto",) + FAR_FIELDS.names()),
        "bending_step": Key("stabilized", str, 'bending: "stabilized" (each stage velocity filtered by a linear solve '
                            "that damps the stiff bending modes, so the step is the in-plane forces' one) or "
                            '"explicit" (the step falls as h^3 with the bending limit)', ("stabilized", "explicit")),
        "cross_near": Key(True, bool, "several capsules: the subdivided rule for the triangles of other capsules within "
                          "one element size of a node (false: the regular rule alone, as before)"),
        "repulsion": Key(0.0, NUM, "several capsules: strength epsilon of an optional short-range repulsion, force "
                         "epsilon Eh A_i (delta - d) / delta^2 per node within delta of another capsule (0: off; a "
                         "numerical device, not the seed's physics)", check=_between(0.0, 100.0)),
        "repulsion_range": Key(0.1, NUM, "the repulsion's range delta (units a)", check=_between(1e-4, 1.0)),
        "threads": Key(0, int, "CPU threads of a run's all-pairs and near-field launches (0: every core the process may "
                       "use; 1: one); the results are identical to one thread's; a GPU ignores it",
                       check=lambda v: None if 0 <= v <= 1024 else "must be in 0..1024 (0: every core)"),
        "cuda_graph": Key(True, bool, "fixed steps on a GPU: capture a step as a CUDA graph and replay it, where a "
                                       "step is device work alone (lambda = 1, unbounded, no near field or repulsion "
                                       "between capsules, no stabilized bending step; elsewhere steps run eagerly)"),
        "smoothing": Key(False, bool, "seed's five-point smoothing along xi-lines after each step"),
        "smoothing_every": Key(1, int, "steps between smoothings (the filter shrinks an N-node ring by "
                               "(1 - cos(2 pi/N))^2 / 4 each time)", check=lambda v: None if v >= 1 else "must be >= 1"),
    },
    "checks": {
        "every": Key(1, int, "steps between health checks", check=lambda v: None if v >= 1 else "must be >= 1"),
        "sawtooth": Key(0.05, NUM, "fatal grid-scale oscillation (Nyquist mode / loop size)", check=_positive),
        "min_area": Key(0.01, NUM, "fatal: a triangle's area below this fraction of its unstressed area", check=_positive),
        "normal_angle": Key(75.0, NUM, "fatal: degrees between a triangle's normal and its nodes' normals "
                            "(unresolved curvature; 90 = folded)", check=lambda v: None if 0 < v < 90 else "must be in (0, 90)"),
        "aspect_growth": Key(100.0, NUM, "fatal: growth of a triangle's aspect ratio over the unstressed one",
                             check=lambda v: None if v > 1 else "must be > 1"),
        "volume": Key(0.02, NUM, "fatal |V/V0 - 1|", check=_positive),
        "max_deformation": Key(1.0, NUM, "stop once a capsule's D_xy exceeds this at a frame (an elongation the grid "
                               "cannot follow; 1: never, D_xy < 1)", check=lambda v: None if 0 < v <= 1 else "must be in (0, 1]"),
        "gap": Key(0.1, NUM, "several capsules: fatal gap between two of them, in mean edge lengths of the capsule whose elements "
                   "are the source (the near field between capsules resolves a tenth of an edge; with "
                   "numerics.cross_near = false the check uses at least 0.5)", check=_positive),
        "steady_window": Key(2.0, NUM, "kt window of the steady-state detector", check=_positive),
        "steady_tol": Key(2e-3, NUM, "D_xy settled within this over the window", check=_positive),
        "steady_theta": Key(0.02, NUM, "theta settled within this (radians) over the window", check=_positive),
        "stop_when_steady": Key(False, bool, "end the run once every capsule is steady"),
    },
    "output": {
        "every": Key(10, int, "steps between frames (when output.interval is 0)",
                     check=lambda v: None if v >= 1 else "must be >= 1"),
        "interval": Key(0.0, NUM, "kt between frames, stepped onto exactly (0: every output.every steps instead)",
                        check=lambda v: None if v >= 0 else "must be >= 0 (0: frames every output.every steps)"),
        "frames": Key(True, bool, "write node positions /frames/x each frame"),
        "xdmf": Key(True, bool, "write RUN.xdmf beside RUN.h5 (with output.frames): ParaView/VisIt open the run as a time series"),
        "fields": Key(False, bool, "membrane fields each frame: principal tensions, thickness; along the xy-trace (Fig. 9)"),
        "stresslet": Key(False, bool, "particle stress tensor (2.15) each frame, two ways; Sigma_xy, N1, N2 (Fig. 11)"),
        "tank_treading": Key(False, bool, "tank-treading markers on the xy-trace; reduced period T'"),
    },
}




def schema_markdown() -> str:
    """The table of keys for the README."""
    rows = ["| key | default | allowed | meaning |", "| --- | --- | --- | --- |"]
    for sec, keys in SCHEMA.items():
        for k, spec in keys.items():
            allowed = ", ".join(f"`{c}`" for c in spec.choices) if spec.choices else ""
            rows.append(f"| `{sec}.{k}` | `{spec.default!r}` | {allowed} | {spec.doc} |")
    return "\n".join(rows)
