"""Measures of a posed mesh, from positions alone: folds, the crease's bisection, smoothness.

These do not use the code that poses (:mod:`.joints`): each rigid part's
motion is fitted from its nodes' positions (Kabsch), and the checks compare
the posed surface with those fits.

- A node is *folded* when its neighbour triangle (the triangle of its three
  neighbours, whose normal is the node's surface normal) points against its
  region's rigid motion (a region of fewer than four nodes, an island between
  two bands, has its motion fitted with the ring round it): ``n_posed . (R n_rest) < 0``, with ``R`` the fitted
  rotation of its rigid part (fitted on the part's nodes that are not next to a
  band where there are four or more: the smooth relaxation may bend that junction
  ring, and on a short tip of 15 nodes, 10 of them junction, moving it by an eighth
  of the limb's radius turned the fit 15 degrees off the joint's turn), or, for a band node, the rotation halfway
  between the fits of the parts either side of its joint (the bisecting
  motion: a band turned by up to 120 degrees has every true normal within
  60 degrees of it). The parts either side are the ones just beyond the band
  (the fixed one found from the reference contour, or, for a widened band that
  takes the contour in, from the nodes just beyond it: down a chain that part
  moves with the joints further in). A node whose normal points against the mean of its
  three neighbours' normals is folded too (a crumple smaller than a region).
- A node already folded at rest (a mesh from a remesher can have a few: their
  neighbour triangle points against their neighbours' normals before any
  joint turns) is not the joint's doing: ``joint_folded`` leaves them out.
- The *bisection error* of a joint is the angle between the posed crease's
  plane normal and the rest one turned by that halfway rotation.
- The *kink* of a joint is how far its band's surface turns away from the
  rigid parts where it meets them: at each band node next to a rigid part,
  the angle between its normal and its rest normal turned by that part's
  fitted rotation (the rigid surface continued one ring into the band). It is
  0 at rest and under any rigid motion; a band that joins its rigid parts with
  continuous tangents keeps it small (of the order of the bend over one ring),
  a band that meets them at a crease shows the crease's angle.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial.transform import Rotation, Slerp

__all__ = ["FoldCheck", "fit_rotation", "neighbour_normals", "plane_normal", "joint_report"]


def neighbour_normals(points, neighbors) -> np.ndarray:
    """Unit normals of every node's neighbour triangle ``(P_N2 - P_N1) x (P_N3 - P_N1)``; (n, 3)."""
    p = np.asarray(points, dtype=np.float64)
    nb = np.asarray(neighbors)
    w = np.cross(p[nb[:, 1]] - p[nb[:, 0]], p[nb[:, 2]] - p[nb[:, 0]])
    return w / np.maximum(np.linalg.norm(w, axis=1, keepdims=True), 1e-300)


def fit_rotation(src, dst) -> np.ndarray:
    """The rotation (3, 3) best taking the centred ``src`` points onto the centred ``dst`` (Kabsch)."""
    a = np.asarray(src, dtype=np.float64)
    b = np.asarray(dst, dtype=np.float64)
    h = (a - a.mean(axis=0)).T @ (b - b.mean(axis=0))
    u, _, vt = np.linalg.svd(h)
    s = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))])
    return vt.T @ s @ u.T


def plane_normal(points, nodes) -> np.ndarray:
    """Newell normal of a closed polygon of nodes (unit)."""
    q = np.asarray(points, dtype=np.float64)[np.asarray(nodes)]
    c = q.mean(axis=0)
    n = np.cross(q - c, np.roll(q, -1, axis=0) - c).sum(axis=0)
    return n / np.linalg.norm(n)


def _angle(x, y) -> float:
    return float(np.degrees(np.arctan2(np.linalg.norm(np.cross(x, y)), float(x @ y))))


