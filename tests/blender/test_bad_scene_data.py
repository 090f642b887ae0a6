"""Odd scenes and damaged stored data in Blender: a clear message, never a traceback or a broken panel."""

from __future__ import annotations

import json

import bpy
import numpy as np
import pytest
from blender_helpers import add_mesh_object, icosphere
from test_joint_ops import finger  # noqa: F401  (fixture)
from test_solve_ops import DrivenSolve, Event, simplex_object

from simplex_addon.operators import bridge
from simplex_addon.operators.ops import topology as topology_ops
from simplex_addon.operators.store import PROP_ARMATURE, PROP_JOINTS, load_joints
from simplex_addon.operators.ui.topology_panel import VIEW3D_PT_simplex_topology


class _Layout:
    """Stand-in for a panel's layout: records labels, accepts every call."""

    def __init__(self, labels):
        self.labels = labels

    def label(self, text="", icon="NONE", **k):
        self.labels.append((text, icon))

    def __getattr__(self, name):
        return lambda *a, **k: _Layout(self.labels)


def draw_topology_panel():
    """The panel's own draw code, run with a stand-in ``self`` (bpy panels exist only while drawing)."""
    labels = []

    class Self:
        layout = _Layout(labels)

    VIEW3D_PT_simplex_topology.draw(Self(), bpy.context)
    return labels


# ------------------------------------------------------------------ modal fit whose target is deleted
def test_deleting_the_fit_target_during_a_modal_fit_ends_cleanly():
    target_v, target_t = icosphere(2)
    add_mesh_object("Egg", target_v * [1.3, 1.0, 0.8], target_t)
    egg = bpy.data.objects["Egg"]
    obj = simplex_object(noise=0.01)
    obj.simplex_solver.fit_target = egg
    obj.simplex_solver.steps_per_tick = 2
    op = DrivenSolve(fit=True, steps=50)
    assert op.prepare_modal(bpy.context)
    assert op.modal(bpy.context, Event("TIMER")) == {"RUNNING_MODAL"}
    bpy.data.objects.remove(egg)
    assert obj.simplex_solver.fit_target is None
    op.modal(bpy.context, Event("TIMER"))
    assert op.modal(bpy.context, Event("RET", "PRESS")) == {"FINISHED"}
    assert any("steps, residual" in text for _, text in op.reports)


# ------------------------------------------------------------------ sphere around a target of one or two vertices
@pytest.mark.parametrize("n", [1, 2, 3])
def test_sphere_around_one_two_or_three_vertices_is_refused_clearly(n):
    me = bpy.data.meshes.new("Few")
    me.vertices.add(n)
    me.attributes["position"].data.foreach_set("vector", np.eye(3)[:n].astype(np.float32).ravel())
    ob = bpy.data.objects.new("Few", me)
    bpy.context.scene.collection.objects.link(ob)
    bpy.context.view_layer.objects.active = ob
    ob.select_set(True)
    n_objects = len(bpy.data.objects)
    with pytest.raises(RuntimeError, match=rf"Cannot make a sphere around 'Few': data points: {n} point"):
        bpy.ops.object.simplex_init_sphere()
    assert len(bpy.data.objects) == n_objects


# ------------------------------------------------------------------ joints with an odd armature
def _add_joint():  # measure_step 0: the estimate (measuring is tested in test_joint_measured.py)
    return bpy.ops.object.simplex_joint_add(name="knuckle", moving="knuckle", reference="palm", measure_step=0.0)


def test_joint_armature_unlinked_from_the_scene_is_linked_back(finger, capfd):  # noqa: F811
    obj, _ = finger
    assert _add_joint() == {"FINISHED"}
    arm = obj[PROP_ARMATURE]
    for c in list(arm.users_collection):
        c.objects.unlink(arm)
    capfd.readouterr()
    assert bpy.ops.object.simplex_joint_add(
        name="mid", moving="middle", reference="below_middle", measure_step=0.0
    ) == {"FINISHED"}
    assert "was not in the scene: linked it back" in capfd.readouterr().out
    assert arm.name in bpy.context.view_layer.objects and "mid" in arm.data.bones
    for c in list(arm.users_collection):
        c.objects.unlink(arm)
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.object.simplex_joint_remove(name="mid") == {"FINISHED"}
    assert "mid" not in arm.data.bones


