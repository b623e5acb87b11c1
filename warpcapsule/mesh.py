"""Mesh families (scene key `capsule.mesh`): how one capsule's surface is discretised, and the
concatenation of every capsule into one `grid.Mesh` (flat node, element and triangle arrays with
per-capsule offsets; units a).

  latlong   the seed's N x M latitude-longitude grid (warpcapsule/grid.py, seed §3): quadrilaterals
            split both ways and pole triangles; poles on the vorticity (z) axis.

A family maps a capsule's section (shape, profile, orientation, centre, its own resolution key) to a
topology (`grid.Grid`) and unstressed node positions scaled to unit equivalent radius.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import grid as gridmod
from . import shapes
from .errors import SceneError
from .registry import Registry

MESHES = Registry("mesh", "capsule.mesh")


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
        p = Path(prof)
        if not p.exists():
            raise SceneError(f"capsule.profile = {prof!r}: no such file (expected CSV rows r,z)")
        data = np.loadtxt(p, delimiter=",", comments="#")
        return shapes.table_profile(data[:, 0], data[:, 1])
    d = dict(prof)
    if set(d) != {"r", "z"}:
        raise SceneError("capsule.profile: an inline profile needs exactly the keys r and z")
    try:
        return shapes.table_profile(d["r"], d["z"])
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


@MESHES.register
class LatLong:
    """The seed's N x M grid (capsule.grid = [N, M])."""

    name = "latlong"

    @staticmethod
    def build(spec):
        """(grid.Grid, unstressed positions (n, 3) about the origin, unit equivalent radius)."""
        N, M = spec.grid
        g = gridmod.build_grid(N, M)
        X = gridmod.reference_positions(g, capsule_profile(spec), capsule_frame(spec))
        return g, X * equivalent_radius_scale(g, X)


def build_mesh(scene) -> gridmod.Mesh:
    """Every capsule of the scene meshed by its family, placed at its centre, concatenated."""
    grids, positions = [], []
    for spec in scene.capsules:
        g, X = MESHES.get(spec.mesh).build(spec)
        grids.append(g)
        positions.append(X + np.asarray(spec.center, dtype=np.float64))
    return gridmod.concatenate(grids, positions)
