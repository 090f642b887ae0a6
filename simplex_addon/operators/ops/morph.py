"""Metamorphosis (docs/MATH.md section 7): the active object takes on another object's shape.

Two paths, chosen by the pair:

- **The same structure** (two simplex meshes, node for node): :class:`core.Morph`
  gives every node the target's shape and carries the mesh there, holding its
  volume or area, live in the viewport.
- **Any other pair** (triangles or simplex, other node counts, another genus):
  :func:`core.plan_morph` computes T(A -> B) by fitting a copy of A onto B (T5
  refinement, T3 handles where B has tunnels A lacks). The operator records T
  in A's transformation log as one group (as the topology operators do, so
  ``Undo Last Topology Step`` gives A's structure back once the bake is
  cleared), replays it on A's mesh (attributes and vertex groups carried,
  contours remapped or dropped with a report), then morphs A in B's structure
  into the fitted copy's shape. The fit runs in a worker thread while the
  status bar shows its progress; Esc cancels and leaves the scene as it was:
  nothing is written before the plan and the morph are complete. A start
  object of triangles is converted first (``object.simplex_convert``; undone
  on a cancel or a refusal).

Either way the evolution is baked as shape keys ``simplex_morph.*`` (the
solver's own bakes and the user's keys are left alone on the same-structure
path; across structures the start must have no shape keys, which a change of
structure cannot carry).

Across structures the bake follows the plan's legs (:attr:`core.MorphPlan.legs`),
one structure each, so that every frame is a valid surface: where a handle is
added, leg 1 morphs A (with T's steps before the handle) into the copy spanning
B's tunnel as a membrane, and leg 2, in B's structure, opens the tunnel from
there. One object's shape keys cannot hold two structures, so each leg before
the last gets an object of its own, ``<name>.leg1``: a copy of the start (its
materials and modifiers, T's first steps replayed on it), parented to the start
with no offset and linked in its collections. The start itself takes B's
structure, the whole T and the last leg. Their viewport and render visibility
is keyed (constant keys) to swap at the first frame of leg 2, the frame where
the structure changes, so the morph plays back, renders headless and is saved
with the file without a handler; Blender's undo takes the leg objects away with
the rest. The object's ``simplex_morph_legs`` property records the legs'
objects, the switch frames and :attr:`core.MorphPlan.events` with the frame
each change shows at (the report and the Morph panel list them). Clear Bakes,
on the start or on a leg's object, removes the leg objects and the keyed
visibility with the bake.
"""

from __future__ import annotations

import copy
import json
import threading

import bpy
import numpy as np

from ... import core
from ...core.contours import remap_contours
from ...core.morph_legs import check_bake, check_text, event_text, morph_events
from .. import bridge
from ..bake import (
    MORPH_LEG_OF_PROP,
    MORPH_LEGS_PROP,
    bake_frame_property,
    bake_shape_keys,
    bake_start_frame,
    finish_bake_range,
    key_leg_visibility,
    remove_morph_legs,
)
from ..base import poll_mesh_object
from ..props.solver import SOLVER_ATTR
from ..store import MORPH_PREFIX, load_joints
from .contours import contours_to_json, load_contours
from .solve import TimerModal, _set_status
from .topology import editor_state, write_state


def target_points_in(obj, target, target_mesh) -> np.ndarray:
    """The target's node positions in ``obj``'s object space (world through both transforms)."""
    return points_in(obj, target, target_mesh.points)


def points_in(obj, other, points) -> np.ndarray:
    """``other``'s object-space ``points`` in ``obj``'s object space (world through both transforms)."""
    to_local = np.linalg.inv(bridge.world_matrix(obj)) @ bridge.world_matrix(other)
    p = np.asarray(points, dtype=np.float64)
    return p @ to_local[:3, :3].T + to_local[:3, 3]


def _cyclic_rows(neighbors) -> np.ndarray:
    """Each node's neighbour triple rotated so its smallest entry comes first (the cyclic order kept)."""
    nb = np.asarray(neighbors, dtype=np.int64)
    k = np.argmin(nb, axis=1)
    idx = (k[:, None] + np.arange(3)) % 3
    return np.take_along_axis(nb, idx, axis=1)


def same_structure(a: core.SimplexMesh, b: core.SimplexMesh) -> bool:
    """Node for node the same mesh: the same count and every node's neighbours in the same cyclic order."""
    return a.n_nodes == b.n_nodes and np.array_equal(_cyclic_rows(a.neighbors), _cyclic_rows(b.neighbors))


