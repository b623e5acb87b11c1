"""A slow, plain NumPy twin of the Warp kernels, for tests and for side-by-side benchmarks.

Nothing here is used by a simulation; every function mirrors one kernel module:
  * `central_difference_tensions`   kernels/membrane.py (seed scheme, eqs 2.5-2.10)
  * `element_tractions`             kernels/traction.py (eq. 3.3)
  * `triangle_energy`, `energy_forces`  kernels/membrane.py (energy-consistent scheme)
  * `single_layer`                  kernels/single_layer.py (eqs 3.1-3.7)
Single-layer sums here return  sum_t int_t G(x - x0) . f dS  at the nodes, without the -1/(8 pi mu).
"""

from __future__ import annotations

import numpy as np



# ----------------------------------------------------------------------------------------------
# quadrature tables


def gauss_legendre(n: int):
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w  # on [0, 1]


def subdivision_barycentrics(levels: int):
    """Barycentric coordinates and weights (fractions of the parent area) of a rule that splits a
    triangle into 4**levels similar triangles and applies the 3-point edge-midpoint rule to each."""
    tris = [np.eye(3)]
    for _ in range(levels):
        new = []
        for T in tris:
            a, b, c = T
            ab, bc, ca = 0.5 * (a + b), 0.5 * (b + c), 0.5 * (c + a)
            new += [np.array([a, ab, ca]), np.array([ab, b, bc]), np.array([ca, bc, c]), np.array([ab, bc, ca])]
        tris = new
    pts = []
    for T in tris:
        a, b, c = T
        pts += [0.5 * (a + b), 0.5 * (b + c), 0.5 * (c + a)]
    pts = np.array(pts)
    return pts, np.full(len(pts), 1.0 / len(pts))


# ----------------------------------------------------------------------------------------------
# Stokeslet


def stokeslet_apply(r: np.ndarray, f: np.ndarray) -> np.ndarray:
    """G(r) . f with G = I/|r| + r r / |r|^3, vectorised over leading axes."""
    d = np.linalg.norm(r, axis=-1, keepdims=True)
    return f / d + r * (np.sum(r * f, axis=-1, keepdims=True) / d**3)


def triangle_areas(x: np.ndarray, tris: np.ndarray) -> np.ndarray:
    a, b, c = x[tris[:, 0]], x[tris[:, 1]], x[tris[:, 2]]
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def polar_rule(x0, xb, xc, fa, fb, fc, n: int):
    """int over triangle (x0, xb, xc) of G(x - x0) . f(x) dS, f linear with corner values fa, fb, fc.

    Polar coordinates about the singular vertex x0 (seed eqs. 3.6-3.7 with the physical angle psi):
    x = x0 + rho c(psi); G(rho c) = G(c) / rho is integrated exactly in rho, so
    int = int_0^phi R(psi) G(c) . f(x0 + R c / 2) dpsi, with Gauss-Legendre in psi.
    """
    e1 = xb - x0
    e2 = xc - x0
    l1 = np.linalg.norm(e1)
    u1 = e1 / l1
    u2 = e2 - np.dot(e2, u1) * u1
    u2 /= np.linalg.norm(u2)
    phi = np.arctan2(np.dot(e2, u2), np.dot(e2, u1))
    # line xb + s (xc - xb) in plane coordinates
    pb = np.array([l1, 0.0])
    pc = np.array([np.dot(e2, u1), np.dot(e2, u2)])
    s_nodes, s_w = gauss_legendre(n)
    out = np.zeros(3)
    for s, w in zip(s_nodes, s_w):
        psi = s * phi
        c2 = np.array([np.cos(psi), np.sin(psi)])
        # R c2 = pb + t (pc - pb)  ->  solve 2x2
        A = np.array([c2, pb - pc]).T
        R, t = np.linalg.solve(A, pb)
        c3 = c2[0] * u1 + c2[1] * u2
        # barycentric of the ray midpoint x0 + (R/2) c: (1 - 1/2, (1-t)/2, t/2)
        fm = 0.5 * fa + 0.5 * ((1.0 - t) * fb + t * fc)
        out += w * phi * R * (fm + c3 * np.dot(c3, fm))
    return out


def single_layer(x, tris, tri_weight, corner_f, near_start=None, near=None, n_polar=6, near_levels=2,
                 targets=None):
    """sum_t w_t int_t G(x - x0) . f dS at each target node (default: all nodes).

    corner_f (n_tri, 3, 3): the density on triangle t is linear with these corner values.
    Regular rule: the 3-point edge-midpoint rule. If near lists are given (CSR from
    `grid.near_lists`), singular triangles use `polar_rule` and near ones the subdivided rule.
    Without near lists, triangles containing the target use the polar rule and all others the
    regular one.
    """
    if targets is None:
        targets = np.arange(x.shape[0])
    xa, xb, xc = x[tris[:, 0]], x[tris[:, 1]], x[tris[:, 2]]
    S = triangle_areas(x, tris) * tri_weight
    mids = np.stack([0.5 * (xa + xb), 0.5 * (xb + xc), 0.5 * (xc + xa)], axis=1)  # (n_tri, 3, 3)
    fm = np.stack(
        [0.5 * (corner_f[:, 0] + corner_f[:, 1]), 0.5 * (corner_f[:, 1] + corner_f[:, 2]),
         0.5 * (corner_f[:, 2] + corner_f[:, 0])], axis=1)
    q = fm * (S / 3.0)[:, None, None]
    pts = mids.reshape(-1, 3)
    qq = q.reshape(-1, 3)
    sub_l, sub_w = subdivision_barycentrics(near_levels)
    out = np.zeros((len(targets), 3))
    for oi, m in enumerate(targets):
        x0 = x[m]
        if near is None:
            entries = []
            for t in np.nonzero(np.any(tris == m, axis=1))[0]:
                entries.append(t * 4 + int(np.nonzero(tris[t] == m)[0][0]))
        else:
            entries = near[near_start[m]:near_start[m + 1]]
        singular = np.zeros(tris.shape[0], bool)
        for code in entries:
            singular[code // 4] = True
        mask = np.repeat(~singular, 3)
        r = pts[mask] - x0
        out[oi] = stokeslet_apply(r, qq[mask]).sum(axis=0)
        for code in entries:
            t, c = divmod(int(code), 4)
            w = tri_weight[t]
            if c < 3:
                k = [c, (c + 1) % 3, (c + 2) % 3]
                v = tris[t][k]
                out[oi] += w * polar_rule(x[v[0]], x[v[1]], x[v[2]], *corner_f[t][k], n=n_polar)
            else:
                P = sub_l @ np.stack([xa[t], xb[t], xc[t]])
                F = sub_l @ corner_f[t]
                out[oi] += (S[t] * sub_w[:, None] * stokeslet_apply(P - x0, F)).sum(axis=0)
    return out
