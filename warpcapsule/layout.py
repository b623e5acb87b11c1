"""The layout of a run file (OUT.h5), settled once: every group, dataset, its units, its description
and the names of its dimensions, and the run's statuses. warpcapsule/output.py writes what is listed
here and nothing else (a dataset missing here is an error, tested), so a later capability adds
its rows here instead of migrating files.

  attributes  format_version, scene (TOML, every default filled in), scene_path, warpcapsule_version,
              warp_version, device, precision, created, status, reason, steps, evaluations,
              rejections, stop_step, stop_time, wall_time, outcome, complete_frames, trace_resample (the
              geodesic trace's points per latlong meridian; a resumed run keeps its file's),
              resumes (JSON list: when, from_t, from_step, t_end, warpcapsule_version)
  /mesh         static tables (unstressed geometry and topology) and the index scales
  /diagnostics  one row per frame of per-capsule scalars, and one row per accepted step (dt)
  /frames       one row per frame of node arrays (positions, membrane fields, traces, stresslets)
  /checkpoint   one row per frame: the full State (warpcapsule/state.py), to resume from
Dimensions: "frame" (a group's own t), "step" (/diagnostics/dt_step), "capsule" (/mesh/capsule),
"node" (/mesh/node), "component" (/mesh/component: x, y, z); every other axis gets an index scale in
/dims. Per-capsule datasets of several capsules end in _<capsule> (trace_xy_1); /mesh/meridians_<c>
always does.

Units: lengths a (equivalent radius), time 1/k, velocities a k, tensions mu k a, stresslets
mu k a^3, Sigma^S = (10/3) pi mu a^3 k (rigid sphere); "1" dimensionless.
"""

from __future__ import annotations

import re

FORMAT_VERSION = 1
STATUSES = ("running", "completed", "stopped", "interrupted", "failed")

_FC = ("frame", "capsule")
_FNC = ("frame", "node", "component")