HOLD_ITEMS = [
    ("OBJECT", "Object's Setting", "The Hold of the object's Morph settings"),
    ("volume", "Volume", "Keep this object's enclosed volume while its shape changes"),
    ("area", "Area", "Keep this object's surface area while its shape changes"),
    ("target", "Target's Size", "Grow (or shrink) from this object's volume into the target's"),
    ("none", "Nothing", "Let the size follow the shape (no correction)"),
]
#: Path steps per timer tick of the interactive morph.
STEPS_PER_TICK = 2
#: Where T's editor ids name what: node ids and face ids in :class:`core.Operation` arguments (T1-T4).
_NODE_ARGS = ("edge", "edge1", "edge2", "new_nodes", "start", "contour")
_FACE_ARGS = ("face", "new_face", "faces", "new_faces")


class _Cancelled(Exception):
    """Esc during the plan (raised in the fit's callback, caught by the job)."""


# =============================================================================== T in the object's ids
def _relabel(args: dict, node, face) -> dict:
    out = dict(args)
    for key in _NODE_ARGS:
        if key in out and out[key] is not None:
            v = out[key]
            out[key] = [int(node(int(x))) for x in v] if isinstance(v, (list, tuple)) else int(node(int(v)))
    for key in _FACE_ARGS:
        if key in out and out[key] is not None:
            v = out[key]
            out[key] = [int(face(int(x))) for x in v] if isinstance(v, (list, tuple)) else int(face(int(v)))
    return out


def transformation_in_ids(transformation, node_ids, face_ids, n_node_ids: int, n_face_ids: int):
    """T recorded against a fresh editor of a mesh (ids = indices), in the editor ids the mesh has in its log.

    Node ``i`` of the mesh is ``node_ids[i]`` in the log; an id T creates (``n`` and above, ``n`` the
    mesh's node count) becomes the log's next fresh id (``n_node_ids + (id - n)``); faces likewise.
    The identity when the mesh has no log.
    """
    nid = np.asarray(node_ids, dtype=np.int64)
    fid = np.asarray(face_ids, dtype=np.int64)
    n, nf = len(nid), len(fid)
    if np.array_equal(nid, np.arange(n)) and np.array_equal(fid, np.arange(nf)) and (n_node_ids, n_face_ids) == (n, nf):
        return transformation

    def node(i):
        return nid[i] if i < n else n_node_ids + (i - n)

    def face(f):
        return fid[f] if f < nf else n_face_ids + (f - nf)

    ops = [
        core.Operation(op.kind, _relabel(op.args, node, face), _relabel(op.undo, node, face), op.group)
        for op in transformation.operations
    ]
    return core.Transformation(ops)


def _fresh_order(idm, node_ids, n: int, n_node_ids: int) -> np.ndarray:
    """For every node of the edited mesh, its index in the plan's start (whose order is T's fresh ids)."""
    nid = np.asarray(node_ids, dtype=np.int64)
    ids = np.asarray(idm.node_ids, dtype=np.int64)
    inv = np.full(max(int(n_node_ids), int(nid.max(initial=-1)) + 1), -1, dtype=np.int64)
    inv[nid] = np.arange(n)
    # ids below the log's count are the mesh's own nodes; those above, the ones T created (in order)
    fresh = np.where(ids >= n_node_ids, n + ids - n_node_ids, inv[np.minimum(ids, len(inv) - 1)])
    return np.argsort(np.argsort(fresh, kind="stable"), kind="stable")


def open_boundaries(vertices, triangles) -> list:
    """A triangle surface's open boundaries (its ends): edges of one triangle only, by connection.

    Returns ``[{"edges": int, "centre": (3,) array}, ...]``, the longest first (empty for a closed surface).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64)
    e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    b = uniq[counts == 1]
    if not len(b):
        return []
    nodes, inv = np.unique(b, return_inverse=True)
    inv = inv.reshape(-1, 2)
    g = coo_matrix((np.ones(len(b)), (inv[:, 0], inv[:, 1])), shape=(len(nodes), len(nodes)))
    k, label = connected_components(g, directed=False)
    n_edges = np.bincount(label[inv[:, 0]], minlength=k)
    centres = np.stack([np.bincount(label, weights=v[nodes, j], minlength=k) for j in range(3)], axis=1)
    centres /= np.bincount(label, minlength=k)[:, None]
    order = np.argsort(-n_edges, kind="stable")
    return [{"edges": int(n_edges[i]), "centre": centres[i]} for i in order]


def ends_text(boundaries, matrix, limit: int = 4) -> str:
    """Where a target's ends are, in a few words: how many, their boundary edges and centres (world space)."""
    m = np.asarray(matrix, dtype=np.float64)
    parts = []
    for b in boundaries[:limit]:
        c = m[:3, :3] @ b["centre"] + m[:3, 3]
        parts.append(f"{b['edges']} edges around ({c[0]:.2f}, {c[1]:.2f}, {c[2]:.2f})")
    more = f" and {len(boundaries) - limit} more" if len(boundaries) > limit else ""
    return f"the target has {len(boundaries)} open end(s): {'; '.join(parts)}{more} (world space)"


