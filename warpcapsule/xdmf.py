"""The XDMF sidecar of a run: `RUN.xdmf` beside `RUN.h5`, which ParaView and VisIt open as a time series
of the moving surface(s) ("Xdmf3ReaderT" in ParaView), reading the run file itself: nothing is copied.

Each frame k is one grid of a temporal collection: the triangles /mesh/cells (every surface covered
once), the positions /frames/x[k] (a hyperslab of the run's dataset), and as point data every per-node
frame field the run wrote (T_max, T_min, T_max_dir, stretch split into stretch_1, stretch_2,
thickness, ...), the node velocity /checkpoint/u[k] as `velocity`, and each node's capsule index.

The run writes it while frames arrive (every frame up to 64, then every 16th) and at its end, whatever
the outcome; `warpcapsule export --format xdmf` writes a standalone copy through meshio. A run without
node positions per frame (output.frames = false) or with output.xdmf = false writes none. The writer
reads only dataset shapes, so a rewrite costs a few milliseconds even for long runs.

Hand-written rather than through meshio: meshio's XDMF writer copies the data into its own HDF5 file
and keeps one geometry for all steps, while a sidecar must point into the run's own datasets.
"""

from __future__ import annotations

import os
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import h5py

MARK = "<!-- warpcapsule sidecar -->"


def sidecar_path(h5path) -> Path:
    return Path(h5path).with_suffix(".xdmf")


def due(n_frames: int) -> bool:
    """Rewrite the sidecar after frame n_frames (1-based)?"""
    return n_frames <= 64 or n_frames % 16 == 0


def _hdf(name: str, ds) -> str:
    number = {"i": "Int", "u": "UInt"}.get(ds.dtype.kind, "Float")
    dims = " ".join(str(d) for d in ds.shape)
    return (f'<DataItem Dimensions="{dims}" NumberType="{number}" Precision="{ds.dtype.itemsize}" '
            f'Format="HDF">{escape(name)}:{escape(ds.name)}</DataItem>')  # file:/path (file may hold ":")


def _slab(name: str, ds, k: int, comp: int | None = None) -> str:
    """Frame k of a (frames, nodes[, c]) dataset; comp picks one column of the last axis."""
    shape = ds.shape
    if comp is None:
        start, count, out = [k] + [0] * (len(shape) - 1), [1, *shape[1:]], list(shape[1:])
    else:
        start, count, out = [k, 0, comp], [1, shape[1], 1], [shape[1]]
    rank = len(shape)
    sel = " ".join(str(v) for v in (*start, *([1] * rank), *count))
    return (f'<DataItem ItemType="HyperSlab" Dimensions="{" ".join(map(str, out))}" Type="HyperSlab">'
            f'<DataItem Dimensions="3 {rank}" Format="XML">{sel}</DataItem>{_hdf(name, ds)}</DataItem>')


def is_node_field(ds, n_nodes: int) -> bool:
    """A per-node frame dataset: (frames, nodes[, k]) with its second axis labelled node."""
    return (isinstance(ds, h5py.Dataset) and ds.ndim >= 2 and ds.shape[1] == n_nodes
            and ds.dims[1].label == "node")


def node_fields(f: h5py.File, n_nodes: int) -> list:
    """[(attribute name, dataset, column or None, XDMF type)] for every per-node frame field."""
    out = []
    groups = [("frames", f["frames"])] + ([("checkpoint", f["checkpoint"])] if "checkpoint" in f else [])
    for gname, g in groups:
        for name, ds in g.items():
            if name == "x" or not is_node_field(ds, n_nodes):
                continue
            if gname == "checkpoint" and name != "u":
                continue
            attr = "velocity" if gname == "checkpoint" else name
            if ds.ndim == 2:
                out.append((attr, ds, None, "Scalar"))
            elif ds.ndim == 3 and ds.shape[2] == 3:
                out.append((attr, ds, None, "Vector"))
            elif ds.ndim == 3:
                out += [(f"{attr}_{j + 1}", ds, j, "Scalar") for j in range(ds.shape[2])]
    return out


