"""warpcapsule: liquid capsules enclosed by elastic membranes in Stokes flow (boundary elements, Warp).

Reproduces Pozrikidis (1995), J. Fluid Mech. 297, 123-152, and goes beyond it. Names from the paper:
G = mu k a / (E h) (dimensionless shear rate), D_xy (Taylor deformation of the xy-trace), lam
(viscosity ratio), theta (inclination), Sigma (particle stress tensor).
"""

import os as _os

__version__ = "0.1.0"

import warp as _wp

_wp.config.log_level = _wp.LOG_WARNING
_wp.config.enable_backward = False
if _os.environ.get("WARPCAPSULE_VERBOSE"):
    _wp.config.log_level = _wp.LOG_INFO
