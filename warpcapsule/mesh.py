"""Mesh families (scene key `capsule.mesh`): how one capsule's surface is discretised, and the
concatenation of every capsule into one `grid.Mesh` (flat node, element and triangle arrays with
per-capsule offsets; units a).

  latlong   the seed's N x M latitude-longitude grid (warpcapsule/grid.py, seed §3): quadrilaterals
            split both ways and pole triangles; poles on the vorticity (z) axis.
  geodesic  a subdivided icosahedron (warpcapsule/geodesic.py): triangles of near-uniform size, no poles.

A family maps a capsule's section (shape, profile, orientation, centre, its own resolution key) to a
topology (`grid.Grid`) and unstressed node positions scaled to unit equivalent radius.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from pathlib import Path

from types import SimpleNamespace

import numpy as np
from scipy.sparse import csr_matrix

from . import geodesic
from . import grid as gridmod
from . import shapes
from .errors import SceneError
from .registry import Registry

MESHES = Registry("mesh", "capsule.mesh")


def load_profile_csv(path: str) -> np.ndarray:
    """Rows r,z of a profile file (comma-separated, '#' comments), or a SceneError naming
    capsule.profile and what is wrong with the file."""
    name = f"capsule.profile = {path!r}"
    p = Path(path)
    if not p.exists():
        raise SceneError(f"{name}: no such file (expected CSV rows r,z)")
    if not p.is_file():
        raise SceneError(f"{name}: not a regular file (expected CSV rows r,z)")
    if p.stat().st_size > 10_000_000:
        raise SceneError(f"{name}: {p.stat().st_size} bytes; a profile is a few hundred rows r,z")
    try:
        text = p.read_text(encoding="utf-8")
    except (UnicodeDecodeError, OSError) as e:
        raise SceneError(f"{name}: not a readable text file ({type(e).__name__}); expected CSV rows r,z") from None
    rows = []
    for k, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = [v.strip() for v in line.split(",")]
        try:
            vals = [float(v) for v in parts]
        except ValueError:
            raise SceneError(f"{name}: line {k} is not two comma-separated numbers r,z: {line[:60]!r}") from None
        if len(vals) != 2:
            raise SceneError(f"{name}: line {k} has {len(vals)} values; each row is r,z")
        if not all(np.isfinite(vals)):
            raise SceneError(f"{name}: line {k} is not finite: {line[:60]!r}")
        rows.append(vals)
    if len(rows) < 5:
        raise SceneError(f"{name}: {len(rows)} rows r,z; a profile needs at least 5, from one pole to the other")
    return np.array(rows)


def capsule_profile(spec) -> shapes.Profile:
    """The unstressed axisymmetric profile of a capsule section (sphere, spheroid or table)."""
    if spec.shape == "sphere":
        return shapes.sphere_profile()
    if spec.shape == "spheroid":
        return shapes.spheroid_profile(spec.aspect)
    prof = spec.profile
    if isinstance(prof, str) and prof == "evans-fung":
        return shapes.evans_fung_profile()
    if isinstance(prof, str):
        data = load_profile_csv(prof)
        r, z = data[:, 0], data[:, 1]
    else:
        d = dict(prof)
        if set(d) != {"r", "z"}:
            raise SceneError("capsule.profile: an inline profile needs exactly the keys r and z")
        try:
            r, z = np.asarray(d["r"], dtype=np.float64), np.asarray(d["z"], dtype=np.float64)
        except (TypeError, ValueError):
            raise SceneError("capsule.profile: r and z must be lists of numbers") from None
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(z))):
            raise SceneError("capsule.profile: r and z must be finite")
    try:
        return shapes.table_profile(r, z)
    except ValueError as e:
        raise SceneError(str(e)) from None


def capsule_frame(spec):
    """(e_a, e_b, e_c): the shape's symmetry axis and the two directions about it."""
    e_a, e_b, e_c = shapes.frame(spec.axis, spec.theta0, spec.aspect)
    if spec.axis == "in-plane" and spec.shape == "spheroid" and spec.aspect < 1.0:
        # prolate: the major axis of the trace is the symmetry axis itself
        e_a, e_b = e_b, -e_a
    return e_a, e_b, e_c