def test_a_mesh_where_the_armature_should_be_is_refused_and_left_alone(finger):  # noqa: F811
    obj, _ = finger
    assert _add_joint() == {"FINISHED"}
    v, t = icosphere(1)
    add_mesh_object("NotAnArmature", v, t)
    imposter = bpy.data.objects["NotAnArmature"]
    obj[PROP_ARMATURE] = imposter
    bpy.context.view_layer.objects.active = obj
    with pytest.raises(RuntimeError, match="joint armature 'NotAnArmature' is a mesh object, not an armature"):
        bpy.ops.object.simplex_joint_add(name="mid", moving="middle", reference="below_middle", measure_step=0.0)
    with pytest.raises(RuntimeError, match="is a mesh object, not an armature"):
        bpy.ops.object.simplex_joint_bake()
    n_verts = len(imposter.data.vertices)
    assert bpy.ops.object.simplex_joint_remove(name="knuckle") == {"FINISHED"}  # the joint goes, the mesh stays
    assert load_joints(obj) == [] and len(imposter.data.vertices) == n_verts


def test_damaged_joints_store_is_a_clear_error_and_the_panel_lists_what_validates(finger):  # noqa: F811
    obj, _ = finger
    obj.data[PROP_JOINTS] = [{"name": "x", "moving": 3}]
    assert load_joints(obj) == []  # the panel's listing: no exception
    with pytest.raises(RuntimeError, match="stored joints are damaged: .*joint 0: 'moving' is 3"):
        bpy.ops.object.simplex_joint_bake()


# ------------------------------------------------------------------ a damaged transformation log
def _logged_ball():
    v, t = icosphere(2)
    add_mesh_object("Ball", v, t)
    bpy.ops.object.simplex_convert()
    obj = bpy.data.objects["Ball_simplex"]
    obj.data.polygons.foreach_set("select", np.eye(1, len(obj.data.polygons), 0, dtype=bool).ravel())
    assert bpy.ops.object.simplex_refine() == {"FINISHED"}
    return obj


@pytest.mark.parametrize(
    "damage",
    [
        lambda d: d.pop("groups"),
        lambda d: d.update(groups="three"),
        lambda d: d["groups"][0].pop("label"),
        lambda d: d["groups"][0].update(label=7),
        lambda d: d["groups"][0].update(transformation=[]),
        lambda d: d.update(n_node_ids="many"),
        lambda d: d.update(end_faces=[[1, 2]]),
        lambda d: d.update(signature=None),
    ],
)
def test_a_damaged_log_gives_a_poll_message_and_the_panel_still_draws(damage):
    obj = _logged_ball()
    doc = json.loads(obj.data[topology_ops.PROP_LOG])
    damage(doc)
    obj.data[topology_ops.PROP_LOG] = json.dumps(doc)
    assert topology_ops.log_groups(obj) == []
    problem = topology_ops.log_problem(obj)
    assert "the transformation log is damaged" in problem and "Clear Topology Log" in problem
    assert not bpy.ops.object.simplex_log_undo.poll()
    assert not bpy.ops.object.simplex_log_replay.poll()
    labels = draw_topology_panel()
    assert (problem, "ERROR") in labels
    # a new edit starts a new log (with a warning), and clearing works
    obj.data.polygons.foreach_set("select", np.eye(1, len(obj.data.polygons), 3, dtype=bool).ravel())
    assert bpy.ops.object.simplex_refine() == {"FINISHED"}
    assert topology_ops.log_groups(obj) != [] and topology_ops.log_problem(obj) == ""


def test_a_log_of_the_wrong_type_and_damaged_contours_do_not_break_the_panel():
    obj = _logged_ball()
    obj.data[topology_ops.PROP_LOG] = 42
    assert "not valid JSON" in topology_ops.log_problem(obj) or "not a transformation log" in topology_ops.log_problem(
        obj
    )
    obj.data["simplex_contours"] = {"ring": {"nodes": "abc"}}
    labels = draw_topology_panel()
    assert any("stored contours" in text and icon == "ERROR" for text, icon in labels)
    with pytest.raises(RuntimeError, match="stored contours .* are damaged: contour 'ring'"):
        bpy.ops.object.simplex_refine()


