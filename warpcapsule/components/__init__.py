"""Components of the velocity pipeline, each under a name in its registry (warpcapsule/registry.py):

  forces.FORCES           seed, energy                  positions -> load density and sources
  far_field.FAR_FIELDS    direct, tiled                 sources -> regular-rule single layer at the nodes
  near_field.NEAR_FIELDS  seed, self                    near-singular corrections; assembles u
  constraint              VolumeConstraint              dV/dt = 0 per capsule
  solve.SOLVES            explicit                      the composition (lambda = 1)

Every component owns its device arrays (allocated once) and exposes `outputs` by name.
"""

from .constraint import VolumeConstraint
from .far_field import FAR_FIELDS
from .forces import FORCES
from .near_field import NEAR_FIELDS
from .solve import SOLVES

__all__ = ["FORCES", "FAR_FIELDS", "NEAR_FIELDS", "SOLVES", "VolumeConstraint"]