def equivalent_radius_scale(g, X) -> float:
    """Factor that gives the discrete (polyhedral) unstressed capsule the volume 4 pi / 3.

    The equivalent radius a = (3 V / 4 pi)^(1/3) defines G (seed §5); applying it to the discrete
    shape removes the O(h^2) bias of an inscribed polyhedron (whose volume is too small by 2 % on 16 x 8),
    which would otherwise act as a smaller effective G.
    """
    a, b, c = X[g.triangles[:, 0]], X[g.triangles[:, 1]], X[g.triangles[:, 2]]
    V = np.sum(g.tri_weight * np.einsum("ij,ij->i", a, np.cross(b, c))) / 6.0
    return float((4.0 * math.pi / 3.0 / V) ** (1.0 / 3.0))


def rest_positions(g, spec) -> np.ndarray:
    """A topology's sphere directions mapped onto the capsule's shape, scaled to unit equivalent radius."""
    X = gridmod.reference_positions(g, capsule_profile(spec), capsule_frame(spec))
    return X * equivalent_radius_scale(g, X)


def spheroid_spacing_factor(spec) -> float:
    """How a shape scales the unit sphere's smallest spacing: by its smaller semi-axis for a spheroid."""
    aspect = spec.aspect if spec.shape == "spheroid" else 1.0
    return min(1.0, aspect ** (-2.0 / 3.0), aspect ** (1.0 / 3.0))


class _Family:
    """What every mesh family provides (static methods; `g` a grid.Grid, `mesh` a grid.Mesh, c a capsule):
      build(spec) -> (Grid, unstressed positions about the origin, unit equivalent radius)
      label(spec), mesh_size(spec)      its resolution, and a length h for Richardson ladders
      min_spacing(spec)                 the smallest node spacing on the unit-volume shape (explicit dt)
      trace(x, mesh, c, z0)             the trace in the plane z = z0 as a sparse interpolation matrix W
                                        (P x n nodes, scipy CSR): its points W @ x, a nodal field W @ f
      roughness(x, mesh, c)             grid-scale content (units a) for the sawtooth check
      refine(g)                         the refined membrane the energy is summed over (numerics.membrane_refine)
      markers(mesh, c)                  tank-treading marker nodes near the mid-plane
      node_count(spec)                  nodes it will have (before building: the memory check)
      grid_lines                        whether it has xi/eta grid lines (the seed's central-difference
                                        forces and five-point smoothing need them)
    """

    grid_lines = False


