"""The geodesic mesh (capsule.mesh = "geodesic"): a regular icosahedron subdivided `capsule.subdivisions`
times (every triangle into four, the new nodes projected onto the unit sphere), as in Ramanujan &
Pozrikidis (1998) and most modern capsule codes. 10 * 4^s + 2 nodes, 20 * 4^s triangles; every node
has 6 neighbours but the 12 vertices of the icosahedron (5): no poles, elements of near-uniform size
(area ratio max/min 1.29 at s = 3, 1.30 as s grows).

Topology is returned as a `grid.Grid` whose elements are the triangles themselves (weight 1, no
pole corners, no grid lines: xi/eta neighbours -1, no meridians or rings), so every component that
works on triangles runs on it unchanged. What the latlong grid does along its grid lines is done
here from the surface itself:

  trace           the intersection with the plane z = z0 of the surface refined twice by the modified
                  butterfly scheme (Dyn, Levin & Gregory 1990; Zorin, Schroeder & Sweldens 1996 at the
                  valence-5 vertices; a fixed linear map x_fine = S x): one point per crossed edge,
                  linear along the edge, chained into a closed loop (the membrane energy is summed on
                  the unrefined triangles: mesh.Geodesic.refine says why)
  roughness       the grid-scale content of the positions: |L s| / 3 with s = (L x) . n the normal
                  part of the umbrella Laplacian (x_i minus the mean of its neighbours)
"""

from __future__ import annotations

import functools

import numpy as np

from .grid import Grid


def icosahedron():
    """Unit-sphere vertices (12, 3) and outward, counterclockwise faces (20, 3)."""
    p = (1.0 + 5.0 ** 0.5) / 2.0
    v = np.array([[-1, p, 0], [1, p, 0], [-1, -p, 0], [1, -p, 0], [0, -1, p], [0, 1, p], [0, -1, -p], [0, 1, -p],
                  [p, 0, -1], [p, 0, 1], [-p, 0, -1], [-p, 0, 1]], dtype=np.float64)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
                  [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
                  [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], dtype=np.int64)
    return v / np.linalg.norm(v, axis=1)[:, None], f


def edges_of(tris: np.ndarray):
    """Unique undirected edges (ne, 2) and, per triangle side k (v_k, v_k+1), its edge index."""
    e = np.sort(np.stack([tris, np.roll(tris, -1, axis=1)], axis=2).reshape(-1, 2), axis=1)
    uniq, inv = np.unique(e, axis=0, return_inverse=True)
    return uniq, inv.reshape(tris.shape)


def subdivide(x: np.ndarray, tris: np.ndarray):
    """One 1-to-4 split: new nodes at the edge midpoints (indices n + edge). Returns (midpoint edges
    (ne, 2), fine triangles (4 nt, 3), parent triangle of each fine triangle)."""
    n = x.shape[0]
    e, side = edges_of(tris)
    m = n + side  # (nt, 3): the midpoint on side k of each triangle
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    m0, m1, m2 = m[:, 0], m[:, 1], m[:, 2]  # on (a,b), (b,c), (c,a)
    fine = np.concatenate([np.stack(t, 1) for t in ((a, m0, m2), (m0, b, m1), (m2, m1, c), (m0, m1, m2))])
    parent = np.tile(np.arange(tris.shape[0]), 4)
    return e, fine, parent


@functools.cache
def sphere(subdivisions: int):
    """(unit-sphere nodes, triangles) of the icosahedron subdivided s times (cached, read-only)."""
    x, t = icosahedron()
    for _ in range(subdivisions):
        e, t, _ = subdivide(x, t)
        mid = 0.5 * (x[e[:, 0]] + x[e[:, 1]])
        x = np.vstack([x, mid / np.linalg.norm(mid, axis=1)[:, None]])
    x.setflags(write=False)
    t.setflags(write=False)
    return x, t


@functools.cache
def build_grid(subdivisions: int) -> Grid:
    """The topology of the s-times subdivided icosahedron (cached: its neighbour rings are a Python
    loop, and the explicit-step estimate of every scene validation asks for it)."""
    d, tris = sphere(subdivisions)
    n, nt = d.shape[0], tris.shape[0]
    nbr = neighbour_csr(n, tris)
    none = np.full(n, -1, np.int64)
    return Grid(N=0, M=0, n_nodes=n, elements=np.concatenate([tris, np.full((nt, 1), -1)], axis=1),
                triangles=tris.copy(), tri_weight=np.ones(nt), tri_element=np.arange(nt), tri_split=np.full(nt, 2),
                tri_pole_corner=np.full(nt, -1), xi_plus=none, xi_minus=none, eta_plus=none, eta_minus=none,
                meridians=np.zeros((0, 0), np.int64), rings=np.zeros((0, 0), np.int64), directions=np.array(d),
                family="geodesic", subdivisions=subdivisions, neighbours=nbr)