# =============================================================================== the plan, off the main thread
class AcrossJob:
    """The plan (:func:`core.plan_morph`) and the morph of its start into the copy, as one cancellable job.

    ``run()`` computes everything and touches no Blender data, so it can run in a worker thread;
    ``progress`` holds ``(fraction, text)`` for the status bar and ``cancel`` stops it at the fit's
    next step (or the morph's).
    """

    def __init__(self, start, target_vertices, target_triangles, *, nodes, steps, every, hold, on_progress=None):
        self.start = start
        self.target_vertices = target_vertices
        self.target_triangles = target_triangles
        self.nodes = nodes
        self.steps, self.every, self.hold = steps, every, hold
        self.on_progress = on_progress
        self.cancel = threading.Event()
        self.progress = (0.0, "fitting a copy of the object onto the target")
        self.plan = None
        self.result = None
        self.error = None
        self.cancelled = False
        self.done = False
        self.notes = []
        self.check = None
        self._fits = 0
        self._thread = None

    def _say(self, fraction, text):
        self.progress = (float(fraction), text)
        if self.on_progress is not None:
            self.on_progress(*self.progress)

    def _fit_callback(self, stage, step, n_steps, info):
        if self.cancel.is_set():
            raise _Cancelled()
        if step <= 10:
            self._fits += 1
        # the plan runs a dozen fits or so (stages, handle refits): 90 % of the bar, growing slower as it goes
        frac = 0.9 * (1.0 - 0.85 ** (self._fits - 1 + step / max(n_steps, 1)))
        self._say(frac, f"fitting a copy onto the target: fit {self._fits}, step {step}/{n_steps}")
        return False

    def run(self):
        try:
            self.plan = core.plan_morph(
                self.start,
                self.target_vertices,
                self.target_triangles,
                nodes=self.nodes,
                callback=self._fit_callback,
            )
            self.result = self._morph(self.hold)
            self.hold = self.result.hold
            self.notes += self.result.notes
            self._say(1.0, "checking every baked state (folds, self-intersections)")
            self.check = self._check()
        except _Cancelled:
            self.cancelled = True
        except Exception as exc:  # noqa: BLE001  (a core refusal is reported; anything else is re-raised by the caller)
            self.error = exc
        finally:
            self.done = True

    def _morph(self, hold):
        """The plan's legs morphed in turn (one structure each: the genus changes between them)."""
        from ...core.morph_legs import _Stopped, morph_legs

        def said(frac):
            self._say(0.9 + 0.1 * frac, f"morphing leg by leg in the target's structure: {100 * frac:.0f} %")

        try:
            return morph_legs(
                self.plan, steps=self.steps, every=self.every, hold=hold, should_stop=self.cancel.is_set, on_step=said
            )
        except _Stopped:
            raise _Cancelled() from None

    def _check(self):
        """:func:`check_bake` of the legs' states (Esc stops it too)."""
        from ...core.morph_legs import _Stopped

        try:
            return check_bake([(m, r.states) for m, r in self.result.legs], should_stop=self.cancel.is_set)
        except _Stopped:
            raise _Cancelled() from None

    def start_thread(self):
        self._thread = threading.Thread(target=self.run, name="simplex-morph-plan", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 30.0):
        """Ask the job to stop and wait for the worker (it stops at the fit's next step)."""
        self.cancel.set()
        if self._thread is not None:
            self._thread.join(timeout)


def _refusal_of(exc: Exception):
    """A core error is the user's to read; any other error is a bug and goes on."""
    if isinstance(exc, core.SimplexError):
        return exc
    raise exc