@MESHES.register
class LatLong(_Family):
    """The seed's N x M grid (capsule.grid = [N, M])."""

    name = "latlong"
    grid_lines = True

    @staticmethod
    def node_count(spec) -> int:
        N, M = spec.grid
        return N * (M - 1) + 2

    # cyclic permutations taking the grid's z axis to x or y (right-handed: orientation kept)
    AXES = {"z": np.eye(3), "x": np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]]),
            "y": np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]])}

    @staticmethod
    def build(spec):
        N, M = spec.grid
        g = gridmod.build_grid(N, M)
        if spec.grid_axis != "z":
            g = dataclasses.replace(g, directions=g.directions @ LatLong.AXES[spec.grid_axis].T, pole_axis=spec.grid_axis)
        return g, rest_positions(g, spec)

    @staticmethod
    def label(spec) -> str:
        return f"{spec.grid[0]}x{spec.grid[1]}"

    @staticmethod
    def mesh_size(spec) -> float:
        return 1.0 / spec.grid[0]

    @staticmethod
    def min_spacing(spec) -> float:
        """The azimuthal spacing next to a pole, 2 pi sin(pi / M) / N, on the unit-volume shape."""
        N, M = spec.grid
        return 2.0 * np.pi * np.sin(np.pi / M) / N * spheroid_spacing_factor(spec)

    @staticmethod
    def trace(x, mesh, c, z0):
        """Poles on z: along every meridian, the crossing by a cubic through four nodes. Poles in the
        plane (grid_axis x or y; the meridians no longer cross it): the plane cut of the surface refined
        once by the four-point rule, resampled at N points."""
        g = mesh.grids[c]
        if g.pole_axis != "z":
            n0, n1 = mesh.capsule_node_start[c], mesh.capsule_node_start[c + 1]
            S, fine = _latlong_trace_refinement(g.N, g.M)
            W = geodesic.resampled_trace(x[n0:n1], None, z0, g.N, S, fine).tocoo()
            return csr_matrix((W.data, (W.row, W.col + n0)), shape=(W.shape[0], x.shape[0]))
        from .diagnostics import trace_crossings

        nodes, w = trace_crossings(x, mesh.meridians[c], z0)
        rows = np.repeat(np.arange(nodes.shape[0]), nodes.shape[1])
        return csr_matrix((w.ravel(), (rows, nodes.ravel())), shape=(nodes.shape[0], x.shape[0]))

    @staticmethod
    def roughness(x, mesh, c) -> float:
        from .diagnostics import sawtooth

        return sawtooth(x, mesh.rings[c], mesh.meridians[c])

    @staticmethod
    def refine(g):
        return _latlong_refine(g.N, g.M)

    @staticmethod
    def markers(mesh, c):
        g = mesh.grids[c]
        if g.pole_axis != "z":
            return _band_markers(mesh, c, 0.6 * np.pi / g.M)
        return mesh.rings[c][(g.M // 2) - 1]  # the ring nearest the mid-plane


@functools.lru_cache(maxsize=8)
def _latlong_refine(N: int, M: int):
    """Latlong.refine of an N x M grid, shared by every capsule of that grid (read-only arrays)."""
    gf, start, idx, w, parent = gridmod.refinement(N, M)
    c2f = np.array([gridmod.node_index(2 * N, 2 * M, 2 * i, 2 * j) for i, j in
                    [(0, 0)] + [(i, j) for i in range(1, M) for j in range(N)] + [(M, 0)]])
    parent = parent[gf.tri_element]
    gridmod.read_only(c2f, parent)
    return SimpleNamespace(grid=gf, start=start, idx=idx, w=w, parent=parent, coarse_to_fine=c2f)


TRACE_RESAMPLE = gridmod.TRACE_RESAMPLE  # a new Mesh's trace_resample (Geodesic.trace)


@MESHES.register
class Geodesic(_Family):
    """The subdivided icosahedron (capsule.subdivisions = s): 10 4^s + 2 nodes (warpcapsule/geodesic.py)."""

    name = "geodesic"

    @staticmethod
    def node_count(spec) -> int:
        return 10 * 4 ** spec.subdivisions + 2

    @staticmethod
    def build(spec):
        g = geodesic.build_grid(spec.subdivisions)
        return g, rest_positions(g, spec)

    @staticmethod
    def label(spec) -> str:
        return f"geodesic{spec.subdivisions}"

    @staticmethod
    def mesh_size(spec) -> float:
        return 2.0 ** (-spec.subdivisions)

    @staticmethod
    def min_spacing(spec) -> float:
        x, tris = geodesic.sphere(spec.subdivisions)
        e, _ = geodesic.edges_of(tris)
        g = geodesic.build_grid(spec.subdivisions)
        scale = equivalent_radius_scale(g, np.array(x))
        return float(np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1).min()) * scale * spheroid_spacing_factor(spec)

    @staticmethod
    def trace_base(g) -> int:
        """The meridians of a latlong grid of g's node count: the trace has trace_resample times as many points."""
        return max(8, int(np.sqrt(2 * g.n_nodes)))

    @staticmethod
    def trace(x, mesh, c, z0):
        """Cut from the surface refined twice by the butterfly scheme (the linear interpolation of the
        crossings is then 16 times closer to the interpolated surface), resampled at mesh.trace_resample
        (TRACE_RESAMPLE for a new run; a resumed run keeps its file's) times as many points as a latlong grid
        of the same node count has meridians. (At one time as many, 18
        points on s = 2, the spline through them read D_xy up to 0.7 % off on a deformed s = 2 capsule and jumped
        by up to 1e-3 when the cut plane moved by 1e-3 a and the loop's first crossing changed: the
        resampled points move along the loop; at 4 times, 8.7e-5. tests/test_geodesic.py.)"""
        g = mesh.grids[c]
        n0, n1 = mesh.capsule_node_start[c], mesh.capsule_node_start[c + 1]
        S, fine = geodesic.trace_refinement(g.subdivisions)
        W = geodesic.resampled_trace(x[n0:n1], None, z0, mesh.trace_resample * Geodesic.trace_base(g), S, fine).tocoo()
        return csr_matrix((W.data, (W.row, W.col + n0)), shape=(W.shape[0], x.shape[0]))

    @staticmethod
    def roughness(x, mesh, c) -> float:
        n0, n1 = mesh.capsule_node_start[c], mesh.capsule_node_start[c + 1]
        t0, t1 = mesh.capsule_tri_start[c], mesh.capsule_tri_start[c + 1]
        start, nbr = mesh.grids[c].neighbours
        return geodesic.roughness(x[n0:n1], start, nbr, mesh.triangles[t0:t1] - n0)

    @staticmethod
    def refine(g):
        """The identity: the membrane energy is summed over the mesh's own triangles. (The butterfly
        refinement degrades the load near the 12 valence-5 vertices: under a uniform inflation the
        error of Delta f there is 41 % against 14 % unrefined, and in their neighbourhood it grows with
        s, 10, 18, 35 % at s = 2, 3, 4, where unrefined it falls as 1.8, 0.8, 0.4 %.)"""
        n = g.n_nodes
        gf = SimpleNamespace(triangles=g.triangles, tri_weight=g.tri_weight, tri_element=g.tri_element, n_nodes=n,
                             n_triangles=g.n_triangles, n_elements=g.n_elements)
        return SimpleNamespace(grid=gf, start=np.arange(n + 1), idx=np.arange(n), w=np.ones(n), parent=g.tri_element,
                               coarse_to_fine=np.arange(n))

    @staticmethod
    def markers(mesh, c):
        g = mesh.grids[c]
        return _band_markers(mesh, c, 0.6 * 2.0 ** (-g.subdivisions))  # half an edge (edges ~1.05 2^-s)


def _band_markers(mesh, c, half_width: float):
    """Nodes within half_width of the rest mid-plane (z = 0 on the unit sphere), in azimuthal order."""
    d = mesh.grids[c].directions
    nodes = np.nonzero(np.abs(d[:, 2]) < half_width)[0]
    return nodes[np.argsort(np.arctan2(d[nodes, 1], d[nodes, 0]))] + mesh.capsule_node_start[c]


@functools.cache
def _latlong_trace_refinement(N: int, M: int):
    """(S, fine cells) of one four-point refinement of the N x M grid (scipy CSR)."""
    gf, start, idx, w, _ = gridmod.refinement(N, M)
    S = csr_matrix((w, idx, start), shape=(gf.n_nodes, gridmod.build_grid(N, M).n_nodes))
    return S, gf.triangles[gf.tri_split != 1]


# Host memory while building the tables of a mesh (near lists, refinement, edges: Python lists),
# measured 10.5 kB per node at 128 x 64 (8066 nodes, 64 MB above Warp's own 125 MB); with a margin:
BYTES_PER_NODE = 12_000


def available_memory() -> int:
    """Bytes of host memory available now (Linux /proc/meminfo; elsewhere the physical memory)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def node_count(spec) -> int:
    return MESHES.get(spec.mesh).node_count(spec)


def check_size(scene, force: bool = False):
    """Refuse (unless force) a scene whose mesh tables would need more than half the available host
    memory (BYTES_PER_NODE per node), before anything is built."""
    n = sum(node_count(c) for c in scene.capsules)
    need, avail = n * BYTES_PER_NODE, available_memory()
    if need > 0.5 * avail and not force:
        raise SceneError(f"capsule.grid: {n} nodes would need about {need / 1e9:.2g} GB of host memory to build the "
                         f"mesh tables, more than half of the {avail / 1e9:.2g} GB available; use a coarser "
                         "capsule.grid, or --force to try anyway")


def normal_cosines(x: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Per triangle, the smallest cosine between its normal and its nodes' (area-weighted) normals
    (NumPy twin of kernels/health.py triangle_health's min_cos)."""
    cr = np.cross(x[tris[:, 1]] - x[tris[:, 0]], x[tris[:, 2]] - x[tris[:, 0]])
    nodal = geodesic.node_normals(x, tris)
    nt = cr / np.maximum(np.linalg.norm(cr, axis=1), 1e-300)[:, None]
    return np.min([np.einsum("ij,ij->i", nt, nodal[tris[:, k]]) for k in range(3)], axis=0)


def solid_angle_winding(points: np.ndarray, x: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Winding number of a closed triangulated surface (x, cells, outward) about each point: 1 inside,
    0 outside (Van Oosterom & Strackee's solid angle of each triangle, summed / 4 pi)."""
    a = x[cells[:, 0]][None] - points[:, None]
    b = x[cells[:, 1]][None] - points[:, None]
    c = x[cells[:, 2]][None] - points[:, None]
    la, lb, lc = (np.linalg.norm(v, axis=2) for v in (a, b, c))
    num = np.einsum("pti,pti->pt", a, np.cross(b, c))
    den = (la * lb * lc + np.einsum("pti,pti->pt", a, b) * lc + np.einsum("pti,pti->pt", b, c) * la
           + np.einsum("pti,pti->pt", c, a) * lb)
    return 2.0 * np.arctan2(num, den).sum(axis=1) / (4.0 * np.pi)


def check_geometry(scene, mesh):
    """Refuse before any work an unstressed mesh that the run's own health checks would stop at its
    first step (normals further apart than checks.normal_angle: a shape the grid does not resolve),
    and capsules that overlap (a node or the centre of one inside another)."""
    from .scene import capsule_tag

    nc = mesh.n_capsules
    lim = np.cos(np.radians(scene.checks.normal_angle))
    for c in range(nc):
        t0, t1 = mesh.capsule_tri_start[c], mesh.capsule_tri_start[c + 1]
        cmin = float(normal_cosines(mesh.X, mesh.triangles[t0:t1]).min())
        if cmin < lim:
            ang = np.degrees(np.arccos(np.clip(cmin, -1.0, 1.0)))
            spec, tag = scene.capsules[c], capsule_tag(c, nc)
            what = {"table": "profile", "spheroid": "aspect"}.get(spec.shape, "grid")
            raise SceneError(f"{tag}.{what}: the unstressed mesh does not resolve this shape (a triangle's normal is "
                             f"{ang:.0f} degrees from its nodes' normals; checks.normal_angle = "
                             f"{scene.checks.normal_angle:g}): use a finer {tag}.grid or a smoother shape")
    if scene.domain.type == "periodic":
        _check_box(scene, mesh)
    if nc == 1:
        return
    cells = mesh.cells
    cell_cap = mesh.node_capsule[cells[:, 0]]
    parts = [slice(mesh.capsule_node_start[c], mesh.capsule_node_start[c + 1]) for c in range(nc)]
    cen = np.array([mesh.X[p].mean(axis=0) for p in parts])
    rad = np.array([np.linalg.norm(mesh.X[p] - cen[c], axis=1).max() for c, p in enumerate(parts)])
    box = np.asarray(scene.domain.box, float) if scene.domain.type == "periodic" else None
    for i in range(nc):
        for j in range(nc):
            # periodic: capsule j's image nearest capsule i (the unsheared lattice at the start)
            shift = 0.0 if box is None else box * np.round((cen[i] - cen[j]) / box)
            if i == j or np.linalg.norm(cen[i] - shift - cen[j]) >= rad[i] + rad[j]:
                continue
            pts = np.vstack([mesh.X[parts[i]], cen[i]]) - shift  # its nodes and its centre (coincident capsules)
            near = np.linalg.norm(pts - cen[j], axis=1) < rad[j]
            if near.any() and (solid_angle_winding(pts[near], mesh.X, cells[cell_cap == j]) > 0.5).any():
                img = "" if box is None or not np.any(shift) else " (its periodic image)"
                raise SceneError(f"{capsule_tag(i, nc)}.center = {list(scene.capsules[i].center)!r}: capsule {i} "
                                 f"overlaps capsule {j}{img} (centre {list(scene.capsules[j].center)!r}); move them apart")


def _check_box(scene, mesh):
    """A capsule in a periodic box must not reach its own images: its extent across each pair of faces of
    the (unsheared) box below the box's width there, less checks.gap of its mean edge."""
    box = np.asarray(scene.domain.box, float)
    for c in range(mesh.n_capsules):
        X = mesh.X[mesh.capsule_node_start[c]:mesh.capsule_node_start[c + 1]]
        ext = X.max(axis=0) - X.min(axis=0)
        if np.any(ext >= box):
            i = int(np.argmax(ext / box))
            raise SceneError(f"domain.box = {list(scene.domain.box)!r}: capsule {c} spans {ext[i]:.3g} a along "
                             f"{'xyz'[i]}, as much as the box; a larger box keeps it clear of its periodic images")


def build_mesh(scene, force: bool = False) -> gridmod.Mesh:
    """Every capsule of the scene meshed by its family, placed at its centre, concatenated; refused
    (SceneError) when too large (check_size), unresolved at rest or overlapping (check_geometry)."""
    check_size(scene, force)
    grids, positions = [], []
    for spec in scene.capsules:
        g, X = MESHES.get(spec.mesh).build(spec)
        grids.append(g)
        positions.append(X + np.asarray(spec.center, dtype=np.float64))
    mesh = gridmod.concatenate(grids, positions)
    check_geometry(scene, mesh)
    return mesh
