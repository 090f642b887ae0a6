"""Per-object solver settings (``Object.simplex_solver``), shown in the Simplex sidebar.

The ranges are those of :class:`core.SolverParams` and :class:`fitting.DataForce`
(hard ``min``/``max`` here too). Blender clamps what the UI and attribute
assignment set, but not values written as ID properties
(``obj.simplex_solver["gamma"] = 2``) or read from other files: the operators
still build ``SolverParams`` from them, so such values end in a
:class:`core.ParameterError` report naming the parameter.
"""

from __future__ import annotations

import math

import bpy
from bpy.props import EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from ..core import solver as core_solver

PHI_TARGET_ITEMS = [
    ("continuity", "Continuity", "Curvature continuity: the mean over the rigidity neighbourhood"),
    ("rest", "Rest Shape", "Shape memory: the captured rest shape's simplex angles"),
    ("user", "User", "The angle of the Angle Group's weight mapping at every node (Angle Min where not in it)"),
    ("flat", "Flat", "Zero angle: flatten"),
]
EPS_TARGET_ITEMS = [
    ("even", "Even", "Metric parameters 1/3: even spacing"),
    ("current", "Current", "Keep the current metric parameters: no tangential motion"),
    ("rest", "Rest Shape", "Shape memory: the captured rest shape's metric parameters"),
]
CONTINUITY_ITEMS = [
    ("curvature", "Mean Curvature", "Average the mean curvature sin(phi)/r (any sphere is at rest)"),
    ("angle", "Angle", "Average the simplex angle itself (the paper's literal rule)"),
]
# the enums must stay in step with the core's accepted values
assert tuple(i[0] for i in PHI_TARGET_ITEMS) == core_solver.PHI_KINDS
assert tuple(i[0] for i in EPS_TARGET_ITEMS) == core_solver.EPS_KINDS

SOLVER_ATTR = "simplex_solver"  # bpy.types.Object.<this>
# |phi*| < pi in the core; the user range stops a little short of it
ANGLE_LIMIT = math.pi - 1e-3


def _poll_fit_target(self, obj):
    # meshes, with faces (closest surface point) or without (a point cloud); not the object itself
    return obj.type == "MESH" and obj != self.id_data


class SIMPLEX_PG_solver(bpy.types.PropertyGroup):
    """How the solver, the fit and the bake treat this object."""

    # ---- dynamics (core.SolverParams)
    alpha_tangent: FloatProperty(
        name="Alpha Tangent", default=0.3, min=0.0, max=0.5,
        description="Weight of the tangential (metric) part of the internal force",
    )
    alpha_normal: FloatProperty(
        name="Alpha Normal", default=0.3, min=0.0, max=0.5,
        description="Weight of the normal (simplex angle) part of the internal force",
    )
    gamma: FloatProperty(
        name="Damping", default=0.35, min=core_solver.MIN_GAMMA, max=1.0,
        description="Damping gamma: 1 - gamma of the last step's velocity is kept",
    )
    rigidity: IntProperty(
        name="Rigidity", default=1, min=1, max=10,
        description="Neighbourhood size of the curvature-continuity mean (1: the three neighbours)",
    )
    continuity: EnumProperty(name="Continuity", items=CONTINUITY_ITEMS, default="curvature")
    phi_target: EnumProperty(name="Angle Target", items=PHI_TARGET_ITEMS, default="continuity")
    eps_target: EnumProperty(name="Metric Target", items=EPS_TARGET_ITEMS, default="even")
    max_step: FloatProperty(
        name="Max Step", default=0.5, min=0.001, max=1.0,
        description="A node moves at most this many local edge lengths per step",
    )
    # ---- run
    steps: IntProperty(
        name="Steps", default=100, min=1, soft_max=5000,
        description="Steps of a solve from a script or in the background, and the length of an interactive one",
    )
    steps_per_tick: IntProperty(
        name="Steps per Tick", default=1, min=1, max=100,
        description="Solver steps between two viewport updates of an interactive solve",
    )
    # ---- per-node constraints (vertex groups)
    nail_group: StringProperty(
        name="Nailed", default="", description="Vertex group of nodes that never move (weight > 0)"
    )
    angle_group: StringProperty(
        name="Angle Group", default="",
        description="Vertex group whose nodes get a user angle target: weight 0..1 maps to Angle Min..Max",
    )
    angle_min: FloatProperty(
        name="Angle Min", default=0.0, min=-ANGLE_LIMIT, max=ANGLE_LIMIT, subtype="ANGLE",
        description="Target simplex angle at weight 0 of the Angle Group",
    )
    angle_max: FloatProperty(
        name="Angle Max", default=math.radians(60.0), min=-ANGLE_LIMIT, max=ANGLE_LIMIT, subtype="ANGLE",
        description="Target simplex angle at weight 1 of the Angle Group (positive: a convex crease or cone)",
    )
    drag_group: StringProperty(
        name="Drag Group", default="",
        description="Vertex group of nodes moved with the Drag Target (displacement times weight)",
    )
    drag_target: PointerProperty(
        name="Drag Target", type=bpy.types.Object,
        description="The Drag Group's centroid is moved onto this object's origin (follow it live while solving)",
    )
    drag_steps: IntProperty(
        name="Drag Steps", default=10, min=1, soft_max=1000,
        description="Steps over which dragged nodes reach their target",
    )
    # ---- fitting (core.fitting.DataForce)
    fit_target: PointerProperty(
        name="Fit Target", type=bpy.types.Object, poll=_poll_fit_target,
        description="Mesh to fit to: its surface, or its vertices if it has no faces (a point cloud)",
    )
    beta: FloatProperty(
        name="Beta", default=0.3, min=0.0, max=1.0,
        description="Weight of the data force (above 1 a step would overshoot)",
    )
    data_range: FloatProperty(
        name="Data Range", default=3.0, min=0.01, soft_max=50.0,
        description="Range D of the data force, in mean edge lengths: data farther than 1.5 D does not pull",
    )
    attraction: FloatProperty(
        name="Attraction", default=0.0, min=0.0, max=1.0,
        description="Each data point also pulls its closest node (draws the surface into thin parts)",
    )
    # ---- metamorphosis (core.morph)
    morph_target: PointerProperty(
        name="Morph Target", type=bpy.types.Object, poll=_poll_fit_target,
        description="Simplex mesh with this object's structure whose shape this object takes on",
    )
    morph_hold: EnumProperty(
        name="Hold", default="volume",
        items=[
            ("volume", "Volume", "Keep this object's enclosed volume while its shape changes"),
            ("area", "Area", "Keep this object's surface area while its shape changes"),
            ("target", "Target's Size", "Grow (or shrink) from this object's volume into the target's"),
            ("none", "Nothing", "Let the size follow the shape (no correction)"),
        ],
    )
    morph_steps: IntProperty(
        name="Morph Steps", default=200, min=1, soft_max=2000,
        description="Steps from this shape to the target's; the last lands on it exactly",
    )
    morph_every: IntProperty(
        name="Morph Every", default=10, min=1, soft_max=500,
        description="Record a shape key at least every k steps (more often where a blend would miss the held size)",
    )
    # ---- bake
    bake_every: IntProperty(
        name="Bake Every", default=5, min=1, soft_max=100, description="Record a shape key every k steps"
    )


def register_settings():
    bpy.types.Object.simplex_solver = bpy.props.PointerProperty(type=SIMPLEX_PG_solver)


def unregister_settings():
    if hasattr(bpy.types.Object, SOLVER_ATTR):
        delattr(bpy.types.Object, SOLVER_ATTR)
