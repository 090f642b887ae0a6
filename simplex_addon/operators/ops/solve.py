"""Operators that deform simplex meshes: solve, fit, bake, rest shape, curvature colours.

All of them read the active object through :mod:`.bridge`, build a
:class:`core.Solver` from the object's :class:`~.solve_settings.SIMPLEX_PG_solver`
settings, and write positions (or attributes, or shape keys) back.

Interactive solves (``invoke`` in the UI) are modal timer operators: every
TIMER event runs ``Steps per Tick`` steps and writes the positions back; ESC
or right-click restores the original positions bit for bit; Enter or
left-click keeps the shape; the solve also ends by itself after ``Steps``
steps. Other events pass through, so the Drag Target can be moved (G) while
the solver runs, and the dragged nodes follow it. From scripts and in the
background (where ``invoke`` runs ``execute`` and timers never fire)
``execute`` runs the steps synchronously. Both go through the same
:func:`advance`.

Dragging, kept simple: the nodes of the Drag Group are moved so that the
group's centroid (of the positions when the solve started) goes to the Drag
Target's origin, each node by that displacement times its group weight,
reached over ``Drag Steps`` steps (:meth:`core.Solver.drag`). When the target
moves during an interactive solve the targets are recomputed from the
original positions.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty

from ... import core
from ...core import fitting
from ...core.geometry import curvature_colors
from ...core.limits import check_allocation
from .. import bake, bridge
from ..bake import bake_shape_keys
from ..base import SimplexOperator, poll_mesh_object
from ..props.solver import SOLVER_ATTR, solver_params
from .contours import contour_solver_hooks

__all__ = [
    "SolveSession",
    "advance",
    "build_session",
    "solver_params",
    "node_constraints",
    "curvature_colors",
    "OBJECT_OT_simplex_solve",
    "OBJECT_OT_simplex_fit",
    "OBJECT_OT_simplex_capture_rest",
    "OBJECT_OT_simplex_bake",
    "OBJECT_OT_simplex_init_sphere",
    "OBJECT_OT_simplex_show_curvature",
]

TIMER_STEP = 1.0 / 60.0  # seconds between TIMER events of an interactive solve


# =============================================================================== session
@dataclass(frozen=True)
class NodeConstraints:
    """Per-node constraints read from the object's vertex groups (all index arrays int64).

    Attributes
    ----------
    nailed : (k,) int
    angle_nodes : (m,) int
    angle_values : (m,) float64
        User ``phi*`` (radians) of ``angle_nodes``.
    drag_nodes : (d,) int
    drag_weights : (d,) float64
    """

    nailed: np.ndarray
    angle_nodes: np.ndarray
    angle_values: np.ndarray
    drag_nodes: np.ndarray
    drag_weights: np.ndarray


def _group(obj, name):
    return bridge.read_vertex_group_weights(obj, name) if name else None


def node_constraints(obj, settings) -> NodeConstraints:
    """Read the nailed, angle and drag vertex groups named in the settings.

    With ``phi_target = "user"`` every node gets the mapped angle (``Angle
    Min`` where it is not in the Angle Group); otherwise only the group's
    nodes (weight > 0) do.

    Raises
    ------
    core.MeshInputError
        A group name that is not a vertex group of the object.
    core.ParameterError
        Angle Min/Max outside (-pi, pi) (possible only through ID properties).
    """
    n = len(obj.data.vertices)
    empty = np.zeros(0, dtype=np.int64)
    w = _group(obj, settings.nail_group)
    nailed = empty if w is None else np.flatnonzero(w > 0)
    w = _group(obj, settings.angle_group)
    lo, hi = float(settings.angle_min), float(settings.angle_max)
    for label, v in (("angle_min", lo), ("angle_max", hi)):
        if not np.isfinite(v) or abs(v) >= np.pi:
            raise core.ParameterError(f"{label} must be in (-180, 180) degrees; got {np.degrees(v):.6g}")
    if settings.phi_target == "user":
        weights = np.zeros(n) if w is None else w
        angle_nodes = np.arange(n)
    elif w is not None:
        angle_nodes = np.flatnonzero(w > 0)
        weights = w
    else:
        angle_nodes, weights = empty, np.zeros(n)
    angle_values = lo + weights[angle_nodes] * (hi - lo)
    w = _group(obj, settings.drag_group)
    drag_nodes = empty if w is None else np.flatnonzero(w > 0)
    drag_weights = np.zeros(0) if w is None else w[drag_nodes]
    return NodeConstraints(nailed, angle_nodes, angle_values, drag_nodes, drag_weights)


class DragHandle:
    """The Drag Group following the Drag Target (see the module docstring)."""

    def __init__(self, obj, target, nodes, weights, points, steps):
        self.obj_name = obj.name
        self.target = target
        self.nodes = nodes
        self.weights = weights
        self.base = points[nodes].copy()  # object space, at the start of the solve
        self.centroid = self.base.mean(axis=0)
        self.steps = int(steps)
        self.last_location = None

    def target_location(self, obj) -> np.ndarray:
        """The Drag Target's origin in the simplex object's space, (3,) float64."""
        m = np.linalg.inv(bridge.world_matrix(obj)) @ bridge.world_matrix(self.target)
        return m[:3, 3].copy()

    def update(self, obj, solver, force: bool = False) -> bool:
        """Re-target the dragged nodes if the target moved (or ``force``); True if it did."""
        try:
            loc = self.target_location(obj)
        except ReferenceError:  # the target was deleted during an interactive solve: hold the last targets
            return False
        if not force and self.last_location is not None and np.array_equal(loc, self.last_location):
            return False
        self.last_location = loc
        targets = self.base + self.weights[:, None] * (loc - self.centroid)[None, :]
        solver.drag(self.nodes, targets, steps=self.steps)
        return True


class SolveSession:
    """One solve or fit of one object: the solver, the original positions, the drag handle.

    Attributes
    ----------
    obj : bpy.types.Object
    solver : core.Solver
    original : (n, 3) float32
        The positions as Blender stored them before the solve (restored exactly by :meth:`restore`).
    data_force : fitting.DataForce or None
    drag : DragHandle or None
    mesh : core.SimplexMesh or None
        The structure the solver runs on (as read when the session was built).
    """

    def __init__(self, obj, solver, original, data_force=None, drag=None, mesh=None):
        self.obj = obj
        self.mesh = mesh
        self.solver = solver
        self.original = original
        self.positions32 = np.empty_like(original)  # write-back buffer (Solver.copy_points_to)
        self.data_force = data_force
        self.drag = drag

    def restore(self) -> None:
        bridge.write_positions(self.obj, self.original)

    def distance(self) -> float:
        """Mean node-to-data distance (fits only; NaN otherwise)."""
        if self.data_force is None:
            return float("nan")
        return float(self.data_force.distances(self.solver.points).mean())


def _why_stop(session) -> str:
    """Why an interactive solve cannot go on ("" if it can): the object is gone or left Object Mode."""
    try:
        obj = session.obj
        mode = obj.mode
    except ReferenceError:
        return "the object was deleted"
    if mode != "OBJECT":
        return f"{obj.name!r} left Object Mode (the shape so far is kept)"
    return ""


def advance(session: SolveSession, k: int, write: bool = True) -> core.StepInfo:
    """THE solver step of the operators: follow the drag target, ``k`` steps, write positions back.

    Shared by ``modal()`` (one call per TIMER event) and ``execute()`` (one call).
    """
    if session.drag is not None:
        session.drag.update(session.obj, session.solver)
    info = session.solver.step(int(k))
    if write:
        bridge.write_positions(session.obj, session.solver.copy_points_to(session.positions32))
    return info


def fit_target_data(context, obj, target):
    """The fit target as a core target in ``obj``'s object space.

    A mesh with faces becomes a :class:`fitting.MeshTarget` (closest surface
    point), one without faces a :class:`fitting.PointCloudTarget` of its
    vertices. The target is read as evaluated (modifiers applied).

    Raises
    ------
    core.MeshInputError
        No target, a target that is not a mesh, the object itself, or no vertices.
    """
    if target is None:
        raise core.MeshInputError("no Fit Target: choose a mesh in the Simplex panel (Fit Target)")
    if target.type != "MESH":
        raise core.MeshInputError(f"Fit Target {target.name!r} is a {target.type.lower()}, not a mesh")
    if target == obj:
        raise core.MeshInputError(f"Fit Target {target.name!r} is the object being fitted")
    with bridge.evaluated_mesh(target, context.evaluated_depsgraph_get()) as mesh:
        points, triangles, _ = bridge.read_triangles(mesh)
    if len(points) == 0:
        raise core.MeshInputError(f"Fit Target {target.name!r} has no vertices")
    m = np.linalg.inv(bridge.world_matrix(obj)) @ bridge.world_matrix(target)
    local = points @ m[:3, :3].T + m[:3, 3]
    if len(triangles):
        return fitting.MeshTarget(local, triangles)
    return fitting.PointCloudTarget(local)


def build_session(context, obj, fit: bool = False) -> SolveSession:
    """Everything a solve needs, read and checked before anything is written.

    Raises
    ------
    core.SimplexError
        Not a simplex mesh, bad parameters, a missing vertex group, no rest
        shape when a rest target is chosen, a bad fit target.
    """
    settings = getattr(obj, SOLVER_ATTR)
    simplex = bridge.read_simplex_mesh(obj)
    params = solver_params(settings)
    rest = None
    if params.phi_target == "rest" or params.eps_target == "rest":
        rest = bridge.read_rest_shape(obj)
    cons = node_constraints(obj, settings)
    target = fit_target_data(context, obj, settings.fit_target) if fit else None
    drag_target = settings.drag_target
    if len(cons.drag_nodes) and drag_target is None:
        raise core.ParameterError(
            f"Drag Group {settings.drag_group!r} has {len(cons.drag_nodes)} nodes but no Drag Target is set"
        )
    if drag_target is not None and drag_target == obj:
        raise core.ParameterError(f"Drag Target {drag_target.name!r} is the object being solved")
    solver = core.Solver(simplex, params, rest)
    solver.hold_area = bool(settings.hold_area)
    if len(cons.angle_nodes):
        solver.set_phi_target("user", cons.angle_nodes, cons.angle_values)
    if len(cons.nailed):
        solver.nail(cons.nailed)
    contour_solver_hooks(obj, simplex, solver)  # stored contours: their forces and constraints
    force = None
    if target is not None:
        force = fitting.DataForce(
            target, beta=settings.beta, range_edges=settings.data_range, attraction=settings.attraction
        ).attach(solver)
    drag = None
    if len(cons.drag_nodes) and drag_target is not None:
        drag = DragHandle(obj, drag_target, cons.drag_nodes, cons.drag_weights, simplex.points, settings.drag_steps)
    return SolveSession(obj, solver, bridge.read_positions32(obj), force, drag, mesh=simplex)


# =============================================================================== modal solve
def _status_text(session, info, total, verb):
    if info is None:
        text = f"Simplex {verb}: starting"
    else:
        text = f"Simplex {verb}: step {info.step}/{total}, residual {info.residual:.3e}"
        if session.data_force is not None:
            text += f", distance {session.distance():.4g}"
    return text + "   Enter/LMB: keep   Esc/RMB: cancel"


def _set_status(context, text):
    area = getattr(context, "area", None)
    if area is not None:
        area.header_text_set(text)
    ws = getattr(context, "workspace", None)
    if ws is not None:
        ws.status_text_set(text)


class TimerModal(SimplexOperator):
    """What every interactive operator shares: ``invoke``, the timer and the keys.

    Headless, ``invoke`` runs ``execute`` (no events, no timers there). In a
    window it calls ``prepare_modal`` (the state, without the window manager's
    timer and handler, so tests can drive ``modal`` with stand-in events),
    then adds the timer: every TIMER event calls ``_tick``; Esc or right-click
    calls ``_end(keep=False)``, Enter or left-click ``_end(keep=True)``.
    """

    def invoke(self, context, event):
        if bpy.app.background:
            return self.execute(context)  # no events, no timers: run synchronously
        if not self.prepare_modal(context):
            return {"CANCELLED"}
        wm = context.window_manager
        self._timer = wm.event_timer_add(TIMER_STEP, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "TIMER":
            return self._tick(context)
        if event.value == "PRESS" and event.type in {"ESC", "RIGHTMOUSE"}:
            return self._end(context, keep=False)
        if event.value == "PRESS" and event.type in {"RET", "NUMPAD_ENTER", "LEFTMOUSE"}:
            return self._end(context, keep=True)
        return {"PASS_THROUGH"}

    def _stop_timer(self, context) -> None:
        timer = getattr(self, "_timer", None)
        if timer is not None:
            context.window_manager.event_timer_remove(timer)
            self._timer = None
        _set_status(context, None)


class _SolverOperator(TimerModal):
    """Shared by solve and fit: ``execute`` (synchronous), the interactive ``_tick`` and ``_end``."""

    bl_options = {"REGISTER", "UNDO"}
    use_fit = False
    verb = "solve"

    steps: IntProperty(
        name="Steps", default=0, min=0, soft_max=5000, description="Steps to run (0: the object's Steps setting)"
    )

    @classmethod
    def poll(cls, context):
        return poll_mesh_object(cls, context)

    def _total_steps(self, obj):
        return self.steps if self.steps > 0 else getattr(obj, SOLVER_ATTR).steps

    def _start(self, context):
        obj = context.active_object
        try:
            session = build_session(context, obj, fit=self.use_fit)
        except core.SimplexError as exc:
            self.report({"ERROR"}, f"Cannot {self.verb} {obj.name!r}: {exc}")
            return None
        keys = obj.data.shape_keys
        if keys is not None and len(keys.key_blocks) > 1:
            self.report(
                {"WARNING"},
                f"{obj.name!r} has {len(keys.key_blocks) - 1} shape keys besides the Basis: the result is written to "
                "the Basis, and the viewport shows the keys' mix (zero their values or remove a bake to see it)",
            )
        return session

    def _done_report(self, session, info):
        relaxed = self._relax_result(session)
        text = f"{session.obj.name}: {info.step} steps, residual {info.residual:.3e}"
        if session.data_force is not None:
            target = getattr(session.obj, SOLVER_ATTR).fit_target  # None once the target is deleted
            text += (
                f", mean distance to {target.name if target is not None else 'the fit target'} {session.distance():.4g}"
            )
        if relaxed is not None:  # the distance above is the fit's own positions'
            text += f"; {relaxed.folded_nodes:,} folded nodes relaxed" + (
                f", {relaxed.left_nodes:,} left" if relaxed.left_nodes else ""
            )
        self.report({"WARNING" if relaxed is not None and relaxed.left_nodes else "INFO"}, text)

    def _relax_result(self, session):
        """With the Fit's Relax Folds on: the kept shape's folds relaxed out and written (its StateRelaxer)."""
        if not (self.use_fit and getattr(self, "relax_folds", False)):
            return None
        relaxer = StateRelaxer(session.mesh, fixed=_fixed_nodes(session))
        state = session.solver.copy_points_to(session.positions32)
        relaxer.relax(state)
        if relaxer.folded_keys:
            bridge.write_positions(session.obj, state)
        return relaxer

    def execute(self, context):
        session = self._start(context)
        if session is None:
            return {"CANCELLED"}
        try:
            info = advance(session, self._total_steps(session.obj))
        except core.SimplexError as exc:
            session.restore()
            return self.refuse(exc, f"Cannot {self.verb} {session.obj.name!r}")
        self._done_report(session, info)
        return {"FINISHED"}

    def prepare_modal(self, context) -> bool:
        """The modal state without the window manager's timer and handler (tests drive ``modal`` with it)."""
        session = self._start(context)
        if session is None:
            return False
        self._session = session
        self._total = self._total_steps(session.obj)
        self._timer = None
        self._last_info = None
        text = _status_text(session, None, self._total, self.verb)
        # shape memory's stiffness is factorised before the first step (seconds on big meshes):
        # the first tick shows that, the second builds it
        self._memory_pending = session.solver.params.memory_step != "explicit" and (
            "rest" in (session.solver.params.phi_target, session.solver.params.eps_target)
        )
        if self._memory_pending:
            text = f"Simplex {self.verb}: preparing shape memory ({session.solver.n:,} nodes)"
        _set_status(context, text)
        return True

    def _tick(self, context):
        session = self._session
        stop = _why_stop(session)
        if stop:
            # the mesh cannot be written (or restored) any more: keep what was done
            self.report({"WARNING"}, f"Simplex {self.verb} stopped at step {session.solver.step_count}: {stop}")
            return self._end(context, keep=True, restore_possible=False)
        if getattr(self, "_memory_pending", False):
            return self._prepare_memory_tick(context, session)
        left = self._total - session.solver.step_count
        try:
            info = advance(session, min(getattr(session.obj, SOLVER_ATTR).steps_per_tick, max(left, 1)))
        except core.SimplexError as exc:
            self.report({"ERROR"}, f"Cannot {self.verb} {session.obj.name!r}: {exc}")
            return self._end(context, keep=False)
        self._last_info = info
        _set_status(context, _status_text(session, info, self._total, self.verb))
        if session.solver.step_count >= self._total:
            return self._end(context, keep=True)
        return {"RUNNING_MODAL"}

    def _prepare_memory_tick(self, context, session):
        """Shape memory's factor is built in a worker thread (SuperLU lets go of the GIL), so
        Blender stays responsive and Esc works: seconds at 20,000 nodes, up to a minute or
        more near 100,000. The ticks show the time it has taken; no step runs until it is done."""
        job = getattr(self, "_memory_job", None)
        if job is None:
            job = self._memory_job = {"error": None, "start": time.perf_counter()}

            def build():
                try:
                    session.solver.prepare_memory()
                except Exception as exc:  # reported on the main thread
                    job["error"] = exc

            job["thread"] = threading.Thread(target=build, name="simplex-shape-memory", daemon=True)
            job["thread"].start()
        if job["thread"].is_alive():
            _set_status(
                context,
                f"Simplex {self.verb}: preparing shape memory ({session.solver.n:,} nodes, "
                f"{time.perf_counter() - job['start']:.0f} s; Esc cancels)",
            )
            return {"RUNNING_MODAL"}
        self._memory_pending = False
        self._memory_job = None
        exc = job["error"]
        if exc is not None:
            if not isinstance(exc, core.SimplexError):
                raise exc
            self.report({"ERROR"}, f"Cannot {self.verb} {session.obj.name!r}: {exc}")
            return self._end(context, keep=False)
        return {"RUNNING_MODAL"}

    def _end(self, context, keep: bool, restore_possible: bool = True):
        session = self._session
        self._stop_timer(context)
        if not restore_possible:
            return {"FINISHED"}
        if not keep:
            session.restore()
            self.report({"INFO"}, f"{session.obj.name}: {self.verb} cancelled, original positions restored")
            return {"CANCELLED"}
        info = self._last_info
        if info is not None:
            self._done_report(session, info)
        return {"FINISHED"}


