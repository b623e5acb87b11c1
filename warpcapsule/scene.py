"""Scenes: a frozen, validated description of a run, loaded from TOML.

Units (seed §4): lengths in the capsule's equivalent radius a, time in 1/k (k the shear rate),
velocities in a k, tensions in mu k a. The dimensionless shear rate is G = mu k a / (E h).

Every key is listed in SCHEMA with its default, its allowed values and a line of documentation (the
README's table is generated from it). Validation happens here, before any work: an unknown key or a
value out of range stops with one message naming the field and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from . import laws


class SceneError(ValueError):
    """A scene that cannot run; the message names the field and the allowed values."""


@dataclass(frozen=True)
class Key:
    default: Any
    kind: type | tuple
    doc: str
    choices: tuple | None = None
    check: Any = None  # callable(value) -> error text or None


def _positive(v):
    return None if v > 0 else "must be > 0"


def _dt(v):
    if isinstance(v, str):
        return None if v == "auto" else 'must be a number > 0 or "auto"'
    return _positive(v)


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


def _vec3(v):
    if len(v) != 3 or not all(isinstance(k, (int, float)) and not isinstance(k, bool) for k in v):
        return "must be a list of 3 numbers"
    return None


def _schedule(v):
    if not isinstance(v, list) or not v:
        return "must be a list of [t, rate] pairs"
    last = -math.inf
    for p in v:
        if not (isinstance(p, list) and len(p) == 2 and all(isinstance(k, (int, float)) for k in p)):
            return "must be a list of [t, rate] pairs of numbers"
        if p[0] <= last:
            return "times must increase"
        last = p[0]
    if v[0][0] != 0:
        return "must start at t = 0"
    return None


NUM = (int, float)

SCHEMA: dict[str, dict[str, Key]] = {
    "capsule": {
        "shape": Key("sphere", str, "unstressed shape", ("sphere", "spheroid", "table")),
        "grid": Key([16, 8], list, "[N, M]: N azimuthal, M meridional intervals (seed §3)", check=_grid),
        "aspect": Key(1.0, NUM, "spheroid: b/c of the generating ellipse (> 1 oblate, < 1 prolate)", check=_positive),
        "theta0": Key(0.0, NUM, "initial inclination of the major axis of the xy-trace to x (radians)"),
        "axis": Key("in-plane", str, "shape symmetry axis: in the shear plane, or along the vorticity (z)",
                    ("in-plane", "vorticity")),
        "profile": Key("", (str, dict), 'table: "evans-fung", a CSV file of r,z rows, or {r = [...], z = [...]}'),
        "center": Key([0.0, 0.0, 0.0], list, "centre of the capsule", check=_vec3),
    },
    "membrane": {
        "law": Key("seed", str, "strain-energy function", tuple(laws.LAWS)),
        "G": Key(0.05, NUM, "dimensionless shear rate mu k a / (E h)", check=_positive),
        "C": Key(1.0, NUM, "skalak: area-dilation constant C/B", check=_positive),
        "forces": Key("energy", str, 'membrane-force discretisation: "energy" (stable, default) or "seed" (the paper\'s)',
                      ("energy", "seed")),
    },
    "flow": {
        "viscosity_ratio": Key(1.0, NUM, "lambda = inner / outer viscosity (only 1 is supported)",
                               check=lambda v: None if v == 1 else "only 1.0 is supported"),
        "type": Key("shear", str, "incident flow: u = k (y, 0, 0)", ("shear",)),
        "schedule": Key([[0.0, 1.0]], list, "shear rate k(t)/k as [[t0, r0], [t1, r1], ...], piecewise constant",
                        check=_schedule),
    },
    "time": {
        "dt": Key("auto", (int, float, str), 'time step k dt, or "auto": adaptive (embedded error estimate, '
                  'capped at the explicit stability estimate)', check=_dt),
        "t_end": Key(2.0, NUM, "final time k t", check=_positive),
        "integrator": Key("rk23", str, "explicit integrator: euler, rk2, rk3, rk4, rk23 (adaptive)", None),  # registry
        "tol": Key(1e-5, NUM, 'dt = "auto": largest local error of a step in node position (units of a)',
                   check=_positive),
        "dt_max": Key(0.05, NUM, 'dt = "auto": largest step', check=_positive),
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
        "cuda_graph": Key(True, bool, "fixed steps on a GPU: capture a step as a CUDA graph and replay it"),
        "smoothing": Key(False, bool, "seed's five-point smoothing along xi-lines after each step"),
        "smoothing_every": Key(1, int, "steps between smoothings (the filter shrinks an N-node ring by "
                               "(1 - cos(2 pi/N))^2 / 8 each time)", check=lambda v: None if v >= 1 else "must be >= 1"),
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
        "steady_window": Key(2.0, NUM, "kt window of the steady-state detector", check=_positive),
        "steady_tol": Key(2e-3, NUM, "D_xy settled within this over the window", check=_positive),
        "steady_theta": Key(0.02, NUM, "theta settled within this (radians) over the window", check=_positive),
        "stop_when_steady": Key(False, bool, "end the run once every capsule is steady"),
    },
    "output": {
        "every": Key(10, int, "steps between frames", check=lambda v: None if v >= 1 else "must be >= 1"),
        "frames": Key(True, bool, "write node positions /frames/x each frame"),
        "fields": Key(False, bool, "membrane fields each frame: principal tensions, thickness; along the xy-trace (Fig. 9)"),
        "stresslet": Key(False, bool, "particle stress tensor (2.15) each frame, two ways; Sigma_xy, N1, N2 (Fig. 11)"),
        "tank_treading": Key(False, bool, "tank-treading markers on the xy-trace; reduced period T'"),
    },
}


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(k) for k in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dumps(d: dict) -> str:
    """TOML text of a scene dictionary (sections of scalars and lists; capsule may be an array)."""
    out = []
    for sec, body in d.items():
        tables = body if isinstance(body, list) else [body]
        for tab in tables:
            out.append(f"[[{sec}]]" if isinstance(body, list) else f"[{sec}]")
            out += [f"{k} = {_toml_value(v)}" for k, v in tab.items()]
            out.append("")
    return "\n".join(out)


def _thaw(v):
    if isinstance(v, tuple):
        if v and all(isinstance(p, tuple) and len(p) == 2 and isinstance(p[0], str) for p in v):
            return {k: _thaw(x) for k, x in v}
        return [_thaw(k) for k in v]
    return v


def _frozen(v):
    if isinstance(v, list):
        return tuple(_frozen(k) for k in v)
    if isinstance(v, dict):
        return tuple(sorted((k, _frozen(x)) for k, x in v.items()))
    return v


@dataclass(frozen=True)
class Scene:
    """Validated scene: `scene.section["key"]` or attribute access `scene.membrane.G`."""

    capsules: tuple  # of Section
    membrane: Any
    flow: Any
    time: Any
    numerics: Any
    checks: Any
    output: Any
    source: str = ""

    @property
    def capsule(self):
        return self.capsules[0]

    def to_dict(self) -> dict:
        d = {}
        caps = [c.as_dict() for c in self.capsules]
        if len(caps) == 1:
            d["capsule"] = caps[0]
        else:
            d["capsule"] = caps
        for name in ("membrane", "flow", "time", "numerics", "checks", "output"):
            d[name] = getattr(self, name).as_dict()
        return d

    def to_toml(self) -> str:
        return dumps(self.to_dict())

    def replace(self, **overrides) -> "Scene":
        """A new validated scene with dotted overrides, e.g. replace(**{"membrane.G": 0.1})."""
        d = self.to_dict()
        for k, v in overrides.items():
            _set_dotted(d, k, v)
        return from_dict(d, source=self.source)


class Section:
    def __init__(self, name, values):
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_values", dict(values))

    def __getattr__(self, k):
        try:
            return self._values[k]
        except KeyError:
            raise AttributeError(f"{self._name}.{k}") from None

    def __getitem__(self, k):
        return self._values[k]

    def __setattr__(self, k, v):
        raise dataclasses.FrozenInstanceError(f"scene sections are frozen ({self._name}.{k})")

    def as_dict(self):
        return {k: _thaw(v) for k, v in self._values.items()}

    def __repr__(self):
        return f"{self._name}({self._values})"

    def __eq__(self, other):
        return isinstance(other, Section) and self._name == other._name and self._values == other._values

    def __hash__(self):
        return hash((self._name, _frozen(self._values)))


def _check_value(section: str, key: str, spec: Key, value):
    name = f"{section}.{key}"
    kinds = spec.kind if isinstance(spec.kind, tuple) else (spec.kind,)
    ok = isinstance(value, kinds) and not (isinstance(value, bool) and bool not in kinds)
    if float in kinds and isinstance(value, int) and not isinstance(value, bool):
        ok = True
    if not ok:
        allowed = " or ".join(k.__name__ for k in kinds)
        raise SceneError(f"{name} = {value!r}: must be of type {allowed}")
    if spec.choices is not None and value not in spec.choices:
        raise SceneError(f"{name} = {value!r}: allowed values are {', '.join(map(repr, spec.choices))}")
    if spec.check is not None:
        msg = spec.check(value)
        if msg:
            raise SceneError(f"{name} = {value!r}: {msg}")
    if isinstance(value, float) and not math.isfinite(value):
        raise SceneError(f"{name} = {value!r}: must be finite")


def _section(name: str, raw: dict | None) -> Section:
    raw = {} if raw is None else raw
    if not isinstance(raw, dict):
        raise SceneError(f"[{name}] must be a table")
    schema = SCHEMA[name]
    unknown = sorted(set(raw) - set(schema))
    if unknown:
        raise SceneError(f"{name}.{unknown[0]}: unknown key; allowed keys of [{name}] are {', '.join(schema)}")
    vals = {}
    for k, spec in schema.items():
        v = raw.get(k, spec.default)
        _check_value(name, k, spec, v)
        if isinstance(v, int) and isinstance(spec.default, float) and not isinstance(v, bool):
            v = float(v)
        vals[k] = _frozen(v) if isinstance(v, list) else v
    return Section(name, vals)


def from_dict(d: dict, source: str = "") -> Scene:
    d = dict(d)
    unknown = sorted(set(d) - set(SCHEMA))
    if unknown:
        raise SceneError(f"{unknown[0]}: unknown section; allowed sections are {', '.join(SCHEMA)}")
    caps_raw = d.get("capsule", {})
    caps_list = caps_raw if isinstance(caps_raw, list) else [caps_raw]
    if not caps_list:
        raise SceneError("capsule: need at least one capsule")
    caps = tuple(_section("capsule", c) for c in caps_list)
    for i, c in enumerate(caps):
        tag = "capsule" if len(caps) == 1 else f"capsule[{i}]"
        if c.shape == "table" and not c.profile:
            raise SceneError(f'{tag}.profile: shape = "table" needs a profile ("evans-fung", a CSV path or {{r, z}})')
        if c.shape != "table" and c.profile:
            raise SceneError(f'{tag}.profile: only allowed with shape = "table"')
        if c.shape == "sphere" and c.aspect != 1.0:
            raise SceneError(f'{tag}.aspect = {c.aspect!r}: only allowed with shape = "spheroid"')
    sc = {n: _section(n, d.get(n)) for n in ("membrane", "flow", "time", "numerics", "checks", "output")}
    from . import stepper  # the integrator registry

    if sc["time"].integrator not in stepper.INTEGRATORS:
        raise SceneError(
            f"time.integrator = {sc['time'].integrator!r}: allowed values are "
            f"{', '.join(map(repr, stepper.INTEGRATORS))}")
    if sc["time"].dt == "auto" and not stepper.INTEGRATORS[sc["time"].integrator].adaptive:
        adaptive = [k for k, v in stepper.INTEGRATORS.items() if v.adaptive]
        raise SceneError(f'time.dt = "auto": needs an adaptive time.integrator ({", ".join(map(repr, adaptive))}), '
                         f"not {sc['time'].integrator!r}; or give time.dt a number")
    if sc["membrane"].forces == "energy" and sc["numerics"].membrane_refine:
        for i, c in enumerate(caps):
            if c.grid[0] % 2:
                tag = "capsule" if len(caps) == 1 else f"capsule[{i}]"
                raise SceneError(f"{tag}.grid = {list(c.grid)!r}: N must be even with numerics.membrane_refine = 1 "
                                 "(the refinement crosses the poles onto the opposite meridian); or set it to 0")
    if sc["membrane"].forces == "seed" and len(caps) > 1:
        raise SceneError('membrane.forces = "seed": one capsule only; use "energy" for several')
    return Scene(capsules=caps, source=source, **sc)


def _parse_value(text: str):
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _set_dotted(d: dict, dotted: str, value):
    parts = dotted.split(".")
    if len(parts) != 2:
        raise SceneError(f"--set {dotted}: expected section.key=value")
    sec, key = parts
    if sec not in SCHEMA:
        raise SceneError(f"{sec}: unknown section; allowed sections are {', '.join(SCHEMA)}")
    if key not in SCHEMA[sec]:
        raise SceneError(f"{sec}.{key}: unknown key; allowed keys of [{sec}] are {', '.join(SCHEMA[sec])}")
    if sec == "capsule" and isinstance(d.get("capsule"), list):
        for c in d["capsule"]:
            c[key] = value
    else:
        d.setdefault(sec, {})[key] = value


def parse_overrides(items) -> dict:
    out = {}
    for it in items or ():
        if "=" not in it:
            raise SceneError(f"--set {it}: expected section.key=value")
        k, v = it.split("=", 1)
        out[k.strip()] = _parse_value(v.strip())
    return out


def load(path: str | Path | None = None, overrides: dict | None = None, text: str | None = None) -> Scene:
    """Load and validate a scene from a TOML file (or text), applying dotted overrides."""
    if text is None:
        if path is None:
            raise SceneError("no scene given")
        p = Path(path)
        if not p.exists():
            raise SceneError(f"scene file {str(p)!r} does not exist")
        text = p.read_text()
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"scene is not valid TOML: {e}") from None
    for k, v in (overrides or {}).items():
        _set_dotted(d, k, v)
    return from_dict(d, source=str(path) if path else "")


def default() -> Scene:
    return from_dict({})


def schema_markdown() -> str:
    """The table of keys for the README."""
    rows = ["| key | default | allowed | meaning |", "| --- | --- | --- | --- |"]
    for sec, keys in SCHEMA.items():
        for k, spec in keys.items():
            allowed = ", ".join(f"`{c}`" for c in spec.choices) if spec.choices else ""
            rows.append(f"| `{sec}.{k}` | `{spec.default!r}` | {allowed} | {spec.doc} |")
    return "\n".join(rows)
