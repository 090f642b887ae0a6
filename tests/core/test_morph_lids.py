"""Issue 12: a closed end's lid has nodes inside it, does not cross A, and T's inverse gives A back (core.morph_lids).

Before, T5 cut an end across the ring's own edges only (the faces across them, A's, are the smallest), so
every new node of the lid sat on the ring and its faces were strips across the hole: face.obj closed had
127 folded nodes and 292 crossing pairs, the half tunnel's three lids 94 crossing pairs, before any fit.
"""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core import from_triangles, metamorphosis
from simplex_addon.core.fitting import fold_count
from simplex_addon.core.intersect import mesh_self_intersections
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.topology import MeshEditor
from tests.conftest import shared_file


def _closed(name):
    a = from_triangles(*load_triangle_mesh(shared_file(name)))
    ed = MeshEditor(a)
    events = metamorphosis._close_ends(ed, a)
    mesh, id_map = ed.to_mesh()
    return a, ed, events, mesh, id_map


@pytest.fixture(scope="module")
def face():
    return _closed("open/face.obj")


@pytest.fixture(scope="module")
def halftunnel():
    return _closed("open/halftunnel.off")


def test_a_closed_ends_lid_has_nodes_inside_it(face):
    a, ed, events, mesh, id_map = face
    (ev,) = events
    assert len(ev["sides"][0]) == 358
    new = np.flatnonzero(np.asarray(id_map.node_ids) >= a.n_nodes)
    assert mesh.counts.n_ends == 0 and mesh.counts.genus == 0
    mesh.validate()
    # a lid node on the ring's edges has A's nodes (the edge's ends) as neighbours; one inside it only lid nodes
    ids = np.asarray(id_map.node_ids)
    on_ring = (ids[mesh.neighbors[new]] < a.n_nodes).any(axis=1)
    assert (~on_ring).sum() > 0.5 * len(new), ((~on_ring).sum(), len(new))  # before: 15 of 254


def test_a_closed_ends_lid_neither_crosses_a_nor_folds(face, halftunnel):
    for a, _, _, mesh, _ in (face, halftunnel):
        assert mesh_self_intersections(a).count == 0
        assert mesh_self_intersections(mesh).count == 0  # before: 292 (face.obj), 94 (the half tunnel)
    for a, _, _, mesh, _ in (face, halftunnel):
        assert fold_count(a) == 0
        assert fold_count(mesh) == 0  # before: 127 (face.obj), 0 (the half tunnel)


def test_the_lids_inverse_opens_the_end_again_to_the_bit(face, halftunnel):
    for a, ed, _, mesh, id_map in (face, halftunnel):
        ids = np.asarray(id_map.node_ids)
        np.testing.assert_array_equal(mesh.points[ids < a.n_nodes], a.points[ids[ids < a.n_nodes]])
        back, _ = ed.transformation().inverse().apply(mesh, id_map)
        assert back.counts.n_ends == a.counts.n_ends
        np.testing.assert_array_equal(back.neighbors, a.neighbors)
        np.testing.assert_array_equal(back.face_is_end, a.face_is_end)
        np.testing.assert_array_equal(back.points, a.points)
        # the replay of T on A builds the same lid (the T2s carry their positions)
        again, _ = ed.transformation().apply(a)
        np.testing.assert_array_equal(again.points, mesh.points)