# ------------------------------------------------------------------ sizes checked before allocating
def test_a_bake_of_a_billion_recorded_steps_is_refused_with_the_figure():
    obj = simplex_object()
    with pytest.raises(
        RuntimeError,
        match=r"the bake of 1,000,000,001 states of 320 nodes .* would need 7\.\d TiB; "
        r"this machine can spare",
    ):
        bpy.ops.object.simplex_bake(steps=10**9, every=1)
    assert obj.data.shape_keys is None  # nothing was started


def test_damaged_counts_cache_and_rest_signature_are_handled():
    from simplex_addon.operators.ui.panel import counts_label

    obj = simplex_object()
    obj.data[bridge.PROP_COUNTS] = "garbage"
    assert bridge.cached_counts(obj) == (None, False) and counts_label(obj) == ""
    obj.data[bridge.PROP_COUNTS] = {"nodes": 3}
    assert bridge.cached_counts(obj) == (None, False)
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.object.simplex_capture_rest() == {"FINISHED"}
    obj.data[bridge.PROP_REST] = 5
    with pytest.raises(Exception, match="was captured on an unknown mesh"):
        bridge.read_rest_shape(obj)


def test_a_joint_bake_over_a_million_frames_is_refused_with_the_figure(finger):  # noqa: F811
    obj, _ = finger
    assert _add_joint() == {"FINISHED"}
    bpy.context.view_layer.objects.active = obj
    bpy.context.scene.frame_end = 1_000_000
    with pytest.raises(RuntimeError, match=r"baking 1,000,000 frames of \d[\d,]* nodes would need .*shorten"):
        bpy.ops.object.simplex_joint_bake()
    assert obj.data.shape_keys is None


def test_a_damaged_contour_can_be_removed_and_then_everything_works():
    obj = _logged_ball()
    obj.data["simplex_contours"] = {"ring": {"nodes": "abc"}}
    bpy.context.view_layer.objects.active = obj
    with pytest.raises(RuntimeError, match="stored contours .* are damaged"):
        bpy.ops.object.simplex_contour_set_constraint(name="ring")
    assert bpy.ops.object.simplex_contour_remove(name="ring") == {"FINISHED"}
    obj.data.polygons.foreach_set("select", np.eye(1, len(obj.data.polygons), 2, dtype=bool).ravel())
    assert bpy.ops.object.simplex_refine() == {"FINISHED"}


# ------------------------------------------------------------------ every operator, every odd scene
def _odd_scene(kind):
    if kind == "camera active":
        cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
        bpy.context.scene.collection.objects.link(cam)
        bpy.context.view_layer.objects.active = cam
        cam.select_set(True)
    elif kind == "empty mesh":
        ob = bpy.data.objects.new("E", bpy.data.meshes.new("E"))
        bpy.context.scene.collection.objects.link(ob)
        bpy.context.view_layer.objects.active = ob
        ob.select_set(True)
    elif kind != "empty scene":
        v, t = icosphere(1)
        add_mesh_object("T", v, t)
        if kind != "triangle mesh":
            bpy.ops.object.simplex_convert()
        if kind == "simplex in edit mode":
            bpy.ops.object.mode_set(mode="EDIT")
        if kind == "simplex with damaged data":
            me = bpy.context.active_object.data
            me["simplex_log"], me["simplex_contours"], me["simplex_joints"] = "{bad", 5, "x"
            me["simplex_counts"], me["simplex_rest"] = 1, [1]


@pytest.mark.parametrize(
    "kind",
    [
        "empty scene",
        "camera active",
        "empty mesh",
        "triangle mesh",
        "simplex mesh",
        "simplex in edit mode",
        "simplex with damaged data",
    ],
)
def test_every_operator_in_an_odd_scene_refuses_in_one_line_never_a_traceback(kind, capfd):
    ops = sorted(n for n in dir(bpy.ops.object) if n.startswith("simplex_"))
    assert len(ops) >= 20
    for op in ops:
        bpy.ops.wm.read_factory_settings(use_empty=True)
        _odd_scene(kind)
        fn = getattr(bpy.ops.object, op)
        try:
            if fn.poll():
                fn()
        except RuntimeError as exc:  # a report({'ERROR'}): fine, unless it carries a Python traceback
            assert "Traceback" not in str(exc) and "Python:" not in str(exc), (kind, op, str(exc))
        assert "Traceback" not in capfd.readouterr().err, (kind, op)