class FoldCheck:
    """:func:`joint_report`'s fold test with its rest-side work done once (many poses of one rig).

    The parts' segmentation, the nodes each part's motion is fitted on, the rest normals and the
    nodes folded at rest depend on the topology and the rest positions only;
    :func:`~.joint_range.measured_fold_range` poses one joint at many turns and counts
    ``n_joint_folded`` through :meth:`joint_folded` (:func:`joint_report` uses the same code).

    Parameters
    ----------
    mesh : SimplexMesh
    rest_points : (n, 3) array-like
    joints, regions : sequences of Joint and JointRegions
    """

    def __init__(self, mesh, rest_points, joints, regions):
        p0 = np.asarray(rest_points, dtype=np.float64)
        nb = np.asarray(mesh.neighbors, dtype=np.int64)
        n = len(nb)
        band = np.zeros(n, dtype=bool)
        for reg in regions:
            band |= reg.band
        i = np.repeat(np.arange(n), 3)
        j = nb.ravel()
        ok = ~band[i] & ~band[j]
        _, seg = connected_components(
            csr_matrix((np.ones(int(ok.sum())), (i[ok], j[ok])), shape=(n, n)), directed=False
        )
        seg = np.where(band, -1, seg)
        junction = np.zeros(n, dtype=bool)
        junction[i[band[j]]] = True  # rigid nodes next to a band: the joins a relaxation may bend
        fits = {}
        for s in np.unique(seg[seg >= 0]):
            part = seg == s
            fit = np.flatnonzero(part & ~junction)  # the part's motion from what it moves rigidly
            if len(fit) < 4:
                fit = np.flatnonzero(part)
            while len(fit) < 4:  # an island of a node or two between bands: fit it with its surroundings
                grow = np.zeros(n, dtype=bool)
                grow[fit] = True
                grow[nb[fit].ravel()] = True
                fit = np.flatnonzero(grow)
            fits[int(s)] = fit
        n0 = neighbour_normals(p0, nb)

        def label_of(nodes):
            lab = seg[nodes]
            lab = lab[lab >= 0]
            return int(np.bincount(lab).argmax()) if len(lab) else None

        pairs, sels = [], []
        done = np.zeros(n, dtype=bool)
        mask = seg >= 0
        for jt, reg in zip(joints, regions):
            r_nodes = np.asarray(jt.reference.nodes)
            ref = label_of(r_nodes)
            if reg.band[r_nodes].any():
                # a widened band (Joint.widen) takes in the reference contour: the fixed part is the one
                # just beyond the band on the fixed side (labelled None by the contour's nodes, it was
                # taken as still: wrong where another joint further in moves it)
                inner = np.flatnonzero(~reg.moving_side & ~reg.band & reg.band[nb].any(axis=1))
                ref = label_of(inner) if len(inner) else ref
            outer = reg.moving_side & ~reg.band
            edge = np.flatnonzero(outer & reg.band[nb].any(axis=1))  # beyond this band, not a later one
            mov = label_of(edge) if len(edge) else label_of(np.flatnonzero(outer))
            pairs.append((ref, mov))
            sel = reg.band & ~done
            sels.append(sel)
            done |= reg.band
            mask |= sel
        self.p0, self.nb, self.n, self.band, self.seg, self.fits = p0, nb, n, band, seg, fits
        self.i, self.j = i, j
        self.n0, self.pairs, self.sels, self.mask = n0, pairs, sels, mask
        self.regions = list(regions)
        self.rest_folded = (
            np.einsum("ij,ij->i", n0, n0[nb].mean(axis=1)) < 0
        )  # against itself only the local test bites

    def motions(self, posed_points) -> tuple:
        """Each part's fitted rotation (a dict by part label) and each joint's ``(ra, rb, half)``:
        the fixed and moving parts' rotations and the halfway one between them."""
        p1 = np.asarray(posed_points, dtype=np.float64)
        rot = {s: fit_rotation(self.p0[fit], p1[fit]) for s, fit in self.fits.items()}
        out = []
        for ref, mov in self.pairs:
            ra = rot.get(ref, np.eye(3)) if ref is not None else np.eye(3)
            rb = rot.get(mov, ra) if mov is not None else ra
            half = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([ra, rb])))([0.5]).as_matrix()[0]
            out.append((ra, rb, half))
        return rot, out

    def folded(self, posed_points, n1=None, motions=None) -> np.ndarray:
        """(n,) bool: the nodes folded at ``posed_points`` (see the module's docstring)."""
        p1 = np.asarray(posed_points, dtype=np.float64)
        nb, seg, n0 = self.nb, self.seg, self.n0
        n1 = neighbour_normals(p1, nb) if n1 is None else n1
        rot, joint_motions = self.motions(p1) if motions is None else motions
        expected = np.empty_like(n0)
        for s, r in rot.items():
            sel = seg == s
            expected[sel] = n0[sel] @ r.T
        for sel, (_, _, half) in zip(self.sels, joint_motions):
            expected[sel] = n0[sel] @ half.T
        flipped = self.mask & (np.einsum("ij,ij->i", n1, expected) < 0)
        local = np.einsum("ij,ij->i", n1, n1[nb].mean(axis=1)) < 0
        return flipped | local

    def joint_folded(self, posed_points) -> np.ndarray:
        """(n,) bool: folded at ``posed_points`` but not at rest (``joint_report``'s ``joint_folded``)."""
        return self.folded(posed_points) & ~self.rest_folded


