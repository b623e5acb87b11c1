"""The N x M curvilinear grid of the seed (§3) and its connectivity, built on the host with numpy.

Nodes: the north pole (index 0), M - 1 rings of N nodes (ring i = 1 .. M-1 at polar angle i pi / M
on the unit sphere, node j at azimuth 2 pi j / N), the south pole (last). xi is the azimuthal index j
(periodic), eta the meridional index i. xi-lines are rings (constant z on the sphere), eta-lines are
meridians; the poles lie on the z (vorticity) axis.

Elements: N (M - 2) quadrilaterals between successive rings, vertices counterclockwise about the
outward normal, (i, j) -> (i+1, j) -> (i+1, j+1) -> (i, j+1); and 2 N triangles at the poles.
For quadrature and for the energy-consistent membrane forces every quadrilateral is split both ways
(split A along the diagonal 1-3: triangles (1,2,3), (1,3,4); split B along 2-4: (1,2,4), (2,3,4)),
each triangle with weight 1/2 (seed eq. 3.4); pole triangles have weight 1.

Several capsules are concatenated into one `Mesh` with per-capsule offsets.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass, field

import numpy as np

from . import shapes


@dataclass(frozen=True)
class Grid:
    """Topology of one capsule's mesh (no geometry except the sphere directions): the N x M grid of
    this module, or a mesh without grid lines (warpcapsule/geodesic.py: no poles, no xi/eta
    neighbours, meridians or rings; elements are its triangles). `family` names its MESHES entry."""

    N: int
    M: int
    n_nodes: int
    elements: np.ndarray  # (n_el, 4) node indices, counterclockwise; pole triangles have [3] = -1
    triangles: np.ndarray  # (n_tri, 3) node indices, counterclockwise
    tri_weight: np.ndarray  # (n_tri,)
    tri_element: np.ndarray  # (n_tri,) owning element
    tri_split: np.ndarray  # (n_tri,) 0 = split A, 1 = split B, 2 = pole triangle
    tri_pole_corner: np.ndarray  # (n_tri,) corner (0..2) that is a pole node, else -1
    xi_plus: np.ndarray  # (n_nodes,) neighbour along +xi (same ring), -1 at the poles
    xi_minus: np.ndarray
    eta_plus: np.ndarray  # neighbour along +eta (towards the south pole; the pole itself on ring M-1)
    eta_minus: np.ndarray
    meridians: np.ndarray  # (N, M + 1) node indices from north pole to south pole along azimuth j
    rings: np.ndarray  # (M - 1, N) node indices of each ring
    directions: np.ndarray  # (n_nodes, 3) unit-sphere positions of the nodes
    family: str = "latlong"
    subdivisions: int = 0  # geodesic: subdivisions of the icosahedron
    neighbours: tuple = ()  # geodesic: CSR (start, nodes) of each node's neighbours, counterclockwise
    pole_axis: str = "z"  # latlong: the axis through its poles (capsule.grid_axis)

    @property
    def n_elements(self) -> int:
        return self.elements.shape[0]

    @property
    def n_triangles(self) -> int:
        return self.triangles.shape[0]


def node_index(N: int, M: int, i: int, j: int) -> int:
    """Index of ring node (i, j), i in 1..M-1; i = 0 / M are the poles."""
    if i == 0:
        return 0
    if i == M:
        return 1 + N * (M - 1)
    return 1 + (i - 1) * N + (j % N)


def read_only(*arrays):
    """Mark arrays read-only (the cached tables that every capsule of one grid shares)."""
    for a in arrays:
        a.setflags(write=False)


@functools.lru_cache(maxsize=16)
def build_grid(N: int, M: int) -> Grid:
    """The N x M latlong grid, built once per (N, M) and shared (its arrays read-only): 1000 capsules of
    one grid build it once."""
    if N < 4 or M < 2:
        raise ValueError("capsule.grid: need N >= 4 azimuthal and M >= 2 meridional intervals")
    n_nodes = N * (M - 1) + 2
    idx = lambda i, j: node_index(N, M, i, j)  # noqa: E731

    th = np.pi * np.arange(M + 1) / M
    ph = 2.0 * np.pi * np.arange(N) / N
    d = np.zeros((n_nodes, 3))
    d[0] = (0.0, 0.0, 1.0)
    d[-1] = (0.0, 0.0, -1.0)
    for i in range(1, M):
        for j in range(N):
            d[idx(i, j)] = (np.sin(th[i]) * np.cos(ph[j]), np.sin(th[i]) * np.sin(ph[j]), np.cos(th[i]))

    elements, triangles, tw, te, ts, tp = [], [], [], [], [], []
    # north pole fan
    for j in range(N):
        e = len(elements)
        elements.append([idx(0, 0), idx(1, j), idx(1, j + 1), -1])
        triangles.append([idx(0, 0), idx(1, j), idx(1, j + 1)])
        tw.append(1.0), te.append(e), ts.append(2), tp.append(0)
    for i in range(1, M - 1):
        for j in range(N):
            e = len(elements)
            v = [idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)]
            elements.append(v)
            for tri, split in (((0, 1, 2), 0), ((0, 2, 3), 0), ((0, 1, 3), 1), ((1, 2, 3), 1)):
                triangles.append([v[k] for k in tri])
                tw.append(0.5), te.append(e), ts.append(split), tp.append(-1)
    # south pole fan
    for j in range(N):
        e = len(elements)
        elements.append([idx(M - 1, j), idx(M, 0), idx(M - 1, j + 1), -1])
        triangles.append([idx(M - 1, j), idx(M, 0), idx(M - 1, j + 1)])
        tw.append(1.0), te.append(e), ts.append(2), tp.append(1)

    xi_p = np.full(n_nodes, -1, np.int64)
    xi_m = np.full(n_nodes, -1, np.int64)
    eta_p = np.full(n_nodes, -1, np.int64)
    eta_m = np.full(n_nodes, -1, np.int64)
    for i in range(1, M):
        for j in range(N):
            k = idx(i, j)
            xi_p[k], xi_m[k] = idx(i, j + 1), idx(i, j - 1)
            eta_p[k], eta_m[k] = idx(i + 1, j), idx(i - 1, j)
    meridians = np.array([[idx(i, j) for i in range(M + 1)] for j in range(N)], np.int64)
    rings = np.array([[idx(i, j) for j in range(N)] for i in range(1, M)], np.int64).reshape(M - 1, N)
    g = Grid(
        N=N,
        M=M,
        n_nodes=n_nodes,
        elements=np.array(elements, np.int64),
        triangles=np.array(triangles, np.int64),
        tri_weight=np.array(tw),
        tri_element=np.array(te, np.int64),
        tri_split=np.array(ts, np.int64),
        tri_pole_corner=np.array(tp, np.int64),
        xi_plus=xi_p,
        xi_minus=xi_m,
        eta_plus=eta_p,
        eta_minus=eta_m,
        meridians=meridians,
        rings=rings,
        directions=d,
    )
    read_only(*(a for a in vars(g).values() if isinstance(a, np.ndarray)))
    return g


def reference_positions(grid: Grid, profile: shapes.Profile, frame) -> np.ndarray:
    """Unstressed node positions: the grid's sphere directions mapped onto the profile."""
    e_a, e_b, e_c = frame
    return shapes.map_directions(grid.directions, profile, e_a, e_b, e_c)


