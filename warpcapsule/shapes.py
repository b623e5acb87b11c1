"""Unstressed capsule shapes as axisymmetric profiles (seed §3, §5).

A profile is a curve (rho(alpha), zeta(alpha)), alpha in [0, pi], from one pole of the shape to the
other: rho is the distance from the shape's symmetry axis, zeta the position along it. The grid of
`warpcapsule.grid` is laid out on the unit sphere with its poles on the z (vorticity) axis; a unit
direction d is mapped onto the shape by its polar angle alpha about the shape axis and its azimuth
chi about that axis:

    X(d) = rho(alpha) (cos chi e_b + sin chi e_c) + zeta(alpha) e_a.

For a sphere this is the identity; for a spheroid with rho = b sin(alpha), zeta = c cos(alpha) it is
the affine image diag(b, c, b) of the sphere in the shape's frame, the usual parametrisation of an
ellipsoid. Shapes are scaled to the equivalent radius a = (3V/4pi)^(1/3) = 1, which defines G (§5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline


@dataclass(frozen=True)
class Profile:
    """A closed axisymmetric profile sampled as rho(alpha), zeta(alpha)."""

    name: str
    rho: object  # callable alpha -> rho
    zeta: object  # callable alpha -> zeta

    def __call__(self, alpha):
        alpha = np.asarray(alpha, dtype=np.float64)
        return np.asarray(self.rho(alpha)), np.asarray(self.zeta(alpha))


def sphere_profile() -> Profile:
    return Profile("sphere", np.sin, np.cos)


def spheroid_profile(aspect: float) -> Profile:
    """Generating ellipse with equatorial semi-axis b and polar semi-axis c, aspect = b/c.

    aspect > 1: oblate (a disk); aspect < 1: prolate. Unit equivalent radius: b^2 c = 1.
    """
    c = aspect ** (-2.0 / 3.0)
    b = aspect * c
    return Profile(f"spheroid(b/c={aspect:g})", lambda a: b * np.sin(a), lambda a: c * np.cos(a))


def _check_simple(rs, zs, n: int = 600):
    """The spline through a profile table must stay off the axis between its poles and must not cross
    itself (a surface of revolution that folds through itself is no capsule)."""
    ss = np.linspace(0.0, 1.0, n + 1)
    r, z = rs(ss), zs(ss)
    if np.any(r[1:-1] <= 0):
        raise ValueError("capsule.profile: the curve through the points reaches the axis between the poles "
                         "(r <= 0 between them); give more points or a smoother profile")
    p = np.stack([r, z], 1)
    a, b = p[:-1], p[1:]  # segments
    d = b - a
    # segment i against segment j > i + 1: proper crossings by orientation signs
    cross = lambda u, v: u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]  # noqa: E731
    o1 = cross(d[:, None], b[None] - a[:, None])  # a_i b_i vs b_j
    o2 = cross(d[:, None], a[None] - a[:, None])
    o3 = cross(d[None], a[:, None] - a[None])
    o4 = cross(d[None], b[:, None] - a[None])
    hit = (o1 * o2 < 0) & (o3 * o4 < 0)
    hit &= np.abs(np.arange(n)[:, None] - np.arange(n)[None]) > 1
    if hit.any():
        i = int(np.argwhere(hit)[0][0])
        raise ValueError(f"capsule.profile: the curve through the points crosses itself (near r = {r[i]:.3g}, "
                         f"z = {z[i]:.3g}); the points must run once from one pole to the other")


def table_profile(r, z) -> Profile:
    """A profile given as points (r_k, z_k) from one pole (r = 0) to the other (r = 0).

    The points are joined by a cubic spline in normalised arc length s in [0, 1] and alpha = pi s.
    The profile is translated so its centroid lies at zeta = 0 and scaled to unit equivalent radius.
    """
    r = np.asarray(r, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    if r.ndim != 1 or r.shape != z.shape or r.size < 5:
        raise ValueError("capsule.profile: need two equal-length lists r, z of at least 5 points")
    if abs(r[0]) > 1e-12 * max(1.0, np.abs(r).max()) or abs(r[-1]) > 1e-12 * max(1.0, np.abs(r).max()):
        raise ValueError("capsule.profile: the first and last points must lie on the axis (r = 0)")
    if np.any(r[1:-1] <= 0):
        raise ValueError("capsule.profile: interior points must have r > 0")
    seg = np.hypot(np.diff(r), np.diff(z))
    if np.any(seg <= 0):
        raise ValueError("capsule.profile: repeated points")
    s = np.concatenate([[0.0], np.cumsum(seg)])
    s /= s[-1]
    # r is odd and z even about each pole in arc length; mirror three points at each end so the
    # spline has the right behaviour there (r ~ s near the pole, dz/ds = 0).
    k = min(3, r.size - 2)
    s_ext = np.concatenate([-s[k:0:-1], s, 2.0 - s[-2 : -2 - k : -1]])
    r_ext = np.concatenate([-r[k:0:-1], r, -r[-2 : -2 - k : -1]])
    z_ext = np.concatenate([z[k:0:-1], z, z[-2 : -2 - k : -1]])
    rs = CubicSpline(s_ext, r_ext)
    zs = CubicSpline(s_ext, z_ext)
    _check_simple(rs, zs)
    # volume V = pi int r^2 |dz| and centroid, by dense quadrature of the spline
    ss = np.linspace(0.0, 1.0, 20001)
    rr, zz = rs(ss), zs(ss)
    dz = zs(ss, 1)
    w = np.full(ss.size, ss[1] - ss[0])
    w[0] = w[-1] = 0.5 * w[0]
    vol = abs(np.sum(np.pi * rr**2 * dz * w))
    zc = np.sum(np.pi * rr**2 * zz * dz * w) / np.sum(np.pi * rr**2 * dz * w)
    scale = (3.0 * vol / (4.0 * np.pi)) ** (-1.0 / 3.0)

    def rho(alpha):
        return scale * rs(np.asarray(alpha) / np.pi)

    def zeta(alpha):
        return scale * (zs(np.asarray(alpha) / np.pi) - zc)

    # orientation: alpha = 0 is the pole with the larger zeta
    if zeta(0.0) < zeta(np.pi):
        return Profile("table", lambda a: rho(np.pi - np.asarray(a)), lambda a: zeta(np.pi - np.asarray(a)))
    return Profile("table", rho, zeta)


def evans_fung_profile(n: int = 81) -> Profile:
    """The biconcave resting red-cell shape of Evans & Fung (1972), as a table.

    z(r) = +-(R0/2) sqrt(1 - (r/R0)^2) (c0 + c1 (r/R0)^2 + c2 (r/R0)^4), R0 = 3.91 um,
    c0 = 0.207161, c1 = 2.002558, c2 = -1.122762 (lengths then rescaled to unit equivalent radius).
    """
    c0, c1, c2 = 0.207161, 2.002558, -1.122762
    t = np.linspace(0.0, np.pi, n)
    rr = np.sin(t)  # r/R0 along the upper then lower half (cosine spacing near the rim)
    sign = np.where(t <= np.pi / 2, 1.0, -1.0)
    # parametrise the upper half by r/R0 = sin(t) for t in [0, pi/2] would start at r = 0 on top
    zz = sign * 0.5 * np.sqrt(np.clip(1.0 - rr**2, 0.0, None)) * (c0 + c1 * rr**2 + c2 * rr**4)
    # the table must go pole -> rim -> pole; t in [0, pi] gives r: 0 -> 1 -> 0 and z: top -> 0 -> bottom
    zz[np.abs(t - np.pi / 2) < 1e-14] = 0.0
    return table_profile(rr, zz)


def frame(axis: str, theta0: float, aspect: float):
    """Orthonormal frame (e_a, e_b, e_c) of a shape: e_a its symmetry axis.

    axis = "in-plane": the symmetry axis lies in the shear (x, y) plane, so that the trace of the
    shape in that plane is the generating profile and its major axis makes the angle theta0 with x
    (for an oblate shape the major axis of the trace is perpendicular to e_a; for a prolate one it is
    e_a). axis = "vorticity": the symmetry axis is z, the grid's own axis (theta0 is then a rotation
    of the grid about z).
    """
    c, s = math.cos(theta0), math.sin(theta0)
    ez = np.array([0.0, 0.0, 1.0])
    if axis == "vorticity":
        return ez, np.array([c, s, 0.0]), np.array([-s, c, 0.0])
    major = np.array([c, s, 0.0])
    minor = np.array([-s, c, 0.0])
    return minor, major, ez  # e_a = axis, e_b, e_c (oblate convention; prolate handled by caller)


def map_directions(d: np.ndarray, profile: Profile, e_a, e_b, e_c) -> np.ndarray:
    """Map unit directions d (n, 3) onto the shape given by `profile` in the frame (e_a, e_b, e_c)."""
    ca = np.clip(d @ e_a, -1.0, 1.0)
    alpha = np.arccos(ca)
    chi = np.arctan2(d @ e_c, d @ e_b)
    rho, zeta = profile(alpha)
    return (rho * np.cos(chi))[:, None] * e_b + (rho * np.sin(chi))[:, None] * e_c + zeta[:, None] * e_a