# ----------------------------------------------------------------------------------------------
# neighbours, refinement, trace, roughness


def neighbour_rings(n: int, tris: np.ndarray):
    """Per node, its neighbours in counterclockwise order about the outward normal (a closed ring)."""
    nxt = [dict() for _ in range(n)]
    for t in tris:
        for k in range(3):
            nxt[t[k]][t[(k + 1) % 3]] = t[(k + 2) % 3]
    rings = []
    for i in range(n):
        start = next(iter(nxt[i]))
        ring, j = [start], nxt[i][start]
        while j != start:
            ring.append(j)
            j = nxt[i][j]
        rings.append(ring)
    return rings


def _butterfly_weights(k: int):
    """Zorin et al.'s weights of an extraordinary vertex of valence k (the vertex itself takes 3/4)."""
    if k == 3:
        return [5 / 12, -1 / 12, -1 / 12]
    if k == 4:
        return [3 / 8, 0.0, -1 / 8, 0.0]
    return [(0.25 + np.cos(2 * np.pi * j / k) + 0.5 * np.cos(4 * np.pi * j / k)) / k for j in range(k)]


def butterfly_refinement(n: int, tris: np.ndarray):
    """The modified butterfly map of one 1-to-4 split: (fine triangles, parent triangle, CSR start,
    coarse index, weight) of x_fine = S x (coarse nodes kept, then one node per edge)."""
    e, fine, parent = subdivide(np.zeros((n, 3)), tris)
    rings = neighbour_rings(n, tris)
    rows = [{i: 1.0} for i in range(n)]
    for a, b in e:
        ka, kb = len(rings[a]), len(rings[b])
        if ka == 6 and kb == 6:
            ra, ia = rings[a], rings[a].index(b)
            rb, ib = rings[b], rings[b].index(a)
            w = {a: 0.5, b: 0.5, ra[(ia + 1) % 6]: 0.125, ra[(ia - 1) % 6]: 0.125,
                 ra[(ia + 2) % 6]: -0.0625, ra[(ia - 2) % 6]: -0.0625, rb[(ib + 2) % 6]: -0.0625,
                 rb[(ib - 2) % 6]: -0.0625}
        else:
            # one (or both) extraordinary ends: Zorin's stencil about each such end, averaged
            w = {}
            ends = [v for v, k in ((a, ka), (b, kb)) if k != 6]
            for v in ends:
                other = b if v == a else a
                ring = rings[v]
                i0 = ring.index(other)
                part = {v: 0.75}
                for j, wj in enumerate(_butterfly_weights(len(ring))):
                    q = ring[(i0 + j) % len(ring)]
                    part[q] = part.get(q, 0.0) + wj
                for q, wq in part.items():
                    w[q] = w.get(q, 0.0) + wq / len(ends)
        rows.append(w)
    start = np.zeros(len(rows) + 1, np.int64)
    start[1:] = np.cumsum([len(r) for r in rows])
    idx = np.array([k for r in rows for k in sorted(r)], np.int64)
    wt = np.array([r[k] for r in rows for k in sorted(r)], np.float64)
    return fine, parent, start, idx, wt


def plane_crossings(x: np.ndarray, tris: np.ndarray, z0: float):
    """The closed loop where the triangulated surface (x, tris) crosses the plane z = z0, as linear
    interpolation along the crossed edges: (nodes (P, 2), weights (P, 2)) in order around the loop
    (the longest loop if there are several)."""
    s = x[:, 2] - z0
    s = np.where(s == 0.0, 1e-300, s)  # a node on the plane counts as above it
    above = s[tris] > 0
    hit = np.nonzero(above.any(axis=1) & ~above.all(axis=1))[0]  # the triangles the plane cuts
    tris = tris[hit]
    e, side = edges_of(tris)
    cross = (s[e[:, 0]] > 0) != (s[e[:, 1]] > 0)
    # each cut triangle has two crossed sides: link their edges
    link = {}
    for t in range(tris.shape[0]):
        cs = [side[t, k] for k in range(3) if cross[side[t, k]]]
        if len(cs) == 2:
            link.setdefault(cs[0], []).append(cs[1])
            link.setdefault(cs[1], []).append(cs[0])
    loops, seen = [], set()
    for e0 in link:
        if e0 in seen:
            continue
        loop, prev, cur = [e0], None, e0
        seen.add(e0)
        while True:
            nxt = [q for q in link[cur] if q != prev]
            if not nxt or nxt[0] == e0:
                break
            prev, cur = cur, nxt[0]
            if cur in seen:
                break
            loop.append(cur)
            seen.add(cur)
        loops.append(loop)
    if not loops:
        k = int(np.argmin(np.abs(s)))
        return np.array([[k, k]]), np.array([[1.0, 0.0]])
    loop = np.array(max(loops, key=len))
    a, b = e[loop, 0], e[loop, 1]
    t = s[a] / (s[a] - s[b])
    return np.stack([a, b], 1), np.stack([1.0 - t, t], 1)


