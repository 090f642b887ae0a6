"""Add Joint and Joint from Selection in Blender's UI (issue 11's loose ends): the redo panel does not
pose for seconds (it waits for execute), a script's refusal comes before any posing, and the contour
fields name the vertex group their search shows (a bare contour name showed red)."""

from __future__ import annotations

import math

import bpy
import numpy as np
import pytest
from blender_helpers import joint_operator_stand
from test_joint_measured import limb  # noqa: F401  (the fixture: a capsule, contours 'crease' and 'ref')

from simplex_addon import core
from simplex_addon.core.contours import contour_from_plane
from simplex_addon.core.joints import propose_axis_vertices
from simplex_addon.operators.ops import joints as joint_ops
from simplex_addon.operators.ops.contours import GROUP_PREFIX, load_contours, save_contours
from simplex_addon.operators.ops.joints import armature_edit, core_joints, load_joints

LIMITS = (0.0, math.radians(90))


def _stand(op_class, repeat=False, **props):
    """The operator's methods on a plain object, as a redo (``repeat``) or a script runs them."""
    methods = "run execute _prepare _apply _add _check_first read_simplex refuse".split()
    return joint_operator_stand(op_class, methods, repeat=repeat, **props)


class Posed(Exception):
    """The hinge search took a step (posed)."""


@pytest.fixture
def no_posing(monkeypatch):
    """Every way the operators pose a joint, recorded (nothing is posed: the tests check that none ran)."""
    calls = []

    def measure(*args, **kw):
        calls.append("measure_joint")

    class Search:
        def __init__(self, *args, **kw):
            calls.append("BandSearch")

        def step(self):
            calls.append("step")
            raise Posed

    monkeypatch.setattr(joint_ops, "measure_joint", measure)
    monkeypatch.setattr(joint_ops, "BandSearch", Search)
    monkeypatch.setattr(joint_ops, "_start_measuring", lambda op, context, name: calls.append(("deferred", name)))
    return calls


def _deselect(obj):
    """Nothing selected (Joint from Selection would take a selected face as the moving side's)."""
    me = obj.data
    for items in (me.vertices, me.edges, me.polygons):
        items.foreach_set("select", np.zeros(len(items), dtype=bool))


def _chain(obj, mesh, a, b):
    """'elbow' (crease at z = 0) and a contour pair beyond it (z = 1.0 / 0.7) for a joint it carries."""
    spec = lambda c: {"nodes": c.nodes, "constraint": "none", "angle": 0.0, "end": False}  # noqa: E731
    contours = load_contours(obj)
    contours["crease2"] = spec(contour_from_plane(mesh, [0, 0, 1.0], [0, 0, 1]))
    contours["ref2"] = spec(contour_from_plane(mesh, [0, 0, 0.7], [0, 0, 1]))
    save_contours(obj, contours)
    assert bpy.ops.object.simplex_joint_add(
        name="elbow", moving="crease", reference="ref", axis_a=a, axis_b=b, measure_step=0.0
    ) == {"FINISHED"}
    arm = obj[joint_ops.PROP_ARMATURE]
    with armature_edit(bpy.context, arm) as bones:  # the parent bone lost (as a user deleting it)
        bones.remove(bones["elbow"])
    return arm


def test_add_joint_refuses_a_lost_parent_bone_before_posing(limb, no_posing):  # noqa: F811
    """A script's Add Joint (EXEC_DEFAULT) measured the joint (seconds of posing) and then refused it for
    the lost bone of the joint it sits beyond; now the refusal comes first, and nothing is added."""
    obj, mesh, (a, b) = limb
    _deselect(obj)
    _chain(obj, mesh, a, b)
    del no_posing[:]  # (adding 'elbow' with Measure Every 0)
    with pytest.raises(RuntimeError, match="lost bone 'elbow'"):
        bpy.ops.object.simplex_joint_add(name="wrist", moving="crease2", reference="ref2", measure_step=5.0)
    assert no_posing == []  # nothing posed before the refusal
    assert [j["name"] for j in load_joints(obj)] == ["elbow"]


