"""Capsules placed at random in a periodic box (issue 17): random sequential addition of spheres from a
seeded generator, without overlap with one another or with their periodic images; or on a cubic
lattice in unbounded fluid (`lattice_centers`: the cluster of scripts/cluster_run.py and the benchmark's
part C).

    scene_dict = suspension(n=8, phi=0.1, seed=1, template={"mesh": "geodesic", "subdivisions": 2})

The box is cubic, of side L = (n V_c / phi)^(1/3) with V_c = 4 pi / 3 (unit capsules); each new centre
is drawn uniformly in [-L/2, L/2)^3 and kept when its minimum-image distance to every kept centre is
at least 2 + min_gap (a). Random sequential addition jams near phi = 0.38; beyond phi = 0.3 it is
refused (a lattice or a compression protocol would be needed there).
"""

from __future__ import annotations

import math

import numpy as np

from .errors import SceneError

PHI_MAX = 0.3


def lattice_centers(n: int, gap: float, radius: float = 1.0) -> np.ndarray:
    """The first n sites of the smallest cubic lattice of side ceil(n^(1/3)) holding n, spacing 2 radius +
    gap (neighbours gap apart at rest), centred on the origin, in x-major order."""
    if n < 1 or not gap > 0:
        raise SceneError(f"lattice: n = {n!r} capsules (>= 1) with gap = {gap!r} a (> 0)")
    side = math.ceil(n ** (1.0 / 3.0) - 1e-9)
    s = 2.0 * radius + gap
    c = (np.arange(side) - (side - 1) / 2.0) * s
    return np.array([[x, y, z] for x in c for y in c for z in c][:n])


def random_centers(n: int, box, min_gap: float = 0.2, seed: int = 0, radius: float = 1.0,
                   max_tries: int = 200000) -> np.ndarray:
    """n centres in the periodic box (units a), pairwise minimum-image distances >= 2 radius + min_gap."""
    box = np.asarray(box, float)
    rng = np.random.default_rng(seed)
    need = 2.0 * radius + min_gap
    if np.any(box < need):
        raise SceneError(f"domain.box = {box.tolist()!r}: smaller than a capsule and its gap ({need:g} a)")
    out = []
    tries = 0
    while len(out) < n:
        tries += 1
        if tries > max_tries:
            raise SceneError(f"placement: only {len(out)} of {n} capsules fit after {max_tries} tries "
                             f"(box {box.tolist()!r}, gap {min_gap:g}); use a larger box or fewer capsules")
        c = (rng.random(3) - 0.5) * box
        if out:
            d = np.asarray(out) - c
            d -= box * np.round(d / box)
            if np.min(np.linalg.norm(d, axis=1)) < need:
                continue
        out.append(c)
    return np.asarray(out)


def suspension(n: int, phi: float, seed: int = 0, min_gap: float = 0.2, template: dict | None = None,
               **sections) -> dict:
    """A scene dictionary: n copies of the capsule `template` at random in a cubic periodic box at
    volume fraction phi (of unit spheres), other sections as given."""
    if not 0 < phi <= PHI_MAX:
        raise SceneError(f"phi = {phi!r}: random placement needs 0 < phi <= {PHI_MAX:g}")
    if n < 1:
        raise SceneError(f"n = {n!r}: at least one capsule")
    L = (n * 4.0 * math.pi / 3.0 / phi) ** (1.0 / 3.0)
    centers = random_centers(n, (L, L, L), min_gap, seed)
    caps = [{**(template or {}), "center": [round(float(v), 6) for v in c]} for c in centers]
    d = {k: dict(v) for k, v in sections.items()}
    d["capsule"] = caps
    d.setdefault("domain", {}).update({"type": "periodic", "box": [round(L, 6)] * 3})
    return d