def neighbour_csr(n: int, tris: np.ndarray):
    """neighbour_rings as CSR (start (n+1,), nodes)."""
    rings = neighbour_rings(n, tris)
    start = np.zeros(n + 1, np.int64)
    start[1:] = np.cumsum([len(r) for r in rings])
    return start, np.concatenate(rings).astype(np.int64)


def node_normals(x: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Area-weighted unit normals at the nodes."""
    cr = np.cross(x[tris[:, 1]] - x[tris[:, 0]], x[tris[:, 2]] - x[tris[:, 0]])
    n = np.zeros_like(x)
    for k in range(3):
        np.add.at(n, tris[:, k], cr)
    return n / np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]


def roughness(x: np.ndarray, start: np.ndarray, nbr: np.ndarray, tris: np.ndarray) -> float:
    """Grid-scale (node-to-node) content of the surface, in units of a: max_i |(L s)_i| / 3 with
    s_i = (L x)_i . n_i the normal part of the umbrella Laplacian L x_i = x_i - mean of its
    neighbours. Smooth shapes give O(h^2) (the sphere at rest: 3.7e-4, 9.0e-5, 2.2e-5 at s = 3, 4, 5);
    a node-to-node pattern of normal amplitude a gives about a (3.2 a / 3 for random signs), like the
    latlong indicator's amplitude / size. NumPy twin of kernels/health.py umbrella_roughness."""
    deg = np.diff(start)
    owner = np.repeat(np.arange(len(deg)), deg)
    n = node_normals(x, tris)

    def lap(v):
        m = np.zeros_like(v)
        np.add.at(m, owner, v[nbr])
        return v - m / (deg[:, None] if v.ndim == 2 else np.maximum(deg, 1))

    s = np.einsum("ij,ij->i", lap(x), n)
    return float(np.abs(lap(s)).max() / 3.0)


@functools.cache
def trace_refinement(subdivisions: int, levels: int = 2):
    """(S, fine triangles) of `levels` butterfly refinements of the s-times subdivided icosahedron:
    x_fine = S @ x (scipy CSR), the surface the trace is cut from (its linear interpolation error
    drops 4-fold per level)."""
    from scipy.sparse import csr_matrix, identity

    x, t = sphere(subdivisions)
    S = identity(x.shape[0], format="csr")
    n = x.shape[0]
    for _ in range(levels):
        t, _, start, idx, w = butterfly_refinement(n, t)
        step = csr_matrix((w, idx, start), shape=(start.shape[0] - 1, n))
        S = step @ S
        n = step.shape[0]
    return S.tocsr(), t


def resampled_trace(x: np.ndarray, tris: np.ndarray, z0: float, n_points: int, S=None, fine_tris=None):
    """The plane crossing loop resampled at n_points points evenly spaced in arc length, as a sparse
    interpolation matrix W (P x n, scipy CSR: trace points = W @ x, a nodal field on the trace W @ f).
    Each point lies between two consecutive edge crossings, each crossing between two nodes; with S
    (x_fine = S @ x) the loop is cut from the refined surface fine_tris, W = W_fine @ S."""
    from scipy.sparse import csr_matrix

    xs = x if S is None else S @ x
    cn, cw = plane_crossings(xs, tris if S is None else fine_tris, z0)
    p = np.einsum("na,nad->nd", cw, xs[cn])
    P = len(p)
    if P < 3:
        nodes, weights = cn, cw
    else:
        seg = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        targets = np.linspace(0.0, s[-1], n_points, endpoint=False)
        k = np.clip(np.searchsorted(s, targets, side="right") - 1, 0, P - 1)
        f = (targets - s[k]) / np.maximum(seg[k], 1e-300)
        k1 = (k + 1) % P
        nodes = np.concatenate([cn[k], cn[k1]], 1)
        weights = np.concatenate([cw[k] * (1.0 - f)[:, None], cw[k1] * f[:, None]], 1)
    rows = np.repeat(np.arange(nodes.shape[0]), nodes.shape[1])
    W = csr_matrix((weights.ravel(), (rows, nodes.ravel())), shape=(nodes.shape[0], xs.shape[0]))
    return W if S is None else (W @ S).tocsr()