def test_joint_from_selection_refuses_before_its_search(limb, no_posing):  # noqa: F811
    """Joint from Selection's hinge search (minutes on a large limb) ran before the name, contour and bone
    checks: a taken name or a lost parent bone was refused only after it. Now before it."""
    obj, mesh, (a, b) = limb
    _deselect(obj)
    _chain(obj, mesh, a, b)
    del no_posing[:]  # (adding 'elbow' with Measure Every 0)
    kw = dict(moving="crease2", reference="ref2", limit_min=LIMITS[0], limit_max=LIMITS[1])
    with pytest.raises(RuntimeError, match="a joint named 'elbow' exists"):
        bpy.ops.object.simplex_joint_from_selection(name="elbow", **kw)
    with pytest.raises(RuntimeError, match="lost bone 'elbow'"):
        bpy.ops.object.simplex_joint_from_selection(name="wrist", **kw)
    with pytest.raises(RuntimeError, match="no moving contour 'nope'"):
        bpy.ops.object.simplex_joint_from_selection(name="knee", moving="nope", reference="ref2")
    assert no_posing == []


def test_the_redo_panel_does_not_pose(limb, no_posing, monkeypatch):  # noqa: F811
    """From the redo panel (OperatorOptions.is_repeat) Blender waits for execute: Joint from Selection
    with Axis Vertex A = -1 ran its whole measured hinge search there, and Add Joint measured its range
    there. Now the hinge is the geometric one (the report says why) and the range is measured after,
    by Measure Joint in timer ticks, as from the dialog. A script (not a redo) still searches at once."""
    obj, mesh, (a, b) = limb
    _deselect(obj)
    monkeypatch.setattr(joint_ops, "_ui_running", lambda: True)
    kw = dict(moving="crease", reference="ref", limit_min=LIMITS[0], limit_max=LIMITS[1])
    op = _stand(joint_ops.OBJECT_OT_simplex_joint_from_selection, repeat=True, name="elbow", **kw)
    assert op.run(bpy.context) == {"FINISHED"}
    assert no_posing == [("deferred", "elbow")]  # no search, no measuring: Measure Joint started after
    contours = load_contours(obj)
    geo = propose_axis_vertices(
        mesh,
        core.Contour(contours["crease"]["nodes"]),
        core.Contour(contours["ref"]["nodes"]),
        None,
        offset=0.5,
        limits=LIMITS,
    )
    (spec,) = load_joints(obj)
    assert set(core_joints(obj, [spec])[0].axis_vertices) == set(geo) and "measured" not in spec
    assert any(kind == {"WARNING"} and "not searched by measuring" in msg for kind, msg in op.reports)

    op = _stand(joint_ops.OBJECT_OT_simplex_joint_add, repeat=True, name="knee", axis_a=a, axis_b=b, **kw)
    assert op.run(bpy.context) == {"FINISHED"}
    assert no_posing[1:] == [("deferred", "knee")]

    del no_posing[:]
    op = _stand(joint_ops.OBJECT_OT_simplex_joint_from_selection, name="hip", **kw)  # a script: at once
    with pytest.raises(Posed):
        op.run(bpy.context)
    assert no_posing == ["BandSearch", "step"]


def test_the_contour_fields_name_the_vertex_group(limb, no_posing):  # noqa: F811
    """The dialog's and the redo panel's contour fields search the object's vertex groups
    (``contour.<name>``): a bare contour name (what Joint from Selection picks, what a script passes)
    showed red there. After the joint is added (and before the dialog) they hold the group's name."""
    obj, mesh, (a, b) = limb
    _deselect(obj)
    assert GROUP_PREFIX + "crease" in obj.vertex_groups
    op = _stand(
        joint_ops.OBJECT_OT_simplex_joint_from_selection,
        name="elbow",
        moving="crease",
        reference="ref",
        measure_step=0.0,
    )
    assert op.run(bpy.context) == {"FINISHED"}
    assert (op.moving, op.reference) == (GROUP_PREFIX + "crease", GROUP_PREFIX + "ref")
    assert op.moving in obj.vertex_groups and op.reference in obj.vertex_groups  # what prop_search finds
    (spec,) = load_joints(obj)
    assert (spec["moving"], spec["reference"]) == ("crease", "ref")  # stored by the contour's name, as before
    assert joint_ops._group_name(obj, "nope") == "nope" and joint_ops._group_name(obj, "") == ""