# ----------------------------------------------------------------------------------------------
# Derived tables shared by all capsules of a mesh: quadrature sources (edges), incidence, near lists


def _csr(lists):
    start = np.zeros(len(lists) + 1, np.int64)
    start[1:] = np.cumsum([len(x) for x in lists])
    flat = np.array([v for x in lists for v in x], np.int64) if start[-1] else np.zeros(0, np.int64)
    return start, flat


def triangle_edges(triangles: np.ndarray):
    """Unique undirected edges of the triangles (grid edges and quad diagonals).

    Returns edges (n_edge, 2), tri_edge (n_tri, 3) with tri_edge[t, k] the edge (v_k, v_{k+1}),
    and the CSR list edge -> (t * 3 + k).
    """
    key = {}
    edges = []
    tri_edge = np.zeros(triangles.shape, np.int64)
    for t, tri in enumerate(triangles):
        for k in range(3):
            a, b = int(tri[k]), int(tri[(k + 1) % 3])
            kk = (min(a, b), max(a, b))
            if kk not in key:
                key[kk] = len(edges)
                edges.append(kk)
            tri_edge[t, k] = key[kk]
    lists = [[] for _ in edges]
    for t in range(triangles.shape[0]):
        for k in range(3):
            lists[tri_edge[t, k]].append(t * 3 + k)
    start, flat = _csr(lists)
    return np.array(edges, np.int64).reshape(-1, 2), tri_edge, start, flat


