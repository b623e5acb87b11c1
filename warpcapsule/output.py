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
import tomllib
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from .layout import FORMAT_VERSION, describe

FRAME_GROUPS = ("diagnostics", "frames", "checkpoint")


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
    def create(cls, path, model, meta: dict | None = None) -> "H5Writer":
        from . import __version__
        import warp

        f = h5py.File(Path(path), "w")
        a = f.attrs
        a["format_version"] = FORMAT_VERSION
        a["scene"] = model.scene.to_toml()
        a["warpcapsule_version"] = __version__
        a["warp_version"] = warp.config.version
        a["device"] = str(model.device)
        a["precision"] = model.precision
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
            ds = group.create_dataset(name, shape=(0,) + value.shape, maxshape=(None,) + value.shape,
                                      dtype=value.dtype, chunks=chunks)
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
        self._static(g, "capsule_node_start", mesh.capsule_node_start)
        self._static(g, "capsule_tri_start", mesh.capsule_tri_start)
        self._static(g, "grid", np.array([[gr.N, gr.M] for gr in mesh.grids]))
        for c, mer in enumerate(mesh.meridians):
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

    def set(self, **attrs):
        for k, v in attrs.items():
            self.f.attrs[k] = v
        self.f.flush()

    def close(self, status: str, reason: str = "", **attrs):
        if self.f.id.valid:
            if self._dt:  # steps after the last frame (a stop between frames)
                self._write_dts()
            self.set(status=status, reason=reason, **attrs)
            self.f.close()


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


def read_run(path) -> Run:
    path = Path(path)
    with h5py.File(path, "r") as f:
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
