"""Warp kernels of warpcapsule (installed as `warpcapsule.kernels`).

One module per piece of physics, each opening with the seed equations it implements:
  common        precision-parametrised types, strain-energy laws (2.9-2.14), the Stokeslet (2.2)
  membrane      deformation gradients and tensions (2.5-2.10); energy-consistent nodal forces
  traction      traction jumps (2.3-2.4, 3.3); load density of the energy-consistent scheme
  single_layer  single-layer potential (2.1, 3.1-3.7)
  advect        marker advection and five-point smoothing (§3)
Every module exposes `build(scalar)` (kernels for wp.float64 or wp.float32) and thin `launch_*`
wrappers; nothing here knows about scenes, files or time.
"""
