"""Scenes: a frozen, validated description of a run, loaded from TOML.

Units (seed §4): lengths in the capsule's equivalent radius a, time in 1/k (k the shear rate),
velocities in a k, tensions in mu k a. The dimensionless shear rate is G = mu k a / (E h).

Every key is listed in warpcapsule/schema.py (SCHEMA) with its default, its allowed values and a
line of documentation (the README's table is generated from it). Validation happens here, before
any work: an unknown key or a value out of range stops with one message naming the field and what
is allowed. A Scene and its sections are immutable, hashable, comparable and picklable (so a scene
can travel to a process pool or a distributed worker).
"""

from __future__ import annotations

import dataclasses
import logging
import math
try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the backport
    import tomli as tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import SceneError
from .schema import MAX_STEPS, SCHEMA, Key, MeshLevel, parse_grids, parse_meshes, schema_markdown

__all__ = ["Scene", "Section", "SceneError", "SCHEMA", "Key", "MeshLevel", "load", "from_dict", "default", "dumps",
           "parse_grids", "parse_meshes", "parse_overrides", "schema_markdown"]


def _toml_string(v: str) -> str:
    """A TOML basic string: backslash, quote and control characters escaped."""
    out = []
    for ch in v:
        if ch in ('"', "\\"):
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_key(k) -> str:
    k = str(k)
    return k if k and all(c.isascii() and (c.isalnum() or c in "_-") for c in k) else _toml_string(k)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return _toml_string(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(k) for k in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dumps(d: dict) -> str:
    """TOML text of a scene dictionary (sections of scalars and lists; capsule may be an array)."""
    out = []
    for sec, body in d.items():
        tables = body if isinstance(body, list) else [body]
        for tab in tables:
            out.append(f"[[{_toml_key(sec)}]]" if isinstance(body, list) else f"[{_toml_key(sec)}]")
            out += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in tab.items()]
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
    domain: Any
    source: str = ""

    @property
    def capsule(self):
        return self.capsules[0]

    def membrane_of(self, i: int) -> "Section":
        """Capsule i's membrane: [membrane] with the capsule's own `membrane` keys over it."""
        own = self.capsules[i].membrane
        if not own:
            return self.membrane
        return Section("membrane", {**self.membrane.as_dict(), **dict(own)})

    def membranes(self) -> list:
        return [self.membrane_of(i) for i in range(len(self.capsules))]

    def to_dict(self) -> dict:
        d = {}
        caps = [c.as_dict() for c in self.capsules]
        if len(caps) == 1:
            d["capsule"] = caps[0]
        else:
            d["capsule"] = caps
        for name in ("membrane", "flow", "domain", "time", "numerics", "checks", "output"):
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
    """One validated [section] of a scene: `section.key` or `section["key"]`; frozen."""

    def __init__(self, name, values):
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_values", dict(values))

    def __getattr__(self, k):
        if k.startswith("__") or k in ("_name", "_values"):
            # never look these up in _values: copy and pickle probe them before __init__ has run
            raise AttributeError(k)
        try:
            return self._values[k]
        except KeyError:
            raise AttributeError(f"{self._name}.{k}") from None

    def __reduce__(self):
        return (Section, (self._name, self._values))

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
        raise SceneError(f"{name} = {_show(value)}: must be of type {allowed}")
    if isinstance(value, float) and not math.isfinite(value):
        raise SceneError(f"{name} = {value!r}: must be finite")
    if spec.choices is not None and value not in spec.choices:
        raise SceneError(f"{name} = {_show(value)}: allowed values are {', '.join(map(repr, spec.choices))}")
    if spec.check is not None:
        msg = spec.check(value)
        if msg:
            raise SceneError(f"{name} = {_show(value)}: {msg}")


def _show(value, limit: int = 80) -> str:
    """repr of a value, shortened for a message."""
    r = repr(value)
    return r if len(r) <= limit else r[: limit - 5] + " ...]"


def capsule_tag(i: int, n: int) -> str:
    """How messages name capsule i of n: "capsule", or "capsule.1" when there are several."""
    return "capsule" if n == 1 else f"capsule.{i}"


def _plain(v):
    """Python scalars for numpy ones (np.float64(0.1) is a float, but writes itself as
    "np.float64(0.1)", which no TOML reader takes), in lists too."""
    if hasattr(v, "item") and hasattr(v, "dtype") and getattr(v, "ndim", 1) == 0:
        return v.item()
    if isinstance(v, (list, tuple)):
        return type(v)(_plain(x) for x in v)
    return v