class OBJECT_OT_simplex_solve(_SolverOperator, bpy.types.Operator):
    """Deform the active simplex mesh with its solver settings (interactive: Enter keeps, Esc cancels)"""

    bl_idname = "object.simplex_solve"
    bl_label = "Solve Simplex Mesh"
    use_fit = False
    verb = "solve"


class OBJECT_OT_simplex_fit(_SolverOperator, bpy.types.Operator):
    """Fit the active simplex mesh to its Fit Target with the data force (interactive: Enter keeps, Esc cancels)"""

    bl_idname = "object.simplex_fit"
    bl_label = "Fit Simplex Mesh"
    use_fit = True
    verb = "fit"

    relax_folds: BoolProperty(
        name="Relax Folds",
        default=False,
        description="When the fit ends, relax the folded nodes out of the shape it keeps (the nailed and dragged "
        "nodes stay); off: the fit's own positions",
    )


# =============================================================================== rest shape
class OBJECT_OT_simplex_capture_rest(SimplexOperator, bpy.types.Operator):
    """Remember the active simplex mesh's current shape (metric parameters and angles) as its rest shape"""

    bl_idname = "object.simplex_capture_rest"
    bl_label = "Capture Rest Shape"
    bl_options = {"REGISTER", "UNDO"}
    failure = "Cannot capture the rest shape of {obj.name!r}"  # the error report's start (SimplexOperator)

    @classmethod
    def poll(cls, context):
        return poll_mesh_object(cls, context)

    def run(self, context):
        obj = context.active_object
        simplex = self.read_simplex(obj)
        rest = core.capture_rest_shape(simplex)
        bridge.write_rest_shape(obj.data, rest)
        self.report({"INFO"}, f"{obj.name}: rest shape of {len(rest.phi)} nodes stored")
        return {"FINISHED"}