DATASETS = {
    # --- diagnostics: one row per frame, a column per capsule
    ("diagnostics", "t"): ("1/k", "time k t of the frame", ("frame",)),
    ("diagnostics", "step"): ("1", "accepted steps before the frame", ("frame",)),
    ("diagnostics", "strain"): ("1", "accumulated shear strain int k(t)/k dt", ("frame",)),
    ("diagnostics", "D_xy"): ("1", "Taylor deformation (L - B)/(L + B) of the trace in the plane z = z_c "
                              "(seed §4.2)", _FC),
    ("diagnostics", "theta"): ("rad", "inclination of the trace's major axis to x, in (-pi/2, pi/2]", _FC),
    ("diagnostics", "theta_2"): ("rad", "phase of the l = 2 harmonic of the trace's r(phi) about its centroid, in "
                                 "(-pi/2, pi/2]: the small-deformation theory's theta (theta, the longest radius, "
                                 "also carries the higher harmonics)", _FC),
    ("diagnostics", "L"): ("a", "largest distance of the trace from its centroid", _FC),
    ("diagnostics", "B"): ("a", "smallest distance of the trace from its centroid", _FC),
    ("diagnostics", "volume"): ("V0", "enclosed volume / unstressed volume", _FC),
    ("diagnostics", "area"): ("S0", "surface area / unstressed area", _FC),
    ("diagnostics", "umax"): ("a k", "largest node speed", _FC),
    ("diagnostics", "sawtooth"): ("1", "grid-scale (Nyquist) content of the node loops / loop size", _FC),
    ("diagnostics", "centroid"): ("a", "volume centroid", ("frame", "capsule", "component")),
    ("diagnostics", "centroid_velocity"): ("a k", "velocity of the volume centroid, (1/V) int x (u.n) dA",
                                           ("frame", "capsule", "component")),
    ("diagnostics", "Sxy_set"): ("1", "several capsules: the sum of their Sigma_xy / Sigma^S_xy (the particle stress "
                                 "of the set)", ("frame",)),
    ("diagnostics", "N1_set"): ("1", "several capsules: the sum of their N1", ("frame",)),
    ("diagnostics", "N2_set"): ("1", "several capsules: the sum of their N2", ("frame",)),
    ("diagnostics", "gmres_iterations"): ("1", "lambda != 1: mean GMRES iterations per double-layer solve since the "
                                          "previous frame (numerics.gmres_solver warp: whole GMRES(12) cycles, "
                                          "12, 24, ...; scipy: its inner iterations)", ("frame",)),
    ("diagnostics", "gmres_residual"): ("1", "lambda != 1: relative residual of the last solve", ("frame",)),
    ("diagnostics", "eta_r"): ("1", "periodic box, output.stresslet: the relative viscosity 1 + Sigma^p_xy / (mu k), "
                               "Sigma^p = (1/V_box) sum int x Delta f dS", ("frame",)),
    ("diagnostics", "N1_bulk"): ("mu k", "periodic box, output.stresslet: Sigma^p_xx - Sigma^p_yy", ("frame",)),
    ("diagnostics", "N2_bulk"): ("mu k", "periodic box, output.stresslet: Sigma^p_yy - Sigma^p_zz", ("frame",)),
    ("diagnostics", "phi"): ("1", "periodic box, output.stresslet: the capsules' discrete volume / the box's", ("frame",)),
    ("diagnostics", "min_area_ratio"): ("1", "smallest triangle area / its unstressed area", _FC),
    ("diagnostics", "min_normal_cos"): ("1", "smallest cosine between a triangle's normal and its nodes' "
                                        "normals (< 0: folded)", _FC),
    ("diagnostics", "aspect_growth"): ("1", "largest growth of a triangle's aspect ratio", _FC),
    ("diagnostics", "min_area_ratio_refined"): ("1", "energy forces on a refined membrane: smallest area / unstressed "
                                                "area of the refined triangles the energy is summed over", _FC),
    ("diagnostics", "min_normal_cos_refined"): ("1", "energy forces on a refined membrane: min_normal_cos of the refined "
                                                "triangles", _FC),
    ("diagnostics", "T_max"): ("mu k a", "largest principal tension", _FC),
    ("diagnostics", "gap"): ("a", "several capsules: the smallest distance from a capsule's nodes to another capsule's "
                             "surface", _FC),
    ("diagnostics", "bending_energy"): ("mu k a^3", "membrane.bending > 0: the Helfrich energy E_b per capsule", _FC),
    ("diagnostics", "T_min"): ("mu k a", "smallest principal tension of the energy's triangles (< 0: compressed)", _FC),
    ("diagnostics", "compressed_area"): ("1", "wrinkling indicator: fraction of the membrane area with a negative "
                                         "principal tension", _FC),
    ("diagnostics", "thickness_min"): ("h", "smallest reduced thickness h'/h = 1/(l1 l2)", _FC),
    ("diagnostics", "Sxy"): ("Sigma^S", "Sigma_xy of the trace-free particle stress (2.15) / Sigma^S_xy", _FC),
    ("diagnostics", "N1"): ("Sigma^S", "(Sigma_xx - Sigma_yy) / Sigma^S_xy", _FC),
    ("diagnostics", "N2"): ("Sigma^S", "(Sigma_yy - Sigma_zz) / Sigma^S_xy", _FC),
    ("diagnostics", "stresslet_asym"): ("1", "|A - A^T| / |A| of the load's first moment", _FC),
    ("diagnostics", "stresslet_AB"): ("1", "|A - B| / |B|: the particle stress from the load (A) against the "
                                      "area integral of the tensions (B)", _FC),
    ("diagnostics", "intrinsic_viscosity"): ("1", "[mu] = (5/2) Sigma_xy / Sigma^S_xy", _FC),
    ("diagnostics", "T_prime"): ("1", "reduced tank-treading period k T / (4 pi) from the trace velocity", _FC),
    ("diagnostics", "u_t_mean"): ("a k", "mean tangential speed around the trace", _FC),
    ("diagnostics", "dt"): ("1/k", "every accepted time step", ("step",)),
    ("diagnostics", "dt_step"): ("1", "step number of each dt (1-based)", ("step",)),
    # --- frames: one row per frame
    ("frames", "t"): ("1/k", "time k t of the frame", ("frame",)),
    ("frames", "x"): ("a", "node positions", _FNC),
    ("frames", "T_max"): ("mu k a", "larger principal tension per node", ("frame", "node")),
    ("frames", "T_min"): ("mu k a", "smaller principal tension per node", ("frame", "node")),
    ("frames", "T_max_dir"): ("1", "unit direction of T_max", _FNC),
    ("frames", "stretch"): ("1", "principal stretches l1 >= l2", ("frame", "node", "principal")),
    ("frames", "thickness"): ("h", "reduced thickness h'/h = 1/(l1 l2)", ("frame", "node")),
    ("frames", "curvature"): ("1/a", "membrane.bending > 0: the discrete mean curvature 2H per node (2 on the unit "
                              "sphere)", ("frame", "node")),
    ("frames", "bending_moment"): ("mu k a^2", "membrane.bending > 0: the isotropic bending moment kappa (2H - c0) "
                                   "per node", ("frame", "node")),
    ("frames", "trace_xy"): ("a", "trace points in the mid-plane (one per meridian; geodesic: mesh.trace_resample per meridian of a latlong grid of as many nodes)", ("frame", "trace_point", "xy")),
    ("frames", "trace_angle"): ("rad", "meridional angle of each trace point about the trace centroid",
                                ("frame", "trace_point")),
    ("frames", "trace_ut"): ("a k", "tangential velocity along the trace (counterclockwise)", ("frame", "trace_point")),
    ("frames", "trace_T1"): ("mu k a", "tension along the trace t.T.t", ("frame", "trace_point")),
    ("frames", "trace_T2"): ("mu k a", "tension normal to the xy-plane e_z.T.e_z", ("frame", "trace_point")),
    ("frames", "trace_thickness"): ("h", "reduced thickness along the trace", ("frame", "trace_point")),
    ("frames", "stresslet"): ("mu k a^3", "particle stress (2.15) from the load, int Delta f x dS (A)",
                              ("frame", "capsule", "i", "j")),
    ("frames", "stresslet_tension"): ("mu k a^3", "particle stress as the area integral of the tensions (B)",
                                      ("frame", "capsule", "i", "j")),
    ("frames", "marker_angle"): ("rad", "angle of each tank-treading marker about the trace centroid",
                                 ("frame", "marker")),
    # --- checkpoint: the State at every frame
    ("checkpoint", "x"): ("a", "node positions", _FNC),
    ("checkpoint", "u"): ("a k", "interface velocity at the checkpoint's positions", _FNC),
    # --- mesh: static
    ("mesh", "X"): ("a", "unstressed node positions", ("node", "component")),
    ("mesh", "triangles"): ("1", "quadrature triangles (both splits of every quadrilateral, weights tri_weight): "
                            "node indices, counterclockwise about the outward normal", ("triangle", "corner")),
    ("mesh", "tri_weight"): ("1", "quadrature weight of each triangle (1/2 in a quadrilateral, 1 at a pole)",
                             ("triangle",)),
    ("mesh", "cells"): ("1", "a triangulation covering each surface once (for viewers): node indices",
                        ("cell", "corner")),
    ("mesh", "elements"): ("1", "grid elements: quadrilaterals, pole triangles ending in -1", ("element", "vertex")),
    ("mesh", "node_capsule"): ("1", "capsule index of each node", ("node",)),
    ("mesh", "capsule_node_start"): ("1", "first node of each capsule, and the node count", ("capsule_edge",)),
    ("mesh", "capsule_tri_start"): ("1", "first triangle of each capsule, and the triangle count", ("capsule_edge",)),
    ("mesh", "family"): ("1", "mesh family of each capsule (capsule.mesh)", ("capsule",)),
    ("mesh", "grid"): ("1", "N, M of each capsule's latlong grid (0, 0 for another family)", ("capsule", "grid_index")),
    ("mesh", "subdivisions"): ("1", "subdivisions of each geodesic capsule (0 for another family)", ("capsule",)),
    ("mesh", "meridians"): ("1", "node indices along each meridian, pole to pole", ("meridian", "meridian_point")),
    ("mesh", "node"): ("1", "node index (dimension scale)", ("node",)),
    ("mesh", "capsule"): ("1", "capsule index (dimension scale)", ("capsule",)),
    ("mesh", "component"): ("1", "vector component (dimension scale)", ("component",)),
}


def _checkpoint_scalars():
    from .state import SCALARS

    return {("checkpoint", k): (u, d, ("frame",)) for k, (u, d) in SCALARS.items()}


DATASETS.update(_checkpoint_scalars())

_SUFFIX = re.compile(r"^(.*)_(\d+)$")


def describe(group: str, name: str):
    """(units, description, dims, suffix) of a dataset; suffix "_c" for a per-capsule dataset of
    several capsules (its per-capsule dims carry it too). KeyError for a dataset not in the layout."""
    if (group, name) in DATASETS:
        return (*DATASETS[(group, name)], "")
    m = _SUFFIX.match(name)
    if m and (group, m.group(1)) in DATASETS:
        units, desc, dims = DATASETS[(group, m.group(1))]
        sfx = "_" + m.group(2)
        shared = {"frame", "capsule", "node", "component", "step", "xy", "i", "j"}
        return units, f"{desc} (capsule {m.group(2)})", tuple(d if d in shared else d + sfx for d in dims), sfx
    raise KeyError(f"/{group}/{name} is not in the run-file layout (warpcapsule/layout.py)")