def csr_by_key(keys: np.ndarray, n: int):
    """CSR (start, idx) grouping the positions 0..len(keys)-1 by their key in 0..n-1, each group in
    ascending position."""
    keys = np.asarray(keys, np.int64)
    start = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(keys, minlength=n), out=start[1:])
    return start, np.argsort(keys, kind="stable").astype(np.int64)


def node_triangles(n_nodes: int, triangles: np.ndarray):
    """CSR list node -> (t * 3 + corner)."""
    return csr_by_key(np.asarray(triangles).ravel(), n_nodes)


def near_lists(n_nodes: int, elements: np.ndarray, triangles: np.ndarray, tri_element: np.ndarray, rings: int):
    """Per target node, the triangles that need a better rule than the regular 3-point one.

    Entries are encoded as t * 4 + c: c = 0, 1, 2 means the target is corner c of triangle t (singular:
    polar rule); c = 3 means t is near (an element within `rings` element-rings of the target, not
    containing it: subdivided rule). rings = 1: the elements incident to the target; rings = 2: also
    those touching their nodes (the "next-adjacent" elements); rings = 0: singular triangles only.
    """
    node_elems = [[] for _ in range(n_nodes)]
    for e, el in enumerate(elements):
        for v in el:
            if v >= 0:
                node_elems[v].append(e)
    elem_tris = [[] for _ in range(elements.shape[0])]
    for t, e in enumerate(tri_element):
        elem_tris[e].append(t)
    out = []
    for m in range(n_nodes):
        elems = set(node_elems[m])
        for _ in range(max(rings, 1) - 1):
            nodes = {v for e in elems for v in elements[e] if v >= 0}
            elems = {e for v in nodes for e in node_elems[v]}
        entries = []
        for e in sorted(elems if rings > 0 else set(node_elems[m])):
            for t in elem_tris[e]:
                tri = triangles[t]
                hit = np.nonzero(tri == m)[0]
                if hit.size:
                    entries.append(t * 4 + int(hit[0]))
                elif rings > 0:
                    entries.append(t * 4 + 3)
        out.append(entries)
    return _csr(out)


TRACE_RESAMPLE = 4  # the geodesic trace's points per latlong meridian of the same node count (mesh.Geodesic.trace)


@dataclass
class Mesh:
    """All capsules' grids concatenated: flat node/element/triangle arrays with per-capsule offsets."""

    grids: list
    X: np.ndarray  # (n_nodes, 3) unstressed positions
    elements: np.ndarray
    triangles: np.ndarray
    tri_weight: np.ndarray
    tri_element: np.ndarray
    tri_split: np.ndarray
    tri_pole_corner: np.ndarray
    xi_plus: np.ndarray
    xi_minus: np.ndarray
    eta_plus: np.ndarray
    eta_minus: np.ndarray
    node_capsule: np.ndarray
    capsule_node_start: np.ndarray  # (n_caps + 1,)
    capsule_element_start: np.ndarray
    capsule_tri_start: np.ndarray
    pole_nodes: np.ndarray  # (n_caps, 2) north, south
    meridians: list  # per capsule (N, M + 1) global node indices
    rings: list
    edges: np.ndarray = field(default=None)
    tri_edge: np.ndarray = field(default=None)
    edge_tri_start: np.ndarray = field(default=None)
    edge_tri: np.ndarray = field(default=None)
    node_tri_start: np.ndarray = field(default=None)
    node_tri: np.ndarray = field(default=None)
    trace_resample: int = TRACE_RESAMPLE  # geodesic trace points per latlong meridian (resume: the file's)

    @property
    def n_nodes(self) -> int:
        return self.X.shape[0]

    @property
    def n_capsules(self) -> int:
        return len(self.grids)

    @property
    def cells(self) -> np.ndarray:
        """A triangulation that covers each surface once (split A of every quadrilateral and the pole
        triangles), for viewers; the quadrature uses `triangles` (both splits, weights 1/2)."""
        return self.triangles[self.tri_split != 1]

    def _local(self, c: int):
        """Capsule c's topology in its own numbering: (key, n_nodes, elements, triangles, tri_element) and
        its offsets (node, element, triangle). The key is the topology's bytes, so capsules of one grid
        share a table computed once (1000 capsules of 32x16: the per-node Python loops once, not 1000
        times; the tables are per-capsule anyway, nodes of different capsules sharing no element)."""
        n0, n1 = int(self.capsule_node_start[c]), int(self.capsule_node_start[c + 1])
        e0, e1 = int(self.capsule_element_start[c]), int(self.capsule_element_start[c + 1])
        t0, t1 = int(self.capsule_tri_start[c]), int(self.capsule_tri_start[c + 1])
        el = self.elements[e0:e1]
        el = np.where(el >= 0, el - n0, -1)
        tri = self.triangles[t0:t1] - n0
        te = self.tri_element[t0:t1] - e0
        key = (n1 - n0, el.shape, tri.shape, hashlib.sha1(el.tobytes() + tri.tobytes() + te.tobytes()).hexdigest())
        return key, n1 - n0, el, tri, te, (n0, e0, t0)

    def _per_capsule(self, table):
        """table(n_nodes, elements, triangles, tri_element) of each capsule in its own numbering, computed once
        per distinct grid: yields (result, (node, element, triangle) offsets) capsule by capsule."""
        memo = {}
        for c in range(self.n_capsules):
            key, n, el, tri, te, offsets = self._local(c)
            if key not in memo:
                memo[key] = table(n, el, tri, te)
            yield memo[key], offsets

    def build_tables(self):
        """Edges (triangle_edges) and node -> triangle lists, capsule by capsule (identical to the whole
        mesh's: a capsule's triangles are contiguous and its nodes its own), each distinct grid once."""
        edges, tri_edge, lists = [], [], []
        n_edge = 0
        for (ed, tre, st, fl), (n0, e0, t0) in self._per_capsule(lambda n, el, tri, te: triangle_edges(tri)):
            edges.append(ed + n0)
            tri_edge.append(tre + n_edge)
            lists.append((st, fl + 3 * t0))  # an entry is t * 3 + k
            n_edge += ed.shape[0]
        self.edges = np.concatenate(edges).reshape(-1, 2)
        self.tri_edge = np.concatenate(tri_edge)
        self.edge_tri_start, self.edge_tri = _join_csr(lists)
        self.node_tri_start, self.node_tri = node_triangles(self.n_nodes, self.triangles)
        return self

    def near(self, rings: int):
        """near_lists of the whole mesh, computed capsule by capsule (each distinct grid once)."""
        return _join_csr([(st, fl + 4 * t0)  # an entry is t * 4 + corner
                          for (st, fl), (n0, e0, t0) in self._per_capsule(
                              lambda n, el, tri, te: near_lists(n, el, tri, te, rings))])


