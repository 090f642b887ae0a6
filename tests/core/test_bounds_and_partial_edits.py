"""Sizes are checked before allocating; an editor operation is all or nothing; T2 refuses non-finite positions."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from simplex_addon.core import from_triangles
from simplex_addon.core.errors import ParameterError, TopologyError
from simplex_addon.core.limits import available_bytes, check_allocation
from simplex_addon.core.topology import MeshEditor
from simplex_addon.core.transform import Transformation


def ball(s=2):
    ico = trimesh.creation.icosphere(subdivisions=s)
    return from_triangles(ico.vertices, ico.faces)


def snapshot(ed):
    m, _ = ed.to_mesh()
    return m.points.copy(), m.neighbors.copy(), m.corner_faces.copy(), m.face_is_end.copy()


def test_check_allocation_names_the_figure():
    with pytest.raises(
        ParameterError, match=r"the bake would need 14\.[0-9] TiB; this machine can spare .* record fewer"
    ):
        check_allocation(14.3 * (1 << 40), "the bake", "record fewer")
    check_allocation(available_bytes() // 2, "half of it")  # fine


def test_replayed_op_with_a_huge_new_node_id_is_refused_without_allocating():
    m = ball()
    ed = MeshEditor(m)
    ed.refine_face(0)
    doc = json.loads(ed.transformation().to_json())
    for op in doc["operations"]:
        if "new_nodes" in op["args"]:
            op["args"]["new_nodes"] = [10**9, 10**9 + 1]
    T = Transformation.from_json(json.dumps(doc))
    target = MeshEditor(m)
    before = snapshot(target)
    with pytest.raises(TopologyError, match=r"skip past the next free id 320.*999,999,682 nodes, 46\.\d GiB"):
        T.apply(target)
    assert len(target._alive) < 10_000  # nothing was grown
    for a, b in zip(snapshot(target), before):
        np.testing.assert_array_equal(a, b)


def test_a_damaged_log_count_is_refused_before_reserving():
    ed = MeshEditor(ball())
    with pytest.raises(ParameterError, match="reserving 1,000,000,000,000 node ids .* would need"):
        ed._reserve(10**12, 10)


def test_join_faces_equalized_refused_leaves_the_editor_as_it_was():
    m = ball()
    ed = MeshEditor(m)
    # two adjacent faces of different sizes: equalising runs T2s, then the T3 refuses (they share nodes)
    f1 = int(m.corner_faces[0, 0])
    sizes = m.face_sizes
    f2 = next(int(f) for f in m.corner_faces[0, 1:] if sizes[f] != sizes[f1])
    before = snapshot(ed)
    n_ids = ed.n_node_ids
    with pytest.raises(TopologyError):
        ed.join_faces_equalized(f1, f2)
    assert ed.log == [] and ed.n_node_ids == n_ids  # no T2 left in the log, no node added
    for a, b in zip(snapshot(ed), before):
        np.testing.assert_array_equal(a, b)
    ed.refine_face(5)  # and the editor goes on working
    ed.check()


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_split_face_refuses_non_finite_positions(bad):
    m = ball()
    ed = MeshEditor(m)
    ring = ed.face_nodes(0)
    e1, e2 = (ring[0], ring[1]), (ring[2], ring[3])
    before = snapshot(ed)
    with pytest.raises(TopologyError, match="not finite"):
        ed.split_face(0, e1, e2, positions=[[0, 0, 0], [bad, 0, 0]])
    with pytest.raises(TopologyError, match="not finite"):
        ed.split_face(0, e1, e2, at=(bad, 0.5))
    assert ed.log == []
    for a, b in zip(snapshot(ed), before):
        np.testing.assert_array_equal(a, b)
    ed.check()


def test_a_fit_recording_every_step_of_a_huge_run_is_refused_before_it_starts():
    from simplex_addon.core.fitting import FitStage, fit

    pts = np.random.default_rng(0).normal(size=(500, 3))
    with pytest.raises(ParameterError, match=r"recording 1,000,000,00\d states of up to 1,280 nodes would need .* TiB"):
        fit(pts, [FitStage(3, steps=10**9)], record_every=1)


def test_a_log_with_gaps_from_undone_edits_still_replays():
    # refine, refine, undo the second, refine again: the last T5's ids skip the undone ones
    m = ball()
    ed = MeshEditor(m)
    ed.refine_face(0)
    mark = len(ed.log)
    ed.refine_face(9)
    ed._roll_back(ed.log[mark:], (ed.n_node_ids, ed.n_face_ids, mark))  # undone, its ids stay allocated
    ed.refine_face(30)
    T = ed.transformation()
    ids = [op.args["new_nodes"] for op in T.operations if "new_nodes" in op.args]
    assert ids[-1][0] > ids[0][1] + 1  # a gap
    target = MeshEditor(m)
    T.apply(target)
    a, _ = ed.to_mesh()
    b, _ = target.to_mesh()
    np.testing.assert_array_equal(a.neighbors, b.neighbors)