class _MorphOperator(TimerModal):
    """The morph operator's code: ``execute`` (synchronous), ``invoke`` and ``modal`` (live)."""

    bl_options = {"REGISTER", "UNDO"}

    steps: bpy.props.IntProperty(
        name="Steps",
        default=0,
        min=0,
        soft_max=2000,
        description="Steps from this shape to the target's (0: the object's Morph Steps)",
    )
    hold: bpy.props.EnumProperty(
        name="Hold", items=HOLD_ITEMS, default="OBJECT", description="What stays constant along the morph"
    )
    every: bpy.props.IntProperty(
        name="Every",
        default=0,
        min=0,
        soft_max=500,
        description="Record a shape key at least every k steps (0: the object's Morph Every); the path itself "
        "needs no damping or weights, so steps, hold and this are all it takes",
    )
    nodes: bpy.props.IntProperty(
        name="Nodes",
        default=0,
        min=0,
        soft_max=100000,
        description="Across structures: nodes of the copy fitted onto the target (0: the object's Morph Nodes, "
        "whose 0 lets the target's size decide); more nodes render the target more precisely, slower",
    )
    frame_start: bake_frame_property("frame_start")
    frame_step: bake_frame_property("frame_step")
    extend_range: bake_frame_property("extend_range")

    @classmethod
    def poll(cls, context):
        return poll_mesh_object(cls, context)

    # ------------------------------------------------------------------ shared
    def _settings(self, s):
        hold = s.morph_hold if self.hold == "OBJECT" else self.hold
        steps = self.steps if self.steps > 0 else s.morph_steps
        every = self.every if self.every > 0 else s.morph_every
        nodes = getattr(self, "nodes", 0) or getattr(s, "morph_nodes", 0)  # (a stand-in operator may lack it)
        return hold, steps, every, (int(nodes) if nodes > 0 else None)

    def _begin(self, context):
        """The core Morph (same structure) or an :class:`AcrossJob` for the active object, or None (reported)."""
        obj = context.active_object
        s = getattr(obj, SOLVER_ATTR)
        target = s.morph_target
        if target is None:
            self.report({"ERROR"}, f"Cannot morph {obj.name!r}: choose a Morph Target in the Deform panel")
            return None
        self._obj, self._target_name, self._converted = obj, target.name, None
        hold, steps, every, nodes = self._settings(s)
        self._hold = hold
        try:
            if target == obj:
                raise core.ParameterError("the target is the object itself")
            if target.type != "MESH" or not len(target.data.polygons):
                raise core.MeshInputError(
                    f"the target {target.name!r} has no faces ({len(target.data.vertices)} vertices): a morph needs "
                    "a closed surface"
                )
            if bridge.is_simplex(obj) and bridge.is_simplex(target):
                mesh = self.read_simplex(obj)
                goal = self.read_simplex(target)
                if same_structure(mesh, goal):
                    # the target's shape seen from this object's space (the direct path of the same structure)
                    goal = core.SimplexMesh(
                        target_points_in(obj, target, goal), goal.neighbors, goal.corner_faces, goal.face_is_end
                    )
                    m = core.Morph(mesh, goal, steps=steps, record_every=every, hold=hold)
                    self._start_frame = bake_start_frame(self, context.scene)
                    return m
            return self._begin_across(context, obj, target, steps=steps, every=every, hold=hold, nodes=nodes)
        except core.SimplexError as exc:
            self._undo_convert(context)
            self.report({"ERROR"}, f"Cannot morph {obj.name!r} into {target.name!r}: {exc}")
            return None

    # ------------------------------------------------------------------ across structures: read
    def _begin_across(self, context, obj, target, *, steps, every, hold, nodes):
        if obj.data.shape_keys is not None:
            n_keys = len(obj.data.shape_keys.key_blocks)
            raise core.TopologyError(
                f"the target has another structure, so {obj.name!r} must take its structure, but it has "
                f"{n_keys} shape keys (a bake, or your own), which a change of structure cannot carry: clear "
                "the bakes (Bake > Clear Bakes) or remove the keys first"
            )
        joints = load_joints(obj) if bridge.is_simplex(obj) else []
        if joints:
            raise core.TopologyError(
                f"the target has another structure, so {obj.name!r} must take its structure, but it has "
                f"{len(joints)} joints ({', '.join(j['name'] for j in joints[:3])}), which a change of "
                "structure cannot carry: remove them first"
            )
        # the target's triangles in this object's space: a simplex target by its fan triangulation
        if bridge.is_simplex(target):
            tv, tt = core.to_triangles(self.read_simplex(target))
        else:
            tv, tt, _ = bridge.read_triangles(target)
        tv = points_in(obj, target, tv)
        self._target_ends = open_boundaries(tv, tt)
        if not bridge.is_simplex(obj):
            obj = self._convert(context, obj)
        start = self.read_simplex(obj)
        self._obj = obj
        self._start = start
        self._start_frame = bake_start_frame(self, context.scene)
        return AcrossJob(start, tv, np.asarray(tt, dtype=np.int64), nodes=nodes, steps=steps, every=every, hold=hold)

    def _convert(self, context, obj):
        """A triangle start becomes a simplex mesh first (the convert operator: a new object, the original hidden)."""
        before = {
            "active": context.view_layer.objects.active,
            "selected": list(context.selected_objects),
            "hidden": obj.hide_get(),
            "objects": set(bpy.data.objects),
        }
        with context.temp_override(active_object=obj, object=obj, selected_objects=[obj]):
            result = bpy.ops.object.simplex_convert(original="HIDE")
        new = [o for o in bpy.data.objects if o not in before["objects"]]
        if result != {"FINISHED"} or len(new) != 1:
            raise core.MeshInputError(f"{obj.name!r} could not be converted to a simplex mesh")
        self._converted = (new[0], obj, before)
        return new[0]

    def _undo_convert(self, context):
        """Remove the object a triangle start was converted to, and show the original as it was."""
        conv = getattr(self, "_converted", None)
        if not conv:
            return
        new, original, before = conv
        self._converted = None
        mesh = new.data
        bpy.data.objects.remove(new)
        if mesh.users == 0:
            bpy.data.meshes.remove(mesh)
        original.hide_set(before["hidden"])
        for o in context.view_layer.objects:
            o.select_set(o in before["selected"])
        context.view_layer.objects.active = before["active"]
        self._obj = original

    # ------------------------------------------------------------------ across structures: write
    def _replayed_leg(self, state, T, k: int, leg_start):
        """T's first ``k`` steps replayed on the start's editor: ``(editor, mesh, id map, order)``, checked
        against the plan's structure of that leg (``order``: each node's index in the plan's leg mesh)."""
        obj, start = self._obj, self._start
        ed = state.editor()
        core.Transformation(list(T.operations[:k])).apply(ed)
        out, idm = ed.to_mesh()
        out.validate()
        order = _fresh_order(idm, state.node_ids, start.n_nodes, state.n_node_ids)
        # the plan lays T's new nodes out on A (core.morph_start); the mesh's own nodes stay where they are
        own = np.asarray(idm.node_ids, dtype=np.int64) < state.n_node_ids
        same = (
            out.n_nodes == leg_start.n_nodes
            and np.array_equal(
                np.sort(np.asarray(leg_start.neighbors, dtype=np.int64)[order], axis=1),
                np.sort(order[np.asarray(out.neighbors, dtype=np.int64)], axis=1),
            )
            and np.allclose(out.points[own], leg_start.points[order][own], atol=1e-6)
        )
        if not same:
            raise core.TopologyError(
                f"T's first {k} steps replayed on {obj.name!r} did not give the plan's leg start ({out.n_nodes} "
                f"nodes against {leg_start.n_nodes}): the object's log ids disagree with its mesh"
            )
        out.points[~own] = leg_start.points[order][~own]  # T's new nodes where the plan laid them out
        return ed, out, idm, order

    def _leg_object(self, context, obj, name):
        """A copy of the start object (its data, materials, modifiers) to hold an earlier leg: no animation
        or constraints of its own, parented to the start with no offset, in the start's collections."""
        leg = obj.copy()
        leg.data = obj.data.copy()
        leg.animation_data_clear()
        for c in list(leg.constraints):
            leg.constraints.remove(c)
        for prop in (MORPH_LEGS_PROP, MORPH_LEG_OF_PROP):
            if prop in leg:
                del leg[prop]
        leg.name = name
        leg.data.name = name
        for coll in obj.users_collection:
            coll.objects.link(leg)
        leg.parent = obj
        leg.matrix_parent_inverse.identity()
        leg.matrix_basis.identity()
        leg.hide_set(False)
        leg.select_set(False)
        return leg

    def _apply_across(self, context, job):
        """Record T in the start's log, replay it on its mesh, bake the legs (the only writes).

        With the genus changing between two legs (a handle added at the copy's membranes), the legs
        before the last go on copies of the start in their own structure (T's steps before the change
        replayed), shown up to the frame where the structure changes; the start object takes B's
        structure, the whole T and the last leg, and shows from that frame on (keyed visibility).
        """
        obj, start, plan, res = self._obj, self._start, job.plan, job.result
        state = editor_state(obj, start, strict=False)
        contours = load_contours(obj)
        T = transformation_in_ids(
            plan.transformation, state.node_ids, state.face_ids, state.n_node_ids, state.n_face_ids
        )
        plan_legs = plan.legs
        steps_of = [plan.change_step] * (len(plan_legs) - 1) + [len(T)]
        # everything replayed and checked before the first write
        # (A's own positions in each leg's structure: the first legs' starts, and the plan's start for the last)
        leg_starts = [leg[0] for leg in plan_legs[:-1]] + [plan.start]
        replayed = [self._replayed_leg(state, T, k, mesh) for k, mesh in zip(steps_of, leg_starts)]
        ed, out, idm, order = replayed[-1]
        c0 = start.counts
        label = (
            f"morph T({obj.name} -> {self._target_name}): {len(T)} operations, {len(plan.handles)} handle(s), "
            f"genus {c0.genus} -> {plan.genus}"
        )
        first, step = self._start_frame, self.frame_step
        counts = [len(r.states) for _, r in res.legs]
        starts = [first + step * int(c) for c in np.concatenate([[0], np.cumsum(counts)[:-1]])]
        last_frame = first + step * (sum(counts) - 1)
        # the legs before the last: their own objects (an earlier morph's rig, its keys gone, goes first)
        if obj.get(MORPH_LEGS_PROP) is not None:
            remove_morph_legs(obj)
        leg_objects = []
        for i, (ed_i, out_i, idm_i, order_i) in enumerate(replayed[:-1]):
            leg = self._leg_object(context, obj, f"{obj.name}.leg{i + 1}")
            doc_i = copy.deepcopy(state.doc)
            if len(ed_i.transformation()):
                doc_i["groups"].append(
                    {
                        "label": f"{label}: leg {i + 1} of {len(plan_legs)}, before the change of structure",
                        "transformation": json.loads(ed_i.transformation().to_json()),
                        "contours": contours_to_json(contours),
                    }
                )
                kept_i = {}
                for name, spec in contours.items():
                    try:
                        kept_i.update(remap_contours({name: spec}, idm_i, out_i))
                    except core.SimplexError:
                        pass
                write_state(leg, start, out_i, idm_i, kept_i, doc_i, old_ids=(state.node_ids, state.face_ids))
            bake_shape_keys(
                leg, res.legs[i][1].states[:, order_i], frame_start=starts[i], frame_step=step, prefix=MORPH_PREFIX
            )
            leg[MORPH_LEG_OF_PROP] = obj.name
            leg_objects.append(leg)
        kept, dropped = {}, []
        for name, spec in contours.items():
            try:
                kept.update(remap_contours({name: spec}, idm, out))
            except core.SimplexError:
                dropped.append(name)
        if state.reset_reason:
            self.report({"WARNING"}, f"a new transformation log was started: {state.reset_reason}")
        doc = state.doc
        # the steps as replayed on this mesh: their inverses put back what they delete where it was on the mesh
        # (the plan's own record holds the fitted copy's positions there)
        doc["groups"].append(
            {
                "label": label,
                "transformation": json.loads(ed.transformation().to_json()),
                "contours": contours_to_json(contours),
            }
        )
        not_carried = write_state(obj, start, out, idm, kept, doc, old_ids=(state.node_ids, state.face_ids))
        states = res.legs[-1][1].states[:, order]
        bake_shape_keys(obj, states, frame_start=starts[-1], frame_step=step, prefix=MORPH_PREFIX)
        frames = finish_bake_range(self, context.scene, first, last_frame)
        switches = starts[1:]
        if leg_objects:
            key_leg_visibility(leg_objects + [obj], switches)
        events = morph_events(plan, first, switches, legs=res, frame_step=step)
        obj[MORPH_LEGS_PROP] = json.dumps(
            {
                "objects": [o.name for o in leg_objects] + [obj.name],
                "switches": switches,
                "frames": [first, last_frame],
                "events": events,
                "check": job.check,
            }
        )
        context.scene.frame_set(context.scene.frame_current)  # the keyed visibility as of the current frame
        self._converted = None  # kept: the converted start is the morphed object now
        acc = plan.accuracy
        c1 = out.counts
        self._hold = job.hold  # what was held in the end (see AcrossJob.run)
        n_states = sum(counts)
        how = (
            f"{len(plan_legs)} legs ({', '.join(o.name for o in leg_objects)} until frame {switches[0] - 1}, then "
            f"{obj.name}: keyed visibility)"
            if leg_objects
            else "one leg"
        )
        msg = (
            f"{obj.name}: morphed into {self._target_name}'s shape across structures: T(A -> B) of {len(T)} "
            f"operations ({len(plan.handles)} handle(s)) recorded in its log, {c0.n_nodes} -> {c1.n_nodes} nodes, "
            f"genus {c0.genus} -> {c1.genus}; the copy lies {100 * acc['mean_to_target']:.2f} % (p95 "
            f"{100 * acc['p95_to_target']:.2f} %) from the target and the target {100 * acc['mean_from_target']:.2f} %"
            f" (p95 {100 * acc['p95_from_target']:.2f} %) from it, of its diagonal; {self._held_text()}, size error "
            f"{res.size_error:.1e}; {n_states} states in {how} baked to {frames}"
        )
        warnings = list(job.notes) + list(plan.warnings) + list(res.warnings)
        end_volume = core.mesh_volume(out, states[-1])
        if not end_volume > 0:  # the area held lets a mesh pass through itself: say it, the next morph refuses it
            warnings.insert(0, f"the last frame is inside out (enclosed volume {end_volume:.3g})")
        if dropped:
            warnings.append(f"contours that cannot follow the change of structure were dropped: {', '.join(dropped)}")
        if not_carried:
            warnings.append(f"attributes that cannot follow a topology edit were dropped: {', '.join(not_carried)}")
        # one report a warning: Blender cuts a long report short where it prints it
        self.report({"WARNING"} if warnings else {"INFO"}, msg)
        for ev in events:
            self.report({"INFO"}, f"{obj.name}: topology change: {event_text(ev)}")
        if job.check is not None:
            bad = job.check["folds_max"] or job.check["intersections_max"]
            self.report({"WARNING"} if bad else {"INFO"}, f"{obj.name}: {check_text(job.check)}")
        for w in warnings:
            self.report({"WARNING"}, f"{obj.name}: {w}")
        return {"FINISHED"}

    def _held_text(self):
        return {
            "volume": "volume held",
            "area": "area held",
            "target": "grown to the target's size",
            "none": "size free",
        }[self._hold]

    def _bake(self, context, m):
        obj = self._obj
        res = m.result()
        if obj.get(MORPH_LEGS_PROP) is not None:  # this bake replaces the last leg of a morph across structures
            n = remove_morph_legs(obj)
            self.report({"WARNING"}, f"{obj.name}: the earlier morph's {n} leg object(s) and keyed visibility removed")
        first = self._start_frame
        names = bake_shape_keys(obj, res.states, frame_start=first, frame_step=self.frame_step, prefix=MORPH_PREFIX)
        frames = finish_bake_range(self, context.scene, first, first + self.frame_step * (len(names) - 1))
        state = "landed" if res.converged else "not landed"
        msg = (
            f"{obj.name}: morphed into {self._target_name}'s shape in {res.steps} steps ({state}, shape distance "
            f"{res.distance:.2e}, {self._held_text()}, size error {res.size_error:.1e}); {len(names)} states baked to "
            f"{frames}"
        )
        if res.warnings:
            self.report({"WARNING"}, msg + "; " + "; ".join(res.warnings))
        else:
            self.report({"INFO"}, msg)
        return {"FINISHED"}

    def _finish_job(self, context, job):
        """After the job: bake it, or report why not (and undo a conversion)."""
        what = f"Cannot morph {self._obj.name!r} into {self._target_name!r}"
        if job.cancelled:
            self._undo_convert(context)
            self.report({"INFO"}, f"{self._obj.name}: morph cancelled, nothing changed")
            return {"CANCELLED"}
        if job.error is not None:
            self._undo_convert(context)
            exc = _refusal_of(job.error)
            ends = getattr(self, "_target_ends", None)
            if ends and "ends" in str(exc):  # where they are, for the artist to close them (or pick another)
                text = f"{exc}; {ends_text(ends, bridge.world_matrix(self._obj))}"
                try:
                    exc = type(exc)(text)
                except TypeError:  # an error type that takes more than a message
                    exc = core.TopologyError(text)
            return self.refuse(exc, what)
        try:
            return self._apply_across(context, job)
        except core.SimplexError as exc:  # checked before the first write (T replayed, structures compared)
            self._undo_convert(context)
            return self.refuse(exc, what)

    # ------------------------------------------------------------------ synchronous
    def execute(self, context):
        m = self._begin(context)
        if m is None:
            return {"CANCELLED"}
        wm = context.window_manager
        if isinstance(m, AcrossJob):
            wm.progress_begin(0, 1000)
            m.on_progress = lambda frac, text: wm.progress_update(int(1000 * frac))
            try:
                m.run()
            finally:
                wm.progress_end()
            return self._finish_job(context, m)
        wm.progress_begin(0, m.steps)
        try:
            while not m.done:
                m.step()
                wm.progress_update(m.k)
        except core.SimplexError as exc:
            return self.refuse(exc, f"Cannot morph {self._obj.name!r} into {self._target_name!r}")
        finally:
            wm.progress_end()
        return self._bake(context, m)

    # ------------------------------------------------------------------ interactive (TimerModal)
    def prepare_modal(self, context) -> bool:
        """The modal state without the window manager's timer and handler (tests drive ``modal`` with it)."""
        m = self._begin(context)
        if m is None:
            return False
        self._timer = None
        if isinstance(m, AcrossJob):
            self._job, self._morph = m, None
            m.start_thread()
            self._progress = context.window_manager
            self._progress.progress_begin(0, 1000)
            _set_status(context, self._job_status())
            return True
        self._job = None
        self._morph = m
        self._original = bridge.read_positions32(self._obj)
        self._buffer = np.empty_like(self._original)
        _set_status(context, self._status())
        return True

    def _status(self):
        m = self._morph
        return (
            f"Simplex morph: step {m.k}/{m.steps}, shape distance {m.distance:.2e}"
            "   Enter/LMB: keep and bake   Esc/RMB: cancel"
        )

    def _job_status(self):
        frac, text = self._job.progress
        return f"Simplex morph into {self._target_name}: {text} ({100 * frac:.0f} %)   Esc/RMB: cancel"

    def modal(self, context, event):
        if getattr(self, "_job", None) is None:
            return super().modal(context, event)
        # across structures: nothing to keep half-way (the object is written once, at the end)
        if event.type == "TIMER":
            return self._tick_job(context)
        if event.value == "PRESS" and event.type in {"ESC", "RIGHTMOUSE"}:
            self._job.stop()
            self._job.cancelled = True  # even if it had just finished: Esc leaves the scene as it was
            return self._finish_modal(context)
        return {"PASS_THROUGH"}

    def _tick_job(self, context):
        job = self._job
        if not job.done:
            self._progress.progress_update(int(1000 * job.progress[0]))
            _set_status(context, self._job_status())
            return {"RUNNING_MODAL"}
        try:
            alive = self._obj.mode == "OBJECT"
        except ReferenceError:
            self.report({"WARNING"}, "Simplex morph stopped: the object was deleted")
            return self._end_job(context, {"CANCELLED"})
        if not alive:
            self._undo_convert(context)
            self.report({"WARNING"}, f"Simplex morph stopped: {self._obj.name!r} left Object Mode; nothing changed")
            return self._end_job(context, {"CANCELLED"})
        return self._finish_modal(context)

    def _finish_modal(self, context):
        try:  # the timer and the progress go even if finishing raises (a bug: its traceback shows)
            return self._finish_job(context, self._job)
        finally:
            self._end_job(context, None)

    def _end_job(self, context, result):
        self._stop_timer(context)
        self._progress.progress_end()
        return result

    def _tick(self, context):
        m = self._morph
        try:
            obj_mode = self._obj.mode
        except ReferenceError:
            self.report({"WARNING"}, "Simplex morph stopped: the object was deleted")
            return self._end(context, keep=False, restore=False)
        if obj_mode != "OBJECT":
            self.report({"WARNING"}, f"Simplex morph stopped: {self._obj.name!r} left Object Mode")
            return self._end(context, keep=False)
        try:
            m.step(STEPS_PER_TICK)
        except core.SimplexError as exc:
            self.report({"ERROR"}, f"Cannot morph {self._obj.name!r}: {exc}")
            return self._end(context, keep=False)
        np.copyto(self._buffer, m.state, casting="same_kind")
        bridge.write_positions(self._obj, self._buffer)  # live: the Basis shows the shape
        _set_status(context, self._status())
        if m.done:
            return self._end(context, keep=True)
        return {"RUNNING_MODAL"}

    def _end(self, context, keep: bool, restore: bool = True):
        self._stop_timer(context)
        if not restore:
            return {"CANCELLED"}
        # the Basis goes back to the start shape either way: a kept morph lives in its shape keys
        bridge.write_positions(self._obj, self._original)
        if not keep:
            self.report({"INFO"}, f"{self._obj.name}: morph cancelled, original positions restored")
            return {"CANCELLED"}
        return self._bake(context, self._morph)


class OBJECT_OT_simplex_morph(_MorphOperator, bpy.types.Operator):
    """Morph the active mesh into the Morph Target's shape and bake it as shape keys: the same structure directly, any other closed mesh through T(A -> B) computed by a fit (interactive: Esc cancels)"""  # noqa: E501  (the tooltip: one line)

    bl_idname = "object.simplex_morph"
    bl_label = "Morph to Target"


classes = (OBJECT_OT_simplex_morph,)