def _section(name: str, raw: dict | None, label: str | None = None) -> Section:
    """A validated section; `label` names it in messages (default: its name)."""
    raw = {} if raw is None else raw
    label = label or name
    if not isinstance(raw, dict):
        raise SceneError(f"[{label}] must be a table")
    schema = SCHEMA[name]
    unknown = sorted(set(raw) - set(schema))
    if unknown:
        raise SceneError(f"{label}.{unknown[0]}: unknown key; allowed keys of [{name}] are {', '.join(schema)}")
    vals = {}
    for k, spec in schema.items():
        v = _plain(raw.get(k, spec.default))
        _check_value(label, k, spec, v)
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
    nc = len(caps_list)
    caps = tuple(_section("capsule", c, capsule_tag(i, nc)) for i, c in enumerate(caps_list))
    from .schema import CAPSULE_MEMBRANE_KEYS

    for i, c in enumerate(caps):
        tag = capsule_tag(i, nc)
        for k, v in c.membrane.items():
            if k not in CAPSULE_MEMBRANE_KEYS:
                raise SceneError(f"{tag}.membrane.{k}: not a per-capsule key; allowed are {', '.join(CAPSULE_MEMBRANE_KEYS)} "
                                 "(the others are the [membrane] section's, shared by every capsule)")
            _check_value(f"{tag}.membrane", k, SCHEMA["membrane"][k], v)
        if c.shape == "table" and not c.profile:
            raise SceneError(f'{tag}.profile: shape = "table" needs a profile ("evans-fung", a CSV path or {{r, z}})')
        if c.shape != "table" and c.profile:
            raise SceneError(f'{tag}.profile: only allowed with shape = "table"')
        if c.shape == "sphere" and c.aspect != 1.0:
            raise SceneError(f'{tag}.aspect = {c.aspect!r}: only allowed with shape = "spheroid"')
    sc = {n: _section(n, d.get(n)) for n in ("membrane", "flow", "domain", "time", "numerics", "checks", "output")}
    _check_domain(sc, nc)
    _check_viscosity_ratio(sc, caps)
    from . import stepper  # the integrator registry

    if sc["time"].integrator not in stepper.INTEGRATORS:
        raise SceneError(
            f"time.integrator = {sc['time'].integrator!r}: allowed values are "
            f"{', '.join(map(repr, stepper.INTEGRATORS))}")
    if sc["time"].dt == "auto" and not stepper.INTEGRATORS[sc["time"].integrator].adaptive:
        adaptive = [k for k, v in stepper.INTEGRATORS.items() if v.adaptive]
        raise SceneError(f'time.dt = "auto": needs an adaptive time.integrator ({", ".join(map(repr, adaptive))}), '
                         f"not {sc['time'].integrator!r}; or give time.dt a number")
    from .mesh import MESHES

    if sc["numerics"].smoothing:
        for i, c in enumerate(caps):
            if not MESHES.get(c.mesh).grid_lines:
                raise SceneError(f"numerics.smoothing = true: the five-point smoothing runs along xi-lines; "
                                 f"{capsule_tag(i, nc)}.mesh = {c.mesh!r} has none")
    t = sc["time"]
    if t.dt != "auto" and t.t_end / t.dt > MAX_STEPS:
        raise SceneError(f"time.dt = {t.dt!r}: t_end / dt = {t.t_end / t.dt:.3g} steps; at most {MAX_STEPS:g} "
                         '(a larger time.dt, or "auto")')
    from .components import FORCES

    err = FORCES.get(sc["membrane"].forces).check_scene(caps, sc)
    if err:
        raise SceneError(err)
    scene = Scene(capsules=caps, source=source, **sc)
    if t.dt != "auto" and t.check_dt:
        lim = stepper.scene_dt_limit(scene)
        if t.dt > lim:
            mesh = ", ".join(f"{MESHES.get(c.mesh).label(c)}" for c in caps)
            mb = sc["membrane"]
            bend = (f", bending {mb.bending:g} stepped explicitly: numerics.bending_step = \"stabilized\" lifts "
                    "the bending limit" if mb.bending > 0 and sc["numerics"].bending_step == "explicit" else "")
            raise SceneError(f"time.dt = {t.dt!r}: above the explicit stability estimate {lim:.3g} of this scene "
                             f"({mesh}, G = {mb.G:g}, {mb.law}, {t.integrator}{bend}; steps above it "
                             f'grow grid-scale modes); use time.dt <= {lim:.3g}, dt = "auto", or time.check_dt = false')
    return scene


def _check_viscosity_ratio(sc: dict, caps):
    lam = sc["flow"].viscosity_ratio
    if lam == 1.0:
        return
    why = None
    if sc["membrane"].forces != "energy":
        why = f'membrane.forces = {sc["membrane"].forces!r} (the double layer is built on the energy scheme\'s nodes)'
    if lam < 0.05 and any(c.mesh == "latlong" for c in caps):
        logging.getLogger("warpcapsule").warning(
            "flow.viscosity_ratio = %g with a latlong capsule: below about 0.05 its pole rings fold under compression "
            "at any time step (latlong 24x12 at 0.01, docs/method.md); capsule.mesh = \"geodesic\" runs it", lam)
    if why:
        raise SceneError(f"flow.viscosity_ratio = {lam!r}: lambda != 1 runs with the energy forces; this scene has "
                         f"{why}")
    if sc["numerics"].gmres_solver == "warp" and (len(caps) > 1 or sc["domain"].type == "periodic"):
        raise SceneError('numerics.gmres_solver = "warp": the device solve covers one capsule in unbounded fluid; '
                         f'this scene has {len(caps)} capsule(s) in a {sc["domain"].type} domain; use "scipy" or "auto"')


