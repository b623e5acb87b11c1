"""Small builders shared by the tests."""

import numpy as np
import warp as wp

from warpcapsule import model as mdl
from warpcapsule import scene as sc


def make_model(device="cpu", precision="fp64", **keys):
    """A model from dotted scene keys, e.g. make_model(**{"capsule.grid": [8, 4]})."""
    d = {}
    for k, v in keys.items():
        sec, key = k.split(".")
        d.setdefault(sec, {})[key] = v
    return mdl.Model.from_scene(sc.from_dict(d), device=device, precision=precision)


def velocity_at(model, x, t=0.0):
    """u at positions x with the incident flow of time t."""
    vel = model.velocity()
    xa = wp.array(np.asarray(x, dtype=np.float64), dtype=model.types.vec3, device=model.device)
    u = wp.zeros(model.n_nodes, dtype=model.types.vec3, device=model.device)
    model.flow.set_time(t)
    vel(xa, u)
    return u.numpy().astype(np.float64), vel


def sphere_nodes(model):
    X = model.X
    return X / np.linalg.norm(X, axis=1)[:, None]


# a small mesh of every family (tests loop over the MESHES registry with these)
SMALL_MESH = {"latlong": {"capsule.grid": [12, 6]}, "geodesic": {"capsule.mesh": "geodesic", "capsule.subdivisions": 2}}


def mesh_forces():
    """Every (mesh family, membrane forces) pair that runs: the seed's forces need grid lines."""
    from warpcapsule.components import FORCES
    from warpcapsule.mesh import MESHES

    return [(m, f) for m in MESHES for f in FORCES if f != "seed" or MESHES.get(m).grid_lines]
