"""Per-capsule diagnostics from node positions (host side, numpy).

D_xy (seed §4.2) = (L - B) / (L + B), with L and B the maximum and minimum distance from the
centroid of the trace of the capsule in the plane z = z_c through its centroid. The trace is found
by interpolation, not from node radii, by the capsule's mesh family (mesh.py): on the latlong grid,
along every meridian (eta-line) the crossing of z = z_c is located with a cubic through the four
nearest nodes; on the geodesic mesh, the surface's edges crossing the plane give a closed polygon,
resampled evenly in arc length. The crossing points are joined by a periodic cubic spline in their
index; L and B are taken on 2048 points of the spline and refined by a parabola through the
extremum and its neighbours. theta is the inclination of the
direction of L to the x axis, in (-pi/2, pi/2]; theta_2 the phase of the l = 2 harmonic of r(phi) on
the same points (trace_l2_angle), the small-deformation theory's theta.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

TRACE_SAMPLES = 2048


def _cubic_root(s, z, z0):
    """Root in s of the cubic through 4 points (s_k, z_k) minus z0, by Newton from linear interpolation."""
    c = np.polyfit(s, z - z0, 3)
    i = np.nonzero(np.sign(z[:-1] - z0) != np.sign(z[1:] - z0))[0]
    k = i[0] if i.size else 1
    r = s[k] + (z0 - z[k]) * (s[k + 1] - s[k]) / (z[k + 1] - z[k]) if z[k + 1] != z[k] else s[k]
    dc = np.polyder(c)
    for _ in range(30):
        f = np.polyval(c, r)
        d = np.polyval(dc, r)
        if d == 0:
            break
        step = f / d
        r -= step
        if abs(step) < 1e-15:
            break
    return r


def trace_crossings(x: np.ndarray, meridian_nodes: np.ndarray, z0: float):
    """Where each meridian crosses the plane z = z0, as cubic (4-node Lagrange) interpolation weights
    along it: (nodes (N, 4), weights (N, 4)), so a nodal field f on the trace is
    einsum("na,na...->n...", weights, f[nodes]). The crossing is the root of the cubic through the
    four nodes around the sign change of z - z0; a meridian that does not cross (a degenerate shape)
    gives its closest node."""
    N, Mp1 = meridian_nodes.shape
    s = np.arange(Mp1, dtype=np.float64)
    nodes = np.zeros((N, 4), np.int64)
    w = np.zeros((N, 4))
    for j in range(N):
        p = x[meridian_nodes[j]]
        z = p[:, 2] - z0
        sgn = np.sign(z)
        idx = np.nonzero(sgn[:-1] * sgn[1:] <= 0)[0]
        if idx.size == 0:
            k = int(np.argmin(np.abs(z)))
            lo = min(max(k - 1, 0), Mp1 - 4)
            nodes[j] = meridian_nodes[j][lo:lo + 4]
            w[j, k - lo] = 1.0
            continue
        k = int(idx[len(idx) // 2])
        lo = min(max(k - 1, 0), Mp1 - 4)
        sl = s[lo:lo + 4]
        r = _cubic_root(sl, p[lo:lo + 4, 2], z0)
        for a in range(4):
            others = [sl[b] for b in range(4) if b != a]
            w[j, a] = np.prod([(r - o) / (sl[a] - o) for o in others])
        nodes[j] = meridian_nodes[j][lo:lo + 4]
    return nodes, w


def trace_spline(pts: np.ndarray):
    N = pts.shape[0]
    s = np.arange(N + 1, dtype=np.float64)
    closed = np.vstack([pts[:, :2], pts[:1, :2]])
    return CubicSpline(s, closed, bc_type="periodic"), N


def _dense_trace(pts: np.ndarray):
    """The trace's periodic spline (spl, N) on TRACE_SAMPLES parameter values ss: the points xs, ys, the signed
    area A and the area centroid (cx, cy) of the closed curve (Green's theorem on the dense polygon)."""
    spl, N = trace_spline(pts)
    ss = np.linspace(0.0, N, TRACE_SAMPLES, endpoint=False)
    c = spl(ss)
    xs, ys = c[:, 0], c[:, 1]
    xn, yn = np.roll(xs, -1), np.roll(ys, -1)
    cr = xs * yn - xn * ys
    A = 0.5 * cr.sum()
    return spl, N, ss, xs, ys, A, ((xs + xn) * cr).sum() / (6 * A), ((ys + yn) * cr).sum() / (6 * A)


def deformation(pts: np.ndarray):
    """(D_xy, theta, L, B, centroid) of the closed trace through `pts` (N, 2 or 3)."""
    return _deformation(_dense_trace(pts))


def _deformation(dense):
    spl, N, ss, xs, ys, A, cx, cy = dense
    r = np.hypot(xs - cx, ys - cy)

    def refine(k):
        km, kp = (k - 1) % len(r), (k + 1) % len(r)
        den = r[km] - 2 * r[k] + r[kp]
        off = 0.5 * (r[km] - r[kp]) / den if den != 0 else 0.0
        off = float(np.clip(off, -1, 1))
        val = r[k] - 0.25 * (r[km] - r[kp]) * off
        s_ext = (ss[k] + off * (ss[1] - ss[0])) % N
        return val, s_ext

    L, sL = refine(int(np.argmax(r)))
    B, _ = refine(int(np.argmin(r)))
    pL = spl(sL)
    theta = np.arctan2(pL[1] - cy, pL[0] - cx)
    if theta > np.pi / 2:
        theta -= np.pi
    elif theta <= -np.pi / 2:
        theta += np.pi
    return (L - B) / (L + B), theta, L, B, np.array([cx, cy])


def trace_l2_angle(pts: np.ndarray) -> float:
    """The inclination of the trace's l = 2 harmonic: r(phi) about the area centroid, r ~ r0 + a cos 2(phi - theta_2)
    + ..., theta_2 in (-pi/2, pi/2]. This is the small-deformation theory's theta (theory.rotation_theory: r = 1 +
    J sin 2 phi + J' cos 2 phi); deformation()'s theta, the direction of the longest radius, also carries the
    higher harmonics (the l = 4 part, second order in G, turns it by about -0.45 G at lambda = 5 on 24x12:
    docs/method.md, the lambda section) and the discrete trace's swing. /diagnostics/theta_2 of a run."""
    return _l2_angle(_dense_trace(pts))


def _l2_angle(dense) -> float:
    _, _, _, xs, ys, A, cx, cy = dense
    phi = np.arctan2(ys - cy, xs - cx)
    r = np.hypot(xs - cx, ys - cy)
    dphi = (np.roll(phi, -1) - np.roll(phi, 1) + np.pi) % (2 * np.pi) - np.pi  # central, on the closed curve
    c2 = np.sign(A) * np.sum(r * np.exp(-2j * phi) * dphi)  # either orientation of the trace
    th = -0.5 * float(np.angle(c2))  # in [-pi/2, pi/2): -pi/2 only for angle(c2) = pi, which is pi/2
    return th + np.pi if th <= -np.pi / 2 else th


def late_window(t: np.ndarray, y: np.ndarray, window: float, after_start: bool = False) -> np.ndarray:
    """The finite values of the series y (one per frame time t) over the last `window` of t. after_start: without
    t = 0 where later frames are in the window (theta: a sphere's trace is a circle, its inclination noise).
    NaN rows, a dataset that a resumed file from an older version lacked before the resume, are left out."""
    t, y = np.asarray(t), np.asarray(y, dtype=float)
    sel = t >= t[-1] - window
    if after_start and (sel & (t > 0)).any():
        sel &= t > 0
    y = y[sel]
    return y[np.isfinite(y)]


def volume_area(x: np.ndarray, tris: np.ndarray, weight: np.ndarray, tri_start: np.ndarray):
    """Per-capsule enclosed volume and area of the triangulation (quads split both ways, weight 1/2)."""
    a, b, c = x[tris[:, 0]], x[tris[:, 1]], x[tris[:, 2]]
    vol_t = weight * np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    area_t = weight * 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    V = np.add.reduceat(vol_t, tri_start[:-1])
    S = np.add.reduceat(area_t, tri_start[:-1])
    return V, S


def node_areas(x: np.ndarray, tris: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Each node's share of the surface: a third of the (weighted) area of every triangle it is a corner of."""
    a, b, c = x[tris[:, 0]], x[tris[:, 1]], x[tris[:, 2]]
    third = weight * np.linalg.norm(np.cross(b - a, c - a), axis=1) / 6.0
    out = np.zeros(len(x))
    for k in range(3):
        np.add.at(out, tris[:, k], third)
    return out


def centroids(x: np.ndarray, tris, weight, tri_start):
    """Volume centroids per capsule."""
    a, b, c = x[tris[:, 0]], x[tris[:, 1]], x[tris[:, 2]]
    vol_t = weight * np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    cen_t = (a + b + c) / 4.0 * vol_t[:, None]
    V = np.add.reduceat(vol_t, tri_start[:-1])
    C = np.add.reduceat(cen_t, tri_start[:-1], axis=0)
    return C / V[:, None]


def centroid_velocities(x: np.ndarray, u: np.ndarray, tris, weight, tri_start) -> np.ndarray:
    """d/dt of the volume centroids per capsule: (1/V) int x (u.n) dA - X_c (1/V) int u.n dA, the
    Reynolds transport of x over the capsule's volume, with u linear on each flat triangle (exact for
    the polyhedron moving with linear u; (n, 3) positions and velocities)."""
    a, b, c = x[tris[:, 0]], x[tris[:, 1]], x[tris[:, 2]]
    ua, ub, uc = u[tris[:, 0]], u[tris[:, 1]], u[tris[:, 2]]
    N = 0.5 * np.cross(b - a, c - a) * weight[:, None]  # area vectors
    # int over the triangle of x (u.n) dA with x, u linear: (A/12) [sum_i x_i (u_i.n) + sum x_i (sum_j u_j.n)]
    un = np.stack([np.einsum("ij,ij->i", v, N) for v in (ua, ub, uc)], 1)
    xs = np.stack([a, b, c], 1)
    flux_x = (np.einsum("tki,tk->ti", xs, un) + xs.sum(1) * un.sum(1)[:, None]) / 12.0
    flux = un.sum(1) / 3.0
    vol_t = weight * np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    V = np.add.reduceat(vol_t, tri_start[:-1])
    C = np.add.reduceat((a + b + c) / 4.0 * vol_t[:, None], tri_start[:-1], axis=0) / V[:, None]
    Fx = np.add.reduceat(flux_x, tri_start[:-1], axis=0)
    F = np.add.reduceat(flux, tri_start[:-1])
    return (Fx - C * F[:, None]) / V[:, None]


def loop_sawtooth(p: np.ndarray) -> float:
    """Grid-scale content of a closed loop of points (n, 3): sqrt of the fraction of its position
    energy about the centroid in the discrete Fourier modes k = n/2 - 1, n/2, n/2 + 1.
    A node-to-node pattern of amplitude a on a loop of radius R gives about a / (R sqrt 2) whatever
    its direction (radial, tangential, axial: it lands at k = n/2 and n/2 +- 1); a smooth loop gives
    the exponentially small content of its shape there."""
    n = len(p)
    a = p - p.mean(axis=0)
    total = np.sum(a * a)
    if total == 0:
        return 0.0
    F = np.fft.fft(a, axis=0)
    high = np.sum(np.abs(F[n // 2 - 1:n - n // 2 + 2]) ** 2)
    return float(np.sqrt(high / (n * total)))


def capsule_loops(rings: np.ndarray, meridians: np.ndarray) -> list:
    """The closed loops of one capsule's grid that the sawtooth measures run over: the xi-lines (rings)
    and, for even N, the great circles made of two opposite eta-lines; loops with an odd node count
    are left out (they have no node-to-node mode)."""
    loops = list(rings)
    N = meridians.shape[0]
    if N % 2 == 0:
        for j in range(N // 2):
            loops.append(np.concatenate([meridians[j], meridians[j + N // 2][-2:0:-1]]))
    return [lp for lp in loops if len(lp) % 2 == 0]


def sawtooth(x: np.ndarray, rings: np.ndarray, meridians: np.ndarray) -> float:
    """Grid-scale (node-to-node) oscillation: the largest `loop_sawtooth` over `capsule_loops`.
    NumPy twin of kernels/health.py: loop_nyquist."""
    return max((loop_sawtooth(x[lp]) for lp in capsule_loops(rings, meridians)), default=0.0)


class Diagnostics:
    """Per-frame scalars for every capsule of a model."""

    names = ("D_xy", "theta", "theta_2", "volume", "area", "umax", "L", "B", "sawtooth")

    def __init__(self, model):
        self.model = model
        mesh = model.mesh
        self.tris = mesh.triangles
        self.w = mesh.tri_weight
        self.tstart = mesh.capsule_tri_start
        self.V0, self.S0 = volume_area(mesh.X, self.tris, self.w, self.tstart)
        from .mesh import MESHES

        self.families = [MESHES.get(g.family) for g in mesh.grids]

    def __call__(self, x: np.ndarray, u: np.ndarray | None = None) -> dict:
        mesh = self.model.mesh
        V, S = volume_area(x, self.tris, self.w, self.tstart)
        cen = centroids(x, self.tris, self.w, self.tstart)
        out = {k: np.zeros(mesh.n_capsules) for k in self.names}
        out["volume"] = V / self.V0
        out["area"] = S / self.S0
        for c in range(mesh.n_capsules):
            fam = self.families[c]
            dense = _dense_trace(fam.trace(x, mesh, c, cen[c, 2]) @ x)
            D, th, L, B, _ = _deformation(dense)
            out["D_xy"][c], out["theta"][c], out["L"][c], out["B"][c] = D, th, L, B
            out["theta_2"][c] = _l2_angle(dense)
            out["sawtooth"][c] = fam.roughness(x, mesh, c)
            if u is not None:
                n0, n1 = mesh.capsule_node_start[c], mesh.capsule_node_start[c + 1]
                out["umax"][c] = np.linalg.norm(u[n0:n1], axis=1).max()
        out["centroid"] = cen
        if u is not None:
            out["centroid_velocity"] = centroid_velocities(x, u, self.tris, self.w, self.tstart)
        return out
