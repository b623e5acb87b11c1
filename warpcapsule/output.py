"""HDF5 output (h5py), flushed after every frame, and a small reader.

Layout of OUT.h5:
  /diagnostics/t, /diagnostics/step      (frames,)
  /diagnostics/<name>                    (frames, n_capsules): D_xy, theta, volume, area, umax, L, B
  /diagnostics/dt                        (steps,) every accepted time step (the dt history)
  /frames/t                              (frames,)
  /frames/x                              (frames, n_nodes, 3)  if output.frames
  /frames/<field>                        membrane fields, stresslet ... if the scene asks for them
  /mesh/X, /mesh/triangles, /mesh/elements, /mesh/tri_weight, /mesh/capsule_node_start, ...
  attributes: scene (TOML text), warpcapsule_version, warp_version, device, precision, created,
              wall_time, steps, status ("running", "completed", "stopped"), reason, stop_step, stop_time
A run that stops keeps every frame written before the stop; status and reason say why.
"""

from __future__ import annotations

import datetime as _dt
import tomllib
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np


class H5Writer:
    """Appends frames to an HDF5 file; every frame is flushed to disk."""

    def __init__(self, path, model, meta: dict | None = None):
        self.path = Path(path)
        self.model = model
        self.f = h5py.File(self.path, "w")
        f = self.f
        mesh = model.mesh
        from . import __version__
        import warp

        f.attrs["scene"] = model.scene.to_toml()
        f.attrs["warpcapsule_version"] = __version__
        f.attrs["warp_version"] = warp.config.version
        f.attrs["device"] = str(model.device)
        f.attrs["precision"] = model.precision
        f.attrs["created"] = _dt.datetime.now(_dt.timezone.utc).isoformat()
        f.attrs["status"] = "running"
        f.attrs["reason"] = ""
        for k, v in (meta or {}).items():
            f.attrs[k] = v
        g = f.create_group("mesh")
        g["X"] = mesh.X
        g["triangles"] = mesh.triangles
        g["elements"] = mesh.elements
        g["tri_weight"] = mesh.tri_weight
        g["capsule_node_start"] = mesh.capsule_node_start
        g["capsule_tri_start"] = mesh.capsule_tri_start
        g["grid"] = np.array([[gr.N, gr.M] for gr in mesh.grids])
        for c, mer in enumerate(mesh.meridians):
            g[f"meridians_{c}"] = mer
        self.diag = f.create_group("diagnostics")
        self.frames = f.create_group("frames")
        self.n = 0
        self.n_dt = 0
        f.flush()

    def _append(self, group, name, value):
        value = np.asarray(value)
        if name not in group:
            chunks = (1,) + value.shape if value.size > 64 else (256,) + value.shape
            group.create_dataset(name, shape=(0,) + value.shape, maxshape=(None,) + value.shape,
                                 dtype=value.dtype if value.dtype != np.float32 else np.float32, chunks=chunks)
        ds = group[name]
        k = ds.shape[0]
        ds.resize(k + 1, axis=0)
        ds[k] = value

    def write_frame(self, t: float, step: int, diag: dict, arrays: dict):
        for k, v in diag.items():
            if k == "centroid":
                self._append(self.diag, "centroid", v)
            else:
                self._append(self.diag, k, v)
        self._append(self.diag, "t", t)
        self._append(self.diag, "step", step)
        self._append(self.frames, "t", t)
        for k, v in arrays.items():
            self._append(self.frames, k, v)
        self.n += 1
        self.f.flush()

    def write_dt(self, dts):
        for d in dts:
            self._append(self.diag, "dt", d)
        self.f.flush()

    def set(self, **attrs):
        for k, v in attrs.items():
            self.f.attrs[k] = v
        self.f.flush()

    def close(self, status: str, reason: str = "", **attrs):
        if self.f.id.valid:
            self.set(status=status, reason=reason, **attrs)
            self.f.close()


@dataclass
class Run:
    """What `read_run` gives: arrays squeezed to 1-D for a single capsule."""

    path: Path
    attrs: dict
    diagnostics: dict
    t: np.ndarray
    frames_t: np.ndarray
    mesh: dict
    _file: object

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
        with h5py.File(self.path, "r") as f:
            return f["frames"][name][k]

    def frame_names(self):
        with h5py.File(self.path, "r") as f:
            return list(f["frames"].keys())

    @property
    def status(self):
        return self.attrs.get("status", "")


def read_run(path) -> Run:
    path = Path(path)
    with h5py.File(path, "r") as f:
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        diag = {}
        for k, ds in f["diagnostics"].items():
            a = ds[...]
            if a.ndim == 2 and a.shape[1] == 1:
                a = a[:, 0]
            diag[k] = a
        t = diag.get("t", np.zeros(0))
        ft = f["frames"]["t"][...] if "t" in f["frames"] else np.zeros(0)
        mesh = {k: ds[...] for k, ds in f["mesh"].items()}
    return Run(path=path, attrs=attrs, diagnostics=diag, t=t, frames_t=ft, mesh=mesh, _file=None)