def joint_report(mesh, rest_points, posed_points, joints, regions) -> dict:
    """Folds, bisection errors and roughness of a posed mesh.

    Parameters
    ----------
    mesh : SimplexMesh
    rest_points, posed_points : (n, 3) array-like
    joints, regions : sequences of Joint and JointRegions (only the regions'
        masks and the contours' nodes are used: the topology, not the pose)

    Returns
    -------
    dict
        ``folded`` (n,) bool; ``n_folded``; ``rest_folded`` (n,) bool, the nodes folded at
        rest (the same test on ``rest_points`` against themselves) and ``n_rest_folded``;
        ``joint_folded``, folded now but not at rest, and ``n_joint_folded``; ``bisection_deg`` per joint (the
        crease normal against the halfway motion); ``turn_deg`` per joint (the
        fitted turn of the moving part against the fixed one);
        ``roughness_deg``: the largest angle between the normals of two
        neighbouring band nodes, ``rest_roughness_deg`` the same at rest;
        ``join_roughness_deg`` and ``rest_join_roughness_deg``: the same over the
        band and the ring round it (the band's joins to the rigid parts);
        ``kink_deg`` per joint: the largest angle, over the band's nodes next to
        a rigid part, between the node's normal and the part's motion of its
        rest normal.
    """
    check = FoldCheck(mesh, rest_points, joints, regions)
    p0, p1 = check.p0, np.asarray(posed_points, dtype=np.float64)
    nb, band, seg, i, j = check.nb, check.band, check.seg, check.i, check.j
    n0, n1 = check.n0, neighbour_normals(p1, nb)
    rot, joint_motions = check.motions(p1)
    folded = check.folded(p1, n1, (rot, joint_motions))
    bis, turns = [], []
    for reg, (ra, rb, half) in zip(regions, joint_motions):
        c0, c1 = plane_normal(p0, reg.crease), plane_normal(p1, reg.crease)
        bis.append(_angle(c1, half @ c0))
        turns.append(float(np.degrees(Rotation.from_matrix(ra.T @ rb).magnitude())))
    kinks = []
    for reg in regions:
        edge = reg.band[i] & (seg[j] >= 0)  # band node i beside rigid node j
        worst = 0.0
        for s in np.unique(seg[j[edge]]):
            nodes = np.unique(i[edge][seg[j[edge]] == s])
            c = np.clip(np.einsum("ij,ij->i", n1[nodes], n0[nodes] @ rot[int(s)].T), -1.0, 1.0)
            worst = max(worst, float(np.degrees(np.arccos(c)).max()))
        kinks.append(worst)
    rest_folded = check.rest_folded
    joint_folded = folded & ~rest_folded

    joined = band.copy()
    joined[nb[band].ravel()] = True  # the band and the ring round it: its joins to the rigid parts

    def rough(nrm, mask=band):
        e = mask[i] & mask[j]
        if not e.any():
            return 0.0
        c = np.clip(np.einsum("ij,ij->i", nrm[i[e]], nrm[j[e]]), -1.0, 1.0)
        return float(np.degrees(np.arccos(c)).max())

    return {
        "folded": folded,
        "n_folded": int(folded.sum()),
        "rest_folded": rest_folded,
        "n_rest_folded": int(rest_folded.sum()),
        "joint_folded": joint_folded,
        "n_joint_folded": int(joint_folded.sum()),
        "bisection_deg": bis,
        "turn_deg": turns,
        "kink_deg": kinks,
        "roughness_deg": rough(n1),
        "rest_roughness_deg": rough(n0),
        "join_roughness_deg": rough(n1, joined),
        "rest_join_roughness_deg": rough(n0, joined),
    }