# =============================================================================== bake
class StateRelaxer:
    """The folds taken out of recorded states before they are keyed (:class:`fitting.FoldRelaxer`), counted.

    ``relax(state)`` relaxes one ``(n, 3)`` state in place (float32 as recorded; left as it is when no node
    is folded; ``fixed`` nodes, the nailed and dragged ones, never move) and adds to the counts: ``keys``
    states seen, ``folded_keys`` of them with folded nodes before, ``folded_nodes`` those nodes in all,
    ``left_keys`` / ``left_nodes`` folded after.
    """

    passes = 4  # FoldRelaxer calls at most per state

    def __init__(self, mesh, fixed=None):
        self._relax = fitting.FoldRelaxer(mesh, fixed=fixed)
        self.keys = self.folded_keys = self.folded_nodes = self.left_keys = self.left_nodes = 0
        self.seconds = 0.0

    def relax(self, state) -> int:
        """Relax ``state`` in place; the folded nodes left in it."""
        t = time.perf_counter()
        self.keys += 1
        folded = int(self._relax.fold(state).sum())
        left = 0
        if folded:
            # a pass that leaves a few (a state with thousands of folded nodes) is followed by another,
            # which starts again from the narrow region round them, while that helps
            relaxed, left = self._relax(state)
            for _ in range(self.passes - 1):
                if not left:
                    break
                relaxed, again = self._relax(relaxed)
                if again >= left:
                    break
                left = again
            state[:] = relaxed
            if left == 0:  # counted again as stored (float32)
                left = int(self._relax.fold(state).sum())
            self.folded_keys += 1
            self.folded_nodes += folded
            if left:
                self.left_keys += 1
                self.left_nodes += left
        self.seconds += time.perf_counter() - t
        return left

    def summary(self) -> str:
        text = f"relaxed {self.folded_nodes:,} folded nodes in {self.folded_keys} of {self.keys} keys"
        if self.left_nodes:
            text += f" ({self.left_nodes:,} still folded in {self.left_keys})"
        return text


