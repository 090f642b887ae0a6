"""The evolution of a coarse-to-fine fit, expressed at its final resolution.

A fit (:func:`.fitting.fit`) runs at increasing icosphere resolutions, so the
states it records (``record_every``) have different node counts. To bake them
as shape keys of one mesh, every state is lifted to the final resolution the
way :func:`.fitting.transfer_to_finer` moves a fit from one stage to the next:
back to its triangle mesh through the exact inverse of the dual, then through
the sphere parametrisation onto the finer icosphere, then dual again.

The per-resolution parts (the inverse-dual factorisation, the finer vertices'
barycentric coordinates on the coarse icosphere) depend only on the
resolutions, so they are computed once and reused for every state.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix, identity
from scipy.sparse.linalg import splu

from .convert import face_centers, from_triangles
from .errors import ParameterError
from .fitting import TRANSFER_CENTERS, FoldRelaxer, MeshTarget, _icosphere

__all__ = ["StateLifter", "lift_fit_states"]


class StateLifter:
    """Maps node positions of an icosphere dual of subdivision ``cs`` to one of ``fs >= cs``.

    Parameters
    ----------
    coarse_subdivisions, fine_subdivisions : int
    centers : {"inverse", "centroid", "sphere"}
        The coarse triangle mesh's vertices, as in :func:`.fitting.transfer_to_finer`.

    Notes
    -----
    With ``cs == fs`` the positions are returned unchanged.
    """

    def __init__(self, coarse_subdivisions: int, fine_subdivisions: int, centers: str = "inverse"):

        cs, fs = int(coarse_subdivisions), int(fine_subdivisions)
        if fs < cs:
            raise ParameterError(f"fine subdivisions ({fs}) must be at least the coarse ones ({cs})")
        if centers not in TRANSFER_CENTERS:
            raise ParameterError(f"unknown transfer centers {centers!r}; choose {', '.join(TRANSFER_CENTERS)}")
        self.cs, self.fs, self.centers = cs, fs, centers
        if cs == fs:
            return
        cv, cf = _icosphere(cs)
        coarse = from_triangles(cv, cf)
        self._coarse = coarse
        n, m = coarse.n_nodes, len(cv)
        # node i is the centroid of coarse triangle i: A (n x m) averages its 3 vertices
        A = csr_matrix((np.full(3 * n, 1.0 / 3.0), (np.repeat(np.arange(n), 3), cf.ravel())), shape=(n, m))
        AtA = (A.T @ A).tocsc()
        reg = 1e-9 * AtA.diagonal().mean()  # the Tikhonov term of convert._inverse_centers
        self._A_T = A.T.tocsr()
        self._reg = reg
        self._lu = splu((AtA + reg * identity(m, format="csc")).tocsc(), permc_spec="MMD_AT_PLUS_A")
        self._cf = cf
        fv, ff = _icosphere(fs)
        _, _, tri, bary = MeshTarget(cv, cf).closest(fv, return_triangles=True)
        self._tri, self._bary = tri, bary
        self._fine_faces = ff
        fine = from_triangles(fv, ff)
        self.n_fine = fine.n_nodes

    def lift(self, points) -> np.ndarray:
        """(n_fine, 3) float64: the state ``points`` (coarse nodes) at the fine resolution."""
        p = np.asarray(points, dtype=np.float64)
        if self.cs == self.fs:
            return p.copy()
        t = self._cf
        if self.centers != "inverse":  # coarse vertices at the faces' centres (face j is vertex j)
            verts = face_centers(self._coarse, self.centers, points=p)
        else:
            # coarse vertex positions whose triangle centroids are the nodes (exact inverse dual)
            cen = np.zeros((len(self._A_T.indptr) - 1, 3))
            np.add.at(cen, t.ravel(), np.repeat(p, 3, axis=0))
            cen /= np.bincount(t.ravel(), minlength=len(cen))[:, None]
            verts = self._lu.solve(self._A_T @ p + self._reg * cen)
        fine_verts = np.einsum("ij,ijk->ik", self._bary, verts[t[self._tri]])
        ft = self._fine_faces
        return (fine_verts[ft[:, 0]] + fine_verts[ft[:, 1]] + fine_verts[ft[:, 2]]) / 3.0


def lift_fit_states(states, stage_subdivisions, adapt_maps=None, transfers=None, relax_on=None) -> np.ndarray:
    """Every recorded fit state at the last stage's resolution.

    Parameters
    ----------
    states : list of (stage_index, step, (n_s, 3) points)
        ``FitResult.states``.
    stage_subdivisions : sequence of int
        Icosphere subdivision of each stage, in stage order.
    adapt_maps : dict of int to map, optional
        ``FitResult.adapt_maps`` (:class:`~.fitting.RefinementMap`, or any
        ``(n_after, n_before)`` operand of ``@`` with a ``shape``, e.g. its
        ``linear`` matrix): the adaptive stages (the last ones of a fit, each
        refining the mesh before it). A state of an icosphere stage is lifted
        to the last icosphere stage's resolution, then carried through every
        adaptive stage's map (its T5 nodes on the curved surface through the
        edges they split, placed on this state as the fit placed them on its
        own result; its T6 nodes dropped); a state of an adaptive stage
        through the maps of the adaptive stages after it.
    transfers : sequence of str, optional
        Each stage's ``FitStage.transfer`` (default all ``"inverse"``): a
        state is lifted the way the fit moved out of its stage.
    relax_on : SimplexMesh, optional
        The final structure (``FitResult.mesh``): every lifted state's folded
        nodes are taken out on it (:class:`~.fitting.FoldRelaxer`, the faces
        round them matched to regular polygons), so each baked state is a
        surface without folds. The states' shapes are the fit's elsewhere.

    Returns
    -------
    (k, n, 3) float64

    Raises
    ------
    ParameterError
        No states, or a state whose node count does not fit its stage.
    """
    if not states:
        raise ParameterError("no recorded states to lift (run the fit with record_every > 0)")
    subs = list(stage_subdivisions)
    maps = dict(adapt_maps or {})
    last_stage = max(s for s, _, _ in states)
    icosphere_stages = [i for i in range(len(subs)) if i not in maps and i <= last_stage]
    last = subs[max(icosphere_stages)] if icosphere_stages else subs[0]
    lifters = {}
    out = []
    for si, step, pts in states:  # dozens of states; each lift is vectorised
        cs = subs[si]
        p = np.asarray(pts, dtype=np.float64)
        if si not in maps:
            if len(p) != 20 * 4**cs:
                raise ParameterError(
                    f"state of stage {si} step {step} has {len(p)} nodes; subdivision {cs} has {20 * 4**cs}"
                )
            how = "inverse" if transfers is None or si + 1 >= len(subs) else transfers[si + 1]
            if (cs, how) not in lifters:
                lifters[cs, how] = StateLifter(cs, last, how)
            p = lifters[cs, how].lift(p)
        elif len(p) != maps[si].shape[0]:
            raise ParameterError(
                f"state of adaptive stage {si} step {step} has {len(p)} nodes; the stage's mesh has {maps[si].shape[0]}"
            )
        for j in sorted(k for k in maps if si < k <= last_stage):
            p = maps[j] @ p
        out.append(p)
    out = np.stack(out)
    if relax_on is not None:
        if out.shape[1] != relax_on.n_nodes:
            raise ParameterError(
                f"relax_on has {relax_on.n_nodes} nodes; the lifted states have {out.shape[1]} (the fit's final mesh?)"
            )
        relax = FoldRelaxer(relax_on)
        for i in range(len(out)):
            out[i] = relax(out[i])[0]
    return out
