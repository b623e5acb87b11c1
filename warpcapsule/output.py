"""HDF5 output (h5py) in the layout of warpcapsule/layout.py, flushed after every frame, and a reader.

    w = H5Writer.create(path, model, meta)          a new run file
    w = H5Writer.reopen(path, model)                 an existing one, cut back to its last complete
                                                     checkpoint, to append to (resume)
    w.write_frame(t, step, diag, arrays, state)      diagnostics, frame arrays and the checkpoint of
                                                     one frame, then complete_frames and a flush
    w.add_dt(h)                                      an accepted step (written with the next frame)
    w.close(status, reason, **attrs)
    run = read_run(path)                             what a finished (or killed) run holds

A frame is complete once `complete_frames` counts it: everything of a frame is written first, the
count last, so a run killed at any point leaves every earlier frame readable and resumable. Every
dataset carries `units` and `description` attributes and dimension scales (h5py, xarray).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import shutil
try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the backport
    import tomli as tomllib
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from .errors import SceneError
from . import xdmf
from .layout import FORMAT_VERSION, describe

FRAME_GROUPS = ("diagnostics", "frames", "checkpoint")


def is_locked(path) -> bool:
    """Whether another process holds the HDF5 writer's lock on `path` (HDF5 takes an exclusive flock
    while a file is open for writing; POSIX only, elsewhere False)."""
    try:
        import fcntl
    except ImportError:
        return False
    try:
        with open(path, "rb") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:
                return True
            fcntl.flock(fh, fcntl.LOCK_UN)
    except OSError:
        return False
    return False


def check_output_path(path, overwrite: bool = False, protect=(), option: str = "-o", need_bytes: int = 0) -> Path:
    """An output file name that is safe to write, or a SceneError naming `option` and why not, before
    any work: not empty, not a folder, in an existing writable folder, a name the file system takes,
    room for about need_bytes; an existing file only with overwrite, never one of `protect` (the
    scene file) and never a run another process is writing."""
    text = "" if path is None else str(path)
    name = f"{option} {text!r}"
    if not text.strip():
        raise SceneError(f"{name}: empty; give a file name such as out.h5")
    p = Path(text)
    if text.endswith(("/", "\\")):
        raise SceneError(f"{name}: is a folder; give a file name, e.g. {str(p / 'out.h5')!r}")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise SceneError(f"{name[:80]}: the folder {str(parent)[:80]!r} does not exist")
    if not parent.is_dir():
        raise SceneError(f"{name}: {str(parent)!r} is not a folder")
    try:
        name_max = os.pathconf(parent, "PC_NAME_MAX")
    except (OSError, ValueError, AttributeError):
        name_max = 255
    if len(p.name.encode()) > name_max:
        raise SceneError(f"{name[:60]}...: the file name is {len(p.name.encode())} bytes; this file system "
                         f"takes at most {name_max}")
    if p.is_dir():
        raise SceneError(f"{name}: is a folder; give a file name, e.g. {str(p / 'out.h5')!r}")
    if p.exists() or p.is_symlink():
        for q in protect:
            if q is not None and Path(q).exists() and p.exists() and os.path.samefile(p, q):
                raise SceneError(f"{name}: is the scene file itself; give another output name")
        if not overwrite:
            raise SceneError(f"{name}: exists; give another name, or --overwrite to replace it")
        if not p.is_file():
            raise SceneError(f"{name}: exists and is not a regular file")
        if is_locked(p):
            raise SceneError(f"{name}: is open for writing by another run; give another name")
        if not os.access(p, os.W_OK):
            raise SceneError(f"{name}: exists and is read-only")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise SceneError(f"{name}: the folder {str(parent)!r} is not writable")
    free = shutil.disk_usage(parent).free
    if free < max(need_bytes, 1 << 20):
        raise SceneError(f"{name}: the file needs about {max(need_bytes, 1 << 20) / 1e6:.3g} MB and the device "
                         f"holding {str(parent)!r} has {free / 1e6:.3g} MB free")
    return p


def estimate_bytes(scene, n_nodes: int) -> int:
    """About how large a run's file will grow: frames x (positions, velocity, fields) (an upper bound
    for dt = "auto", whose steps are at most 0.9 times the explicit limit but usually near it)."""
    from . import stepper

    t, o = scene.time, scene.output
    if o.interval > 0:
        frames = t.t_end / o.interval + 2
    else:
        dt = float(t.dt) if t.dt != "auto" else 0.9 * stepper.scene_dt_limit(scene)
        frames = t.t_end / max(dt, 1e-300) / o.every + 2
    per_node = 8 * 3 * (2 + (1 if o.frames else 0) + (3 if o.fields else 0))
    return int(min(frames, 1e15) * (per_node * n_nodes + 4096))


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat()


class H5Writer:
    """Appends frames to a run file; every frame is flushed to disk. Use `create` or `reopen`."""

    def __init__(self, f: h5py.File, model):
        self.f = f
        self.model = model
        self.n = int(f.attrs.get("complete_frames", 0))
        self._dt: list = []
        self._steps = len(f["diagnostics/dt"]) if "dt" in f["diagnostics"] else 0

    # -- opening ---------------------------------------------------------------------------------
    @classmethod
    def create(cls, path, model, meta: dict | None = None, overwrite: bool = False) -> "H5Writer":
        """A new run file; an existing one only with overwrite (checked: check_output_path)."""
        from . import __version__
        import warp

        p = Path(path)
        if p.exists() and not overwrite:
            raise SceneError(f"-o {str(p)!r}: exists; give another name, or --overwrite to replace it")
        if p.exists() and is_locked(p):
            raise SceneError(f"-o {str(p)!r}: is open for writing by another run; give another name")
        try:
            f = h5py.File(p, "w" if overwrite else "x")
        except FileExistsError:
            raise SceneError(f"-o {str(p)!r}: exists (another run created it); give another name") from None
        xdmf.remove_stale(p)  # an old run's sidecar would point at frames this file lacks
        a = f.attrs
        a["format_version"] = FORMAT_VERSION
        a["scene"] = model.scene.to_toml()
        a["warpcapsule_version"] = __version__
        a["warp_version"] = warp.config.version
        a["device"] = str(model.device)
        a["precision"] = model.precision
        a["trace_resample"] = int(model.mesh.trace_resample)  # geodesic trace points per meridian (resume keeps it)
        a["created"] = _now()
        a["status"] = "running"
        a["reason"] = ""
        a["complete_frames"] = 0
        a["resumes"] = "[]"
        for k, v in (meta or {}).items():
            a[k] = v
        for g in FRAME_GROUPS + ("mesh", "dims"):
            f.create_group(g)
        w = cls(f, model)
        w._write_mesh()
        f.flush()
        return w

    @classmethod
    def reopen(cls, path, model, t_end: float | None = None) -> "H5Writer":
        """Open a run file to append to: every frame group cut back to the last complete frame, the
        steps to that frame's checkpoint, a resume recorded; status back to running."""
        from . import __version__

        f = h5py.File(Path(path), "r+")
        n = int(f.attrs["complete_frames"])
        ck = f["checkpoint"]
        step = int(ck["step"][n - 1])
        for g in FRAME_GROUPS:
            for ds in f[g].values():
                if ds.dims[0].label == "frame" and ds.shape[0] > n:
                    ds.resize(n, axis=0)
        for name in ("dt", "dt_step"):
            if name in f["diagnostics"]:
                f["diagnostics"][name].resize(step, axis=0)
        rec = json.loads(f.attrs.get("resumes", "[]"))
        rec.append({"when": _now(), "from_t": float(ck["t"][n - 1]), "from_step": step,
                    "status_before": str(f.attrs.get("status", "")),
                    "t_end": float(t_end if t_end is not None else model.scene.time.t_end),
                    "warpcapsule_version": __version__})
        f.attrs["resumes"] = json.dumps(rec)
        f.attrs["scene"] = model.scene.to_toml()
        f.attrs["status"] = "running"
        f.attrs["reason"] = ""
        f.flush()
        return cls(f, model)

    # -- datasets, with units, descriptions and dimension scales ----------------------------------
    def _scale(self, group, dim: str, size: int | None):
        f = self.f
        if dim == "frame":
            return group["t"]
        if dim == "step":
            return f["diagnostics/dt_step"]
        if dim in ("node", "capsule", "component"):
            return f["mesh"][dim]
        if dim not in f["dims"]:
            ds = f["dims"].create_dataset(dim, data=np.arange(size))
            ds.attrs["units"] = "1"
            ds.attrs["description"] = f"index along {dim} (dimension scale)"
            ds.make_scale(dim)
        return f["dims"][dim]

    def _describe(self, ds, group, name):
        units, desc, dims, _ = describe(group.name.strip("/"), name)
        ds.attrs["units"] = units
        ds.attrs["description"] = desc
        if len(dims) != ds.ndim:
            raise ValueError(f"/{group.name.strip('/')}/{name}: {ds.ndim} dimensions, the layout names {dims}")
        is_scale = name == "t" or name == "dt_step" or (group.name == "/mesh" and name in ("node", "capsule",
                                                                                        "component"))
        if is_scale:
            ds.make_scale(dims[0])
        for i, d in enumerate(dims):
            ds.dims[i].label = d
            if not (is_scale and i == 0):
                ds.dims[i].attach_scale(self._scale(group, d, ds.shape[i]))

    def _static(self, group, name, data):
        ds = group.create_dataset(name, data=data)
        self._describe(ds, group, name)

    def _append(self, group, name, value):
        value = np.asarray(value)
        if name not in group:
            chunks = (1,) + value.shape if value.size > 64 else (256,) + value.shape
            # a frame dataset new to a resumed file (written by an older version): the frames before have
            # no value, NaN (0 for integers), so every row still belongs to the frame of the same row of t
            before = 0
            if name != "t" and group.name in ("/diagnostics", "/frames") and "t" in group \
                    and describe(group.name.strip("/"), name)[2][0] == "frame":
                before = group["t"].shape[0] - 1
            fill = np.nan if value.dtype.kind in "fc" else 0
            ds = group.create_dataset(name, shape=(before,) + value.shape, maxshape=(None,) + value.shape,
                                      dtype=value.dtype, chunks=chunks, fillvalue=fill)
            self._describe(ds, group, name)
        ds = group[name]
        k = ds.shape[0]
        ds.resize(k + 1, axis=0)
        ds[k] = value

    def _write_mesh(self):
        mesh = self.model.mesh
        g = self.f["mesh"]
        self._static(g, "node", np.arange(mesh.n_nodes))
        self._static(g, "capsule", np.arange(mesh.n_capsules))
        self._static(g, "component", np.array([b"x", b"y", b"z"]))
        self._static(g, "X", mesh.X)
        self._static(g, "triangles", mesh.triangles)
        self._static(g, "tri_weight", mesh.tri_weight)
        self._static(g, "cells", mesh.cells)
        self._static(g, "elements", mesh.elements)
        self._static(g, "node_capsule", np.repeat(np.arange(mesh.n_capsules), np.diff(mesh.capsule_node_start)))
        self._static(g, "capsule_node_start", mesh.capsule_node_start)
        self._static(g, "capsule_tri_start", mesh.capsule_tri_start)
        self._static(g, "family", np.array([gr.family.encode() for gr in mesh.grids]))
        self._static(g, "grid", np.array([[gr.N, gr.M] for gr in mesh.grids]))
        self._static(g, "subdivisions", np.array([gr.subdivisions for gr in mesh.grids]))
        for c, mer in enumerate(mesh.meridians):
            if mer.size:
                self._static(g, f"meridians_{c}", mer)

    # -- frames ------------------------------------------------------------------------------------
    def add_dt(self, h: float):
        self._dt.append(h)

    def _write_dts(self):
        d = self.f["diagnostics"]
        for h in self._dt:
            self._steps += 1
            self._append(d, "dt_step", self._steps)
            self._append(d, "dt", h)
        self._dt = []

    def write_frame(self, t: float, step: int, diag: dict, arrays: dict, state, x: np.ndarray, u: np.ndarray):
        """One frame: /diagnostics (t, step, strain, then the per-capsule scalars), /frames (t, the
        arrays), /checkpoint (the State; x shared with /frames/x when frames are written), the
        accepted steps since the last frame, then complete_frames += 1 and a flush."""
        f = self.f
        d, fr, ck = f["diagnostics"], f["frames"], f["checkpoint"]
        self._append(d, "t", t)
        self._append(d, "step", step)
        self._append(d, "strain", state.strain)
        for k, v in diag.items():
            self._append(d, k, v)
        self._append(fr, "t", t)
        for k, v in arrays.items():
            self._append(fr, k, v)
        for k, v in state.scalars().items():
            self._append(ck, k, v)
        if "x" in fr:
            if "x" not in ck:
                ck["x"] = fr["x"]  # a hard link: the frames' positions are the checkpoint's
        else:
            self._append(ck, "x", x)
        self._append(ck, "u", u)
        self._write_dts()
        self.n += 1
        f.attrs["complete_frames"] = self.n
        f.flush()
        if xdmf.due(self.n):
            self._sidecar()

    def _sidecar(self):
        """The XDMF sidecar (warpcapsule.xdmf) when output.xdmf; a failure to write it (a full device)
        costs the viewer file only, never the run: `warpcapsule export` rebuilds it."""
        if not self.model.scene.output.xdmf or not self.f.id.valid:
            return
        try:
            xdmf.write(self.f)
        except OSError:
            pass

    def set(self, **attrs):
        for k, v in attrs.items():
            self.f.attrs[k] = v
        self.f.flush()

    def close(self, status: str, reason: str = "", **attrs):
        """Final status and attributes. A file that cannot take them (a full device) keeps its last
        flushed frame and says "running"; the error goes to the caller's reason, not over it."""
        if self.f.id.valid:
            try:
                if self._dt:  # steps after the last frame (a stop between frames)
                    self._write_dts()
                self.set(status=status, reason=reason, **attrs)
                self._sidecar()
            finally:
                try:
                    self.f.close()
                except OSError:
                    pass