def _fixed_nodes(session) -> np.ndarray:
    """(n,) bool: the nodes a relaxation must not move: the nailed ones, the dragged ones, and the stored
    contours' (moved by their curves' forces alone: ``Solver.external_only``)."""
    fixed = session.solver.nailed | session.solver.external_only
    if session.drag is not None:
        fixed[session.drag.nodes] = True
    return fixed


def _relax_choice(op, settings) -> bool:
    """The bake's Relax Folds: the operator's if set, else the object's (written back, so a redo keeps it)."""
    props = getattr(op, "properties", None)  # None: a plain object standing in for the operator (tests)
    if props is None:
        return bool(getattr(op, "relax_folds", settings.bake_relax_folds))
    if not props.is_property_set("relax_folds"):
        op.relax_folds = settings.bake_relax_folds
    return bool(op.relax_folds)


class OBJECT_OT_simplex_bake(TimerModal, bpy.types.Operator):
    """Record the solver's evolution as shape keys played back from the current frame (interactive: Esc cancels, Enter bakes what is recorded)"""  # noqa: E501  (the tooltip: one line)

    bl_idname = "object.simplex_bake"
    bl_label = "Bake Simplex Solve"
    bl_options = {"REGISTER", "UNDO"}

    steps: IntProperty(name="Steps", default=0, min=0, description="Steps to run (0: the object's Steps)")
    every: IntProperty(name="Every", default=0, min=0, description="Record every k steps (0: the object's Bake Every)")
    frame_start: bake.bake_frame_property("frame_start")
    frame_step: bake.bake_frame_property("frame_step")
    extend_range: bake.bake_frame_property("extend_range")
    use_fit: BoolProperty(name="Fit", default=False, description="Bake a fit to the Fit Target (data force on)")
    relax_folds: BoolProperty(
        name="Relax Folds",
        default=True,
        description="Fit bakes: relax the folded nodes out of every recorded state before it is keyed (the fit "
        "runs on unchanged; unset: the object's Relax Folds)",
    )
    clean: BoolProperty(
        name="Clean Re-bake",
        default=False,
        description="Remove every simplex bake of the object first (solve, fit, morph, joints) and start from its "
        "Basis; off: only this kind's bake is replaced and the bake starts from the shape shown at its first frame",
    )

    @classmethod
    def poll(cls, context):
        return poll_mesh_object(cls, context)

    def _prepare(self, context) -> bool:
        """Session, states buffer and first state; False (reported) if the bake cannot start."""
        obj = context.active_object
        settings = getattr(obj, SOLVER_ATTR)
        steps = self.steps or settings.steps
        every = self.every or settings.bake_every
        self._verb = "fit" if self.use_fit else "solve"
        relax = _relax_choice(self, settings)
        try:
            if steps < every:
                raise core.ParameterError(f"steps ({steps}) is less than bake every ({every}): nothing to record")
            session = build_session(context, obj, fit=self.use_fit)
            n_rec = steps // every

            check_allocation(
                2.0 * (n_rec + 1) * session.solver.n * 12,
                f"the bake of {n_rec + 1:,} states of {session.solver.n:,} nodes (the states and their shape keys)",
                "record fewer states (raise Every, or lower Steps)",
            )
            self._start_frame = bake.bake_start_frame(self, context.scene)
            states = np.empty((n_rec + 1, session.solver.n, 3), dtype=np.float32)
            states[0] = session.original
            if not self.clean and obj.data.shape_keys is not None:
                # the shape the other bakes show at the first frame: this bake goes on from it (the user's
                # own shape keys stay on top of every bake, so they are left out here)
                shown = bake.shape_at_frame(obj, self._start_frame, exclude_prefix=bake.BAKE_PREFIX, only_bakes=True)
                if not np.array_equal(shown, session.original):
                    session.solver.set_points(shown)
                    states[0] = shown
            relaxer = StateRelaxer(session.mesh, fixed=_fixed_nodes(session)) if self.use_fit and relax else None
        except core.SimplexError as exc:
            self.report({"ERROR"}, f"Cannot bake the {self._verb} of {obj.name!r}: {exc}")
            return False
        self._session, self._states, self._every, self._k = session, states, every, 0
        self._relaxer = relaxer
        if relaxer is not None:
            relaxer.relax(states[0])
        return True

    def _record(self) -> None:
        """Run ``every`` steps and record the next state (relaxed if Relax Folds is on; the solver's own
        positions are not)."""
        advance(self._session, self._every, write=False)
        self._k += 1
        self._session.solver.copy_points_to(self._states[self._k])
        if self._relaxer is not None:
            self._relaxer.relax(self._states[self._k])

    def _finish(self, context):
        obj = self._session.obj
        states = self._states[: self._k + 1]
        if self.clean:
            bake.remove_all_bakes(obj)
        names = bake_shape_keys(obj, states, frame_start=self._start_frame, frame_step=self.frame_step)
        first = self._start_frame
        frames = bake.finish_bake_range(self, context.scene, first, first + self.frame_step * self._k)
        text = f"{obj.name}: {len(names)} states ({self._k * self._every} steps, every {self._every}) baked to {frames}"
        level = "INFO"
        if self._relaxer is not None:
            text += "; " + self._relaxer.summary()
            if self._relaxer.left_nodes:
                level = "WARNING"
        self.report({level}, text)
        return {"FINISHED"}

    def execute(self, context):
        if not self._prepare(context):
            return {"CANCELLED"}
        n_rec = len(self._states) - 1
        wm = context.window_manager
        wm.progress_begin(0, n_rec)
        try:
            while self._k < n_rec:
                self._record()
                wm.progress_update(self._k)
        except core.SimplexError as exc:
            return self.refuse(exc, f"Cannot bake the {self._verb} of {self._session.obj.name!r}")
        finally:
            wm.progress_end()
        return self._finish(context)

    # ------------------------------------------------------------------ interactive (TimerModal)
    def prepare_modal(self, context) -> bool:
        """The modal state without the window manager's timer and handler (tests drive ``modal`` with it)."""
        if not self._prepare(context):
            return False
        self._timer = None
        _set_status(context, self._status())
        return True

    def _status(self) -> str:
        n_rec = len(self._states) - 1
        relaxed = "" if self._relaxer is None else f", {self._relaxer.summary()}"
        return (
            f"Simplex bake ({self._verb}): state {self._k}/{n_rec}, step {self._k * self._every}{relaxed}"
            "   Esc/RMB: cancel (nothing is baked)   Enter: bake the states so far"
        )

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        for name in ("steps", "every", "frame_start", "frame_step", "extend_range", "use_fit"):
            layout.prop(self, name)
        row = layout.row()
        row.active = self.use_fit  # a solve bake keys the solver's states as they are
        row.prop(self, "relax_folds")
        layout.prop(self, "clean")

    def _tick(self, context):
        stop = _why_stop(self._session)
        if stop:
            self.report({"WARNING"}, f"Simplex bake stopped: {stop}; nothing was baked")
            return self._end(context, keep=False)
        try:
            self._record()
        except core.SimplexError as exc:
            self.report({"ERROR"}, f"Cannot bake the {self._verb} of {self._session.obj.name!r}: {exc}")
            return self._end(context, keep=False)
        _set_status(context, self._status())
        if self._k >= len(self._states) - 1:
            return self._end(context, keep=True)
        return {"RUNNING_MODAL"}

    def _end(self, context, keep: bool):
        self._stop_timer(context)
        if not keep or self._k == 0:
            self.report({"INFO"}, f"{self._session.obj.name}: bake cancelled, nothing changed")
            return {"CANCELLED"}
        return self._finish(context)