def _check_domain(sc: dict, n_capsules: int):
    dom, num = sc["domain"], sc["numerics"]
    if dom.type != "periodic":
        if num.far_field == "ewald":
            raise SceneError('numerics.far_field = "ewald": the periodic sum; only with domain.type = "periodic"')
        return
    if num.far_field not in ("auto", "ewald"):
        raise SceneError(f'numerics.far_field = {num.far_field!r}: domain.type = "periodic" sums the single layer by '
                         'Ewald\'s method; use "auto" (or "ewald")')
    if sc["membrane"].forces != "energy":
        raise SceneError('domain.type = "periodic": needs membrane.forces = "energy" (the Ewald far field sums the '
                         "energy scheme's point sources)")


def _parse_value(text: str):
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


PER_CAPSULE_ONLY = ("center",)  # capsule keys that cannot be one value for several capsules


def _set_dotted(d: dict, dotted: str, value):
    """Apply one override: section.key, or capsule.<i>.key for capsule i of several."""
    parts = dotted.split(".")
    if len(parts) in (3, 4) and parts[0] == "capsule" and parts[-2] == "membrane":
        _set_capsule_membrane(d, dotted, parts, value)
        return
    if any(not p for p in parts) or len(parts) not in (2, 3):
        raise SceneError(f"--set {dotted}: expected section.key=value (or capsule.<i>.key=value)")
    sec, key = parts[0], parts[-1]
    if sec not in SCHEMA:
        raise SceneError(f"--set {dotted}: unknown section {sec!r}; allowed sections are {', '.join(SCHEMA)}")
    if key not in SCHEMA[sec]:
        raise SceneError(f"--set {dotted}: unknown key {key!r}; allowed keys of [{sec}] are {', '.join(SCHEMA[sec])}")
    caps = d.get("capsule")
    if len(parts) == 3:
        n = len(caps) if isinstance(caps, list) else 1
        if sec != "capsule" or not parts[1].isdigit() or int(parts[1]) >= n:
            raise SceneError(f"--set {dotted}: capsule.<i>.key needs a capsule index 0..{n - 1}")
        if isinstance(caps, list):
            caps[int(parts[1])][key] = value
        else:
            d.setdefault("capsule", {})[key] = value
    elif sec == "capsule" and isinstance(caps, list):
        if key in PER_CAPSULE_ONLY and len(caps) > 1:
            raise SceneError(f"--set {dotted}: the scene has {len(caps)} capsules; set each one's, e.g. "
                             f"capsule.1.{key}=...")
        for c in caps:
            c[key] = value
    else:
        d.setdefault(sec, {})[key] = value


def _set_capsule_membrane(d: dict, dotted: str, parts: list, value):
    """capsule.membrane.key (every capsule) or capsule.<i>.membrane.key (capsule i)."""
    from .schema import CAPSULE_MEMBRANE_KEYS

    key = parts[-1]
    if key not in CAPSULE_MEMBRANE_KEYS:
        raise SceneError(f"--set {dotted}: {key!r} is not a per-capsule membrane key; allowed are "
                         f"{', '.join(CAPSULE_MEMBRANE_KEYS)}")
    caps = d.get("capsule")
    caps = caps if isinstance(caps, list) else [d.setdefault("capsule", {})]
    if len(parts) == 4:
        if not parts[1].isdigit() or int(parts[1]) >= len(caps):
            raise SceneError(f"--set {dotted}: capsule.<i>.membrane.key needs a capsule index 0..{len(caps) - 1}")
        caps = [caps[int(parts[1])]]
    for c in caps:
        c["membrane"] = {**dict(c.get("membrane", {})), key: value}


def parse_overrides(items) -> dict:
    out = {}
    for it in items or ():
        if "=" not in it:
            raise SceneError(f"--set {it}: expected section.key=value")
        k, v = it.split("=", 1)
        out[k.strip()] = _parse_value(v.strip())
    return out


def read_text(path) -> str:
    """The text of a scene file, or a SceneError saying why it cannot be one."""
    p = Path(path)
    if not p.exists():
        raise SceneError(f"scene file {str(p)!r} does not exist")
    if p.is_dir():
        raise SceneError(f"scene file {str(p)!r} is a directory; give a TOML file")
    try:
        return p.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise SceneError(f"scene file {str(p)!r} is not UTF-8 text (byte {e.start}); give a TOML file") from None
    except OSError as e:
        raise SceneError(f"scene file {str(p)!r} cannot be read: {e.strerror or e}") from None


def load(path: str | Path | None = None, overrides: dict | None = None, text: str | None = None) -> Scene:
    """Load and validate a scene from a TOML file (or text), applying dotted overrides."""
    if text is None:
        if path is None:
            raise SceneError("no scene given")
        text = read_text(path)
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"scene is not valid TOML: {e}") from None
    for k, v in (overrides or {}).items():
        _set_dotted(d, k, v)
    return from_dict(d, source=str(path) if path else "")


def default() -> Scene:
    return from_dict({})
