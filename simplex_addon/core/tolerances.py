"""Tolerances shared by the core, in one place (no magic epsilons in the code).

All are relative to the extent ``L`` of the mesh (the largest side of the
bounding box of the vertices in use), so results do not depend on units.
"""

#: A triangle whose doubled area ``|(b - a) x (c - a)|`` is at most
#: ``ZERO_AREA * L**2`` has no area. Round-off of a cross product of unit-size
#: vectors is ~1e-16, so 1e-12 flags true slivers only.
ZERO_AREA = 1e-12

#: Two boundary vertices closer than ``COINCIDENT * L`` are the same point left
#: unwelded (a seam), not two points.
COINCIDENT = 1e-9