# =============================================================================== initial shape
INIT_SHAPE_ITEMS = [
    ("pca", "Ellipsoid (PCA)", "Ellipsoid on the target's principal axes, enclosing it"),
    ("box", "Ellipsoid (Box)", "Ellipsoid through the corners of the target's bounding box"),
    ("sphere", "Sphere", "Sphere around the target's centroid, enclosing it"),
]


class OBJECT_OT_simplex_init_sphere(SimplexOperator, bpy.types.Operator):
    """Make a new simplex sphere/ellipsoid around the active mesh, set up to be fitted to it"""

    bl_idname = "object.simplex_init_sphere"
    bl_label = "Simplex Sphere Around Target"
    bl_options = {"REGISTER", "UNDO"}

    subdivisions: IntProperty(
        name="Subdivisions", default=3, min=0, max=7, description="Icosphere subdivisions of the dual (20 * 4^s nodes)"
    )
    shape: EnumProperty(name="Shape", items=INIT_SHAPE_ITEMS, default="pca", description="The starting shape")
    scale: FloatProperty(name="Scale", default=1.1, min=0.01, soft_max=3.0, description="Enlargement of the shape")

    @classmethod
    def poll(cls, context):
        return poll_mesh_object(cls, context)

    def execute(self, context):
        target = context.active_object
        try:
            with bridge.evaluated_mesh(target, context.evaluated_depsgraph_get()) as mesh:
                points = bridge.read_mesh_arrays(mesh).points
            if len(points) == 0:
                raise core.MeshInputError(f"{target.name!r} has no vertices")
            m = bridge.world_matrix(target)
            world = points @ m[:3, :3].T + m[:3, 3]
            simplex = fitting.initial_mesh(world, self.subdivisions, self.shape, self.scale)
            pts, offsets, face_vertices, _ = core.to_polygons(simplex)
            edges, corner_edges = core.to_polygon_edges(simplex)
        except core.SimplexError as exc:
            return self.refuse(exc, f"Cannot make a sphere around {target.name!r}")
        name = target.name + "_fit"
        mesh = bridge.write_polygons(name, pts, offsets, face_vertices, edges, corner_edges)
        counts = bridge.mark_simplex(mesh, simplex)
        obj = bpy.data.objects.new(name, mesh)  # world-space points: identity transform
        for coll in list(target.users_collection) or [context.collection]:
            coll.objects.link(obj)
        for other in context.selected_objects:
            other.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        getattr(obj, SOLVER_ATTR).fit_target = target
        self.report({"INFO"}, f"{obj.name}: {counts['nodes']} nodes around {target.name} (Fit Target set)")
        return {"FINISHED"}