@dataclass
class Run:
    """What `read_run` gives: arrays squeezed to 1-D for a single capsule; complete frames only."""

    path: Path
    attrs: dict
    diagnostics: dict
    t: np.ndarray
    frames_t: np.ndarray
    mesh: dict
    n_frames: int

    @property
    def scene(self):
        from . import scene as sc

        return sc.from_dict(tomllib.loads(self.attrs["scene"]))

    def __getattr__(self, name):
        d = self.__dict__.get("diagnostics", {})
        if name in d:
            return d[name]
        raise AttributeError(name)

    def frame(self, name: str, k: int | slice = slice(None)):
        """Frame array `name` at frame k (negative from the end) or a slice of the complete frames."""
        with h5py.File(self.path, "r") as f:
            ds = f["frames"][name]
            if isinstance(k, (int, np.integer)):
                i = int(k) + (self.n_frames if k < 0 else 0)
                if not 0 <= i < self.n_frames:
                    raise IndexError(f"frame {k}: the run has {self.n_frames} complete frames")
                return ds[i]
            return ds[: self.n_frames][k]

    def frame_names(self):
        with h5py.File(self.path, "r") as f:
            return [k for k in f["frames"].keys()]

    @property
    def status(self):
        return self.attrs.get("status", "")

    @property
    def resumes(self) -> list:
        return json.loads(self.attrs.get("resumes", "[]"))


