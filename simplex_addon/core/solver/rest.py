"""Rest shapes (shape memory) and the curvature-continuity averaging matrix."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError
from ..geometry import local_geometry
from .params import _check_range

__all__ = ["RestShape", "capture_rest_shape", "averaging_matrix"]


@dataclass(frozen=True)
class RestShape:
    """A shape free of position, orientation and scale (docs/MATH.md 7).

    Attributes
    ----------
    eps : (n, 3) float64
        Metric parameters of every node (rows sum to 1).
    phi : (n,) float64
        Simplex angles.
    points : (n, 3) float64, optional
        A copy of the shape the parameters were read from (any similar copy
        gives the same rest shape). With it, shape memory pulls every node
        to the goal of its rotation-fitted stars (:mod:`.shape_memory`),
        which holds any shape exactly and stably; without it (a rest shape
        given by parameters only) the paper's ``(eps*, phi*)`` targets are
        used, exact only where every foot lies inside its circumcircle.
    ratio : (n,) float64, optional
        Signed height ratio ``h / r``: free of position, orientation and
        scale like ``phi`` and, unlike ``phi``, one-to-one in the height
        even where ``d > r`` (docs/MATH.md 7a). Recorded with the points.
    """

    eps: np.ndarray
    phi: np.ndarray
    points: np.ndarray | None = None
    ratio: np.ndarray | None = None

    def __post_init__(self):
        if self.points is not None:
            object.__setattr__(self, "points", np.array(self.points, dtype=np.float64).reshape(-1, 3))


def _ring_neighbourhood(neighbors: np.ndarray, s: int) -> sp.csr_matrix:
    n = len(neighbors)
    rows = np.repeat(np.arange(n), 3)
    adj = sp.csr_matrix((np.ones(3 * n, dtype=np.float64), (rows, neighbors.ravel())), shape=(n, n))
    reach = adj.copy()
    for _ in range(s - 1):
        reach = reach + reach @ adj
        reach.data[:] = 1.0
    reach = reach.tocsr()
    reach.setdiag(0.0)
    reach.eliminate_zeros()
    reach.data[:] = 1.0
    return reach


def averaging_matrix(neighbors, rigidity: int = 1) -> sp.csr_matrix:
    """Row-stochastic matrix averaging over each node's ``s``-neighbourhood.

    Parameters
    ----------
    neighbors : (n, 3) array-like of int
    rigidity : int in [1, 10]
        ``s``: nodes at graph distance ``1 .. s`` (the node itself excluded).

    Returns
    -------
    scipy.sparse.csr_matrix, (n, n) float64
        ``(A @ phi)[i]`` is the mean of ``phi`` over node ``i``'s neighbourhood.

    Raises
    ------
    ParameterError
        ``rigidity`` outside [1, 10].
    """
    s = _check_range("rigidity", rigidity, 1, 10, integer=True)
    nb = np.asarray(neighbors, dtype=np.int64).reshape(-1, 3)
    m = _ring_neighbourhood(nb, s)
    counts = np.diff(m.indptr)
    m.data = (1.0 / np.repeat(counts, counts)).astype(np.float64)
    return m


def _node_geometry(points, neighbors):
    return local_geometry(points, neighbors)


def capture_rest_shape(mesh_or_points, neighbors=None) -> RestShape:
    """Record the current shape's ``(eps, phi)`` as a rest shape.

    Parameters
    ----------
    mesh_or_points : SimplexMesh or (n, 3) array-like of float
    neighbors : (n, 3) array-like of int, optional
        Needed when points are given.

    Returns
    -------
    RestShape
        Its parameters (``eps``, ``phi``, ``h / r``) are invariant under
        rotation, translation and uniform scaling of the input; the points
        are kept as the copy shape memory matches its stars to.

    Raises
    ------
    ParameterError
        Points given without neighbours, or shapes that disagree, or nodes
        whose neighbour triangle is degenerate (no angle can be recorded).
    """
    if neighbors is None:
        if not hasattr(mesh_or_points, "neighbors"):
            raise ParameterError("capture_rest_shape needs neighbors when given bare points")
        points, neighbors = mesh_or_points.points, mesh_or_points.neighbors
    else:
        points = mesh_or_points
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    nb = np.asarray(neighbors).reshape(-1, 3)
    if len(p) != len(nb):
        raise ParameterError(f"points and neighbors disagree: {len(p)} points, {len(nb)} neighbour rows")
    with np.errstate(all="ignore"):
        g = _node_geometry(p, nb)
    bad = ~(np.isfinite(g.phi) & np.isfinite(g.eps).all(axis=1))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ParameterError(
            f"cannot record a rest shape: {int(bad.sum())} nodes have degenerate neighbour "
            f"triangles (first: node {i}, neighbours {nb[i].tolist()})"
        )
    return RestShape(eps=g.eps.copy(), phi=g.phi.copy(), points=p.copy(), ratio=g.heights / g.radii)
