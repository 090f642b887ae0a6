"""Adaptive refinement by T5/T6, and the recorded transformations (docs/MATH.md 6).

:class:`Transformation` and :func:`apply_transformation` live in
:mod:`simplex_addon.core.topology` (beside the editor that records them) and
are re-exported here.

A :class:`Transformation` is what a :class:`~simplex_addon.core.topology.MeshEditor`
recorded: primitive operators T1..T4 with the arguments to replay them (in
editor ids, stable under the sequence) and to invert them. Its inverse is the
reversed list with ``Inv(1)=2, Inv(2)=1, Inv(3)=4, Inv(4)=3``; T5/T6 and the
equalising splits of a T3 appear as their primitive steps, tagged by
``Operation.group``.

Adaptive refinement (:func:`adapt_resolution`, :func:`adapt`) applies T5
where a per-node criterion is high and T6 where it is low, and returns what it
did as a Transformation.
"""

from __future__ import annotations

import numpy as np

from .errors import ParameterError, TopologyError
from .geometry import local_geometry
from .mesh import SimplexMesh
from .topology import MeshEditor, Transformation, apply_transformation

__all__ = [
    "Transformation",
    "apply_transformation",
    "refinement_criterion",
    "adapt_resolution",
    "adapt",
]


def refinement_criterion(points, neighbors, alive=None) -> np.ndarray:
    """Dimensionless local under-resolution: ``|H| * l`` per node.

    ``H = sin(phi) / r`` is the mean curvature (docs/MATH.md 2) and ``l`` the
    mean length of the node's three edges, so the value is roughly the angle
    (radians) the surface turns over one edge: independent of scale, large
    where the mesh is coarse for its curvature.

    Parameters
    ----------
    points : (n, 3) float64
    neighbors : (n, 3) int
    alive : (n,) bool, optional
        Rows to evaluate; others get 0.

    Returns
    -------
    (n,) float64
        Non-finite values (degenerate neighbour triangles) are reported as 0.
    """
    p = np.asarray(points, dtype=np.float64)
    nb = np.asarray(neighbors)
    with np.errstate(all="ignore"):
        g = local_geometry(p, nb)
        lengths = np.linalg.norm(p[nb] - p[:, None, :], axis=2).mean(axis=1)
        c = np.abs(g.mean_curvature) * lengths
    c = np.where(np.isfinite(c), c, 0.0)
    if alive is not None:
        c = np.where(alive, c, 0.0)
    return c


def adapt_resolution(
    editor: MeshEditor,
    refine_above: float,
    coarsen_below: float | None = None,
    *,
    residual=None,
    max_operations: int | None = None,
    include_ends: bool = False,
) -> Transformation:
    """One pass of adaptive refinement: T5 where the criterion is high, T6 where low.

    Parameters
    ----------
    editor : MeshEditor
        Edited in place.
    refine_above : float
        Faces with a node whose criterion exceeds this are refined (T5), the
        highest first.
    coarsen_below : float, optional
        Faces all of whose nodes are below this are removed (T6), the lowest
        first; faces next to an edit of this pass are left for the next pass.
        None: no coarsening.
    residual : (editor.n_node_ids,) array-like of float, optional
        Per-node criterion by editor id (e.g. a fitting residual); default
        :func:`refinement_criterion` on the current positions.
    max_operations : int, optional
        Stop after this many T5 + T6.
    include_ends : bool
        Also refine / coarsen end faces.

    Returns
    -------
    Transformation
        The steps applied in this pass (also appended to ``editor.log``).

    Raises
    ------
    ParameterError
        ``coarsen_below >= refine_above``, or a residual of the wrong length.
    """
    if coarsen_below is not None and coarsen_below >= refine_above:
        raise ParameterError(f"coarsen_below ({coarsen_below}) must be smaller than refine_above ({refine_above})")
    n = editor.n_node_ids
    alive = editor.alive_nodes()
    if residual is None:
        crit = refinement_criterion(editor.points, editor.neighbors, alive)
    else:
        crit = np.asarray(residual, dtype=np.float64).ravel()
        if len(crit) != n:
            raise ParameterError(f"residual has {len(crit)} values; the editor has {n} node ids")
        crit = np.where(alive & np.isfinite(crit), crit, 0.0)
    nf = editor.n_face_ids
    cf = editor.corner_faces
    ids = np.flatnonzero(alive)
    fmax = np.full(nf, -np.inf)
    fmin = np.full(nf, np.inf)
    np.maximum.at(fmax, cf[ids].ravel(), np.repeat(crit[ids], 3))
    np.minimum.at(fmin, cf[ids].ravel(), np.repeat(crit[ids], 3))
    ok_face = editor.alive_faces().copy()
    if not include_ends:
        ok_face &= ~editor.face_is_end
    budget = np.inf if max_operations is None else int(max_operations)
    start = len(editor.log)
    done = 0
    refine = np.flatnonzero(ok_face & (fmax > refine_above))
    refine = refine[np.argsort(-fmax[refine], kind="stable")]
    for f in refine:
        if done >= budget:
            break
        try:
            editor.refine_face(int(f))
            done += 1
        except TopologyError:
            continue
    if coarsen_below is not None and done < budget:
        n_before = n
        touched = np.zeros(editor.n_node_ids, dtype=bool)
        touched[n_before:] = True  # nodes made by this pass's refinement
        for rec in editor.log[start:]:
            touched[rec.args["edge1"] + rec.args["edge2"]] = True
        coarse = np.flatnonzero(ok_face[:nf] & (fmin < coarsen_below) & (fmax < coarsen_below))
        coarse = coarse[np.argsort(fmax[coarse], kind="stable")]
        for f in coarse:
            if done >= budget:
                break
            f = int(f)
            if not editor.is_face(f):
                continue
            ring = editor.face_nodes(f)
            if touched[ring].any():
                continue
            try:
                rec = editor.coarsen_face(f)
            except TopologyError:
                continue
            done += 1
            touched[rec.undo["edge1"] + rec.undo["edge2"]] = True
    return Transformation(list(editor.log[start:]))


def adapt(
    mesh: SimplexMesh,
    refine_above: float,
    coarsen_below: float | None = None,
    *,
    residual=None,
    passes: int = 1,
    max_operations: int | None = None,
    include_ends: bool = False,
):
    """Adaptive refinement of a mesh (one-shot form of :func:`adapt_resolution`).

    Parameters
    ----------
    mesh : SimplexMesh
    refine_above, coarsen_below : float
        See :func:`adapt_resolution`.
    residual : (n,) array-like of float, optional
        Per-node criterion for the first pass (later passes use the curvature
        criterion, since the residual is not known at new nodes).
    passes : int
        Repeat; each pass re-evaluates the criterion.

    Returns
    -------
    mesh : SimplexMesh
    transformation : Transformation
    id_map : IdMap
        From ``mesh`` to the result.

    Raises
    ------
    ParameterError
    """
    if passes < 1:
        raise ParameterError(f"passes must be at least 1; got {passes}")
    ed = MeshEditor(mesh)
    total = Transformation()
    for k in range(passes):
        left = None if max_operations is None else max_operations - len(total)
        if left is not None and left <= 0:
            break
        step = adapt_resolution(
            ed,
            refine_above,
            coarsen_below,
            residual=residual if k == 0 else None,
            max_operations=left,
            include_ends=include_ends,
        )
        total = total + step
        if not len(step):
            break
    out, id_map = ed.to_mesh()
    return out, total, id_map
