"""Recorded transformations: inverse, JSON, replay, adaptive refinement."""

from __future__ import annotations

import json

import numpy as np
import pytest

from simplex_addon.core.errors import ParameterError, TopologyError
from simplex_addon.core.geometry import face_centroids
from simplex_addon.core.mesh import SimplexMesh
from simplex_addon.core.topology import MeshEditor, Operation
from simplex_addon.core.transform import (
    Transformation,
    adapt,
    adapt_resolution,
    refinement_criterion,
)
from tests.core._topo_helpers import random_ops, sphere


def _same_structure(a, b):
    return (
        np.array_equal(a.neighbors, b.neighbors)
        and np.array_equal(a.corner_faces, b.corner_faces)
        and np.array_equal(a.face_is_end, b.face_is_end)
    )


def _recorded(seed=0, n=500):
    m = sphere(2)
    ed = MeshEditor(m)
    random_ops(ed, n, np.random.default_rng(seed))
    c = face_centroids(m.points, m.face_offsets, m.face_vertices)
    # and a handle, so T3 is in the record too
    sizes = ed.face_sizes()
    alive = np.flatnonzero(ed.alive_faces() & (sizes >= 3))
    f1 = int(alive[np.argmax(ed.points[[ed.face_nodes(f)[0] for f in alive], 2])])
    f2 = int(alive[np.argmin(ed.points[[ed.face_nodes(f)[0] for f in alive], 2])])
    ed.join_faces_equalized(f1, f2)
    del c
    return m, ed


def test_inverse_is_reversed_with_kinds_swapped():
    _, ed = _recorded(n=50)
    T = ed.transformation()
    inv = T.inverse()
    assert len(inv) == len(T)
    swap = {1: 2, 2: 1, 3: 4, 4: 3}
    assert [swap[k] for k in T.kinds[::-1]] == list(inv.kinds)
    assert inv[0].args == T[-1].undo and inv[0].undo == T[-1].args
    # the inverse of the inverse is the original
    assert [op.to_dict() for op in inv.inverse()] == [op.to_dict() for op in T]


def test_saved_transformation_replayed_on_a_second_copy_gives_the_live_structure():
    m, ed = _recorded(seed=5)
    live, _ = ed.to_mesh()
    text = ed.transformation().to_json()
    json.loads(text)  # plain JSON
    T = Transformation.from_json(text)
    copy = SimplexMesh(m.points * 2.0 + 1.0, m.neighbors, m.corner_faces, m.face_is_end)  # same structure
    out, idm = T.apply(copy)
    assert _same_structure(out, live)
    assert out.validate(check_orientation=False).counts.genus == live.counts.genus == 1
    assert [op.to_dict() for op in T] == [op.to_dict() for op in ed.log]


def test_inverse_applied_to_the_compacted_result_gives_the_original():
    m, ed = _recorded(seed=9)
    out, idm = ed.to_mesh()
    back, _ = ed.transformation().inverse().apply(out, idm)
    assert _same_structure(back, m)
    assert np.array_equal(back.points, m.points)


def test_from_json_refuses_other_documents():
    with pytest.raises(TopologyError, match="not valid JSON"):
        Transformation.from_json("{nope")
    with pytest.raises(TopologyError, match="not a transformation document"):
        Transformation.from_json(json.dumps({"format": "other"}))
    with pytest.raises(TopologyError, match="unknown operator kind 7"):
        Operation.from_dict({"kind": 7, "args": {}, "undo": {}})


def test_replay_on_a_different_structure_says_which_step_fails():
    _, ed = _recorded(n=100)
    other = sphere(1)
    with pytest.raises(TopologyError, match=r"step \d+ of \d+ does not apply"):
        ed.transformation().apply(other)


def _bumpy_sphere():
    m = sphere(3)
    p = m.points.copy()
    # a sharp bump around +z: high curvature there, the rest a smooth sphere
    z = p[:, 2]
    bump = np.exp(-((1 - z) / 0.05))
    p *= (1 + 0.3 * bump)[:, None]
    return SimplexMesh(p, m.neighbors, m.corner_faces, m.face_is_end)


def test_adaptive_refinement_adds_nodes_where_curvature_is_high():
    m = _bumpy_sphere()
    crit = refinement_criterion(m.points, m.neighbors)
    thr = 2.0 * float(np.median(crit))
    out, T, idm = adapt(m, thr)
    assert len(T) > 0 and set(T.kinds) == {2} and {op.group for op in T} == {"T5"}
    out.validate()
    new = idm.node_new_to_old < 0
    assert new.sum() == 2 * len(T)
    # the new nodes are in the bump region (high z), not spread over the sphere
    assert np.median(out.points[new, 2]) > 0.9
    # undo
    back, _ = T.inverse().apply(out, idm)
    assert _same_structure(back, m)


def test_adaptive_coarsening_removes_nodes_where_over_dense():
    m = sphere(3)
    n0 = m.n_nodes
    # a residual that is high on the top cap, low elsewhere
    res = np.where(m.points[:, 2] > 0.8, 1.0, 0.0)
    ed = MeshEditor(m)
    T = adapt_resolution(ed, refine_above=0.5, coarsen_below=0.1, residual=res)
    kinds = T.kinds
    assert (kinds == 2).any() and (kinds == 1).any()
    assert {op.group for op in T} == {"T5", "T6"}
    out, idm = ed.to_mesh()
    out.validate()
    removed = idm.node_old_to_new < 0
    assert (m.points[removed, 2] <= 0.8).all()  # coarsened only where the residual is low
    assert out.n_nodes < n0 + 2 * int((kinds == 2).sum())


def test_adaptive_refinement_parameter_errors():
    m = sphere(1)
    ed = MeshEditor(m)
    with pytest.raises(ParameterError, match="must be smaller than refine_above"):
        adapt_resolution(ed, 0.1, 0.2)
    with pytest.raises(ParameterError, match="residual has 3 values"):
        adapt_resolution(ed, 0.5, residual=[1, 2, 3])
    with pytest.raises(ParameterError, match="passes"):
        adapt(m, 0.5, passes=0)


def test_max_operations_is_respected():
    m = _bumpy_sphere()
    out, T, _ = adapt(m, 0.0, max_operations=17)
    assert len(T) == 17 and out.n_nodes == m.n_nodes + 34
