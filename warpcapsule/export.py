"""`warpcapsule export OUT.h5 [--format vtu|xdmf] [--out DIR]`: a run's moving surfaces for ParaView or
VisIt, through meshio (the optional extra `viz`).

  vtu   one VTK unstructured-grid file per frame (the deformed surfaces, /mesh/cells: each surface
        covered once) with every per-node frame field as point data (T_max, T_min, T_max_dir,
        stretch, thickness, curvature, ... as the run wrote them), and a ParaView collection
        (OUT.pvd) that gives each file its time kt: open the .pvd.
  xdmf  one XDMF/HDF5 time series on the unstressed surface, the motion as the point field
        `displacement` (x - X; ParaView: Warp By Vector) beside the same fields: meshio's time-series
        writer keeps one geometry for all steps.

Needs the node positions of every frame (output.frames = true, the default); a run without them is
refused with that advice. Point data also carries `capsule` (each node's capsule index).
"""

from __future__ import annotations

import os
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .errors import SceneError
from .output import open_run
from .xdmf import is_node_field

FORMATS = ("vtu", "xdmf")


def _meshio():
    try:
        import meshio
    except ImportError:
        raise SceneError('warpcapsule export needs meshio: pip install "warpcapsule[viz]" (or pip install meshio)') from None
    return meshio


def read_surfaces(path):
    """(t (frames,), x (frames, n, 3), X (n, 3), cells (c, 3), fields {name: (frames, n[, k])}, capsule (n,))."""
    with open_run(path) as f:
        n_frames = int(f.attrs.get("complete_frames", len(f["frames"]["t"]) if "t" in f["frames"] else 0))
        if "x" not in f["frames"]:
            raise SceneError(f"{path}: the run wrote no node positions per frame; run it with output.frames = true")
        t = f["frames"]["t"][:n_frames]
        x = f["frames"]["x"][:n_frames]
        mesh = f["mesh"]
        X, cells = mesh["X"][...], mesh["cells"][...]
        start = mesh["capsule_node_start"][...]
        fields = {}
        for name, ds in f["frames"].items():
            if name != "x" and is_node_field(ds, X.shape[0]):
                fields[name] = ds[:n_frames]
    capsule = np.repeat(np.arange(len(start) - 1), np.diff(start))
    return t, x, X, cells.astype(np.int64), fields, capsule


def export(path, fmt: str = "vtu", out=None) -> list:
    """Write the run's surfaces in `fmt` under `out` (default: beside the run, <stem>_<fmt>/); returns
    the files written."""
    if fmt not in FORMATS:
        raise SceneError(f"--format {fmt!r}: allowed values are {', '.join(FORMATS)}")
    meshio = _meshio()
    path = Path(path)
    t, x, X, cells, fields, capsule = read_surfaces(path)
    out = Path(out) if out else path.with_name(f"{path.stem}_{fmt}")
    if out.exists() and not out.is_dir():
        raise SceneError(f"--out {str(out)!r}: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    written = []

    def point_data(k):
        d = {name: np.asarray(v[k], np.float64) for name, v in fields.items()}
        d["capsule"] = capsule.astype(np.int32)
        return d

    if fmt == "vtu":
        entries = []
        for k in range(len(t)):
            p = out / f"{path.stem}_{k:05d}.vtu"
            meshio.write(p, meshio.Mesh(np.asarray(x[k], np.float64), [("triangle", cells)], point_data=point_data(k)))
            written.append(p)
            entries.append(f'    <DataSet timestep={quoteattr(repr(float(t[k])))} part="0" file={quoteattr(p.name)}/>')
        pvd = out / f"{path.stem}.pvd"
        pvd.write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
                       + "\n".join(entries) + "\n  </Collection>\n</VTKFile>\n")
        written.append(pvd)
    else:
        p = out.resolve() / f"{path.stem}.xdmf"
        # meshio's time-series writer puts its HDF5 file in the working folder under the xdmf's bare
        # name (what the xdmf refers to): write from the output folder so that the pair stays together
        cwd = os.getcwd()
        os.chdir(p.parent)
        try:
            with meshio.xdmf.TimeSeriesWriter(p.name) as w:
                w.write_points_cells(np.asarray(X, np.float64), [("triangle", cells)])
                for k in range(len(t)):
                    d = point_data(k)
                    d["displacement"] = np.asarray(x[k] - X, np.float64)
                    w.write_data(float(t[k]), point_data=d)
        finally:
            os.chdir(cwd)
        written += [p, p.with_suffix(".h5")]
    return written
