"""Topology operators T1..T6 on an editable simplex mesh (docs/MATH.md 1, 6).

:class:`MeshEditor` holds the mesh in capacity-backed arrays (doubled when
full) with tombstones for deleted nodes and faces, so every operator is a
local edit: O(size of the faces it touches), never a rebuild. Dead ids are
never handed out again by fresh allocations, which makes every id stable
under a recorded sequence; an inverse operator may *resurrect* the exact
ids its forward operator deleted, so undoing a transformation gives back
the original arrays, not just an isomorphic mesh. :meth:`MeshEditor.to_mesh`
compacts once at the end and returns a :class:`SimplexMesh` plus an
:class:`IdMap` from the ids before to the ids after.

Conventions (mesh.py): corner ``k`` of node ``i`` lies between neighbour
slots ``k`` and ``k + 1``; walking a face counter-clockwise from corner
``(i, k)`` goes to ``neighbors[i, k]``. So at the corner of ``i`` in face
``f``, slot ``k`` holds ``i``'s successor in ``f`` and slot ``k + 1`` its
predecessor.

Operators
---------
- **T1** :meth:`MeshEditor.remove_edge` ``(A, B)``: delete A and B; A's two
  other neighbours are linked together, and B's. The two faces along A-B
  merge, the faces at A's and B's far corners lose one node each. (The
  spec's wording "link a1-b1 and a2-b2" would instead merge the two far
  faces; only the a1-a2 / b1-b2 linking is the inverse of T2 and matches the
  face counts it states, so that is what is implemented.)
- **T2** :meth:`MeshEditor.split_face`: a new node on each of two edges of
  a face, linked; the face splits in two.
- **T3** :meth:`MeshEditor.join_faces`: handle creation or fusion of two
  faces of equal size (:meth:`MeshEditor.join_faces_equalized` equalises
  sizes first with recorded T2s).
- **T4** :meth:`MeshEditor.cut_contour`: cut along a zig-zag contour (the
  inverse of T3); :meth:`MeshEditor.cut_cycle` cuts along any closed path, made a
  zig-zag by recorded T2s first.
- :meth:`MeshEditor.merge_faces`: a patch of faces merged into one by recorded T1s (a
  membrane removed before a T3 joins its rim).
- **T5** :meth:`MeshEditor.refine_face`: a face is duplicated (split into
  two) by one T2 across two roughly opposite edges.
- **T6** :meth:`MeshEditor.coarsen_face`: a face is removed (merged into a
  neighbour) by one T1 on one of its edges.

Every applied operator is appended to :attr:`MeshEditor.log` as an
:class:`Operation` holding the arguments to replay it *and* to invert it.


Layout
------
- :mod:`.records`: :class:`Operation` and :class:`IdMap`, what an edit records and returns;
- :mod:`.editor`: :class:`MeshEditor` (storage, queries, replay, compaction, check) and
  :class:`Transformation`, the ordered log it records;
- :mod:`.euler` (T1, T2), :mod:`.handles` (T3, T4), :mod:`.resolution` (T5, T6): the
  operators, functions of the editor bound to it as its methods;
- :mod:`.cycles`: a Z2 cohomology basis by tree-cotree and the shortest non-separating cycle
  (a handle's thinnest loop, where a T4 removes it).

Adaptive refinement (a T5/T6 policy) lives in :mod:`simplex_addon.core.transform`.
"""

from __future__ import annotations

from .cycles import cycle_classes, edge_classes, homology_basis, shortest_nonseparating_cycle
from .editor import MeshEditor, Transformation, apply_transformation
from .records import INVERSE_KIND, OP_NAMES, IdMap, Operation, fill_created

__all__ = [
    "IdMap",
    "MeshEditor",
    "Operation",
    "Transformation",
    "apply_transformation",
    "INVERSE_KIND",
    "OP_NAMES",
    "fill_created",
    "cycle_classes",
    "edge_classes",
    "homology_basis",
    "shortest_nonseparating_cycle",
]
