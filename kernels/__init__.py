"""Warp kernels of warpcapsule (installed as `warpcapsule.kernels`).

One module per piece of physics, each opening with the seed equations it implements:
  common        precision-parametrised types, strain-energy laws (2.9-2.14), the Stokeslet (2.2)
  membrane      deformation gradients and tensions (2.5-2.10); energy-consistent nodal forces
  traction      traction jumps (2.3-2.4, 3.3); load density of the energy-consistent scheme
  single_layer  single-layer potential (2.1, 3.1-3.7)
  advect        marker advection and five-point smoothing (§3)
  far_field     the all-pairs regular rule of the single layer (3.1-3.5), direct and tiled
  bending       the Helfrich energy (Meyer et al. cotangent curvature), its adjoint forces and the
                Gauss-Newton matvec of the stabilized bending step (issue 15)
  contact       the gap between capsules and the optional repulsion (issue 16)
  cross_near    the subdivided single layer between capsules near contact (issue 16)
  health        the run's fatal-condition reductions
  laws          the strain-energy laws' kernels (the registry of warpcapsule/laws.py)
  ewald         the periodic Stokeslet's real-space part on a sheared lattice (issue 17)
Every module exposes `build(scalar)` (kernels for wp.float64 or wp.float32) and thin `launch_*`
wrappers; nothing here knows about scenes, files or time.
"""