def _join_csr(parts):
    """One CSR (start, flat) from consecutive row blocks (start_k, flat_k), each start_k from 0."""
    starts, n = [np.zeros(1, np.int64)], 0
    for st, _ in parts:
        starts.append(st[1:] + n)
        n += int(st[-1])
    return np.concatenate(starts), np.concatenate([fl for _, fl in parts])


def concatenate(grids: list, positions: list) -> Mesh:
    """Concatenate capsules (grid, unstressed node positions) into one mesh."""
    offs_n, offs_e, offs_t = [0], [0], [0]
    parts = {k: [] for k in ("el", "tri", "tw", "te", "ts", "tp", "xp", "xm", "ep", "em", "cap")}
    poles, mer, rng = [], [], []
    for c, (g, X) in enumerate(zip(grids, positions)):
        on, oe = offs_n[-1], offs_e[-1]
        shift = lambda a, o=on: np.where(a >= 0, a + o, -1)  # noqa: E731
        parts["el"].append(shift(g.elements))
        parts["tri"].append(g.triangles + on)
        parts["tw"].append(g.tri_weight)
        parts["te"].append(g.tri_element + oe)
        parts["ts"].append(g.tri_split)
        parts["tp"].append(g.tri_pole_corner)
        parts["xp"].append(shift(g.xi_plus))
        parts["xm"].append(shift(g.xi_minus))
        parts["ep"].append(shift(g.eta_plus))
        parts["em"].append(shift(g.eta_minus))
        parts["cap"].append(np.full(g.n_nodes, c, np.int64))
        poles.append([on, on + g.n_nodes - 1] if g.meridians.size else [-1, -1])  # no poles: no grid lines
        mer.append(g.meridians + on)
        rng.append(g.rings + on)
        offs_n.append(on + g.n_nodes)
        offs_e.append(oe + g.n_elements)
        offs_t.append(offs_t[-1] + g.n_triangles)
    cat = lambda k: np.concatenate(parts[k])  # noqa: E731
    return Mesh(
        grids=list(grids),
        X=np.concatenate(positions).astype(np.float64),
        elements=cat("el"),
        triangles=cat("tri"),
        tri_weight=cat("tw"),
        tri_element=cat("te"),
        tri_split=cat("ts"),
        tri_pole_corner=cat("tp"),
        xi_plus=cat("xp"),
        xi_minus=cat("xm"),
        eta_plus=cat("ep"),
        eta_minus=cat("em"),
        node_capsule=cat("cap"),
        capsule_node_start=np.array(offs_n, np.int64),
        capsule_element_start=np.array(offs_e, np.int64),
        capsule_tri_start=np.array(offs_t, np.int64),
        pole_nodes=np.array(poles, np.int64),
        meridians=mer,
        rings=rng,
    ).build_tables()