# =============================================================================== colours
COLOR_MODE_ITEMS = [
    ("CURVATURE", "Mean Curvature", "Diverging colours: blue concave, white flat, red convex (2nd-98th percentile)"),
    ("CONSTRAINT", "Constraint", "One colour per constraint kind: nailed, dragged, user angle, or the angle target"),
]
# RGBA per constraint kind
KIND_COLORS = {
    "continuity": (0.35, 0.75, 0.35, 1.0),
    "rest": (0.25, 0.45, 0.95, 1.0),
    "user": (0.70, 0.30, 0.85, 1.0),
    "flat": (0.95, 0.60, 0.15, 1.0),
    "nailed": (0.15, 0.15, 0.15, 1.0),
    "dragged": (0.95, 0.90, 0.10, 1.0),
}


class OBJECT_OT_simplex_show_curvature(SimplexOperator, bpy.types.Operator):
    """Colour the nodes by mean curvature or by constraint kind (the active colour attribute)"""

    bl_idname = "object.simplex_show_curvature"
    bl_label = "Show Curvature / Constraints"
    bl_options = {"REGISTER", "UNDO"}
    failure = "Cannot colour {obj.name!r}"  # the error report's start (SimplexOperator)

    mode: EnumProperty(
        name="Colour By", items=COLOR_MODE_ITEMS, default="CURVATURE", description="What the node colours show"
    )

    @classmethod
    def poll(cls, context):
        return poll_mesh_object(cls, context)

    def run(self, context):
        obj = context.active_object
        settings = getattr(obj, SOLVER_ATTR)
        simplex = self.read_simplex(obj)
        if self.mode == "CURVATURE":
            geo = core.local_geometry(simplex.points, simplex.neighbors)
            colors = curvature_colors(geo.mean_curvature)
        else:
            cons = node_constraints(obj, settings)
            colors = np.tile(np.array(KIND_COLORS[settings.phi_target], dtype=np.float32), (simplex.n_nodes, 1))
            colors[cons.angle_nodes] = KIND_COLORS["user"]
            colors[cons.drag_nodes] = KIND_COLORS["dragged"]
            colors[cons.nailed] = KIND_COLORS["nailed"]
        bridge.write_point_colors(obj.data, bridge.ATTR_CURVATURE_COLOR, colors)
        self.report({"INFO"}, f"{obj.name}: {bridge.ATTR_CURVATURE_COLOR} ({self.mode.lower()}) is the active colour")
        return {"FINISHED"}


classes = (
    OBJECT_OT_simplex_solve,
    OBJECT_OT_simplex_fit,
    OBJECT_OT_simplex_capture_rest,
    OBJECT_OT_simplex_bake,
    OBJECT_OT_simplex_init_sphere,
    OBJECT_OT_simplex_show_curvature,
)
