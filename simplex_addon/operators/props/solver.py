"""Per-object solver settings (``Object.simplex_solver``), shown in the Simplex sidebar.

The ranges are those of :class:`core.SolverParams` and :class:`fitting.DataForce`
(hard ``min``/``max`` here too). Blender clamps what the UI and attribute
assignment set, but not values written as ID properties
(``obj.simplex_solver["gamma"] = 2``) or read from other files: the operators
still build ``SolverParams`` from them, so such values end in a
:class:`core.ParameterError` report naming the parameter.
"""

from __future__ import annotations

import dataclasses
import math

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from ... import core
from ...core import solver as core_solver
from ...core.fitting import DATA_FORCE_PARAMS
from ..store import ATTR_REST_PHI, SOLVER_ATTR

PHI_TARGET_ITEMS = [
    ("continuity", "Smooth", "Curvature continuity: the mean of the neighbourhood (Smoothness Reach)"),
    ("rest", "Rest Shape", "Shape memory: the captured rest shape's simplex angles"),
    ("user", "Angle Group", "The angle of the Angle Group's weight mapping at every node (Angle Min where not in it)"),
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
MEMORY_STEP_ITEMS = [
    ("auto", "Automatic", "Newton's step up to 100,000 remembering nodes, Explicit beyond"),
    (
        "newton",
        "Newton",
        "Every mode of the Rest Shape comes back at one rate: a perturbed shape returns to round-off "
        "(factorises the shape's stiffness once: seconds and hundreds of MB at 20,000 nodes)",
    ),
    (
        "projective",
        "Projective",
        "The as-rigid-as-possible global step with momentum: closed shapes come back to round-off, "
        "open sheets slowly (its factor takes from a second to minutes on large meshes)",
    ),
    ("explicit", "Explicit", "The paper's explicit force only: cheap, but bent flat or open parts return slowly"),
]
# the enums must stay in step with the core's accepted values
assert tuple(i[0] for i in PHI_TARGET_ITEMS) == core_solver.PHI_KINDS
assert tuple(i[0] for i in EPS_TARGET_ITEMS) == core_solver.EPS_KINDS

# |phi*| < pi in the core; the user range stops a little short of it
ANGLE_LIMIT = math.pi - 1e-3


#: The artist's words for the :class:`core.SolverParams` fields the sidebar shows: ``name -> (label, tooltip,
#: enum items or None)``. Defaults and ranges are not restated here: :func:`solver_property` reads them from
#: the dataclass (its fields' ``metadata``), so the settings and the core cannot drift apart.
SOLVER_WORDS = {
    "alpha_tangent": (
        "Spacing Strength",
        "How strongly nodes slide along the surface toward their Spacing (the "
        "paper's alpha, tangential weight of the internal force)",
        None,
    ),
    "alpha_normal": (
        "Shape Strength",
        "How strongly the surface is pulled toward its Shape Target (the paper's "
        "alpha, normal weight of the internal force, acting on the simplex angle)",
        None,
    ),
    "gamma": (
        "Damping",
        "How quickly motion dies down: 1 - damping of the last step's velocity is kept (the paper's gamma)",
        None,
    ),
    "rigidity": (
        "Smoothness Reach",
        "How many rings of neighbours Smooth evens out over: larger keeps bigger "
        "features smooth (the paper's rigidity; 1: the three neighbours)",
        None,
    ),
    "continuity": (
        "Smooth By",
        "What Smooth evens out between neighbours (the paper's curvature continuity)",
        CONTINUITY_ITEMS,
    ),
    "phi_target": (
        "Shape Target",
        "The shape the surface is pulled toward (the paper's simplex-angle target phi*)",
        PHI_TARGET_ITEMS,
    ),
    "eps_target": (
        "Spacing",
        "How the nodes space out on the surface (the paper's metric-parameter target epsilon*)",
        EPS_TARGET_ITEMS,
    ),
    "memory_step": (
        "Memory Step",
        "How the Rest Shape pulls the surface back (Newton's step on the shape-memory stars, or the "
        "paper's explicit force)",
        MEMORY_STEP_ITEMS,
    ),
    "max_step": ("Max Move", "The farthest a node moves in one step, in local edge lengths (a safety limit)", None),
}
_PARAM_FIELDS = {f.name: f for f in dataclasses.fields(core.SolverParams)}


def solver_property(name: str):
    """The Blender property of the :class:`core.SolverParams` field ``name``: its default, its range (the
    smallest value the core accepts where the closed range's end is refused) and its words from SOLVER_WORDS."""
    f, (label, tip, items) = _PARAM_FIELDS[name], SOLVER_WORDS[name]
    if items is not None:
        assert tuple(i[0] for i in items) == tuple(f.metadata["choices"]), name  # the enum follows the core
        return EnumProperty(name=label, items=items, default=f.default, description=tip)
    lo, hi = f.metadata["range"]
    lo = f.metadata.get("least", lo)
    if isinstance(f.default, int):
        return IntProperty(name=label, default=f.default, min=lo, max=hi, description=tip)
    return FloatProperty(name=label, default=f.default, min=lo, max=hi, description=tip)


#: The artist's words for the data force's weights: ``setting -> (DataForce argument, label, tooltip, UI limits)``.
#: Defaults and ranges come from :data:`core.fitting.DATA_FORCE_PARAMS`; the UI limits only narrow them.
FIT_WORDS = {
    "beta": (
        "beta",
        "Pull to Data",
        "How strongly the data pulls the surface (the paper's beta, weight of the data force; "
        "above 1 a step would overshoot)",
        {},
    ),
    "data_range": (
        "range_edges",
        "Reach",
        "How far the data pulls from, in mean edge lengths (the paper's range D of the data force: "
        "data farther than 1.5 D does not pull)",
        {"min": 0.01, "soft_max": 50.0},
    ),
    "attraction": (
        "attraction",
        "Fill Thin Parts",
        "Each data point also pulls its closest node, drawing the surface into thin parts (ears, fingers)",
        {},
    ),
}


def fit_property(name: str):
    """The Blender property of the data force's weight ``name`` (default and range from the core)."""
    core_name, label, tip, ui = FIT_WORDS[name]
    default, lo, hi = DATA_FORCE_PARAMS[core_name]
    kw = {"min": max(lo, ui.get("min", lo))}
    if "soft_max" in ui:
        kw["soft_max"] = ui["soft_max"]
    if hi < 1e6:
        kw["max"] = hi
    return FloatProperty(name=label, default=default, description=tip, **kw)


def _poll_fit_target(self, obj):
    # meshes, with faces (closest surface point) or without (a point cloud); not the object itself
    return obj.type == "MESH" and obj != self.id_data


class SIMPLEX_PG_solver(bpy.types.PropertyGroup):
    """How the solver, the fit and the bake treat this object."""

    # ---- dynamics (core.SolverParams: defaults and ranges from the dataclass, words from SOLVER_WORDS)
    alpha_tangent: solver_property("alpha_tangent")
    alpha_normal: solver_property("alpha_normal")
    gamma: solver_property("gamma")
    rigidity: solver_property("rigidity")
    continuity: solver_property("continuity")
    phi_target: solver_property("phi_target")
    eps_target: solver_property("eps_target")
    max_step: solver_property("max_step")
    memory_step: solver_property("memory_step")
    hold_area: BoolProperty(
        name="Hold Area",
        default=True,
        description="An open mesh whose ends are driven by their contours keeps its area: scaled about its "
        "centre after every step, so smoothing its detail does not shrink it (not with pins, drags or a fit)",
    )
    # ---- run
    steps: IntProperty(
        name="Steps",
        default=100,
        min=1,
        soft_max=5000,
        description="Steps of a solve from a script or in the background, and the length of an interactive one",
    )
    steps_per_tick: IntProperty(
        name="Steps per Tick",
        default=1,
        min=1,
        max=100,
        description="Solver steps between two viewport updates of an interactive solve",
    )
    # ---- per-node constraints (vertex groups)
    nail_group: StringProperty(
        name="Pinned",
        default="",
        description="Vertex group of nodes that never move (weight > 0; the paper's nailed nodes)",
    )
    angle_group: StringProperty(
        name="Angle Group",
        default="",
        description="Vertex group whose nodes get a user angle target: weight 0..1 maps to Angle Min..Max",
    )
    angle_min: FloatProperty(
        name="Angle Min",
        default=0.0,
        min=-ANGLE_LIMIT,
        max=ANGLE_LIMIT,
        subtype="ANGLE",
        description="Target simplex angle at weight 0 of the Angle Group",
    )
    angle_max: FloatProperty(
        name="Angle Max",
        default=math.radians(60.0),
        min=-ANGLE_LIMIT,
        max=ANGLE_LIMIT,
        subtype="ANGLE",
        description="Target simplex angle at weight 1 of the Angle Group (positive: a convex crease or cone)",
    )
    drag_group: StringProperty(
        name="Drag Group",
        default="",
        description="Vertex group of nodes moved with the Drag Target (displacement times weight)",
    )
    drag_target: PointerProperty(
        name="Drag Target",
        type=bpy.types.Object,
        description="The Drag Group's centroid is moved onto this object's origin (follow it live while solving)",
    )
    drag_steps: IntProperty(
        name="Drag Steps",
        default=10,
        min=1,
        soft_max=1000,
        description="Steps over which dragged nodes reach their target",
    )
    # ---- fitting (core.fitting.DataForce)
    fit_target: PointerProperty(
        name="Fit Target",
        type=bpy.types.Object,
        poll=_poll_fit_target,
        description="Mesh to fit to: its surface, or its vertices if it has no faces (a point cloud)",
    )
    # ---- the data force (core.fitting.DataForce: defaults and ranges from DATA_FORCE_PARAMS)
    beta: fit_property("beta")
    data_range: fit_property("data_range")
    attraction: fit_property("attraction")
    # ---- metamorphosis (core.morph)
    morph_target: PointerProperty(
        name="Morph Target",
        type=bpy.types.Object,
        poll=_poll_fit_target,
        description="Mesh whose shape this object takes on: a simplex mesh of this object's structure directly; "
        "any other closed mesh (triangles, other node counts, another genus) through T(A -> B), computed by "
        "fitting a copy of this object onto it",
    )
    morph_hold: EnumProperty(
        name="Hold",
        default="volume",
        description="What stays constant along the morph",
        items=[
            ("volume", "Volume", "Keep this object's enclosed volume while its shape changes"),
            ("area", "Area", "Keep this object's surface area while its shape changes"),
            ("target", "Target's Size", "Grow (or shrink) from this object's volume into the target's"),
            ("none", "Nothing", "Let the size follow the shape (no correction)"),
        ],
    )
    morph_steps: IntProperty(
        name="Morph Steps",
        default=200,
        min=1,
        soft_max=2000,
        description="Steps from this shape to the target's; the last lands on it exactly",
    )
    morph_every: IntProperty(
        name="Morph Every",
        default=10,
        min=1,
        soft_max=500,
        description="Record a shape key at least every k steps (more often where a blend would miss the held size)",
    )
    morph_nodes: IntProperty(
        name="Morph Nodes",
        default=0,
        min=0,
        soft_max=100000,
        description="Across structures: nodes of the copy fitted onto the target, at least this object's (0: from "
        "the target's size, at most four times this object's); more render the target more precisely, slower",
    )
    # ---- bake
    bake_every: IntProperty(
        name="Bake Every", default=5, min=1, soft_max=100, description="Record a shape key every k steps"
    )
    bake_relax_folds: BoolProperty(
        name="Relax Folds",
        default=True,
        description="Fit bakes: relax the folded nodes out of every recorded state before it is keyed, so each "
        "frame is a smooth surface (each face matched to a regular polygon where the surface turns back on "
        "itself); the fit itself runs on unchanged, and the mesh is left as it is",
    )


# ------------------------------------------------------------------ presets
#: (identifier, label, tooltip, settings); a preset sets only the settings it names
PRESETS = (
    (
        "RELAX",
        "Relax Without Shrinking",
        "Even out spacing and bumps while the overall size stays (curvature continuity: any sphere is at rest)",
        {
            "phi_target": "continuity",
            "continuity": "curvature",
            "eps_target": "even",
            "rigidity": 1,
            "alpha_tangent": 0.3,
            "alpha_normal": 0.3,
            "gamma": 0.35,
        },
    ),
    (
        "INFLATE",
        "Inflate",
        "Blow the surface up while solving: every node's angle target is +25 degrees, bulging outward "
        "(an Angle Group, if set, still maps its weights)",
        {
            "phi_target": "user",
            "angle_min": 0.436332,
            "angle_max": 1.047198,
            "eps_target": "even",
            "alpha_tangent": 0.3,
            "alpha_normal": 0.3,
            "gamma": 0.35,
        },
    ),
    (
        "SHAPE_MEMORY",
        "Shape Memory",
        "Return to the captured rest shape after a deformation (both angles and spacing remembered; "
        "Capture Rest Shape first)",
        {"phi_target": "rest", "eps_target": "rest", "alpha_tangent": 0.3, "alpha_normal": 0.3, "gamma": 0.35},
    ),
    (
        "FIT_SCAN",
        "Fit a Scan",
        "Settings for Fit to a range scan or point cloud: a firm pull from a few edges away, smooth in between, "
        "thin parts filled",
        {
            "phi_target": "continuity",
            "continuity": "curvature",
            "eps_target": "even",
            "alpha_tangent": 0.3,
            "alpha_normal": 0.3,
            "gamma": 0.35,
            "beta": 0.3,
            "data_range": 3.0,
            "attraction": 0.2,
        },
    ),
    (
        "SHARP_EDGES",
        "Keep Sharp Edges",
        "Even out the spacing while creases and corners keep their angles (the captured rest shape's angles; "
        "Capture Rest Shape first)",
        {"phi_target": "rest", "eps_target": "even", "alpha_tangent": 0.4, "alpha_normal": 0.3, "gamma": 0.35},
    ),
)


class OBJECT_OT_simplex_preset(bpy.types.Operator):
    """Set the active object's solver settings for a common use (only the settings the preset names change)"""

    bl_idname = "object.simplex_preset"
    bl_label = "Simplex Preset"
    bl_options = {"REGISTER", "UNDO"}

    preset: EnumProperty(name="Preset", items=[p[:3] for p in PRESETS], description="The common use to set up for")

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if obj is None or obj.type != "MESH":
            cls.poll_message_set("Select a mesh object")
            return False
        return True

    def execute(self, context):
        obj = context.active_object
        s = getattr(obj, SOLVER_ATTR)
        _, label, _, values = next(p for p in PRESETS if p[0] == self.preset)
        changed = [name for name, value in values.items() if getattr(s, name) != value]
        for name, value in values.items():
            setattr(s, name, value)
        self.report({"INFO"}, f"{obj.name}: preset {label} ({len(changed)} settings changed)")
        if "rest" in (s.phi_target, s.eps_target) and obj.data.attributes.get(ATTR_REST_PHI) is None:
            self.report({"WARNING"}, f"{obj.name} has no rest shape yet: Capture Rest Shape before solving")
        return {"FINISHED"}


classes = (
    SIMPLEX_PG_solver,
    OBJECT_OT_simplex_preset,
)


def register_settings():
    bpy.types.Object.simplex_solver = bpy.props.PointerProperty(
        type=SIMPLEX_PG_solver, name="Simplex Solver", description="How the Simplex tools deform this object"
    )


def unregister_settings():
    if hasattr(bpy.types.Object, SOLVER_ATTR):
        delattr(bpy.types.Object, SOLVER_ATTR)


def solver_params(settings) -> core.SolverParams:
    """:class:`core.SolverParams` from an object's settings (validated: raises ParameterError)."""
    return core.SolverParams(**{name: getattr(settings, name) for name in SOLVER_WORDS})