# ----------------------------------------------------------------------------------------------
# Interpolatory refinement of a grid (for the membrane energy)

FOUR_POINT = (-1.0 / 16.0, 9.0 / 16.0, 9.0 / 16.0, -1.0 / 16.0)


@functools.lru_cache(maxsize=8)
def refinement(N: int, M: int):
    """The (2N x 2M) grid whose nodes interpolate the N x M grid's by the tensor-product four-point rule.

    Fine node (i2, j2) in half-steps: coarse nodes where both are even; a midpoint along eta (xi) by
    x_mid = (9 (x_0 + x_1) - (x_-1 + x_2)) / 16 along the meridian (ring), the meridian continued
    across a pole onto the opposite meridian j + N/2 (so N must be even); face centres by the rule
    applied along xi to the eta-midpoints. The rule reproduces cubics on a uniform parameter, so
    the refined reference shape is a fourth-order interpolant of the coarse one.
    Returns (fine Grid, CSR start, coarse index, weight) of the map x_fine = S x_coarse, and the
    coarse element that contains each fine element. Cached per (N, M) (every capsule of one grid shares
    it): the arrays are read-only.
    """
    if N % 2:
        raise ValueError("numerics.membrane_refine: needs an even N (the rule crosses the poles)")
    gf = build_grid(2 * N, 2 * M)

    def eta_node(i, j):
        if i < 0:
            return node_index(N, M, -i, j + N // 2)
        if i > M:
            return node_index(N, M, 2 * M - i, j + N // 2)
        return node_index(N, M, i, j % N)

    def along_eta(i2, j):
        if i2 % 2 == 0:
            return {eta_node(i2 // 2, j): 1.0}
        i = i2 // 2
        d = {}
        for k, wk in zip(range(i - 1, i + 3), FOUR_POINT):
            n_ = eta_node(k, j)
            d[n_] = d.get(n_, 0.0) + wk
        return d

    def at(i2, j2):
        if j2 % 2 == 0:
            return along_eta(i2, j2 // 2)
        j = j2 // 2
        d = {}
        for k, wk in zip(range(j - 1, j + 3), FOUR_POINT):
            for n_, v in along_eta(i2, k % N).items():
                d[n_] = d.get(n_, 0.0) + wk * v
        return d

    rows = [None] * gf.n_nodes
    for i2 in range(0, 2 * M + 1):
        for j2 in range(2 * N):
            if i2 in (0, 2 * M) and j2 > 0:
                continue
            f = node_index(2 * N, 2 * M, i2, j2)
            rows[f] = sorted((k, v) for k, v in at(i2, j2).items() if v != 0.0)
    start = np.zeros(gf.n_nodes + 1, np.int64)
    start[1:] = np.cumsum([len(r) for r in rows])
    idx = np.array([k for r in rows for k, _ in r], np.int64)
    w = np.array([v for r in rows for _, v in r], np.float64)

    def band_element(n_az, n_mer, band, j):
        if band == 0:
            return j
        if band == n_mer - 1:
            return n_az + (n_mer - 2) * n_az + j
        return n_az + (band - 1) * n_az + j

    parent = np.zeros(gf.n_elements, np.int64)
    for k in range(2 * M):
        for j2 in range(2 * N):
            parent[band_element(2 * N, 2 * M, k, j2)] = band_element(N, M, k // 2, j2 // 2)
    read_only(start, idx, w, parent)  # gf is build_grid's, read-only already
    return gf, start, idx, w, parent


def csr_transpose(start, idx, w, n_cols):
    """CSR of the transposed map (rows = columns of the input)."""
    rows = np.repeat(np.arange(len(start) - 1), np.diff(start))
    order = np.argsort(idx, kind="stable")
    t_start = np.zeros(n_cols + 1, np.int64)
    np.add.at(t_start, idx + 1, 1)
    return np.cumsum(t_start), rows[order], w[order]