def text(f: h5py.File, h5name: str) -> str | None:
    """The sidecar's XML for the complete frames of the open run file f (None without positions)."""
    if "x" not in f["frames"] or "t" not in f["frames"]:
        return None
    n_frames = int(f.attrs.get("complete_frames", 0))
    x, cells, t = f["frames/x"], f["mesh/cells"], f["frames/t"]
    n_nodes = x.shape[1]
    fields = node_fields(f, n_nodes)
    cap = f["mesh/node_capsule"] if "node_capsule" in f["mesh"] else None
    times = t[:n_frames]
    topo = (f'<Topology TopologyType="Triangle" NumberOfElements="{cells.shape[0]}">{_hdf(h5name, cells)}'
            f'</Topology>')
    lines = ['<?xml version="1.0" ?>', MARK, '<Xdmf Version="3.0">', "<Domain>",
             '<Grid Name="capsules" GridType="Collection" CollectionType="Temporal">']
    for k in range(n_frames):
        g = [f'<Grid Name="frame {k}" GridType="Uniform"><Time Value={quoteattr(repr(float(times[k])))}/>', topo,
             f'<Geometry GeometryType="XYZ">{_slab(h5name, x, k)}</Geometry>']
        for attr, ds, comp, kind in fields:
            if ds.shape[0] <= k:
                continue
            g.append(f'<Attribute Name={quoteattr(attr)} AttributeType="{kind}" Center="Node">'
                     f'{_slab(h5name, ds, k, comp)}</Attribute>')
        if cap is not None:
            g.append(f'<Attribute Name="capsule" AttributeType="Scalar" Center="Node">{_hdf(h5name, cap)}</Attribute>')
        g.append("</Grid>")
        lines.append("".join(g))
    lines += ["</Grid>", "</Domain>", "</Xdmf>", ""]
    return "\n".join(lines)


def remove_stale(h5path):
    """A new run file replaces an old one: its old sidecar (ours only) goes, until the first frame."""
    p = sidecar_path(h5path)
    try:
        if p.exists() and MARK in p.read_text(encoding="utf-8", errors="replace")[:200]:
            p.unlink()
    except OSError:
        pass


def write(f: h5py.File) -> Path | None:
    """Write (or rewrite) the sidecar of the open run file f; returns its path, or None when the run
    has no positions or a file of that name that is not a warpcapsule sidecar is in the way (left
    alone). Written to a temporary name and renamed, so a reader never sees half a file."""
    h5 = Path(f.filename)
    p = sidecar_path(h5)
    if p.exists():
        try:
            with open(p, encoding="utf-8", errors="replace") as fh:
                head = fh.read(200)
        except OSError:
            return None
        if MARK not in head:
            return None
    body = text(f, h5.name)
    if body is None:
        return None
    tmp = p.with_name(f".{p.name}.tmp")
    tmp.write_text(body, encoding="utf-8")
    os.replace(tmp, p)
    return p


def resolve(item, base: Path, whole: bool = False):
    """The array an XDMF DataItem element names (HDF, XML or HyperSlab), read with h5py: what a reader
    such as ParaView's gets. Used by the tests and by `warpcapsule export` users who want to check."""
    import numpy as np

    kind = item.get("ItemType", "Uniform")
    dims = [int(d) for d in item.get("Dimensions").split()]
    if kind == "HyperSlab":
        sel, src = list(item)
        start, stride, count = np.fromstring(sel.text, dtype=np.int64, sep=" ").reshape(3, -1)
        data = resolve(src, base, whole=True)
        idx = tuple(slice(int(a), int(a + s * c), int(s)) for a, s, c in zip(start, stride, count))
        return data[idx].reshape(dims)
    if item.get("Format") == "XML":
        return np.fromstring(item.text, sep=" ").reshape(dims)
    name, path = item.text.strip().rsplit(":/", 1)
    with h5py.File(base / name, "r") as h:
        data = h["/" + path][...]
    # the source of a hyperslab as it is now (a running file grows past the Dimensions last written),
    # as XDMF readers read it (they use the slab's count); a whole dataset must match its Dimensions
    return data if whole else data.reshape(dims)