def open_run(path) -> h5py.File:
    """A run file opened for reading, or a SceneError saying why it is not one."""
    path = Path(path)
    if not path.exists():
        raise SceneError(f"{str(path)!r}: no such file")
    if path.is_dir():
        raise SceneError(f"{str(path)!r}: is a folder, not a run file (OUT.h5)")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        why = "is open for writing by a run" if is_locked(path) else f"is not a readable HDF5 file ({e})"
        raise SceneError(f"{str(path)!r}: {why}") from None
    missing = [g for g in ("diagnostics", "frames", "mesh") if g not in f] + (["scene"] if "scene" not in f.attrs else [])
    if missing:
        f.close()
        raise SceneError(f"{str(path)!r}: not a warpcapsule run file (no {', '.join(missing)})")
    return f


def read_run(path) -> Run:
    path = Path(path)
    with open_run(path) as f:
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        n = int(attrs.get("complete_frames", len(f["diagnostics"]["t"]) if "t" in f["diagnostics"] else 0))
        diag = {}
        for k, ds in f["diagnostics"].items():
            a = ds[...] if ds.dims[0].label != "frame" else ds[:n]
            if a.ndim == 2 and a.shape[1] == 1:
                a = a[:, 0]
            diag[k] = a
        t = diag.get("t", np.zeros(0))
        ft = f["frames"]["t"][:n] if "t" in f["frames"] else np.zeros(0)
        mesh = {k: ds[...] for k, ds in f["mesh"].items()}
    return Run(path=path, attrs=attrs, diagnostics=diag, t=t, frames_t=ft, mesh=mesh, n_frames=n)
